//! The generative-model interface: all a solver may know about a problem.
//!
//! In the spirit of POMDPs.jl's generative interface, a problem is a black-box
//! simulator `step(s, a, rng) -> (s', o, r, terminal)` plus its legal actions,
//! discount and initial belief. Every random draw comes from the rng that the
//! caller passes in, so a seed fixes a whole run.
//!
//! [`GrowingPomdp`] adds what GPOMCP (Chen & Kurniawati 2023, appendix
//! Algorithms 2, 3 and 5) needs: sub-states discovered during the run can be
//! added to existing states, and stored simulations can be replayed with them.

use core::fmt::Debug;
use core::hash::Hash;
use rand::Rng;

/// Observations whose [`Pomdp::obs_index`] falls below this are interned
/// through a direct table (4 bytes an entry, grown to the largest index seen).
pub const DENSE_OBS: usize = 1024;

/// The outcome of one generative step: what the tree branches on and
/// backs up.
#[derive(Clone, Debug, PartialEq)]
pub struct Step<O> {
    /// The observation received after the step (the tree branches on it).
    pub obs: O,
    /// The immediate reward `R(s, a, s')`.
    pub reward: f64,
    /// Whether `s'` is terminal (the episode ends).
    pub terminal: bool,
}

/// A POMDP given as a generative model.
///
/// Implementors must keep `step` allocation-free in steady state: it is the
/// innermost call of every simulation.
pub trait Pomdp: Sync {
    /// One particle: a full (hidden and known) state.
    type State: Clone + Send + Sync + Debug;
    /// An action. Small and `Copy`: it is stored in every action node.
    type Action: Copy + Eq + Hash + Debug + Send + Sync;
    /// What the tree branches on. Keep it small (a packed key, not a frame).
    type Obs: Clone + Eq + Hash + Debug + Send + Sync;

    /// The discount factor gamma in (0, 1].
    fn discount(&self) -> f64;

    /// Appends the legal actions of `s` to `out` (the caller clears it).
    /// The order must be deterministic, and the list may depend only on
    /// what every particle of one belief shares (the solver lists a real
    /// root's actions from any one of its particles).
    ///
    /// `depth` is how many generative steps `s` has been through since it
    /// was drawn from a real belief: 0 for a particle of the belief a plan
    /// starts from (the real root), `d` for a state `d` steps down a
    /// simulation (a replayed simulation counts from the root it was first
    /// run at). Problems whose actions differ between the real root and the
    /// simulated future read it here instead of carrying a counter in every
    /// state; the object search offers its guessed-object declare only for
    /// `depth > 0`, since the real robot cannot declare a guess.
    fn actions(&self, s: &Self::State, depth: u32, out: &mut Vec<Self::Action>);

    /// The generative step: advances `s` in place to `s'`.
    fn step<R: Rng + ?Sized>(
        &self,
        s: &mut Self::State,
        a: Self::Action,
        rng: &mut R,
    ) -> Step<Self::Obs>;

    /// Draws a state from the initial belief `b0`.
    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> Self::State;

    /// The actions a rollout or tree expansion should prefer in `s`
    /// (POMCP's "preferred actions" knowledge level). Appends to `out`; the
    /// default prefers nothing, meaning all legal actions are used. `depth`
    /// as in [`Pomdp::actions`].
    fn preferred_actions(&self, _s: &Self::State, _depth: u32, _out: &mut Vec<Self::Action>) {}

    /// The rollout policy (Algorithm 6 uses uniform random). `legal` holds the
    /// legal actions of `s` at `depth` (as in [`Pomdp::actions`]), never
    /// empty.
    fn rollout_action<R: Rng + ?Sized>(
        &self,
        _s: &Self::State,
        _depth: u32,
        legal: &[Self::Action],
        rng: &mut R,
    ) -> Self::Action {
        legal[crate::util::uniform_index(rng, legal.len())]
    }

    /// The reward of `a` in `s` when `a` ends the episode with a reward
    /// fixed by `s` alone (no draw): a final guess, a declare. `None`
    /// otherwise (the default), including where `a` would not end the
    /// episode in `s`.
    ///
    /// The solver then values `a` at a belief node by the mean of this
    /// reward over the node's particles (the real belief at the root)
    /// instead of by the returns of the few simulations that happened to
    /// pick it: a terminal action's value is an expectation over the belief
    /// that the node already holds. Where its outcomes are far apart (the
    /// object search pays +R_max or R_wrong = -R_max), one unlucky sample
    /// would otherwise sink the action under any UCB constant on the scale
    /// of the other actions' returns, and a reused tree would keep it sunk.
    fn terminal_reward(&self, _s: &Self::State, _a: Self::Action) -> Option<f64> {
        None
    }

    /// A dense index of `o` below [`DENSE_OBS`], distinct for distinct
    /// observations, where the observation space is that small (Tag's cells;
    /// RockSample's three readings hash as cheaply, measured); `None` (the
    /// default) otherwise. The tree then finds an observation's id by a
    /// direct table instead of a hash lookup on every tree step. Ids are
    /// handed out in order of first sight either way, so the trees and every
    /// decision are the same.
    fn obs_index(&self, _o: &Self::Obs) -> Option<usize> {
        None
    }

    /// Particle reinvigoration hook: proposes a state consistent with having
    /// taken `a` and observed `o`, given the particles that survived (maybe
    /// none). `None` means the problem offers no such proposal; the belief then
    /// falls back to the prior.
    fn reinvigorate<R: Rng + ?Sized>(
        &self,
        _survivors: &[Self::State],
        _a: Self::Action,
        _o: &Self::Obs,
        _rng: &mut R,
    ) -> Option<Self::State> {
        None
    }
}

/// A POMDP whose state space grows during the run (GPOMCP).
///
/// Newly discovered sub-states (e.g. detected objects) are appended to every
/// state. Until [`GrowingPomdp::settle`] is called, a state remembers which of
/// its sub-states were just added, and [`GrowingPomdp::replay_step`] treats
/// them one-way: old sub-states affect added ones, added ones do not affect old
/// ones (the appendix's belief `b(s' -> s_add)`).
///
/// **Replay contract.** The solver replays a stored tree step by calling
/// `replay_step` with an rng seeded exactly as the original `step` was. The
/// implementation must draw, for the old sub-states, exactly the same numbers in
/// the same order as `step` did, and only then draw for the added ones. Then a
/// replay with no added sub-states reproduces the stored step bit for bit, and a
/// one-way replay leaves the old part of the observation and the reward
/// unchanged.
pub trait GrowingPomdp: Pomdp {
    /// The description of what was discovered (shared by all particles).
    type Addition: Send + Sync + Debug;

    /// Appends the sub-states of `add` to `s`, drawing their hidden parts
    /// (e.g. move-ability) from `rng`, and marks them as just added.
    fn add_substates<R: Rng + ?Sized>(
        &self,
        s: &mut Self::State,
        add: &Self::Addition,
        rng: &mut R,
    );

    /// Replays one step of `s` with the just-added sub-states treated one-way.
    /// Returns the step (its observation includes the added sub-states) and
    /// whether the two-way step (added sub-states also acting on old ones, e.g.
    /// occluding them) would have observed differently: the input of the
    /// belief-difference term of Algorithm 4's UCB.
    fn replay_step<R: Rng + ?Sized>(
        &self,
        s: &mut Self::State,
        a: Self::Action,
        rng: &mut R,
    ) -> (Step<Self::Obs>, bool);

    /// Clears the "just added" marks: from now on all sub-states are ordinary.
    fn settle(&self, s: &mut Self::State);
}
