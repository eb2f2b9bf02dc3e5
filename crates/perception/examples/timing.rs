//! `cargo run --release -p perception --example timing [frames]`: median
//! ms per stage on synthetic 320x240 and 640x480 frames, then the four ICP
//! variants at 320x240. Run with `RAYON_NUM_THREADS=1` (kornia's SIFT
//! matcher uses rayon) and `taskset -c 0` for the one-core figure.

use perception::timing::time_synthetic;
use perception::{IcpDof, IcpMetric, PipelineConfig};

fn main() {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(15);
    for (w, h) in [(320, 240), (640, 480)] {
        match time_synthetic(w, h, frames, PipelineConfig::default()) {
            Ok(r) => println!(
                "{}x{} ({} frames, {} points/frame): {:#?}",
                r.width, r.height, r.frames, r.points_per_frame, r.median
            ),
            Err(e) => eprintln!("{w}x{h}: {e}"),
        }
    }
    for dof in [IcpDof::Planar, IcpDof::Full] {
        for metric in [IcpMetric::PointToPoint, IcpMetric::PointToPlane] {
            let mut cfg = PipelineConfig::default();
            cfg.icp.dof = dof;
            cfg.icp.metric = metric;
            if let Ok(r) = time_synthetic(320, 240, frames, cfg) {
                println!(
                    "icp {dof:?} {metric:?}: icp {:.1} ms, total {:.1} ms",
                    r.median.icp_ms, r.median.total_ms
                );
            }
        }
    }
}
