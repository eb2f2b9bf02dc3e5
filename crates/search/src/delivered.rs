//! What the perception pipeline really delivered from each view: the
//! planner's sight model corrected by the real history (issue 13, item 3).
//!
//! The sight model ([`crate::Sight`]) says which of an object's 8 cells a
//! configuration's view shows; the oracle reports exactly those, but the
//! point-cloud pipeline misses partly hidden objects (a view predicted to
//! show 3-4 cells of the target reports it 50-72 % of the time, and some
//! views never do: docs/results.md, "Sensor model"). Without a correction
//! the tree keeps expecting evidence from such a view, and the seeking
//! rollouts drive the robot back to it step after step (graspable_target's
//! mug: two cells only ever "seen" from views that never reported it).
//!
//! So each real frame records, per known object, the cells the pipeline
//! reported from that configuration (none when it did not report the
//! object), and the tree's detection model sees at most those cells from
//! there again. The record is the latest frame's: the same view gives the
//! same frame up to the base's localisation error. It holds only while the
//! occluders are those of the real frames: a particle that removed an object
//! the real world still has falls back to the sight model, and a real
//! removal forgets every record.
//!
//! The table is written between planning steps and read by the tree (from
//! every planning thread), hence relaxed atomics: the reads cost a plain
//! load, and a plan call never sees a write.

use std::sync::atomic::{AtomicU8, AtomicU64, Ordering::Relaxed};

use crate::state::MAX_OBJECTS;

/// Fewest cells a view must show of an object, by the sight model, for a
/// frame from it without a report of the object to count as a miss
/// ([`crate::SearchParams::miss_likelihood`]): the pipeline reports 85-96 %
/// of the objects that views of 5 or more predicted cells show (tuning
/// scenes' tours, docs/results.md "Sensor model"), fewer below.
pub const MISS_CELLS: u32 = 5;

/// No record: the sight model's cells stand.
const ANY: u8 = u8::MAX;

/// Per (object, configuration) the cells the pipeline last delivered.
pub struct Delivered {
    n_views: usize,
    masks: Box<[AtomicU8]>,
    /// The real frames' non-removed objects (bit per object index).
    real_active: AtomicU64,
    /// Bumped whenever a record changes, so memoised view tables that read
    /// the records ([`crate::seek::ViewTable`]) know when to recompute.
    epoch: AtomicU64,
}

impl Delivered {
    /// An empty table over `n_views` configurations.
    pub fn new(n_views: usize) -> Self {
        Self {
            n_views,
            masks: (0..n_views * MAX_OBJECTS)
                .map(|_| AtomicU8::new(ANY))
                .collect(),
            real_active: AtomicU64::new(0),
            epoch: AtomicU64::new(0),
        }
    }

    /// `seen`, the sight model's cells of object `i` from configuration
    /// `cfg`, limited to what the pipeline delivered there, unless the
    /// particle's non-removed objects `active` lack one the real frames had.
    #[inline]
    pub fn limit(&self, i: usize, cfg: usize, active: u64, seen: u8) -> u8 {
        if seen == 0 || self.real_active.load(Relaxed) & !active != 0 {
            return seen;
        }
        match self.slot(i, cfg) {
            Some(m) => seen & m.load(Relaxed),
            None => seen,
        }
    }

    /// Records that a real frame from `cfg` reported `cells` of object `i`
    /// (0: not reported).
    pub fn record(&self, i: usize, cfg: usize, cells: u8) {
        if let Some(m) = self.slot(i, cfg)
            && m.swap(cells, Relaxed) != cells
        {
            self.epoch.fetch_add(1, Relaxed);
        }
    }

    /// The real frames' non-removed objects; on a real removal (an object
    /// leaves `active`) every record is forgotten, since the removed object
    /// may have been what hid the others.
    pub fn set_real_active(&self, active: u64) {
        let before = self.real_active.swap(active, Relaxed);
        if before & !active != 0 {
            self.masks.iter().for_each(|m| m.store(ANY, Relaxed));
            self.epoch.fetch_add(1, Relaxed);
        }
    }

    /// Changes so far (see the field).
    pub fn epoch(&self) -> u64 {
        self.epoch.load(Relaxed)
    }

    fn slot(&self, i: usize, cfg: usize) -> Option<&AtomicU8> {
        if i >= MAX_OBJECTS || cfg >= self.n_views {
            return None;
        }
        self.masks.get(i * self.n_views + cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_that_reported_nothing_shows_nothing_until_an_occluder_goes() {
        let d = Delivered::new(10);
        d.set_real_active(0b111);
        assert_eq!(d.limit(1, 4, 0b111, 0b1111_0000), 0b1111_0000, "no record");
        d.record(1, 4, 0);
        d.record(2, 4, 0b0011_0000);
        assert_eq!(
            d.limit(1, 4, 0b111, 0b1111_0000),
            0,
            "never reported from there"
        );
        assert_eq!(d.limit(2, 4, 0b111, 0b1111_0000), 0b0011_0000);
        assert_eq!(
            d.limit(1, 5, 0b111, 0b1111_0000),
            0b1111_0000,
            "another view"
        );
        assert_eq!(
            d.limit(1, 4, 0b110, 0b1111_0000),
            0b1111_0000,
            "a particle that removed object 0, which the real world has, trusts the sight model"
        );
        assert_eq!(
            d.limit(1, 4, 0b1111, 0b1111_0000),
            0,
            "a new object changes nothing"
        );
        let e = d.epoch();
        d.set_real_active(0b1111);
        assert_eq!(d.epoch(), e, "a discovery forgets nothing");
        d.set_real_active(0b1011);
        assert!(d.epoch() > e);
        assert_eq!(
            d.limit(1, 4, 0b1011, 0b1111_0000),
            0b1111_0000,
            "a real removal forgets"
        );
    }

    #[test]
    fn out_of_range_indices_are_ignored() {
        let d = Delivered::new(3);
        d.record(MAX_OBJECTS, 0, 0);
        d.record(0, 3, 0);
        assert_eq!(d.epoch(), 0);
        assert_eq!(d.limit(MAX_OBJECTS, 0, 0, 0b1), 0b1);
        assert_eq!(d.limit(0, 3, 0, 0b1), 0b1);
    }
}
