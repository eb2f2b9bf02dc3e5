//! `gpomcp eval episodes`: gpomcp_m episodes with the point-cloud perception
//! next to the oracle, the same seeds in both arms (docs/results.md,
//! "Sensor model", "Grasp failures"). One line per episode, a table per scene
//! and arm, and on request: why each failed episode failed (`--why`), the
//! reported against predicted seen cells (`--cells`), every frame that shows
//! the target (`--target-frames`) and where the steps go (`--actions`).

use anyhow::Context;
use rayon::prelude::*;
use search::belief::Known;
use search::episode::{EpisodeConfig, EpisodeLog, PlannerKind, StepLog, run_episode};
use search::perceive::{OracleNoise, OraclePerception, Perceiver};
use search::pointcloud::PointCloudPerception;
use search::sim::{LocalizationNoise, SimRobot};
use serde_json::json;
use world::{OBox, Scene};

use super::harness::{iou, on_target};
use super::output::OutArgs;
use super::{PipelineArgs, PipelineOverrides, Report};

#[derive(clap::Args)]
pub struct EpisodesArgs {
    /// Scenes (names, groups `hidden`, `objects`, `sweep`, `kinds`, or TOML paths).
    #[arg(long, value_delimiter = ',', default_value = "hidden")]
    pub scenes: Vec<String>,
    /// Episodes per scene and arm, seeds `--first-seed`, `--first-seed` + 1, ...
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// The first episode seed.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Simulations per step.
    #[arg(long, default_value_t = 1000)]
    pub sims: u64,
    /// Only the point-cloud arm.
    #[arg(long, conflicts_with = "only_oracle")]
    pub no_oracle: bool,
    /// Only the oracle arm.
    #[arg(long)]
    pub only_oracle: bool,
    /// One line per failed episode on why: the ids covering the target, failed grasps, how it ended.
    #[arg(long)]
    pub why: bool,
    /// Per point-cloud episode: reported against predicted seen cells, unreported objects in view.
    #[arg(long)]
    pub cells: bool,
    /// Every frame that shows the true target: its apparent size, cells, and whether it was reported.
    #[arg(long)]
    pub target_frames: bool,
    /// Mean actions of each kind per episode, and the first step with a target-like report.
    #[arg(long)]
    pub actions: bool,
    /// The planner's rule for a view seeing an object (default: 3 with the point cloud, the planner's with the oracle).
    #[arg(long)]
    pub min_cells_seen: Option<u32>,
    /// Episodes run at once (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub out: OutArgs,
}

/// What `--cells` and `--target-frames` ask of an episode.
#[derive(Clone, Copy, Default)]
pub struct Extras {
    pub cells: bool,
    pub target_frames: bool,
    pub why: bool,
}

/// The gpomcp_m configuration of the harness: `sims` per step, 1000
/// particles, the scene's overrides, and the planner's sensor model for the
/// perception in use (`min_cells_seen` overrides it).
pub fn episode_config(
    scene: &Scene,
    sims: u64,
    seed: u64,
    pointcloud: bool,
    min_cells_seen: Option<u32>,
) -> anyhow::Result<EpisodeConfig> {
    let mut cfg = EpisodeConfig {
        planner: PlannerKind::GpomcpM,
        sims,
        particles: 1000,
        seed,
        ..Default::default()
    }
    .with_scene_overrides(scene);
    if pointcloud {
        cfg.params.min_cells_seen = search::pointcloud::MIN_CELLS_SEEN;
    }
    if let Some(k) = min_cells_seen {
        cfg.params.min_cells_seen = k;
    }
    search::params::check_limits(&cfg, scene)
        .map_err(|e| anyhow::anyhow!("invalid settings for scene {}: {e}", scene.name))?;
    Ok(cfg)
}

/// The perceiver of an arm: the point cloud (pipeline `seed`) or the oracle.
pub fn perceiver(
    scene: &Scene,
    pointcloud: bool,
    overrides: &PipelineOverrides,
    seed: u64,
) -> anyhow::Result<Box<dyn Perceiver>> {
    Ok(if pointcloud {
        Box::new(
            PointCloudPerception::with_config(scene, overrides.config(seed))
                .with_context(|| format!("point-cloud perception for scene '{}'", scene.name))?,
        )
    } else {
        Box::new(OraclePerception::new(
            scene.clone(),
            OracleNoise::default(),
            seed,
        ))
    })
}

fn arm(pointcloud: bool) -> &'static str {
    if pointcloud { "pointcloud" } else { "oracle" }
}

/// One episode: its log, and the lines `--cells`, `--target-frames` and `--why` print.
#[allow(clippy::too_many_arguments)]
fn run_one(
    scene: &Scene,
    pointcloud: bool,
    sims: u64,
    seed: u64,
    min_cells_seen: Option<u32>,
    overrides: &PipelineOverrides,
    x: Extras,
) -> anyhow::Result<(EpisodeLog, Vec<String>, serde_json::Value)> {
    let cfg = episode_config(scene, sims, seed, pointcloud, min_cells_seen)?;
    let mut robot = SimRobot::new(
        scene.clone(),
        LocalizationNoise::default(),
        pointcloud,
        seed ^ 1,
    );
    let mut perc = perceiver(scene, pointcloud, overrides, seed ^ 2)?;
    let mut lines = Vec::new();
    let mut last: Option<Known> = None;
    // reported vs predicted cells: [target, others] x [both, predicted only, reported only]
    let mut cells = [[0usize; 3]; 2];
    let mut missed_by_cell = [0usize; 8];
    let mut unreported = [0usize; 2];
    let mut in_view = [0usize; 2];
    let occ = world::visibility::Occluders::from_scene(scene);
    let intr = scene.robot.intrinsics();
    let truth = scene.objects[scene.target].obox;
    let log = run_episode(scene, &cfg, &mut robot, perc.as_mut(), &mut |v| {
        last = Some(v.known.clone());
        if !(x.cells || x.target_frames) || !pointcloud {
            return;
        }
        let view = world::View::new(v.observation.camera_pose, &intr);
        let boxes: Vec<OBox> = v.known.objects.iter().map(|k| k.obox).collect();
        let active = world::active_mask(v.known.objects.iter().map(|k| !k.removed));
        for o in &v.observation.objects {
            let predicted =
                world::visibility::visible_cells(&view, &o.obox, &occ, &boxes, active, o.id);
            let row = if on_target(&o.obox, &truth) { 0 } else { 1 };
            cells[row][0] += (predicted & o.seen_cells).count_ones() as usize;
            cells[row][1] += (predicted & !o.seen_cells).count_ones() as usize;
            cells[row][2] += (!predicted & o.seen_cells).count_ones() as usize;
            for (c, m) in missed_by_cell.iter_mut().enumerate() {
                *m += ((predicted & !o.seen_cells) >> c & 1) as usize;
            }
        }
        // frames in which the true target shows (true boxes, removed ones left out)
        // and whether perception reported it
        {
            let removed: Vec<&OBox> = v
                .known
                .objects
                .iter()
                .filter(|k| k.removed)
                .map(|k| &k.obox)
                .collect();
            let others: Vec<OBox> = scene
                .objects
                .iter()
                .map(|o| o.obox)
                .filter(|b| !removed.iter().any(|r| (r.center - b.center).norm() < 0.1))
                .collect();
            let t = others
                .iter()
                .position(|b| (b.center - truth.center).norm() < 1e-4)
                .unwrap_or(usize::MAX);
            let shown =
                world::visibility::visible_cells(&view, &truth, &occ, &others, world::ALL, t);
            let reported = v
                .observation
                .objects
                .iter()
                .any(|o| on_target(&o.obox, &truth));
            if shown.count_ones() >= 2 {
                in_view[0] += 1;
                in_view[1] += usize::from(reported);
            }
            if shown != 0 && x.target_frames {
                lines.push(format!(
                    "  tgtview {} seed {seed} px {:.0} cells {} reported {}",
                    scene.name,
                    view.apparent_pixels(&truth),
                    shown.count_ones(),
                    u8::from(reported)
                ));
            }
        }
        // known objects the model expects in view that perception did not report
        for (i, k) in v.known.objects.iter().enumerate() {
            if k.removed || v.observation.objects.iter().any(|o| o.id == i) {
                continue;
            }
            let predicted =
                world::visibility::visible_cells(&view, &k.obox, &occ, &boxes, active, i);
            if predicted != 0 {
                let row = usize::from(!on_target(&k.obox, &truth));
                unreported[row] += 1;
            }
        }
    })
    .with_context(|| format!("episode on scene '{}' could not start", scene.name))?;
    let mut extra = json!({});
    if x.cells && pointcloud {
        lines.push(format!(
            "  cells {} seed {seed}: target both/predicted only/reported only {:?}, others {:?}; predicted only per cell {missed_by_cell:?}; unreported in view (target, others) {unreported:?}; true target in view (2+ cells) / reported {in_view:?}",
            scene.name, cells[0], cells[1]
        ));
        extra = json!({
            "cells_target": cells[0], "cells_others": cells[1],
            "predicted_only_per_cell": missed_by_cell,
            "unreported_in_view": unreported,
            "target_in_view_reported": in_view,
        });
    }
    if x.why && !log.success {
        let why = why_failed(scene, last.as_ref(), &log);
        lines.push(format!(
            "  why {} {} seed {seed}: {why}",
            scene.name,
            arm(pointcloud)
        ));
        extra["why"] = json!(why);
    }
    Ok((log, lines, extra))
}

/// One line on why an episode failed: the ids that cover the true target, their
/// state, failed grasps, how the episode ended.
pub fn why_failed(scene: &Scene, known: Option<&Known>, log: &EpisodeLog) -> String {
    let Some(known) = known else {
        return "no step".into();
    };
    let truth = &scene.objects[scene.target].obox;
    let covers = |b: &OBox| {
        let l = truth.to_local(&b.center);
        iou(b, truth) > 0.2
            || (l.x.abs() <= truth.half.x + 0.03
                && l.y.abs() <= truth.half.y + 0.03
                && l.z.abs() <= truth.half.z + 0.03)
    };
    let tgt: Vec<String> = known
        .objects
        .iter()
        .enumerate()
        .filter(|(_, k)| covers(&k.obox))
        .map(|(i, k)| {
            let mut lo = k.log_odds;
            lo.sort_by(f32::total_cmp);
            format!(
                "k{i}{} lo[min {:.1} 2nd {:.1} max {:.1}] n{}",
                if k.obstacle { "O" } else { "" },
                lo[0],
                lo[1],
                lo[7],
                k.reports
            )
        })
        .collect();
    // the scene object a known box overlaps most
    let nearest_name = |b: &OBox| {
        scene
            .objects
            .iter()
            .max_by(|x, y| iou(&x.obox, b).total_cmp(&iou(&y.obox, b)))
            .map_or("?", |o| o.name.as_str())
    };
    let failed_grasps: Vec<String> = known
        .objects
        .iter()
        .enumerate()
        .filter(|(_, k)| k.failed_grasps > 0)
        .map(|(i, k)| format!("k{i}={}", nearest_name(&k.obox)))
        .collect();
    let removes = log
        .steps
        .iter()
        .filter(|s| s.action.starts_with("remove"))
        .count();
    let all: Vec<String> = known
        .objects
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let s = k.obox.half * 2.0;
            format!(
                "k{i}={}[{:.2}x{:.2}x{:.2}] g{:x} m{:.1}{}",
                nearest_name(&k.obox),
                s.x,
                s.y,
                s.z,
                k.grasp_from,
                k.r_move,
                if k.removed { "R" } else { "" }
            )
        })
        .collect();
    format!(
        "target ids {tgt:?}; failed grasps {failed_grasps:?}; {removes} removes; declared {:?}; steps {}; objects {}; known {all:?}",
        log.declared, log.n_steps, log.objects_detected
    )
}

pub fn run(a: EpisodesArgs) -> anyhow::Result<()> {
    super::check_seeds(a.seeds)?;
    super::check_sims(a.sims)?;
    super::check_min_cells(a.min_cells_seen)?;
    let scenes = super::load_scenes(&a.scenes)?;
    let overrides = a.pipeline.resolve()?;
    let pool = super::pool(a.jobs)?;
    let arms: &[bool] = if a.no_oracle {
        &[true]
    } else if a.only_oracle {
        &[false]
    } else {
        &[false, true]
    };
    let extras = Extras {
        cells: a.cells,
        target_frames: a.target_frames,
        why: a.why,
    };
    let report = Report::create("episodes", &a.out)?;
    let jobs: Vec<(usize, bool, u64)> = (0..scenes.len())
        .flat_map(|i| {
            arms.iter()
                .flat_map(move |&pc| (0..a.seeds).map(move |k| (i, pc, a.first_seed + k)))
        })
        .collect();
    let bar = super::progress(jobs.len(), "episodes");
    let results: Vec<anyhow::Result<(EpisodeLog, Vec<String>, serde_json::Value)>> =
        pool.install(|| {
            jobs.par_iter()
                .map(|&(i, pc, seed)| {
                    let r = run_one(
                        &scenes[i],
                        pc,
                        a.sims,
                        seed,
                        a.min_cells_seen,
                        &overrides,
                        extras,
                    );
                    bar.inc(1);
                    r
                })
                .collect()
        });
    bar.finish_and_clear();
    let mut logs: Vec<(usize, bool, u64, EpisodeLog)> = Vec::new();
    let mut episodes = Vec::new();
    for (&(i, pc, seed), r) in jobs.iter().zip(results) {
        let (l, lines, extra) = r?;
        let s = &scenes[i].name;
        report.line(format!(
            "{s} {} seed {seed}: success {} steps {} return {:.0} objects {} err {:?}",
            arm(pc),
            l.success,
            l.n_steps,
            l.discounted_return,
            l.objects_detected,
            l.error
        ));
        for line in lines {
            report.line(line);
        }
        let mut e = json!({
            "scene": s, "perception": arm(pc), "seed": seed,
            "success": l.success, "steps": l.n_steps,
            "discounted_return": super::harness::num(l.discounted_return),
            "objects_detected": l.objects_detected,
            "declared": l.declared, "error": l.error,
        });
        if let (Some(e), Some(x)) = (e.as_object_mut(), extra.as_object()) {
            e.extend(x.clone());
        }
        episodes.push(e);
        logs.push((i, pc, seed, l));
    }
    report.line(
        "| scene | perception | success | mean steps | mean return | objects detected (mean) |\n|---|---|---|---|---|---|",
    );
    let mut rows = Vec::new();
    for (i, s) in scenes.iter().enumerate() {
        for &pc in arms {
            let v: Vec<&EpisodeLog> = logs
                .iter()
                .filter(|(x, p, _, _)| *x == i && *p == pc)
                .map(|(_, _, _, l)| l)
                .collect();
            let n = v.len().max(1) as f64;
            let successes = v.iter().filter(|l| l.success).count();
            let steps = v.iter().map(|l| l.n_steps as f64).sum::<f64>() / n;
            let ret = v.iter().map(|l| l.discounted_return).sum::<f64>() / n;
            let objects = v.iter().map(|l| l.objects_detected as f64).sum::<f64>() / n;
            report.line(format!(
                "| {} | {} | {successes}/{} | {steps:.1} | {ret:.0} | {objects:.1} |",
                s.name,
                arm(pc),
                v.len(),
            ));
            let mut row = json!({
                "scene": s.name, "perception": arm(pc), "episodes": v.len(),
                "successes": successes, "mean_steps": steps, "mean_return": super::harness::num(ret),
                "mean_objects_detected": objects,
            });
            if a.actions {
                let count = |f: &dyn Fn(&StepLog) -> bool| {
                    v.iter()
                        .map(|l| l.steps.iter().filter(|s| f(s)).count())
                        .sum::<usize>() as f64
                        / n
                };
                let kinds = [
                    ("base", count(&|s| s.action.starts_with("move_base"))),
                    ("lift", count(&|s| s.action.starts_with("move_lift"))),
                    ("head", count(&|s| s.action.starts_with("move_head"))),
                    ("remove", count(&|s| s.action.starts_with("remove"))),
                    (
                        "remove_failed",
                        count(&|s| s.action.starts_with("remove") && s.removed == Some(false)),
                    ),
                    ("declare", count(&|s| s.action.starts_with("declare"))),
                    (
                        "declare_refused",
                        count(&|s| {
                            s.action.starts_with("declare") && s.reward < 0.0 && s.reward > -1000.0
                        }),
                    ),
                ];
                report.line(format!(
                    "  actions {} {}: base {:.1} lift {:.1} head {:.1} remove {:.1} (failed {:.1}) declare {:.1} (refused {:.1})",
                    s.name,
                    arm(pc),
                    kinds[0].1,
                    kinds[1].1,
                    kinds[2].1,
                    kinds[3].1,
                    kinds[4].1,
                    kinds[5].1,
                    kinds[6].1,
                ));
                // first step with a target-like report (score > 0.5)
                let mut first: Vec<u32> = v
                    .iter()
                    .filter_map(|l| {
                        l.steps
                            .iter()
                            .find(|s| s.seen.iter().any(|o| o.score > 0.5))
                            .map(|s| s.step)
                    })
                    .collect();
                first.sort_unstable();
                report.line(format!(
                    "  first target-like report: {} of {} episodes, median step {:?}",
                    first.len(),
                    v.len(),
                    first.get(first.len() / 2)
                ));
                row["actions_per_episode"] = serde_json::Value::Object(
                    kinds
                        .iter()
                        .map(|(k, c)| (k.to_string(), json!(c)))
                        .collect(),
                );
                row["first_target_like_report_median_step"] = json!(first.get(first.len() / 2));
            }
            rows.push(row);
        }
    }
    report.finish(&json!({
        "sims": a.sims,
        "seeds": a.seeds,
        "first_seed": a.first_seed,
        "min_cells_seen": a.min_cells_seen,
        "pipeline_overrides": overrides.to_json(),
        "table": rows,
        "episodes": episodes,
    }))?;
    Ok(())
}
