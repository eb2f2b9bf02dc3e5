//! Timing of the whole pipeline on synthetic frames of the demo scene, for
//! docs/results.md ("Time per frame"), the benches and (later) `gpomcp bench`.

use nalgebra::{Point3, Vector3};

use crate::icp::planar_motion;
use crate::synthetic::{SynthScene, look_at};
use crate::{PerceptionError, Pipeline, PipelineConfig, ReachModel, StageTimings};
use world::{Intrinsics, RgbdFrame};

/// Median stage timings over a run.
#[derive(Clone, Debug)]
pub struct TimingReport {
    pub width: u32,
    pub height: u32,
    pub frames: usize,
    /// Mean valid points per frame.
    pub points_per_frame: usize,
    pub median: StageTimings,
}

/// A frame and the believed pose error it was taken with `(dx, dy, dyaw)`.
pub type PosedFrame = (RgbdFrame, (f32, f32, f32));

/// The demo scene's frames: a robot walking along the table's near side,
/// each believed pose off by a few cm / about a degree.
pub fn demo_frames(width: u32, height: u32, frames: usize) -> (SynthScene, Vec<PosedFrame>) {
    let scene = SynthScene::demo();
    let k = Intrinsics::from_hfov(width, height, 60f32.to_radians(), 0.35, 4.5);
    let out = (0..frames)
        .map(|i| {
            let s = i as f32 / frames.max(1) as f32;
            let (x, y) = (1.6 + 0.8 * s, 1.0 + 0.05 * (i % 2) as f32);
            let truth = look_at(Point3::new(x, y, 1.29), Point3::new(2.0, 2.0, 0.8));
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            let err = planar_motion(
                Point3::new(x, y, 0.0),
                sign * 1.2f32.to_radians(),
                Vector3::new(0.03 * sign, -0.02, 0.0),
            );
            let bp = err * Point3::new(x, y, 0.0);
            (scene.render(k, &truth, err * truth), (bp.x, bp.y, 1.57))
        })
        .collect();
    (scene, out)
}

/// A pipeline on the demo scene (map at 2 cm, reference view of object 0).
pub fn demo_pipeline(scene: &SynthScene, cfg: PipelineConfig) -> Result<Pipeline, PerceptionError> {
    let rk = Intrinsics::from_hfov(320, 240, 0.5, 0.1, 10.0);
    let refs: Vec<_> = scene
        .reference_view(0, Point3::new(1.5, 0.9, 1.2), rk, 4)
        .into_iter()
        .collect();
    Pipeline::new(
        cfg,
        scene.map_points(0.02),
        scene.surfaces.clone(),
        (
            (scene.room_min.x, scene.room_min.y),
            (scene.room_max.x, scene.room_max.y),
        ),
        refs,
        None,
        ReachModel::default(),
    )
}

/// Runs `frames` frames of `width x height` through a fresh pipeline and
/// returns the per-stage medians (rendering and set-up not included).
pub fn time_synthetic(
    width: u32,
    height: u32,
    frames: usize,
    cfg: PipelineConfig,
) -> Result<TimingReport, PerceptionError> {
    let (scene, data) = demo_frames(width, height, frames);
    let mut p = demo_pipeline(&scene, cfg)?;
    let mut all = Vec::with_capacity(frames);
    let mut pts = 0usize;
    for (f, bp) in &data {
        p.process(f, *bp, 0.19)?;
        all.push(p.timings());
        pts += p.debug().frame.points.len();
    }
    Ok(TimingReport {
        width,
        height,
        frames,
        points_per_frame: pts / frames.max(1),
        median: median(&all),
    })
}

fn med(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Field-wise median.
pub fn median(t: &[StageTimings]) -> StageTimings {
    let f = |g: fn(&StageTimings) -> f64| med(t.iter().map(g).collect());
    StageTimings {
        backproject_ms: f(|s| s.backproject_ms),
        icp_ms: f(|s| s.icp_ms),
        filter_ms: f(|s| s.filter_ms),
        fusion_ms: f(|s| s.fusion_ms),
        segmentation_ms: f(|s| s.segmentation_ms),
        obb_ms: f(|s| s.obb_ms),
        detector_ms: f(|s| s.detector_ms),
        grasp_ms: f(|s| s.grasp_ms),
        association_ms: f(|s| s.association_ms),
        total_ms: f(|s| s.total_ms),
    }
}
