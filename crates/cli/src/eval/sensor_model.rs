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
        tour(scene, seed, a.min_cells_seen, &overrides)
            .with_context(|| format!("touring scene '{}' (seed {seed})", scene.name))
            .map(|(g, ms)| (i, g, ms))
    });
    let mut per_scene = vec![Agreement::default(); scenes.len()];
    let mut ms = vec![Vec::new(); scenes.len()];
    for r in results {
        let (i, g, t) = r?;
        per_scene[i].add(&g);
        ms[i].extend(t);
    }
    let mut all = Agreement::default();
    let mut table = vec![format!(
        "min_cells_seen {}, {} tour(s) per scene, {} tour(s) at once\n\n{HEAD}",
        a.min_cells_seen,
        a.seeds,
        pool.current_num_threads()
    )];
    for ((s, g), t) in scenes.iter().zip(&per_scene).zip(&ms) {
        all.add(g);
        table.push(format!("{} {:.1} |", g.row(&s.name), median(t.clone())));
    }
    let all_ms = median(ms.concat());
    table.push(format!("{} {all_ms:.1} |", all.row("**all**")));
    table.push(format!(
        "\nAll scenes, by the cells the planner predicts:\n\n{}",
        all.cells_table()
    ));
    report.line(table.join("\n"));
    let json: Vec<_> = scenes
        .iter()
        .zip(&per_scene)
        .map(|(s, g)| serde_json::json!({"scene": s.name, "counts": g}))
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

/// One tour's agreement counts and the pipeline's time per frame (ms).
fn tour(
    scene: &Scene,
    seed: u64,
    min_cells: u32,
    overrides: &super::PipelineOverrides,
) -> anyhow::Result<(Agreement, Vec<f64>)> {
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
    let mut g = Agreement::default();
    let first = robot.sense()?;
    score_frame(scene, &occ, &first, &mut perc, min_cells, &mut g)?;
    for c in tour_commands(scene) {
        let f = robot.execute(c)?;
        score_frame(scene, &occ, &f, &mut perc, min_cells, &mut g)?;
    }
    Ok((g, perc.timings.iter().map(|t| t.total_ms).collect()))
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

fn score_frame(
    scene: &Scene,
    occ: &Occluders,
    f: &SensorFrame,
    perc: &mut PointCloudPerception,
    min_cells: u32,
    g: &mut Agreement,
) -> anyhow::Result<()> {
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
    g.frames += 1;
    for (i, b) in boxes.iter().enumerate() {
        if !truth.present[i] {
            continue;
        }
        let pred = world::visible_cells(&view, b, occ, &boxes, active, i).count_ones();
        let report = obs.objects.iter().find(|r| covers(&r.obox, b));
        let predicted = pred >= min_cells;
        let is_target = i == scene.target;
        if pred > 0 {
            let k = pred as usize;
            g.by_cells[k][0] += 1;
            g.by_cells[k][1] += usize::from(report.is_some());
            if is_target {
                g.target_by_cells[k][0] += 1;
                g.target_by_cells[k][1] += usize::from(report.is_some());
            }
        }
        match (predicted, report) {
            (true, Some(r)) => {
                g.both += 1;
                g.target_both += usize::from(is_target);
                g.cell_count_error +=
                    (pred as i64 - r.seen_cells.count_ones() as i64).unsigned_abs() as usize;
            }
            (true, None) => {
                g.predicted_only += 1;
                g.target_predicted_only += usize::from(is_target);
            }
            (false, Some(_)) => {
                g.reported_only += 1;
                g.target_reported_only += usize::from(is_target);
            }
            (false, None) => {}
        }
    }
    Ok(())
}
