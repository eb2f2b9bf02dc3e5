//! The episode loop (Algorithm 1): plan, execute on a robot, observe, filter,
//! until the target is declared or the step limit passes; and the four
//! planners of MODEL.md section 7.

use std::sync::Arc;
use std::time::Duration;

use perception::Observation;
use pomdp::{Budget, GrowStats, Knowledge, PlanOutcome, Planner, PlannerConfig};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use world::{OBox, Scene, SurfaceGrid, View};

use crate::belief::{Known, SearchBelief, TrackedObject};
use crate::guess_grid::{CellCase, GuessGrid};
use crate::params::SearchParams;
use crate::perceive::{PerceiveError, Perceiver};
use crate::problem::{Discovery, ObjectSearch, ProblemError, RolloutPolicy};
use crate::robot_io::{Command, Robot, RobotError, SensorFrame};
use crate::state::{Action, MAX_OBJECTS, ObsKey, Outcome, Target};

/// The planners compared in the paper's tables (MODEL.md section 7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannerKind {
    /// POMCP: no guess object, tree rebuilt when objects appear.
    Pomcp,
    /// POMCP with the guess object, tree rebuilt when objects appear.
    PomcpF,
    /// GPOMCP: guess object, tree kept by replaying histories, UCB1.
    GpomcpB,
    /// GPOMCP with the belief-difference UCB (Algorithm 4).
    GpomcpM,
}

impl PlannerKind {
    pub const ALL: [PlannerKind; 4] = [
        PlannerKind::Pomcp,
        PlannerKind::PomcpF,
        PlannerKind::GpomcpB,
        PlannerKind::GpomcpM,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Pomcp => "pomcp",
            PlannerKind::PomcpF => "pomcp_f",
            PlannerKind::GpomcpB => "gpomcp_b",
            PlannerKind::GpomcpM => "gpomcp_m",
        }
    }

    /// Parses a planner name as the CLI and scenario files spell it.
    pub fn from_name(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                format!("unknown planner '{s}': expected one of pomcp, pomcp_f, gpomcp_b, gpomcp_m")
            })
    }

    pub fn uses_guess(self) -> bool {
        self != PlannerKind::Pomcp
    }

    pub fn reuses_tree(self) -> bool {
        matches!(self, PlannerKind::GpomcpB | PlannerKind::GpomcpM)
    }
}

/// A set of model choices: ours, or the appendix's where they differ
/// (MODEL.md sections 3 and 6; measured in docs/results.md, "gpomcp_m on
/// every built-in scene").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Our defaults: one global `p_d` in the tree, the obstacle rule on the
    /// `n_odds` largest log-odds, declare-or-move rollouts, odds as the
    /// fresh particles' target weights, the guess only where it could be
    /// seen whole ([`GuessCells::Whole`]).
    #[default]
    Default,
    /// The appendix's choices: each object's own detection probability in
    /// the tree, the obstacle rule on the `n_odds` smallest log-odds
    /// (compared with `C_d` as with `C_t`), uniform rollouts (Algorithm 6),
    /// and MODEL.md's `sigma` target weights (the appendix is silent), the
    /// guess on every usable cell (appendix A).
    Paper,
}

impl Profile {
    pub fn from_name(s: &str) -> Result<Self, String> {
        match s {
            "default" => Ok(Self::Default),
            "paper" => Ok(Self::Paper),
            _ => Err(format!("unknown profile '{s}': expected default or paper")),
        }
    }

    /// Applies the profile's choices to a configuration.
    pub fn apply(self, cfg: &mut EpisodeConfig) {
        let paper = self == Self::Paper;
        cfg.params.per_object_detection = paper;
        cfg.params.target_weights = if paper {
            crate::params::TargetWeights::Sigmoid
        } else {
            crate::params::TargetWeights::Odds
        };
        cfg.params.obstacle_rule = if paper {
            crate::params::ObstacleRule::Smallest
        } else {
            crate::params::ObstacleRule::Largest
        };
        cfg.rollout = if paper {
            RolloutPolicy::Random
        } else {
            EpisodeConfig::default().rollout
        };
        cfg.guess_cells = if paper {
            GuessCells::All
        } else {
            EpisodeConfig::default().guess_cells
        };
    }
}

/// Everything that fixes an episode (with the scene and the seed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeConfig {
    pub planner: PlannerKind,
    /// Simulations per step (`sims`), or planning time per step when `time_ms` is set.
    pub sims: u64,
    pub time_ms: Option<u64>,
    /// Particles N of the belief.
    pub particles: usize,
    pub params: SearchParams,
    /// Guess-grid resolution (m): 0.02 by default, 0.10 for the ablation.
    pub grid_resolution: f32,
    /// Guess-grid log-odds step `Delta_g`.
    pub delta_g: f32,
    /// UCB1 exploration constant: 5000, a twentieth of `R_max - R_wrong`,
    /// fitted on the held-out tuning scenes (`scenarios/tuning/`), not on the
    /// built-in ones it is reported on (docs/results.md, "Tuning, on held-out
    /// scenes only").
    pub exploration: f64,
    /// Belief-difference weight `C_b` (used by `gpomcp_m` only).
    pub c_b: f64,
    pub rollout: RolloutPolicy,
    /// Rollouts stop once `gamma^depth` falls below this (Algorithm 6's `C_r`).
    /// 0.3 (depth 23 at gamma 0.95) rather than 0.01 (depth 90): the longer
    /// rollouts bought no success per simulation, and shorter ones buy more
    /// simulations in a time budget (docs/results.md, "Rollout cut-off and
    /// rollout policy").
    pub rollout_cutoff: f64,
    /// Root-parallel trees.
    pub threads: usize,
    pub seed: u64,
    /// Expand a tree node at its second visit ([`PlannerConfig::lazy_expansion`]).
    #[serde(default = "lazy_expansion_default")]
    pub lazy_expansion: bool,
    /// Deepest tree level that keeps particle sets ([`PlannerConfig::particle_depth`]).
    #[serde(default = "particle_depth_default")]
    pub particle_depth: u32,
    /// Memory budget of the search trees (MiB, all threads together): it
    /// sets [`PlannerConfig::memory_bytes`], split over the threads' trees.
    #[serde(default = "memory_mib_default")]
    pub memory_mib: u64,
    /// Under a simulation budget, the most histories a grow replays, as a
    /// share of `sims` ([`PlannerConfig::replay_limit`]; the newest are
    /// kept). `None` replays them all. No effect under a time budget.
    #[serde(default)]
    pub replay_share: Option<f64>,
    /// Where the guess may stand ([`GuessCells`]): `Whole` by default (chosen
    /// on the held-out tuning scenes: docs/results.md, "Where a guess could
    /// ever be declared"); a configuration written before the choice existed
    /// reads as `All`, what it ran with.
    #[serde(default)]
    pub guess_cells: GuessCells,
    /// With the [`RolloutPolicy::Cover`] rollout, the tree's nodes expanded
    /// by a guess particle start the move towards the cover goal at
    /// `cover_prior` = (visits, value) (POMCP's smart initialisation,
    /// [`PlannerConfig::prior_count`] and [`PlannerConfig::prior_value`]);
    /// (0, 0): no prior.
    #[serde(default)]
    pub cover_prior: (u32, f64),
}

/// The guess grid's cells that may hold the guessed target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GuessCells {
    /// Every cell of a surface with the target's clearance (MODEL.md section 5).
    #[default]
    All,
    /// Only cells where a target-sized box could show each of its 8 cells in
    /// some configuration's view with the furniture alone occluding (the
    /// map, not the objects): elsewhere the declaring rule (the `n_odds`
    /// smallest log-odds) could never hold, so a guess there can be found
    /// but never declared, and only dilutes what the tree learns.
    Whole,
}

fn memory_mib_default() -> u64 {
    EpisodeConfig::default().memory_mib
}

fn lazy_expansion_default() -> bool {
    EpisodeConfig::default().lazy_expansion
}

fn particle_depth_default() -> u32 {
    EpisodeConfig::default().particle_depth
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            planner: PlannerKind::GpomcpM,
            sims: 2000,
            time_ms: None,
            particles: 1000,
            params: SearchParams::default(),
            grid_resolution: 0.02,
            delta_g: 0.85,
            exploration: 5_000.0,
            c_b: 50_000.0,
            rollout: RolloutPolicy::DeclareOrMove,
            rollout_cutoff: 0.3,
            threads: 1,
            seed: 0,
            lazy_expansion: false,
            particle_depth: u32::MAX,
            memory_mib: MEMORY_MIB_DEFAULT,
            replay_share: None,
            guess_cells: GuessCells::Whole,
            cover_prior: (0, 0.0),
        }
    }
}

/// Default memory budget of the object search's trees (MiB): the planner's
/// share of a robot computer that also runs perception, and what keeps the
/// whole process near 1 GiB at 10 s per step on hidden_3 (docs/results.md,
/// "Memory per simulation"). Budgets of a few thousand simulations per step
/// never reach it.
pub const MEMORY_MIB_DEFAULT: u64 = 640;

impl EpisodeConfig {
    /// Applies a scene's `[reward]` and `[solver]` overrides.
    pub fn with_scene_overrides(mut self, scene: &Scene) -> Self {
        let r = &scene.reward;
        let p = &mut self.params;
        macro_rules! set {
            ($dst:expr, $src:expr) => {
                if let Some(v) = $src {
                    $dst = v.into();
                }
            };
            ($dst:expr, $src:expr, $t:ty) => {
                if let Some(v) = $src {
                    $dst = v as $t;
                }
            };
        }
        set!(p.r_max, r.r_max);
        set!(p.r_min, r.r_min);
        set!(p.r_wrong, r.r_wrong);
        set!(p.gamma, r.gamma);
        set!(p.c_t, r.c_t, f32);
        set!(p.c_d, r.c_d, f32);
        set!(p.n_odds, r.n_odds, usize);
        set!(p.max_steps, r.max_steps, u32);
        let s = &scene.solver;
        set!(self.sims, s.sims, u64);
        if let Some(v) = s.time_ms {
            self.time_ms = Some(v);
        }
        set!(self.exploration, s.exploration);
        set!(self.c_b, s.c_b);
        set!(self.particles, s.particles, usize);
        set!(self.grid_resolution, s.grid_resolution, f32);
        set!(self.memory_mib, s.memory_mib);
        self
    }

    pub fn budget(&self) -> Budget {
        match self.time_ms {
            Some(ms) => Budget::Time(Duration::from_millis(ms)),
            None => Budget::Sims(self.sims),
        }
    }

    /// Bytes per tree of `memory_mib`, shared by the threads' trees.
    pub fn tree_bytes(&self) -> usize {
        pomdp::tree_bytes(self.memory_mib, self.threads)
    }

    /// The planner configuration this episode configuration implies.
    pub fn planner_config(&self) -> PlannerConfig {
        PlannerConfig {
            exploration: self.exploration,
            belief_difference: if self.planner == PlannerKind::GpomcpM {
                self.c_b
            } else {
                0.0
            },
            max_depth: self.params.max_steps,
            rollout_cutoff: self.rollout_cutoff,
            node_particles: self.particles,
            threads: self.threads.max(1),
            reuse: self.planner.reuses_tree(),
            // `Preferred` makes rollouts use the problem's rollout policy;
            // the problem names preferred actions only for the cover rollout.
            knowledge: if self.rollout == RolloutPolicy::Random {
                Knowledge::Legal
            } else {
                Knowledge::Preferred
            },
            prior_count: self.cover_prior.0,
            prior_value: self.cover_prior.1,
            // Fair budgets (issue 12): replayed histories and grow time count
            // against the budget of the next plan, for every planner.
            count_replayed: true,
            replay_limit: match (self.replay_share, self.time_ms) {
                (Some(share), None) => Some((share * self.sims as f64).round() as u64),
                _ => None,
            },
            lazy_expansion: self.lazy_expansion,
            particle_depth: self.particle_depth,
            memory_bytes: self.tree_bytes(),
        }
    }
}

/// Why an episode could not run or stopped early. Steps already taken are
/// kept in the log that comes with it.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    #[error(transparent)]
    Problem(#[from] ProblemError),
    #[error("planner configuration")]
    PlannerConfig(#[from] pomdp::ConfigError),
    #[error("planning")]
    Plan(#[from] pomdp::PlanError),
    #[error("guess grid")]
    Grid(#[from] crate::guess_grid::GridError),
    #[error("robot")]
    Robot(#[from] RobotError),
    #[error("perception")]
    Perception(#[from] PerceiveError),
}

/// An error with every cause behind it, `outer: cause: root`, so that a log
/// line keeps what a chained error holds.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}

/// One object as a step's log reports it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeenObject {
    pub id: usize,
    pub score: f32,
    pub seen_cells: u8,
    pub new: bool,
}

/// One step of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepLog {
    pub step: u32,
    pub action: String,
    pub reward: f64,
    pub planning_ms: f64,
    pub sims: u64,
    pub replayed: u64,
    pub tree_nodes: usize,
    /// Bytes the search trees took after planning, as their memory budget
    /// (`memory_mib`) counts them.
    #[serde(default)]
    pub tree_bytes: usize,
    pub seen: Vec<SeenObject>,
    pub removed: Option<bool>,
    /// Share of particles per target hypothesis ("guess", "object_i", "unknown").
    pub belief: Vec<(String, f32)>,
    /// Particles the filter had to draw afresh.
    pub reinvigorated: usize,
    /// Whether the tree held the real branch (re-rooted) or started fresh.
    pub reused_branch: bool,
    pub grow_ms: Option<f64>,
    pub grow_replayed: Option<u64>,
    pub grow_differs: Option<f64>,
    /// Best root value after planning.
    pub root_value: f64,
}

/// A whole episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLog {
    pub scene: String,
    pub planner: String,
    pub perception: String,
    pub seed: u64,
    pub steps: Vec<StepLog>,
    pub discounted_return: f64,
    pub n_steps: u32,
    /// Declared the true target (needs simulator truth).
    pub success: bool,
    pub declared: Option<usize>,
    /// Set when the episode stopped on an error; the steps before it stand.
    pub error: Option<String>,
    pub objects_detected: usize,
}

/// What an observer of the loop sees after each step (for printing and pictures).
pub struct StepView<'a> {
    pub log: &'a StepLog,
    pub scene: &'a Scene,
    pub known: &'a Known,
    pub belief: &'a SearchBelief,
    pub grid: &'a GuessGrid,
    pub frame: &'a SensorFrame,
    pub observation: &'a Observation,
}

/// What executing an action gave back (Algorithm 1, line 4).
struct Executed {
    frame: SensorFrame,
    reward: f64,
    done: bool,
    /// The object whose real grasp failed at this step, if one did.
    failed_grasp: Option<usize>,
}

/// The state of a running episode: everything Algorithm 1 carries between steps.
struct Loop<'s> {
    scene: &'s Scene,
    cfg: EpisodeConfig,
    problem: Arc<ObjectSearch>,
    planner: Planner<ObjectSearch>,
    known: Known,
    /// Perception id -> index in `known.objects`.
    ids: Vec<Option<usize>>,
    grid: GuessGrid,
    belief: SearchBelief,
    grid_view_cells: Vec<u32>,
    cells_seen: Vec<bool>,
    /// Per configuration, the grid cells its view shows past the furniture:
    /// [`RolloutPolicy::Cover`]'s table (empty for the other rollouts).
    cover_cells: Vec<Vec<u32>>,
    cases: Vec<CellCase>,
    rng: Pcg64Mcg,
    target_size: [f32; 3],
    dropped_objects: usize,
}

/// `scene` with its camera's far plane at most `range` (m): the planner's
/// sight model and guess grid then see no farther than perception does
/// ([`crate::SearchParams::sensor_range`]).
pub fn within_range(scene: &Scene, range: f32) -> Scene {
    let mut s = scene.clone();
    s.robot.camera.far = s.robot.camera.far.min(range);
    s
}

/// Cuts the frame's depth at `range` (m): returns beyond it become no
/// return, as from a camera whose far plane is there.
fn cut_depth(frame: &mut SensorFrame, range: Option<f32>) {
    let (Some(r), Some(f)) = (range, frame.rgbd.as_mut()) else {
        return;
    };
    if f.intrinsics.far > r {
        f.intrinsics.far = r;
        f.depth
            .iter_mut()
            .filter(|d| **d > r)
            .for_each(|d| *d = 0.0);
    }
}

/// Keeps the grid cells whose aim point `frame`'s depth image shows nothing
/// in front of, from the corrected camera pose `camera`: the test
/// perception applies to known objects' boxes (the return nearer than the
/// point by more than three sigma of the depth noise, `map_noise_k z^2`, at
/// least `absent_tolerance`). [`SearchParams::grid_depth_test`].
fn retain_depth_seen(
    cells: &mut Vec<u32>,
    grid: &SurfaceGrid,
    frame: &world::RgbdFrame,
    camera: &nalgebra::Isometry3<f32>,
) {
    let pc = perception::PipelineConfig::default();
    let world_to_cam = camera.inverse();
    cells.retain(|&c| {
        grid.aim(c as usize).is_none_or(|[x, y, z]| {
            perception::freespace::depth_sees(
                &frame.depth,
                &frame.intrinsics,
                &world_to_cam,
                &nalgebra::Point3::new(x, y, z),
                pc.map_noise_k,
                pc.absent_tolerance,
            )
        })
    });
}

/// Runs one episode. Errors before the first step come back as `Err`; an
/// error later (robot or perception) ends the episode with the steps taken
/// so far and the error recorded in the log.
pub fn run_episode(
    scene: &Scene,
    cfg: &EpisodeConfig,
    robot: &mut dyn Robot,
    perceiver: &mut dyn Perceiver,
    observer: &mut dyn FnMut(&StepView),
) -> Result<EpisodeLog, EpisodeError> {
    let ranged = cfg.params.sensor_range.map(|r| within_range(scene, r));
    let scene = ranged.as_ref().unwrap_or(scene);
    let mut lp = Loop::new(scene, cfg.clone())?;
    let mut log = EpisodeLog {
        scene: scene.name.clone(),
        planner: cfg.planner.name().into(),
        perception: perceiver.name().into(),
        seed: cfg.seed,
        steps: Vec::new(),
        discounted_return: 0.0,
        n_steps: 0,
        success: false,
        declared: None,
        error: None,
        objects_detected: 0,
    };
    let mut frame = robot.sense()?;
    cut_depth(&mut frame, cfg.params.sensor_range);
    let obs = perceiver.perceive(&frame)?;
    lp.integrate(&obs, frame.rgbd.as_ref(), None);
    lp.belief = SearchBelief::initial(
        &lp.problem,
        &lp.known,
        &lp.grid,
        lp.target_size,
        cfg.particles,
        &mut lp.rng,
    );
    let mut discount = 1.0;
    while log.n_steps < cfg.params.max_steps {
        match lp.step(robot, perceiver, &mut log, observer) {
            Ok((reward, done)) => {
                log.discounted_return += discount * reward;
                discount *= cfg.params.gamma;
                log.n_steps += 1;
                if done {
                    break;
                }
            }
            Err(e) => {
                log.error = Some(error_chain(&e));
                break;
            }
        }
    }
    log.objects_detected = lp.known.objects.len();
    Ok(log)
}

impl<'s> Loop<'s> {
    fn new(scene: &'s Scene, cfg: EpisodeConfig) -> Result<Self, EpisodeError> {
        let problem = Arc::new(ObjectSearch::new(
            scene,
            cfg.params,
            cfg.rollout,
            cfg.planner.uses_guess(),
        )?);
        let planner = Planner::new(problem.clone(), cfg.planner_config())?;
        let t = scene.target_size;
        let target_size = [t.x, t.y, t.z];
        let mut grid = GuessGrid::new(
            SurfaceGrid::new(scene, cfg.grid_resolution),
            &scene.surfaces,
            scene.target_min_height(),
            cfg.delta_g,
            cfg.params.l_max,
        )?;
        if cfg.guess_cells == GuessCells::Whole {
            grid.restrict(|b| problem.sight.shows_whole(b), target_size);
        }
        let n = grid.len();
        let cover_cells = if cfg.rollout == RolloutPolicy::Cover {
            cover_table(&problem.sight, &grid)
        } else {
            Vec::new()
        };
        let known = Known {
            conf: problem.prior.conf,
            step: 0,
            grasp_failed_here: 0,
            objects: Vec::new(),
        };
        let rng = Pcg64Mcg::seed_from_u64(pomdp::util::mix_seed(cfg.seed, 0x9e37));
        Ok(Self {
            scene,
            problem,
            planner,
            known,
            ids: Vec::new(),
            grid,
            belief: SearchBelief {
                particles: Vec::new(),
                size: cfg.particles,
                reinvigorated: 0,
            },
            grid_view_cells: Vec::new(),
            cells_seen: vec![false; n],
            cover_cells,
            cases: Vec::with_capacity(n),
            rng,
            target_size,
            dropped_objects: 0,
            cfg,
        })
    }

    /// One pass of Algorithm 1's loop: plan (line 3), execute (line 4),
    /// perceive (line 5), filter (line 6), then grow the planner's state
    /// space by what was discovered. Returns the real reward and whether the
    /// episode ended.
    fn step(
        &mut self,
        robot: &mut dyn Robot,
        perceiver: &mut dyn Perceiver,
        log: &mut EpisodeLog,
        observer: &mut dyn FnMut(&StepView),
    ) -> Result<(f64, bool), EpisodeError> {
        self.set_cover_goal();
        let plan = self
            .planner
            .plan(&self.belief.particles, self.cfg.budget(), &mut self.rng)?;
        let mut executed = self.execute(robot, plan.action, log)?;
        cut_depth(&mut executed.frame, self.cfg.params.sensor_range);
        let n_before = self.known.objects.len();
        let (obs, real_key) = self.perceive(perceiver, &executed.frame, n_before)?;
        if executed.done {
            executed.reward = executed.reward.max(self.cfg.params.r_wrong);
        }
        let reused_branch = self.filter(plan.action, n_before, &real_key, executed.failed_grasp);
        let grow =
            (self.known.objects.len() > n_before && !executed.done).then(|| self.grow(n_before));
        if self.known.step >= self.cfg.params.max_steps {
            executed.done = true;
        }
        let step_log = self.step_log(&plan, &executed, &obs, reused_branch, grow);
        observer(&StepView {
            log: &step_log,
            scene: self.scene,
            known: &self.known,
            belief: &self.belief,
            grid: &self.grid,
            frame: &executed.frame,
            observation: &obs,
        });
        log.steps.push(step_log);
        Ok((executed.reward, executed.done))
    }

    /// Algorithm 1, line 4: has the robot carry out `a` and folds what it
    /// reports (configuration, grasp outcome) into the known state. A declare
    /// whose rule does not hold on the real log-odds is a no-op that costs
    /// R_min (the robot only re-senses).
    fn execute(
        &mut self,
        robot: &mut dyn Robot,
        a: Action,
        log: &mut EpisodeLog,
    ) -> Result<Executed, EpisodeError> {
        let p = self.cfg.params;
        let (frame, reward, done) = match a {
            Action::DeclareObject(i) => {
                let k = &self.known.objects[i as usize];
                if self.problem.object_declarable(i as usize, &k.as_state()) {
                    let f = robot.execute(Command::Declare(k.obox))?;
                    let hit = f
                        .truth
                        .as_ref()
                        .and_then(|t| t.declared_target)
                        .unwrap_or(false);
                    log.success = hit;
                    log.declared = Some(i as usize);
                    (f, if hit { p.r_max } else { p.r_wrong }, true)
                } else {
                    (robot.sense()?, p.r_min, false)
                }
            }
            _ => (robot.execute(self.command(a))?, p.r_min, false),
        };
        self.known.conf = frame.conf;
        self.known.step += 1;
        let failed_grasp = self.record_grasp(a, frame.removed);
        Ok(Executed {
            frame,
            reward,
            done,
            failed_grasp,
        })
    }

    /// Algorithm 1, line 5: the observation of the new frame (Algorithm 7 in
    /// the perceiver), folded into the known objects; returns it with its key
    /// restricted to the `n_before` objects the tree knew.
    fn perceive(
        &mut self,
        perceiver: &mut dyn Perceiver,
        frame: &SensorFrame,
        n_before: usize,
    ) -> Result<(Observation, ObsKey), EpisodeError> {
        let obs = perceiver.perceive(frame)?;
        let real_key = self.integrate(&obs, frame.rgbd.as_ref(), Some(n_before));
        Ok((obs, real_key))
    }

    /// Algorithm 1, line 6 (MODEL.md section 6): the survivors of the tree
    /// node(s) that match the real observation, known parts overwritten,
    /// guesses redrawn where contradicted, reinvigorated. Returns whether a
    /// branch of the tree matched (and was kept for reuse).
    fn filter(
        &mut self,
        a: Action,
        n_before: usize,
        real_key: &ObsKey,
        failed_grasp: Option<usize>,
    ) -> bool {
        let survivors = self
            .planner
            .advance_where(a, |o: &ObsKey| o.restricted(n_before) == *real_key);
        let reused_branch = survivors.is_some();
        self.belief.update(
            &survivors.unwrap_or_default(),
            &self.problem,
            &self.known,
            n_before,
            &self.grid,
            &self.cells_seen,
            self.target_size,
            &mut self.rng,
        );
        if let Some(i) = failed_grasp {
            self.belief.redraw_movable(
                i,
                self.known.objects[i].movable_probability(),
                &mut self.rng,
            );
        }
        reused_branch
    }

    /// The growing state space (Algorithms 3 and 5): the objects discovered
    /// this step, from index `n_before` on, join every stored history.
    fn grow(&mut self, n_before: usize) -> GrowStats {
        let discovery = Discovery {
            objects: self.known.objects[n_before..]
                .iter()
                .map(TrackedObject::as_new_object)
                .collect(),
        };
        self.planner.grow(&discovery)
    }

    /// The step's line of the episode log.
    fn step_log(
        &self,
        plan: &PlanOutcome<Action>,
        executed: &Executed,
        obs: &Observation,
        reused_branch: bool,
        grow: Option<GrowStats>,
    ) -> StepLog {
        let root_value = plan
            .root
            .iter()
            .filter(|r| r.visits > 0)
            .map(|r| r.value)
            .fold(f64::MIN, f64::max);
        StepLog {
            step: self.known.step,
            action: plan.action.to_string(),
            reward: executed.reward,
            planning_ms: plan.elapsed.as_secs_f64() * 1e3,
            sims: plan.sims,
            replayed: plan.replayed,
            tree_nodes: plan.tree_nodes,
            tree_bytes: plan.tree_bytes,
            seen: obs
                .objects
                .iter()
                .map(|r| SeenObject {
                    id: r.id,
                    score: r.score,
                    seen_cells: r.seen_cells,
                    new: obs.new_objects.contains(&r.id),
                })
                .collect(),
            removed: executed.frame.removed,
            belief: self.belief_summary(),
            reinvigorated: self.belief.reinvigorated,
            reused_branch,
            grow_ms: grow.map(|g| g.elapsed.as_secs_f64() * 1e3),
            grow_replayed: grow.map(|g| g.histories_replayed),
            grow_differs: grow.map(|g| g.differs_share),
            root_value,
        }
    }
    /// Folds the outcome of a real grasp into the known state; returns the
    /// object whose grasp failed, if one did.
    fn record_grasp(&mut self, a: Action, removed: Option<bool>) -> Option<usize> {
        if matches!(a, Action::MoveBase(_)) {
            self.known.grasp_failed_here = 0;
        }
        let (Action::RemoveObject(i), Some(ok)) = (a, removed) else {
            return None;
        };
        let k = &mut self.known.objects[i as usize];
        if ok {
            k.movable = Some(true);
            k.removed = true;
            None
        } else {
            k.failed_grasps += 1;
            self.known.grasp_failed_here |= 1 << i;
            Some(i as usize)
        }
    }

    fn command(&self, a: Action) -> Command {
        match a {
            Action::MoveBase(i) => Command::MoveBase(i as usize),
            Action::MoveLift(k) => Command::MoveLift(k as usize),
            Action::MoveHead(j) => Command::MoveHead(j as usize),
            Action::RemoveObject(i) => Command::Remove(self.known.objects[i as usize].obox),
            Action::DeclareObject(i) => Command::Declare(self.known.objects[i as usize].obox),
            // Never legal at the root (depth 0), so the planner cannot pick it.
            Action::DeclareGuess => Command::MoveHead(self.known.conf.head as usize),
        }
    }

    /// Folds one real observation into the known state and the guess grid.
    /// Returns the coarse key of the objects known before it (`n_before`),
    /// the part of the observation the old tree could have predicted.
    /// `frame` is the observation's RGB-D frame, when the robot sent one
    /// ([`SearchParams::grid_depth_test`]).
    fn integrate(
        &mut self,
        obs: &Observation,
        frame: Option<&world::RgbdFrame>,
        n_before: Option<usize>,
    ) -> ObsKey {
        let p = self.cfg.params;
        let mut key = ObsKey::default();
        let mut seen_boxes: Vec<(OBox, bool)> = Vec::new();
        let mut delivered = [0u8; MAX_OBJECTS];
        for r in &obs.objects {
            if r.id >= self.ids.len() {
                self.ids.resize(r.id + 1, None);
            }
            let idx = match self.ids[r.id] {
                Some(i) => i,
                None if self.known.objects.len() < MAX_OBJECTS => {
                    let grasp_from = crate::problem::grasp_mask(&self.scene.robot, &r.obox);
                    self.known.objects.push(TrackedObject {
                        obox: r.obox,
                        r_move: r.r_move,
                        log_odds: [0.0; 8],
                        removed: false,
                        movable: None,
                        failed_grasps: 0,
                        obstacle: false,
                        grasp_from,
                        mean_score: 0.0,
                        last_score: 0.5,
                        decisiveness: 0.0,
                        evidence: 0.0,
                        reports: 0,
                        ceiling: u8::MAX,
                        misses: 0,
                    });
                    self.ids[r.id] = Some(self.known.objects.len() - 1);
                    self.known.objects.len() - 1
                }
                None => {
                    self.dropped_objects += 1;
                    tracing::warn!(
                        "more than {MAX_OBJECTS} objects detected: ignoring perception id {}",
                        r.id
                    );
                    continue;
                }
            };
            let k = &mut self.known.objects[idx];
            if k.removed {
                // MODEL.md section 4: observations cover the non-removed
                // objects. Perception may still report a removed object (seen
                // absent where it stood); its evidence would only break the
                // match of the real observation with the tree's branches.
                continue;
            }
            delivered[idx] |= r.seen_cells;
            let was_obstacle = k.obstacle;
            k.obox = r.obox;
            k.r_move = r.r_move;
            k.report(r.score, r.seen_cells, &p);
            seen_boxes.push((r.obox, r.score >= 0.5));
            if n_before.is_some_and(|n| idx < n) && !was_obstacle && r.seen_cells != 0 {
                let o = if r.score >= 0.5 {
                    Outcome::Target
                } else {
                    Outcome::NonTarget
                };
                key.set(ObsKey::object_slot(idx), o);
            }
        }
        // A sliver of another object is no object of its own: not the target.
        for &id in &obs.absorbed {
            if let Some(Some(i)) = self.ids.get(id) {
                self.known.objects[*i].obstacle = true;
            }
        }
        self.record_delivered(&delivered);
        let depth = frame.filter(|_| p.grid_depth_test);
        self.update_grid(&obs.camera_pose, depth, &seen_boxes);
        key
    }

    /// Records, for the tree's detection model, the cells each known object
    /// showed in this frame (none if it was not reported): [`crate::delivered`];
    /// sets the cells each one's declaring rule counts
    /// ([`SearchParams::deliverable_cells`]); and counts the misses of objects the view shows well
    /// ([`SearchParams::miss_likelihood`]).
    fn record_delivered(&mut self, cells: &[u8; MAX_OBJECTS]) {
        let d = &self.problem.delivered;
        let objects = &mut self.known.objects;
        let active = world::active_mask(objects.iter().map(|k| !k.removed));
        d.set_real_active(active);
        let cfg = self.problem.conf_index(self.known.conf);
        let boxes: Vec<OBox> = objects.iter().map(|k| k.obox).collect();
        for (i, k) in objects.iter_mut().enumerate() {
            if k.removed {
                continue;
            }
            d.record(i, cfg, cells[i]);
            if cells[i] == 0 {
                let shown = self.problem.sight.cells(cfg, &k.obox, &boxes, active, i);
                if shown.count_ones() >= crate::delivered::MISS_CELLS {
                    k.misses += 1;
                }
            }
        }
        if self.problem.counted().is_some() {
            let sight = &self.problem.sight;
            for (i, k) in objects.iter().enumerate().filter(|(_, k)| !k.removed) {
                d.set_counted(i, |c| sight.cells(c, &k.obox, &boxes, active, i));
            }
        }
    }

    /// Appendix A's grid update from the corrected camera pose: cells seen
    /// past furniture and the detected (non-removed) objects, and, given the
    /// frame's depth, not behind anything it shows in front of them.
    fn update_grid(
        &mut self,
        camera: &nalgebra::Isometry3<f32>,
        depth: Option<&world::RgbdFrame>,
        seen_boxes: &[(OBox, bool)],
    ) {
        let view = View::new(*camera, &self.scene.robot.intrinsics());
        let boxes: Vec<OBox> = self.known.objects.iter().map(|k| k.obox).collect();
        let active = world::active_mask(self.known.objects.iter().map(|k| !k.removed));
        world::visible_grid_cells(
            &view,
            &self.grid.grid,
            &self.problem.sight.occluders,
            &boxes,
            active,
            &mut self.grid_view_cells,
        );
        if let Some(f) = depth {
            retain_depth_seen(&mut self.grid_view_cells, &self.grid.grid, f, camera);
        }
        self.cells_seen.iter_mut().for_each(|c| *c = false);
        for &c in &self.grid_view_cells {
            self.cells_seen[c as usize] = true;
        }
        let mut cases = std::mem::take(&mut self.cases);
        self.grid.classify(&self.cells_seen, seen_boxes, &mut cases);
        self.grid.update(&cases);
        self.cases = cases;
    }

    /// [`RolloutPolicy::Cover`]'s goal for the coming plan: the configuration
    /// whose view shows the most of the guess grid's probability (the
    /// current one among equals), none when the grid holds nothing any view shows.
    fn set_cover_goal(&self) {
        if self.cover_cells.is_empty() {
            return;
        }
        let here = self.problem.conf_index(self.known.conf);
        // The detected objects occlude too: a view across them shows the
        // cells behind them no more than the real camera would. Each row
        // already holds only cells the furniture lets through, hence the
        // all-ones static mask.
        let boxes: Vec<OBox> = self.known.objects.iter().map(|k| k.obox).collect();
        let active = world::active_mask(self.known.objects.iter().map(|k| !k.removed));
        let all = vec![u64::MAX; self.grid.len().div_ceil(64)];
        let mut seen = Vec::new();
        let mass: Vec<f64> = self
            .cover_cells
            .iter()
            .zip(&self.problem.sight.views)
            .map(|(cells, view)| {
                world::visible_grid_subset_masked(
                    view,
                    &self.grid.grid,
                    &all,
                    cells,
                    &boxes,
                    active,
                    &mut seen,
                );
                seen.iter()
                    .map(|&i| self.grid.probability(i as usize))
                    .sum()
            })
            .collect();
        self.problem.cover_goal.store(
            cover_goal(&mass, here),
            std::sync::atomic::Ordering::Relaxed,
        );
    }

    fn belief_summary(&self) -> Vec<(String, f32)> {
        let mut out = Vec::new();
        if self.cfg.planner.uses_guess() {
            out.push(("guess".into(), self.belief.target_share(Target::Guess)));
        } else {
            out.push(("unknown".into(), self.belief.target_share(Target::Unknown)));
        }
        for i in 0..self.known.objects.len() {
            out.push((
                format!("object_{i}"),
                self.belief.target_share(Target::Object(i as u8)),
            ));
        }
        out
    }
}

/// The configuration whose view holds the most probability (`mass[v]`),
/// `here` among equals; [`crate::problem::NO_GOAL`] when none holds any.
fn cover_goal(mass: &[f64], here: usize) -> u32 {
    mass.iter()
        .enumerate()
        .filter(|&(_, &m)| m > 0.0)
        .max_by(|a, b| a.1.total_cmp(b.1).then((a.0 == here).cmp(&(b.0 == here))))
        .map_or(crate::problem::NO_GOAL, |(v, _)| v as u32)
}

/// The grid cells each configuration's view shows past the furniture alone,
/// in the sight's configuration order.
fn cover_table(sight: &crate::problem::Sight, grid: &GuessGrid) -> Vec<Vec<u32>> {
    let mut cells = Vec::new();
    sight
        .views
        .iter()
        .map(|v| {
            world::visible_grid_cells(v, &grid.grid, &sight.occluders, &[], 0, &mut cells);
            cells.clone()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// hidden_1 and the rendered frame of its start configuration.
    fn hidden_1_start() -> (Scene, SensorFrame) {
        let scene = Scene::builtin("hidden_1").unwrap();
        let mut robot = crate::sim::SimRobot::new(
            scene.clone(),
            crate::sim::LocalizationNoise::default(),
            true,
            1,
        );
        let frame = robot.sense().unwrap();
        (scene, frame)
    }

    /// With a sensor range the frame's depth stops there, and the planner's
    /// camera with it; without one nothing changes.
    #[test]
    fn the_sensor_range_cuts_the_frames_depth_and_the_planners_far_plane() {
        let (scene, frame) = hidden_1_start();
        let depth = |f: &SensorFrame| f.rgbd.as_ref().unwrap().depth.clone();
        let raw = depth(&frame);
        assert!(
            raw.iter().any(|&d| d > 3.0),
            "hidden_1's start sees past 3 m"
        );
        let mut same = frame.clone();
        cut_depth(&mut same, None);
        assert_eq!(depth(&same), raw);
        let mut cut = frame.clone();
        cut_depth(&mut cut, Some(3.0));
        assert_eq!(cut.rgbd.as_ref().unwrap().intrinsics.far, 3.0);
        for (c, r) in depth(&cut).iter().zip(&raw) {
            assert_eq!(*c, if *r > 3.0 { 0.0 } else { *r });
        }
        assert_eq!(within_range(&scene, 3.0).robot.camera.far, 3.0);
        assert_eq!(
            within_range(&scene, 9.0).robot.camera.far,
            scene.robot.camera.far
        );
    }

    /// The cover goal is the view that holds the most probability, the
    /// robot's own among equals, and none where no view holds any.
    #[test]
    fn the_cover_goal_is_the_view_that_shows_most_guess_mass() {
        assert_eq!(cover_goal(&[0.2, 0.5, 0.15, 0.0], 0), 1);
        assert_eq!(cover_goal(&[0.1, 0.1, 0.0], 1), 1);
        assert_eq!(cover_goal(&[0.1, 0.1, 0.0], 0), 0);
        assert_eq!(
            cover_goal(&[0.1, 0.1, 0.0], 2),
            1,
            "the last of equals otherwise"
        );
        assert_eq!(cover_goal(&[0.0], 0), crate::problem::NO_GOAL);
    }

    /// On a built-in scene every configuration's row of the cover table holds
    /// cells the grid has, and some configuration sees a good part of it.
    #[test]
    fn the_cover_table_lists_what_each_view_shows_of_the_grid() {
        let scene = Scene::builtin("hidden_2").unwrap();
        let p = ObjectSearch::new(
            &scene,
            crate::SearchParams::default(),
            RolloutPolicy::Cover,
            true,
        )
        .unwrap();
        let grid = GuessGrid::for_scene(&scene).unwrap();
        let t = cover_table(&p.sight, &grid);
        assert_eq!(t.len(), p.sight.views.len());
        assert!(t.iter().flatten().all(|&i| (i as usize) < grid.len()));
        let most = t.iter().map(Vec::len).max().unwrap();
        assert!(
            most * 20 > grid.len(),
            "the best view shows {most} of {} cells",
            grid.len()
        );
    }

    /// The depth test leaves unseen the grid cells behind objects the planner
    /// does not know of (none here): on hidden_1's start view, the cells it
    /// keeps are those the true boxes leave visible, to within one in twenty
    /// (it loses some seen at a grazing angle, where the pixel's ray meets the
    /// board a little before the cell's aim point: no evidence, not wrong
    /// evidence).
    #[test]
    fn the_depth_test_keeps_the_cells_that_nothing_unknown_hides() {
        let (scene, frame) = hidden_1_start();
        let truth = frame.truth.as_ref().unwrap();
        let rgbd = frame.rgbd.as_ref().unwrap();
        let grid = GuessGrid::for_scene(&scene).unwrap();
        let view = View::new(truth.camera_pose, &scene.robot.intrinsics());
        let occ = world::visibility::Occluders::from_scene(&scene);
        let mut no_objects = Vec::new();
        world::visible_grid_cells(&view, &grid.grid, &occ, &[], 0, &mut no_objects);
        let boxes: Vec<OBox> = scene.objects.iter().map(|o| o.obox).collect();
        let mut truly = Vec::new();
        let all = world::active_mask(boxes.iter().map(|_| true));
        world::visible_grid_cells(&view, &grid.grid, &occ, &boxes, all, &mut truly);
        assert!(
            truly.len() + 5 < no_objects.len(),
            "the objects hide some cells"
        );
        let mut tested = no_objects.clone();
        retain_depth_seen(&mut tested, &grid.grid, rgbd, &truth.camera_pose);
        let missing = truly.iter().filter(|c| !tested.contains(c)).count();
        let extra = tested.iter().filter(|c| !truly.contains(c)).count();
        let hidden = no_objects.len() - truly.len();
        assert!(
            missing * 20 <= truly.len() && extra * 20 <= hidden,
            "{} cells seen past furniture, {} past the objects too; the depth test keeps {}: {missing} of the visible ones lost, {extra} hidden ones kept",
            no_objects.len(),
            truly.len(),
            tested.len()
        );
    }

    /// `memory_mib` is shared by the threads' trees.
    #[test]
    fn the_memory_budget_is_split_over_the_trees() {
        let cfg = EpisodeConfig::default();
        assert_eq!(cfg.planner_config().memory_bytes, 640 << 20);
        let cfg = EpisodeConfig {
            memory_mib: 512,
            threads: 2,
            ..EpisodeConfig::default()
        };
        assert_eq!(cfg.planner_config().memory_bytes, 512 * 1024 * 1024 / 2);
    }

    /// `replay_share` is a share of a simulation budget; a time budget has
    /// no count to take it of.
    #[test]
    fn the_replay_share_limits_a_grow_to_a_share_of_the_steps_simulations() {
        assert_eq!(EpisodeConfig::default().planner_config().replay_limit, None);
        let cfg = EpisodeConfig {
            replay_share: Some(0.25),
            ..EpisodeConfig::default()
        };
        assert_eq!(cfg.planner_config().replay_limit, Some(500));
        let timed = EpisodeConfig {
            time_ms: Some(1000),
            ..cfg
        };
        assert_eq!(timed.planner_config().replay_limit, None);
    }
}
