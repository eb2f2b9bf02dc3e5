//! `gpomcp eval episode`: one gpomcp_m episode, each step's reports printed
//! beside the true object they overlap most, the known objects and the
//! belief; `--detail` adds, per report, the detector's parts and what the
//! fused points in its box are, `--local` where they lie in the true
//! object's frame.

use std::collections::BTreeMap;

use nalgebra::Point3;
use perception::{ObjectReport, Observation};
use search::belief::TrackedObject;
use search::episode::{EpisodeConfig, EpisodeLog, StepView};
use search::perceive::{PerceiveError, Perceiver};
use search::pointcloud::PointCloudPerception;
use search::robot_io::SensorFrame;
use serde_json::json;
use world::{OBox, Scene};

use super::harness::{
    Seeds, episode, episode_config, episode_perceiver, episode_pointcloud, episode_robot, iou,
};
use super::output::OutArgs;
use super::{PipelineArgs, PipelineOverrides, Report};

#[derive(clap::Args)]
pub struct EpisodeArgs {
    /// The scene (built-in name or TOML path).
    #[arg(long, default_value = "hidden_3")]
    pub scene: String,
    /// The episode seed (robot seed ^ 1, perception seed ^ 2, as `eval episodes`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Derive the robot's and the perception's seeds as `gpomcp run --seed`
    /// does (an experiment trial's `seed` too), to replay that episode with
    /// these details.
    #[arg(long)]
    pub as_run: bool,
    /// Simulations per step.
    #[arg(long, default_value_t = 1000)]
    pub sims: u64,
    /// The oracle perception instead of the point cloud.
    #[arg(long)]
    pub oracle: bool,
    /// Per report (point cloud): the detector's parts and the true objects its fused points belong to.
    #[arg(long)]
    pub detail: bool,
    /// With --detail: the extent of the report's points in the frame of the true object owning most of them.
    #[arg(long, requires = "detail")]
    pub local: bool,
    /// The planner's rule for a view seeing an object (default: 3 with the point cloud, the planner's with the oracle).
    #[arg(long)]
    pub min_cells_seen: Option<u32>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub out: OutArgs,
}

/// One detection: (on the target, SIFT features, s^d, s^y, calibrated score).
pub type ScoreRow = (bool, usize, f32, f32, f32);

/// The point-cloud perception recording every report's detector parts
/// beside the truth (and, with a sink, printing them).
pub struct Recording<'a> {
    pub inner: PointCloudPerception,
    pub scene: &'a Scene,
    pub rows: Vec<ScoreRow>,
    /// Where `--detail` prints.
    pub detail: Option<&'a Report>,
    /// `--local`.
    pub local: bool,
}

impl<'a> Recording<'a> {
    /// The point-cloud perception of an episode on `scene`, recording
    /// (and with `detail` printing) its reports.
    pub fn new(
        scene: &'a Scene,
        overrides: &PipelineOverrides,
        seeds: Seeds,
        detail: Option<&'a Report>,
        local: bool,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            inner: episode_pointcloud(scene, overrides, seeds)?,
            scene,
            rows: Vec::new(),
            detail,
            local,
        })
    }

    fn print(&self, s: String) {
        if let Some(r) = self.detail {
            r.line(s);
        }
    }
}

fn inside(b: &OBox, p: &Point3<f32>, m: f32) -> bool {
    let l = b.to_local(p);
    l.x.abs() <= b.half.x + m && l.y.abs() <= b.half.y + m && l.z.abs() <= b.half.z + m
}

impl Perceiver for Recording<'_> {
    fn perceive(&mut self, frame: &SensorFrame) -> Result<Observation, PerceiveError> {
        let verbose = self.detail.is_some();
        let before: Vec<OBox> = if verbose {
            self.inner
                .pipeline()
                .tracker()
                .objects
                .iter()
                .map(|o| o.obox)
                .collect()
        } else {
            Vec::new()
        };
        let obs = self.inner.perceive(frame)?;
        let d = self.inner.pipeline().debug();
        if verbose && !obs.new_objects.is_empty() {
            let after = &self.inner.pipeline().tracker().objects;
            for (i, b) in before.iter().enumerate() {
                let (c, h) = (b.center, b.half * 2.0);
                let a = &after[i];
                self.print(format!(
                    "     known #{i} before: ({:.2},{:.2},{:.2}) [{:.2}x{:.2}x{:.2}] yaw {:.2}; matched this frame: {}",
                    c.x,
                    c.y,
                    c.z,
                    h.x,
                    h.y,
                    h.z,
                    b.yaw,
                    a.last_frame == after.last().map_or(0, |l| l.last_frame)
                ));
            }
        }
        let mut rows = Vec::new();
        for (o, det) in obs.objects.iter().zip(&d.detections) {
            let (Some(sift), Some(sy)) = (det.sift, det.semantic) else {
                continue;
            };
            let best = self
                .scene
                .objects
                .iter()
                .map(|t| (iou(&o.obox, &t.obox), t.is_target))
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .filter(|b| b.0 > 0.1);
            if verbose {
                // what the fused points in the reported box are (true object or nothing)
                let mut comp: BTreeMap<String, usize> = Default::default();
                for p in d.fused.points.iter().filter(|p| inside(&o.obox, p, 0.0)) {
                    let owner = self
                        .scene
                        .objects
                        .iter()
                        .find(|t| inside(&t.obox, p, 0.01))
                        .map_or("none".to_string(), |t| t.name.clone());
                    *comp.entry(owner).or_default() += 1;
                }
                self.print(format!("       points {comp:?}"));
                if self.local {
                    self.print_local(o, d);
                }
                let (c, h) = (o.obox.center, o.obox.half * 2.0);
                self.print(format!(
                    "     #{} ({:.2},{:.2},{:.2}) [{:.2}x{:.2}x{:.2}] target {:?} sift {}/{} s^y {sy:.2} -> {:.2}",
                    o.id, c.x, c.y, c.z, h.x, h.y, h.z, best, sift.matched, sift.features, o.score
                ));
            }
            if let Some((_, tgt)) = best {
                rows.push((tgt, sift.features, sift.score, sy, o.score));
            }
        }
        self.rows.extend(rows);
        Ok(obs)
    }

    fn name(&self) -> &'static str {
        "pointcloud"
    }
}

impl Recording<'_> {
    /// Where report `o`'s fused points lie in the frame of the true object
    /// that owns most of them.
    fn print_local(&self, o: &perception::ObjectReport, d: &perception::FrameDebug) {
        let Some(t) = self.scene.objects.iter().max_by_key(|t| {
            d.fused
                .points
                .iter()
                .filter(|p| inside(&o.obox, p, 0.0) && inside(&t.obox, p, 0.01))
                .count()
        }) else {
            return;
        };
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        let mut out = [0usize; 3];
        for p in d.fused.points.iter().filter(|p| inside(&o.obox, p, 0.0)) {
            let l = t.obox.to_local(p);
            for a in 0..3 {
                lo[a] = lo[a].min(l[a]);
                hi[a] = hi[a].max(l[a]);
                if l[a].abs() > t.obox.half[a] + 0.01 {
                    out[a] += 1;
                }
            }
        }
        let outside: Vec<(Point3<f32>, [u8; 3])> = d
            .fused
            .points
            .iter()
            .zip(&d.fused.colors)
            .filter(|(p, _)| inside(&o.obox, p, 0.0) && !inside(&t.obox, p, 0.01))
            .map(|(p, c)| (*p, *c))
            .collect();
        if let Some((p, c)) = outside.first() {
            self.print(format!(
                "       e.g. outside point ({:.3},{:.3},{:.3}) rgb {c:?} of {}",
                p.x,
                p.y,
                p.z,
                outside.len()
            ));
        }
        self.print(format!(
            "       in {} frame: x {:.3}..{:.3} y {:.3}..{:.3} z {:.3}..{:.3} (half {:.3} {:.3} {:.3}); outside per axis {out:?}",
            t.name,
            lo[0],
            hi[0],
            lo[1],
            hi[1],
            lo[2],
            hi[2],
            t.obox.half.x,
            t.obox.half.y,
            t.obox.half.z
        ));
    }
}

pub fn run(a: EpisodeArgs) -> anyhow::Result<()> {
    check(&a)?;
    let scene = crate::settings::load_scene(&a.scene)?;
    let overrides = a.pipeline.resolve()?;
    let cfg = episode_config(&scene, a.sims, a.seed, !a.oracle, a.min_cells_seen)?;
    let report = Report::create("episode", &a.out)?;
    let (log, steps) = play(&a, &scene, &cfg, &overrides, &report)?;
    report.line(format!(
        "success {} steps {} declared {:?} err {:?}",
        log.success, log.n_steps, log.declared, log.error
    ));
    report.finish(&json!({
        "scene": scene.name,
        "seed": a.seed,
        "seeds_as_run": a.as_run,
        "sims": a.sims,
        "perception": if a.oracle { "oracle" } else { "pointcloud" },
        "pipeline_overrides": overrides.to_json(),
        "success": log.success,
        "steps": log.n_steps,
        "declared": log.declared,
        "error": log.error,
        "discounted_return": super::harness::num(log.discounted_return),
        "step_lines": steps,
    }))?;
    Ok(())
}

/// The episode, each step's line printed into `report`: its log and the steps' numbers.
fn play(
    a: &EpisodeArgs,
    scene: &Scene,
    cfg: &EpisodeConfig,
    overrides: &PipelineOverrides,
    report: &Report,
) -> anyhow::Result<(EpisodeLog, Vec<serde_json::Value>)> {
    let mut robot = episode_robot(scene, !a.oracle, seeds(a));
    let mut perc = perceiver(a, scene, overrides, report)?;
    let mut steps = Vec::new();
    let log = episode(scene, cfg, &mut robot, perc.as_mut(), &mut |v| {
        let (line, numbers) = step_line(scene, v);
        report.line(line);
        steps.push(numbers);
    })?;
    Ok((log, steps))
}

/// Checks the flags: `--sims`, `--min-cells-seen`, no `--detail` with `--oracle`.
fn check(a: &EpisodeArgs) -> anyhow::Result<()> {
    super::check_sims(a.sims)?;
    super::check_min_cells(a.min_cells_seen)?;
    anyhow::ensure!(
        !(a.oracle && a.detail),
        "--detail prints the point cloud's detector parts: not with --oracle"
    );
    Ok(())
}

/// The oracle, or the point cloud recording its reports (printing them into
/// `report` with `--detail`).
fn perceiver<'a>(
    a: &EpisodeArgs,
    scene: &'a Scene,
    overrides: &PipelineOverrides,
    report: &'a Report,
) -> anyhow::Result<Box<dyn Perceiver + 'a>> {
    if a.oracle {
        return episode_perceiver(scene, false, overrides, seeds(a));
    }
    let detail = a.detail.then_some(report);
    Ok(Box::new(Recording::new(
        scene,
        overrides,
        seeds(a),
        detail,
        a.local,
    )?))
}

fn seeds(a: &EpisodeArgs) -> Seeds {
    if a.as_run {
        Seeds::run(a.seed)
    } else {
        Seeds::eval(a.seed)
    }
}

/// One step's line and its numbers: the action and reward, each report
/// beside the true object it overlaps most, the known objects, the belief.
fn step_line(scene: &Scene, v: &StepView) -> (String, serde_json::Value) {
    let reps: Vec<String> = v
        .observation
        .objects
        .iter()
        .map(|o| report_label(scene, o))
        .collect();
    let known: Vec<String> = v
        .known
        .objects
        .iter()
        .enumerate()
        .map(|(i, k)| known_label(i, k))
        .collect();
    let belief: Vec<String> = v
        .log
        .belief
        .iter()
        .map(|(n, p)| format!("{n}:{p:.2}"))
        .collect();
    let line = format!(
        "{:>2} {:<18} r={:>7.0} removed={:?} {:?} known={:?} belief={:?}",
        v.log.step, v.log.action, v.log.reward, v.log.removed, reps, known, belief
    );
    let numbers = json!({
        "step": v.log.step, "action": v.log.action, "reward": v.log.reward,
        "reports": reps, "known": known, "belief": belief,
    });
    (line, numbers)
}

/// A report: its id, the true object it overlaps most (`name@IoU`, else its
/// box), score, move-ability and seen cells.
fn report_label(scene: &Scene, o: &ObjectReport) -> String {
    let best = scene
        .objects
        .iter()
        .map(|t| (iou(&o.obox, &t.obox), t.name.as_str()))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .filter(|b| b.0 > 0.05)
        .map_or_else(
            || {
                let (c, h) = (o.obox.center, o.obox.half * 2.0);
                format!(
                    "?({:.2},{:.2},{:.2})[{:.2}x{:.2}x{:.2}]",
                    c.x, c.y, c.z, h.x, h.y, h.z
                )
            },
            |(i, n)| format!("{n}@{i:.2}"),
        );
    format!(
        "#{}={} s{:.2} m{:.2} c{:08b}",
        o.id, best, o.score, o.r_move, o.seen_cells
    )
}

/// Known object `i`: removed (R), failed grasps (x each), obstacle (O),
/// move-ability and the waypoints it can be grasped from.
fn known_label(i: usize, k: &TrackedObject) -> String {
    format!(
        "k{i}{}{}{} m{:.1} g{:x}",
        if k.removed { "R" } else { "" },
        "x".repeat(k.failed_grasps as usize),
        if k.obstacle { "O" } else { "" },
        k.movable_probability(),
        k.grasp_from
    )
}
