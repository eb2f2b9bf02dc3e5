//! `gpomcp eval view`: one view of a scene through a fresh pipeline, its
//! reports printed beside the truth, the point counts of the filtered and
//! fused clouds, and how many of them lie in the target's box.

use serde_json::json;

use super::harness::{Harness, frame_lines};
use super::output::OutArgs;
use super::{PipelineArgs, Report};

#[derive(clap::Args)]
pub struct ViewArgs {
    /// The scene (built-in name or TOML path).
    #[arg(long, default_value = "hidden_2")]
    pub scene: String,
    /// The configuration: waypoint, head preset and lift preset indices.
    #[arg(long, value_name = "W,H,L", default_value = "2,1,0")]
    pub view: String,
    /// Seed of the robot and the pipeline.
    #[arg(long, default_value_t = 5)]
    pub seed: u64,
    /// Print the frame's ICP debug record.
    #[arg(long)]
    pub icp_debug: bool,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub out: OutArgs,
}

/// `W,H,L` as indices within the scene's waypoints, heads and lifts, else an
/// error naming `--view` and the ranges.
fn parse_view(s: &str, scene: &world::Scene) -> anyhow::Result<(usize, usize, usize)> {
    let r = &scene.robot;
    let (nw, nh, nl) = (r.waypoints.len(), r.heads.len(), r.lifts.len());
    let bad = || {
        anyhow::anyhow!(
            "--view '{s}': expected W,H,L (waypoint 0..{nw}, head 0..{nh}, lift 0..{nl} on scene {})",
            scene.name
        )
    };
    let v: Vec<usize> = s
        .split(',')
        .map(|x| x.trim().parse::<usize>().map_err(|_| bad()))
        .collect::<anyhow::Result<_>>()?;
    let [w, h, l] = v[..] else {
        return Err(bad());
    };
    if w >= nw || h >= nh || l >= nl {
        return Err(bad());
    }
    Ok((w, h, l))
}

pub fn run(a: ViewArgs) -> anyhow::Result<()> {
    let scene = crate::settings::load_scene(&a.scene)?;
    let (w, hd, l) = parse_view(&a.view, &scene)?;
    let overrides = a.pipeline.resolve()?;
    let report = Report::create("view", &a.out)?;
    let mut h = Harness::new(scene, a.seed, overrides.config(a.seed))?;
    if a.icp_debug {
        h.icp_debug = Some(Vec::new());
    }
    h.robot.conf.waypoint = w;
    h.robot.conf.head = hd;
    h.robot.conf.lift = l;
    h.step(None)?;
    let e = &h.frames[0];
    report.line(frame_lines(0, e, &h.scene).join("\n"));
    if let Some(d) = h.icp_debug.as_ref().and_then(|d| d.first()) {
        report.line(d);
    }
    let d = h.perc.pipeline().debug();
    let clusters = d.labels.iter().filter(|&&l| l != usize::MAX).count();
    report.line(format!(
        "filtered points {} fused {} clusters {clusters}",
        d.filtered.points.len(),
        d.fused.points.len(),
    ));
    let t = h.scene.objects[h.scene.target].obox;
    let near = |pts: &[nalgebra::Point3<f32>]| {
        pts.iter()
            .filter(|p| {
                let l = t.to_local(p);
                l.x.abs() <= t.half.x + 0.01
                    && l.y.abs() <= t.half.y + 0.01
                    && l.z.abs() <= t.half.z + 0.01
            })
            .count()
    };
    let target_points = [
        near(&d.frame.points),
        near(&d.filtered.points),
        near(&d.fused.points),
    ];
    report.line(format!(
        "target-box points: frame {} filtered {} fused {}",
        target_points[0], target_points[1], target_points[2]
    ));
    let name = |i: Option<usize>| i.map(|i| h.scene.objects[i].name.clone());
    let reports: Vec<_> = e
        .reports
        .iter()
        .zip(&e.boxes)
        .map(|((id, t, v, s, r), b)| {
            json!({
                "id": id, "truth": name(*t), "iou": v, "score": s, "r_move": r,
                "center": [b.center.x, b.center.y, b.center.z],
                "size": [2.0 * b.half.x, 2.0 * b.half.y, 2.0 * b.half.z], "yaw": b.yaw,
            })
        })
        .collect();
    report.finish(&json!({
        "scene": h.scene.name,
        "view": {"waypoint": w, "head": hd, "lift": l},
        "seed": a.seed,
        "pipeline_overrides": overrides.to_json(),
        "pose_error_before": {"cm": e.icp_before.0, "deg": e.icp_before.1},
        "pose_error_after": {"cm": e.icp_after.0, "deg": e.icp_after.1},
        "visible": e.visible.iter().map(|&i| h.scene.objects[i].name.clone()).collect::<Vec<_>>(),
        "reports": reports,
        "filtered_points": d.filtered.points.len(),
        "fused_points": d.fused.points.len(),
        "clustered_points": clusters,
        "target_box_points": {"frame": target_points[0], "filtered": target_points[1], "fused": target_points[2]},
        "ms": e.ms,
    }))?;
    Ok(())
}
