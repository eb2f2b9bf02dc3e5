//! A terminal action is valued by its reward averaged over the belief, not
//! by the few samples that picked it (`Pomdp::terminal_reward`).

use pomdp::{Budget, Planner, PlannerConfig, Pomdp, Step};
use rand::{Rng, RngExt};
use std::sync::Arc;

/// Two doors, the prize behind one. `Open(d)` ends the episode with +R or
/// -R; `Wait` costs 1 and tells nothing. With R far above the UCB
/// constant, one wrong first sample of the right door used to sink it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum DoorAction {
    Open(bool),
    Wait,
}

const R: f64 = 100_000.0;

struct Doors {
    exact: bool,
}

impl Pomdp for Doors {
    type State = bool;
    type Action = DoorAction;
    type Obs = ();

    fn discount(&self) -> f64 {
        0.95
    }

    fn actions(&self, _: &bool, _: u32, out: &mut Vec<DoorAction>) {
        out.extend([
            DoorAction::Open(false),
            DoorAction::Open(true),
            DoorAction::Wait,
        ]);
    }

    fn step<G: Rng + ?Sized>(&self, s: &mut bool, a: DoorAction, _: &mut G) -> Step<()> {
        match a {
            DoorAction::Open(d) => Step {
                obs: (),
                reward: if d == *s { R } else { -R },
                terminal: true,
            },
            DoorAction::Wait => Step {
                obs: (),
                reward: -1.0,
                terminal: false,
            },
        }
    }

    fn sample_initial<G: Rng + ?Sized>(&self, rng: &mut G) -> bool {
        rng.random::<f64>() < 0.7
    }

    fn terminal_reward(&self, s: &bool, a: DoorAction) -> Option<f64> {
        match a {
            DoorAction::Open(d) if self.exact => Some(if d == *s { R } else { -R }),
            _ => None,
        }
    }
}

/// 1000 particles, 700 with the prize behind door `true`: opening it is
/// worth 0.7 R - 0.3 R = 0.4 R.
fn belief() -> Vec<bool> {
    (0..1000).map(|i| i % 10 < 7).collect()
}

fn plan(exact: bool, seed: u64) -> (DoorAction, f64) {
    let cfg = PlannerConfig {
        exploration: 10.0,
        max_depth: 5,
        ..Default::default()
    };
    let mut planner = Planner::new(Arc::new(Doors { exact }), cfg).unwrap();
    let out = planner
        .plan(
            &belief(),
            Budget::Sims(300),
            &mut pomdp::util::rng_from_seed(seed),
        )
        .unwrap();
    let open = out
        .root
        .iter()
        .find(|x| x.action == DoorAction::Open(true))
        .unwrap();
    (out.action, open.value)
}

#[test]
fn the_right_door_is_valued_by_the_belief_and_opened() {
    for seed in 0..20 {
        let (a, v) = plan(true, seed);
        assert_eq!(a, DoorAction::Open(true), "seed {seed}");
        assert!((v - 0.4 * R).abs() < 1e-6, "seed {seed}: {v}");
    }
}

#[test]
fn sampled_values_sink_the_right_door_on_some_seeds() {
    // The same plans valuing doors by their samples: a first wrong sample
    // (three in ten) leaves the right door at -R for good.
    let sunk = (0..20)
        .filter(|&seed| plan(false, seed).0 != DoorAction::Open(true))
        .count();
    assert!(sunk > 0, "no seed sank the right door");
}
