//! End-to-end checks of the `pomdp` planner on the classic domains.

use domains::{RockSample, Tag, Tiger};
use pomdp::{
    Budget, EpisodeConfig, Knowledge, PlannerConfig, RunningStats, run_episode, run_random_episode,
};
use std::sync::Arc;

fn rs_cfg(threads: usize) -> PlannerConfig {
    PlannerConfig {
        exploration: 20.0,
        threads,
        ..Default::default()
    }
}

#[test]
fn same_seed_gives_identical_episodes_on_one_and_two_threads() {
    let rs = Arc::new(RockSample::new_7_8());
    let ep = EpisodeConfig {
        budget: Budget::Sims(300),
        max_steps: 30,
        ..Default::default()
    };
    for threads in [1, 2] {
        let a = run_episode(rs.clone(), &rs_cfg(threads), &ep, 17).unwrap();
        let b = run_episode(rs.clone(), &rs_cfg(threads), &ep, 17).unwrap();
        assert_eq!(a.discounted_return.to_bits(), b.discounted_return.to_bits());
        assert_eq!((a.steps, a.sims, a.belief), (b.steps, b.sims, b.belief));
        assert_eq!(a.sims, 300 * a.steps as u64);
    }
    let tag = Arc::new(Tag::new());
    let cfg = PlannerConfig {
        exploration: 20.0,
        reuse: true,
        ..Default::default()
    };
    let a = run_episode(tag.clone(), &cfg, &ep, 3).unwrap();
    let b = run_episode(tag, &cfg, &ep, 3).unwrap();
    assert_eq!(
        (a.discounted_return.to_bits(), a.steps),
        (b.discounted_return.to_bits(), b.steps)
    );
}

#[test]
fn pomcp_clearly_beats_random_on_rocksample_7_8() {
    let rs = Arc::new(RockSample::new_7_8());
    let ep = EpisodeConfig {
        budget: Budget::Sims(1000),
        max_steps: 60,
        belief_particles: 500,
        ..Default::default()
    };
    let cfg = rs_cfg(1);
    let (mut pomcp, mut random) = (RunningStats::new(), RunningStats::new());
    for seed in 0..20 {
        pomcp.push(
            run_episode(rs.clone(), &cfg, &ep, seed)
                .unwrap()
                .discounted_return,
        );
        random.push(run_random_episode(&*rs, 60, seed).discounted_return);
    }
    // POMCP's published figure is ~20 with knowledge; random is ~ -5.
    assert!(
        pomcp.mean() - random.mean() > 8.0,
        "pomcp {} random {}",
        pomcp.mean(),
        random.mean()
    );
    assert!(pomcp.mean() > 5.0, "pomcp {}", pomcp.mean());
}

#[test]
fn pomcp_listens_before_opening_in_tiger() {
    let tiger = Arc::new(Tiger);
    let ep = EpisodeConfig {
        budget: Budget::Sims(2000),
        max_steps: 20,
        ..Default::default()
    };
    let cfg = PlannerConfig {
        exploration: 100.0,
        max_depth: 20,
        ..Default::default()
    };
    let mut pomcp = RunningStats::new();
    let mut random = RunningStats::new();
    for seed in 0..15 {
        pomcp.push(
            run_episode(tiger.clone(), &cfg, &ep, seed)
                .unwrap()
                .undiscounted_return,
        );
        random.push(run_random_episode(&*tiger, 20, seed).undiscounted_return);
    }
    assert!(pomcp.mean() > -10.0, "pomcp {}", pomcp.mean());
    assert!(
        pomcp.mean() > random.mean() + 100.0,
        "pomcp {} random {}",
        pomcp.mean(),
        random.mean()
    );
}

#[test]
fn preferred_knowledge_runs_and_uses_priors() {
    let rs = Arc::new(RockSample::new_7_8());
    let ep = EpisodeConfig {
        budget: Budget::Sims(500),
        max_steps: 40,
        belief_particles: 300,
        ..Default::default()
    };
    // Prior value 20 (the reward range): see docs/results.md (section 1).
    let cfg = PlannerConfig {
        knowledge: Knowledge::Preferred,
        prior_value: 20.0,
        ..rs_cfg(1)
    };
    let (mut s, mut random) = (RunningStats::new(), RunningStats::new());
    for seed in 0..8 {
        s.push(
            run_episode(rs.clone(), &cfg, &ep, seed)
                .unwrap()
                .discounted_return,
        );
        random.push(run_random_episode(&*rs, 40, seed).discounted_return);
    }
    assert!(
        s.mean() > random.mean() + 8.0,
        "preferred {} random {}",
        s.mean(),
        random.mean()
    );
}

#[test]
fn smart_initialisation_puts_priors_on_preferred_actions_only() {
    use pomdp::{Belief, Planner, Pomdp};
    let tag = Arc::new(Tag::new());
    let cfg = PlannerConfig {
        knowledge: Knowledge::Preferred,
        prior_count: 10,
        prior_value: 3.5,
        ..Default::default()
    };
    let mut planner = Planner::new(tag.clone(), cfg).unwrap();
    let mut rng = pomdp::util::rng_from_seed(4);
    let belief = Belief::from_prior(&*tag, 50, &mut rng);
    // One simulation expands the root from some particle and rolls out.
    planner
        .plan(&belief.particles[..1], Budget::Sims(1), &mut rng)
        .unwrap();
    let mut legal = Vec::new();
    tag.actions(&belief.particles[0], 0, &mut legal);
    let mut preferred = Vec::new();
    tag.preferred_actions(&belief.particles[0], 0, &mut preferred);
    assert!(!preferred.is_empty() && preferred.len() < legal.len());
    let snap = planner.snapshot(0).expect("tree 0");
    let (path, root_visits, actions) = &snap.nodes[0];
    assert!(path.is_empty());
    assert_eq!(*root_visits, 1);
    assert_eq!(actions.len(), legal.len());
    for (a, &(n, q_bits, differs)) in legal.iter().zip(actions) {
        assert_eq!(differs, 0);
        if preferred.contains(a) {
            assert_eq!((n, f64::from_bits(q_bits)), (10, 3.5), "{a:?}");
        } else {
            assert_eq!((n, f64::from_bits(q_bits)), (0, 0.0), "{a:?}");
        }
    }
}
