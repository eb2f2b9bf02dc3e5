//! Release timings of the planner's visibility inner loop and of rendering.
//! `cargo bench -p world`.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use std::hint::black_box;
use world::*;

fn visibility(c: &mut Criterion) {
    let s = Scene::builtin("objects_10").expect("builtin");
    let occ = Occluders::from_scene(&s);
    let boxes = s.object_boxes();
    let views = s.robot.all_views();
    let grid = SurfaceGrid::new(&s, 0.02);
    let masks: Vec<Vec<u64>> = views
        .iter()
        .map(|v| static_grid_mask(v, &grid, &occ))
        .collect();
    let subset: Vec<u32> = (0..grid.len() as u32)
        .step_by(grid.len() / 300)
        .take(300)
        .collect();
    let mut cells = [0u8; 10];
    let mut out = Vec::with_capacity(4096);
    let mut k = 0usize;
    c.bench_function("cells_10_objects", |b| {
        b.iter(|| {
            k = (k + 1) % views.len();
            visible_cells_all(&views[k], black_box(&boxes), &occ, ALL, &mut cells);
            black_box(cells[0])
        })
    });
    c.bench_function("grid_300_cells_masked", |b| {
        b.iter(|| {
            k = (k + 1) % views.len();
            visible_grid_subset_masked(
                &views[k],
                &grid,
                &masks[k],
                black_box(&subset),
                &boxes,
                ALL,
                &mut out,
            );
            black_box(out.len())
        })
    });
    c.bench_function("call_set_10_objects_300_cells", |b| {
        b.iter(|| {
            k = (k + 1) % views.len();
            visible_cells_all(&views[k], black_box(&boxes), &occ, ALL, &mut cells);
            visible_grid_subset_masked(
                &views[k],
                &grid,
                &masks[k],
                black_box(&subset),
                &boxes,
                ALL,
                &mut out,
            );
            black_box((cells[0], out.len()))
        })
    });
    c.bench_function("grid_all_cells_unmasked", |b| {
        b.iter(|| {
            k = (k + 1) % views.len();
            visible_grid_cells(&views[k], &grid, &occ, &boxes, ALL, &mut out);
            black_box(out.len())
        })
    });
    c.bench_function("static_grid_mask_one_view", |b| {
        b.iter(|| {
            k = (k + 1) % views.len();
            black_box(static_grid_mask(&views[k], &grid, &occ).len())
        })
    });
}

fn rendering(c: &mut Criterion) {
    let s = Scene::builtin("objects_10").expect("builtin");
    let r = Renderer::new(&s);
    let pose = s
        .robot
        .camera_pose(&s.robot.start, &PoseError::ZERO)
        .expect("start");
    let present = vec![true; s.objects.len()];
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    for (w, h) in [(320u32, 240u32), (640, 480)] {
        let intr = s.robot.intrinsics_at(w, h);
        let mut f = RgbdFrame {
            intrinsics: intr,
            color: Vec::new(),
            depth: Vec::new(),
            camera_pose: pose,
        };
        c.bench_function(&format!("render_{w}x{h}"), |b| {
            b.iter(|| {
                r.render_into(
                    &present,
                    &pose,
                    &pose,
                    &intr,
                    &NoiseModel::realistic(),
                    &mut rng,
                    &mut f,
                );
                black_box(f.depth[0])
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1));
    targets = visibility, rendering
}
criterion_main!(benches);
