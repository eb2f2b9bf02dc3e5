use perception::GrayImage;
use perception::detector::{DetectorConfig, RgbView, SiftMatcher, crop_gray, project_cluster};
use perception::timing::demo_frames;
use std::time::Instant;
fn main() {
    let (scene, frames) = demo_frames(320, 240, 1);
    let (f, _) = &frames[0];
    let rk = world::Intrinsics::from_hfov(320, 240, 0.5, 0.1, 10.0);
    let refs: Vec<_> = scene
        .reference_view(0, nalgebra::Point3::new(1.5, 0.9, 1.2), rk, 4)
        .into_iter()
        .collect();
    println!("ref {}x{}", refs[0].width, refs[0].height);
    let t = Instant::now();
    let db: u32 = std::env::var("DB")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let mut m = SiftMatcher::new(
        DetectorConfig {
            double_below: db,
            ..Default::default()
        },
        &refs,
    )
    .unwrap();
    println!("new {:?} feats {}", t.elapsed(), m.reference_features());
    let img = RgbView {
        width: 320,
        height: 240,
        pixels: &f.color,
    };
    for o in &scene.objects {
        let pts = perception::synthetic::sample_box_surface(&o.obox, 0.01);
        let Some((r, n)) = project_cluster(
            &pts,
            &f.camera_pose,
            &f.intrinsics,
            &f.depth,
            &DetectorConfig {
                visibility_tolerance: 0.2,
                ..Default::default()
            },
        ) else {
            println!("none");
            continue;
        };
        let mut g = GrayImage::default();
        crop_gray(img, &r, &mut g);
        let t = Instant::now();
        let s = m.score(&g).unwrap();
        println!(
            "{r:?} n {n} {}x{} score {s:?} in {:?}",
            g.width,
            g.height,
            t.elapsed()
        );
    }
    let map = scene.map_points(0.02);
    println!("map points {}", map.len());
    let idx = perception::PointIndex::new(&map).unwrap();
    let t = Instant::now();
    let mut acc = 0.0;
    for p in &f
        .depth
        .iter()
        .take(0)
        .map(|_| nalgebra::Point3::origin())
        .collect::<Vec<_>>()
    {
        acc += idx.nearest(p).unwrap().1;
    }
    let pts: Vec<_> = (0..20000)
        .map(|i| {
            nalgebra::Point3::new(
                0.5 + (i % 100) as f32 * 0.03,
                0.5 + (i / 100) as f32 * 0.015,
                0.9,
            )
        })
        .collect();
    let t0 = Instant::now();
    for p in &pts {
        acc += idx.nearest(p).unwrap().1;
    }
    println!("20k nearest at z=0.9: {:?}", t0.elapsed());
    let t0 = Instant::now();
    let mut c = 0;
    for p in &pts {
        if idx.any_within(p, 0.02) {
            c += 1;
        }
    }
    println!("20k any_within: {:?} {c}", t0.elapsed());
    let t0 = Instant::now();
    let mut c = 0;
    for p in &pts {
        idx.for_each_within(p, 0.02, |_, _| c += 1);
    }
    println!(
        "20k radius 2cm: {:?} {c} {acc} {:?}",
        t0.elapsed(),
        t.elapsed()
    );
}
