//! The planner's tests, on the lamps problem: re-rooting, tree reuse
//! (replay, growth, the belief-difference term), budgets, the memory budget and
//! determinism across thread counts.

use crate::belief::Belief;
use crate::config::{Budget, PlannerConfig};
use crate::lamps::{AddLamps, LampAction, Lamps, LampsProblem};
use crate::mcts::{ucb_score, visit_tables};
use crate::planner::{Planner, snapshot_from};
use crate::tree::{NONE, ROOT};
use crate::util::rng_from_seed;
use std::sync::Arc;

fn reuse_cfg() -> PlannerConfig {
    PlannerConfig {
        exploration: 20.0,
        reuse: true,
        max_depth: 20,
        ..Default::default()
    }
}

/// One lamp added, its blocker flag a fair coin.
const ONE_LAMP: AddLamps = AddLamps {
    count: 1,
    blockers: None,
};

fn belief(n: usize, seed: u64) -> Vec<Lamps> {
    Belief::from_prior(&LampsProblem, n, &mut rng_from_seed(seed)).particles
}

/// The most visited child `(a, o)` of the root of tree 0.
fn busiest_child(p: &Planner<LampsProblem>) -> (LampAction, u8, u32) {
    let t = &p.trees[0];
    let mut best = (LampAction::Look(0), 0u8, NONE, 0u32);
    for ha in t.tree.actions_of(ROOT) {
        for c in t.tree.children(ha) {
            let n = &t.tree.obs_nodes[c as usize];
            if n.visits > best.3 {
                best = (
                    t.tree.action_nodes[ha as usize].action,
                    *t.table.obs(t.tree.obs_id(c)),
                    c,
                    n.visits,
                );
            }
        }
    }
    (best.0, best.1, best.2)
}

#[test]
fn a_reused_root_lists_the_real_beliefs_actions_and_keeps_their_statistics() {
    let mut planner = Planner::new(Arc::new(LampsProblem), reuse_cfg()).unwrap();
    planner
        .plan(&belief(200, 7), Budget::Sims(400), &mut rng_from_seed(8))
        .unwrap();
    let root = |p: &Planner<LampsProblem>| -> Vec<(LampAction, u32)> {
        let t = &p.trees[0].tree;
        t.actions_of(ROOT)
            .map(|ha| {
                (
                    t.action_nodes[ha as usize].action,
                    t.action_nodes[ha as usize].visits,
                )
            })
            .collect()
    };
    let before = root(&planner);
    assert_eq!(before.len(), 4, "two lamps: look and declare each");
    // The real belief now allows lamp 0 only (as a real removal or a
    // failed declaring rule would in the object search).
    let one: Vec<Lamps> = belief(50, 9)
        .into_iter()
        .map(|s| Lamps {
            n: 1,
            on: s.on & 1,
            blocker: 0,
            added: 0,
        })
        .collect();
    planner
        .plan(&one, Budget::Sims(1), &mut rng_from_seed(10))
        .unwrap();
    let after = root(&planner);
    let actions: Vec<LampAction> = after.iter().map(|x| x.0).collect();
    assert_eq!(actions, [LampAction::Look(0), LampAction::Declare(0)]);
    for (a, n) in &after {
        let old = before.iter().find(|x| x.0 == *a).unwrap().1;
        assert!(
            *n >= old && *n <= old + 1,
            "{a:?}: {old} visits before, {n} after one simulation"
        );
    }
}

#[test]
fn replay_without_addition_reproduces_the_tree() {
    let mut planner = Planner::new(Arc::new(LampsProblem), reuse_cfg()).unwrap();
    let b = belief(200, 1);
    planner
        .plan(&b, Budget::Sims(600), &mut rng_from_seed(2))
        .unwrap();
    let before = planner.snapshot(0).expect("tree 0");
    assert!(
        before.nodes.len() > 40,
        "tree too small to be a test: {}",
        before.nodes.len()
    );
    let stats = planner.replay(None);
    assert_eq!(stats.histories_replayed, 600);
    assert_eq!(stats.histories_truncated, 0);
    assert_eq!(stats.differs_share, 0.0);
    assert_eq!(planner.snapshot(0).expect("tree 0"), before);
    // The histories were rewritten in place: replaying them again still
    // gives the same tree.
    planner.replay(None);
    assert_eq!(planner.snapshot(0).expect("tree 0"), before);
}

#[test]
fn rerooting_keeps_the_subtree_and_its_histories_replay_to_it() {
    let mut planner = Planner::new(Arc::new(LampsProblem), reuse_cfg()).unwrap();
    let b = belief(200, 3);
    planner
        .plan(&b, Budget::Sims(800), &mut rng_from_seed(4))
        .unwrap();
    let (a, o, c) = busiest_child(&planner);
    let expected = snapshot_from(&planner.trees[0].tree, c);
    let visits = planner.trees[0].tree.obs_nodes[c as usize].visits;
    let n_particles = planner.trees[0].tree.obs_nodes[c as usize].particles.len();
    let survivors = planner.advance(a, &o).expect("branch exists").len();
    assert_eq!(survivors, n_particles);
    assert_eq!(planner.snapshot(0).expect("tree 0"), expected);
    assert_eq!(
        planner.trees[0].tree.obs_nodes[ROOT as usize].visits,
        visits
    );
    // Every kept history went through (a, o); replaying them rebuilds
    // the re-rooted tree exactly.
    assert_eq!(planner.histories() as u32, visits);
    planner.replay(None);
    assert_eq!(planner.snapshot(0).expect("tree 0"), expected);
}

#[test]
fn advance_into_a_missing_branch_starts_fresh() {
    let mut planner = Planner::new(Arc::new(LampsProblem), reuse_cfg()).unwrap();
    planner
        .plan(&belief(50, 1), Budget::Sims(50), &mut rng_from_seed(1))
        .unwrap();
    assert!(planner.advance(LampAction::Look(0), &0xF0).is_none());
    assert_eq!(planner.tree_nodes(), 1);
    assert_eq!(planner.histories(), 0);
}

#[test]
fn one_way_growth_keeps_old_root_values_and_adds_actions() {
    let mut planner = Planner::new(Arc::new(LampsProblem), reuse_cfg()).unwrap();
    let b = belief(200, 7);
    let out = planner
        .plan(&b, Budget::Sims(500), &mut rng_from_seed(8))
        .unwrap();
    let stats = planner.grow(&AddLamps {
        count: 1,
        blockers: Some(false),
    });
    assert_eq!(stats.histories_replayed, 500);
    assert_eq!(stats.differs_share, 0.0);
    assert_eq!(planner.max_belief_difference(0).expect("tree 0"), (0, 0.0));
    let t = &planner.trees[0];
    let root: Vec<_> = t
        .tree
        .actions_of(ROOT)
        .map(|ha| t.tree.action_nodes[ha as usize].clone())
        .collect();
    assert_eq!(root.len(), 6, "two new actions for the new lamp");
    for old in &out.root {
        let new = root.iter().find(|n| n.action == old.action).unwrap();
        assert_eq!(u64::from(new.real_visits()), old.visits);
        assert_eq!(new.value.to_bits(), old.value.to_bits(), "{:?}", old.action);
    }
    for new in root
        .iter()
        .filter(|n| matches!(n.action, LampAction::Look(2) | LampAction::Declare(2)))
    {
        assert_eq!(new.visits, 0);
    }
    // Particles of the new root carry the new lamp, settled.
    let ps = planner.root_particles();
    assert_eq!(ps.len(), 500.min(planner.config().node_particles));
    assert!(ps.iter().all(|s| s.n == 3 && s.added == 0));
}

#[test]
fn belief_difference_is_zero_without_and_positive_with_occluders() {
    let mut planner = Planner::new(Arc::new(LampsProblem), reuse_cfg()).unwrap();
    let b = belief(200, 9);
    planner
        .plan(&b, Budget::Sims(500), &mut rng_from_seed(10))
        .unwrap();
    let stats = planner.grow(&AddLamps {
        count: 1,
        blockers: Some(true),
    });
    assert!(stats.differs_share > 0.01, "share {}", stats.differs_share);
    let (max_count, max_share) = planner.max_belief_difference(0).expect("tree 0");
    assert!(max_count > 0 && max_share > 0.0);
    // The term raises the node's UCB score by C_b * share.
    let an = planner.trees[0]
        .tree
        .action_nodes
        .iter()
        .find(|a| a.n_replay_differs > 0)
        .unwrap();
    let plain = ucb_score(
        an.value,
        an.visits,
        an.n_replay_differs,
        3.0f64.sqrt(),
        0.0,
        visit_tables(),
    );
    let with = ucb_score(
        an.value,
        an.visits,
        an.n_replay_differs,
        3.0f64.sqrt(),
        2.0,
        visit_tables(),
    );
    let share = f64::from(an.n_replay_differs) / f64::from(an.visits);
    assert!((with - plain - 2.0 * share).abs() < 1e-12);
    assert!(with > plain);
    // Fresh simulations dilute it: counts stay, visits grow.
    let root_terms = |p: &Planner<LampsProblem>| {
        let t = &p.trees[0].tree;
        t.actions_of(ROOT)
            .map(|ha| &t.action_nodes[ha as usize])
            .map(|a| {
                (
                    a.action,
                    a.n_replay_differs,
                    f64::from(a.n_replay_differs) / f64::from(a.visits.max(1)),
                )
            })
            .collect::<Vec<_>>()
    };
    let before = root_terms(&planner);
    assert!(before.iter().any(|x| x.1 > 0), "{before:?}");
    let grown = planner.root_particles();
    planner
        .plan(&grown, Budget::Sims(2000), &mut rng_from_seed(11))
        .unwrap();
    let after = root_terms(&planner);
    let mut diluted = 0;
    for b in before.iter().filter(|x| x.1 > 0) {
        let a = after.iter().find(|x| x.0 == b.0).unwrap();
        assert_eq!(a.1, b.1);
        assert!(a.2 <= b.2);
        diluted += usize::from(a.2 < b.2);
    }
    assert!(diluted > 0);
}

#[test]
fn growth_can_repeat_and_keeps_fresh_histories() {
    // Replays not counted, so the second plan runs all its 200 fresh
    // simulations and the second grow replays 300 + 200.
    let cfg = PlannerConfig {
        count_replayed: false,
        ..reuse_cfg()
    };
    let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
    let b = belief(100, 12);
    planner
        .plan(&b, Budget::Sims(300), &mut rng_from_seed(13))
        .unwrap();
    planner.grow(&ONE_LAMP);
    let grown = planner.root_particles();
    let out = planner
        .plan(&grown, Budget::Sims(200), &mut rng_from_seed(14))
        .unwrap();
    assert_eq!(out.replayed, 300);
    let stats = planner.grow(&ONE_LAMP);
    assert_eq!(stats.histories_replayed, 500);
    assert!(planner.root_particles().iter().all(|s| s.n == 4));
}

#[test]
fn a_replay_limit_replays_the_newest_histories_and_leaves_the_rest_of_the_budget_fresh() {
    let cfg = PlannerConfig {
        replay_limit: Some(120),
        ..reuse_cfg()
    };
    let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
    planner
        .plan(&belief(100, 12), Budget::Sims(300), &mut rng_from_seed(13))
        .unwrap();
    let seeds = planner.trees[0].hist.seed.clone();
    assert_eq!(seeds.len(), 300);
    let stats = planner.grow(&ONE_LAMP);
    assert_eq!(stats.histories_replayed, 120);
    assert_eq!(planner.trees[0].hist.seed, seeds[180..]);
    assert_eq!(planner.trees[0].tree.obs_nodes[ROOT as usize].visits, 120);
    assert!(planner.root_particles().iter().all(|s| s.n == 3));
    let out = planner
        .plan(
            &planner.root_particles(),
            Budget::Sims(500),
            &mut rng_from_seed(14),
        )
        .unwrap();
    assert_eq!((out.sims, out.replayed), (380, 120));
}

#[test]
fn the_history_store_is_capped_with_the_tree() {
    // A budget of 1e12 simulations must not grow the stored histories
    // without bound: they stop at a quarter of the tree's memory budget.
    let memory_bytes = 16 * 1024;
    let cfg = PlannerConfig {
        memory_bytes,
        ..reuse_cfg()
    };
    let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
    planner
        .plan(&belief(100, 1), Budget::Sims(300), &mut rng_from_seed(1))
        .unwrap();
    let stored = planner.histories();
    assert!(stored > 20 && stored < 300, "{stored} histories stored");
    // The last one stored may pass the quarter by its own size.
    let one = core::mem::size_of::<Lamps>() + 28 + 20 * (core::mem::size_of::<LampAction>() + 4);
    let bytes = planner.trees[0].hist.bytes();
    assert!(
        bytes <= memory_bytes / 4 + one,
        "{bytes} bytes of histories"
    );
    let stats = planner.grow(&ONE_LAMP);
    assert_eq!(stats.histories_replayed, stored as u64);
}

#[test]
fn count_replayed_shrinks_the_sims_budget() {
    let cfg = PlannerConfig {
        count_replayed: true,
        ..reuse_cfg()
    };
    let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
    planner
        .plan(&belief(100, 1), Budget::Sims(400), &mut rng_from_seed(1))
        .unwrap();
    planner.grow(&ONE_LAMP);
    let grown = planner.root_particles();
    let out = planner
        .plan(&grown, Budget::Sims(500), &mut rng_from_seed(2))
        .unwrap();
    assert_eq!((out.sims, out.replayed), (100, 400));
    assert!(
        PlannerConfig::default().count_replayed,
        "fair budgets by default"
    );
    // Switched off, replayed simulations are extra.
    let cfg = PlannerConfig {
        count_replayed: false,
        ..reuse_cfg()
    };
    let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
    planner
        .plan(&belief(100, 1), Budget::Sims(400), &mut rng_from_seed(1))
        .unwrap();
    planner.grow(&ONE_LAMP);
    let out = planner
        .plan(
            &planner.root_particles(),
            Budget::Sims(500),
            &mut rng_from_seed(2),
        )
        .unwrap();
    assert_eq!(out.sims, 500);
}

#[test]
fn grow_without_reuse_discards_the_tree() {
    let cfg = PlannerConfig {
        reuse: false,
        ..reuse_cfg()
    };
    let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
    planner
        .plan(&belief(100, 1), Budget::Sims(200), &mut rng_from_seed(1))
        .unwrap();
    assert!(planner.tree_nodes() > 10);
    assert_eq!(planner.histories(), 0);
    let stats = planner.grow(&ONE_LAMP);
    assert_eq!(stats.histories_replayed, 0);
    assert_eq!(planner.tree_nodes(), 1);
}

#[test]
fn same_seed_same_plan_on_one_and_two_threads() {
    for threads in [1, 2] {
        let cfg = PlannerConfig {
            threads,
            ..reuse_cfg()
        };
        let run = |seed| {
            let mut p = Planner::new(Arc::new(LampsProblem), cfg.clone()).unwrap();
            let out = p
                .plan(&belief(100, 5), Budget::Sims(400), &mut rng_from_seed(seed))
                .unwrap();
            (
                out.action,
                out.sims,
                out.root
                    .iter()
                    .map(|x| (x.visits, x.value.to_bits()))
                    .collect::<Vec<_>>(),
            )
        };
        assert_eq!(run(6), run(6));
        assert_ne!(run(6).2, run(7).2);
        assert_eq!(run(6).1, 400);
    }
}

#[test]
fn grow_is_deterministic_on_two_threads() {
    let cfg = PlannerConfig {
        threads: 2,
        ..reuse_cfg()
    };
    let run = || {
        let mut p = Planner::new(Arc::new(LampsProblem), cfg.clone()).unwrap();
        p.plan(&belief(100, 5), Budget::Sims(400), &mut rng_from_seed(3))
            .unwrap();
        let g = p.grow(&ONE_LAMP);
        let out = p
            .plan(
                &p.root_particles(),
                Budget::Sims(200),
                &mut rng_from_seed(4),
            )
            .unwrap();
        (
            g.histories_replayed,
            g.differs_share.to_bits(),
            p.snapshot(0).expect("tree 0"),
            p.snapshot(1).expect("tree 1"),
            out.root,
        )
    };
    let a = run();
    assert_eq!(a.0, 400);
    assert_eq!(a, run());
}

/// `memory_bytes` bounds what a planner grows under a budget far above it
/// (nodes, particles, histories and observations together), and the planner
/// goes on simulating (rollouts from the frontier).
#[test]
fn a_capped_planner_simulates_its_whole_budget_within_the_cap() {
    let belief = Belief::from_prior(&LampsProblem, 200, &mut rng_from_seed(1)).particles;
    let plan = |memory_bytes: usize, reuse: bool| {
        let cfg = PlannerConfig {
            exploration: 20.0,
            max_depth: 20,
            reuse,
            memory_bytes,
            ..Default::default()
        };
        let mut p = Planner::new(Arc::new(LampsProblem), cfg).expect("valid");
        let out = p
            .plan(&belief, Budget::Sims(20_000), &mut rng_from_seed(2))
            .expect("plans");
        (p, out)
    };
    let (free, _) = plan(crate::config::DEFAULT_TREE_BYTES, false);
    let free_bytes = free.memory_bytes();
    assert!(free_bytes > 100_000, "uncapped: {free_bytes} bytes");
    let budget = 20_000;
    // Beyond the budget: the frontier leaf and one refresh of the root's
    // actions, which always happen.
    let slack = 64 + 16 * 48;
    for reuse in [false, true] {
        let (mut p, out) = plan(budget, reuse);
        assert_eq!(out.sims, 20_000);
        assert!(
            p.memory_bytes() <= budget + slack,
            "{} bytes",
            p.memory_bytes()
        );
        assert!(p.memory_bytes() > budget / 2, "{} bytes", p.memory_bytes());
        let root_visits: u64 = out.root.iter().map(|a| a.visits).sum();
        // Every simulation but the first (which expands the root and
        // rolls out) backs up through a root action.
        assert_eq!(root_visits, 19_999);
        if reuse {
            assert!(p.histories() > 0);
            // Replaying the stored histories into a new tree respects the
            // budget too, particles the replays put back included.
            p.grow(&ONE_LAMP);
            assert!(
                p.memory_bytes() <= budget + slack,
                "{} bytes",
                p.memory_bytes()
            );
            let t = &p.trees[0].tree;
            let held: usize = t.obs_nodes.iter().map(|n| n.particles.len()).sum();
            assert!(held > 0);
        }
    }
}

/// Re-rooting on a partial observation: the particles of every matching
/// child come back, and the tree keeps the busiest matching child's subtree.
#[test]
fn advance_where_keeps_the_busiest_match_and_every_matching_particle() {
    let mut planner = Planner::new(Arc::new(LampsProblem), reuse_cfg()).unwrap();
    planner
        .plan(&belief(200, 3), Budget::Sims(800), &mut rng_from_seed(4))
        .unwrap();
    let (a, o, _) = busiest_child(&planner);
    // "Lamp 0 read as in o": lamp 1's reading is what the real world hides.
    let matches = |x: &u8| x & 1 == o & 1;
    let t = &planner.trees[0];
    let ha = t.tree.find_action(ROOT, a).unwrap();
    let (mut expected_particles, mut best) = (0, (0u32, NONE));
    for c in t.tree.children(ha) {
        let n = &t.tree.obs_nodes[c as usize];
        if matches(t.table.obs(t.tree.obs_id(c))) {
            expected_particles += n.particles.len();
            if n.visits > best.0 {
                best = (n.visits, c);
            }
        }
    }
    let expected = snapshot_from(&t.tree, best.1);
    let particles = planner.advance_where(a, matches).expect("a match exists");
    assert_eq!(particles.len(), expected_particles);
    assert!(
        particles.len() > planner.root_particles().len(),
        "two matches or more"
    );
    assert_eq!(planner.snapshot(0).expect("tree 0"), expected);
    // Nothing matches: the trees start fresh.
    assert!(planner.advance_where(a, |_| false).is_none());
    assert_eq!(planner.tree_nodes(), 1);
}

/// Lazy expansion (the default) searches exactly as expansion at the first
/// visit on a problem without preferred-action priors, with fewer nodes: a
/// leaf visited once has no action nodes.
#[test]
fn lazy_expansion_plans_the_same_tree_with_fewer_nodes() {
    let plan = |lazy: bool| {
        let cfg = PlannerConfig {
            lazy_expansion: lazy,
            ..reuse_cfg()
        };
        let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
        let out = planner
            .plan(&belief(200, 3), Budget::Sims(3000), &mut rng_from_seed(4))
            .unwrap();
        let root: Vec<(LampAction, u64, f64)> = out
            .root
            .iter()
            .map(|r| (r.action, r.visits, r.value))
            .collect();
        let leaves_without_actions = planner.trees[0]
            .tree
            .obs_nodes
            .iter()
            .filter(|n| n.visits == 1 && !n.is_expanded())
            .count();
        (out.action, root, out.tree_nodes, leaves_without_actions)
    };
    let (a_eager, root_eager, nodes_eager, bare_eager) = plan(false);
    let (a_lazy, root_lazy, nodes_lazy, bare_lazy) = plan(true);
    assert_eq!(a_eager, a_lazy);
    assert_eq!(root_eager, root_lazy, "same visits and values bit for bit");
    assert_eq!(bare_eager, 0, "eager expansion expands every visited node");
    assert!(bare_lazy > 100, "{bare_lazy} leaves visited once");
    assert!(
        nodes_lazy * 3 < nodes_eager * 2,
        "{nodes_lazy} nodes lazily against {nodes_eager}"
    );
}

/// With `particle_depth = 1` only the root's children keep particles: the
/// belief update after one real step has its survivors, a node two levels
/// down has none.
#[test]
fn particle_depth_keeps_particles_only_near_the_root() {
    let cfg = PlannerConfig {
        particle_depth: 1,
        ..reuse_cfg()
    };
    let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
    planner
        .plan(&belief(200, 5), Budget::Sims(3000), &mut rng_from_seed(6))
        .unwrap();
    let t = &planner.trees[0].tree;
    let depth_one: usize = t
        .actions_of(ROOT)
        .flat_map(|ha| t.children(ha))
        .map(|c| t.obs_nodes[c as usize].particles.len())
        .sum();
    let all: usize = t.obs_nodes.iter().map(|n| n.particles.len()).sum();
    let root = t.obs_nodes[ROOT as usize].particles.len();
    assert!(depth_one > 1000, "{depth_one} particles at depth 1");
    assert_eq!(all, depth_one + root, "no particle below depth 1");
    let (a, o, _) = busiest_child(&planner);
    assert!(
        !planner.advance(a, &o).unwrap().is_empty(),
        "the next root has survivors"
    );
}
