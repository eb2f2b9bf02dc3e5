//! A small growing POMDP to test and measure the reuse machinery ("lamps").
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

/// The problem (stateless).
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

    fn actions(&self, s: &Lamps, out: &mut Vec<LampAction>) {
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
    use crate::belief::{Belief, BeliefTarget};
    use crate::config::{Budget, PlannerConfig};
    use crate::planner::{Planner, snapshot_from};
    use crate::search::ucb_score;
    use crate::tree::{NONE, ROOT};
    use crate::util::{rng_from_seed, tree_step_rng};
    use std::sync::Arc;

    fn reuse_cfg() -> PlannerConfig {
        PlannerConfig {
            exploration: 20.0,
            reuse: true,
            max_depth: 20,
            ..Default::default()
        }
    }

    fn belief(n: usize, seed: u64) -> Vec<Lamps> {
        Belief::from_prior(&LampsProblem, n, &mut rng_from_seed(seed)).particles
    }

    /// The most visited child `(a, o)` of the root of tree 0.
    fn busiest_child(p: &Planner<LampsProblem>) -> (LampAction, u8, u32) {
        let t = &p.trees[0];
        let mut best = (LampAction::Look(0), 0u8, NONE, 0u32);
        for ha in t.tree.actions_of(ROOT) {
            let mut c = t.tree.action_nodes[ha as usize].first_child;
            while c != NONE {
                let n = &t.tree.obs_nodes[c as usize];
                if n.visits > best.3 {
                    best = (
                        t.tree.action_nodes[ha as usize].action,
                        *t.table.obs(n.obs_id),
                        c,
                        n.visits,
                    );
                }
                c = n.next_sibling;
            }
        }
        (best.0, best.1, best.2)
    }

    #[test]
    fn toy_honours_the_replay_contract() {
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
        let before = planner.snapshot(0);
        assert!(
            before.nodes.len() > 40,
            "tree too small to be a test: {}",
            before.nodes.len()
        );
        let stats = planner.replay(None);
        assert_eq!(stats.histories_replayed, 600);
        assert_eq!(stats.histories_truncated, 0);
        assert_eq!(stats.differs_share, 0.0);
        assert_eq!(planner.snapshot(0), before);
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
        assert_eq!(planner.snapshot(0), expected);
        assert_eq!(
            planner.trees[0].tree.obs_nodes[ROOT as usize].visits,
            visits
        );
        // Every kept history went through (a, o); replaying them rebuilds
        // the re-rooted tree exactly.
        assert_eq!(planner.histories() as u32, visits);
        planner.replay(None);
        assert_eq!(planner.snapshot(0), expected);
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
        assert_eq!(planner.max_belief_difference(0), (0, 0.0));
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
        let (max_count, max_share) = planner.max_belief_difference(0);
        assert!(max_count > 0 && max_share > 0.0);
        // The term raises the node's UCB score by C_b * share.
        let an = planner.trees[0]
            .tree
            .action_nodes
            .iter()
            .find(|a| a.n_replay_differs > 0)
            .unwrap();
        let plain = ucb_score(an.value, an.visits, an.n_replay_differs, 3.0, 1.0, 0.0);
        let with = ucb_score(an.value, an.visits, an.n_replay_differs, 3.0, 1.0, 2.0);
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
    fn ucb_score_matches_the_formula() {
        let s = ucb_score(2.0, 4, 1, (16.0f64).ln(), 3.0, 8.0);
        let expected = 2.0 + 3.0 * ((16.0f64).ln() / 4.0).sqrt() + 8.0 * 0.25;
        assert!((s - expected).abs() < 1e-12);
        assert_eq!(ucb_score(2.0, 4, 0, 0.0, 3.0, 8.0), 2.0);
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
        planner.grow(&AddLamps {
            count: 1,
            blockers: None,
        });
        let grown = planner.root_particles();
        let out = planner
            .plan(&grown, Budget::Sims(200), &mut rng_from_seed(14))
            .unwrap();
        assert_eq!(out.replayed, 300);
        let stats = planner.grow(&AddLamps {
            count: 1,
            blockers: None,
        });
        assert_eq!(stats.histories_replayed, 500);
        assert!(planner.root_particles().iter().all(|s| s.n == 4));
    }

    #[test]
    fn the_history_store_is_capped_with_the_tree() {
        // A budget of 1e12 simulations must not grow the stored histories
        // without bound: they stop at a quarter of the tree's memory budget.
        let max_nodes = 64;
        let cap = crate::search::history_cap::<Lamps>(max_nodes);
        assert!(cap > 0 && cap < 300, "cap {cap}");
        let cfg = PlannerConfig {
            max_nodes,
            ..reuse_cfg()
        };
        let mut planner = Planner::new(Arc::new(LampsProblem), cfg).unwrap();
        planner
            .plan(&belief(100, 1), Budget::Sims(300), &mut rng_from_seed(1))
            .unwrap();
        let stats = planner.grow(&AddLamps {
            count: 1,
            blockers: None,
        });
        assert_eq!(stats.histories_replayed, cap as u64);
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
        planner.grow(&AddLamps {
            count: 1,
            blockers: None,
        });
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
        planner.grow(&AddLamps {
            count: 1,
            blockers: None,
        });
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
        let stats = planner.grow(&AddLamps {
            count: 1,
            blockers: None,
        });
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
            let g = p.grow(&AddLamps {
                count: 1,
                blockers: None,
            });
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
                p.snapshot(0),
                p.snapshot(1),
                out.root,
            )
        };
        let a = run();
        assert_eq!(a.0, 400);
        assert_eq!(a, run());
    }

    #[test]
    fn belief_falls_back_to_duplicates_then_prior() {
        let p = LampsProblem;
        let mut rng = rng_from_seed(3);
        let empty = Belief {
            particles: Vec::new(),
        };
        let (b, st) = empty.updated(
            &p,
            &[],
            LampAction::Look(0),
            &0,
            BeliefTarget {
                particles: 10,
                rejection_tries: 100,
            },
            &mut rng,
        );
        assert_eq!((b.len(), st.prior, st.kept), (10, 10, 0));
        let few = belief(3, 4);
        let (b, st) = empty.updated(
            &p,
            &few,
            LampAction::Look(0),
            &0,
            BeliefTarget {
                particles: 10,
                rejection_tries: 0,
            },
            &mut rng,
        );
        assert_eq!((b.len(), st.kept, st.duplicated, st.prior), (10, 3, 7, 0));
        // Rejection impossible (0 tries) and no hook: the prediction.
        let prev = Belief {
            particles: belief(50, 6),
        };
        let (b, st) = prev.updated(
            &p,
            &[],
            LampAction::Look(0),
            &0,
            BeliefTarget {
                particles: 10,
                rejection_tries: 0,
            },
            &mut rng,
        );
        assert_eq!((b.len(), st.predicted, st.prior), (10, 10, 0));
        assert!(b.particles.iter().all(|s| s.n == 2));
        // Rejection from a previous belief fills with consistent particles.
        let prev = Belief {
            particles: belief(200, 5),
        };
        let (b, st) = prev.updated(
            &p,
            &[],
            LampAction::Look(0),
            &0b01,
            BeliefTarget {
                particles: 20,
                rejection_tries: 5000,
            },
            &mut rng,
        );
        assert_eq!((b.len(), st.rejection), (20, 20));
    }
}
