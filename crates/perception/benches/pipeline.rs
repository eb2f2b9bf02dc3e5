//! Criterion: one `Pipeline::process` call on a synthetic demo-scene frame
//! (320x240 and 640x480), the pipeline warmed on the same frames first.

use criterion::{Criterion, criterion_group, criterion_main};
use perception::PipelineConfig;
use perception::timing::{demo_frames, demo_pipeline};

fn bench(c: &mut Criterion) {
    for (w, h) in [(320u32, 240u32), (640, 480)] {
        let (scene, frames) = demo_frames(w, h, 4);
        let mut p = demo_pipeline(&scene, PipelineConfig::default()).expect("pipeline");
        for (f, bp) in &frames {
            p.process(f, *bp, 0.19).expect("warm-up");
        }
        let mut i = 0;
        c.bench_function(&format!("process_{w}x{h}"), |b| {
            b.iter(|| {
                let (f, bp) = &frames[i % frames.len()];
                i += 1;
                p.process(f, *bp, 0.19).expect("process")
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
