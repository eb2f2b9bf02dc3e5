//! The belief filter (MODEL.md section 6): particles kept from the tree node
//! the real step reached, their known parts overwritten from the real
//! history, reinvigorated back to N, grown when perception reports objects.

use rand::{Rng, RngExt};

use crate::guess_grid::GuessGrid;
use crate::params::{SearchParams, TargetWeights, logit, mean_extreme, sigmoid};
use crate::problem::{NewObject, ObjectSearch};
use crate::state::{MAX_OBJECTS, ObjState, RobotConf, SearchState, Target};
use world::OBox;

/// What the real history has established about one detected object.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrackedObject {
    #[serde(skip)]
    pub obox: OBox,
    pub r_move: f32,
    /// The real 8-cell log-odds (each report adds `logit(s)` to its seen cells).
    pub log_odds: [f32; 8],
    pub removed: bool,
    /// `Some(true)` once a real removal succeeded; a failure is evidence,
    /// not proof (see [`Self::movable_probability`]).
    pub movable: Option<bool>,
    /// Real removal attempts that failed.
    #[serde(default)]
    pub failed_grasps: u32,
    pub obstacle: bool,
    /// Graspable-from mask over base configurations.
    pub grasp_from: u64,
    /// Mean of the detection scores reported so far.
    pub mean_score: f32,
    /// The latest detection score: the pipeline's running estimate of the
    /// object ([`crate::params::TargetWeights::Score`]).
    pub last_score: f32,
    /// Mean of `max(s, 1 - s)` over the reports: how decisive the detector
    /// is on this object ([`Self::detection_probability`]).
    #[serde(default)]
    pub decisiveness: f32,
    pub reports: u32,
    /// The reports' summed evidence on the object as a whole: each one's
    /// `logit(s)` clamped to `Delta`, the sum kept within the cells' range
    /// ([`crate::params::TargetWeights::Reports`]).
    #[serde(default)]
    pub evidence: f32,
    /// Ceiling of the log-odds from the latest score ([`ObjState::ceiling`]).
    pub ceiling: u8,
    /// Real frames that missed it from a view the sight model says shows it
    /// well ([`SearchParams::miss_likelihood`]).
    #[serde(default)]
    pub misses: u32,
}

/// Chance that a grasp of a movable object fails anyway: the arm's reach is
/// checked from the waypoint, but the base lands with localization error
/// (an object just inside reach is sometimes out of it), so one failure must
/// not make an object immovable for good: see docs/results.md, "Grasp
/// failures".
pub const GRASP_FAILS_IF_MOVABLE: f32 = 0.25;

impl TrackedObject {
    /// The probability that the object is movable: 1 after a successful
    /// removal, else perception's `r_move` updated by Bayes' rule for each
    /// failed attempt (a failure has likelihood [`GRASP_FAILS_IF_MOVABLE`]
    /// if the object is movable, 1 if not).
    pub fn movable_probability(&self) -> f32 {
        match self.movable {
            Some(m) => f32::from(u8::from(m)),
            None => {
                let e = GRASP_FAILS_IF_MOVABLE.powi(self.failed_grasps as i32);
                let r = self.r_move.clamp(0.0, 1.0);
                r * e / (r * e + 1.0 - r).max(f32::MIN_POSITIVE)
            }
        }
    }

    /// Adds one perception report: `logit(score)` on each seen cell, clamped.
    ///
    /// One report moves a cell by at most the planner's own detection step
    /// `Delta = logit(p_d)`: the tree predicts evidence at that rate, and a
    /// single overconfident score (a sliver of the target behind an obstacle
    /// scored 0.05) must not mark an object as an obstacle on its own.
    pub fn report(&mut self, score: f32, seen_cells: u8, p: &SearchParams) {
        self.reports += 1;
        self.mean_score += (score - self.mean_score) / self.reports as f32;
        self.last_score = score;
        if self.obstacle {
            return;
        }
        let d = logit(score).clamp(-p.delta(), p.delta());
        self.ceiling = p.score_ceiling(score);
        let top = crate::state::max_log_odds(self.ceiling, p.l_max);
        for (c, lo) in self.log_odds.iter_mut().enumerate() {
            if seen_cells & (1 << c) != 0 {
                *lo += d;
            }
            // The latest score revises the object's evidence as a whole.
            *lo = lo.clamp(-p.l_max, top);
        }
        self.evidence = (self.evidence + d).clamp(-p.l_max, top);
        self.decisiveness += (score.max(1.0 - score) - self.decisiveness) / self.reports as f32;
        self.obstacle = p.is_obstacle(&self.log_odds);
    }

    /// The object's own detection probability for the tree
    /// ([`SearchParams::per_object_detection`]): how decisive its reports
    /// have been, kept within [0.55, 0.95] so that one report neither
    /// silences the object nor makes it proof.
    pub fn detection_probability(&self) -> f32 {
        if self.reports == 0 {
            0.0
        } else {
            self.decisiveness.clamp(0.55, 0.95)
        }
    }

    /// Waypoints from which a remove is worth offering: none once the object
    /// is known immovable (`r_move = 0`, e.g. too big for the gripper), where
    /// every particle's grasp would fail.
    pub fn removable_from(&self) -> u64 {
        if self.movable_probability() > 0.0 {
            self.grasp_from
        } else {
            0
        }
    }

    /// Its weight as the target when particles are drawn afresh
    /// ([`crate::params::TargetWeights`]).
    /// `usable_area` is the guess grid's (m^2), for the footprint weights.
    pub fn target_weight(&self, p: &SearchParams, usable_area: f32) -> f32 {
        if !self.is_candidate(p) {
            0.0
        } else {
            let footprint = 4.0 * self.obox.half.x * self.obox.half.y / usable_area.max(1e-6);
            let missed = p.miss_likelihood.powi(self.misses.min(64) as i32);
            p.target_weights.of(
                mean_extreme(&self.log_odds, 8, true),
                self.evidence,
                footprint.min(1.0),
                self.last_score,
            ) * missed
        }
    }

    /// Whether the object may be the target of a particle: not ruled out
    /// by its cells, and in the room unless
    /// [`SearchParams::removed_candidates`] keeps removed ones.
    pub fn is_candidate(&self, p: &SearchParams) -> bool {
        !self.obstacle && (!self.removed || p.removed_candidates)
    }

    pub fn as_new_object(&self) -> NewObject {
        NewObject {
            obox: self.obox,
            r_move: self.movable_probability(),
            // A probability: the chance a particle switches its target to
            // the new object (`ObjectSearch::add_object`).
            target_weight: if self.obstacle {
                0.0
            } else {
                sigmoid(mean_extreme(&self.log_odds, 8, true))
            },
            grasp_from: self.removable_from(),
            log_odds: self.log_odds,
            p_detect: self.detection_probability(),
            ceiling: self.ceiling,
        }
    }

    /// Its particle sub-state's known parts (what the declaring rule reads).
    pub fn as_state(&self) -> ObjState {
        let mut o = ObjState::fresh(self.grasp_from, self.movable.unwrap_or(false));
        o.log_odds = self.log_odds;
        o.obstacle = self.obstacle;
        o.ceiling = self.ceiling;
        o
    }
}

/// The known part of the state, from the real history.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Known {
    pub conf: RobotConf,
    pub step: u32,
    /// Objects whose last real grasp failed since the base last moved
    /// (see [`SearchState::grasp_failed_here`]).
    pub grasp_failed_here: u64,
    pub objects: Vec<TrackedObject>,
}

/// The particle belief of one episode.
#[derive(Clone, Debug)]
pub struct SearchBelief {
    pub particles: Vec<SearchState>,
    /// Target particle count N.
    pub size: usize,
    /// How many particles the last update had to draw afresh.
    pub reinvigorated: usize,
}

impl SearchBelief {
    /// The initial belief: N particles at the start configuration, nothing detected.
    pub fn initial<R: Rng + ?Sized>(
        problem: &ObjectSearch,
        known: &Known,
        grid: &GuessGrid,
        target_size: [f32; 3],
        size: usize,
        rng: &mut R,
    ) -> Self {
        let mut b = SearchBelief {
            particles: Vec::with_capacity(size),
            size,
            reinvigorated: 0,
        };
        b.refill(problem, known, grid, target_size, rng);
        b
    }

    /// Replaces the particles by the survivors of the real step (the matched
    /// tree node's), overwrites their known parts, redraws guesses the real
    /// observation contradicted, and reinvigorates back to N.
    ///
    /// `n_before` is how many objects the survivors know of (objects
    /// `n_before..` were discovered by this step and are added here: the
    /// growing state). `guess_seen[c]` marks grid cells the real frame saw.
    #[allow(clippy::too_many_arguments)]
    pub fn update<R: Rng + ?Sized>(
        &mut self,
        survivors: &[SearchState],
        problem: &ObjectSearch,
        known: &Known,
        n_before: usize,
        grid: &GuessGrid,
        cells_seen: &[bool],
        target_size: [f32; 3],
        rng: &mut R,
    ) {
        self.particles.clear();
        let additions: Vec<NewObject> = known.objects[n_before..]
            .iter()
            .map(TrackedObject::as_new_object)
            .collect();
        for s in survivors.iter().take(self.size) {
            let mut s = *s;
            if (s.n as usize) < n_before {
                continue; // a particle from an older tree: cannot be reconciled
            }
            s.n = n_before as u8;
            overwrite_known(&mut s, known, n_before);
            for o in &additions {
                problem.add_object(&mut s, o, rng);
            }
            s.n_old = s.n;
            if s.has_guess && guess_contradicted(&s, cells_seen) {
                place_guess(&mut s, grid, target_size, rng);
            }
            if !target_consistent(&s, known, &problem.params) {
                continue;
            }
            self.particles.push(s);
        }
        self.refill(problem, known, grid, target_size, rng);
    }

    /// Tops the belief up to N with fresh particles consistent with `known`.
    fn refill<R: Rng + ?Sized>(
        &mut self,
        problem: &ObjectSearch,
        known: &Known,
        grid: &GuessGrid,
        target_size: [f32; 3],
        rng: &mut R,
    ) {
        let missing = self.size.saturating_sub(self.particles.len());
        self.reinvigorated = missing;
        for _ in 0..missing {
            let s = fresh_particle(problem, known, grid, target_size, rng);
            self.particles.push(s);
        }
    }

    /// Redraws every particle's movable flag of object `i` from its posterior
    /// `p_movable` after a failed real grasp: the survivors of the tree node
    /// all predicted success (a movable particle's grasp succeeds in the
    /// model), so keeping their flags would ignore the failure's evidence.
    pub fn redraw_movable<R: Rng + ?Sized>(&mut self, i: usize, p_movable: f32, rng: &mut R) {
        for s in &mut self.particles {
            if i < s.n as usize {
                s.objects[i].movable = rng.random::<f32>() < p_movable;
            }
        }
    }

    /// Share of particles whose target is detected object `i`.
    pub fn target_share(&self, t: Target) -> f32 {
        let hits = self.particles.iter().filter(|s| s.target == t).count();
        hits as f32 / self.particles.len().max(1) as f32
    }
}

/// Overwrites the parts of a particle the real history knows.
fn overwrite_known(s: &mut SearchState, known: &Known, n: usize) {
    s.conf = known.conf;
    s.step = known.step;
    s.grasp_failed_here = known.grasp_failed_here;
    for (i, k) in known.objects.iter().take(n.min(MAX_OBJECTS)).enumerate() {
        let o = &mut s.objects[i];
        o.log_odds = k.log_odds;
        o.removed = k.removed;
        o.obstacle = k.obstacle;
        o.grasp_from = k.removable_from();
        o.p_detect = k.detection_probability();
        o.ceiling = k.ceiling;
        if let Some(m) = k.movable {
            o.movable = m;
        }
        s.boxes[i] = k.obox;
    }
}

/// A particle's target must be a candidate of the real history: not ruled
/// out, and not put away ([`TrackedObject::is_candidate`]).
fn target_consistent(s: &SearchState, known: &Known, p: &SearchParams) -> bool {
    match s.target {
        Target::Object(i) => known
            .objects
            .get(i as usize)
            .is_some_and(|k| k.is_candidate(p)),
        Target::Guess | Target::Unknown => true,
    }
}

/// Whether the real frame saw the cell the guess stands on.
fn guess_contradicted(s: &SearchState, cells_seen: &[bool]) -> bool {
    cells_seen
        .get(s.guess_cell as usize)
        .copied()
        .unwrap_or(true)
}

/// Draws the guess object's position from the grid; its log-odds start at 0.
pub fn place_guess<R: Rng + ?Sized>(
    s: &mut SearchState,
    grid: &GuessGrid,
    target_size: [f32; 3],
    rng: &mut R,
) {
    let c = grid.sample(rng);
    s.guess_cell = c as u32;
    s.guess_box = grid.guess_box(c, target_size);
    s.guess = ObjState::fresh(0, false);
}

/// A particle drawn afresh: target by the weights
/// ([`crate::params::TargetWeights`]) of each non-obstacle detected object
/// and the grid's unseen share for the guess (or for "unknown" when the
/// planner has no guess), movable flags from `r_move`, the guess position
/// from the grid.
pub fn fresh_particle<R: Rng + ?Sized>(
    problem: &ObjectSearch,
    known: &Known,
    grid: &GuessGrid,
    target_size: [f32; 3],
    rng: &mut R,
) -> SearchState {
    let mut s = problem.prior;
    let n = known.objects.len().min(MAX_OBJECTS);
    s.n = n as u8;
    s.n_old = s.n;
    for (i, k) in known.objects.iter().take(n).enumerate() {
        let r = k.movable_probability();
        s.objects[i] = ObjState::fresh(k.removable_from(), rng.random::<f32>() < r);
    }
    overwrite_known(&mut s, known, n);
    let none_weight = problem
        .params
        .guess_share
        .weight(grid, known.objects.len())
        .max(1e-3);
    // A scan of the grid per particle: only the footprint weights read it.
    let area = match problem.params.target_weights {
        TargetWeights::Footprint => grid.usable_area(),
        TargetWeights::Odds
        | TargetWeights::Sigmoid
        | TargetWeights::Score
        | TargetWeights::Reports => 1.0,
    };
    let total: f32 = none_weight
        + known
            .objects
            .iter()
            .take(n)
            .map(|k| k.target_weight(&problem.params, area))
            .sum::<f32>();
    let mut u = rng.random::<f32>() * total;
    s.target = if s.has_guess {
        Target::Guess
    } else {
        Target::Unknown
    };
    for (i, k) in known.objects.iter().take(n).enumerate() {
        u -= k.target_weight(&problem.params, area);
        if u < 0.0 {
            s.target = Target::Object(i as u8);
            break;
        }
    }
    if s.has_guess {
        place_guess(&mut s, grid, target_size, rng);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::RolloutPolicy;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;
    use world::{Scene, SurfaceGrid};

    fn setup() -> (Scene, ObjectSearch, GuessGrid, [f32; 3]) {
        let scene = Scene::builtin("hidden_2").unwrap();
        let p = with_params(&scene, SearchParams::default());
        let t = scene.target_size;
        let ts = [t.x, t.y, t.z];
        let g = GuessGrid::new(
            SurfaceGrid::new(&scene, 0.02),
            &scene.surfaces,
            scene.target_min_height(),
            0.85,
            10.0,
        )
        .unwrap();
        (scene, p, g, ts)
    }

    #[test]
    fn a_failed_grasp_lowers_the_movable_probability_without_zeroing_it() {
        let scene = Scene::builtin("hidden_1").unwrap();
        let mut k = known_object(&scene, 0, 0.0);
        k.r_move = 0.9;
        assert!((k.movable_probability() - 0.9).abs() < 1e-6);
        k.failed_grasps = 1;
        // 0.9 * 0.25 / (0.9 * 0.25 + 0.1)
        let one = k.movable_probability();
        assert!((one - 0.225 / 0.325).abs() < 1e-5, "{one}");
        k.failed_grasps = 3;
        let three = k.movable_probability();
        assert!(three < one && three > 0.0, "{three}");
        k.movable = Some(true);
        assert_eq!(k.movable_probability(), 1.0);
        k.movable = None;
        k.r_move = 0.0;
        assert_eq!(k.movable_probability(), 0.0, "too large to grasp stays 0");
    }

    /// The setup's problem with other parameters.
    fn with_params(scene: &Scene, params: SearchParams) -> ObjectSearch {
        ObjectSearch::new(scene, params, RolloutPolicy::Random, true).unwrap()
    }

    /// The setup's problem with other target weights.
    fn weighing(scene: &Scene, w: TargetWeights) -> ObjectSearch {
        let params = SearchParams {
            target_weights: w,
            ..SearchParams::default()
        };
        with_params(scene, params)
    }

    fn known_object(scene: &Scene, i: usize, lo: f32) -> TrackedObject {
        TrackedObject {
            obox: scene.objects[i].obox,
            r_move: 0.5,
            log_odds: [lo; 8],
            removed: false,
            movable: None,
            failed_grasps: 0,
            obstacle: false,
            grasp_from: 0,
            mean_score: 0.5,
            last_score: 0.5,
            decisiveness: 0.5,
            evidence: 0.0,
            reports: 1,
            ceiling: u8::MAX,
            misses: 0,
        }
    }

    #[test]
    fn each_miss_from_a_good_view_scales_the_target_weight() {
        let (scene, _, _, _) = setup();
        let p = SearchParams {
            miss_likelihood: 0.1,
            ..SearchParams::default()
        };
        let seen_once = TrackedObject {
            log_odds: [-1.4; 8],
            ..known_object(&scene, 0, 0.0)
        };
        let w0 = seen_once.target_weight(&p, 10.0);
        assert!((w0 - (-1.4f32).exp()).abs() < 1e-6);
        let missed = TrackedObject {
            misses: 2,
            ..seen_once.clone()
        };
        assert!((missed.target_weight(&p, 10.0) - w0 * 0.01).abs() < 1e-6);
        let ignored = SearchParams::default();
        assert_eq!(missed.target_weight(&ignored, 10.0), w0, "1 ignores misses");
    }

    #[test]
    fn with_correlated_scores_a_middling_look_alike_never_becomes_declarable() {
        let (scene, problem, _, _) = setup();
        let p = SearchParams {
            correlated_scores: true,
            ..SearchParams::default()
        };
        let fresh = || TrackedObject {
            log_odds: [0.0; 8],
            reports: 0,
            ..known_object(&scene, 0, 0.0)
        };
        // Ten views at 0.65: independent evidence would sum to 6.2 a cell.
        let mut look_alike = fresh();
        for _ in 0..10 {
            look_alike.report(0.65, 0xFF, &p);
        }
        let top = 2.0 * logit(0.65);
        assert!(
            look_alike.log_odds.iter().all(|&l| (l - top).abs() < 0.1),
            "{:?}",
            look_alike.log_odds
        );
        assert!(!problem.declarable(&look_alike.as_state()));
        // Its score falls: the evidence already gathered falls with it.
        look_alike.report(0.55, 0x01, &p);
        assert!(
            look_alike
                .log_odds
                .iter()
                .all(|&l| l <= 2.0 * logit(0.55) + 1e-6)
        );
        // The target at 0.95 passes after the two looks the tree expects.
        let mut target = fresh();
        target.report(0.95, 0xFF, &p);
        assert!(!problem.declarable(&target.as_state()));
        target.report(0.95, 0xFF, &p);
        assert!(
            problem.declarable(&target.as_state()),
            "{:?}",
            target.log_odds
        );
        // Without correlated scores (the oracle) the views add up.
        let mut oracle = fresh();
        for _ in 0..10 {
            oracle.report(0.65, 0xFF, &SearchParams::default());
        }
        assert!(problem.declarable(&oracle.as_state()));
    }

    #[test]
    fn a_report_moves_seen_cells_by_at_most_delta() {
        let (scene, _, _, _) = setup();
        let p = SearchParams::default();
        let mut k = known_object(&scene, 0, 0.0);
        k.report(0.01, 0b0000_0011, &p);
        assert_eq!(
            k.log_odds[0],
            -p.delta(),
            "0.01 would be -4.6: capped at -Delta"
        );
        assert_eq!(k.log_odds[2], 0.0, "unseen cells keep their log-odds");
        assert!(!k.obstacle, "one report cannot make an obstacle");
        k.report(0.6, 0b0000_0001, &p);
        assert!((k.log_odds[0] - (-p.delta() + logit(0.6))).abs() < 1e-6);
        assert!(
            (k.mean_score - (0.5 + 0.01 + 0.6) / 3.0).abs() < 1e-6,
            "running mean over the three reports"
        );
    }

    #[test]
    fn the_filter_never_runs_out_of_particles() {
        let (scene, p, g, ts) = setup();
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let mut known = Known::default();
        let mut b = SearchBelief::initial(&p, &known, &g, ts, 300, &mut rng);
        assert_eq!(b.particles.len(), 300);
        assert!(
            b.particles
                .iter()
                .all(|s| s.target == Target::Guess && g.usable[s.guess_cell as usize])
        );
        known.objects.push(known_object(&scene, 0, 0.0));
        known.step = 3;
        let seen = vec![false; g.len()];
        b.update(&[], &p, &known, 0, &g, &seen, ts, &mut rng);
        assert_eq!(b.particles.len(), 300, "no survivor: all drawn afresh");
        assert_eq!(b.reinvigorated, 300);
        assert!(b.particles.iter().all(|s| s.n == 1 && s.step == 3));
    }

    #[test]
    fn survivors_get_the_known_parts_and_new_objects() {
        let (scene, p, g, ts) = setup();
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let mut known = Known::default();
        known.objects.push(known_object(&scene, 0, 1.0));
        let mut b = SearchBelief::initial(&p, &known, &g, ts, 100, &mut rng);
        let mut survivors = b.particles.clone();
        for s in &mut survivors {
            s.objects[0].log_odds = [-4.0; 8]; // simulated values, to be overwritten
            s.conf.waypoint = 2;
        }
        known.objects[0].log_odds = [1.5; 8];
        known.conf.waypoint = 1;
        known.objects.push(known_object(&scene, 1, 0.0));
        let seen = vec![false; g.len()];
        b.update(&survivors, &p, &known, 1, &g, &seen, ts, &mut rng);
        assert_eq!(b.reinvigorated, 0, "every survivor is consistent");
        for s in &b.particles {
            assert_eq!(s.n, 2);
            assert_eq!(s.objects[0].log_odds, [1.5; 8]);
            assert_eq!((s.conf.waypoint, s.n_old), (1, 2));
        }
    }

    #[test]
    fn ruled_out_targets_are_filtered_and_weights_follow_log_odds() {
        let (scene, p, g, ts) = setup();
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut known = Known::default();
        known.objects.push(known_object(&scene, 0, 4.0));
        known.objects.push(known_object(&scene, 1, -1.0));
        // Odds: exp(4) = 54.6, exp(-1) = 0.368; sigma: 0.982, 0.269; the
        // guess weighs the unseen share, 1.0, in both.
        for (w, w0, w1) in [
            (TargetWeights::Odds, 54.598, 0.368),
            (TargetWeights::Sigmoid, 0.982, 0.269),
        ] {
            let p = weighing(&scene, w);
            let b = SearchBelief::initial(&p, &known, &g, ts, 2000, &mut rng);
            let total = w0 + w1 + 1.0;
            for (t, want) in [
                (Target::Object(0), w0 / total),
                (Target::Object(1), w1 / total),
                (Target::Guess, 1.0 / total),
            ] {
                let got = f64::from(b.target_share(t));
                assert!(
                    (got - want).abs() < 0.03,
                    "{w:?} {t:?}: {got} against {want}"
                );
            }
        }
        let b = SearchBelief::initial(&p, &known, &g, ts, 2000, &mut rng);
        // Object 1 becomes an obstacle: particles targeting it do not survive.
        known.objects[1].obstacle = true;
        let mut b2 = b.clone();
        let seen = vec![false; g.len()];
        b2.update(&b.particles, &p, &known, 2, &g, &seen, ts, &mut rng);
        let kept = b2.particles.len() - b2.reinvigorated;
        assert_eq!(
            kept,
            b.particles
                .iter()
                .filter(|s| s.target != Target::Object(1))
                .count()
        );
        assert_eq!(b2.target_share(Target::Object(1)), 0.0);
    }

    /// A particle whose target the robot has put away plans nothing and
    /// outlasts every view: by default it is dropped and no fresh particle
    /// draws that target; `removed_candidates` keeps both.
    #[test]
    fn a_removed_object_stops_being_a_target_unless_removed_candidates() {
        let (scene, p, g, ts) = setup();
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let mut known = Known::default();
        known.objects.push(known_object(&scene, 0, 0.0));
        known.objects.push(known_object(&scene, 1, 0.0));
        let b = SearchBelief::initial(&p, &known, &g, ts, 2000, &mut rng);
        let before = b.target_share(Target::Object(1));
        assert!(before > 0.2, "{before}: weights 1, 1 and the guess's 1");
        known.objects[1].removed = true;
        let seen = vec![false; g.len()];
        let keep = with_params(
            &scene,
            SearchParams {
                removed_candidates: true,
                ..SearchParams::default()
            },
        );
        for (problem, kept_share) in [(&p, false), (&keep, true)] {
            let mut after = b.clone();
            after.update(&b.particles, problem, &known, 2, &g, &seen, ts, &mut rng);
            let survivors = after.particles.len() - after.reinvigorated;
            let share = after.target_share(Target::Object(1));
            if kept_share {
                assert_eq!(survivors, b.particles.len());
                assert!((share - before).abs() < 1e-6, "{share} against {before}");
            } else {
                let others = b
                    .particles
                    .iter()
                    .filter(|s| s.target != Target::Object(1))
                    .count();
                assert_eq!(survivors, others);
                assert_eq!(share, 0.0, "neither survivors nor fresh draws");
            }
        }
    }

    /// graspable_target through the point cloud (seed 2): eight slivers of
    /// the wall and ceiling, each reported once at 0.05, held 0.6 of the
    /// belief against the mug seen view after view at 0.95 (0.3), and the
    /// planner put the mug away. As odds, the slivers weigh 0.3 each and
    /// the mug 150.
    #[test]
    fn slivers_seen_once_do_not_outweigh_a_target_seen_often() {
        let (scene, _, g, ts) = setup();
        let mut known = Known::default();
        for _ in 0..8 {
            let mut o = known_object(&scene, 1, 0.0);
            o.log_odds = [-1.386, -1.386, -1.386, -1.386, -1.386, -1.386, -1.386, 0.0];
            known.objects.push(o);
        }
        let mut mug = known_object(&scene, 0, 5.0);
        mug.log_odds[3] = 0.0;
        known.objects.push(mug);
        let share = |w| {
            let p = weighing(&scene, w);
            let b =
                SearchBelief::initial(&p, &known, &g, ts, 2000, &mut Pcg64Mcg::seed_from_u64(8));
            b.target_share(Target::Object(8))
        };
        assert!(
            share(TargetWeights::Odds) > 0.95,
            "{}",
            share(TargetWeights::Odds)
        );
        assert!(
            share(TargetWeights::Sigmoid) < 0.4,
            "{}",
            share(TargetWeights::Sigmoid)
        );
    }

    /// high_low through the point cloud: a look-alike cup at 0.5-0.7 held
    /// 0.8 of the belief against the guess's unseen share of 0.05, and the
    /// robot never looked up at the bookcase. Footprint weights put the
    /// cup's prior at its share of the room.
    #[test]
    fn footprint_weights_scale_an_object_by_its_share_of_the_room() {
        let (scene, _, g, ts) = setup();
        let mut known = Known::default();
        known
            .objects
            .push(known_object(&scene, 0, 2.0 * logit(0.6)));
        let share = |w| {
            let p = weighing(&scene, w);
            let b =
                SearchBelief::initial(&p, &known, &g, ts, 2000, &mut Pcg64Mcg::seed_from_u64(5));
            b.target_share(Target::Object(0))
        };
        // exp(0.81) = 2.25 against the unseen share 1.0.
        assert!((share(TargetWeights::Odds) - 2.25 / 3.25).abs() < 0.03);
        let o = &known.objects[0].obox;
        let f = 4.0 * o.half.x * o.half.y / g.usable_area();
        let want = 2.25 * f / (2.25 * f + 1.0);
        let got = share(TargetWeights::Footprint);
        assert!(
            f < 0.01 && (got - want).abs() < 0.01,
            "{got} against {want} (footprint {f})"
        );
    }

    #[test]
    fn score_weights_count_the_latest_score_once_whatever_the_views() {
        use crate::params::SCORE_ODDS_RANGE;
        let (scene, _, _, _) = setup();
        let p = SearchParams {
            target_weights: TargetWeights::Score,
            correlated_scores: true,
            ..SearchParams::default()
        };
        // One cell a view: never enough for the obstacle rule (C_d).
        let mut low = known_object(&scene, 0, 0.0);
        low.report(0.05, 0b1, &p);
        let once = low.target_weight(&p, 1.0);
        assert!((once - 0.05 / 0.95).abs() < 1e-4, "{once}");
        low.report(0.05, 0b1, &p);
        low.report(0.05, 0b1, &p);
        assert!(!low.obstacle);
        assert_eq!(low.target_weight(&p, 1.0), once, "views do not add up");
        // The odds weights cap one report at exp(-Delta) on the cells seen:
        // all 8 seen once at 0.05 weigh 0.25.
        let odds = SearchParams {
            target_weights: TargetWeights::Odds,
            ..p
        };
        let mut fresh = known_object(&scene, 0, 0.0);
        fresh.report(0.05, 0xff, &odds);
        assert!((fresh.target_weight(&odds, 1.0) - 0.25).abs() < 0.01);
        let mut high = known_object(&scene, 1, 0.0);
        high.report(0.95, 0b1, &p);
        assert!((high.target_weight(&p, 1.0) - 19.0).abs() < 1e-3);
        // Within the range: one score is neither proof nor a ruling-out.
        high.report(1.0, 0b1, &p);
        assert_eq!(high.target_weight(&p, 1.0), SCORE_ODDS_RANGE.1);
        low.report(0.0, 0b1, &p);
        assert_eq!(low.target_weight(&p, 1.0), SCORE_ODDS_RANGE.0);
    }

    /// `Reports` counts each report once for the object as a whole: a look
    /// at 4 of its cells moves its weight as far as a look at all 8, where
    /// the odds of the cells' mean move it half as far.
    #[test]
    fn report_weights_count_each_report_once_whatever_cells_it_showed() {
        let (scene, _, _, _) = setup();
        let p = SearchParams {
            target_weights: TargetWeights::Reports,
            ..SearchParams::default()
        };
        let odds = SearchParams {
            target_weights: TargetWeights::Odds,
            ..p
        };
        let delta = p.delta();
        let mut half = known_object(&scene, 0, 0.0);
        half.report(0.2, 0x0f, &p);
        let w = half.target_weight(&p, 1.0);
        assert!((w - 0.25).abs() < 1e-3, "exp(-Delta) = 0.25, got {w}");
        let w_odds = half.target_weight(&odds, 1.0);
        assert!((w_odds - (-delta / 2.0).exp()).abs() < 1e-3, "{w_odds}");
        let mut whole = known_object(&scene, 1, 0.0);
        whole.report(0.2, 0xff, &p);
        assert!((whole.target_weight(&p, 1.0) - w).abs() < 1e-6);
        // Reports add up, within the cells' range; a confident score is
        // clamped to Delta like a cell's step.
        half.report(0.2, 0xf0, &p);
        assert!((half.target_weight(&p, 1.0) - 0.0625).abs() < 1e-3);
        let mut peek = known_object(&scene, 2, 0.0);
        peek.report(0.96, 0b111, &p);
        assert!((peek.target_weight(&p, 1.0) - delta.exp()).abs() < 1e-3);
        for _ in 0..20 {
            peek.report(0.96, 0b111, &p);
        }
        assert!(peek.evidence <= p.l_max, "{}", peek.evidence);
    }

    #[test]
    fn a_guess_on_a_cell_seen_empty_is_redrawn() {
        let (_, p, g, ts) = setup();
        let mut rng = Pcg64Mcg::seed_from_u64(4);
        let known = Known::default();
        let mut b = SearchBelief::initial(&p, &known, &g, ts, 200, &mut rng);
        let survivors = b.particles.clone();
        let mut seen = vec![false; g.len()];
        for s in &survivors[..50] {
            seen[s.guess_cell as usize] = true;
        }
        b.update(&survivors, &p, &known, 0, &g, &seen, ts, &mut rng);
        let moved = b
            .particles
            .iter()
            .zip(&survivors)
            .filter(|(a, b)| a.guess_cell != b.guess_cell)
            .count();
        assert!(
            moved >= 45,
            "guesses on cells seen empty are redrawn: {moved}"
        );
    }
}
