//! `cargo run --release -p perception --example timing [frames]`: median
//! ms per stage on synthetic 320x240 and 640x480 frames. Run with
//! `RAYON_NUM_THREADS=1` for the one-core figure (kornia's SIFT matcher uses rayon).

use perception::PipelineConfig;
use perception::timing::time_synthetic;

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
}
