//! The search tree as an arena (appendix G).
//!
//! Observation nodes `h` and action nodes `ha` live in two `Vec`s and point
//! at each other by `u32` index. The action nodes of one observation node
//! are contiguous (created together on expansion, Algorithm 4 lines 2-4);
//! the observation children of one action node form a singly linked list
//! (`first_child` / `next_sibling`), and the particle sets `B(h)` share one
//! arena ([`crate::particles`]), so nothing is allocated per node.
//!
//! Observations are interned in two tables, observation -> id and
//! id -> observation, as appendix G prescribes; the tree stores ids only.
//!
//! The arena has a memory budget ([`Tree::set_budget`], from
//! `PlannerConfig::memory_bytes`) that counts its nodes, the particles in
//! use (the arena's capacity is kept under half the budget) and what the
//! owner reports for the observation table and the stored histories
//! ([`Tree::outside_bytes`]): once full, no node is
//! created and simulations roll out from the frontier instead (see
//! [`Tree::expand`] and [`Tree::child_or_insert`]).

use core::hash::Hash;
use rustc_hash::FxHashMap;

use crate::particles::{ParticleArena, ParticleList};

/// "No node" in the arena.
pub(crate) const NONE: u32 = u32::MAX;

/// The two observation tables of appendix G.
#[derive(Clone, Debug)]
pub(crate) struct ObsTable<O> {
    ids: FxHashMap<O, u32>,
    obs: Vec<O>,
    /// id by [`crate::Pomdp::obs_index`] (`NONE`: not seen yet), for the
    /// problems that give one.
    dense: Vec<u32>,
}

impl<O: Clone + Eq + Hash> Default for ObsTable<O> {
    fn default() -> Self {
        Self {
            ids: FxHashMap::default(),
            obs: Vec::new(),
            dense: Vec::new(),
        }
    }
}

impl<O: Clone + Eq + Hash> ObsTable<O> {
    /// The id of `o`, interning it on first sight.
    #[inline]
    pub(crate) fn intern(&mut self, o: &O) -> u32 {
        if let Some(&id) = self.ids.get(o) {
            return id;
        }
        let id = self.obs.len() as u32;
        self.obs.push(o.clone());
        self.ids.insert(o.clone(), id);
        id
    }

    /// The id of `o`, whose [`crate::Pomdp::obs_index`] is `index`: by the
    /// direct table where the index is dense, else as [`ObsTable::intern`].
    /// The same ids as `intern` alone would give.
    #[inline]
    pub(crate) fn intern_indexed(&mut self, o: &O, index: Option<usize>) -> u32 {
        let Some(i) = index.filter(|&i| i < crate::DENSE_OBS) else {
            return self.intern(o);
        };
        if let Some(&id) = self.dense.get(i)
            && id != NONE
        {
            debug_assert!(self.obs[id as usize] == *o, "obs_index must be injective");
            return id;
        }
        let id = self.intern(o);
        if self.dense.len() <= i {
            self.dense.resize(i + 1, NONE);
        }
        self.dense[i] = id;
        id
    }

    /// The id of `o` if it was ever seen.
    pub(crate) fn get(&self, o: &O) -> Option<u32> {
        self.ids.get(o).copied()
    }

    /// The observation with id `id`.
    pub(crate) fn obs(&self, id: u32) -> &O {
        &self.obs[id as usize]
    }

    /// Forgets everything.
    pub(crate) fn clear(&mut self) {
        self.ids.clear();
        self.obs.clear();
        self.dense.clear();
    }

    /// Bytes the tables hold: the hash table's buckets (entry plus one
    /// control byte each, at its capacity), the id -> observation list and
    /// the direct table.
    pub(crate) fn bytes(&self) -> usize {
        self.ids.capacity() * (core::mem::size_of::<(O, u32)>() + 1)
            + self.obs.capacity() * core::mem::size_of::<O>()
            + self.dense.capacity() * 4
    }
}

/// An observation node `h`: visit count `N(h)`, its action nodes, its
/// particles `B(h)`.
#[derive(Clone, Debug)]
pub(crate) struct ObsNode {
    /// `N(h)`.
    pub(crate) visits: u32,
    /// First of the contiguous action nodes; `NONE` until expanded.
    pub(crate) first_action: u32,
    /// Number of action nodes.
    pub(crate) n_actions: u32,
    /// `B(h)`: states that reached this node (bounded), in
    /// [`Tree::particles`].
    pub(crate) particles: ParticleList,
}

impl ObsNode {
    const NEW: Self = Self {
        visits: 0,
        first_action: NONE,
        n_actions: 0,
        particles: ParticleList::EMPTY,
    };

    /// Whether the action nodes exist (Algorithm 4, "if Not Node(ha)").
    #[inline]
    pub(crate) fn is_expanded(&self) -> bool {
        self.first_action != NONE
    }
}

/// Where an observation node hangs in the tree: the observation on the edge
/// from its parent action node and the parent's next child. Kept apart from
/// [`ObsNode`] so that a walk over siblings ([`Tree::find_child`], a step
/// of every simulation) reads 8 bytes a node: the links of a whole tree stay
/// in cache where the nodes would not.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Link {
    /// Interned observation on the edge from the parent action node.
    obs_id: u32,
    /// Next child of the same parent action node.
    next_sibling: u32,
}

impl Link {
    const ROOT: Self = Self {
        obs_id: NONE,
        next_sibling: NONE,
    };
}

/// An action node `ha`: `N(h,a)`, `Q(h,a)` and the belief-difference count.
#[derive(Clone, Debug)]
pub(crate) struct ActionNode<A> {
    /// The action.
    pub(crate) action: A,
    /// `N(h,a)`, including a smart-initialisation prior.
    pub(crate) visits: u32,
    /// `Q(h,a)`, the running mean of returns (prior included).
    pub(crate) value: f64,
    /// Prior visits put in at creation (smart initialisation).
    pub(crate) prior_visits: u32,
    /// Replayed visits whose two-way replay would have observed differently
    /// (Algorithm 4's belief-difference estimate).
    pub(crate) n_replay_differs: u32,
    /// First observation child; `NONE` if none.
    pub(crate) first_child: u32,
}

impl<A> ActionNode<A> {
    /// Visits by simulations (fresh or replayed), prior excluded.
    #[inline]
    pub(crate) fn real_visits(&self) -> u32 {
        self.visits - self.prior_visits
    }
}

/// The arena.
#[derive(Clone, Debug)]
pub(crate) struct Tree<S, A> {
    /// Observation nodes; index 0 is the root.
    pub(crate) obs_nodes: Vec<ObsNode>,
    /// [`Link`]s of the observation nodes, parallel to `obs_nodes`.
    links: Vec<Link>,
    /// Action nodes.
    pub(crate) action_nodes: Vec<ActionNode<A>>,
    /// Bytes this tree and its owner's tables may take
    /// (`PlannerConfig::memory_bytes`).
    budget: usize,
    /// The frontier leaf handed out once the tree is full: never linked to
    /// a parent (so never found, re-rooted at or copied by a re-root) and
    /// never expanded; its counts and particles are never read. `NONE`
    /// until first needed.
    sink: u32,
    /// The entries of every node's `B(h)`.
    pub(crate) particles: ParticleArena<S>,
    /// Bytes the owner holds beside the arena (observation table, stored
    /// histories), reported by it so that one budget covers everything.
    pub(crate) outside_bytes: usize,
}

/// The root's index.
pub(crate) const ROOT: u32 = 0;

impl<S: Clone, A: Copy + Eq> Default for Tree<S, A> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S: Clone, A: Copy + Eq> Tree<S, A> {
    /// A tree with a bare root and the default budget,
    /// [`crate::config::DEFAULT_TREE_BYTES`].
    pub(crate) fn new() -> Self {
        Self {
            obs_nodes: vec![ObsNode::NEW],
            links: vec![Link::ROOT],
            action_nodes: Vec::new(),
            budget: crate::config::DEFAULT_TREE_BYTES,
            sink: NONE,
            particles: ParticleArena::default(),
            outside_bytes: 0,
        }
    }

    /// Back to a bare root, keeping the arenas' capacity and the budget.
    pub(crate) fn clear(&mut self) {
        self.obs_nodes.clear();
        self.links.clear();
        self.action_nodes.clear();
        self.obs_nodes.push(ObsNode::NEW);
        self.links.push(Link::ROOT);
        self.sink = NONE;
        self.particles.clear();
    }

    /// Sets the memory budget, `PlannerConfig::memory_bytes`. Lowering it
    /// below what is used creates nothing more; nothing is freed.
    pub(crate) fn set_budget(&mut self, bytes: usize) {
        self.budget = bytes;
    }

    /// Bytes counted against the budget: nodes, particles in use and the
    /// owner's tables.
    pub(crate) fn used_bytes(&self) -> usize {
        self.obs_nodes.len() * (core::mem::size_of::<ObsNode>() + core::mem::size_of::<Link>())
            + self.action_nodes.len() * core::mem::size_of::<ActionNode<A>>()
            + self.particles.bytes()
            + self.outside_bytes
    }

    /// Whether `extra` more bytes fit in the budget.
    #[inline]
    pub(crate) fn fits(&self, extra: usize) -> bool {
        self.used_bytes() + extra <= self.budget
    }

    /// The budget, in bytes.
    pub(crate) fn budget(&self) -> usize {
        self.budget
    }

    /// Whether the budget is spent: no more observation nodes are created.
    pub(crate) fn is_full(&self) -> bool {
        !self.fits(core::mem::size_of::<ObsNode>() + core::mem::size_of::<Link>())
    }

    /// The frontier leaf of a full tree (see [`Tree::child_or_insert`]).
    fn sink(&mut self) -> u32 {
        if self.sink == NONE {
            self.sink = self.obs_nodes.len() as u32;
            self.obs_nodes.push(ObsNode::NEW);
            self.links.push(Link::ROOT);
        }
        self.sink
    }

    /// Observation plus action nodes.
    pub(crate) fn len(&self) -> usize {
        self.obs_nodes.len() + self.action_nodes.len()
    }

    /// The action nodes of `h` as an index range.
    #[inline]
    pub(crate) fn actions_of(&self, h: u32) -> core::ops::Range<u32> {
        let n = &self.obs_nodes[h as usize];
        if n.first_action == NONE {
            0..0
        } else {
            n.first_action..n.first_action + n.n_actions
        }
    }

    /// Creates the action nodes of `h` (Algorithm 4 lines 2-4): one per
    /// legal action, preferred ones with the smart-initialisation prior.
    ///
    /// On a node that has actions already, the list becomes `legal`: an
    /// action in both keeps its statistics and subtree, the others are
    /// dropped (their nodes stay in the arena, unreachable, until the next
    /// re-root compacts it) and new ones start fresh.
    ///
    /// The budget: a fresh expansion whose action nodes do not fit does
    /// nothing, so `h` stays a leaf and the simulation that reached it rolls
    /// out from there (the caller's `!is_expanded()` branch), as POMCP does
    /// at any new leaf. The root is always expanded and re-expansions (the
    /// root's legal actions refreshed once per plan) always happen, so the
    /// planner can always choose among the right actions.
    pub(crate) fn expand(
        &mut self,
        h: u32,
        legal: &[A],
        preferred: &[A],
        prior_count: u32,
        prior_value: f64,
    ) {
        let first = self.action_nodes.len() as u32;
        // Fresh nodes (every expansion inside a simulation) skip the lookup.
        let re_expanding = self.obs_nodes[h as usize].is_expanded();
        let over_cap = !self.fits(legal.len() * core::mem::size_of::<ActionNode<A>>());
        if h == self.sink || (!re_expanding && h != ROOT && over_cap) {
            return;
        }
        for &a in legal {
            let old = if re_expanding {
                self.find_action(h, a)
            } else {
                None
            };
            let node = match old {
                Some(old) => self.action_nodes[old as usize].clone(),
                None => {
                    let p = preferred.contains(&a);
                    ActionNode {
                        action: a,
                        visits: if p { prior_count } else { 0 },
                        value: if p { prior_value } else { 0.0 },
                        prior_visits: if p { prior_count } else { 0 },
                        n_replay_differs: 0,
                        first_child: NONE,
                    }
                }
            };
            self.action_nodes.push(node);
        }
        let node = &mut self.obs_nodes[h as usize];
        node.first_action = first;
        node.n_actions = legal.len() as u32;
    }

    /// The action node of `h` for action `a`, if `h` has one.
    pub(crate) fn find_action(&self, h: u32, a: A) -> Option<u32> {
        self.actions_of(h)
            .find(|&i| self.action_nodes[i as usize].action == a)
    }

    /// The child of action node `ha` for observation id `obs_id`, if any.
    #[inline]
    pub(crate) fn find_child(&self, ha: u32, obs_id: u32) -> Option<u32> {
        let mut c = self.action_nodes[ha as usize].first_child;
        while c != NONE {
            let l = self.links[c as usize];
            if l.obs_id == obs_id {
                return Some(c);
            }
            c = l.next_sibling;
        }
        None
    }

    /// The observation children of action node `ha`, newest first.
    pub(crate) fn children(&self, ha: u32) -> impl Iterator<Item = u32> + '_ {
        let first = self.action_nodes[ha as usize].first_child;
        core::iter::successors((first != NONE).then_some(first), |&c| {
            let next = self.links[c as usize].next_sibling;
            (next != NONE).then_some(next)
        })
    }

    /// The interned observation on the edge into observation node `c`.
    pub(crate) fn obs_id(&self, c: u32) -> u32 {
        self.links[c as usize].obs_id
    }

    /// The child of `ha` for `obs_id`, created if missing. When the tree is
    /// full a missing child is not created: the shared frontier leaf is
    /// returned instead, which is never expanded, so the simulation rolls
    /// out from it and backs its return up through `ha` as usual (the
    /// leaf's own visit count means nothing).
    #[inline]
    pub(crate) fn child_or_insert(&mut self, ha: u32, obs_id: u32) -> u32 {
        if let Some(c) = self.find_child(ha, obs_id) {
            return c;
        }
        if self.is_full() {
            return self.sink();
        }
        let c = self.obs_nodes.len() as u32;
        self.obs_nodes.push(ObsNode::NEW);
        self.links.push(Link {
            obs_id,
            next_sibling: self.action_nodes[ha as usize].first_child,
        });
        self.action_nodes[ha as usize].first_child = c;
        c
    }

    /// Adds `s` to `B(h)` unless it holds `cap` particles already, or the
    /// set's growth would take the particles past half the memory budget or
    /// the tree past all of it (a full tree would otherwise go on filling
    /// its nodes' sets: an object-search particle is about 40 times a
    /// node), or `h` is the frontier leaf. Nodes visited early, near the root (the next roots), fill
    /// first; only a root's particles are ever read (after a re-root).
    #[inline]
    pub(crate) fn add_particle(&mut self, h: u32, s: &S, cap: usize) {
        self.add_particle_with(h, cap, || s.clone());
    }

    /// [`Self::add_particle`] for a state made only if it is kept (a replay
    /// settles a copy of its stored state first). Both paths count against
    /// the same cap: replays once pushed past it, and a rebuilt tree of a
    /// long budget outgrew its memory budget.
    #[inline]
    pub(crate) fn add_particle_with(&mut self, h: u32, cap: usize, make: impl FnOnce() -> S) {
        if h == self.sink {
            return;
        }
        if self.obs_nodes[h as usize].particles.len() >= cap {
            return;
        }
        let entry = ParticleArena::<S>::ENTRY_BYTES;
        if !self.fits(entry) || (!self.particles.has_room() && !self.grow_particles()) {
            return;
        }
        self.particles
            .push(&mut self.obs_nodes[h as usize].particles, make());
    }

    /// Grows the full particle arena (doubling, at least 64 entries) as far
    /// as half the budget for particles and the whole budget allow; `false`
    /// when not one more entry fits. Its capacity never passes half the
    /// budget, so neither can the particles in use.
    fn grow_particles(&mut self) -> bool {
        let entry = ParticleArena::<S>::ENTRY_BYTES;
        let free = (self.budget / 2)
            .saturating_sub(self.particles.capacity() * entry)
            .min(self.budget.saturating_sub(self.used_bytes()));
        let more = (free / entry).min(self.particles.capacity().max(64));
        if more > 0 {
            self.particles.grow(more);
        }
        more > 0
    }

    /// The particles `B(h)`, in the order simulations brought them.
    pub(crate) fn particles_of(&self, h: u32) -> impl Iterator<Item = &S> + '_ {
        self.particles.iter(&self.obs_nodes[h as usize].particles)
    }

    /// Monte Carlo backup of one simulation (Algorithm 4 lines 12-15):
    /// `path` holds `(h, ha, r)` from the root down, `leaf` the node where
    /// the simulation stopped (or `NONE` after a terminal step) with the
    /// value `leaf_value` estimated there. Fresh and replayed simulations
    /// share this function so that a replay reproduces values bit for bit
    /// (but for a terminal action valued by [`crate::Pomdp::terminal_reward`]:
    /// its reward is the mean over the node's particles at the time).
    pub(crate) fn backup(
        &mut self,
        path: &[(u32, u32, f64)],
        leaf: u32,
        leaf_value: f64,
        gamma: f64,
    ) {
        if leaf != NONE {
            self.obs_nodes[leaf as usize].visits += 1;
        }
        let mut ret = leaf_value;
        for &(h, ha, r) in path.iter().rev() {
            ret = r + gamma * ret;
            let an = &mut self.action_nodes[ha as usize];
            an.visits += 1;
            an.value += (ret - an.value) / f64::from(an.visits);
            self.obs_nodes[h as usize].visits += 1;
        }
    }

    /// Keeps only the subtree under `h`, which becomes the root (a
    /// re-root), compacting both arenas in place: a copy would hold the old
    /// and the new tree at once, twice the nodes at the moment memory is
    /// fullest. Every node was created after its parent, so the subtree's
    /// nodes keep their order and each moves down (never up); `h`, the
    /// first of them, lands at index 0. Particles move with their node.
    pub(crate) fn keep_subtree(&mut self, h: u32) {
        let (obs_map, act_map) = self.subtree_maps(h);
        debug_assert_eq!(
            obs_map[h as usize], ROOT,
            "a node older than the new root was kept"
        );
        compact(&mut self.obs_nodes, &obs_map, |n| {
            n.first_action = remap(&act_map, n.first_action);
        });
        compact(&mut self.links, &obs_map, |l| {
            l.next_sibling = remap(&obs_map, l.next_sibling);
        });
        compact(&mut self.action_nodes, &act_map, |an| {
            an.first_child = remap(&obs_map, an.first_child);
        });
        self.links[ROOT as usize] = Link::ROOT;
        self.sink = NONE;
        self.reverse_children();
        self.particles
            .keep_only(self.obs_nodes.iter_mut().map(|n| &mut n.particles));
    }

    /// New indices of the subtree under `h` (`NONE`: dropped), in arena
    /// order, for observation and action nodes.
    fn subtree_maps(&self, h: u32) -> (Vec<u32>, Vec<u32>) {
        let mut obs_map = vec![NONE; self.obs_nodes.len()];
        let mut act_map = vec![NONE; self.action_nodes.len()];
        let mut stack = vec![h];
        obs_map[h as usize] = 0;
        while let Some(o) = stack.pop() {
            for ha in self.actions_of(o) {
                act_map[ha as usize] = 0;
                for c in self.children(ha) {
                    obs_map[c as usize] = 0;
                    stack.push(c);
                }
            }
        }
        for map in [&mut obs_map, &mut act_map] {
            for (k, j) in map.iter_mut().filter(|j| **j != NONE).enumerate() {
                *j = k as u32;
            }
        }
        (obs_map, act_map)
    }

    /// Reverses every action node's list of children: the order a re-root
    /// by copying left (it prepended each copied child), kept so that ties
    /// between children (`advance_where`) and the order of their particles
    /// fall as in every measured run.
    fn reverse_children(&mut self) {
        for ha in 0..self.action_nodes.len() {
            let (mut prev, mut c) = (NONE, self.action_nodes[ha].first_child);
            while c != NONE {
                let next = self.links[c as usize].next_sibling;
                self.links[c as usize].next_sibling = prev;
                (prev, c) = (c, next);
            }
            self.action_nodes[ha].first_child = prev;
        }
    }
}

/// Moves every kept node of `nodes` to its new index under `map` (`NONE`:
/// dropped), fixing its links with `relink`, and drops the rest. New
/// indices are in arena order and never above the old ones, so at node `i`
/// the slot `map[i] <= i` holds a dropped node or one already moved: a swap
/// moves it out of the way.
pub(crate) fn compact<T>(nodes: &mut Vec<T>, map: &[u32], mut relink: impl FnMut(&mut T)) {
    let mut kept = 0;
    for (i, &j) in map.iter().enumerate() {
        if j == NONE {
            continue;
        }
        nodes.swap(i, j as usize);
        relink(&mut nodes[j as usize]);
        kept += 1;
    }
    nodes.truncate(kept);
}

/// `i`'s new index under `map`, `NONE` staying `NONE`.
#[inline]
pub(crate) fn remap(map: &[u32], i: u32) -> u32 {
    if i == NONE { NONE } else { map[i as usize] }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::size_of;

    #[test]
    fn the_direct_table_hands_out_the_hash_tables_ids() {
        // a stream with repeats, indices past the first ones, one index
        // beyond the direct table (hashed) and one without an index
        let stream: [(u16, Option<usize>); 9] = [
            (7, Some(7)),
            (3, Some(3)),
            (7, Some(7)),
            (2000, Some(2000)),
            (900, None),
            (3, Some(3)),
            (2000, Some(2000)),
            (0, Some(0)),
            (900, None),
        ];
        let mut hashed = ObsTable::default();
        let mut direct = ObsTable::default();
        for (o, index) in stream {
            assert_eq!(
                direct.intern_indexed(&o, index),
                hashed.intern(&o),
                "obs {o}"
            );
        }
        assert_eq!(direct.get(&2000), Some(2));
        assert_eq!(*direct.obs(3), 900);
        direct.clear();
        assert_eq!(
            direct.intern_indexed(&3, Some(3)),
            0,
            "a cleared table starts over"
        );
    }

    #[test]
    fn a_full_tree_creates_no_node_and_hands_out_the_frontier_leaf() {
        let obs = size_of::<ObsNode>() + size_of::<Link>();
        let act = size_of::<ActionNode<u8>>();
        let mut t: Tree<u8, u8> = Tree::new();
        t.set_budget(3 * obs + 3 * act);
        t.expand(ROOT, &[0, 1, 2], &[], 0, 0.0); // root + 3 action nodes
        let c0 = t.child_or_insert(0, 7);
        t.child_or_insert(1, 7);
        assert_eq!(
            (t.len(), t.is_full(), t.used_bytes()),
            (6, true, t.budget())
        );
        // Expanding a leaf would pass the cap: it stays a leaf (a rollout start).
        t.expand(c0, &[0, 1, 2], &[], 0, 0.0);
        assert!(!t.obs_nodes[c0 as usize].is_expanded());
        // A missing child is not created: the shared frontier leaf stands in.
        let sink = t.child_or_insert(2, 9);
        assert_eq!(t.child_or_insert(0, 8), sink);
        assert_eq!(t.find_child(2, 9), None);
        assert_eq!(t.len(), 7, "the budget's nodes plus the one frontier leaf");
        t.expand(sink, &[0, 1], &[], 0, 0.0);
        assert!(!t.obs_nodes[sink as usize].is_expanded());
        t.add_particle(sink, &5, 100);
        assert!(t.obs_nodes[sink as usize].particles.is_empty());
        assert_eq!(t.particles.capacity(), 0, "nothing was stored for it");
        // Backups through the frontier leaf update the path as usual.
        t.backup(&[(ROOT, 2, 1.0)], sink, 2.0, 0.5);
        assert_eq!(t.action_nodes[2].visits, 1);
        assert_eq!(t.action_nodes[2].value, 2.0);
        // The root's actions can always be refreshed.
        t.expand(ROOT, &[0, 1, 2, 3], &[], 0, 0.0);
        assert_eq!(t.actions_of(ROOT).len(), 4);
        // A re-root keeps the budget and drops the frontier leaf.
        t.keep_subtree(c0);
        assert_eq!((t.budget(), t.len()), (3 * obs + 3 * act, 1));
    }

    #[test]
    fn particles_kept_fill_at_most_half_the_budget() {
        // 1 KiB particles (1,028 B with their link), half of 20,000 B for
        // them: the arena holds 9 (9,252 B); a 10th would pass 10,000 B.
        let mut t: Tree<[u8; 1024], u8> = Tree::new();
        let entry = ParticleArena::<[u8; 1024]>::ENTRY_BYTES;
        assert_eq!(entry, 1028);
        t.set_budget(20_000);
        t.expand(ROOT, &[0], &[], 0, 0.0);
        let c = t.child_or_insert(0, 1);
        for _ in 0..50 {
            t.add_particle(c, &[0; 1024], 1000);
        }
        assert_eq!(t.obs_nodes[c as usize].particles.len(), 9);
        assert_eq!(t.particles.bytes(), 9 * entry);
        // A re-root counts what the subtree holds.
        t.add_particle(ROOT, &[1; 1024], 1000);
        assert_eq!(t.obs_nodes[ROOT as usize].particles.len(), 0);
        t.keep_subtree(c);
        assert_eq!(t.particles.bytes(), 9 * entry);
        t.add_particle(ROOT, &[0; 1024], 1000);
        assert_eq!(t.obs_nodes[0].particles.len(), 9);
        assert!(t.particles_of(ROOT).all(|s| s[0] == 0));
    }

    #[test]
    fn the_owners_tables_count_against_the_same_budget() {
        let mut t: Tree<u8, u8> = Tree::new();
        t.set_budget(10_000);
        t.expand(ROOT, &[0], &[], 0, 0.0);
        assert!(!t.is_full());
        t.outside_bytes = 10_000;
        assert!(t.is_full());
        assert_eq!(t.child_or_insert(0, 1), t.sink());
        t.add_particle(ROOT, &1, 1000);
        assert!(t.obs_nodes[ROOT as usize].particles.is_empty());
    }
}
