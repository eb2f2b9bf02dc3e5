//! Re-rooting on a partially known observation.
//!
//! Some problems branch on observation parts that the real world never
//! reports (object search's guessed target object: simulated observations say
//! whether the guess was seen, real ones cannot). After the real step such a
//! problem re-roots on every child whose observation agrees with the real one
//! where the real one says something.

use crate::model::Pomdp;
use crate::planner::Planner;
use crate::tree::{NONE, ROOT};

impl<P: Pomdp> Planner<P> {
    /// Re-roots every tree after the real action `a` on the most visited
    /// child `(a, o)` with `matches(o)`, and returns the particles of *all*
    /// matching children over all trees (they all agree with the real
    /// observation). `None` when no tree holds a matching child (the trees
    /// then start fresh).
    pub fn advance_where(
        &mut self,
        a: P::Action,
        matches: impl Fn(&P::Obs) -> bool,
    ) -> Option<Vec<P::State>> {
        let mut particles = Vec::new();
        let mut best_per_tree = Vec::with_capacity(self.trees.len());
        for t in &self.trees {
            let mut best: Option<(u32, P::Obs)> = None;
            if let Some(ha) = t.tree.find_action(ROOT, a) {
                let mut c = t.tree.action_nodes[ha as usize].first_child;
                while c != NONE {
                    let node = &t.tree.obs_nodes[c as usize];
                    let o = t.table.obs(node.obs_id);
                    if matches(o) {
                        particles.extend_from_slice(&node.particles);
                        if best.as_ref().is_none_or(|(v, _)| node.visits > *v) {
                            best = Some((node.visits, o.clone()));
                        }
                    }
                    c = node.next_sibling;
                }
            }
            best_per_tree.push(best.map(|(_, o)| o));
        }
        let p = self.problem().clone();
        let mut any = false;
        for (t, best) in self.trees.iter_mut().zip(best_per_tree) {
            match best {
                Some(o) => any |= t.reroot(&*p, a, &o),
                None => t.clear(),
            }
        }
        any.then_some(particles)
    }
}
