//! Tiger (Kaelbling, Littman & Cassandra 1998), the textbook smoke test:
//! listening costs 1 and hears the tiger's side correctly with probability
//! 0.85; opening the tiger's door costs 100, the other door pays 10; after
//! any opening the problem resets (tiger placed anew, a uniform random
//! observation). Never terminal: episodes end by a step limit.

use pomdp::{Pomdp, Step};
use rand::{Rng, RngExt};

/// Listening accuracy.
pub const ACCURACY: f64 = 0.85;

/// An action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TigerAction {
    Listen,
    OpenLeft,
    OpenRight,
}

/// An observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TigerObs {
    HearLeft,
    HearRight,
}

/// The state: where the tiger is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TigerState {
    pub tiger_left: bool,
}

/// The problem.
#[derive(Clone, Copy, Debug, Default)]
pub struct Tiger;

impl Pomdp for Tiger {
    type State = TigerState;
    type Action = TigerAction;
    type Obs = TigerObs;

    fn discount(&self) -> f64 {
        0.95
    }

    fn actions(&self, _s: &TigerState, _depth: u32, out: &mut Vec<TigerAction>) {
        out.extend_from_slice(&[
            TigerAction::Listen,
            TigerAction::OpenLeft,
            TigerAction::OpenRight,
        ]);
    }

    fn step<R: Rng + ?Sized>(
        &self,
        s: &mut TigerState,
        a: TigerAction,
        rng: &mut R,
    ) -> Step<TigerObs> {
        let hear = |left| {
            if left {
                TigerObs::HearLeft
            } else {
                TigerObs::HearRight
            }
        };
        match a {
            TigerAction::Listen => {
                let correct = rng.random::<f64>() < ACCURACY;
                Step {
                    obs: hear(s.tiger_left == correct),
                    reward: -1.0,
                    terminal: false,
                }
            }
            TigerAction::OpenLeft | TigerAction::OpenRight => {
                let opened_tiger = (a == TigerAction::OpenLeft) == s.tiger_left;
                s.tiger_left = rng.random_bool(0.5);
                Step {
                    obs: hear(rng.random_bool(0.5)),
                    reward: if opened_tiger { -100.0 } else { 10.0 },
                    terminal: false,
                }
            }
        }
    }

    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> TigerState {
        TigerState {
            tiger_left: rng.random_bool(0.5),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn listen_accuracy_and_rewards() {
        let mut rng = Pcg64Mcg::new(9);
        let n = 50_000;
        let mut right = 0;
        for _ in 0..n {
            let mut s = TigerState { tiger_left: true };
            let st = Tiger.step(&mut s, TigerAction::Listen, &mut rng);
            assert_eq!(st.reward, -1.0);
            assert!(s.tiger_left);
            right += usize::from(st.obs == TigerObs::HearLeft);
        }
        assert!((right as f64 / n as f64 - ACCURACY).abs() < 0.01);
        let mut s = TigerState { tiger_left: true };
        assert_eq!(
            Tiger.step(&mut s, TigerAction::OpenLeft, &mut rng).reward,
            -100.0
        );
        let mut s = TigerState { tiger_left: true };
        let st = Tiger.step(&mut s, TigerAction::OpenRight, &mut rng);
        assert_eq!((st.reward, st.terminal), (10.0, false));
    }
}
