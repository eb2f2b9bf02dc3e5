//! The object-search POMDP as a generative model for `crates/pomdp`
//! (MODEL.md sections 2-4), with the growing state of GPOMCP.

use pomdp::{GrowingPomdp, Pomdp, Step};
use rand::{Rng, RngExt};

use crate::params::{ParamsError, SearchParams, mean_extreme, mean_smallest_counted};
use crate::state::{
    Action, MAX_OBJECTS, ObjState, ObsKey, Outcome, RobotConf, SearchState, Target,
};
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
    /// As `DeclareOrMove`, but a move is chosen, with probability 0.7, as
    /// the one whose resulting view sees the most of the particle's target
    /// cells still below `C_t` (an informed rollout that uses the particle's
    /// hidden target, as QMDP-style rollouts do); otherwise at random.
    /// Measured no better than `DeclareOrMove` per simulation and several
    /// times slower, so not the default (docs/results.md, "Rollout cut-off
    /// and rollout policy").
    TargetSeeking,
    /// Declare when the rule holds, else drive towards the configuration
    /// that sees the most of the particle's target cells still below `C_t`
    /// (any configuration, not just one move away), or remove an occluder
    /// that opens such a view; a random move a quarter of the time
    /// ([`crate::seek`]).
    Seek,
    /// `Seek` when the particle's target is a detected object (its box is
    /// known), `DeclareOrMove` when it is the guess: seeking each particle's
    /// own sampled guess makes every action look as good as the others (each
    /// rollout finds its guess within a few steps), which hides the value of
    /// the views that clear the most grid mass.
    SeekDetected,
    /// `Seek` when the particle's target is a detected object, and for the
    /// guess a drive towards the configuration whose view shows the most of
    /// the guess grid's probability ([`ObjectSearch::cover_goal`], set from
    /// the real belief before each plan, the same for every particle): the
    /// greedy next-best view. Unlike seeking the particle's own guess it
    /// does not find every guess within a few steps, so the views that
    /// clear the most grid mass are worth more than the others.
    Cover,
    /// `Seek` when the particle's target is a detected object; for the
    /// guess `DeclareOrMove`, but when no view shows any cell the guess
    /// still needs past the detected objects, the removal that opens one (the half
    /// of `Seek` that does not flatten the guess's values: it acts only
    /// where a random walk could never show the guess).
    SeekUnblock,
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
    /// Its own detection probability (0: the global `p_d`), see
    /// [`SearchParams::per_object_detection`].
    pub p_detect: f32,
    /// Its log-odds ceiling ([`ObjState::ceiling`]).
    pub ceiling: u8,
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
    /// Fewest cells a view must show for the object to count as seen
    /// ([`SearchParams::min_cells_seen`]).
    pub min_cells: u32,
}

impl Sight {
    /// The 8-cell seen mask of `target` from configuration `cfg`, occluded by
    /// furniture and by the boxes of `others` whose bit is set in `active`;
    /// empty when fewer than `min_cells` cells show (the sensor would not
    /// detect so small a part).
    #[inline]
    pub fn cells(
        &self,
        cfg: usize,
        target: &OBox,
        others: &[OBox],
        active: u64,
        skip: usize,
    ) -> u8 {
        match self.views.get(cfg) {
            Some(v) => {
                let m = world::visibility::visible_cells(
                    v,
                    target,
                    &self.occluders,
                    others,
                    active,
                    skip,
                );
                if m.count_ones() < self.min_cells {
                    0
                } else {
                    m
                }
            }
            None => 0,
        }
    }

    /// Whether each of `b`'s 8 cells shows in some configuration's view with
    /// the furniture alone occluding: where the declaring rule could hold for
    /// an object of that box ([`crate::episode::GuessCells::Whole`]).
    pub fn shows_whole(&self, b: &OBox) -> bool {
        let mut seen = 0u8;
        (0..self.views.len()).any(|c| {
            seen |= self.cells(c, b, &[], 0, usize::MAX);
            seen == u8::MAX
        })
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
    /// Memoised view masks for the [`RolloutPolicy::Seek`] rollouts.
    pub views: crate::seek::ViewTable,
    /// What the pipeline really reported from each view, when
    /// [`SearchParams::delivered_views`] is set.
    pub delivered: crate::delivered::Delivered,
    /// The [`RolloutPolicy::Cover`] rollouts' goal: a configuration index,
    /// [`NO_GOAL`] when none is set.
    pub cover_goal: std::sync::atomic::AtomicU32,
}

/// [`ObjectSearch::cover_goal`] unset.
pub const NO_GOAL: u32 = u32::MAX;

impl ObjectSearch {
    /// Bit of a configuration's base pose in `grasp_from` masks: the waypoint
    /// (the arm may use any lift height while grasping).
    pub fn base_index(&self, c: RobotConf) -> usize {
        c.waypoint as usize
    }

    /// Index of a full configuration in the sight's view table (world's
    /// `RobotModel::config_index` order).
    pub fn conf_index(&self, c: RobotConf) -> usize {
        (c.waypoint as usize * self.n_lifts as usize + c.lift as usize) * self.n_heads as usize
            + c.head as usize
    }

    /// The cells of `target` that configuration `cfg` shows, with the boxes
    /// of `boxes` whose bit is set in `occ` occluding ([`Sight::cells`]);
    /// for a detected object (`skip` its index) what the pipeline last
    /// delivered there instead, where it has been there
    /// ([`crate::delivered::Delivered::recorded`]), when
    /// [`SearchParams::delivered_views`] is set, `active` being the
    /// particle's non-removed objects.
    #[inline]
    pub fn seen_cells(
        &self,
        cfg: usize,
        target: &OBox,
        boxes: &[OBox],
        occ: u64,
        skip: usize,
        active: u64,
    ) -> u8 {
        let sight = || self.sight.cells(cfg, target, boxes, occ, skip);
        match self.delivered() {
            Some(d) => d.shown(skip, cfg, active, sight),
            None => sight(),
        }
    }

    /// The delivered-cells records, when the tree reads them.
    pub fn delivered(&self) -> Option<&crate::delivered::Delivered> {
        self.params.delivered_views.then_some(&self.delivered)
    }

    /// The declaring rule on all 8 cells: mean of the `n_odds` smallest
    /// log-odds exceeds `C_t` (the guess's rule; a detected object's is
    /// [`Self::object_declarable`]).
    pub fn declarable(&self, o: &ObjState) -> bool {
        mean_extreme(&o.log_odds, self.params.n_odds, true) > self.params.c_t
    }

    /// The records that say which cells of each detected object the
    /// declaring rule counts, when [`SearchParams::deliverable_cells`]
    /// applies.
    pub fn counted(&self) -> Option<&crate::delivered::Delivered> {
        (self.params.deliverable_cells && self.params.delivered_views).then_some(&self.delivered)
    }

    /// The cells of detected object `i` that its declaring rule counts:
    /// those some view can still deliver, or all 8 (where fewer than
    /// [`crate::params::MIN_COUNTED_CELLS`] are, or nothing is set).
    #[inline]
    pub fn counted_cells(&self, i: usize) -> u8 {
        self.counted().map_or(u8::MAX, |d| d.counted(i))
    }

    /// The declaring rule of detected object `i`: mean of the `n_odds`
    /// smallest log-odds of its counted cells ([`Self::counted_cells`])
    /// exceeds `C_t`.
    pub fn object_declarable(&self, i: usize, o: &ObjState) -> bool {
        mean_smallest_counted(&o.log_odds, self.counted_cells(i), self.params.n_odds)
            > self.params.c_t
    }

    /// The obstacle rule ([`SearchParams::is_obstacle`]).
    pub fn is_obstacle(&self, o: &ObjState) -> bool {
        self.params.is_obstacle(&o.log_odds)
    }

    /// Applies the physical effect of `a` and returns its reward, or the
    /// terminal reward of a successful declare (MODEL.md section 3 table).
    fn act(&self, s: &mut SearchState, a: Action) -> (f64, bool) {
        let p = &self.params;
        match a {
            Action::MoveBase(i) => {
                s.conf.waypoint = i;
                s.grasp_failed_here = 0;
            }
            Action::MoveLift(k) => s.conf.lift = k,
            Action::MoveHead(j) => s.conf.head = j,
            Action::RemoveObject(i) => {
                let base = self.base_index(s.conf);
                if let Some(o) = s.objects[..s.n as usize].get_mut(i as usize)
                    && !o.removed
                    && o.movable
                    && o.grasp_from & (1u64 << base) != 0
                {
                    o.removed = true;
                }
            }
            Action::DeclareObject(i) => {
                // A removed object is out of the room: the robot cannot point
                // at it, and the simulator matches declares against present
                // objects only (MODEL.md section 3).
                if let Some(o) = s.objects().get(i as usize)
                    && !o.removed
                    && self.object_declarable(i as usize, o)
                {
                    let hit = s.target == Target::Object(i);
                    return (if hit { p.r_max } else { p.r_wrong }, true);
                }
            }
            Action::DeclareGuess => {
                if s.has_guess && self.declarable(&s.guess) {
                    return (
                        if s.target == Target::Guess {
                            p.r_max
                        } else {
                            p.r_wrong
                        },
                        true,
                    );
                }
            }
        }
        (p.r_min, false)
    }

    /// Draws a detection outcome and updates the seen cells' log-odds.
    ///
    /// Exactly one uniform draw per seen, non-obstacle object: the replay
    /// contract of [`GrowingPomdp`] depends on this count and order.
    fn detect<R: Rng + ?Sized>(
        &self,
        o: &mut ObjState,
        seen: u8,
        is_target: bool,
        rng: &mut R,
    ) -> Outcome {
        if seen == 0 || o.obstacle {
            return Outcome::Unseen;
        }
        let u: f32 = rng.random();
        let (p_d, step) = if self.params.per_object_detection && o.p_detect > 0.0 {
            (o.p_detect, crate::params::logit(o.p_detect))
        } else {
            (self.params.p_detect, self.params.delta())
        };
        let says_target = (u < p_d) == is_target;
        let (delta, outcome) = if says_target {
            (step, Outcome::Target)
        } else {
            (-step, Outcome::NonTarget)
        };
        let l = self.params.l_max;
        let top = o.max_log_odds(l);
        for (c, lo) in o.log_odds.iter_mut().enumerate() {
            if seen & (1 << c) != 0 {
                *lo = (*lo + delta).clamp(-l, top);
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
        let old_mask = if boundary >= 64 {
            u64::MAX
        } else {
            (1u64 << boundary) - 1
        };
        let mut key = ObsKey::default();
        let mut differs = false;
        if s.has_guess {
            // The guess is hypothetical: occluded by objects, occluding none.
            let seen = self.sight.cells(
                cfg,
                &s.guess_box,
                &s.boxes[..n],
                active & old_mask,
                usize::MAX,
            );
            if check_two_way && boundary < n {
                differs |= seen
                    != self
                        .sight
                        .cells(cfg, &s.guess_box, &s.boxes[..n], active, usize::MAX);
            }
            let is_t = s.target == Target::Guess;
            key.set(ObsKey::GUESS, self.detect(&mut s.guess, seen, is_t, rng));
        }
        for i in 0..n {
            if s.objects[i].removed {
                continue;
            }
            let occ = if i < boundary {
                active & old_mask
            } else {
                active
            };
            let seen = self.seen_cells(cfg, &s.boxes[i], &s.boxes[..n], occ, i, active);
            if check_two_way && i < boundary && boundary < n {
                differs |=
                    seen != self.seen_cells(cfg, &s.boxes[i], &s.boxes[..n], active, i, active);
            }
            let is_t = s.target == Target::Object(i as u8);
            key.set(
                ObsKey::object_slot(i),
                self.detect(&mut s.objects[i], seen, is_t, rng),
            );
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
        let (reward, declared) = self.act(s, a);
        if declared {
            return (
                Step {
                    obs: ObsKey::default(),
                    reward,
                    terminal: true,
                },
                false,
            );
        }
        let (obs, differs) = self.observe(s, boundary, check_two_way, rng);
        let terminal = s.step >= self.params.max_steps;
        (
            Step {
                obs,
                reward,
                terminal,
            },
            differs,
        )
    }

    /// Appends the legal actions of a configuration and detection state
    /// `depth` steps below the planning root (`DeclareGuess` only below it).
    ///
    /// Every particle of one tree node shares the configuration, the detected
    /// boxes and the depth, so every particle of a node gets the same list
    /// (POMCP expands a node from whichever particle arrives first).
    fn legal(&self, s: &SearchState, depth: u32, out: &mut Vec<Action>) {
        let c = s.conf;
        out.extend(
            (0..self.n_waypoints)
                .filter(|&i| i != c.waypoint)
                .map(Action::MoveBase),
        );
        out.extend(
            (0..self.n_lifts)
                .filter(|&k| k != c.lift)
                .map(Action::MoveLift),
        );
        // The current head preset stays on the list: "look again", the one
        // action that re-senses without moving (detections are noisy, so a
        // second look from the same pose is evidence too).
        out.extend((0..self.n_heads).map(Action::MoveHead));
        // An object already put away is not there to grasp: offering its
        // remove again only spends steps (and a failed real grasp of it
        // would mark it immovable).
        // Nor is a grasp that just failed from this very base pose retried
        // before the base moves (`SearchState::grasp_failed_here`).
        let base = 1u64 << self.base_index(c);
        for (i, o) in s.objects().iter().enumerate() {
            if !o.removed && o.grasp_from & base != 0 && s.grasp_failed_here & (1 << i) == 0 {
                out.push(Action::RemoveObject(i as u8));
            }
        }
        // A declare whose rule fails is a no-op costing R_min, the same as
        // staying put: it is offered only when the rule holds (the log-odds
        // are known at the root and shared by a node's particles below it),
        // which keeps the branching factor down where nothing is declarable.
        for (i, o) in s.objects().iter().enumerate() {
            if !o.removed && self.object_declarable(i, o) {
                out.push(Action::DeclareObject(i as u8));
            }
        }
        if s.has_guess && depth > 0 && self.declarable(&s.guess) {
            out.push(Action::DeclareGuess);
        }
    }

    /// Adds one new object to a particle (MODEL.md section 6, growing state).
    ///
    /// Particles whose target is the guess and whose guess lies under the new
    /// box predicted this discovery: they switch their target to it. Others
    /// switch with probability given by the object's target weight.
    pub fn add_object<R: Rng + ?Sized>(
        &self,
        s: &mut SearchState,
        o: &NewObject,
        rng: &mut R,
    ) -> bool {
        let i = s.n as usize;
        if i >= MAX_OBJECTS {
            return false;
        }
        let movable = rng.random::<f32>() < o.r_move;
        let switch_draw: f32 = rng.random();
        let mut st = ObjState::fresh(o.grasp_from, movable);
        st.log_odds = o.log_odds;
        st.p_detect = o.p_detect;
        st.ceiling = o.ceiling;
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

/// The reach mask of an object box: bit `w` set when the object's centre is
/// within the arm's reach from waypoint `w` at some lift height.
///
/// Whether the gripper can close on it is left to the move-ability `r_move`
/// that perception estimates (0 for objects too large to grasp, appendix D):
/// a size test on an estimated box would flip with a few millimetres of box
/// noise around the gripper opening and hide `remove_object_i` for good.
pub fn grasp_mask(robot: &world::RobotModel, obox: &OBox) -> u64 {
    // Reach only: whether the object fits the gripper is the move-ability
    // estimate's call (`r_move = 0` for an object too big, which
    // `TrackedObject::removable_from` turns into "never offered"). Testing the
    // estimated box against the 0.10 m opening here once hid the remove of
    // hidden_2's 0.10 m box whenever box noise made it look wider.
    let reachable = |w: usize| {
        robot
            .base_pose(w, &world::PoseError::ZERO)
            .is_some_and(|base| robot.lifts.iter().any(|&l| robot.in_reach(&base, l, obox)))
    };
    (0..robot.waypoints.len().min(64))
        .filter(|&w| reachable(w))
        .fold(0u64, |m, w| m | (1u64 << w))
}

/// Whether the guess's centre lies within the new box's footprint (grown by
/// the guess's half size): the new object stands where the guess was.
fn footprint_contains(obox: &OBox, guess: &OBox) -> bool {
    let l = obox.to_local(&guess.center);
    l.x.abs() <= obox.half.x + guess.half.x && l.y.abs() <= obox.half.y + guess.half.y
}

impl ObjectSearch {
    /// The rollout's declare: the guess or the first object whose rule holds.
    fn declare_if_possible(&self, s: &SearchState, depth: u32) -> Option<Action> {
        if s.has_guess && depth > 0 && self.declarable(&s.guess) {
            return Some(Action::DeclareGuess);
        }
        s.objects()
            .iter()
            .enumerate()
            .position(|(i, o)| !o.removed && self.object_declarable(i, o))
            .map(|i| Action::DeclareObject(i as u8))
    }

    /// The [`RolloutPolicy::Cover`] move: [`Self::cover_step`], a random
    /// move a quarter of the time and when there is no goal or that move is
    /// not legal.
    fn cover_move<R: Rng + ?Sized>(
        &self,
        s: &SearchState,
        legal: &[Action],
        rng: &mut R,
    ) -> Action {
        let Some(a) = self.cover_step(s) else {
            return self.random_move(legal, rng);
        };
        if rng.random::<f32>() < crate::seek::EXPLORE || !legal.contains(&a) {
            return self.random_move(legal, rng);
        }
        a
    }

    /// The first move from `s` towards [`Self::cover_goal`] (looking again
    /// once there); `None` without a goal.
    fn cover_step(&self, s: &SearchState) -> Option<Action> {
        let goal = self.cover_goal.load(std::sync::atomic::Ordering::Relaxed);
        (goal != NO_GOAL).then(|| crate::seek::step_towards(s.conf, self.dims().conf(goal as u16)))
    }

    /// The configuration table's dimensions.
    pub(crate) fn dims(&self) -> crate::seek::Dims {
        crate::seek::Dims {
            lifts: self.n_lifts,
            heads: self.n_heads,
        }
    }

    /// A uniformly random legal action that is not a declare.
    fn random_move<R: Rng + ?Sized>(&self, legal: &[Action], rng: &mut R) -> Action {
        let is_move = |a: &&Action| !matches!(a, Action::DeclareObject(_) | Action::DeclareGuess);
        let n = legal.iter().filter(is_move).count();
        if n == 0 {
            return legal[rng.random_range(0..legal.len())];
        }
        *legal
            .iter()
            .filter(is_move)
            .nth(rng.random_range(0..n))
            .unwrap_or(&legal[0])
    }

    /// The move whose resulting view sees the most cells of the particle's
    /// target that still need evidence (log-odds below `C_t`); `None` when
    /// no move sees any.
    fn best_view_move(&self, s: &SearchState, legal: &[Action]) -> Option<Action> {
        let n = s.n as usize;
        let (tbox, lo, skip) = match s.target {
            Target::Guess if s.has_guess => (&s.guess_box, &s.guess.log_odds, usize::MAX),
            Target::Object(i) if (i as usize) < n => (
                &s.boxes[i as usize],
                &s.objects[i as usize].log_odds,
                i as usize,
            ),
            _ => return None,
        };
        let needed = crate::seek::needed_cells(lo, self.params.c_t) & self.counted_cells(skip);
        if needed == 0 {
            return None;
        }
        let active = s.active_mask();
        let mut best = (0u32, None);
        for &a in legal {
            let mut c = s.conf;
            match a {
                Action::MoveBase(i) => c.waypoint = i,
                Action::MoveLift(k) => c.lift = k,
                Action::MoveHead(j) => c.head = j,
                _ => continue,
            }
            let seen = self.seen_cells(
                self.conf_index(c),
                tbox,
                &s.boxes[..n],
                active,
                skip,
                active,
            );
            let gain = (seen & needed).count_ones();
            if gain > best.0 {
                best = (gain, Some(a));
            }
        }
        best.1
    }
}

impl ObjectSearch {
    fn seeker(&self) -> crate::seek::Seeker<'_> {
        crate::seek::Seeker {
            sight: &self.sight,
            delivered: self.delivered(),
            counted: self.counted(),
            table: &self.views,
            dims: self.dims(),
            c_t: self.params.c_t,
        }
    }
}

impl Pomdp for ObjectSearch {
    type State = SearchState;
    type Action = Action;
    type Obs = ObsKey;

    fn discount(&self) -> f64 {
        self.params.gamma
    }

    fn actions(&self, s: &SearchState, depth: u32, out: &mut Vec<Action>) {
        self.legal(s, depth, out);
    }

    /// A declare that the rule allows ends the episode with +R_max or
    /// R_wrong by the particle's target alone: the tree values it by the
    /// node's belief that the object is the target.
    fn terminal_reward(&self, s: &SearchState, a: Action) -> Option<f64> {
        let target = match a {
            Action::DeclareObject(i) => {
                let o = s.objects().get(i as usize)?;
                (!o.removed && self.object_declarable(i as usize, o))
                    .then_some(Target::Object(i))?
            }
            Action::DeclareGuess => {
                (s.has_guess && self.declarable(&s.guess)).then_some(Target::Guess)?
            }
            _ => return None,
        };
        let p = &self.params;
        Some(if s.target == target {
            p.r_max
        } else {
            p.r_wrong
        })
    }

    fn step<R: Rng + ?Sized>(&self, s: &mut SearchState, a: Action, rng: &mut R) -> Step<ObsKey> {
        self.step_with(s, a, s.n as usize, false, rng).0
    }

    fn sample_initial<R: Rng + ?Sized>(&self, _rng: &mut R) -> SearchState {
        self.prior
    }

    /// With the cover rollout, a guess particle prefers the first move
    /// towards the cover goal (none once there, or without a goal).
    fn preferred_actions(&self, s: &SearchState, _depth: u32, out: &mut Vec<Action>) {
        if self.rollout != RolloutPolicy::Cover || s.target != Target::Guess {
            return;
        }
        let goal = self.cover_goal.load(std::sync::atomic::Ordering::Relaxed);
        if self.conf_index(s.conf) != goal as usize {
            out.extend(self.cover_step(s));
        }
    }

    fn rollout_action<R: Rng + ?Sized>(
        &self,
        s: &SearchState,
        depth: u32,
        legal: &[Action],
        rng: &mut R,
    ) -> Action {
        match self.rollout {
            RolloutPolicy::Random => legal[rng.random_range(0..legal.len())],
            RolloutPolicy::TargetSeeking => {
                if let Some(a) = self.declare_if_possible(s, depth) {
                    return a;
                }
                if rng.random::<f32>() < 0.7
                    && let Some(a) = self.best_view_move(s, legal)
                {
                    return a;
                }
                self.random_move(legal, rng)
            }
            RolloutPolicy::SeekDetected if s.target == Target::Guess => self
                .declare_if_possible(s, depth)
                .unwrap_or_else(|| self.random_move(legal, rng)),
            RolloutPolicy::Cover if s.target == Target::Guess => self
                .declare_if_possible(s, depth)
                .unwrap_or_else(|| self.cover_move(s, legal, rng)),
            RolloutPolicy::SeekUnblock if s.target == Target::Guess => {
                self.declare_if_possible(s, depth).unwrap_or_else(|| {
                    self.seeker()
                        .unblock(s, rng)
                        .filter(|a| legal.contains(a))
                        .unwrap_or_else(|| self.random_move(legal, rng))
                })
            }
            RolloutPolicy::Seek
            | RolloutPolicy::SeekDetected
            | RolloutPolicy::Cover
            | RolloutPolicy::SeekUnblock => {
                self.declare_if_possible(s, depth).unwrap_or_else(|| {
                    self.seeker()
                        .action(s, rng)
                        .filter(|a| legal.contains(a))
                        .unwrap_or_else(|| self.random_move(legal, rng))
                })
            }
            // Declares that cannot succeed are skipped: they only burn R_min.
            RolloutPolicy::DeclareOrMove => self
                .declare_if_possible(s, depth)
                .unwrap_or_else(|| self.random_move(legal, rng)),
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

    fn replay_step<R: Rng + ?Sized>(
        &self,
        s: &mut SearchState,
        a: Action,
        rng: &mut R,
    ) -> (Step<ObsKey>, bool) {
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
    #[error("invalid search parameters")]
    Params(#[from] ParamsError),
    #[error(
        "scene '{0}' has {1} waypoints, {2} lifts and {3} heads: each must be 1..=255 (and at most 64 waypoints)"
    )]
    Robot(String, usize, usize, usize),
}

impl ObjectSearch {
    /// The problem on a scene's furniture and robot; `has_guess = false` is
    /// the `pomcp` baseline without the guessed target object.
    pub fn new(
        scene: &world::Scene,
        params: SearchParams,
        rollout: RolloutPolicy,
        has_guess: bool,
    ) -> Result<Self, ProblemError> {
        params.validate()?;
        let r = &scene.robot;
        let (nw, nl, nh) = (r.waypoints.len(), r.lifts.len(), r.heads.len());
        let ok = |n: usize| (1..=255).contains(&n);
        if !(ok(nw) && ok(nl) && ok(nh)) || nw > 64 {
            return Err(ProblemError::Robot(scene.name.clone(), nw, nl, nh));
        }
        let sight = Sight {
            views: r.all_views(),
            occluders: world::visibility::Occluders::from_scene(scene),
            min_cells: params.min_cells_seen,
        };
        let n_views = sight.views.len();
        let t = scene.target_size;
        let prior = SearchState {
            conf: RobotConf {
                waypoint: r.start.waypoint as u8,
                lift: r.start.lift as u8,
                head: r.start.head as u8,
            },
            objects: [ObjState::fresh(0, false); MAX_OBJECTS],
            boxes: [OBox::new(nalgebra::Point3::origin(), 0.0, t); MAX_OBJECTS],
            n: 0,
            n_old: 0,
            guess: ObjState::fresh(0, false),
            guess_box: OBox::new(nalgebra::Point3::origin(), 0.0, t),
            guess_cell: 0,
            has_guess,
            target: if has_guess {
                Target::Guess
            } else {
                Target::Unknown
            },
            step: 0,
            grasp_failed_here: 0,
        };
        Ok(Self {
            params,
            sight,
            n_waypoints: nw as u8,
            n_lifts: nl as u8,
            n_heads: nh as u8,
            rollout,
            prior,
            views: Default::default(),
            delivered: crate::delivered::Delivered::new(n_views),
            cover_goal: std::sync::atomic::AtomicU32::new(NO_GOAL),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;
    use world::Scene;

    fn setup() -> (Scene, ObjectSearch) {
        let scene = Scene::builtin("hidden_1").unwrap();
        let p = ObjectSearch::new(&scene, SearchParams::default(), RolloutPolicy::Random, true)
            .unwrap();
        (scene, p)
    }

    fn new_object(scene: &Scene, name: &str) -> NewObject {
        let o = scene.objects.iter().find(|o| o.name == name).unwrap();
        let grasp_from = crate::problem::grasp_mask(&scene.robot, &o.obox);
        NewObject {
            obox: o.obox,
            r_move: 1.0,
            target_weight: 0.0,
            grasp_from,
            log_odds: [0.0; 8],
            p_detect: 0.0,
            ceiling: u8::MAX,
        }
    }

    /// The first built-in scene with an object some waypoint can grasp, and
    /// that object's name.
    fn graspable_scene() -> (Scene, String) {
        Scene::builtin_names()
            .into_iter()
            .map(|n| Scene::builtin(n).unwrap())
            .find_map(|sc| {
                let name = sc
                    .objects
                    .iter()
                    .find(|o| new_object(&sc, &o.name).grasp_from != 0)?
                    .name
                    .clone();
                Some((sc, name))
            })
            .expect("some built-in scene has a graspable object")
    }

    /// A problem over hidden_1 with `params` and a state holding every one of
    /// the scene's objects as detected.
    fn with_every_object(params: SearchParams) -> (Scene, ObjectSearch, SearchState) {
        let (scene, _) = setup();
        let p = ObjectSearch::new(&scene, params, RolloutPolicy::Random, true).unwrap();
        let objs: Vec<NewObject> = scene
            .objects
            .iter()
            .map(|o| new_object(&scene, &o.name))
            .collect();
        let s = with_objects(&p, &objs);
        (scene, p, s)
    }

    fn with_objects(p: &ObjectSearch, objs: &[NewObject]) -> SearchState {
        let mut s = p.prior;
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        for o in objs {
            p.add_object(&mut s, o, &mut rng);
        }
        s.n_old = s.n;
        s
    }

    #[test]
    fn moves_cost_r_min_and_change_the_configuration() {
        let (_, p) = setup();
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        for a in [
            Action::MoveBase(2),
            Action::MoveLift(1),
            Action::MoveHead(4),
        ] {
            let mut s = p.prior;
            let st = p.step(&mut s, a, &mut rng);
            assert_eq!(st.reward, -20.0);
            assert!(!st.terminal);
            assert_eq!(s.step, 1);
        }
        let mut s = p.prior;
        p.step(&mut s, Action::MoveBase(3), &mut rng);
        p.step(&mut s, Action::MoveLift(2), &mut rng);
        p.step(&mut s, Action::MoveHead(5), &mut rng);
        assert_eq!(
            s.conf,
            RobotConf {
                waypoint: 3,
                lift: 2,
                head: 5
            }
        );
    }

    /// The setup's problem with its big box and its target cup detected,
    /// the cup the particle's target.
    fn box_and_cup() -> (Scene, ObjectSearch, SearchState) {
        let (scene, p) = setup();
        let mut s = with_objects(
            &p,
            &[new_object(&scene, "big_box"), new_object(&scene, "cup_t")],
        );
        s.target = Target::Object(1);
        (scene, p, s)
    }

    #[test]
    fn declare_follows_the_rule_and_the_target() {
        let (scene, p, mut s) = box_and_cup();
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        // Below C_t: a declare is a no-op that costs R_min.
        s.objects[1].log_odds = [2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 1.0, 2.5];
        let mut t = s;
        let st = p.step(&mut t, Action::DeclareObject(1), &mut rng);
        assert_eq!(
            (st.reward, st.terminal),
            (-20.0, false),
            "mean of the 2 smallest is 1.75 < 2"
        );
        // Above C_t on the target: R_max, terminal.
        s.objects[1].log_odds = [2.5; 8];
        let mut t = s;
        let st = p.step(&mut t, Action::DeclareObject(1), &mut rng);
        assert_eq!((st.reward, st.terminal), (100_000.0, true));
        // Above C_t on a non-target: R_wrong, terminal.
        s.objects[0].log_odds = [2.5; 8];
        let mut t = s;
        let st = p.step(&mut t, Action::DeclareObject(0), &mut rng);
        assert_eq!((st.reward, st.terminal), (-100_000.0, true));
        // n_odds = 4 is stricter: two low cells now sink the mean.
        let p4 = ObjectSearch {
            params: SearchParams {
                n_odds: 4,
                ..p.params
            },
            ..ObjectSearch::new(&scene, p.params, RolloutPolicy::Random, true).unwrap()
        };
        // A larger n_odds averages more cells, so two unseen cells hurt less.
        let mut o = s.objects[1];
        o.log_odds = [0.5, 0.5, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0];
        assert!(!p.declarable(&o), "2 smallest: 0.5");
        assert!(p4.declarable(&o), "4 smallest: 2.75");
        o.log_odds = [3.0, 3.0, 1.5, 5.0, 5.0, 5.0, 5.0, 5.0];
        assert!(p.declarable(&o), "2 smallest: (1.5 + 3) / 2 = 2.25");
    }

    /// The tree values a terminal action by `terminal_reward` over a node's
    /// particles: it must be the step's reward wherever the step ends the
    /// episode, and nothing wherever it does not.
    #[test]
    fn terminal_reward_is_the_steps_reward_where_it_ends_the_episode() {
        let (_, p, s) = box_and_cup();
        let mut rng = Pcg64Mcg::seed_from_u64(4);
        let mut checked = [0usize; 2];
        for lo in [1.0, 2.5] {
            for removed in [false, true] {
                for target in [Target::Object(0), Target::Object(1), Target::Guess] {
                    let mut u = s;
                    u.target = target;
                    u.objects[1].log_odds = [lo; 8];
                    u.objects[1].removed = removed;
                    u.guess.log_odds = [lo; 8];
                    for a in [
                        Action::DeclareObject(1),
                        Action::DeclareGuess,
                        Action::MoveHead(2),
                        Action::RemoveObject(1),
                    ] {
                        let st = p.step(&mut u.clone(), a, &mut rng);
                        let want = st.terminal.then_some(st.reward);
                        assert_eq!(
                            p.terminal_reward(&u, a),
                            want,
                            "{a:?} {lo} {removed} {target:?}"
                        );
                        checked[usize::from(st.terminal)] += 1;
                    }
                }
            }
        }
        assert!(checked[1] >= 6, "terminal cases checked: {checked:?}");
    }

    #[test]
    fn guess_declare_is_legal_inside_the_tree_only() {
        let (_, p) = setup();
        let mut s = p.prior;
        s.guess.log_odds = [3.0; 8];
        let mut out = Vec::new();
        p.actions(&s, 0, &mut out);
        assert!(!out.contains(&Action::DeclareGuess));
        out.clear();
        p.actions(&s, 1, &mut out);
        assert!(out.contains(&Action::DeclareGuess));
        s.guess.log_odds = [1.0; 8];
        out.clear();
        p.actions(&s, 1, &mut out);
        assert!(
            !out.contains(&Action::DeclareGuess),
            "offered only when the rule holds"
        );
        assert!(
            !out.contains(&Action::MoveBase(s.conf.waypoint)),
            "staying put is not a move"
        );
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        s.target = Target::Guess;
        s.guess.log_odds = [3.0; 8];
        let st = p.step(&mut s, Action::DeclareGuess, &mut rng);
        assert_eq!((st.reward, st.terminal), (100_000.0, true));
    }

    #[test]
    fn remove_needs_reach_size_and_movability() {
        let (scene, _) = setup();
        let big = scene.objects.iter().find(|o| o.name == "big_box").unwrap();
        assert!(
            !scene.robot.fits_gripper(&big.obox),
            "the big box is wider than the gripper"
        );
        // Some built-in scene has an obstacle the arm can reach.
        let (scene, name) = graspable_scene();
        let p = ObjectSearch::new(&scene, SearchParams::default(), RolloutPolicy::Random, true)
            .unwrap();
        let cup = new_object(&scene, &name);
        // Object 0: out of reach from everywhere.
        let big = NewObject {
            grasp_from: 0,
            ..cup
        };
        let w = (0..64)
            .find(|w| cup.grasp_from & (1 << w) != 0)
            .expect("the cup is reachable from some waypoint") as u8;
        let far = (0..p.n_waypoints).find(|w| cup.grasp_from & (1 << w) == 0);
        let mut rng = Pcg64Mcg::seed_from_u64(4);
        let mut s = with_objects(&p, &[big, cup]);
        s.conf.waypoint = w;
        s.objects[1].movable = false;
        let mut t = s;
        assert_eq!(
            p.step(&mut t, Action::RemoveObject(1), &mut rng).reward,
            -20.0
        );
        assert!(!t.objects[1].removed, "immovable in this particle");
        s.objects[1].movable = true;
        let mut t = s;
        p.step(&mut t, Action::RemoveObject(1), &mut rng);
        assert!(t.objects[1].removed);
        let mut out = Vec::new();
        p.actions(&s, 0, &mut out);
        assert!(out.contains(&Action::RemoveObject(1)) && !out.contains(&Action::RemoveObject(0)));
        out.clear();
        p.actions(&t, 1, &mut out);
        assert!(!out.contains(&Action::RemoveObject(1)), "already removed");
        if let Some(far) = far {
            let mut t = s;
            t.conf.waypoint = far;
            p.step(&mut t, Action::RemoveObject(1), &mut rng);
            assert!(!t.objects[1].removed, "out of reach from waypoint {far}");
        }
    }

    /// The model bug of issue 12: the planner removed the object it believed
    /// was the target, then declared it and scored R_wrong, because the model
    /// still paid a declare of a removed object. The simulator only matches
    /// objects still in the room, so the model must not offer or pay it.
    #[test]
    fn a_removed_target_can_be_neither_declared_nor_offered() {
        let (scene, name) = graspable_scene();
        let p = ObjectSearch::new(
            &scene,
            SearchParams::default(),
            RolloutPolicy::DeclareOrMove,
            true,
        )
        .unwrap();
        let obj = new_object(&scene, &name);
        let w = (0..64).find(|w| obj.grasp_from & (1 << w) != 0).unwrap() as u8;
        let mut s = with_objects(&p, &[obj]);
        s.conf.waypoint = w;
        s.target = Target::Object(0);
        s.objects[0].movable = true;
        s.objects[0].log_odds = [3.0; 8];
        let mut out = Vec::new();
        p.actions(&s, 1, &mut out);
        assert!(
            out.contains(&Action::DeclareObject(0)),
            "declarable while present"
        );
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        let mut t = s;
        p.step(&mut t, Action::RemoveObject(0), &mut rng);
        assert!(t.objects[0].removed);
        out.clear();
        p.actions(&t, 2, &mut out);
        assert!(
            !out.contains(&Action::DeclareObject(0)),
            "a removed object is not offered for declaring: {out:?}"
        );
        let st = p.step(&mut t, Action::DeclareObject(0), &mut rng);
        assert_eq!(
            (st.reward, st.terminal),
            (-20.0, false),
            "declaring a removed target pays nothing"
        );
        let legal: Vec<Action> = out.clone();
        for _ in 0..50 {
            let a = p.rollout_action(&t, 2, &legal, &mut rng);
            assert_ne!(
                a,
                Action::DeclareObject(0),
                "nor does the rollout declare it"
            );
        }
    }

    #[test]
    fn a_grasp_that_failed_here_is_not_retried_until_the_base_moves() {
        let (scene, name) = graspable_scene();
        let p = ObjectSearch::new(&scene, SearchParams::default(), RolloutPolicy::Random, true)
            .unwrap();
        let obj = new_object(&scene, &name);
        let w = (0..64).find(|w| obj.grasp_from & (1 << w) != 0).unwrap() as u8;
        let mut s = with_objects(&p, &[obj]);
        s.conf.waypoint = w;
        s.grasp_failed_here = 1;
        let mut out = Vec::new();
        p.actions(&s, 0, &mut out);
        assert!(
            !out.contains(&Action::RemoveObject(0)),
            "failed from this pose: {out:?}"
        );
        let other = (0..p.n_waypoints).find(|&x| x != w).unwrap();
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        p.step(&mut s, Action::MoveBase(other), &mut rng);
        p.step(&mut s, Action::MoveBase(w), &mut rng);
        assert_eq!(s.grasp_failed_here, 0, "moving the base clears it");
        out.clear();
        p.actions(&s, 2, &mut out);
        assert!(out.contains(&Action::RemoveObject(0)));
    }

    #[test]
    fn simulated_detections_stop_at_the_objects_ceiling() {
        let (_, p) = setup();
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut o = ObjState::fresh(0, true);
        o.ceiling = 8; // 0.8: a look-alike scored 0.6
        for _ in 0..20 {
            p.detect(&mut o, 0xFF, true, &mut rng);
        }
        assert!(
            o.log_odds.iter().all(|&l| l <= 0.8 + 1e-6),
            "{:?}",
            o.log_odds
        );
        assert!(!p.declarable(&o), "the tree never declares it either");
        let mut free = ObjState::fresh(0, true);
        for _ in 0..20 {
            p.detect(&mut free, 0xFF, true, &mut rng);
        }
        assert!(p.declarable(&free));
        assert_eq!(
            std::mem::size_of::<ObjState>(),
            48,
            "the ceiling lives in padding"
        );
    }

    #[test]
    fn the_paper_profile_uses_each_objects_p_d_and_the_smallest_rule() {
        let (_, p) = setup();
        let mut o = ObjState::fresh(0, true);
        // Two cells far below C_d, the rest high: the appendix's rule (the
        // smallest) calls it an obstacle, ours (the largest) does not.
        o.log_odds = [-5.0, -5.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0];
        assert!(!p.is_obstacle(&o));
        let paper = SearchParams {
            obstacle_rule: crate::params::ObstacleRule::Smallest,
            per_object_detection: true,
            ..SearchParams::default()
        };
        assert!(paper.is_obstacle(&o.log_odds));
        // The detection step follows the object's own p_d = 0.95.
        let scene = Scene::builtin("hidden_1").unwrap();
        let pp = ObjectSearch::new(&scene, paper, RolloutPolicy::Random, true).unwrap();
        let mut rng = Pcg64Mcg::seed_from_u64(8);
        let mut x = ObjState::fresh(0, true);
        x.p_detect = 0.95;
        let out = pp.detect(&mut x, 1, true, &mut rng);
        let step = crate::params::logit(0.95);
        let expect = if out == Outcome::Target { step } else { -step };
        assert!(
            (x.log_odds[0] - expect).abs() < 1e-5,
            "{} vs {expect}",
            x.log_odds[0]
        );
        let mut y = ObjState::fresh(0, true);
        y.p_detect = 0.95;
        p.detect(&mut y, 1, true, &mut rng);
        assert!(
            (y.log_odds[0].abs() - p.params.delta()).abs() < 1e-5,
            "default: the global p_d"
        );
    }

    /// One step of a rollout at `depth`: the policy's action and its outcome.
    fn rollout_step(
        p: &ObjectSearch,
        x: &mut SearchState,
        depth: u32,
        rng: &mut Pcg64Mcg,
    ) -> (Action, pomdp::Step<ObsKey>) {
        let mut legal = Vec::new();
        p.actions(x, depth, &mut legal);
        let a = p.rollout_action(x, depth, &legal, rng);
        (a, p.step(x, a, rng))
    }

    /// The seeking rollout drives the robot, within three moves, to a
    /// configuration that sees the particle's (detected) target, where a
    /// random walk from the start usually does not get.
    #[test]
    fn the_seek_rollout_reaches_a_view_of_a_detected_target() {
        let scene = Scene::builtin("hidden_2").unwrap();
        let p = ObjectSearch::new(
            &scene,
            SearchParams::default(),
            RolloutPolicy::SeekDetected,
            true,
        )
        .unwrap();
        let t = &scene.objects[scene.target];
        let mut s = with_objects(&p, &[new_object(&scene, &t.name)]);
        s.target = Target::Object(0);
        let sees = |s: &SearchState| {
            p.sight.cells(
                p.conf_index(s.conf),
                &s.boxes[0],
                &s.boxes[..1],
                s.active_mask(),
                0,
            )
        };
        // Start from a configuration that does not see it.
        let blind = (0..p.sight.views.len())
            .map(|c| {
                let (h, l) = (p.n_heads as usize, p.n_lifts as usize);
                RobotConf {
                    waypoint: (c / (h * l)) as u8,
                    lift: ((c / h) % l) as u8,
                    head: (c % h) as u8,
                }
            })
            .find(|&c| {
                let mut x = s;
                x.conf = c;
                sees(&x) == 0
            })
            .expect("some configuration does not see the target");
        s.conf = blind;
        let mut rng = Pcg64Mcg::seed_from_u64(11);
        let mut reached = 0;
        for _ in 0..20 {
            let mut x = s;
            for k in 0..3 {
                rollout_step(&p, &mut x, 1 + k, &mut rng);
            }
            reached += u32::from(sees(&x) != 0);
        }
        assert!(reached >= 10, "reached a view in {reached} of 20 rollouts");
        // A guess particle is not sought: its rollout moves at random.
        let mut g = s;
        g.target = Target::Guess;
        let mut legal = Vec::new();
        p.actions(&g, 1, &mut legal);
        let picks: std::collections::HashSet<_> = (0..200)
            .map(|_| p.rollout_action(&g, 1, &legal, &mut rng))
            .collect();
        assert!(picks.len() > 5, "random moves for the guess, got {picks:?}");
    }

    /// On two_deep the target's back cells show only once occluders before it
    /// are put away: the seeking rollout must find the removal and then the
    /// views, so that rollouts from the start reach the declare (a random
    /// walk almost never does).
    #[test]
    fn the_seek_rollout_reaches_two_deeps_declare() {
        let scene = Scene::builtin("two_deep").unwrap();
        let declares = |rollout| {
            let p = ObjectSearch::new(&scene, SearchParams::default(), rollout, true).unwrap();
            let objs: Vec<_> = scene
                .objects
                .iter()
                .map(|o| new_object(&scene, &o.name))
                .collect();
            let mut s = with_objects(&p, &objs);
            s.target = Target::Object(scene.target as u8);
            let mut rng = Pcg64Mcg::seed_from_u64(3);
            let mut found = 0;
            for _ in 0..40 {
                let mut x = s;
                for k in 0..30 {
                    let (a, step) = rollout_step(&p, &mut x, 1 + k, &mut rng);
                    if step.terminal {
                        found += u32::from(a == Action::DeclareObject(scene.target as u8));
                        break;
                    }
                }
            }
            found
        };
        let seek = declares(RolloutPolicy::SeekDetected);
        let random = declares(RolloutPolicy::DeclareOrMove);
        assert!(
            seek >= 24,
            "seek declared the target in {seek} of 40 rollouts"
        );
        assert!(random <= 4, "a random walk declared it in {random} of 40");
    }

    /// A cover rollout drives a guess particle towards the goal view (base,
    /// then lift, then head), whatever the particle's own guess, looks again
    /// once there, and moves at random without a goal.
    #[test]
    fn the_cover_rollout_drives_a_guess_towards_the_goal_view() {
        let scene = Scene::builtin("hidden_2").unwrap();
        let p =
            ObjectSearch::new(&scene, SearchParams::default(), RolloutPolicy::Cover, true).unwrap();
        let mut s = p.prior;
        s.target = Target::Guess;
        let goal = RobotConf {
            waypoint: (s.conf.waypoint + 1) % p.n_waypoints,
            lift: (s.conf.lift + 1) % p.n_lifts,
            head: (s.conf.head + 1) % p.n_heads,
        };
        p.cover_goal.store(
            p.conf_index(goal) as u32,
            std::sync::atomic::Ordering::Relaxed,
        );
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let mut legal = Vec::new();
        let share = |s: &SearchState, a: Action, rng: &mut Pcg64Mcg, legal: &mut Vec<Action>| {
            legal.clear();
            p.actions(s, 1, legal);
            (0..1000)
                .filter(|_| p.rollout_action(s, 1, legal, rng) == a)
                .count()
        };
        let to_base = share(&s, Action::MoveBase(goal.waypoint), &mut rng, &mut legal);
        assert!(
            (700..900).contains(&to_base),
            "{to_base} of 1000 to the goal's base"
        );
        let mut x = s;
        x.conf = RobotConf {
            head: s.conf.head,
            lift: s.conf.lift,
            ..goal
        };
        let to_lift = share(&x, Action::MoveLift(goal.lift), &mut rng, &mut legal);
        assert!(
            (700..900).contains(&to_lift),
            "{to_lift} of 1000 to the goal's lift"
        );
        x.conf = goal;
        let again = share(&x, Action::MoveHead(goal.head), &mut rng, &mut legal);
        assert!((700..900).contains(&again), "{again} of 1000 look again");
        // The tree's preferred action (the cover prior) is the same move,
        // for a guess particle away from the goal only.
        let preferred = |s: &SearchState| {
            let mut out = Vec::new();
            p.preferred_actions(s, 0, &mut out);
            out
        };
        assert_eq!(preferred(&s), vec![Action::MoveBase(goal.waypoint)]);
        assert_eq!(preferred(&x), vec![], "at the goal");
        let mut detected = with_objects(&p, &[new_object(&scene, &scene.objects[0].name)]);
        detected.target = Target::Object(0);
        assert_eq!(preferred(&detected), vec![], "a detected target");
        p.cover_goal
            .store(NO_GOAL, std::sync::atomic::Ordering::Relaxed);
        assert_eq!(preferred(&s), vec![], "no goal");
        let none = share(&s, Action::MoveBase(goal.waypoint), &mut rng, &mut legal);
        assert!(none < 200, "{none} of 1000 without a goal");
    }

    /// The unblocking rollout removes (or drives to remove) an occluder for
    /// a guess that no view shows past the detected objects, and otherwise
    /// moves at random for the guess rather than seeking it.
    #[test]
    fn the_unblock_rollout_removes_what_hides_a_guess_and_nothing_else() {
        let mut opened = None;
        for name in [
            "hidden_1",
            "hidden_2",
            "hidden_3",
            "hidden_4",
            "graspable_target",
        ] {
            let scene = Scene::builtin(name).unwrap();
            let p = ObjectSearch::new(
                &scene,
                SearchParams::default(),
                RolloutPolicy::SeekUnblock,
                true,
            )
            .unwrap();
            let others: Vec<_> = scene
                .objects
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != scene.target)
                .map(|(_, o)| new_object(&scene, &o.name))
                .collect();
            let mut s = with_objects(&p, &others);
            s.target = Target::Guess;
            s.guess_box = scene.objects[scene.target].obox;
            // The cells some view shows past the objects are seen already:
            // what the guess still needs, no view shows.
            let shown = (0..p.sight.views.len()).fold(0u8, |m, c| {
                m | p.sight.cells(
                    c,
                    &s.guess_box,
                    &s.boxes[..s.n as usize],
                    s.active_mask(),
                    usize::MAX,
                )
            });
            if shown == u8::MAX {
                continue;
            }
            for c in 0..8 {
                if shown & (1 << c) != 0 {
                    s.guess.log_odds[c] = p.params.l_max;
                }
            }
            let mut rng = Pcg64Mcg::seed_from_u64(9);
            let mut legal = Vec::new();
            p.actions(&s, 1, &mut legal);
            let picks: Vec<Action> = (0..400)
                .map(|_| p.rollout_action(&s, 1, &legal, &mut rng))
                .collect();
            let clearing = picks
                .iter()
                .filter(|a| matches!(a, Action::RemoveObject(_) | Action::MoveBase(_)))
                .count();
            if clearing > 250 {
                opened = Some((name, p, s, clearing));
                break;
            }
        }
        let (name, p, mut s, clearing) = opened.expect(
            "on some built-in scene the unblock rollout clears the view of a hidden guess \
             in more than 250 of 400 steps",
        );
        eprintln!("{name}: {clearing} of 400 steps remove or approach an occluder");
        // The same guess with nothing detected in front of it: random moves.
        s.n = 0;
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        let mut legal = Vec::new();
        p.actions(&s, 1, &mut legal);
        let picks: std::collections::HashSet<_> = (0..200)
            .map(|_| p.rollout_action(&s, 1, &legal, &mut rng))
            .collect();
        assert!(
            picks.len() > 5,
            "{name}: random moves in open view, got {picks:?}"
        );
    }

    #[test]
    fn detection_moves_seen_cells_by_delta_and_marks_obstacles() {
        let (_, p) = setup();
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let mut o = ObjState::fresh(0, true);
        let d = p.params.delta();
        let (mut targets, mut n) = (0, 0);
        for _ in 0..400 {
            let mut x = ObjState::fresh(0, true);
            if p.detect(&mut x, 0b0000_0011, false, &mut rng) == Outcome::Target {
                targets += 1;
                assert_eq!(x.log_odds[0], d);
            } else {
                assert_eq!(x.log_odds[0], -d);
            }
            assert_eq!(x.log_odds[2], 0.0, "unseen cells keep their log-odds");
            n += 1;
        }
        let rate = targets as f64 / n as f64;
        assert!(
            (rate - 0.2).abs() < 0.06,
            "a non-target reads as target with 1 - p_d: {rate}"
        );
        assert_eq!(p.detect(&mut o, 0, true, &mut rng), Outcome::Unseen);
        for _ in 0..40 {
            o.obstacle = false;
            o.log_odds = [-3.0; 8];
            p.detect(&mut o, 0xff, false, &mut rng);
            assert!(o.obstacle || o.log_odds[0] > -2.0);
        }
    }

    #[test]
    fn a_view_the_pipeline_missed_an_object_from_shows_it_no_more() {
        let (scene, p, s0) = with_every_object(SearchParams {
            delivered_views: true,
            ..Default::default()
        });
        assert!(s0.n >= 2);
        let (n, active) = (s0.n as usize, s0.active_mask());
        let seen = |c: RobotConf, active: u64| {
            p.seen_cells(
                p.conf_index(c),
                &s0.boxes[0],
                &s0.boxes[..n],
                active,
                0,
                active,
            )
        };
        let conf = (0..p.n_waypoints)
            .flat_map(|w| (0..p.n_lifts).map(move |l| (w, l)))
            .flat_map(|(w, l)| (0..p.n_heads).map(move |h| (w, l, h)))
            .map(|(waypoint, lift, head)| RobotConf {
                waypoint,
                lift,
                head,
            })
            .find(|&c| seen(c, active) != 0)
            .expect("some view shows object 0");
        let look = |s0: &SearchState| {
            let mut s = *s0;
            s.conf = conf;
            let mut rng = Pcg64Mcg::seed_from_u64(3);
            p.step(&mut s, Action::MoveHead(conf.head), &mut rng)
                .obs
                .get(ObsKey::object_slot(0))
        };
        assert_ne!(look(&s0), Outcome::Unseen, "the sight model's view");
        let before = seen(conf, active);
        p.delivered.set_real_active(active);
        p.delivered
            .record(0, p.conf_index(conf), before & 0b0000_1111);
        assert_eq!(
            seen(conf, active),
            before & 0b0000_1111,
            "what was delivered"
        );
        p.delivered.record(0, p.conf_index(conf), 0);
        assert_eq!(
            look(&s0),
            Outcome::Unseen,
            "missed from there: no detection"
        );
        let mut removed = s0;
        removed.objects[1].removed = true;
        assert_eq!(
            seen(conf, removed.active_mask()),
            p.sight.cells(
                p.conf_index(conf),
                &s0.boxes[0],
                &s0.boxes[..n],
                removed.active_mask(),
                0
            ),
            "after a removal the tree only has the sight model"
        );
        let off = ObjectSearch::new(&scene, SearchParams::default(), RolloutPolicy::Random, true)
            .unwrap();
        off.delivered.set_real_active(active);
        off.delivered.record(0, p.conf_index(conf), 0);
        assert_eq!(
            off.seen_cells(
                p.conf_index(conf),
                &s0.boxes[0],
                &s0.boxes[..n],
                active,
                0,
                active
            ),
            before,
            "without delivered_views the records are not read"
        );
    }

    #[test]
    fn a_delivered_view_shows_what_the_sight_model_denies_and_sets_the_counted_cells() {
        let (scene, p, mut s) = with_every_object(SearchParams {
            delivered_views: true,
            deliverable_cells: true,
            ..Default::default()
        });
        let (n, active) = (s.n as usize, s.active_mask());
        let sight = |c: usize| p.sight.cells(c, &s.boxes[0], &s.boxes[..n], active, 0);
        let n_views = p.sight.views.len();
        let blind = (0..n_views)
            .find(|&c| sight(c) == 0)
            .expect("some view misses object 0");
        p.delivered.set_real_active(active);
        p.delivered.record(0, blind, 0b1110_1111);
        assert_eq!(
            p.seen_cells(blind, &s.boxes[0], &s.boxes[..n], active, 0, active),
            0b1110_1111,
            "the pipeline's record, not the sight model's nothing"
        );
        // Every view delivers nothing but that one: cell 4 can never be seen.
        for c in (0..n_views).filter(|&c| c != blind) {
            p.delivered.record(0, c, 0);
        }
        assert_eq!(p.counted_cells(0), u8::MAX, "not set yet");
        p.delivered.set_counted(0, sight);
        assert_eq!(p.counted_cells(0), 0b1110_1111);
        let o = &mut s.objects[0];
        o.log_odds = [3.0; 8];
        o.log_odds[4] = 0.0;
        assert!(!p.declarable(o), "on all 8 cells the unseen one sinks it");
        assert!(p.object_declarable(0, o), "on the cells some view delivers");
        let mut out = Vec::new();
        p.actions(&s, 1, &mut out);
        assert!(
            out.contains(&Action::DeclareObject(0)),
            "the tree offers the declare"
        );
        let mut t = s;
        t.target = Target::Object(0);
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let step = p.step(&mut t, Action::DeclareObject(0), &mut rng);
        assert_eq!((step.reward, step.terminal), (p.params.r_max, true));
        let off = ObjectSearch::new(
            &scene,
            SearchParams {
                delivered_views: true,
                ..Default::default()
            },
            RolloutPolicy::Random,
            true,
        )
        .unwrap();
        off.delivered.set_real_active(active);
        off.delivered.set_counted(0, sight);
        assert_eq!(off.counted_cells(0), u8::MAX, "deliverable_cells off");
    }

    #[test]
    fn views_showing_too_few_cells_do_not_count_with_min_cells_seen() {
        let (scene, p1) = setup();
        let params = SearchParams {
            min_cells_seen: 3,
            ..Default::default()
        };
        let p3 = ObjectSearch::new(&scene, params, RolloutPolicy::Random, true).unwrap();
        let boxes: Vec<OBox> = scene.objects.iter().map(|o| o.obox).collect();
        let (mut few, mut many) = (0, 0);
        for cfg in 0..p1.sight.views.len() {
            for i in 0..boxes.len() {
                let m1 = p1
                    .sight
                    .cells(cfg, &boxes[i], &boxes, world::visibility::ALL, i);
                let m3 = p3
                    .sight
                    .cells(cfg, &boxes[i], &boxes, world::visibility::ALL, i);
                match m1.count_ones() {
                    0 => assert_eq!(m3, 0),
                    1 | 2 => {
                        few += 1;
                        assert_eq!(m3, 0, "config {cfg}, object {i}: {m1:08b}");
                    }
                    _ => {
                        many += 1;
                        assert_eq!(m3, m1);
                    }
                }
            }
        }
        assert!(
            few > 0 && many > 0,
            "{few} views with 1-2 cells, {many} with more"
        );
    }

    /// A configuration where the big box hides part of the cup.
    fn occluding_conf(p: &ObjectSearch, s: &SearchState) -> Option<RobotConf> {
        let n = s.n as usize;
        for w in 0..p.n_waypoints {
            for l in 0..p.n_lifts {
                for h in 0..p.n_heads {
                    let c = RobotConf {
                        waypoint: w,
                        lift: l,
                        head: h,
                    };
                    let cfg = p.conf_index(c);
                    let alone = p.sight.cells(cfg, &s.boxes[1], &s.boxes[..n], 0, 1);
                    let behind = p.sight.cells(cfg, &s.boxes[1], &s.boxes[..n], 0b01, 1);
                    if alone != 0 && alone != behind {
                        return Some(c);
                    }
                }
            }
        }
        None
    }

    #[test]
    fn one_way_replay_leaves_old_observations_and_rewards_unchanged() {
        let (scene, p) = setup();
        let big = new_object(&scene, "big_box");
        let cup = new_object(&scene, "cup_t");
        let full = with_objects(&p, &[big, cup]);
        let conf =
            occluding_conf(&p, &full).expect("hidden_1 has a view where the box hides the cup");
        // The old state knows the cup only (index 0 there); the box is discovered later.
        let mut old = with_objects(&p, &[cup]);
        old.target = Target::Object(0);
        old.conf = RobotConf {
            waypoint: (conf.waypoint + 1) % p.n_waypoints,
            ..conf
        };
        old.guess_box =
            world::OBox::new(nalgebra::Point3::new(4.0, 0.9, 0.5), 0.0, scene.target_size);
        let a = Action::MoveBase(conf.waypoint);
        let seed = 99;
        let mut s1 = old;
        let st = p.step(&mut s1, a, &mut Pcg64Mcg::seed_from_u64(seed));
        // Replay without additions reproduces the step bit for bit.
        let mut s2 = old;
        let (st2, differs2) = p.replay_step(&mut s2, a, &mut Pcg64Mcg::seed_from_u64(seed));
        assert_eq!(st, st2);
        assert_eq!(s1, s2);
        assert!(!differs2);
        // One-way replay with the box added: the cup's slot and the reward stand.
        let mut s3 = old;
        p.add_substates(
            &mut s3,
            &Discovery { objects: vec![big] },
            &mut Pcg64Mcg::seed_from_u64(7),
        );
        assert_eq!((s3.n, s3.n_old), (2, 1));
        let (st3, differs3) = p.replay_step(&mut s3, a, &mut Pcg64Mcg::seed_from_u64(seed));
        assert_eq!(st3.reward, st.reward);
        assert_eq!(
            st3.obs.restricted(1),
            st.obs.restricted(1),
            "old objects observe as before"
        );
        assert_eq!(st3.obs.get(ObsKey::GUESS), st.obs.get(ObsKey::GUESS));
        assert_eq!(s3.objects[0].log_odds, s1.objects[0].log_odds);
        assert!(
            differs3,
            "two-way, the new box would have hidden part of the cup"
        );
        assert_ne!(
            st3.obs.get(ObsKey::object_slot(1)),
            Outcome::Unseen,
            "the new box itself is observed"
        );
        // After settling, an ordinary step lets the box occlude the cup.
        p.settle(&mut s3);
        assert_eq!(s3.n_old, 2);
    }

    #[test]
    fn a_guess_under_a_new_object_hands_over_the_target() {
        let (scene, p) = setup();
        let mut cup = new_object(&scene, "cup_t");
        let mut s = p.prior;
        s.target = Target::Guess;
        s.guess_box = world::OBox::new(cup.obox.center, 0.0, scene.target_size);
        let mut rng = Pcg64Mcg::seed_from_u64(8);
        let mut t = s;
        p.add_object(&mut t, &cup, &mut rng);
        assert_eq!(
            t.target,
            Target::Object(0),
            "the guess predicted this discovery"
        );
        cup.target_weight = 0.0;
        let mut far = s;
        far.guess_box.center.x += 1.0;
        p.add_object(&mut far, &cup, &mut rng);
        assert_eq!(
            far.target,
            Target::Guess,
            "elsewhere, weight 0: keep the guess"
        );
    }
}
