//! The planner: POMCP / GPOMCP over one or several root-parallel trees.
//!
//! Ownership: the planner owns its problem through an `Arc<P>` so that the
//! caller can keep it across an episode loop without lifetimes, and so the
//! problem can be shared with rayon workers.
//!
//! Parallelism: root parallelisation (Chaslot et al. 2008). With
//! `threads = T > 1`, `T` independent trees are searched on rayon workers,
//! each with a seed drawn from the caller's rng, and their root statistics
//! are merged (visits summed, values visit-weighted). Chosen over tree
//! parallelisation because it needs no locks, so the result for a given seed
//! and thread count is bit-identical from run to run, and each tree can be
//! re-rooted and regrown on its own. `threads = 1` calls the search directly.

use crate::config::{Budget, ConfigError, PlannerConfig};
use crate::mcts::SearchTree;
use crate::model::{GrowingPomdp, Pomdp};
use crate::tree::{ROOT, Tree};
use crate::util::rng_from_seed;
use rand::Rng;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Root statistics of one action, merged over trees: how sure the greedy
/// choice was, and what a caller may want to log or act on instead.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionValue<A> {
    /// The action.
    pub action: A,
    /// `N(b, a)` from simulations (smart-initialisation priors excluded).
    pub visits: u64,
    /// `Q(b, a)`, visit-weighted over trees.
    pub value: f64,
}

/// What one `plan` call decided and spent (the spending is what a caller
/// logs and compares planners by).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanOutcome<A> {
    /// `argmax_a Q(b, a)` over the root's visited actions.
    pub action: A,
    /// Fresh simulations run by this call.
    pub sims: u64,
    /// Histories replayed by the `grow` since the previous `plan` (they are
    /// in the tree too; see `PlannerConfig::count_replayed`).
    pub replayed: u64,
    /// Wall time of this call.
    pub elapsed: Duration,
    /// Observation plus action nodes over all trees.
    pub tree_nodes: usize,
    /// Bytes the trees take after this call ([`Planner::memory_bytes`]).
    pub tree_bytes: usize,
    /// Root statistics per action.
    pub root: Vec<ActionValue<A>>,
}

/// What one `grow` did: the price of tree reuse (replays, time) and how
/// much the added sub-states changed what was observed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GrowStats {
    /// Stored histories replayed into the new tree(s).
    pub histories_replayed: u64,
    /// Histories cut short because a node lacked their action.
    pub histories_truncated: u64,
    /// Nodes of the rebuilt tree(s).
    pub nodes: usize,
    /// Time spent rebuilding.
    pub elapsed: Duration,
    /// Share of replayed steps whose two-way step would have observed
    /// differently (0 when nothing was replayed).
    pub differs_share: f64,
}

/// Why `plan` could not decide: the caller handed it a belief it cannot
/// search from (the planner itself has no failure mode).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// The belief holds no particle: there is no state to simulate from.
    #[error("cannot plan from an empty belief")]
    EmptyBelief,
    /// The root state has no legal action, so there is nothing to choose.
    #[error("the root belief has no legal action")]
    NoActions,
}

/// A canonical, comparable picture of a tree: one entry per observation
/// node, keyed by its path of `(action position, observation id)` from the
/// root, with `N(h)` and, per action node, `(N(h,a), Q(h,a) bits,
/// n_replay_differs)`. Two trees with equal snapshots have the same nodes,
/// counts and values, whatever their arena order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TreeSnapshot {
    /// Sorted by path.
    pub nodes: Vec<SnapshotNode>,
}

/// One observation node of a [`TreeSnapshot`]: `(path, N(h), [(N(h,a),
/// Q(h,a) bits, n_replay_differs)])`. A tuple, so that snapshots compare
/// and sort without the tree's private node types.
pub type SnapshotNode = (Vec<(u32, u32)>, u32, Vec<(u32, u64, u32)>);

/// POMCP with GPOMCP tree reuse, over `P`: the one object a user drives
/// (plan, advance after the real step, grow when sub-states appear); the
/// trees inside it stay private so their invariants cannot be broken.
pub struct Planner<P: Pomdp> {
    problem: Arc<P>,
    cfg: PlannerConfig,
    pub(crate) trees: Vec<SearchTree<P>>,
    child_particles: Vec<P::State>,
    pending_replayed: u64,
    pending_grow_time: Duration,
}

impl<P: Pomdp> Planner<P> {
    /// A planner with empty trees; refuses an invalid config.
    pub fn new(problem: Arc<P>, cfg: PlannerConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let trees = (0..cfg.threads).map(|_| SearchTree::new()).collect();
        Ok(Self {
            problem,
            cfg,
            trees,
            child_particles: Vec::new(),
            pending_replayed: 0,
            pending_grow_time: Duration::ZERO,
        })
    }

    /// The validated configuration it was built with.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// The problem, shared so a caller can step the real state with it.
    pub fn problem(&self) -> &Arc<P> {
        &self.problem
    }

    /// Forgets trees and histories (a new episode).
    pub fn reset(&mut self) {
        for t in &mut self.trees {
            t.clear();
        }
        self.pending_replayed = 0;
        self.pending_grow_time = Duration::ZERO;
    }

    /// Algorithm 2's search loop: fresh simulations from particles of
    /// `belief` for `budget` (split evenly over the trees), then the greedy
    /// root action. Seeds come from `rng` only.
    pub fn plan<R: Rng + ?Sized>(
        &mut self,
        belief: &[P::State],
        budget: Budget,
        rng: &mut R,
    ) -> Result<PlanOutcome<P::Action>, PlanError> {
        if belief.is_empty() {
            return Err(PlanError::EmptyBelief);
        }
        let started = Instant::now();
        let budget = self.effective_budget(budget);
        let replayed = core::mem::take(&mut self.pending_replayed);
        let seeds: Vec<u64> = (0..self.trees.len()).map(|_| rng.next_u64()).collect();
        let sims = self.search_all(belief, budget, &seeds);
        let root = self.merged_root();
        let action = greedy(&root).ok_or(PlanError::NoActions)?;
        let tree_nodes = self.trees.iter().map(|t| t.tree.len()).sum();
        Ok(PlanOutcome {
            action,
            sims,
            replayed,
            elapsed: started.elapsed(),
            tree_nodes,
            tree_bytes: self.memory_bytes(),
            root,
        })
    }

    /// The budget left after counting the last grow's replays, if so
    /// configured; at least one simulation always runs so the root has
    /// actions.
    fn effective_budget(&mut self, budget: Budget) -> Budget {
        let grow_time = core::mem::take(&mut self.pending_grow_time);
        if !self.cfg.count_replayed {
            return budget;
        }
        match budget {
            Budget::Sims(n) => Budget::Sims(
                n.saturating_sub(self.pending_replayed)
                    .max(self.trees.len() as u64),
            ),
            Budget::Time(t) => Budget::Time(t.saturating_sub(grow_time)),
        }
    }

    fn search_all(&mut self, belief: &[P::State], budget: Budget, seeds: &[u64]) -> u64 {
        let p = &*self.problem;
        let cfg = &self.cfg;
        let n_trees = self.trees.len() as u64;
        let share = |k: usize| match budget {
            Budget::Sims(n) => Budget::Sims(n / n_trees + u64::from((k as u64) < n % n_trees)),
            t => t,
        };
        if self.trees.len() == 1 {
            let mut rng = rng_from_seed(seeds[0]);
            return self.trees[0].search(p, cfg, belief, share(0), &mut rng);
        }
        self.trees
            .par_iter_mut()
            .enumerate()
            .map(|(k, t)| t.search(p, cfg, belief, share(k), &mut rng_from_seed(seeds[k])))
            .sum()
    }

    /// Root statistics merged over the trees, in the first tree's order.
    fn merged_root(&self) -> Vec<ActionValue<P::Action>> {
        let mut out: Vec<ActionValue<P::Action>> = Vec::new();
        let mut weighted: Vec<f64> = Vec::new();
        let mut buf = Vec::new();
        for t in &self.trees {
            buf.clear();
            t.root_stats(&mut buf);
            for &(a, n, q) in &buf {
                let k = match out.iter().position(|x| x.action == a) {
                    Some(k) => k,
                    None => {
                        out.push(ActionValue {
                            action: a,
                            visits: 0,
                            value: q,
                        });
                        weighted.push(0.0);
                        out.len() - 1
                    }
                };
                out[k].visits += u64::from(n);
                weighted[k] += f64::from(n) * q;
            }
        }
        for (x, w) in out.iter_mut().zip(weighted) {
            if x.visits > 0 {
                x.value = w / x.visits as f64;
            }
        }
        out
    }

    /// Re-roots every tree after the real action `a` and observation `o`
    /// (counts, values and particles of the subtree are kept; with reuse on,
    /// so are the histories through `(a, o)`). Returns the new root's
    /// particles `B(hao)` over all trees, or `None` when no tree holds that
    /// branch (the trees then start fresh).
    pub fn advance(&mut self, a: P::Action, o: &P::Obs) -> Option<&[P::State]> {
        let p = &*self.problem;
        let mut any = false;
        for t in &mut self.trees {
            any |= t.reroot(p, a, o);
        }
        self.child_particles.clear();
        for t in &self.trees {
            self.child_particles
                .extend(t.tree.particles_of(ROOT).cloned());
        }
        if any {
            Some(&self.child_particles)
        } else {
            None
        }
    }

    /// Re-rooting on a partially known observation. Some problems branch on
    /// observation parts that the real world never reports (the object
    /// search's guessed target object: simulated observations say whether
    /// the guess was seen, real ones cannot). After the real action `a` such
    /// a problem re-roots every tree on the most visited child `(a, o)` with
    /// `matches(o)` (`o` agrees with the real observation where that says
    /// something), and returns the particles of *all*
    /// matching children over all trees (they all agree with the real
    /// observation). `None` when no tree holds a matching child (the trees
    /// then start fresh).
    pub fn advance_where(
        &mut self,
        a: P::Action,
        matches: impl Fn(&P::Obs) -> bool,
    ) -> Option<Vec<P::State>> {
        let mut particles = Vec::new();
        let best_per_tree: Vec<Option<P::Obs>> = self
            .trees
            .iter()
            .map(|t| t.best_matching_child(a, &matches, &mut particles))
            .collect();
        let p = &*self.problem;
        let mut any = false;
        for (t, best) in self.trees.iter_mut().zip(best_per_tree) {
            match best {
                Some(o) => any |= t.reroot(p, a, &o),
                None => t.clear(),
            }
        }
        any.then_some(particles)
    }

    /// The particles `B(root)` of all trees (after `advance` or `grow`).
    pub fn root_particles(&self) -> Vec<P::State> {
        self.trees
            .iter()
            .flat_map(|t| t.tree.particles_of(ROOT).cloned())
            .collect()
    }

    /// Observation plus action nodes over all trees.
    pub fn tree_nodes(&self) -> usize {
        self.trees.iter().map(|t| t.tree.len()).sum()
    }

    /// Bytes the trees take as their memory budget counts them (nodes,
    /// particle sets, observation tables, stored histories), over all
    /// trees: what `PlannerConfig::memory_bytes` bounds per tree.
    pub fn memory_bytes(&self) -> usize {
        self.trees.iter().map(|t| t.used_bytes()).sum()
    }

    /// Stored histories over all trees (0 with reuse off).
    pub fn histories(&self) -> usize {
        self.trees.iter().map(|t| t.hist.len()).sum()
    }

    /// A canonical picture of tree `k` (for tests and diagnostics: two
    /// runs that should build the same tree compare equal); `None` when
    /// `k >= config().threads` (there is one tree per thread).
    pub fn snapshot(&self, k: usize) -> Option<TreeSnapshot> {
        Some(snapshot_from(&self.trees.get(k)?.tree, ROOT))
    }

    /// The largest `n_replay_differs` and the largest belief-difference
    /// share `n_replay_differs / N(h,a)` over tree `k`'s action nodes: how
    /// much Algorithm 4's term can move the UCB after a grow; `None` when
    /// `k >= config().threads`.
    pub fn max_belief_difference(&self, k: usize) -> Option<(u32, f64)> {
        let t = &self.trees.get(k)?.tree;
        let m = t.action_nodes.iter().fold((0, 0.0f64), |(m, s), an| {
            let share = if an.visits == 0 {
                0.0
            } else {
                f64::from(an.n_replay_differs) / f64::from(an.visits)
            };
            (m.max(an.n_replay_differs), s.max(share))
        });
        Some(m)
    }
}

impl<P: GrowingPomdp> Planner<P> {
    /// New sub-states appeared (Algorithm 2 lines 1-11). With reuse on,
    /// every tree is rebuilt by replaying its stored histories with
    /// `addition` (see `SearchTree::rebuild`); with reuse off the trees are
    /// simply discarded (the `pomcp`/`pomcp_f` rows). Call it after
    /// `advance`; then give `plan` a belief whose particles carry the new
    /// sub-states. Seeds come from the histories, so no rng is needed.
    pub fn grow(&mut self, addition: &P::Addition) -> GrowStats {
        if !self.cfg.reuse {
            self.reset();
            return GrowStats::default();
        }
        self.replay(Some(addition))
    }

    /// Rebuilds every tree from its histories, with `addition` added to
    /// their start states (or nothing: then the tree is reproduced).
    pub fn replay(&mut self, addition: Option<&P::Addition>) -> GrowStats {
        let started = Instant::now();
        let p = &*self.problem;
        let cfg = &self.cfg;
        let counts: Vec<_> = if self.trees.len() == 1 {
            vec![self.trees[0].rebuild(p, cfg, addition)]
        } else {
            self.trees
                .par_iter_mut()
                .map(|t| t.rebuild(p, cfg, addition))
                .collect()
        };
        let replayed: u64 = counts.iter().map(|c| c.replayed).sum();
        let steps: u64 = counts.iter().map(|c| c.steps).sum();
        let differing: u64 = counts.iter().map(|c| c.differing_steps).sum();
        let elapsed = started.elapsed();
        self.pending_replayed += replayed;
        self.pending_grow_time += elapsed;
        GrowStats {
            histories_replayed: replayed,
            histories_truncated: counts.iter().map(|c| c.truncated).sum(),
            nodes: self.tree_nodes(),
            elapsed,
            differs_share: if steps == 0 {
                0.0
            } else {
                differing as f64 / steps as f64
            },
        }
    }
}

/// The canonical picture of the subtree under `h` (paths relative to `h`).
pub(crate) fn snapshot_from<S: Clone, A: Copy + Eq>(t: &Tree<S, A>, h: u32) -> TreeSnapshot {
    let mut nodes = Vec::new();
    let mut stack = vec![(h, Vec::new())];
    while let Some((h, path)) = stack.pop() {
        let mut acts = Vec::new();
        for (pos, ha) in t.actions_of(h).enumerate() {
            let an = &t.action_nodes[ha as usize];
            acts.push((an.visits, an.value.to_bits(), an.n_replay_differs));
            for c in t.children(ha) {
                let mut child_path: Vec<(u32, u32)> = path.clone();
                child_path.push((pos as u32, t.obs_id(c)));
                stack.push((c, child_path));
            }
        }
        nodes.push((path, t.obs_nodes[h as usize].visits, acts));
    }
    nodes.sort();
    TreeSnapshot { nodes }
}

/// `argmax_a Q(b, a)` over actions with simulation visits (falling back to
/// all actions when none has any).
fn greedy<A: Copy>(root: &[ActionValue<A>]) -> Option<A> {
    let best = |visited_only: bool| {
        root.iter()
            .filter(|x| !visited_only || x.visits > 0)
            .fold(None::<&ActionValue<A>>, |b, x| match b {
                Some(b) if b.value >= x.value => Some(b),
                _ => Some(x),
            })
            .map(|x| x.action)
    };
    best(true).or_else(|| best(false))
}

#[cfg(test)]
mod tests;
