//! The object-search POMDP's constants (MODEL.md section 3), overridable per scene.

use serde::{Deserialize, Serialize};
use world::limits::{self, LimitError};

/// Reward values, the declaring rule and the detection model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchParams {
    /// Reward for declaring the target.
    pub r_max: f64,
    /// Cost of every action that does not end the episode.
    pub r_min: f64,
    /// Reward for declaring a non-target.
    pub r_wrong: f64,
    /// Discount factor.
    pub gamma: f64,
    /// The declaring rule averages the `n_odds` smallest (or, for obstacles,
    /// largest) of an object's 8 cell log-odds.
    pub n_odds: usize,
    /// Declare threshold `C_t`: mean of the `n_odds` smallest log-odds must exceed it.
    pub c_t: f32,
    /// Obstacle threshold `C_d`: mean of the `n_odds` largest below it marks an obstacle.
    pub c_d: f32,
    /// Episode length limit (steps).
    pub max_steps: u32,
    /// Simulated detection accuracy `p_d` used inside the planner.
    pub p_detect: f32,
    /// Clamp of every cell log-odds, `[-L_max, L_max]`.
    pub l_max: f32,
    /// The planner's sensor model: a view sees an object only when it shows
    /// at least this many of its 8 cells. 1 for the oracle, which reports any
    /// sliver; the point-cloud pipeline needs more of an object to cluster
    /// and score it ([`crate::pointcloud::MIN_CELLS_SEEN`]).
    #[serde(default = "default_min_cells_seen")]
    pub min_cells_seen: u32,
    /// Which log-odds the obstacle rule averages (MODEL.md section 3).
    #[serde(default)]
    pub obstacle_rule: ObstacleRule,
    /// Whether the tree simulates each detected object's detections with
    /// that object's own detection probability (Algorithm 7 feeds it to the
    /// tree) rather than the one global `p_detect`.
    #[serde(default)]
    pub per_object_detection: bool,
    /// Whether perception's score of an object is a running estimate that
    /// each view refines (the point cloud's moving average) rather than an
    /// independent draw per view (the oracle). Then the views of one object
    /// are not independent evidence: each cell's log-odds is capped at
    /// [`Self::score_ceiling`] of the object's latest score, in the belief
    /// and in the tree, so that a look-alike seen view after view at a
    /// middling score cannot pass the declaring rule.
    #[serde(default)]
    pub correlated_scores: bool,
    /// Whether the tree's detection model sees from a view the cells the
    /// real pipeline last reported from it, where the robot has been there,
    /// instead of the sight model's ([`crate::delivered`]): on
    /// with the point cloud, whose detections miss partly hidden objects
    /// that the sight model counts as seen; off with the oracle, which
    /// reports what the sight model says.
    #[serde(default)]
    pub delivered_views: bool,
    /// Whether the declaring rule of a detected object counts only the
    /// cells that some view can still deliver ([`crate::delivered`]): a cell
    /// that no configuration's view shows, by the pipeline's record where
    /// it has one and by the sight model elsewhere, keeps its prior
    /// log-odds forever and would make the object undeclarable however
    /// often its other cells are seen (one_side's mill, reported from one
    /// view only with 7 of its 8 cells). Only with
    /// [`Self::delivered_views`]; never fewer than
    /// [`MIN_COUNTED_CELLS`] cells.
    #[serde(default)]
    pub deliverable_cells: bool,
    /// Whether an object the robot has put away stays a candidate target
    /// of the belief's particles. A removed object can be neither seen nor
    /// declared, in the model and in the simulator, so a particle whose
    /// target it is earns the same whatever the robot does next: it plans
    /// nothing and only thins out the particles that do. Kept, such
    /// particles also survive every later view (none can contradict them)
    /// while those of the guess and of the objects still in view die off,
    /// so a removed object seen once at a low score came to hold most of
    /// the belief (hidden_3 seed 2: 0.26 when put away, 0.93 twenty steps
    /// later, the robot wandering until step 50). Off (the default) drops
    /// them: the belief plans for the worlds where the target can still be
    /// found, and the declaring rule, which reads the object's own cells
    /// and not the particles' shares, still guards every declare.
    #[serde(default)]
    pub removed_candidates: bool,
    /// The farthest depth perception uses and the planner's camera range
    /// with it (m; `None`: the scene camera's `far`): the episode cuts each
    /// frame's depth there and plans with that far plane, so that the tree
    /// expects to see only what the pipeline can segment
    /// (`--sensor-range`; off by default, see [`crate::pointcloud::sensor_range`]).
    #[serde(default)]
    pub sensor_range: Option<f32>,
    /// Whether the guess grid's cells count as seen only where the frame's
    /// depth image agrees: a cell the sight model shows (past furniture and
    /// the known objects' boxes) is left unseen when the depth return at its
    /// aim point is nearer than the point (beyond the depth noise), as when
    /// an object the pipeline boxed too small or never reported stands in
    /// front of it. Only frames with depth are tested (the point cloud's; the
    /// oracle's boxes are the truth). `--grid-depth-test`; off: level with
    /// it on the held-out tuning scenes and on the built-in ones
    /// (docs/results.md, "Point cloud against the oracle").
    #[serde(default)]
    pub grid_depth_test: bool,
    /// Likelihood ratio, real object against phantom, of a miss: a real
    /// frame from a view that the sight model says shows at least
    /// [`crate::delivered::MISS_CELLS`] of a known object's cells, and no
    /// report of it. A phantom (a sliver of furniture seen once) is never
    /// reported again; a real object is missed about one time in ten from
    /// such views. Each miss multiplies the object's weight as the target of
    /// a freshly drawn particle by this; 1 ignores misses.
    #[serde(default = "default_miss_likelihood")]
    pub miss_likelihood: f32,
    /// How a freshly drawn particle weighs each detected object as its
    /// target (MODEL.md section 6).
    #[serde(default)]
    pub target_weights: TargetWeights,
    /// How it weighs the guess (the target not among the detected objects).
    #[serde(default)]
    pub guess_share: GuessShare,
}

/// The weight of the guess as the target of a freshly drawn particle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GuessShare {
    /// The share of usable grid cells never seen
    /// ([`crate::guess_grid::GuessGrid::unseen_share`]): one empty view of a cell rules
    /// it out, as it does for a sensor that never misses (the oracle).
    #[default]
    Unseen,
    /// The grid cells' mean likelihood ratio
    /// ([`crate::guess_grid::GuessGrid::likelihood_share`]): each empty view of a cell
    /// scales its share by `exp(-Delta_g)`, evidence of the strength the
    /// objects' odds weights take from a low score.
    Likelihood,
    /// The expected number of objects on the cells never seen, at the
    /// density the seen cells showed: `U (1 + n) / (2 - U)` for an unseen
    /// share `U` and `n` detected objects, the posterior mean of a Poisson
    /// density with a Gamma(1, 1 room) prior. "The target is one of the
    /// room's objects" then weighs each detected object at 1 (times its
    /// odds, [`TargetWeights::Odds`]) and the hidden ones at their expected
    /// count, where [`Self::Unseen`] weighs all the hidden ones together
    /// like a single detected object: with eight objects detected and a
    /// fifth of the room unseen, 0.2 against 1.0. An option: on the tuning
    /// scenes it does worse than the unseen share (docs/results.md, "What
    /// the gap to the oracle is made of").
    Density,
}

impl GuessShare {
    /// The guess's weight on `grid` with `detected` objects detected.
    pub fn weight(self, grid: &crate::guess_grid::GuessGrid, detected: usize) -> f32 {
        match self {
            Self::Unseen => grid.unseen_share(),
            Self::Likelihood => grid.likelihood_share(),
            Self::Density => {
                let u = grid.unseen_share();
                u * (1.0 + detected as f32) / (2.0 - u)
            }
        }
    }
}

/// The weight of a detected object as the target of a particle drawn
/// afresh, from `L`, the mean of its 8 cell log-odds; the guess weighs the
/// grid's unseen share, at most 1, what an object without evidence weighs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetWeights {
    /// `exp(L)`, the object's odds: "object i is the target" for one i
    /// excludes every other, so the posterior over the candidates is the
    /// prior times each one's likelihood ratio. An object seen once and
    /// scored 0.05 weighs 0.3 against 150 for one scored 0.95 view after
    /// view.
    #[default]
    Odds,
    /// `sigma(L)` (MODEL.md section 6 as first written): each object's own
    /// probability, saturating at 1, so that eight slivers seen once at 0.05
    /// (0.23 each) outweigh the target seen ten times at 0.95.
    Sigmoid,
    /// `exp(L)` times the object's footprint as a share of the guess grid's
    /// usable area: the prior that the target stands under it if it stands
    /// on a uniformly drawn cell, on the same scale as the guess's unseen
    /// share. A look-alike seen often at 0.6 then weighs less than a tenth
    /// of the room never seen.
    Footprint,
    /// The odds `s / (1 - s)` of the object's latest score `s`, within
    /// [`SCORE_ODDS_RANGE`]: with a score calibrated on balanced classes
    /// that is the likelihood ratio of what the detector saw, counted once
    /// whatever the number of views, as correlated scores read them
    /// ([`SearchParams::correlated_scores`]). `exp(L)` caps one report's
    /// ratio at `exp(Delta)` = 4 either way, so a new object seen once at
    /// 0.05 weighs 0.3, often more than the room's unseen share, and took
    /// the belief from the guess (two_deep: a second track of the flour
    /// bag, 0.86 from one report); here it weighs 0.05, and an object at
    /// 0.95 weighs 19. An option: on the tuning scenes it does worse than
    /// the odds (docs/results.md, "What the gap to the oracle is made of").
    Score,
    /// `exp(E)`, E the object's summed report evidence
    /// ([`crate::belief::TrackedObject::evidence`]): each report's
    /// `logit(s)`, clamped to `Delta` as on the cells, counted once for the
    /// object as a whole however many of its cells the view showed. The
    /// score is a verdict on the whole object (it is the target or not),
    /// while `exp(L)` averages over all 8 cells, so a report on 4 of them
    /// moves the odds by half its evidence and a partly hidden object
    /// keeps its weight: 0.5 after one look at 0.2 where Bayes' rule with
    /// the tree's `p_d` gives 0.25, and a target peeking out on 3 cells at
    /// 0.96 weighs 1.7 where it should weigh 4.
    Reports,
}

/// The odds a [`TargetWeights::Score`] weight is kept within (scores 0.02
/// to 0.98): one score must neither rule an object out nor make it proof.
pub const SCORE_ODDS_RANGE: (f32, f32) = (0.02 / 0.98, 0.98 / 0.02);

impl TargetWeights {
    /// The weight of an object whose mean cell log-odds is `l`, whose
    /// summed report evidence is `evidence`, whose footprint is
    /// `footprint_share` of the grid's usable area and whose latest score
    /// is `score`.
    pub fn of(self, l: f32, evidence: f32, footprint_share: f32, score: f32) -> f32 {
        match self {
            Self::Odds => l.exp(),
            Self::Reports => evidence.exp(),
            Self::Sigmoid => sigmoid(l),
            Self::Footprint => l.exp() * footprint_share,
            Self::Score => {
                let (lo, hi) = SCORE_ODDS_RANGE;
                (score / (1.0 - score).max(1e-6)).clamp(lo, hi)
            }
        }
    }
}

/// Which of an object's 8 log-odds the obstacle rule compares with `C_d`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleRule {
    /// Mean of the `n_odds` largest below `C_d`: even the object's most
    /// target-like cells speak against it.
    #[default]
    Largest,
    /// The appendix's rule: mean of the `n_odds` smallest below `C_d`.
    Smallest,
}

/// [`SearchParams::min_cells_seen`] by default (the oracle's sensor) and in
/// files written before the field existed.
pub fn default_min_cells_seen() -> u32 {
    1
}

pub fn default_miss_likelihood() -> f32 {
    1.0
}

impl Default for SearchParams {
    fn default() -> Self {
        Self {
            r_max: 100_000.0,
            r_min: -20.0,
            r_wrong: -100_000.0,
            gamma: 0.95,
            n_odds: 2,
            c_t: 2.0,
            c_d: -2.0,
            max_steps: 50,
            p_detect: 0.8,
            l_max: 10.0,
            min_cells_seen: default_min_cells_seen(),
            obstacle_rule: ObstacleRule::Largest,
            per_object_detection: false,
            correlated_scores: false,
            delivered_views: false,
            deliverable_cells: false,
            removed_candidates: false,
            sensor_range: None,
            grid_depth_test: false,
            miss_likelihood: default_miss_likelihood(),
            target_weights: TargetWeights::Odds,
            guess_share: GuessShare::Unseen,
        }
    }
}

/// Why a [`SearchParams`] was refused (the text names the setting).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// A setting outside the limits a scene file also enforces.
    #[error(transparent)]
    Limit(#[from] LimitError),
    #[error("p_detect must be in (0.5, 1), got {0}")]
    PDetect(f32),
    #[error("c_d ({c_d}) must be below c_t ({c_t})")]
    Thresholds { c_d: f32, c_t: f32 },
    #[error("l_max ({l_max}) must exceed c_t ({c_t})")]
    LMax { l_max: f32, c_t: f32 },
    #[error("min_cells_seen must be in 1..=8 (an object has 8 cells), got {0}")]
    MinCellsSeen(u32),
    #[error("miss_likelihood must be in (0, 1] (1 ignores misses), got {0}")]
    MissLikelihood(f32),
    #[error("sensor_range must be a positive number of metres, got {0}")]
    SensorRange(f32),
}

impl SearchParams {
    /// Checks that the numbers make a well-posed problem.
    /// `n_odds`, `gamma` and `max_steps` follow the scene files' rules
    /// ([`world::limits`]), with the same messages.
    pub fn validate(&self) -> Result<(), ParamsError> {
        limits::n_odds(self.n_odds as u64)?;
        limits::gamma(self.gamma)?;
        limits::max_steps(u64::from(self.max_steps))?;
        for (name, v) in [
            ("r_max", self.r_max),
            ("r_min", self.r_min),
            ("r_wrong", self.r_wrong),
        ] {
            limits::finite_within(name, v, limits::MAX_ABS_REWARD)?;
        }
        for (name, v) in [("c_t", self.c_t), ("c_d", self.c_d)] {
            limits::finite_within(name, f64::from(v), limits::MAX_ABS_LOG_ODDS)?;
        }
        if !(self.p_detect > 0.5 && self.p_detect < 1.0) {
            return Err(ParamsError::PDetect(self.p_detect));
        }
        // partial_cmp: NaN must fail these checks, not pass them.
        if self.c_d.partial_cmp(&self.c_t) != Some(std::cmp::Ordering::Less) {
            return Err(ParamsError::Thresholds {
                c_d: self.c_d,
                c_t: self.c_t,
            });
        }
        if self.l_max.partial_cmp(&self.c_t) != Some(std::cmp::Ordering::Greater) {
            return Err(ParamsError::LMax {
                l_max: self.l_max,
                c_t: self.c_t,
            });
        }
        if !(1..=8).contains(&self.min_cells_seen) {
            return Err(ParamsError::MinCellsSeen(self.min_cells_seen));
        }
        if !(self.miss_likelihood > 0.0 && self.miss_likelihood <= 1.0) {
            return Err(ParamsError::MissLikelihood(self.miss_likelihood));
        }
        if let Some(r) = self.sensor_range.filter(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(ParamsError::SensorRange(r));
        }
        Ok(())
    }

    /// The obstacle rule on 8 log-odds ([`Self::obstacle_rule`]).
    pub fn is_obstacle(&self, log_odds: &[f32; 8]) -> bool {
        let smallest = self.obstacle_rule == ObstacleRule::Smallest;
        mean_extreme(log_odds, self.n_odds, smallest) < self.c_d
    }

    /// The log-odds step of one simulated detection, `log(p_d / (1 - p_d))`.
    pub fn delta(&self) -> f32 {
        logit(self.p_detect)
    }

    /// The log-odds ceiling of the cells of an object scored `score`, as
    /// [`crate::state::ObjState::ceiling`] stores it: as many looks at that
    /// score as the tree needs at `p_d` to pass `C_t` (`ceil(C_t / Delta)`,
    /// 2 by default), never below 0. The declaring rule then needs a score
    /// above `sigmoid(C_t / looks)` (0.73 by default), whatever the number of
    /// views; `u8::MAX` (none) without [`Self::correlated_scores`].
    pub fn score_ceiling(&self, score: f32) -> u8 {
        if !self.correlated_scores {
            return u8::MAX;
        }
        let looks = (self.c_t / self.delta()).ceil().max(1.0);
        let c = (looks * logit(score)).clamp(0.0, self.l_max);
        ((c * 10.0).floor() as u8).min(u8::MAX - 1)
    }
}

/// Most guess-grid cells (support-surface area over the resolution squared).
/// hidden_* and objects_* have 10,619 cells at the default 2 cm and
/// 169,904 at the finest 5 mm; 2 million is 12 times that, while a shelf of 16
/// room-sized boards at 5 mm would be 256 million (gigabytes of grid).
pub const MAX_GRID_CELLS: u64 = 2_000_000;

/// Cells of the guess grid over `surfaces` at `resolution`, counted the way
/// [`world::SurfaceGrid::new`] lays them out, without building it.
pub fn grid_cell_count(surfaces: &[world::SupportSurface], resolution: f32) -> u64 {
    let side = |half: f32| ((2.0 * half / resolution).floor() as u64).max(1);
    surfaces
        .iter()
        .map(|s| side(s.half_xy.x).saturating_mul(side(s.half_xy.y)))
        .fold(0u64, u64::saturating_add)
}

/// Checks an episode's solver settings (defaults, then the scene's
/// overrides, then the flags) against the bounds of [`world::limits`], the
/// rules scene files are loaded with, plus the guess grid's size on this
/// scene: what the command line sets is refused with the same message as
/// the same value in a scene file.
pub fn check_limits(
    cfg: &crate::episode::EpisodeConfig,
    scene: &world::Scene,
) -> Result<(), LimitError> {
    match cfg.time_ms {
        Some(t) => limits::time_ms(t).map(drop)?,
        None => limits::sims(cfg.sims).map(drop)?,
    }
    limits::particles(cfg.particles as u64)?;
    limits::threads("threads", cfg.threads as u64)?;
    limits::grid_resolution(f64::from(cfg.grid_resolution))?;
    limits::memory_mib(cfg.memory_mib)?;
    limits::non_negative("exploration", cfg.exploration, limits::MAX_UCB_CONSTANT)?;
    limits::non_negative("c_b", cfg.c_b, limits::MAX_UCB_CONSTANT)?;
    let cells = grid_cell_count(&scene.surfaces, cfg.grid_resolution);
    if cells > MAX_GRID_CELLS {
        return Err(LimitError {
            name: "grid_resolution",
            rule: format!(
                "coarse enough for at most {MAX_GRID_CELLS} guess-grid cells on scene {}",
                scene.name
            ),
            got: format!("{} m ({cells} cells)", cfg.grid_resolution),
        });
    }
    Ok(())
}

/// `log(p / (1 - p))`, with `p` clamped away from 0 and 1.
pub fn logit(p: f32) -> f32 {
    let p = p.clamp(1e-4, 1.0 - 1e-4);
    (p / (1.0 - p)).ln()
}

/// The logistic function, inverse of [`logit`].
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Fewest cells the declaring rule counts: an object fewer of whose cells
/// some view delivers is judged on all 8 ([`SearchParams::deliverable_cells`]).
/// Half the object, set a priori, not tuned: below it a sliver seen from
/// one angle could be declared on two or three cells.
pub const MIN_COUNTED_CELLS: u32 = 4;

/// The cells the declaring rule counts: `counted`, or all 8 when it holds
/// fewer than [`MIN_COUNTED_CELLS`].
#[inline]
pub fn counted_or_all(counted: u8) -> u8 {
    if counted.count_ones() < MIN_COUNTED_CELLS {
        u8::MAX
    } else {
        counted
    }
}

/// Mean of the `n_odds` smallest log-odds among the cells of `counted` (a
/// bit per cell), or of all 8 when it holds fewer than
/// [`MIN_COUNTED_CELLS`]: the declaring rule over the cells that can still
/// be seen. Removing cells never lowers the mean of the smallest, so the
/// rule only relaxes.
pub fn mean_smallest_counted(log_odds: &[f32; 8], counted: u8, n_odds: usize) -> f32 {
    let counted = counted_or_all(counted);
    if counted == u8::MAX {
        return mean_extreme(log_odds, n_odds, true);
    }
    let mut v = [f32::INFINITY; 8];
    let mut k = 0;
    for (c, &l) in log_odds.iter().enumerate() {
        if counted & (1 << c) != 0 {
            v[k] = l;
            k += 1;
        }
    }
    let v = &mut v[..k];
    v.sort_unstable_by(|a, b| a.total_cmp(b));
    let n = n_odds.clamp(1, k);
    v[..n].iter().sum::<f32>() / n as f32
}

/// Mean of the `n` smallest values (`smallest = true`) or `n` largest of 8 log-odds.
///
/// The declaring rule of appendix I: `n_odds` smallest for `C_t`, `n_odds`
/// largest for `C_d`. Sorting 8 floats on the stack allocates nothing.
pub fn mean_extreme(log_odds: &[f32; 8], n: usize, smallest: bool) -> f32 {
    let mut v = *log_odds;
    v.sort_unstable_by(|a, b| a.total_cmp(b));
    let n = n.clamp(1, 8);
    let sum: f32 = if smallest {
        v[..n].iter().sum()
    } else {
        v[8 - n..].iter().sum()
    };
    sum / n as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_extreme_picks_the_right_cells() {
        let lo = [3.0, -1.0, 2.0, 5.0, 0.0, 4.0, -2.0, 1.0];
        assert_eq!(mean_extreme(&lo, 2, true), -1.5);
        assert_eq!(mean_extreme(&lo, 2, false), 4.5);
        assert_eq!(mean_extreme(&lo, 8, true), 1.5);
    }

    #[test]
    fn the_counted_rule_skips_the_cells_no_view_delivers() {
        // One_side's mill: seven cells seen well, the fifth never.
        let lo = [3.0, 2.9, 3.0, 2.9, 0.0, 3.0, 2.9, 3.0];
        assert_eq!(
            mean_extreme(&lo, 2, true),
            1.45,
            "all 8: the unseen cell sinks it"
        );
        assert_eq!(mean_smallest_counted(&lo, u8::MAX, 2), 1.45);
        assert_eq!(mean_smallest_counted(&lo, !0b1_0000, 2), 2.9);
        // Fewer than MIN_COUNTED_CELLS counted: judged on all 8.
        assert_eq!(mean_smallest_counted(&lo, 0b0000_0111, 2), 1.45);
        assert_eq!(mean_smallest_counted(&lo, 0b0000_1111, 2), 2.9);
        assert_eq!(mean_smallest_counted(&lo, 0, 2), 1.45, "a phantom");
        // n_odds above the counted cells: their mean.
        assert_eq!(mean_smallest_counted(&lo, 0b0000_1111, 8), 2.95);
    }

    #[test]
    fn defaults_are_valid_and_delta_matches_p_detect() {
        let p = SearchParams::default();
        assert!(p.validate().is_ok());
        assert!((p.delta() - (0.8f32 / 0.2).ln()).abs() < 1e-6);
        assert!((sigmoid(logit(0.3)) - 0.3).abs() < 1e-5);
        let mut p = SearchParams::default();
        assert_eq!(p.score_ceiling(0.95), u8::MAX, "off by default");
        p.correlated_scores = true;
        // Two looks (ceil(2.0 / logit(0.8))) at the score, in tenths.
        assert_eq!(p.score_ceiling(0.95), (20.0 * logit(0.95)).floor() as u8);
        assert_eq!(p.score_ceiling(0.6), 8);
        assert_eq!(p.score_ceiling(0.3), 0, "never below 0");
        p.p_detect = 0.95;
        assert_eq!(p.score_ceiling(0.6), 4, "one look suffices at p_d 0.95");
    }

    #[test]
    fn validation_names_the_bad_value() {
        let p = SearchParams {
            n_odds: 9,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("n_odds"));
        let p = SearchParams {
            c_d: 3.0,
            ..Default::default()
        };
        assert_eq!(
            p.validate(),
            Err(ParamsError::Thresholds { c_d: 3.0, c_t: 2.0 })
        );
        for bad in [0.0, -0.5, 1.5, f32::NAN] {
            let p = SearchParams {
                miss_likelihood: bad,
                ..Default::default()
            };
            assert!(
                p.validate()
                    .unwrap_err()
                    .to_string()
                    .contains("miss_likelihood"),
                "{bad}"
            );
        }
    }

    use crate::episode::EpisodeConfig;
    use world::Scene;

    /// A 20 m room: a small table with the cup (seen from two waypoints) and
    /// a 15 m table whose guess grid is 9 million cells at 5 mm.
    const BIG_TABLE: &str = r#"
[room]
size = [20.0, 20.0]

[[furniture]]
name = "t"
kind = "table"
pose = [2.0, 2.0, 0.0]
size = [1.0, 0.6, 0.7]

[[furniture]]
name = "big"
kind = "table"
pose = [11.0, 11.0, 0.0]
size = [15.0, 15.0, 0.7]

[[objects]]
name = "c"
class = "cup"
size = [0.08, 0.08, 0.1]
on = "t"
at = [0.1, 0.0]
target = true

[robot]
waypoints = [[2.0, 1.0, 1.57], [3.2, 2.0, 3.14]]

[target]
class = "cup"
size = [0.08, 0.08, 0.1]
"#;

    fn hidden_1() -> Scene {
        Scene::builtin("hidden_1").expect("built-in")
    }

    #[test]
    fn defaults_and_builtins_are_within_the_limits() {
        for name in Scene::builtin_names() {
            let scene = Scene::builtin(name).expect("built-in");
            let cfg = EpisodeConfig::default().with_scene_overrides(&scene);
            assert_eq!(check_limits(&cfg, &scene), Ok(()), "{name}");
            let finest = EpisodeConfig {
                grid_resolution: 0.005,
                ..cfg
            };
            assert_eq!(check_limits(&finest, &scene), Ok(()), "{name} at 5 mm");
        }
    }

    #[test]
    fn huge_budgets_and_particles_are_refused_with_the_limit() {
        let scene = hidden_1();
        let cfg = |f: &dyn Fn(&mut EpisodeConfig)| {
            let mut c = EpisodeConfig::default();
            f(&mut c);
            check_limits(&c, &scene).map_err(|e| e.to_string())
        };
        let e = cfg(&|c| c.sims = 1_000_000_000_000).unwrap_err();
        assert_eq!(
            e,
            "sims must be in 1..=10000000 (simulations per planning step), got 1000000000000"
        );
        let e = cfg(&|c| c.time_ms = Some(1_000_000_000_000)).unwrap_err();
        assert!(e.starts_with("time_ms must be in 1..=600000"), "{e}");
        let e = cfg(&|c| c.particles = 100_000_000).unwrap_err();
        assert!(e.starts_with("particles must be in 1..=1000000"), "{e}");
        let e = cfg(&|c| c.grid_resolution = 1e-9).unwrap_err();
        assert!(
            e.starts_with("grid_resolution must be in [0.005, 1] m"),
            "{e}"
        );
        assert!(cfg(&|c| c.sims = 0).is_err());
        assert!(cfg(&|c| c.exploration = f64::NAN).is_err());
    }

    #[test]
    fn a_guess_grid_too_fine_for_the_scene_is_refused() {
        let scene = Scene::from_toml_str(BIG_TABLE, "big.toml").expect("valid");
        let coarse = EpisodeConfig::default();
        assert_eq!(check_limits(&coarse, &scene), Ok(()));
        let fine = EpisodeConfig {
            grid_resolution: 0.005,
            ..EpisodeConfig::default()
        };
        let e = check_limits(&fine, &scene).unwrap_err().to_string();
        assert!(e.contains("at most 2000000 guess-grid cells"), "{e}");
        let grid = world::SurfaceGrid::new(&scene, 0.02);
        assert_eq!(
            grid_cell_count(&scene.surfaces, 0.02),
            grid.cells.len() as u64
        );
    }

    #[test]
    fn validate_refuses_what_scene_files_refuse() {
        let p = SearchParams {
            max_steps: 100_000,
            ..Default::default()
        };
        assert_eq!(
            p.validate().unwrap_err().to_string(),
            "max_steps must be in 1..=10000 (steps per episode), got 100000"
        );
        let p = SearchParams {
            r_max: f64::INFINITY,
            ..Default::default()
        };
        assert!(matches!(p.validate(), Err(ParamsError::Limit(e)) if e.name == "r_max"));
    }
}
