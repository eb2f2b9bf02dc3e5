//! One search tree: POMCP simulations (Algorithms 4 and 6), the history list
//! `H` of GPOMCP, re-rooting, and the replay that rebuilds the tree when
//! sub-states are added (Algorithms 2, 3 and 5).
//!
//! [`crate::Planner`] holds one of these per root-parallel thread.

use crate::config::{Budget, Knowledge, PlannerConfig};
use crate::model::{GrowingPomdp, Pomdp};
use crate::tree::{NONE, ObsTable, ROOT, Tree};
use crate::util::{addition_rng, tree_step_rng, uniform_index};
use rand::Rng;
use rand_pcg::Pcg64Mcg;
use std::time::Instant;

/// UCB1 plus Algorithm 4's belief-difference term:
/// `Q + c sqrt(ln N(h) / N(h,a)) + C_b n_differs / N(h,a)`, where
/// `n_differs / N(h,a)` estimates the share of the node's visits whose
/// two-way replay would have observed differently (fresh visits dilute it).
/// The exploration term comes as its node's part, `c_sqrt_log = c
/// sqrt(ln N(h))` ([`VisitTables::sqrt_ln`]), times the action's
/// `1 / sqrt(N(h,a))` ([`VisitTables::inv_sqrt`]): a multiply per action
/// instead of a division and a square root, the slowest instructions of a
/// selection (docs/results.md, "Cost near the floor"). It rounds differently
/// from the quotient's root in the last bit, which changes a choice only
/// between scores within a bit of each other.
#[inline]
pub(crate) fn ucb_score(
    q: f64,
    n: u32,
    n_differs: u32,
    c_sqrt_log: f64,
    c_b: f64,
    tables: &VisitTables,
) -> f64 {
    let ucb = q + c_sqrt_log * tables.inv_sqrt(n);
    // a fresh visit's term is an exact zero: skip its division
    if n_differs == 0 {
        ucb
    } else {
        ucb + c_b * f64::from(n_differs) / f64::from(n)
    }
}

/// Most particles of a node below the root that a terminal action's value
/// averages ([`Pomdp::terminal_reward`]): enough for a share of a few
/// per cent, few enough that a declare at a busy node stays cheap.
const TERMINAL_SAMPLE: usize = 256;

/// Mean of [`Pomdp::terminal_reward`] over the states of `set` for which
/// `a` is terminal; `None` when there are none.
fn mean_terminal<'a, P: Pomdp>(
    p: &P,
    set: impl IntoIterator<Item = &'a P::State>,
    a: P::Action,
) -> Option<f64>
where
    P::State: 'a,
{
    let (sum, n) = set
        .into_iter()
        .filter_map(|s| p.terminal_reward(s, a))
        .fold((0.0, 0u32), |(sum, n), r| (sum + r, n + 1));
    (n > 0).then(|| sum / f64::from(n))
}

/// Visit counts below which [`VisitTables`] looks its two functions up:
/// every selection needs both, and below the top of the tree the counts
/// are small.
const VISIT_TABLE: usize = 1 << 12;

/// `sqrt(ln n)` and `1 / sqrt(n)` for `n` below [`VISIT_TABLE`] (`n` = 0 is
/// read as 1). One per process ([`visit_tables`]); a selection fetches it
/// once for all its actions.
pub(crate) struct VisitTables {
    sqrt_ln: Box<[f64]>,
    inv_sqrt: Box<[f64]>,
}

impl VisitTables {
    /// `sqrt(ln n)`, `n` at least 1: the node's part of UCB1's exploration term.
    #[inline]
    fn sqrt_ln(&self, n: u32) -> f64 {
        match self.sqrt_ln.get(n as usize) {
            Some(&v) => v,
            None => f64::from(n).ln().sqrt(),
        }
    }

    /// `1 / sqrt(n)`, `n` at least 1: the action's part of UCB1's exploration term.
    #[inline]
    fn inv_sqrt(&self, n: u32) -> f64 {
        match self.inv_sqrt.get(n as usize) {
            Some(&v) => v,
            None => 1.0 / f64::from(n).sqrt(),
        }
    }
}

pub(crate) fn visit_tables() -> &'static VisitTables {
    static TABLES: std::sync::OnceLock<VisitTables> = std::sync::OnceLock::new();
    TABLES.get_or_init(|| {
        let n = |i: usize| i.max(1) as f64;
        VisitTables {
            sqrt_ln: (0..VISIT_TABLE).map(|i| n(i).ln().sqrt()).collect(),
            inv_sqrt: (0..VISIT_TABLE).map(|i| 1.0 / n(i).sqrt()).collect(),
        }
    })
}

/// The stored simulations `H` (struct of arrays; the steps of all histories
/// share two flat vectors, so recording allocates nothing per simulation
/// in steady state beyond the start state's own clone).
#[derive(Clone, Debug)]
pub(crate) struct Histories<S, A> {
    /// The root particle the simulation began from.
    pub(crate) start: Vec<S>,
    /// The simulation's seed: tree step `i` used `tree_step_rng(seed, offset + i)`.
    pub(crate) seed: Vec<u64>,
    /// Depth of the current root in the simulation's original tree.
    pub(crate) offset: Vec<u32>,
    /// Discounted return of the rollout after the tree part (0 after a
    /// terminal step or at the depth limit).
    pub(crate) rollout: Vec<f64>,
    /// `(first step, number of steps)` in `actions`/`obs`.
    pub(crate) span: Vec<(u32, u32)>,
    /// Actions of the tree parts.
    pub(crate) actions: Vec<A>,
    /// Interned observations of the tree parts.
    pub(crate) obs: Vec<u32>,
}

impl<S, A> Default for Histories<S, A> {
    fn default() -> Self {
        Self {
            start: Vec::new(),
            seed: Vec::new(),
            offset: Vec::new(),
            rollout: Vec::new(),
            span: Vec::new(),
            actions: Vec::new(),
            obs: Vec::new(),
        }
    }
}

impl<S, A: Copy> Histories<S, A> {
    pub(crate) fn len(&self) -> usize {
        self.start.len()
    }

    fn clear(&mut self) {
        self.start.clear();
        self.seed.clear();
        self.offset.clear();
        self.rollout.clear();
        self.span.clear();
        self.actions.clear();
        self.obs.clear();
    }

    fn steps(&self, i: usize) -> (&[A], &[u32]) {
        let (f, n) = self.span[i];
        let r = f as usize..(f + n) as usize;
        (&self.actions[r.clone()], &self.obs[r])
    }

    /// Bytes the list holds: per history its start state, seed, offset,
    /// rollout return and span; per tree step an action and an observation
    /// id.
    pub(crate) fn bytes(&self) -> usize {
        self.len() * (core::mem::size_of::<S>() + 8 + 4 + 8 + 8)
            + self.actions.len() * (core::mem::size_of::<A>() + 4)
    }

    /// Overwrites history `w` with a new start state, offset, rollout return
    /// and steps (already written at `steps`). A re-root or a rebuild
    /// rewrites the list in place, in order, each history to at most as
    /// many steps as it had, so the writes never pass the reads and the list
    /// is never held twice.
    fn set(
        &mut self,
        w: usize,
        start: S,
        seed: u64,
        offset: u32,
        rollout: f64,
        steps: (usize, usize),
    ) {
        self.start[w] = start;
        self.seed[w] = seed;
        self.offset[w] = offset;
        self.rollout[w] = rollout;
        self.span[w] = (steps.0 as u32, steps.1 as u32);
    }

    /// Keeps the first `n` histories and `steps` tree steps.
    fn truncate(&mut self, n: usize, steps: usize) {
        self.start.truncate(n);
        self.seed.truncate(n);
        self.offset.truncate(n);
        self.rollout.truncate(n);
        self.span.truncate(n);
        self.actions.truncate(steps);
        self.obs.truncate(steps);
    }
}

/// One replayed tree step (Algorithm 2 lines 4-8).
#[derive(Clone, Copy, Debug)]
struct ReplayedStep<A> {
    action: A,
    reward: f64,
    obs_id: u32,
    differs: bool,
    terminal: bool,
}

/// What one tree's rebuild did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct RebuildCounts {
    pub(crate) replayed: u64,
    pub(crate) truncated: u64,
    pub(crate) steps: u64,
    pub(crate) differing_steps: u64,
}

/// A search tree with its observation tables, its history list and scratch
/// buffers reused across simulations.
pub(crate) struct SearchTree<P: Pomdp> {
    pub(crate) tree: Tree<P::State, P::Action>,
    pub(crate) table: ObsTable<P::Obs>,
    pub(crate) hist: Histories<P::State, P::Action>,
    grow_round: u32,
    path: Vec<(u32, u32, f64)>,
    legal: Vec<P::Action>,
    preferred: Vec<P::Action>,
    replay_steps: Vec<ReplayedStep<P::Action>>,
    replay_states: Vec<P::State>,
    /// [`Pomdp::terminal_reward`] averaged over the plan's real belief, per
    /// root action node that has one (the belief is fixed for a plan).
    root_terminal: Vec<(u32, f64)>,
}

impl<P: Pomdp> SearchTree<P> {
    pub(crate) fn new() -> Self {
        Self {
            tree: Tree::new(),
            table: ObsTable::default(),
            hist: Histories::default(),
            grow_round: 0,
            path: Vec::new(),
            legal: Vec::new(),
            preferred: Vec::new(),
            replay_steps: Vec::new(),
            replay_states: Vec::new(),
            root_terminal: Vec::new(),
        }
    }

    /// Forgets tree, observations and histories.
    pub(crate) fn clear(&mut self) {
        self.tree.clear();
        self.table.clear();
        self.hist.clear();
        self.count_outside_bytes();
    }

    /// Tells the tree what the observation table and the histories hold,
    /// so that one budget bounds all three (refreshed once per simulation
    /// or replay: one adds at most `C_max` steps).
    fn count_outside_bytes(&mut self) {
        self.tree.outside_bytes = self.table.bytes() + self.hist.bytes();
    }

    /// Bytes counted against the memory budget.
    pub(crate) fn used_bytes(&self) -> usize {
        self.tree.used_bytes()
    }

    /// Runs fresh simulations from particles of `belief` until `budget` is
    /// spent (`Budget::Sims` counts simulations, `Budget::Time` a deadline);
    /// returns how many ran. Each simulation's seed is drawn from `rng`.
    pub(crate) fn search(
        &mut self,
        p: &P,
        cfg: &PlannerConfig,
        belief: &[P::State],
        budget: Budget,
        rng: &mut Pcg64Mcg,
    ) -> u64 {
        self.tree.set_budget(cfg.memory_bytes);
        self.refresh_root_actions(p, cfg, &belief[0]);
        self.revalue_root_terminals(p, belief);
        let mut sims = 0u64;
        match budget {
            Budget::Sims(n) => {
                while sims < n {
                    self.one_simulation(p, cfg, belief, rng);
                    sims += 1;
                }
            }
            Budget::Time(t) => {
                let deadline = Instant::now() + t;
                loop {
                    self.one_simulation(p, cfg, belief, rng);
                    sims += 1;
                    if Instant::now() >= deadline {
                        break;
                    }
                }
            }
        }
        sims
    }

    fn one_simulation(
        &mut self,
        p: &P,
        cfg: &PlannerConfig,
        belief: &[P::State],
        rng: &mut Pcg64Mcg,
    ) {
        let s = belief[uniform_index(rng, belief.len())].clone();
        let seed = rng.next_u64();
        self.simulate(p, cfg, belief, s, seed, rng);
    }

    /// Algorithm 4, SIMULATE (iteratively): descend by UCB, step with the
    /// per-depth rng of `seed`, create the first unseen observation node,
    /// expand it and roll out (Algorithm 6), then back up. With reuse on,
    /// the simulation is appended to the history list.
    pub(crate) fn simulate(
        &mut self,
        p: &P,
        cfg: &PlannerConfig,
        belief: &[P::State],
        mut s: P::State,
        seed: u64,
        rng: &mut Pcg64Mcg,
    ) {
        let gamma = p.discount();
        // The history store may take a quarter of the memory budget: once
        // full, simulations still update the tree but are not stored, so a
        // later grow replays only the stored ones.
        self.count_outside_bytes();
        let record = cfg.reuse && self.hist.bytes() < self.tree.budget() / 4;
        let start = if record { Some(s.clone()) } else { None };
        let steps_before = self.hist.actions.len();
        self.path.clear();
        let mut h = ROOT;
        let mut depth = 0u32;
        let mut terminal_exact = None;
        let (leaf, leaf_value) = loop {
            if depth >= cfg.max_depth {
                break (h, 0.0);
            }
            if !self.tree.obs_nodes[h as usize].is_expanded() {
                let first_visit = self.tree.obs_nodes[h as usize].visits == 0;
                let lazy_leaf = cfg.lazy_expansion && first_visit && h != ROOT;
                if !lazy_leaf {
                    self.expand(p, cfg, h, &s, depth);
                }
                // Without lazy expansion a node is expanded at its first
                // visit, which rolls out; with it, the second visit expands
                // and descends like any later one (unless the memory budget left
                // it without actions).
                let descend = cfg.lazy_expansion
                    && !first_visit
                    && self.tree.obs_nodes[h as usize].is_expanded();
                if !descend {
                    let v = self.rollout(p, cfg, &mut s, depth, rng);
                    break (h, v);
                }
            }
            let Some(ha) = self.select(h, cfg) else {
                break (h, 0.0);
            };
            let a = self.tree.action_nodes[ha as usize].action;
            let exact = p
                .terminal_reward(&s, a)
                .map(|r| self.terminal_value(p, h, ha, a, r, Some(belief)));
            let step = p.step(&mut s, a, &mut tree_step_rng(seed, depth));
            let oid = self.table.intern_indexed(&step.obs, p.obs_index(&step.obs));
            if record {
                self.hist.actions.push(a);
                self.hist.obs.push(oid);
            }
            self.path.push((h, ha, exact.unwrap_or(step.reward)));
            if step.terminal {
                if let Some(v) = exact {
                    terminal_exact = Some((ha, v));
                }
                break (NONE, 0.0);
            }
            let c = self.tree.child_or_insert(ha, oid);
            if depth < cfg.particle_depth {
                self.tree.add_particle(c, &s, cfg.node_particles);
            }
            h = c;
            depth += 1;
        };
        if let Some(start) = start {
            let n = self.hist.actions.len() - steps_before;
            self.hist.span.push((steps_before as u32, n as u32));
            self.hist.start.push(start);
            self.hist.seed.push(seed);
            self.hist.offset.push(0);
            self.hist.rollout.push(leaf_value);
        }
        self.tree.backup(&self.path, leaf, leaf_value, gamma);
        if let Some((ha, v)) = terminal_exact {
            // Not a running mean of samples: the latest belief average,
            // over the most particles the node has held.
            self.tree.action_nodes[ha as usize].value = v;
        }
    }

    /// [`Pomdp::terminal_reward`] of `a` averaged over `B(h)`: at the root
    /// of a plan its belief (`belief`, cached per plan), elsewhere (and in a
    /// replay, whose root gathers its particles as it goes) the node's particles
    /// (at most [`TERMINAL_SAMPLE`] of them, in the order simulations
    /// brought them), `r` (the simulation's own state's) where the node
    /// holds none for which `a` is terminal.
    fn terminal_value(
        &mut self,
        p: &P,
        h: u32,
        ha: u32,
        a: P::Action,
        r: f64,
        belief: Option<&[P::State]>,
    ) -> f64 {
        if let (ROOT, Some(belief)) = (h, belief) {
            if let Some(&(_, v)) = self.root_terminal.iter().find(|x| x.0 == ha) {
                return v;
            }
            let v = mean_terminal(p, belief, a).unwrap_or(r);
            self.root_terminal.push((ha, v));
            return v;
        }
        mean_terminal(p, self.tree.particles_of(h).take(TERMINAL_SAMPLE), a).unwrap_or(r)
    }

    /// Forgets the root's cached terminal values (a new plan's belief) and
    /// revalues the root's terminal actions that a reused tree carries:
    /// their stored values came from the samples of an older, deeper node.
    fn revalue_root_terminals(&mut self, p: &P, belief: &[P::State]) {
        self.root_terminal.clear();
        if !self.tree.obs_nodes[ROOT as usize].is_expanded() {
            return;
        }
        for ha in self.tree.actions_of(ROOT) {
            let an = &self.tree.action_nodes[ha as usize];
            if an.visits == 0 || p.terminal_reward(&belief[0], an.action).is_none() {
                continue;
            }
            if let Some(v) = mean_terminal(p, belief, an.action) {
                self.tree.action_nodes[ha as usize].value = v;
                self.root_terminal.push((ha, v));
            }
        }
    }

    /// Creates the action nodes of `h` from the legal actions of `s`, which
    /// is `depth` steps from a real belief (see [`Pomdp::actions`]), with
    /// POMCP's smart initialisation at the `Preferred` level.
    fn expand(&mut self, p: &P, cfg: &PlannerConfig, h: u32, s: &P::State, depth: u32) {
        self.legal.clear();
        p.actions(s, depth, &mut self.legal);
        self.preferred.clear();
        if cfg.knowledge == Knowledge::Preferred {
            p.preferred_actions(s, depth, &mut self.preferred);
        }
        self.tree.expand(
            h,
            &self.legal,
            &self.preferred,
            cfg.prior_count,
            cfg.prior_value,
        );
    }

    /// A reused root listed its actions for whichever simulated state first
    /// reached it, but legality may hang on parts the real history has since
    /// fixed (in the object search: which objects are removed, which log-odds
    /// allow a declare). The root's actions become those of the real belief
    /// (`s`, one of its particles: [`Pomdp::actions`] depends only on what
    /// they share, at depth 0), keeping the statistics of every action still
    /// legal.
    fn refresh_root_actions(&mut self, p: &P, cfg: &PlannerConfig, s: &P::State) {
        if !self.tree.obs_nodes[ROOT as usize].is_expanded() {
            return;
        }
        self.legal.clear();
        p.actions(s, 0, &mut self.legal);
        let current = self.tree.actions_of(ROOT);
        let unchanged = current.len() == self.legal.len()
            && current
                .zip(&self.legal)
                .all(|(ha, a)| self.tree.action_nodes[ha as usize].action == *a);
        if !unchanged {
            self.expand(p, cfg, ROOT, s, 0);
        }
    }

    /// UCB1 (+ belief difference) over the action nodes of `h`; an action
    /// never tried goes first. `None` when `h` has no actions.
    fn select(&self, h: u32, cfg: &PlannerConfig) -> Option<u32> {
        let range = self.tree.actions_of(h);
        let tables = visit_tables();
        let c_sqrt_log = cfg.exploration * tables.sqrt_ln(self.tree.obs_nodes[h as usize].visits);
        let mut best = None;
        let mut best_score = f64::NEG_INFINITY;
        for ha in range {
            let an = &self.tree.action_nodes[ha as usize];
            if an.visits == 0 {
                return Some(ha);
            }
            let score = ucb_score(
                an.value,
                an.visits,
                an.n_replay_differs,
                c_sqrt_log,
                cfg.belief_difference,
                tables,
            );
            if score > best_score {
                best_score = score;
                best = Some(ha);
            }
        }
        best
    }

    /// Algorithm 6, ROLLOUT: uniform random legal actions (`Legal`) or the
    /// problem's `rollout_action` (`Preferred`) until `gamma^depth < C_r`,
    /// the depth passes `C_max` or a terminal state.
    fn rollout(
        &mut self,
        p: &P,
        cfg: &PlannerConfig,
        s: &mut P::State,
        depth: u32,
        rng: &mut Pcg64Mcg,
    ) -> f64 {
        let gamma = p.discount();
        let mut gamma_d = gamma.powi(depth as i32);
        let mut discount = 1.0;
        let mut total = 0.0;
        let mut d = depth;
        while gamma_d >= cfg.rollout_cutoff && d <= cfg.max_depth {
            self.legal.clear();
            p.actions(s, d, &mut self.legal);
            if self.legal.is_empty() {
                break;
            }
            let a = match cfg.knowledge {
                Knowledge::Legal => self.legal[uniform_index(rng, self.legal.len())],
                Knowledge::Preferred => p.rollout_action(s, d, &self.legal, rng),
            };
            let step = p.step(s, a, rng);
            total += discount * step.reward;
            if step.terminal {
                break;
            }
            discount *= gamma;
            gamma_d *= gamma;
            d += 1;
        }
        total
    }

    /// Re-roots at the child `(a, o)` of the root, keeping its subtree
    /// (counts, values, particles) and the histories that went through it,
    /// minus their first step. `false` (and a cleared tree) if the branch
    /// does not exist.
    pub(crate) fn reroot(&mut self, p: &P, a: P::Action, o: &P::Obs) -> bool {
        let child = self.table.get(o).and_then(|oid| {
            self.tree
                .find_action(ROOT, a)
                .and_then(|ha| self.tree.find_child(ha, oid))
                .map(|c| (oid, c))
        });
        let Some((oid, c)) = child else {
            self.clear();
            return false;
        };
        self.tree.keep_subtree(c);
        self.cut_histories(p, a, oid);
        true
    }

    /// Algorithm 2 line 2: keeps the histories that went through `(a, o)`;
    /// their start state becomes the state after step 0, re-run with its
    /// own seed, and their depth offset grows by one (in place).
    fn cut_histories(&mut self, p: &P, a: P::Action, oid: u32) {
        let (mut kept, mut at) = (0usize, 0usize);
        for i in 0..self.hist.len() {
            let (f, n) = self.hist.span[i];
            let (f, n) = (f as usize, n as usize);
            if n == 0 || self.hist.actions[f] != a || self.hist.obs[f] != oid {
                continue;
            }
            let (seed, offset) = (self.hist.seed[i], self.hist.offset[i]);
            let mut s = self.hist.start[i].clone();
            let _ = p.step(&mut s, a, &mut tree_step_rng(seed, offset));
            let rollout = self.hist.rollout[i];
            // Steps 1.. move down to `at` (<= f): copy_within keeps them
            // intact where the ranges overlap.
            self.hist.actions.copy_within(f + 1..f + n, at);
            self.hist.obs.copy_within(f + 1..f + n, at);
            self.hist
                .set(kept, s, seed, offset + 1, rollout, (at, n - 1));
            at += n - 1;
            kept += 1;
        }
        self.hist.truncate(kept, at);
        self.count_outside_bytes();
    }

    /// The most visited child `(a, o)` of the root with `matches(o)`, if any;
    /// appends the particles of every matching child to `particles`.
    pub(crate) fn best_matching_child(
        &self,
        a: P::Action,
        matches: impl Fn(&P::Obs) -> bool,
        particles: &mut Vec<P::State>,
    ) -> Option<P::Obs> {
        let ha = self.tree.find_action(ROOT, a)?;
        let mut best: Option<(u32, &P::Obs)> = None;
        for c in self.tree.children(ha) {
            let o = self.table.obs(self.tree.obs_id(c));
            if matches(o) {
                particles.extend(self.tree.particles_of(c).cloned());
                let visits = self.tree.obs_nodes[c as usize].visits;
                if best.is_none_or(|(v, _)| visits > v) {
                    best = Some((visits, o));
                }
            }
        }
        best.map(|(_, o)| o.clone())
    }

    /// Greedy statistics of the root's actions: `(action, real visits, Q)`.
    pub(crate) fn root_stats(&self, out: &mut Vec<(P::Action, u32, f64)>) {
        for ha in self.tree.actions_of(ROOT) {
            let an = &self.tree.action_nodes[ha as usize];
            out.push((an.action, an.real_visits(), an.value));
        }
    }
}

impl<P: GrowingPomdp> SearchTree<P> {
    /// Algorithms 2, 3 and 5: rebuilds the tree from the stored histories.
    /// Each history's start state gets the added sub-states (rng from its
    /// seed and the grow round), its tree part is replayed one-way with the
    /// same per-depth rngs, and the replayed steps are inserted into a fresh
    /// tree (new observations split old nodes: "observation nodes
    /// decoupled"; expanded nodes list the replayed states' legal actions,
    /// new ones included). Backups use the replayed rewards plus
    /// `gamma^len` times the stored rollout return (ROLLOUT_NEW_OBJECTS).
    /// With `add = None` nothing is added: the replay reproduces the tree.
    pub(crate) fn rebuild(
        &mut self,
        p: &P,
        cfg: &PlannerConfig,
        add: Option<&P::Addition>,
    ) -> RebuildCounts {
        let round = self.grow_round;
        self.grow_round += 1;
        self.tree.clear();
        self.tree.set_budget(cfg.memory_bytes);
        let mut counts = RebuildCounts::default();
        // The newest `replay_limit` histories; history `i` is rewritten in
        // place at `w <= i`, its steps from `at` on (the dropped histories'
        // steps come first, so writes never pass reads).
        let total = self.hist.len();
        let n = cfg.replay_limit.map_or(total, |l| {
            total.min(usize::try_from(l).unwrap_or(usize::MAX))
        });
        let mut at = 0usize;
        for (w, i) in (total - n..total).enumerate() {
            let mut s = self.hist.start[i].clone();
            if let Some(add) = add {
                p.add_substates(&mut s, add, &mut addition_rng(self.hist.seed[i], round));
            }
            self.replay_history(p, i, s, &mut counts);
            self.count_outside_bytes();
            self.insert_replay(p, cfg, w, i, &mut at, &mut counts);
        }
        self.hist.truncate(n, at);
        self.count_outside_bytes();
        counts.replayed = n as u64;
        counts
    }

    /// Algorithm 2 lines 4-8 for history `i`: replays its tree part from
    /// `s` into the scratch buffers (states before/after each step).
    fn replay_history(&mut self, p: &P, i: usize, mut s: P::State, counts: &mut RebuildCounts) {
        self.replay_steps.clear();
        self.replay_states.clear();
        self.replay_states.push(s.clone());
        let (seed, offset) = (self.hist.seed[i], self.hist.offset[i]);
        let (acts, _) = self.hist.steps(i);
        for (j, &a) in acts.iter().enumerate() {
            let mut rng = tree_step_rng(seed, offset + j as u32);
            let (step, differs) = p.replay_step(&mut s, a, &mut rng);
            let obs_id = self.table.intern_indexed(&step.obs, p.obs_index(&step.obs));
            counts.steps += 1;
            counts.differing_steps += u64::from(differs);
            self.replay_steps.push(ReplayedStep {
                action: a,
                reward: step.reward,
                obs_id,
                differs,
                terminal: step.terminal,
            });
            self.replay_states.push(s.clone());
            if step.terminal {
                break;
            }
        }
    }

    /// Algorithm 3, SIMULATE_NEW_OBJECTS, for the replayed history in the
    /// scratch buffers: follows it through the new tree, creating nodes,
    /// adding settled states to `B(h)`, counting belief differences, and
    /// backs it up; stores the replayed history `i` as history `w` for
    /// later grows.
    #[allow(clippy::too_many_arguments)]
    fn insert_replay(
        &mut self,
        p: &P,
        cfg: &PlannerConfig,
        w: usize,
        i: usize,
        at: &mut usize,
        counts: &mut RebuildCounts,
    ) {
        let gamma = p.discount();
        let (seed, offset, rollout) =
            (self.hist.seed[i], self.hist.offset[i], self.hist.rollout[i]);
        self.path.clear();
        let mut start = self.replay_states[0].clone();
        p.settle(&mut start);
        self.tree.add_particle(ROOT, &start, cfg.node_particles);
        let n = self.replay_steps.len();
        // Depths count from the root the simulation was first run at (the
        // replayed states are that far from a real belief), so a replay lists
        // the actions its fresh run saw.
        let depth_of = |j: usize| offset + j as u32;
        let mut h = ROOT;
        let mut j = 0usize;
        let mut terminal_exact = None;
        let (leaf, leaf_value, kept) = loop {
            if j == n {
                // The fresh run expanded its leaf only without lazy
                // expansion, or when the leaf had been visited before.
                let lazy_leaf =
                    cfg.lazy_expansion && h != ROOT && self.tree.obs_nodes[h as usize].visits == 0;
                if (j as u32) < cfg.max_depth
                    && !lazy_leaf
                    && !self.tree.obs_nodes[h as usize].is_expanded()
                {
                    let s = self.replay_states[j].clone();
                    self.expand(p, cfg, h, &s, depth_of(j));
                }
                break (h, rollout, j);
            }
            if !self.tree.obs_nodes[h as usize].is_expanded() {
                let s = self.replay_states[j].clone();
                self.expand(p, cfg, h, &s, depth_of(j));
            }
            let st = self.replay_steps[j];
            let Some(ha) = self.tree.find_action(h, st.action) else {
                counts.truncated += 1;
                break (h, self.tail_return(j, rollout, gamma), j);
            };
            let exact = if st.terminal {
                p.terminal_reward(&self.replay_states[j], st.action)
                    .map(|r| self.terminal_value(p, h, ha, st.action, r, None))
            } else {
                None
            };
            self.path.push((h, ha, exact.unwrap_or(st.reward)));
            if st.differs {
                self.tree.action_nodes[ha as usize].n_replay_differs += 1;
            }
            if st.terminal {
                terminal_exact = exact.map(|v| (ha, v));
                break (NONE, 0.0, j + 1);
            }
            let c = self.tree.child_or_insert(ha, st.obs_id);
            if (j as u32) < cfg.particle_depth {
                let stored = &self.replay_states[j + 1];
                self.tree.add_particle_with(c, cfg.node_particles, || {
                    let mut s = stored.clone();
                    p.settle(&mut s);
                    s
                });
            }
            h = c;
            j += 1;
        };
        self.tree.backup(&self.path, leaf, leaf_value, gamma);
        if let Some((ha, v)) = terminal_exact {
            self.tree.action_nodes[ha as usize].value = v;
        }
        let first = *at;
        for st in &self.replay_steps[..kept] {
            self.hist.actions[*at] = st.action;
            self.hist.obs[*at] = st.obs_id;
            *at += 1;
        }
        self.hist
            .set(w, start, seed, offset, leaf_value, (first, kept));
    }

    /// Algorithm 5, ROLLOUT_NEW_OBJECTS, from step `j`: the replayed rewards
    /// from `j` on plus the stored rollout return, discounted.
    fn tail_return(&self, j: usize, rollout: f64, gamma: f64) -> f64 {
        let steps = &self.replay_steps[j..];
        let mut ret = if steps.last().is_some_and(|s| s.terminal) {
            0.0
        } else {
            rollout
        };
        for st in steps.iter().rev() {
            ret = st.reward + gamma * ret;
        }
        ret
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visit_tables_hold_the_functions_they_name() {
        for n in [0u32, 1, 2, 3, 100, 4095, 4096, 4097, 1 << 20] {
            let m = f64::from(n.max(1));
            let t = visit_tables();
            assert_eq!(t.sqrt_ln(n).to_bits(), m.ln().sqrt().to_bits(), "{n}");
            assert_eq!(t.inv_sqrt(n).to_bits(), (1.0 / m.sqrt()).to_bits(), "{n}");
        }
    }

    #[test]
    fn ucb_score_matches_the_formula() {
        let c_sqrt_log = 3.0 * (16.0f64).ln().sqrt();
        let s = ucb_score(2.0, 4, 1, c_sqrt_log, 8.0, visit_tables());
        let expected = 2.0 + 3.0 * ((16.0f64).ln() / 4.0).sqrt() + 8.0 * 0.25;
        assert!((s - expected).abs() < 1e-12);
        assert_eq!(ucb_score(2.0, 4, 0, 0.0, 8.0, visit_tables()), 2.0);
    }
}
