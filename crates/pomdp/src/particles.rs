//! The particle sets `B(h)` of every node of a tree, in one arena.
//!
//! A node's set is a linked list of entries of one `Vec`, in the order the
//! simulations brought them (the order a re-rooted belief and a terminal
//! action's sampled value read them). One arena instead of a `Vec` per
//! node: no allocation per node (a tenth of the tree's time on Tag went to
//! `malloc` and `free` of node sets), a smaller node, and one block of
//! memory whose growth the tree's budget controls to the entry.

use crate::tree::NONE;

/// One node's `B(h)`: its first and last entries and how many there are.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ParticleList {
    head: u32,
    tail: u32,
    len: u32,
}

impl ParticleList {
    /// No particles.
    pub(crate) const EMPTY: Self = Self {
        head: NONE,
        tail: NONE,
        len: 0,
    };

    /// Number of particles.
    #[inline]
    pub(crate) fn len(&self) -> usize {
        self.len as usize
    }

    /// Whether the set is empty.
    #[cfg(test)]
    pub(crate) fn is_empty(&self) -> bool {
        self.len == 0
    }
}

#[derive(Clone, Debug)]
struct Entry<S> {
    state: S,
    /// The next entry of the same set; `NONE` at its end.
    next: u32,
}

/// The entries of all sets of one tree.
#[derive(Clone, Debug)]
pub(crate) struct ParticleArena<S> {
    entries: Vec<Entry<S>>,
}

impl<S> Default for ParticleArena<S> {
    fn default() -> Self {
        Self {
            entries: Vec::new(),
        }
    }
}

impl<S: Clone> ParticleArena<S> {
    /// Bytes one particle takes in the arena.
    pub(crate) const ENTRY_BYTES: usize = core::mem::size_of::<Entry<S>>();

    /// Bytes in use. The capacity beyond them is reserved address space
    /// that no page of has been touched (a grown `Vec` of this size is
    /// remapped, not copied): resident memory is what is in use.
    pub(crate) fn bytes(&self) -> usize {
        self.entries.len() * Self::ENTRY_BYTES
    }

    /// Whether a push needs no allocation.
    #[inline]
    pub(crate) fn has_room(&self) -> bool {
        self.entries.len() < self.entries.capacity()
    }

    /// Entries there is room for without growing.
    pub(crate) fn capacity(&self) -> usize {
        self.entries.capacity()
    }

    /// Makes room for exactly `more` entries beyond the capacity (the
    /// caller sizes the growth to its budget).
    pub(crate) fn grow(&mut self, more: usize) {
        let extra = self.entries.capacity() - self.entries.len() + more;
        self.entries.reserve_exact(extra);
    }

    /// Drops every set, keeping the capacity.
    pub(crate) fn clear(&mut self) {
        self.entries.clear();
    }

    /// Appends `s` to `list` (the caller checked [`Self::has_room`] or
    /// accepts an allocation).
    #[inline]
    pub(crate) fn push(&mut self, list: &mut ParticleList, s: S) {
        let i = self.entries.len() as u32;
        self.entries.push(Entry {
            state: s,
            next: NONE,
        });
        if list.tail == NONE {
            list.head = i;
        } else {
            self.entries[list.tail as usize].next = i;
        }
        list.tail = i;
        list.len += 1;
    }

    /// The particles of `list`, in the order they were pushed.
    pub(crate) fn iter<'a>(&'a self, list: &ParticleList) -> impl Iterator<Item = &'a S> + 'a {
        let mut at = list.head;
        (0..list.len).map(move |_| {
            let e = &self.entries[at as usize];
            at = e.next;
            &e.state
        })
    }

    /// Keeps only the sets `lists` (a re-root's surviving nodes), compacting
    /// the arena in place and rewriting each list's links: entries keep
    /// their order, so every set reads as before. The capacity shrinks to
    /// what is kept, so the budget counts only the survivors.
    pub(crate) fn keep_only<'a>(&mut self, lists: impl Iterator<Item = &'a mut ParticleList>) {
        let mut map = vec![NONE; self.entries.len()];
        let mut lists: Vec<&mut ParticleList> = lists.collect();
        for list in &lists {
            let mut at = list.head;
            for _ in 0..list.len {
                map[at as usize] = 0;
                at = self.entries[at as usize].next;
            }
        }
        for (k, j) in map.iter_mut().filter(|j| **j != NONE).enumerate() {
            *j = k as u32;
        }
        crate::tree::compact(&mut self.entries, &map, |e| {
            e.next = crate::tree::remap(&map, e.next);
        });
        for list in &mut lists {
            list.head = crate::tree::remap(&map, list.head);
            list.tail = crate::tree::remap(&map, list.tail);
        }
        self.entries.shrink_to_fit();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(a: &ParticleArena<u32>, l: &ParticleList) -> Vec<u32> {
        a.iter(l).copied().collect()
    }

    #[test]
    fn interleaved_sets_read_back_in_push_order_and_survive_compaction() {
        let mut a = ParticleArena::default();
        let mut l = [ParticleList::EMPTY; 3];
        for k in 0..30u32 {
            a.push(&mut l[(k % 3) as usize], k);
        }
        assert_eq!(
            collect(&a, &l[1]),
            (0..10).map(|k| 3 * k + 1).collect::<Vec<_>>()
        );
        let [first, _, last] = &mut l;
        a.keep_only([first, last].into_iter());
        assert_eq!(a.capacity(), 20, "only the survivors are held");
        assert_eq!(
            collect(&a, &l[0]),
            (0..10).map(|k| 3 * k).collect::<Vec<_>>()
        );
        assert_eq!(
            collect(&a, &l[2]),
            (0..10).map(|k| 3 * k + 2).collect::<Vec<_>>()
        );
        // The compacted sets go on growing at their ends.
        a.push(&mut l[0], 99);
        assert_eq!(collect(&a, &l[0]).last(), Some(&99));
        assert_eq!(l[0].len(), 11);
    }
}
