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
//! object), and the tree's detection model sees those cells from there
//! again, whatever the sight model says of the pipeline's estimated box
//! (which can be wrong both ways). The record is the latest frame's: the same view gives the
//! same frame up to the base's localisation error. It holds only while the
//! occluders are those of the real frames: a particle that removed an object
//! the real world still has falls back to the sight model, and a real
//! removal forgets every record.
//!
//! The records also say which cells of an object some view can still
//! deliver ([`Delivered::counted`]): the declaring rule counts only those
//! when [`crate::SearchParams::deliverable_cells`] is set, so that a cell no
//! view shows cannot keep a well-seen target undeclarable.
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
    /// Per object, the cells some view can still deliver
    /// ([`crate::SearchParams::deliverable_cells`]); [`ANY`] until set.
    counted: Box<[AtomicU8]>,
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
            counted: (0..MAX_OBJECTS).map(|_| AtomicU8::new(ANY)).collect(),
            real_active: AtomicU64::new(0),
            epoch: AtomicU64::new(0),
        }
    }

    /// The cells of object `i` that the pipeline last delivered from
    /// configuration `cfg`, when there is such a record and it applies: the
    /// particle's non-removed objects `active` hold every one the real
    /// frames had. `None`: the sight model's cells stand. The record
    /// replaces the sight model's cells rather than only limiting them: the
    /// sight model judges the pipeline's estimated box, which a view from one
    /// side makes thin and may sink into the furniture behind it, so that
    /// it can say "nothing" of a view the object was reported from
    /// (one_side's mill: 7 cells delivered from one view, 0 predicted from
    /// every view).
    #[inline]
    pub fn recorded(&self, i: usize, cfg: usize, active: u64) -> Option<u8> {
        if self.real_active.load(Relaxed) & !active != 0 {
            return None;
        }
        let m = self.slot(i, cfg)?.load(Relaxed);
        (m != ANY).then_some(m)
    }

    /// What object `i` shows from `cfg`: [`Self::recorded`], or `seen`,
    /// the sight model's cells.
    #[inline]
    pub fn shown(&self, i: usize, cfg: usize, active: u64, seen: impl FnOnce() -> u8) -> u8 {
        self.recorded(i, cfg, active).unwrap_or_else(seen)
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
            self.counted.iter().for_each(|m| m.store(ANY, Relaxed));
            self.epoch.fetch_add(1, Relaxed);
        }
    }

    /// The cells of object `i` that its declaring rule counts, as
    /// [`Self::set_counted`] last set them (all 8 until then).
    #[inline]
    pub fn counted(&self, i: usize) -> u8 {
        self.counted.get(i).map_or(ANY, |m| m.load(Relaxed))
    }

    /// Sets [`Self::counted`] of object `i`: the cells some configuration
    /// can still deliver, the union over configurations of what each shows
    /// ([`Self::shown`]: the record, or the sight model's `sight_cells(cfg)`,
    /// with the real frames' objects occluding); all 8 where that is fewer
    /// than [`crate::params::MIN_COUNTED_CELLS`]
    /// ([`crate::params::counted_or_all`]), so that every reader gets the
    /// mask the rule uses.
    pub fn set_counted(&self, i: usize, sight_cells: impl Fn(usize) -> u8) {
        let Some(slot) = self.counted.get(i) else {
            return;
        };
        let active = self.real_active.load(Relaxed);
        let mask = (0..self.n_views).fold(0u8, |m, cfg| {
            m | self.shown(i, cfg, active, || sight_cells(cfg))
        });
        slot.store(crate::params::counted_or_all(mask), Relaxed);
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
        let sight = || 0b1111_0000;
        assert_eq!(d.shown(1, 4, 0b111, sight), 0b1111_0000, "no record");
        d.record(1, 4, 0);
        d.record(2, 4, 0b0011_0000);
        d.record(0, 4, 0b0000_0111);
        assert_eq!(d.shown(1, 4, 0b111, sight), 0, "never reported from there");
        assert_eq!(d.shown(2, 4, 0b111, sight), 0b0011_0000);
        assert_eq!(
            d.shown(0, 4, 0b111, sight),
            0b0000_0111,
            "reported cells the sight model misses"
        );
        assert_eq!(d.shown(1, 5, 0b111, sight), 0b1111_0000, "another view");
        assert_eq!(
            d.shown(1, 4, 0b110, sight),
            0b1111_0000,
            "a particle that removed object 0, which the real world has, trusts the sight model"
        );
        assert_eq!(
            d.shown(1, 4, 0b1111, sight),
            0,
            "a new object changes nothing"
        );
        let e = d.epoch();
        d.set_real_active(0b1111);
        assert_eq!(d.epoch(), e, "a discovery forgets nothing");
        d.set_real_active(0b1011);
        assert!(d.epoch() > e);
        assert_eq!(
            d.shown(1, 4, 0b1011, sight),
            0b1111_0000,
            "a real removal forgets"
        );
    }

    #[test]
    fn counted_cells_are_what_some_view_still_delivers() {
        let d = Delivered::new(3);
        d.set_real_active(0b11);
        assert_eq!(d.counted(0), ANY, "nothing set: every cell counts");
        // The sight model: view 0 shows cells 0-3, view 1 cells 2-5, view 2 none.
        let sight = |cfg: usize| [0b0000_1111u8, 0b0011_1100, 0][cfg];
        // Each step records what a frame from `cfg` delivered, then refreshes.
        // (a frame from view `.0` delivered cells `.1`, or none; then the mask)
        type Step = (Option<(usize, u8)>, u8, &'static str);
        let steps: [Step; 4] = [
            (None, 0b0011_1111, "no record: the sight model's"),
            (
                Some((1, 0b0000_1100)),
                0b0000_1111,
                "view 1 never showed cells 4 and 5",
            ),
            (
                Some((0, 0)),
                ANY,
                "2 cells left, fewer than MIN_COUNTED_CELLS: all 8",
            ),
            (
                Some((2, 0b1000_0001)),
                0b1000_1101,
                "view 2 delivered what the sight model denies",
            ),
        ];
        for (rec, want, why) in steps {
            if let Some((cfg, cells)) = rec {
                d.record(0, cfg, cells);
            }
            d.set_counted(0, sight);
            assert_eq!(d.counted(0), want, "{why}");
        }
        assert_eq!(d.counted(1), ANY, "another object");
        d.set_real_active(0b01);
        assert_eq!(d.counted(0), ANY, "a real removal forgets");
        d.set_counted(MAX_OBJECTS, sight);
        assert_eq!(d.counted(MAX_OBJECTS), ANY);
    }

    #[test]
    fn out_of_range_indices_are_ignored() {
        let d = Delivered::new(3);
        d.record(MAX_OBJECTS, 0, 0);
        d.record(0, 3, 0);
        assert_eq!(d.epoch(), 0);
        assert_eq!(d.shown(MAX_OBJECTS, 0, 0, || 0b1), 0b1);
        assert_eq!(d.shown(0, 3, 0, || 0b1), 0b1);
    }
}
