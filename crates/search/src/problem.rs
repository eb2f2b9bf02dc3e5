//! The object-search POMDP as a generative model for `crates/pomdp`
//! (MODEL.md sections 2-4), with the growing state of GPOMCP.

use pomdp::{GrowingPomdp, Pomdp, Step};
use rand::{Rng, RngExt};

use crate::params::{SearchParams, mean_extreme};
use crate::state::{Action, MAX_OBJECTS, ObjState, ObsKey, Outcome, RobotConf, SearchState, Target};
use world::OBox;

/// The rollout policy (MODEL.md section 6, solver defaults).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RolloutPolicy {
    /// Algorithm 6: a uniformly random legal action.
    Random,
    /// Declare an object whose declaring rule holds (the guess included),
    /// else a random move; never a declare that is bound to fail.
    #[default]
    DeclareOrMove,
}

/// A newly detected object, as the filter hands it to every particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewObject {
    pub obox: OBox,
    /// Estimated move-ability `r_move`: each particle samples `movable` from it.
    pub r_move: f32,
    /// Prior probability that it is the target (its detection score).
    pub target_weight: f32,
    /// Graspable-from bitmask over base configurations (see [`ObjState::grasp_from`]).
    pub grasp_from: u64,
    /// Log-odds it already received from the frame that discovered it.
    pub log_odds: [f32; 8],
}

/// What perception discovered in one real step: the `Addition` of GPOMCP.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Discovery {
    pub objects: Vec<NewObject>,
}

/// What the camera sees from each robot configuration: one precomputed view
/// per configuration plus the furniture as ray-casting occluders.
pub struct Sight {
    pub views: Vec<world::View>,
    pub occluders: world::visibility::Occluders,
}

impl Sight {
    /// The 8-cell seen mask of `target` from configuration `cfg`, occluded by
    /// furniture and by the boxes of `others` whose bit is set in `active`.
    #[inline]
    pub fn cells(&self, cfg: usize, target: &OBox, others: &[OBox], active: u64, skip: usize) -> u8 {
        match self.views.get(cfg) {
            Some(v) => world::visibility::visible_cells(v, target, &self.occluders, others, active, skip),
            None => 0,
        }
    }
}

/// The object-search problem. Immutable during a planning step; the belief
/// filter, not the problem, carries what the real history taught.
pub struct ObjectSearch {
    pub params: SearchParams,
    pub sight: Sight,
    pub n_waypoints: u8,
    pub n_lifts: u8,
    pub n_heads: u8,
    pub rollout: RolloutPolicy,
    /// The prior particle (start configuration, nothing detected); its guess
    /// box is replaced by the filter.
    pub prior: SearchState,
}

impl ObjectSearch {
    /// Bit of a configuration's base pose in `grasp_from` masks: the waypoint
    /// (the arm may use any lift height while grasping).
    pub fn base_index(&self, c: RobotConf) -> usize {
        c.waypoint as usize
    }

    /// Index of a full configuration in the sight's view table (world's
    /// `RobotModel::config_index` order).
    pub fn conf_index(&self, c: RobotConf) -> usize {
        (c.waypoint as usize * self.n_lifts as usize + c.lift as usize) * self.n_heads as usize + c.head as usize
    }

    /// The declaring rule: mean of the `n_odds` smallest log-odds exceeds `C_t`.
    pub fn declarable(&self, o: &ObjState) -> bool {
        mean_extreme(&o.log_odds, self.params.n_odds, true) > self.params.c_t
    }

    /// The obstacle rule: mean of the `n_odds` largest log-odds below `C_d`.
    pub fn is_obstacle(&self, o: &ObjState) -> bool {
        mean_extreme(&o.log_odds, self.params.n_odds, false) < self.params.c_d
    }

    /// Applies the physical effect of `a` and returns its reward, or the
    /// terminal reward of a successful declare (MODEL.md section 3 table).
    fn act(&self, s: &mut SearchState, a: Action) -> (f64, bool) {
        let p = &self.params;
        match a {
            Action::MoveBase(i) => s.conf.waypoint = i,
            Action::MoveLift(k) => s.conf.lift = k,
            Action::MoveHead(j) => s.conf.head = j,
            Action::RemoveObject(i) => {
                let base = self.base_index(s.conf);
                if let Some(o) = s.objects[..s.n as usize].get_mut(i as usize) {
                    if !o.removed && o.movable && o.grasp_from & (1u64 << base) != 0 {
                        o.removed = true;
                    }
                }
            }
            Action::DeclareObject(i) => {
                if let Some(o) = s.objects().get(i as usize) {
                    if self.declarable(o) {
                        let hit = s.target == Target::Object(i);
                        return (if hit { p.r_max } else { p.r_wrong }, true);
                    }
                }
            }
            Action::DeclareGuess => {
                if s.has_guess && self.declarable(&s.guess) {
                    return (if s.target == Target::Guess { p.r_max } else { p.r_wrong }, true);
                }
            }
        }
        (p.r_min, false)
    }

    /// Draws a detection outcome and updates the seen cells' log-odds.
    ///
    /// Exactly one uniform draw per seen, non-obstacle object: the replay
    /// contract of [`GrowingPomdp`] depends on this count and order.
    fn detect<R: Rng + ?Sized>(&self, o: &mut ObjState, seen: u8, is_target: bool, rng: &mut R) -> Outcome {
        if seen == 0 || o.obstacle {
            return Outcome::Unseen;
        }
        let u: f32 = rng.random();
        let says_target = (u < self.params.p_detect) == is_target;
        let (delta, outcome) = if says_target {
            (self.params.delta(), Outcome::Target)
        } else {
            (-self.params.delta(), Outcome::NonTarget)
        };
        let l = self.params.l_max;
        for (c, lo) in o.log_odds.iter_mut().enumerate() {
            if seen & (1 << c) != 0 {
                *lo = (*lo + delta).clamp(-l, l);
            }
        }
        if self.is_obstacle(o) {
            o.obstacle = true;
        }
        outcome
    }

    /// Observes from the current configuration (MODEL.md section 4).
    ///
    /// Objects at index `>= boundary` do not occlude the ones below it (the
    /// one-way replay); `boundary = n` is the ordinary two-way step. Order of
    /// draws: the guess, then objects by index. Returns the key and, when
    /// `check_two_way` is set, whether the two-way step would have seen any
    /// old object's cells differently.
    fn observe<R: Rng + ?Sized>(
        &self,
        s: &mut SearchState,
        boundary: usize,
        check_two_way: bool,
        rng: &mut R,
    ) -> (ObsKey, bool) {
        let cfg = self.conf_index(s.conf);
        let n = s.n as usize;
        let active = s.active_mask();
        let old_mask = if boundary >= 64 { u64::MAX } else { (1u64 << boundary) - 1 };
        let mut key = ObsKey::default();
        let mut differs = false;
        if s.has_guess {
            // The guess is hypothetical: occluded by objects, occluding none.
            let seen = self.sight.cells(cfg, &s.guess_box, &s.boxes[..n], active & old_mask, usize::MAX);
            if check_two_way && boundary < n {
                differs |= seen != self.sight.cells(cfg, &s.guess_box, &s.boxes[..n], active, usize::MAX);
            }
            let is_t = s.target == Target::Guess;
            key.set(ObsKey::GUESS, self.detect(&mut s.guess, seen, is_t, rng));
        }
        for i in 0..n {
            if s.objects[i].removed {
                continue;
            }
            let occ = if i < boundary { active & old_mask } else { active };
            let seen = self.sight.cells(cfg, &s.boxes[i], &s.boxes[..n], occ, i);
            if check_two_way && i < boundary && boundary < n {
                differs |= seen != self.sight.cells(cfg, &s.boxes[i], &s.boxes[..n], active, i);
            }
            let is_t = s.target == Target::Object(i as u8);
            key.set(ObsKey::object_slot(i), self.detect(&mut s.objects[i], seen, is_t, rng));
        }
        (key, differs)
    }

    fn step_with<R: Rng + ?Sized>(
        &self,
        s: &mut SearchState,
        a: Action,
        boundary: usize,
        check_two_way: bool,
        rng: &mut R,
    ) -> (Step<ObsKey>, bool) {
        s.step += 1;
        s.depth += 1;
        let (reward, declared) = self.act(s, a);
        if declared {
            return (Step { obs: ObsKey::default(), reward, terminal: true }, false);
        }
        let (obs, differs) = self.observe(s, boundary, check_two_way, rng);
        let terminal = s.step >= self.params.max_steps;
        (Step { obs, reward, terminal }, differs)
    }

    /// Appends the legal actions of a configuration and detection state.
    ///
    /// Every particle of one tree node shares the configuration, the detected
    /// boxes and the depth, so every particle of a node gets the same list
    /// (POMCP expands a node from whichever particle arrives first).
    fn legal(&self, s: &SearchState, out: &mut Vec<Action>) {
        let c = s.conf;
        out.extend((0..self.n_waypoints).filter(|&i| i != c.waypoint).map(Action::MoveBase));
        out.extend((0..self.n_lifts).filter(|&k| k != c.lift).map(Action::MoveLift));
        out.extend((0..self.n_heads).filter(|&j| j != c.head).map(Action::MoveHead));
        let base = 1u64 << self.base_index(c);
        for (i, o) in s.objects().iter().enumerate() {
            if o.grasp_from & base != 0 {
                out.push(Action::RemoveObject(i as u8));
            }
        }
        out.extend((0..s.n).map(Action::DeclareObject));
        if s.has_guess && s.depth > 0 {
            out.push(Action::DeclareGuess);
        }
    }

    /// Adds one new object to a particle (MODEL.md section 6, growing state).
    ///
    /// Particles whose target is the guess and whose guess lies under the new
    /// box predicted this discovery: they switch their target to it. Others
    /// switch with probability given by the object's target weight.
    pub fn add_object<R: Rng + ?Sized>(&self, s: &mut SearchState, o: &NewObject, rng: &mut R) -> bool {
        let i = s.n as usize;
        if i >= MAX_OBJECTS {
            return false;
        }
        let movable = rng.random::<f32>() < o.r_move;
        let switch_draw: f32 = rng.random();
        let mut st = ObjState::fresh(o.grasp_from, movable);
        st.log_odds = o.log_odds;
        s.objects[i] = st;
        s.boxes[i] = o.obox;
        s.n += 1;
        let guess_under = s.has_guess && footprint_contains(&o.obox, &s.guess_box);
        let switch = match s.target {
            Target::Guess if guess_under => true,
            Target::Guess | Target::Unknown => switch_draw < o.target_weight,
            Target::Object(_) => false,
        };
        if switch {
            s.target = Target::Object(i as u8);
        }
        true
    }
}

/// Whether the guess's centre lies within the new box's footprint (grown by
/// the guess's half size): the new object stands where the guess was.
fn footprint_contains(obox: &OBox, guess: &OBox) -> bool {
    let l = obox.to_local(&guess.center);
    l.x.abs() <= obox.half.x + guess.half.x && l.y.abs() <= obox.half.y + guess.half.y
}

impl Pomdp for ObjectSearch {
    type State = SearchState;
    type Action = Action;
    type Obs = ObsKey;

    fn discount(&self) -> f64 {
        self.params.gamma
    }

    fn actions(&self, s: &SearchState, out: &mut Vec<Action>) {
        self.legal(s, out);
    }

    fn step<R: Rng + ?Sized>(&self, s: &mut SearchState, a: Action, rng: &mut R) -> Step<ObsKey> {
        self.step_with(s, a, s.n as usize, false, rng).0
    }

    fn sample_initial<R: Rng + ?Sized>(&self, _rng: &mut R) -> SearchState {
        self.prior
    }

    fn rollout_action<R: Rng + ?Sized>(&self, s: &SearchState, legal: &[Action], rng: &mut R) -> Action {
        match self.rollout {
            RolloutPolicy::Random => legal[rng.random_range(0..legal.len())],
            RolloutPolicy::DeclareOrMove => {
                if s.has_guess && s.depth > 0 && self.declarable(&s.guess) {
                    return Action::DeclareGuess;
                }
                if let Some(i) = s.objects().iter().position(|o| self.declarable(o)) {
                    return Action::DeclareObject(i as u8);
                }
                // Declares that cannot succeed are skipped: they only burn R_min.
                let moves = legal.iter().filter(|a| !matches!(a, Action::DeclareObject(_) | Action::DeclareGuess)).count();
                if moves == 0 {
                    return legal[rng.random_range(0..legal.len())];
                }
                let k = rng.random_range(0..moves);
                *legal
                    .iter()
                    .filter(|a| !matches!(a, Action::DeclareObject(_) | Action::DeclareGuess))
                    .nth(k)
                    .unwrap_or(&legal[0])
            }
        }
    }
}

impl GrowingPomdp for ObjectSearch {
    type Addition = Discovery;

    fn add_substates<R: Rng + ?Sized>(&self, s: &mut SearchState, add: &Discovery, rng: &mut R) {
        s.n_old = s.n;
        for o in &add.objects {
            self.add_object(s, o, rng);
        }
    }

    fn replay_step<R: Rng + ?Sized>(&self, s: &mut SearchState, a: Action, rng: &mut R) -> (Step<ObsKey>, bool) {
        let boundary = s.n_old as usize;
        self.step_with(s, a, boundary, true, rng)
    }

    fn settle(&self, s: &mut SearchState) {
        s.n_old = s.n;
    }
}

/// Why a problem could not be built from a scene.
#[derive(Debug, thiserror::Error)]
pub enum ProblemError {
    #[error("invalid search parameters: {0}")]
    Params(String),
    #[error("scene '{0}' has {1} waypoints, {2} lifts and {3} heads: each must be 1..=255 (and at most 64 waypoints)")]
    Robot(String, usize, usize, usize),
}

impl ObjectSearch {
    /// The problem on a scene's furniture and robot; `has_guess = false` is
    /// the `pomcp` baseline without the guessed target object.
    pub fn new(scene: &world::Scene, params: SearchParams, rollout: RolloutPolicy, has_guess: bool) -> Result<Self, ProblemError> {
        params.validate().map_err(ProblemError::Params)?;
        let r = &scene.robot;
        let (nw, nl, nh) = (r.waypoints.len(), r.lifts.len(), r.heads.len());
        let ok = |n: usize| (1..=255).contains(&n);
        if !(ok(nw) && ok(nl) && ok(nh)) || nw > 64 {
            return Err(ProblemError::Robot(scene.name.clone(), nw, nl, nh));
        }
        let sight = Sight { views: r.all_views(), occluders: world::visibility::Occluders::from_scene(scene) };
        let t = scene.target_size;
        let prior = SearchState {
            conf: RobotConf { waypoint: r.start.waypoint as u8, lift: r.start.lift as u8, head: r.start.head as u8 },
            objects: [ObjState::fresh(0, false); MAX_OBJECTS],
            boxes: [OBox::new(nalgebra::Point3::origin(), 0.0, t); MAX_OBJECTS],
            n: 0,
            n_old: 0,
            guess: ObjState::fresh(0, false),
            guess_box: OBox::new(nalgebra::Point3::origin(), 0.0, t),
            guess_cell: 0,
            has_guess,
            target: if has_guess { Target::Guess } else { Target::Unknown },
            step: 0,
            depth: 0,
        };
        Ok(Self { params, sight, n_waypoints: nw as u8, n_lifts: nl as u8, n_heads: nh as u8, rollout, prior })
    }
}
