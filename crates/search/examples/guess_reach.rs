//! Which of a scene's guess cells the robot could ever see whole: for every
//! usable cell, a target-sized box standing there, whose 8 cells must each
//! show in some configuration's view (what the declaring rule needs), checked
//! against the furniture alone, and against the furniture and every object of
//! the scene file (the truth: a diagnostic of the scene, not of a belief).
//!
//! `cargo run --release -p search --example guess_reach -- SCENE...`

use search::guess_grid::GuessGrid;
use world::Scene;
use world::visibility::{Occluders, visible_cells};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!(
        "| scene | usable cells | never seen whole (furniture alone) | not seen whole with every object in place | seen whole only once objects are removed |"
    );
    println!("|---|---:|---:|---:|---:|");
    for name in std::env::args().skip(1) {
        let scene = Scene::load(&name)?;
        let grid = GuessGrid::for_scene(&scene)?;
        let views = scene.robot.all_views();
        let occ = Occluders::from_scene(&scene);
        let boxes: Vec<_> = scene.objects.iter().map(|o| o.obox).collect();
        let all = if boxes.len() >= 64 {
            u64::MAX
        } else {
            (1u64 << boxes.len()) - 1
        };
        let size = [
            scene.target_size.x,
            scene.target_size.y,
            scene.target_size.z,
        ];
        let (mut usable, mut never, mut blocked) = (0usize, 0usize, 0usize);
        for c in 0..grid.len() {
            if !grid.usable[c] {
                continue;
            }
            usable += 1;
            let b = grid.guess_box(c, size);
            // Every one of the box's 8 cells in some view: what the declaring
            // rule (the n_odds smallest log-odds) needs.
            let seen = |active: u64| {
                views.iter().fold(0u8, |m, v| {
                    m | visible_cells(v, &b, &occ, &boxes, active, usize::MAX)
                }) == u8::MAX
            };
            if !seen(0) {
                never += 1;
            } else if !seen(all) {
                blocked += 1;
            }
        }
        let pct = |n: usize| 100.0 * n as f64 / usable.max(1) as f64;
        println!(
            "| {} | {usable} | {never} ({:.1} %) | {} ({:.1} %) | {blocked} ({:.1} %) |",
            scene.name,
            pct(never),
            never + blocked,
            pct(never + blocked),
            pct(blocked)
        );
    }
    Ok(())
}
