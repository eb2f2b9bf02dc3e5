//! `gpomcp eval episodes`: gpomcp_m episodes with the point-cloud perception
//! next to the oracle, the same seeds in both arms (docs/results.md,
//! "Sensor model", "Grasp failures"). One line per episode, a table per scene
//! and arm, and on request: why each failed episode failed (`--why`), the
//! reported against predicted seen cells (`--cells`), every frame that shows
//! the target (`--target-frames`) and where the steps go (`--actions`).

use search::belief::Known;
use search::episode::{EpisodeLog, StepLog, StepView};
use serde_json::json;
use world::visibility::{Occluders, visible_cells};
use world::{Intrinsics, OBox, Scene, View};

use super::harness::{
    Seeds, episode, episode_config, episode_perceiver, episode_robot, iou, num, on_target,
};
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
    let mut robot = episode_robot(scene, pointcloud, Seeds::eval(seed));
    let mut perc = episode_perceiver(scene, pointcloud, overrides, Seeds::eval(seed))?;
    let mut lines = Vec::new();
    let mut last: Option<Known> = None;
    let mut counts = CellCounts::new(scene);
    let log = episode(scene, &cfg, &mut robot, perc.as_mut(), &mut |v| {
        last = Some(v.known.clone());
        if (x.cells || x.target_frames) && pointcloud {
            lines.extend(counts.step(v, seed, x.target_frames));
        }
    })?;
    let mut extra = json!({});
    if x.cells && pointcloud {
        lines.push(counts.line(seed));
        extra = counts.json();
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

/// What `--cells` and `--target-frames` count over one point-cloud episode,
/// each step's view against the planner's sensor model and the truth.
struct CellCounts<'a> {
    scene: &'a Scene,
    occ: Occluders,
    intr: Intrinsics,
    /// The true target's box.
    truth: OBox,
    /// Reported vs predicted cells: [target, others] x [both, predicted only, reported only].
    cells: [[usize; 3]; 2],
    missed_by_cell: [usize; 8],
    /// Known objects expected in view but not reported: (target, others).
    unreported: [usize; 2],
    /// Steps showing 2+ cells of the true target, and of those the reported.
    in_view: [usize; 2],
}

impl<'a> CellCounts<'a> {
    fn new(scene: &'a Scene) -> Self {
        Self {
            scene,
            occ: Occluders::from_scene(scene),
            intr: scene.robot.intrinsics(),
            truth: scene.objects[scene.target].obox,
            cells: [[0; 3]; 2],
            missed_by_cell: [0; 8],
            unreported: [0; 2],
            in_view: [0; 2],
        }
    }

    /// Counts one step; the `--target-frames` line when the true target shows.
    fn step(&mut self, v: &StepView, seed: u64, target_frames: bool) -> Option<String> {
        let view = View::new(v.observation.camera_pose, &self.intr);
        let boxes: Vec<OBox> = v.known.objects.iter().map(|k| k.obox).collect();
        let active = world::active_mask(v.known.objects.iter().map(|k| !k.removed));
        self.reported_cells(v, &view, &boxes, active);
        let line = self.target_view(v, &view, seed, target_frames);
        self.unreported_in_view(v, &view, &boxes, active);
        line
    }

    /// Each report's seen cells against the cells the model predicts.
    fn reported_cells(&mut self, v: &StepView, view: &View, boxes: &[OBox], active: u64) {
        for o in &v.observation.objects {
            let predicted = visible_cells(view, &o.obox, &self.occ, boxes, active, o.id);
            let row = if on_target(&o.obox, &self.truth) {
                0
            } else {
                1
            };
            self.cells[row][0] += (predicted & o.seen_cells).count_ones() as usize;
            self.cells[row][1] += (predicted & !o.seen_cells).count_ones() as usize;
            self.cells[row][2] += (!predicted & o.seen_cells).count_ones() as usize;
            for (c, m) in self.missed_by_cell.iter_mut().enumerate() {
                *m += ((predicted & !o.seen_cells) >> c & 1) as usize;
            }
        }
    }

    /// Whether the true target shows (true boxes, removed ones left out) and
    /// perception reported it; the `--target-frames` line when it shows.
    fn target_view(
        &mut self,
        v: &StepView,
        view: &View,
        seed: u64,
        target_frames: bool,
    ) -> Option<String> {
        let truth = &self.truth;
        let removed: Vec<&OBox> = v
            .known
            .objects
            .iter()
            .filter(|k| k.removed)
            .map(|k| &k.obox)
            .collect();
        let others: Vec<OBox> = self
            .scene
            .objects
            .iter()
            .map(|o| o.obox)
            .filter(|b| !removed.iter().any(|r| (r.center - b.center).norm() < 0.1))
            .collect();
        let t = others
            .iter()
            .position(|b| (b.center - truth.center).norm() < 1e-4)
            .unwrap_or(usize::MAX);
        let shown = visible_cells(view, truth, &self.occ, &others, world::ALL, t);
        let reported = v
            .observation
            .objects
            .iter()
            .any(|o| on_target(&o.obox, truth));
        if shown.count_ones() >= 2 {
            self.in_view[0] += 1;
            self.in_view[1] += usize::from(reported);
        }
        (shown != 0 && target_frames).then(|| {
            format!(
                "  tgtview {} seed {seed} px {:.0} cells {} reported {}",
                self.scene.name,
                view.apparent_pixels(truth),
                shown.count_ones(),
                u8::from(reported)
            )
        })
    }

    /// Known objects the model expects in view that perception did not report.
    fn unreported_in_view(&mut self, v: &StepView, view: &View, boxes: &[OBox], active: u64) {
        for (i, k) in v.known.objects.iter().enumerate() {
            if k.removed || v.observation.objects.iter().any(|o| o.id == i) {
                continue;
            }
            let predicted = visible_cells(view, &k.obox, &self.occ, boxes, active, i);
            if predicted != 0 {
                let row = usize::from(!on_target(&k.obox, &self.truth));
                self.unreported[row] += 1;
            }
        }
    }

    /// The `--cells` line.
    fn line(&self, seed: u64) -> String {
        let (cells, missed_by_cell, unreported, in_view) = (
            &self.cells,
            &self.missed_by_cell,
            &self.unreported,
            &self.in_view,
        );
        format!(
            "  cells {} seed {seed}: target both/predicted only/reported only {:?}, others {:?}; predicted only per cell {missed_by_cell:?}; unreported in view (target, others) {unreported:?}; true target in view (2+ cells) / reported {in_view:?}",
            self.scene.name, cells[0], cells[1]
        )
    }

    /// The `--cells` numbers.
    fn json(&self) -> serde_json::Value {
        json!({
            "cells_target": self.cells[0], "cells_others": self.cells[1],
            "predicted_only_per_cell": self.missed_by_cell,
            "unreported_in_view": self.unreported,
            "target_in_view_reported": self.in_view,
        })
    }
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
    let arms = arms(&a);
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
    let results = super::run_jobs(&pool, &jobs, "episodes", |&(i, pc, seed)| {
        run_one(
            &scenes[i],
            pc,
            a.sims,
            seed,
            a.min_cells_seen,
            &overrides,
            extras,
        )
    });
    let mut logs: Vec<(usize, bool, u64, EpisodeLog)> = Vec::new();
    let mut episodes = Vec::new();
    for (&(i, pc, seed), r) in jobs.iter().zip(results) {
        let (l, lines, extra) = r?;
        let s = &scenes[i].name;
        report.line(episode_line(s, pc, seed, &l));
        report.lines(lines);
        episodes.push(episode_json(s, pc, seed, &l, &extra));
        logs.push((i, pc, seed, l));
    }
    let rows = summary_table(&report, &scenes, arms, &logs, a.actions);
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

/// The arms run: the point cloud (true) and the oracle (false).
fn arms(a: &EpisodesArgs) -> &'static [bool] {
    if a.no_oracle {
        &[true]
    } else if a.only_oracle {
        &[false]
    } else {
        &[false, true]
    }
}

/// One episode's line.
fn episode_line(scene: &str, pc: bool, seed: u64, l: &EpisodeLog) -> String {
    format!(
        "{scene} {} seed {seed}: success {} steps {} return {:.0} objects {} err {:?}",
        arm(pc),
        l.success,
        l.n_steps,
        l.discounted_return,
        l.objects_detected,
        l.error
    )
}

/// One episode's numbers, with `extra` (`--cells`, `--why`) added.
fn episode_json(
    scene: &str,
    pc: bool,
    seed: u64,
    l: &EpisodeLog,
    extra: &serde_json::Value,
) -> serde_json::Value {
    let mut e = json!({
        "scene": scene, "perception": arm(pc), "seed": seed,
        "success": l.success, "steps": l.n_steps,
        "discounted_return": num(l.discounted_return),
        "objects_detected": l.objects_detected,
        "declared": l.declared, "error": l.error,
    });
    if let (Some(e), Some(x)) = (e.as_object_mut(), extra.as_object()) {
        e.extend(x.clone());
    }
    e
}

/// The table, a row per scene and arm (with `--actions`, where the steps
/// went after each row), and its rows' numbers.
fn summary_table(
    report: &Report,
    scenes: &[Scene],
    arms: &[bool],
    logs: &[(usize, bool, u64, EpisodeLog)],
    actions: bool,
) -> Vec<serde_json::Value> {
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
            let mut row = summary_row(report, &s.name, pc, &v);
            if actions {
                action_lines(report, &s.name, pc, &v, &mut row);
            }
            rows.push(row);
        }
    }
    rows
}

/// One scene and arm's row: successes, mean steps, return and objects detected.
fn summary_row(report: &Report, scene: &str, pc: bool, v: &[&EpisodeLog]) -> serde_json::Value {
    let n = v.len().max(1) as f64;
    let successes = v.iter().filter(|l| l.success).count();
    let steps = v.iter().map(|l| l.n_steps as f64).sum::<f64>() / n;
    let ret = v.iter().map(|l| l.discounted_return).sum::<f64>() / n;
    let objects = v.iter().map(|l| l.objects_detected as f64).sum::<f64>() / n;
    report.line(format!(
        "| {scene} | {} | {successes}/{} | {steps:.1} | {ret:.0} | {objects:.1} |",
        arm(pc),
        v.len(),
    ));
    json!({
        "scene": scene, "perception": arm(pc), "episodes": v.len(),
        "successes": successes, "mean_steps": steps, "mean_return": num(ret),
        "mean_objects_detected": objects,
    })
}

/// `--actions` for one scene and arm: mean actions of each kind per episode
/// and the median first step with a target-like report (score > 0.5),
/// printed and added to `row`.
fn action_lines(
    report: &Report,
    scene: &str,
    pc: bool,
    v: &[&EpisodeLog],
    row: &mut serde_json::Value,
) {
    let kinds = action_counts(v);
    report.line(format!(
        "  actions {scene} {}: base {:.1} lift {:.1} head {:.1} remove {:.1} (failed {:.1}) declare {:.1} (refused {:.1})",
        arm(pc),
        kinds[0].1,
        kinds[1].1,
        kinds[2].1,
        kinds[3].1,
        kinds[4].1,
        kinds[5].1,
        kinds[6].1,
    ));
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

/// Mean actions of each kind per episode (failed removes and refused
/// declarations also on their own).
fn action_counts(v: &[&EpisodeLog]) -> [(&'static str, f64); 7] {
    let n = v.len().max(1) as f64;
    let count = |f: &dyn Fn(&StepLog) -> bool| {
        v.iter()
            .map(|l| l.steps.iter().filter(|s| f(s)).count())
            .sum::<usize>() as f64
            / n
    };
    [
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
            count(&|s| s.action.starts_with("declare") && s.reward < 0.0 && s.reward > -1000.0),
        ),
    ]
}
