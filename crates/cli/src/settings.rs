//! Settings shared by `run`, `experiment`, `eval` and the ROS bridge: the
//! solver and perception flags ([`SolverArgs`], [`PerceptionKind`]), the
//! episode configuration they make ([`episode_config`]), the seeds of robot and
//! perception, the perceiver and simulated robot they build, and small helpers.

use anyhow::Context;
use search::episode::{EpisodeConfig, EpisodeLog, PlannerKind, StepView, run_episode};
use search::perceive::{OracleNoise, OraclePerception, Perceiver};
use search::sim::{LocalizationNoise, SimRobot};
use world::Scene;

use crate::eval::pipeline::{PipelineArgs, PipelineOverrides};

/// Which perception turns the robot's frames into observations.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionKind {
    /// Simulator truth with noisy scores and boxes (no rendering).
    Oracle,
    /// Algorithm 7 on rendered RGB-D frames.
    Pointcloud,
}

impl PerceptionKind {
    pub fn name(self) -> &'static str {
        match self {
            PerceptionKind::Oracle => "oracle",
            PerceptionKind::Pointcloud => "pointcloud",
        }
    }
}

impl SolverArgs {
    /// The perception chosen, `oracle` when none was (each command fills in
    /// its own default first: see [`SolverArgs::perception`]).
    pub fn perception_kind(&self) -> PerceptionKind {
        self.perception.unwrap_or(PerceptionKind::Oracle)
    }

    /// The point-cloud pipeline's overrides from `--pipeline-config` (none
    /// without it); an error names the file, the key, or a perception that
    /// has no pipeline.
    pub fn pipeline(&self) -> anyhow::Result<PipelineOverrides> {
        let Some(path) = &self.pipeline_config else {
            return Ok(PipelineOverrides::default());
        };
        anyhow::ensure!(
            self.perception_kind() == PerceptionKind::Pointcloud,
            "--pipeline-config {} sets the point-cloud pipeline, but the perception is {} (add --perception pointcloud)",
            path.display(),
            self.perception_kind().name()
        );
        PipelineArgs {
            config: Some(path.clone()),
            overrides: PipelineOverrides::default(),
        }
        .resolve()
    }
}

/// Solver and perception settings shared by `run` and `experiment`. Each flag
/// left out keeps the scene's `[solver]`/`[reward]` override, else the default.
#[derive(clap::Args, Clone, Debug)]
pub struct SolverArgs {
    /// Simulations per planning step (default 2000, or the scene's `[solver] sims`).
    #[arg(long, conflicts_with = "time_ms")]
    pub sims: Option<u64>,
    /// Planning time per step in milliseconds instead of a simulation count.
    #[arg(long = "time-ms")]
    pub time_ms: Option<u64>,
    /// Perception: `oracle` (simulator truth, noisy) or `pointcloud` (the
    /// RGB-D pipeline, what a real robot runs). Default: `pointcloud` for
    /// `run`, `oracle` (fast) for `experiment`.
    #[arg(long, value_enum)]
    pub perception: Option<PerceptionKind>,
    /// Particles in the belief (default 1000).
    #[arg(long)]
    pub particles: Option<usize>,
    /// `n_odds`: how many of an object's 8 log-odds the declare/obstacle rules average (default 2).
    #[arg(long = "n-odds")]
    pub n_odds: Option<usize>,
    /// Guess-grid resolution in metres (default 0.02).
    #[arg(long = "grid-resolution")]
    pub grid_resolution: Option<f32>,
    /// Fewest of an object's 8 cells a view must show for the planner to
    /// count it as seen (default 1 with the oracle, 3 with `pointcloud`,
    /// which cannot detect slivers).
    #[arg(long = "min-cells-seen")]
    pub min_cells_seen: Option<u32>,
    /// Whether an object's score is a running estimate that views refine
    /// rather than an independent draw per view: then each cell's log-odds is
    /// capped at two looks at the object's latest score, so that a look-alike
    /// seen many times cannot be declared (default: true with `pointcloud`,
    /// whose score is a moving average; false with the oracle)
    #[arg(long = "correlated-scores", value_name = "BOOL")]
    pub correlated_scores: Option<bool>,
    /// Whether the tree expects from a view the cells the pipeline last
    /// reported from it, per object (none where it missed the object),
    /// instead of what the sight model predicts of the estimated box, so
    /// that it stops planning for views that never show the object and
    /// plans for those that do (default: true with `pointcloud`, false with the
    /// oracle, which reports what the sight model predicts)
    #[arg(long = "delivered-views", value_name = "BOOL")]
    pub delivered_views: Option<bool>,
    /// Whether a detected object's declaring rule counts only the cells
    /// that some view can still deliver (by the pipeline's records where
    /// it has them, the sight model elsewhere; at least 4 cells), so that a
    /// cell no view shows cannot keep a well-seen target undeclarable
    /// forever. Needs `--delivered-views` (default: true with `pointcloud`,
    /// false with the oracle)
    #[arg(long = "deliverable-cells", value_name = "BOOL")]
    pub deliverable_cells: Option<bool>,
    /// Whether an object the robot has put away stays a candidate target of
    /// the belief. It can be neither seen nor declared again, so particles
    /// that make it the target plan nothing, and they outlast every view
    /// (default false: dropped; true keeps them, as before)
    #[arg(long = "removed-candidates", value_name = "BOOL")]
    pub removed_candidates: Option<bool>,
    /// Whether the guess grid counts a cell as seen only where the frame's
    /// depth image shows nothing in front of it (point cloud only: the
    /// oracle's frames carry no depth; default false: measured level on the
    /// tuning and the built-in scenes, docs/results.md)
    #[arg(long = "grid-depth-test", value_name = "BOOL")]
    pub grid_depth_test: Option<bool>,
    /// Likelihood ratio, real object against phantom, of a frame that misses
    /// an object from a view that should show at least 5 of its cells: each
    /// such miss multiplies the object's weight as the target by it, so that
    /// a sliver reported once and never again stops holding the belief
    /// (default 1: misses ignored; 0.1 measured no better on the tuning
    /// scenes, docs/results.md)
    #[arg(long = "miss-likelihood", value_name = "RATIO")]
    pub miss_likelihood: Option<f32>,
    /// The farthest depth perception uses, and the planner's camera range
    /// with it, in metres (default 0: the scene camera's far plane; 3.46 is
    /// where one standard deviation of the simulated depth noise reaches
    /// the point cloud's clustering radius; measured no better on the
    /// tuning scenes and worse on the built-in ones, docs/results.md)
    #[arg(long = "sensor-range", value_name = "M")]
    pub sensor_range: Option<f32>,
    /// How a particle drawn afresh weighs each detected object as its
    /// target: `odds` (exp of the mean cell log-odds; the default),
    /// `sigmoid` (sigma of it, MODEL.md's first choice; the paper profile's)
    /// `footprint` (odds times the object's share of the grid's area),
    /// `score` (the odds of the object's latest score, one piece of
    /// evidence however many views) or `reports` (exp of the reports'
    /// summed evidence, each report counted once for the whole object
    /// however many of its cells it showed)
    #[arg(long = "target-weights", value_parser = parse_target_weights)]
    pub target_weights: Option<search::params::TargetWeights>,
    /// How a particle drawn afresh weighs the guess (the target not among
    /// the detected objects): `unseen` (the share of grid cells never seen;
    /// one empty view rules a cell out) or `likelihood` (the cells' mean
    /// likelihood ratio; each empty view scales a cell by exp(-Delta_g),
    /// for a pipeline that misses the target in some views) or `density`
    /// (the expected number of objects on the unseen cells at the seen
    /// cells' density, each detected object weighing 1)
    #[arg(long = "guess-share", value_parser = parse_guess_share)]
    pub guess_share: Option<search::params::GuessShare>,
    /// Rollout policy beyond the tree: `random` (Algorithm 6),
    /// `declare_or_move`, `target_seeking`, `seek` (drive towards the view
    /// of the particle's target that sees the most cells still needed),
    /// `seek_detected` (`seek` for detected targets, the point cloud's
    /// default), `cover` (`seek_detected`, and for the guess the view
    /// that shows the most guess-grid mass) or `seek_unblock`
    /// (`seek_detected`, and for a guess no view shows the removal that
    /// opens one); the last two measured no better.
    #[arg(long, value_parser = parse_rollout)]
    pub rollout: Option<search::RolloutPolicy>,
    /// `C_r`: a rollout stops once gamma^depth falls below it, depth counted
    /// from the plan's root (default 0.3: 23 steps at gamma 0.95).
    #[arg(long = "rollout-cutoff")]
    pub rollout_cutoff: Option<f64>,
    /// With `--rollout cover`: tree nodes expanded by a guess particle start
    /// the move towards the view that shows the most guess-grid mass at
    /// VISITS,VALUE (smart initialisation; default none)
    #[arg(long = "cover-prior", value_parser = parse_cover_prior)]
    pub cover_prior: Option<(u32, f64)>,
    /// Model choices: `default` (ours) or `paper` (the appendix's: per-object
    /// detection probability in the tree, its obstacle rule, uniform
    /// rollouts). Flags such as `--rollout` override the profile.
    #[arg(long, value_parser = search::episode::Profile::from_name, default_value = "default")]
    pub profile: search::episode::Profile,
    /// UCB1 exploration constant (default 5000, or the scene's `[solver] exploration`).
    #[arg(long)]
    pub exploration: Option<f64>,
    /// Belief-difference weight `C_b` of gpomcp_m (default 50000, or the scene's `[solver] c_b`).
    #[arg(long = "c-b")]
    pub c_b: Option<f64>,
    /// Guess-grid log-odds step `Delta_g` of every seen cell (default 0.85).
    #[arg(long = "delta-g")]
    pub delta_g: Option<f32>,
    /// Tree memory: `lazy` expansion (a node gets its actions at its second
    /// visit) or `eager` (at its first, the default for the object search).
    #[arg(long, value_parser = ["lazy", "eager"])]
    pub expansion: Option<String>,
    /// Keep tree particle sets only down to this depth (default: every depth).
    #[arg(long = "particle-depth")]
    pub particle_depth: Option<u32>,
    /// Memory budget of the search trees in MiB, whatever the time or
    /// simulation budget (default 640, or the scene's `[solver] memory_mib`).
    #[arg(long = "memory-mib")]
    pub memory_mib: Option<u64>,
    /// gpomcp_b / gpomcp_m under `--sims`: a grow replays at most this share
    /// of the step's simulations (the newest histories; default: all).
    #[arg(long = "replay-share")]
    pub replay_share: Option<f64>,
    /// Where the guess may stand: `whole` (the default profile's), only cells
    /// where a target-sized box could be seen whole past the furniture
    /// (elsewhere it could never be declared), or `all` usable cells (the
    /// paper profile's).
    #[arg(long = "guess-cells", value_parser = parse_guess_cells)]
    pub guess_cells: Option<search::episode::GuessCells>,
    /// TOML file with a `[pipeline]` table for the point-cloud perception:
    /// the keys are `gpomcp eval`'s pipeline flags with `_` for `-` (for
    /// example `cluster_radius = 0.02`, `top_step = 0`); each key left out
    /// keeps the pipeline's default. With `--perception pointcloud` only.
    #[arg(long = "pipeline-config", value_name = "FILE")]
    pub pipeline_config: Option<std::path::PathBuf>,
}

fn parse_guess_cells(s: &str) -> Result<search::episode::GuessCells, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| format!("unknown guess cells '{s}': expected all or whole"))
}

fn parse_target_weights(s: &str) -> Result<search::params::TargetWeights, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string())).map_err(|_| {
        format!("unknown target weights '{s}': expected odds, sigmoid, footprint, score or reports")
    })
}

fn parse_guess_share(s: &str) -> Result<search::params::GuessShare, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| format!("unknown guess share '{s}': expected unseen, likelihood or density"))
}

fn parse_cover_prior(s: &str) -> Result<(u32, f64), String> {
    let bad =
        || format!("--cover-prior takes VISITS,VALUE (a count and a finite value), got '{s}'");
    let (n, v) = s.split_once(',').ok_or_else(bad)?;
    let n: u32 = n.trim().parse().map_err(|_| bad())?;
    let v: f64 = v.trim().parse().map_err(|_| bad())?;
    if !v.is_finite() {
        return Err(bad());
    }
    Ok((n, v))
}

fn parse_rollout(s: &str) -> Result<search::RolloutPolicy, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string())).map_err(|_| {
        format!("unknown rollout '{s}': expected random, declare_or_move, target_seeking, seek, seek_detected, cover or seek_unblock")
    })
}

/// The episode configuration: defaults, then the scene's overrides, then the flags.
pub fn episode_config(
    scene: &Scene,
    planner: PlannerKind,
    s: &SolverArgs,
    seed: u64,
    threads: usize,
) -> anyhow::Result<EpisodeConfig> {
    let mut cfg = EpisodeConfig {
        planner,
        seed,
        threads: threads.max(1),
        ..EpisodeConfig::default()
    }
    .with_scene_overrides(scene);
    apply_budget_flags(&mut cfg, s)?;
    apply_model_flags(&mut cfg, s)?;
    apply_search_flags(&mut cfg, s)?;
    apply_memory_flags(&mut cfg, s)?;
    search::pointcloud::apply_sensor_model(
        &mut cfg.params,
        s.perception_kind() == PerceptionKind::Pointcloud,
    );
    if let Some(k) = s.min_cells_seen {
        anyhow::ensure!(
            (1..=8).contains(&k),
            "--min-cells-seen must be in 1..=8 (an object has 8 cells), got {k}"
        );
        cfg.params.min_cells_seen = k;
    }
    let flags = [
        (s.correlated_scores, &mut cfg.params.correlated_scores),
        (s.delivered_views, &mut cfg.params.delivered_views),
        (s.deliverable_cells, &mut cfg.params.deliverable_cells),
        (s.removed_candidates, &mut cfg.params.removed_candidates),
        (s.grid_depth_test, &mut cfg.params.grid_depth_test),
    ];
    for (flag, field) in flags {
        if let Some(b) = flag {
            *field = b;
        }
    }
    if let Some(m) = s.miss_likelihood {
        cfg.params.miss_likelihood = m;
    }
    if let Some(r) = s.sensor_range {
        let near = scene.robot.camera.near;
        anyhow::ensure!(
            r == 0.0 || (r.is_finite() && r > near),
            "--sensor-range must be 0 (the camera's far plane) or beyond the camera's near plane ({near} m), got {r}"
        );
        cfg.params.sensor_range = (r > 0.0).then_some(r);
    }
    search::params::check_limits(&cfg, scene)
        .map_err(|e| anyhow::anyhow!("invalid settings for scene {}: {e}", scene.name))?;
    cfg.params
        .validate()
        .with_context(|| format!("invalid search parameters for scene {}", scene.name))?;
    Ok(cfg)
}

/// `--sims`, `--time-ms` and `--particles`: the planner's budget.
fn apply_budget_flags(cfg: &mut EpisodeConfig, s: &SolverArgs) -> anyhow::Result<()> {
    if let Some(n) = s.sims {
        anyhow::ensure!(n >= 1, "--sims must be at least 1");
        cfg.sims = n;
        cfg.time_ms = None;
    }
    if let Some(t) = s.time_ms {
        anyhow::ensure!(t >= 1, "--time-ms must be at least 1");
        cfg.time_ms = Some(t);
    }
    if let Some(p) = s.particles {
        anyhow::ensure!(p >= 1, "--particles must be at least 1");
        cfg.particles = p;
    }
    Ok(())
}

/// `--n-odds`, `--grid-resolution`, then `--profile` and `--rollout` (which
/// overrides the profile's rollout): the model's choices.
fn apply_model_flags(cfg: &mut EpisodeConfig, s: &SolverArgs) -> anyhow::Result<()> {
    if let Some(k) = s.n_odds {
        anyhow::ensure!(
            (1..=8).contains(&k),
            "--n-odds must be in 1..=8 (an object has 8 log-odds), got {k}"
        );
        cfg.params.n_odds = k;
    }
    if let Some(r) = s.grid_resolution {
        anyhow::ensure!(
            r.is_finite() && (0.005..=1.0).contains(&r),
            "--grid-resolution must be in [0.005, 1] m, got {r}"
        );
        cfg.grid_resolution = r;
    }
    s.profile.apply(cfg);
    if s.profile == search::episode::Profile::Default
        && s.perception_kind() == PerceptionKind::Pointcloud
    {
        cfg.rollout = search::pointcloud::ROLLOUT;
    }
    if let Some(w) = s.target_weights {
        cfg.params.target_weights = w;
    }
    if let Some(g) = s.guess_share {
        cfg.params.guess_share = g;
    }
    if let Some(g) = s.guess_cells {
        cfg.guess_cells = g;
    }
    if let Some(r) = s.rollout {
        cfg.rollout = r;
    }
    if let Some(c) = s.cover_prior {
        anyhow::ensure!(
            cfg.rollout == search::RolloutPolicy::Cover,
            "--cover-prior needs --rollout cover (its goal is the cover rollout's)"
        );
        cfg.cover_prior = c;
    }
    if let Some(c) = s.rollout_cutoff {
        anyhow::ensure!(
            (0.0..1.0).contains(&c),
            "--rollout-cutoff must be in [0, 1), got {c}"
        );
        cfg.rollout_cutoff = c;
    }
    Ok(())
}

/// `--exploration`, `--delta-g` and `--c-b`: the search's weights.
fn apply_search_flags(cfg: &mut EpisodeConfig, s: &SolverArgs) -> anyhow::Result<()> {
    if let Some(c) = s.exploration {
        anyhow::ensure!(
            c.is_finite() && c >= 0.0,
            "--exploration must be finite and >= 0, got {c}"
        );
        cfg.exploration = c;
    }
    if let Some(d) = s.delta_g {
        anyhow::ensure!(
            d.is_finite() && d > 0.0 && d <= 10.0,
            "--delta-g must be in (0, 10], got {d}"
        );
        cfg.delta_g = d;
    }
    if let Some(c) = s.c_b {
        anyhow::ensure!(
            c.is_finite() && c >= 0.0,
            "--c-b must be finite and >= 0, got {c}"
        );
        cfg.c_b = c;
    }
    Ok(())
}

/// `--expansion`, `--particle-depth`, `--memory-mib` and `--replay-share`:
/// what the trees keep.
fn apply_memory_flags(cfg: &mut EpisodeConfig, s: &SolverArgs) -> anyhow::Result<()> {
    if let Some(e) = &s.expansion {
        cfg.lazy_expansion = e == "lazy";
    }
    if let Some(d) = s.particle_depth {
        anyhow::ensure!(
            d >= 1,
            "--particle-depth must be at least 1 (the next root's particles)"
        );
        cfg.particle_depth = d;
    }
    if let Some(m) = s.memory_mib {
        cfg.memory_mib = m;
    }
    if let Some(r) = s.replay_share {
        anyhow::ensure!(
            r.is_finite() && (0.0..=1.0).contains(&r),
            "--replay-share must be a share of the step's simulations, from 0 to 1 (got {r})"
        );
        cfg.replay_share = Some(r);
    }
    Ok(())
}

/// Seeds of the robot and the perception, derived from the episode seed.
pub fn robot_seed(seed: u64) -> u64 {
    pomdp::util::mix_seed(seed, 0x0b07)
}

pub fn perception_seed(seed: u64) -> u64 {
    pomdp::util::mix_seed(seed, 0x0e7e)
}

/// The perceiver of that kind for this scene; the point cloud's pipeline
/// with `pipeline`'s overrides.
pub fn make_perceiver(
    kind: PerceptionKind,
    pipeline: &PipelineOverrides,
    scene: &Scene,
    seed: u64,
) -> anyhow::Result<Box<dyn Perceiver>> {
    match kind {
        PerceptionKind::Oracle => Ok(Box::new(OraclePerception::new(
            scene.clone(),
            OracleNoise::default(),
            seed,
        ))),
        PerceptionKind::Pointcloud => Ok(Box::new(
            search::pointcloud::PointCloudPerception::with_config(scene, pipeline.config(seed))
                .map_err(|e| {
                    anyhow::anyhow!("pointcloud perception for scene '{}': {e}", scene.name)
                })?,
        )),
    }
}

/// One episode on the simulated robot. `Err` only when it could not start.
pub fn simulate(
    scene: &Scene,
    cfg: &EpisodeConfig,
    perception: PerceptionKind,
    pipeline: &PipelineOverrides,
    observer: &mut dyn FnMut(&StepView),
) -> anyhow::Result<EpisodeLog> {
    let mut perceiver = make_perceiver(perception, pipeline, scene, perception_seed(cfg.seed))?;
    let render = perception == PerceptionKind::Pointcloud;
    let mut robot = SimRobot::new(
        scene.clone(),
        LocalizationNoise::default(),
        render,
        robot_seed(cfg.seed),
    );
    run_episode(scene, cfg, &mut robot, perceiver.as_mut(), observer).with_context(|| {
        format!(
            "episode on scene {} ({}) could not start",
            scene.name, scene.origin
        )
    })
}

/// Loads a scene by built-in name or path, naming it in the error.
pub fn load_scene(name_or_path: &str) -> anyhow::Result<Scene> {
    // The scene error's text already holds its cause: print it once.
    Scene::load(name_or_path).map_err(|e| {
        if Scene::builtin_names().contains(&name_or_path) || !name_or_path.contains(['/', '.']) {
            anyhow::anyhow!("cannot load scenario `{name_or_path}`: {e}")
        } else {
            anyhow::anyhow!("cannot load scenario file {name_or_path}: {e}")
        }
    })
}

pub fn parse_planner(s: &str) -> Result<PlannerKind, String> {
    PlannerKind::from_name(s.trim())
}

/// A name safe for a folder: letters, digits, `-`, `_`, `.`.
pub fn slug(s: &str) -> String {
    let out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() { "scene".into() } else { out }
}

pub fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// The text of a caught panic.
pub fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        solver: SolverArgs,
    }

    fn cfg(args: &[&str]) -> EpisodeConfig {
        let f = Flags::try_parse_from(std::iter::once("t").chain(args.iter().copied())).unwrap();
        let scene = Scene::builtin("hidden_1").unwrap();
        episode_config(&scene, PlannerKind::GpomcpM, &f.solver, 1, 1).unwrap()
    }

    /// The point cloud's default profile seeks detected targets in its
    /// rollouts; the oracle's keeps declare-or-move; flags and the paper
    /// profile win over both.
    #[test]
    fn the_rollout_default_follows_the_perception() {
        use search::RolloutPolicy::{DeclareOrMove, Random, Seek, SeekDetected};
        assert_eq!(cfg(&[]).rollout, DeclareOrMove);
        assert_eq!(cfg(&["--perception", "pointcloud"]).rollout, SeekDetected);
        assert_eq!(
            cfg(&["--perception", "pointcloud", "--rollout", "seek"]).rollout,
            Seek
        );
        assert_eq!(
            cfg(&["--perception", "pointcloud", "--profile", "paper"]).rollout,
            Random
        );
    }

    /// The guess stands only where it could be declared, unless the paper
    /// profile or the flag says every cell.
    #[test]
    fn the_guess_cells_follow_the_profile_and_the_flag() {
        use search::episode::GuessCells::{All, Whole};
        assert_eq!(cfg(&[]).guess_cells, Whole);
        assert_eq!(cfg(&["--perception", "pointcloud"]).guess_cells, Whole);
        assert_eq!(cfg(&["--profile", "paper"]).guess_cells, All);
        assert_eq!(cfg(&["--guess-cells", "all"]).guess_cells, All);
        assert_eq!(
            cfg(&["--profile", "paper", "--guess-cells", "whole"]).guess_cells,
            Whole
        );
    }
}
