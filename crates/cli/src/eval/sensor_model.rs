//! `gpomcp eval sensor-model`: does the planner's idea of what a view shows
//! agree with what the point-cloud pipeline reports? (issue 13 item 3)
//!
//! The simulated robot tours every waypoint, lift and head preset of each
//! scene with rendered frames; for every frame and every object still in the
//! room, the planner's sensor model predicts the object's visible cells from
//! the configuration's nominal camera pose ([`world::visible_cells`], as the
//! planner's view table does), and the pipeline either reports the object
//! (a report box overlapping the true box) with its seen cells, or does not.
//! The truth is read here only to score, as the experiment scores episodes.
//! The report folder holds `table.md` and `sensor_model.json` (the counts
//! per scene).

use anyhow::Context;
use search::perceive::Perceiver;
use search::pointcloud::PointCloudPerception;
use search::robot_io::{Command, Robot, SensorFrame};
use search::sim::{LocalizationNoise, SimRobot};
use world::robot::{Config, PoseError};
use world::{OBox, Occluders, Scene, View};

#[derive(clap::Args)]
pub struct SensorModelArgs {
    /// Scenes (names, groups `hidden`, `objects`, `sweep`, `kinds`, or TOML paths).
    #[arg(long, value_delimiter = ',', default_value = "hidden,kinds,sweep")]
    pub scenes: Vec<String>,
    /// Tours per scene (each with its own localisation and sensor noise).
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// The planner's rule: a view sees an object when it shows at least this many of its 8 cells.
    #[arg(long = "min-cells-seen", default_value_t = search::pointcloud::MIN_CELLS_SEEN)]
    pub min_cells_seen: u32,
    /// Tours run at once (default: every core); 1 for per-frame timings on one core.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Tour twice and score the second tour against the first tour's
    /// reports from the same configuration (the planner's model with
    /// `--delivered-views`: what the pipeline reported from a view is what
    /// it expects from it again) instead of the sight model.
    #[arg(long)]
    pub records: bool,
    #[command(flatten)]
    pub pipeline: super::PipelineArgs,
    #[command(flatten)]
    pub out: super::output::OutArgs,
}

/// Agreement counts over (view, object) pairs where either side saw something.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Agreement {
    pub frames: usize,
    /// Predicted seen (at least `min_cells_seen` cells) and reported.
    pub both: usize,
    /// Predicted seen, not reported: the planner expects a report that never comes.
    pub predicted_only: usize,
    /// Reported though predicted unseen.
    pub reported_only: usize,
    /// The same three counts for the target alone.
    pub target_both: usize,
    pub target_predicted_only: usize,
    pub target_reported_only: usize,
    /// Sum over reported-and-predicted pairs of |predicted cells - reported cells|.
    pub cell_count_error: usize,
    /// By predicted visible cells (index 1..=8): `[pairs, reported]`, every
    /// object, then the target alone: what any `min_cells_seen` would give.
    pub by_cells: [[usize; 2]; 9],
    pub target_by_cells: [[usize; 2]; 9],
}

impl Agreement {
    fn add(&mut self, o: &Agreement) {
        self.frames += o.frames;
        self.both += o.both;
        self.predicted_only += o.predicted_only;
        self.reported_only += o.reported_only;
        self.target_both += o.target_both;
        self.target_predicted_only += o.target_predicted_only;
        self.target_reported_only += o.target_reported_only;
        self.cell_count_error += o.cell_count_error;
        for k in 0..9 {
            for j in 0..2 {
                self.by_cells[k][j] += o.by_cells[k][j];
                self.target_by_cells[k][j] += o.target_by_cells[k][j];
            }
        }
    }

    /// Counts one (view, object) pair: `pred` cells predicted, `predicted`
    /// whether that counts as seen, `reported` the report's seen cells.
    fn tally(&mut self, pred: u32, predicted: bool, reported: Option<u32>, is_target: bool) {
        if pred > 0 {
            let k = pred as usize;
            self.by_cells[k][0] += 1;
            self.by_cells[k][1] += usize::from(reported.is_some());
            if is_target {
                self.target_by_cells[k][0] += 1;
                self.target_by_cells[k][1] += usize::from(reported.is_some());
            }
        }
        match (predicted, reported) {
            (true, Some(r)) => {
                self.both += 1;
                self.target_both += usize::from(is_target);
                self.cell_count_error += (i64::from(pred) - i64::from(r)).unsigned_abs() as usize;
            }
            (true, None) => {
                self.predicted_only += 1;
                self.target_predicted_only += usize::from(is_target);
            }
            (false, Some(_)) => {
                self.reported_only += 1;
                self.target_reported_only += usize::from(is_target);
            }
            (false, None) => {}
        }
    }

    /// The by-cells table: how often a view predicted to show k cells of an
    /// object is reported, for k = 1..8.
    fn cells_table(&self) -> String {
        let mut t = vec![
            "| predicted visible cells | objects: reported / views | target: reported / views |"
                .to_string(),
            "|---|---|---|".to_string(),
        ];
        let cell = |v: [usize; 2]| {
            format!(
                "{} / {} ({:.0} %)",
                v[1],
                v[0],
                100.0 * v[1] as f64 / v[0].max(1) as f64
            )
        };
        for k in 1..9 {
            t.push(format!(
                "| {k} | {} | {} |",
                cell(self.by_cells[k]),
                cell(self.target_by_cells[k])
            ));
        }
        t.join("\n")
    }

    /// Share of pairs where the two disagree.
    pub fn disagreement(&self) -> f64 {
        let bad = self.predicted_only + self.reported_only;
        bad as f64 / (bad + self.both).max(1) as f64
    }

    fn row(&self, name: &str) -> String {
        let pct = |a: usize, b: usize| 100.0 * a as f64 / (a + b).max(1) as f64;
        format!(
            "| {name} | {} | {} | {} ({:.0} %) | {} | {:.1} % | {} / {} ({:.0} %) | {} | {:.2} |",
            self.frames,
            self.both,
            self.predicted_only,
            pct(self.predicted_only, self.both),
            self.reported_only,
            100.0 * self.disagreement(),
            self.target_both,
            self.target_both + self.target_predicted_only,
            pct(self.target_both, self.target_predicted_only),
            self.target_reported_only,
            self.cell_count_error as f64 / self.both.max(1) as f64,
        )
    }
}

const HEAD: &str = "| scene | frames | predicted & reported | predicted, not reported | reported, not predicted | disagreement | target: reported / predicted | target reported, not predicted | cell-count error (mean) | pipeline ms per frame (median) |\n|---|---|---|---|---|---|---|---|---|---|";

pub fn run(a: SensorModelArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=8).contains(&a.min_cells_seen),
        "--min-cells-seen must be in 1..=8, got {}",
        a.min_cells_seen
    );
    super::check_seeds(a.seeds)?;
    let scenes = super::load_scenes(&a.scenes)?;
    let overrides = a.pipeline.resolve()?;
    let pool = super::pool(a.jobs)?;
    let report = super::Report::create("sensor-model", &a.out)?;
    let jobs = super::scene_seeds(scenes.len(), a.seeds, 0);
    eprintln!("touring {} scenes x {} seeds ...", scenes.len(), a.seeds);
    let results = super::run_jobs(&pool, &jobs, "tours", |&(i, seed)| {
        let scene = &scenes[i];
        tour(scene, seed, a.min_cells_seen, a.records, &overrides)
            .with_context(|| format!("touring scene '{}' (seed {seed})", scene.name))
            .map(|(g, r, ms)| (i, g, r, ms))
    });
    let mut per_scene = vec![(Agreement::default(), Agreement::default()); scenes.len()];
    let mut ms = vec![Vec::new(); scenes.len()];
    for r in results {
        let (i, g, rec, t) = r?;
        per_scene[i].0.add(&g);
        per_scene[i].1.add(&rec);
        ms[i].extend(t);
    }
    let tours = if a.records {
        "two tours per seed, scored on the second"
    } else {
        "one tour per seed"
    };
    let mut table = vec![format!(
        "{tours}; min_cells_seen {}, {} seed(s) per scene, {} tour(s) at once",
        a.min_cells_seen,
        a.seeds,
        pool.current_num_threads()
    )];
    let models: &[(&str, bool)] = if a.records {
        &[
            ("the sight model", false),
            (
                "the first tour's reports from the same configuration (what `--delivered-views` expects)",
                true,
            ),
        ]
    } else {
        &[("the sight model", false)]
    };
    for &(name, rec) in models {
        let pick = |p: &(Agreement, Agreement)| if rec { p.1 } else { p.0 };
        let mut all = Agreement::default();
        table.push(format!("\nPredictions: {name}.\n\n{HEAD}"));
        for ((s, p), t) in scenes.iter().zip(&per_scene).zip(&ms) {
            all.add(&pick(p));
            table.push(format!(
                "{} {:.1} |",
                pick(p).row(&s.name),
                median(t.clone())
            ));
        }
        let all_ms = median(ms.concat());
        table.push(format!("{} {all_ms:.1} |", all.row("**all**")));
        table.push(format!(
            "\nAll scenes, by the cells predicted ({name}):\n\n{}",
            all.cells_table()
        ));
    }
    report.line(table.join("\n"));
    let json: Vec<_> = scenes
        .iter()
        .zip(&per_scene)
        .map(|(s, (g, r))| {
            let mut v = serde_json::json!({"scene": s.name, "counts": g});
            if a.records {
                v["records"] = serde_json::json!(r);
            }
            v
        })
        .collect();
    report.finish(&serde_json::Value::Array(json))?;
    Ok(())
}

/// Every waypoint, every lift, every head preset, in that nesting.
fn tour_commands(scene: &Scene) -> Vec<Command> {
    let r = &scene.robot;
    let mut out = Vec::new();
    for w in 0..r.waypoints.len() {
        out.push(Command::MoveBase(w));
        for l in 0..r.lifts.len() {
            out.push(Command::MoveLift(l));
            out.extend((0..r.heads.len()).map(Command::MoveHead));
        }
    }
    out
}

/// What the pipeline reported from one configuration: per scene object,
/// the seen cells of the report that stands for it (0: none).
type Record = Vec<u8>;

/// One tour's agreement counts (the sight model's, and with `records` the
/// first tour's reports' as predictions of a second tour, scored on that
/// second tour) and the pipeline's time per frame (ms).
fn tour(
    scene: &Scene,
    seed: u64,
    min_cells: u32,
    records: bool,
    overrides: &super::PipelineOverrides,
) -> anyhow::Result<(Agreement, Agreement, Vec<f64>)> {
    let mut robot = SimRobot::new(
        scene.clone(),
        LocalizationNoise::default(),
        true,
        crate::settings::robot_seed(seed),
    );
    let mut perc = PointCloudPerception::with_config(
        scene,
        overrides.config(crate::settings::perception_seed(seed)),
    )?;
    let occ = Occluders::from_scene(scene);
    let (mut sight, mut recorded) = (Agreement::default(), Agreement::default());
    let mut seen: std::collections::HashMap<(u8, u8, u8), Record> = Default::default();
    let passes = if records { 2 } else { 1 };
    for pass in 0..passes {
        let scored = pass + 1 == passes;
        let mut f = robot.sense()?;
        let mut commands = tour_commands(scene).into_iter();
        loop {
            let key = (f.conf.waypoint, f.conf.lift, f.conf.head);
            let prior = if records && scored {
                seen.get(&key)
            } else {
                None
            };
            let (mut s0, mut r0) = (Agreement::default(), Agreement::default());
            let (s, r) = if scored {
                (&mut sight, &mut recorded)
            } else {
                (&mut s0, &mut r0)
            };
            let rec = score_frame(scene, &occ, &f, &mut perc, min_cells, prior, s, r)?;
            seen.insert(key, rec);
            let Some(c) = commands.next() else { break };
            f = robot.execute(c)?;
        }
    }
    Ok((
        sight,
        recorded,
        perc.timings.iter().map(|t| t.total_ms).collect(),
    ))
}

/// The median of `v` (0 when empty).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Whether report box `r` stands for the true box `t` (overlap as the tour
/// tables of docs/results.md count a detection).
fn covers(r: &OBox, t: &OBox) -> bool {
    let iou = perception::obb::box_iou(r, t);
    let contained = perception::obb::smaller_inside_share(r, t, iou);
    iou > 0.1 || (contained > 0.6 && iou > 0.0)
}

/// Scores one frame: each object's predicted cells, by the sight model on
/// its true box into `sight` and, where `prior` is given, by `prior`'s
/// reported cells into `recorded`, against the pipeline's report; returns
/// this frame's reports.
#[allow(clippy::too_many_arguments)]
fn score_frame(
    scene: &Scene,
    occ: &Occluders,
    f: &SensorFrame,
    perc: &mut PointCloudPerception,
    min_cells: u32,
    prior: Option<&Record>,
    sight: &mut Agreement,
    recorded: &mut Agreement,
) -> anyhow::Result<Record> {
    let obs = perc.perceive(f)?;
    let truth = f.truth.as_ref().context("the simulator gives its truth")?;
    let cfg = Config {
        waypoint: f.conf.waypoint as usize,
        lift: f.conf.lift as usize,
        head: f.conf.head as usize,
    };
    let pose = scene
        .robot
        .camera_pose(&cfg, &PoseError::ZERO)
        .context("configuration")?;
    let view = View::new(pose, &scene.robot.intrinsics());
    let boxes: Vec<OBox> = scene.objects.iter().map(|o| o.obox).collect();
    let active = world::active_mask(truth.present.iter().copied());
    sight.frames += 1;
    recorded.frames += usize::from(prior.is_some());
    let mut record = vec![0u8; boxes.len()];
    for (i, b) in boxes.iter().enumerate() {
        if !truth.present[i] {
            continue;
        }
        let report = obs.objects.iter().find(|r| covers(&r.obox, b));
        let reported = report.map(|r| r.seen_cells.count_ones());
        record[i] = report.map_or(0, |r| r.seen_cells.max(1));
        let is_target = i == scene.target;
        let k = world::visible_cells(&view, b, occ, &boxes, active, i).count_ones();
        sight.tally(k, k >= min_cells, reported, is_target);
        if let Some(p) = prior {
            let k = p.get(i).copied().unwrap_or(0).count_ones();
            recorded.tally(k, k > 0, reported, is_target);
        }
    }
    Ok(record)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tally_counts_each_pair_where_it_belongs() {
        let mut g = Agreement::default();
        g.tally(3, true, Some(2), true); // predicted and reported, 1 cell off
        g.tally(2, false, Some(4), false); // reported though below the rule
        g.tally(5, true, None, false); // expected, never came
        g.tally(0, false, None, false); // neither: not counted
        assert_eq!((g.both, g.reported_only, g.predicted_only), (1, 1, 1));
        assert_eq!((g.target_both, g.target_predicted_only), (1, 0));
        assert_eq!(g.cell_count_error, 1);
        assert_eq!(g.by_cells[3], [1, 1]);
        assert_eq!(g.by_cells[2], [1, 1]);
        assert_eq!(g.by_cells[5], [1, 0]);
        assert_eq!(g.target_by_cells[3], [1, 1]);
        assert!((g.disagreement() - 2.0 / 3.0).abs() < 1e-12);
    }

    /// The delivered-views model on one_side, whose mill only one side
    /// shows: the first tour's reports predict the second tour's far better
    /// than the sight model does (docs/results.md, "Sensor model").
    #[test]
    fn the_last_report_from_a_view_predicts_the_next_better_than_the_sight_model() {
        let scene = Scene::builtin("one_side").unwrap();
        let overrides = super::super::PipelineArgs::default().resolve().unwrap();
        let (sight, recorded, _) = tour(&scene, 0, 3, true, &overrides).unwrap();
        assert_eq!(sight.frames, recorded.frames);
        assert!(
            recorded.disagreement() < 0.6 * sight.disagreement(),
            "records {:.3} against the sight model {:.3}",
            recorded.disagreement(),
            sight.disagreement()
        );
        assert!(recorded.target_reported_only < sight.target_reported_only);
    }
}
