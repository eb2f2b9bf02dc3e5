//! A small growing POMDP to test and measure the reuse machinery ("lamps"):
//! public because `gpomcp bench --problem lamps --reuse-cost` times GPOMCP's
//! replay on it, and as a worked [`GrowingPomdp`] for users.
//!
//! Up to 8 lamps, each on or off (flipping with probability 0.1 per step) and
//! maybe a *blocker*: a blocker hides the reading of every lamp with a lower
//! index. `Look(i)` reads all lamps (each reading wrong with probability
//! 0.2) and costs 1, half refunded when lamp `i` reads on; `Declare(i)` ends
//! the episode, +10 if lamp `i` is on, -10 otherwise. Added lamps get the
//! highest indices, so under the one-way replay they cannot block old lamps:
//! exactly the case where the two-way step would observe differently.

use crate::model::{GrowingPomdp, Pomdp, Step};
use rand::{Rng, RngExt};

/// A lamps state: `n` lamps, bit masks of which are on, which are blockers,
/// which were just added (until `settle`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Lamps {
    /// Number of lamps (at most 8).
    pub n: u8,
    /// Bit `k`: lamp `k` is on.
    pub on: u8,
    /// Bit `k`: lamp `k` blocks the readings of lower-index lamps.
    pub blocker: u8,
    /// Bit `k`: lamp `k` was just added (one-way in `replay_step`).
    pub added: u8,
}

/// Read all lamps (paying 1, half back if lamp `i` reads on), or end the
/// episode betting on lamp `i`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LampAction {
    /// Read all lamps.
    Look(u8),
    /// End the episode betting that lamp `i` is on.
    Declare(u8),
}

/// Lamps to add; `blockers = Some(b)` forces their blocker flag.
#[derive(Debug)]
pub struct AddLamps {
    /// Lamps to add.
    pub count: u8,
    /// Forced blocker flag of the added lamps (`None`: a fair coin each).
    pub blockers: Option<bool>,
}

/// The lamps problem (stateless: everything is in [`Lamps`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct LampsProblem;

impl LampsProblem {
    /// One step; `one_way` treats added lamps as unable to block old ones.
    /// Returns the step and whether blocking by added lamps changed an old
    /// lamp's reading.
    fn step_impl<R: Rng + ?Sized>(
        &self,
        s: &mut Lamps,
        a: LampAction,
        rng: &mut R,
        one_way: bool,
    ) -> (Step<u8>, bool) {
        let mut noisy = 0u8;
        for k in 0..s.n {
            if rng.random_bool(0.1) {
                s.on ^= 1 << k;
            }
            if rng.random_bool(0.2) {
                noisy |= 1 << k;
            }
        }
        let raw = s.on ^ noisy;
        let mut obs = 0u8;
        let mut differs = false;
        for k in 0..s.n {
            let bit = 1u8 << k;
            let higher = !((bit << 1).wrapping_sub(1)) & ((1u16 << s.n) - 1) as u8;
            let blockers_above = s.blocker & higher;
            let k_added = s.added & bit != 0;
            let effective = if one_way && !k_added {
                blockers_above & !s.added
            } else {
                blockers_above
            };
            if raw & bit != 0 && effective == 0 {
                obs |= bit;
                if blockers_above & s.added != 0 && !k_added {
                    differs = true;
                }
            }
        }
        match a {
            LampAction::Look(i) => {
                let refund = if obs & (1 << i) != 0 { 0.5 } else { 0.0 };
                (
                    Step {
                        obs,
                        reward: -1.0 + refund,
                        terminal: false,
                    },
                    differs,
                )
            }
            LampAction::Declare(i) => {
                let r = if s.on & (1 << i) != 0 { 10.0 } else { -10.0 };
                (
                    Step {
                        obs: 0,
                        reward: r,
                        terminal: true,
                    },
                    false,
                )
            }
        }
    }
}

impl Pomdp for LampsProblem {
    type State = Lamps;
    type Action = LampAction;
    type Obs = u8;

    fn discount(&self) -> f64 {
        0.9
    }

    fn actions(&self, s: &Lamps, _depth: u32, out: &mut Vec<LampAction>) {
        for i in 0..s.n {
            out.push(LampAction::Look(i));
            out.push(LampAction::Declare(i));
        }
    }

    fn step<R: Rng + ?Sized>(&self, s: &mut Lamps, a: LampAction, rng: &mut R) -> Step<u8> {
        self.step_impl(s, a, rng, false).0
    }

    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> Lamps {
        let on = rng.random_range(0..4u8);
        let blocker = rng.random_range(0..4u8) & 0b10;
        Lamps {
            n: 2,
            on,
            blocker,
            added: 0,
        }
    }
}

impl GrowingPomdp for LampsProblem {
    type Addition = AddLamps;

    fn add_substates<R: Rng + ?Sized>(&self, s: &mut Lamps, add: &AddLamps, rng: &mut R) {
        for _ in 0..add.count {
            if s.n >= 8 {
                return;
            }
            let bit = 1u8 << s.n;
            if rng.random_bool(0.5) {
                s.on |= bit;
            }
            if add.blockers.unwrap_or_else(|| rng.random_bool(0.5)) {
                s.blocker |= bit;
            }
            s.added |= bit;
            s.n += 1;
        }
    }

    fn replay_step<R: Rng + ?Sized>(
        &self,
        s: &mut Lamps,
        a: LampAction,
        rng: &mut R,
    ) -> (Step<u8>, bool) {
        self.step_impl(s, a, rng, true)
    }

    fn settle(&self, s: &mut Lamps) {
        s.added = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::{rng_from_seed, tree_step_rng};

    #[test]
    fn lamps_honour_the_replay_contract() {
        let p = LampsProblem;
        let mut rng = rng_from_seed(5);
        for seed in 0..300u64 {
            let s0 = p.sample_initial(&mut rng);
            let a = if seed % 5 == 0 {
                LampAction::Declare(1)
            } else {
                LampAction::Look((seed % 2) as u8)
            };
            let mut s_step = s0;
            let st = p.step(&mut s_step, a, &mut tree_step_rng(seed, 0));
            // No addition: replay_step is step, bit for bit.
            let mut s_rep = s0;
            let (rt, differs) = p.replay_step(&mut s_rep, a, &mut tree_step_rng(seed, 0));
            assert_eq!((st.clone(), s_step), (rt, s_rep));
            assert!(!differs);
            // One-way replay with added blockers: old readings and reward unchanged.
            let mut s_add = s0;
            p.add_substates(
                &mut s_add,
                &AddLamps {
                    count: 2,
                    blockers: Some(true),
                },
                &mut rng,
            );
            let (ow, _) = p.replay_step(&mut s_add, a, &mut tree_step_rng(seed, 0));
            assert_eq!(ow.obs & 0b11, st.obs);
            assert_eq!(ow.reward, st.reward);
            assert_eq!(s_add.on & 0b11, s_step.on);
        }
    }
}
