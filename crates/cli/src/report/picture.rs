//! One step's top-down picture: the room, the guess grid as a heat map, the
//! known objects coloured by their share of the target belief, the true
//! target named, the robot and its camera frustum, and two caption lines.

use std::path::Path;

use nalgebra::{Point3, Vector3};
use search::episode::{EpisodeConfig, StepView};
use search::state::Target;
use world::{OBox, TopDown, View};

use crate::lines::top_beliefs;

/// Draws `view` at `px_per_m` and saves it as a PNG at `path`.
pub fn draw_step(
    view: &StepView,
    cfg: &EpisodeConfig,
    px_per_m: f32,
    path: &Path,
) -> anyhow::Result<()> {
    let mut td = TopDown::new(view.scene, px_per_m);
    td.draw_scene(view.scene)?;
    draw_guess_grid(&mut td, view, cfg.grid_resolution.max(0.005))?;
    draw_known_objects(&mut td, view)?;
    draw_true_target(&mut td, view, px_per_m)?;
    draw_robot(&mut td, view)?;
    draw_captions(&mut td, view, px_per_m)?;
    td.save_png(path)?;
    Ok(())
}

/// The guess grid's probability. Stacked surfaces share a column, so the
/// cells are summed per (x, y) bin of size `res`, then normalised to the
/// largest column for display.
fn draw_guess_grid(td: &mut TopDown, view: &StepView, res: f32) -> anyhow::Result<()> {
    let mut bins: rustc_hash::FxHashMap<(i32, i32), f64> = Default::default();
    for (c, cell) in view.grid.grid.cells.iter().enumerate() {
        let p = view.grid.probability(c);
        if p > 0.0 && p.is_finite() {
            *bins
                .entry((
                    (cell.center.x / res).round() as i32,
                    (cell.center.y / res).round() as i32,
                ))
                .or_default() += p;
        }
    }
    let max = bins.values().copied().fold(0.0f64, f64::max);
    if max > 0.0 {
        let mut heat: Vec<(Point3<f32>, f32)> = bins
            .iter()
            .map(|(&(ix, iy), &p)| {
                (
                    Point3::new(ix as f32 * res, iy as f32 * res, 0.0),
                    (p / max) as f32,
                )
            })
            .collect();
        heat.sort_by(|a, b| a.1.total_cmp(&b.1));
        td.draw_heat(&heat, res)?;
    }
    Ok(())
}

/// Detected objects, coloured by their belief share of being the target.
fn draw_known_objects(td: &mut TopDown, view: &StepView) -> anyhow::Result<()> {
    for (i, k) in view.known.objects.iter().enumerate() {
        let share = view.belief.target_share(Target::Object(i as u8));
        let (rgb, label) = if k.removed {
            ([170, 170, 170], format!("o{i} removed"))
        } else if k.obstacle {
            ([120, 120, 160], format!("o{i} {share:.2} obst."))
        } else {
            (share_color(share), format!("o{i} {share:.2}"))
        };
        td.draw_box(&k.obox, rgb, Some(&label))?;
    }
    Ok(())
}

/// The true target, named (the picture is for a person; the planner never sees it).
fn draw_true_target(td: &mut TopDown, view: &StepView, px_per_m: f32) -> anyhow::Result<()> {
    let scene = view.scene;
    if let Some(t) = scene.objects.get(scene.target) {
        td.draw_text(
            t.obox.center.x - t.obox.half.x,
            t.obox.center.y - t.obox.half.y.max(t.obox.half.x) - 0.05,
            "TARGET",
            (0.12 * px_per_m as f64).max(10.0),
        )?;
    }
    Ok(())
}

/// The robot (a 0.35 m square at its waypoint) and the camera's frustum.
fn draw_robot(td: &mut TopDown, view: &StepView) -> anyhow::Result<()> {
    let scene = view.scene;
    let conf = view.frame.conf;
    if let Some(w) = scene.robot.waypoints.get(conf.waypoint as usize) {
        td.draw_box(
            &OBox::new(
                Point3::new(w.x, w.y, 0.5),
                w.yaw,
                Vector3::new(0.35, 0.35, 1.0),
            ),
            [60, 60, 60],
            Some("robot"),
        )?;
    }
    let pose = view
        .frame
        .truth
        .as_ref()
        .map(|t| t.camera_pose)
        .unwrap_or(view.frame.believed_camera);
    td.draw_frustum(&View::new(pose, &scene.robot.intrinsics()), [230, 130, 0])?;
    Ok(())
}

/// Above the room: the step, its action and configuration; the top four target shares.
fn draw_captions(td: &mut TopDown, view: &StepView, px_per_m: f32) -> anyhow::Result<()> {
    let (scene, conf) = (view.scene, view.frame.conf);
    let fs = (0.1 * px_per_m as f64).clamp(10.0, 20.0);
    let line1 = format!(
        "step {}  {}  r={:.0}  (waypoint {}, lift {}, head {})",
        view.log.step, view.log.action, view.log.reward, conf.waypoint, conf.lift, conf.head
    );
    let line2 = format!(
        "target share: {}",
        top_beliefs(view.log, 4)
            .iter()
            .map(|(n, p)| format!("{n} {p:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    td.draw_text(scene.room.min.x - 0.25, scene.room.max.y + 0.28, &line1, fs)?;
    td.draw_text(
        scene.room.min.x - 0.25,
        scene.room.max.y + 0.28 - 1.2 * fs as f32 / px_per_m,
        &line2,
        fs,
    )?;
    Ok(())
}

/// Blue (0) to red (1).
fn share_color(p: f32) -> [u8; 3] {
    let t = p.clamp(0.0, 1.0);
    let lerp = |a: f32, b: f32| (a + (b - a) * t).round() as u8;
    [lerp(40.0, 230.0), lerp(90.0, 30.0), lerp(230.0, 30.0)]
}
