//! `gpomcp eval tour`: the tour accuracy tables of docs/results.md
//! ("Tour accuracy"). Each scene's standard look-around
//! ([`harness::full_tour`]) through the point-cloud pipeline, every frame
//! scored against the truth: pose error before and after ICP, reports
//! against visible objects, box IoU, centre and size error, track ids,
//! target and distractor scores, move-ability; then detection by apparent
//! size, r_move by true class, and the stage timings.

use std::collections::{BTreeMap, BTreeSet};

use anyhow::Context;
use serde_json::json;
use world::Scene;

use super::harness::{self, Harness, auc, containment, frame_lines, iou, num, quantile};
use super::output::OutArgs;
use super::{PipelineArgs, Report};

#[derive(clap::Args)]
pub struct TourArgs {
    /// Scenes (names, groups `hidden`, `objects`, `sweep`, `kinds`, or TOML paths; default every built-in scene).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Vec<String>,
    /// Tours per scene; tour k uses seed 11 + k for the robot and the pipeline.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Print every frame: pose errors, visible objects, each report beside the truth.
    #[arg(long)]
    pub verbose: bool,
    /// Print each frame's ICP debug record (with --verbose, after the frame).
    #[arg(long)]
    pub icp_debug: bool,
    /// Tours run at once (default: every core); 1 for the stage timings on one core.
    #[arg(long)]
    pub jobs: Option<usize>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub out: OutArgs,
}

/// Everything the tables count, over one or more tours.
#[derive(Default)]
pub struct Acc {
    pub frames: usize,
    icp_b: (Vec<f32>, Vec<f32>),
    icp_a: (Vec<f32>, Vec<f32>),
    visible: usize,
    reported: usize,
    spurious: usize,
    missed: usize,
    iou: Vec<f32>,
    centre_cm: Vec<f32>,
    size_cm: Vec<f32>,
    s_target: Vec<f32>,
    s_other: Vec<f32>,
    rmove_err: Vec<f32>,
    rmove_pairs: Vec<(f32, f32)>,
    ids: usize,
    truth_seen: usize,
    duplicates: usize,
    swaps: usize,
    pub stage: Vec<[f64; 10]>,
    /// Per visible object per frame: (apparent pixels, cells shown, found).
    detect: Vec<(f32, u32, bool)>,
}

impl Acc {
    /// Adds `o`'s counts and values after this one's.
    pub fn extend(&mut self, o: Acc) {
        self.frames += o.frames;
        self.icp_b.0.extend(o.icp_b.0);
        self.icp_b.1.extend(o.icp_b.1);
        self.icp_a.0.extend(o.icp_a.0);
        self.icp_a.1.extend(o.icp_a.1);
        self.visible += o.visible;
        self.reported += o.reported;
        self.spurious += o.spurious;
        self.missed += o.missed;
        self.iou.extend(o.iou);
        self.centre_cm.extend(o.centre_cm);
        self.size_cm.extend(o.size_cm);
        self.s_target.extend(o.s_target);
        self.s_other.extend(o.s_other);
        self.rmove_err.extend(o.rmove_err);
        self.rmove_pairs.extend(o.rmove_pairs);
        self.ids += o.ids;
        self.truth_seen += o.truth_seen;
        self.duplicates += o.duplicates;
        self.swaps += o.swaps;
        self.stage.extend(o.stage);
        self.detect.extend(o.detect);
    }

    /// The counts of a finished tour `h`.
    pub fn of_tour(h: &Harness) -> Acc {
        let mut acc = Acc::default();
        let sc = &h.scene;
        let mut id_truth: BTreeMap<usize, BTreeSet<usize>> = Default::default();
        let mut truth_ids: BTreeMap<usize, BTreeSet<usize>> = Default::default();
        for e in &h.frames {
            acc.frames += 1;
            acc.icp_b.0.push(e.icp_before.0);
            acc.icp_b.1.push(e.icp_before.1);
            acc.icp_a.0.push(e.icp_after.0);
            acc.icp_a.1.push(e.icp_after.1);
            acc.visible += e.visible.len();
            acc.reported += e.reports.len();
            for (&i, &(px, nc)) in e.visible.iter().zip(&e.apparent) {
                let t = &sc.objects[i].obox;
                let found = e
                    .boxes
                    .iter()
                    .any(|b| iou(b, t) > 0.1 || (containment(b, t) > 0.6 && iou(b, t) > 0.0));
                acc.missed += usize::from(!found);
                acc.detect.push((px, nc, found));
            }
            for ((id, t, v, s, r), b) in e.reports.iter().zip(&e.boxes) {
                let Some(t) = t.filter(|_| *v >= 0.1) else {
                    acc.spurious += 1;
                    continue;
                };
                id_truth.entry(*id).or_default().insert(t);
                truth_ids.entry(t).or_default().insert(*id);
                let o = &sc.objects[t];
                acc.iou.push(*v);
                acc.centre_cm
                    .push((b.center - o.obox.center).norm() * 100.0);
                let mut a = [b.half.x, b.half.y, b.half.z].map(|x| 2.0 * x);
                let mut q = [o.obox.half.x, o.obox.half.y, o.obox.half.z].map(|x| 2.0 * x);
                a.sort_by(f32::total_cmp);
                q.sort_by(f32::total_cmp);
                acc.size_cm
                    .extend(a.iter().zip(&q).map(|(x, y)| (x - y).abs() * 100.0));
                if o.is_target {
                    acc.s_target.push(*s)
                } else {
                    acc.s_other.push(*s)
                }
                // graspable from some waypoint (reach and gripper): then its movable, else 0
                let reachable =
                    (0..sc.robot.waypoints.len()).any(|w| sc.robot.can_grasp_from(w, &o.obox));
                let truth_r = if reachable { o.movable } else { 0.0 };
                acc.rmove_err.push((r - truth_r).abs());
                acc.rmove_pairs.push((*r, truth_r));
            }
        }
        acc.ids += h.perc.pipeline().tracker().objects.len();
        acc.truth_seen += truth_ids.len();
        acc.duplicates += truth_ids.values().map(|s| s.len() - 1).sum::<usize>();
        acc.swaps += id_truth.values().filter(|s| s.len() > 1).count();
        for t in &h.perc.timings {
            acc.stage.push([
                t.backproject_ms,
                t.icp_ms,
                t.filter_ms,
                t.fusion_ms,
                t.segmentation_ms,
                t.obb_ms,
                t.detector_ms,
                t.grasp_ms,
                t.association_ms,
                t.total_ms,
            ]);
        }
        acc
    }

    fn right_side(&self) -> f32 {
        let right = self.s_target.iter().filter(|s| **s > 0.5).count()
            + self.s_other.iter().filter(|s| **s < 0.5).count();
        100.0 * right as f32 / (self.s_target.len() + self.s_other.len()).max(1) as f32
    }

    fn rmove_mae(&self) -> f32 {
        self.rmove_err.iter().sum::<f32>() / self.rmove_err.len().max(1) as f32
    }

    /// The table row.
    fn row(&self, name: &str) -> String {
        format!(
            "| {name} | {} | {:.1} / {:.2} ({:.1} / {:.2}) | {:.2} / {:.2} ({:.2} / {:.2}) | {:.1} | {:.1} | {} | {} | {:.2} | {:.1} | {:.1} | {}/{}/{}/{} | {:.2} ({}) | {:.2} ({}) | {:.3} | {:.0}% | {:.2} |",
            self.frames,
            quantile(&self.icp_b.0, 0.5),
            quantile(&self.icp_b.1, 0.5),
            quantile(&self.icp_b.0, 0.9),
            quantile(&self.icp_b.1, 0.9),
            quantile(&self.icp_a.0, 0.5),
            quantile(&self.icp_a.1, 0.5),
            quantile(&self.icp_a.0, 0.9),
            quantile(&self.icp_a.1, 0.9),
            self.visible as f32 / self.frames as f32,
            self.reported as f32 / self.frames as f32,
            self.spurious,
            self.missed,
            quantile(&self.iou, 0.5),
            quantile(&self.centre_cm, 0.5),
            quantile(&self.size_cm, 0.5),
            self.ids,
            self.truth_seen,
            self.duplicates,
            self.swaps,
            quantile(&self.s_target, 0.5),
            self.s_target.len(),
            quantile(&self.s_other, 0.5),
            self.s_other.len(),
            auc(&self.s_target, &self.s_other),
            self.right_side(),
            self.rmove_mae(),
        )
    }

    /// The row's numbers.
    fn json(&self, name: &str) -> serde_json::Value {
        let q = |v: &[f32], p: f32| num(quantile(v, p) as f64);
        json!({
            "scene": name,
            "frames": self.frames,
            "pose_error_before": {"cm_median": q(&self.icp_b.0, 0.5), "deg_median": q(&self.icp_b.1, 0.5), "cm_p90": q(&self.icp_b.0, 0.9), "deg_p90": q(&self.icp_b.1, 0.9)},
            "pose_error_after": {"cm_median": q(&self.icp_a.0, 0.5), "deg_median": q(&self.icp_a.1, 0.5), "cm_p90": q(&self.icp_a.0, 0.9), "deg_p90": q(&self.icp_a.1, 0.9)},
            "visible": self.visible,
            "reported": self.reported,
            "spurious": self.spurious,
            "missed": self.missed,
            "iou_median": q(&self.iou, 0.5),
            "centre_error_cm_median": q(&self.centre_cm, 0.5),
            "size_error_cm_median": q(&self.size_cm, 0.5),
            "ids": self.ids,
            "true_objects_seen": self.truth_seen,
            "duplicates": self.duplicates,
            "swaps": self.swaps,
            "target_score_median": q(&self.s_target, 0.5),
            "target_reports": self.s_target.len(),
            "others_score_median": q(&self.s_other, 0.5),
            "other_reports": self.s_other.len(),
            "roc_area": num(auc(&self.s_target, &self.s_other) as f64),
            "right_side_of_half_pct": num(self.right_side() as f64),
            "r_move_mae": num(self.rmove_mae() as f64),
        })
    }
}

pub const TABLE_HEAD: &str = "| scene | frames | pose err before, median (p90) cm / deg | after ICP | visible/frame | reports/frame | spurious | missed | IoU med | centre err cm | size err cm | ids/true seen/dup/swaps | target score med (n) | others med (n) | ROC area | right side of 0.5 | r_move MAE |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|";

/// Share of visible objects found, by apparent size (pixels) and cells shown:
/// what a resolution limit in the planner's visibility model must match.
fn detection_by_size(d: &[(f32, u32, bool)]) -> (Vec<String>, serde_json::Value) {
    let edges = [
        0.0f32,
        50.0,
        100.0,
        150.0,
        200.0,
        300.0,
        500.0,
        1000.0,
        f32::INFINITY,
    ];
    let mut lines = vec![
        "| apparent pixels | 1-2 cells shown: found / visible | 3+ cells |\n|---|---|---|"
            .to_string(),
    ];
    let mut rows = Vec::new();
    for w in edges.windows(2) {
        let cnt = |few: bool| {
            let v: Vec<bool> = d
                .iter()
                .filter(|(p, c, _)| *p >= w[0] && *p < w[1] && (*c <= 2) == few)
                .map(|x| x.2)
                .collect();
            (v.iter().filter(|x| **x).count(), v.len())
        };
        let cell = |(f, n): (usize, usize)| {
            format!("{f}/{n} ({:.0} %)", 100.0 * f as f32 / n.max(1) as f32)
        };
        let (few, many) = (cnt(true), cnt(false));
        lines.push(format!(
            "| {}-{} | {} | {} |",
            w[0],
            w[1],
            cell(few),
            cell(many)
        ));
        rows.push(json!({
            "pixels_from": w[0],
            "pixels_to": num(w[1] as f64),
            "few_cells": {"found": few.0, "visible": few.1},
            "more_cells": {"found": many.0, "visible": many.1},
        }));
    }
    (lines, serde_json::Value::Array(rows))
}

pub const STAGES: [&str; 10] = [
    "back-projection",
    "ICP",
    "filter",
    "fusion",
    "segmentation",
    "OBB",
    "detector",
    "move-ability",
    "association",
    "total",
];

/// Median, mean, p90 and max of each stage (ms): the lines and the numbers.
pub fn stage_lines(label: &str, st: &[[f64; 10]]) -> (Vec<String>, serde_json::Value) {
    let mut lines = vec![
        format!("time per stage, {label}, {} frames:", st.len()),
        String::new(),
        "| stage | median ms | mean ms | p90 ms | max ms |".into(),
        "|---|---:|---:|---:|---:|".into(),
    ];
    let mut m = serde_json::Map::new();
    for (k, n) in STAGES.iter().enumerate() {
        let mut v: Vec<f64> = st.iter().map(|s| s[k]).collect();
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let med = harness::median_f64(&mut v);
        let p90 = v.get((v.len() * 9) / 10).copied().unwrap_or(f64::NAN);
        let max = v.last().copied().unwrap_or(f64::NAN);
        lines.push(format!(
            "| {n} | {med:.1} | {mean:.1} | {p90:.1} | {max:.1} |"
        ));
        m.insert(
            n.to_string(),
            json!({"median": num(med), "mean": num(mean), "p90": num(p90), "max": num(max)}),
        );
    }
    (lines, serde_json::Value::Object(m))
}

/// One tour of `scene` with seed `seed`, and the printed lines of `--verbose`.
fn one_tour(
    scene: &Scene,
    seed: u64,
    cfg: perception::PipelineConfig,
    verbose: bool,
    icp_debug: bool,
) -> anyhow::Result<(Acc, Vec<String>)> {
    let mut h = Harness::new(scene.clone(), seed, cfg)?;
    if icp_debug {
        h.icp_debug = Some(Vec::new());
    }
    let cmds = harness::full_tour(&h.scene);
    h.run(cmds)?;
    let mut lines = Vec::new();
    if verbose || icp_debug {
        lines.push(format!("{} seed {seed}:", scene.name));
        for (k, e) in h.frames.iter().enumerate() {
            if verbose {
                lines.extend(frame_lines(k, e, &h.scene));
            }
            if let Some(d) = h.icp_debug.as_ref().and_then(|d| d.get(k)) {
                lines.push(format!("    {d}"));
            }
        }
    }
    Ok((Acc::of_tour(&h), lines))
}

pub fn run(a: TourArgs) -> anyhow::Result<()> {
    super::check_seeds(a.seeds)?;
    let scenes = super::load_scenes_or_builtin(&a.scenes)?;
    let overrides = a.pipeline.resolve()?;
    let pool = super::pool(a.jobs)?;
    let report = Report::create("tour", &a.out)?;
    let jobs = super::scene_seeds(scenes.len(), a.seeds, 11);
    let results = super::run_jobs(&pool, &jobs, "tours", |&(i, seed)| {
        one_tour(
            &scenes[i],
            seed,
            overrides.config(seed),
            a.verbose,
            a.icp_debug,
        )
        .with_context(|| format!("touring scene '{}' (seed {seed})", scenes[i].name))
    });
    let mut per_scene: Vec<Acc> = (0..scenes.len()).map(|_| Acc::default()).collect();
    for (&(i, _), r) in jobs.iter().zip(results) {
        let (acc, lines) = r?;
        report.lines(lines);
        per_scene[i].extend(acc);
    }
    let (all, rows) = scene_table(&report, &scenes, per_scene);
    let (lines, by_size) = detection_by_size(&all.detect);
    report.line(lines.join("\n"));
    let r_move = r_move_by_class(&report, &all);
    let (lines, stages) = stage_lines(
        &format!(
            "320x240 (tour frames, all scenes; {} tour(s) at once)",
            pool.current_num_threads().min(jobs.len())
        ),
        &all.stage,
    );
    report.line(lines.join("\n"));
    let numbers = json!({
        "seeds": a.seeds,
        "pipeline_overrides": overrides.to_json(),
        "scenes": rows,
        "all": all.json("all"),
        "detection_by_size": by_size,
        "r_move_by_true_class": r_move,
        "stage_ms": stages,
    });
    report.finish(&numbers)?;
    Ok(())
}

/// The accuracy table: a row per scene and one over all of them; the
/// scenes together, and each scene's numbers.
fn scene_table(
    report: &Report,
    scenes: &[Scene],
    per_scene: Vec<Acc>,
) -> (Acc, Vec<serde_json::Value>) {
    report.line(TABLE_HEAD);
    let mut all = Acc::default();
    let mut rows = Vec::new();
    for (s, acc) in scenes.iter().zip(per_scene) {
        report.line(acc.row(&s.name));
        rows.push(acc.json(&s.name));
        all.extend(acc);
    }
    report.line(all.row("**all**"));
    (all, rows)
}

/// Move-ability, estimate against truth, by true class: the lines and the numbers.
fn r_move_by_class(report: &Report, all: &Acc) -> Vec<serde_json::Value> {
    let mut r_move = Vec::new();
    for lo in [0.0f32, 0.2, 0.5, 0.9] {
        let v: Vec<f32> = all
            .rmove_pairs
            .iter()
            .filter(|(_, t)| (t - lo).abs() < 0.05)
            .map(|(r, _)| *r)
            .collect();
        report.line(format!(
            "r_move for true {lo:.1}: n={} median {:.2} p10 {:.2} p90 {:.2}",
            v.len(),
            quantile(&v, 0.5),
            quantile(&v, 0.1),
            quantile(&v, 0.9)
        ));
        r_move.push(json!({
            "true": lo, "n": v.len(),
            "median": num(quantile(&v, 0.5) as f64),
            "p10": num(quantile(&v, 0.1) as f64),
            "p90": num(quantile(&v, 0.9) as f64),
        }));
    }
    r_move
}
