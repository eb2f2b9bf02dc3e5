//! The view-seeking rollout policy (issue 12, "no wasted steps").
//!
//! With the `n_odds` rule every target cell must be seen about twice before a
//! declare is legal, so uniformly random rollouts almost never reach `R_max`:
//! values beyond the tree are flat and the planner cannot tell a useful view
//! from a useless one. This policy knows where the particle's target can be
//! seen from: it looks the target box up in a table of every configuration's
//! seen-cell mask, drives the robot towards the configuration that sees the
//! most cells still below `C_t`, and, when every view of the target is
//! blocked, removes a graspable occluder whose removal opens one. It uses the
//! particle's hidden target, as QMDP-style rollouts do; the tree above it
//! still plans over the real uncertainty.
//!
//! The table is filled lazily and memoised: the guess stands on one of a
//! finite set of grid cells and detected boxes are shared by a node's
//! particles, so a plan call meets few distinct (target box, occluders)
//! pairs, and a table lookup costs a hash and a scan where the brute-force
//! choice costs a visibility query per configuration.

use std::sync::{Arc, Mutex};

use rand::{Rng, RngExt};
use rustc_hash::FxHashMap;

use crate::delivered::Delivered;
use crate::problem::Sight;
use crate::state::{Action, RobotConf, SearchState, Target};
use world::OBox;

/// Entries kept before the memo is dropped and refilled (bounds memory at a
/// few MB whatever the episode length).
const MAX_ENTRIES: usize = 20_000;

/// Chance that a rollout step takes a uniformly random move instead of the
/// seeking one, so that rollouts still explore views the table ranks low.
pub(crate) const EXPLORE: f32 = 0.25;

/// Configurations that see some cell of one target box, with their masks.
type Views = Arc<[(u16, u8)]>;

/// The memoised table of seen-cell masks per (target box, occluders).
#[derive(Default)]
pub struct ViewTable {
    memo: Mutex<FxHashMap<u64, Views>>,
}

impl ViewTable {
    /// The configurations that see `target` (cell mask non-empty) with the
    /// objects in `active` occluding; `skip` is the target's own index.
    fn views(
        &self,
        sight: &Sight,
        delivered: Option<&Delivered>,
        target: &OBox,
        boxes: &[OBox],
        active: u64,
        skip: usize,
    ) -> Views {
        let key = key_of(target, boxes, active, delivered.map(Delivered::epoch));
        if let Some(v) = self.memo.lock().ok().and_then(|m| m.get(&key).cloned()) {
            return v;
        }
        let v: Views = (0..sight.views.len())
            .filter_map(|c| {
                let m = || sight.cells(c, target, boxes, active, skip);
                let m = delivered.map_or_else(m, |d| d.shown(skip, c, active, m));
                (m != 0).then_some((c as u16, m))
            })
            .collect();
        if let Ok(mut m) = self.memo.lock() {
            if m.len() >= MAX_ENTRIES {
                m.clear();
            }
            m.insert(key, v.clone());
        }
        v
    }
}

/// A hash of everything a mask table depends on: the target box, the boxes
/// that occlude it and the delivered-cells records' epoch. Two keys that
/// collide would only mislead a rollout.
fn key_of(target: &OBox, boxes: &[OBox], active: u64, epoch: Option<u64>) -> u64 {
    let mut h = rustc_hash::FxHasher::default();
    use std::hash::Hasher;
    let mut put = |b: &OBox| {
        for v in [
            b.center.x, b.center.y, b.center.z, b.yaw, b.half.x, b.half.y, b.half.z,
        ] {
            h.write_u32(v.to_bits());
        }
    };
    put(target);
    for (i, b) in boxes.iter().enumerate() {
        if active & (1 << i) != 0 {
            put(b);
        }
    }
    h.write_u64(active);
    if let Some(e) = epoch {
        h.write_u64(e);
    }
    h.finish()
}

/// Dimensions of the configuration table (world's `config_index` order).
#[derive(Clone, Copy)]
pub struct Dims {
    pub lifts: u8,
    pub heads: u8,
}

impl Dims {
    pub(crate) fn conf(self, c: u16) -> RobotConf {
        let c = c as usize;
        let (h, l) = (self.heads as usize, self.lifts as usize);
        RobotConf {
            waypoint: (c / (h * l)) as u8,
            lift: ((c / h) % l) as u8,
            head: (c % h) as u8,
        }
    }
}

/// The particle's target box, its still-needed cells (log-odds below
/// `c_t`, among those the declaring rule counts) and its own index for
/// occlusion; `None` without a target.
fn target_of(s: &SearchState, c_t: f32, counted: Option<&Delivered>) -> Option<(OBox, u8, usize)> {
    let n = s.n as usize;
    let (b, lo, skip) = match s.target {
        Target::Guess if s.has_guess => (s.guess_box, &s.guess.log_odds, usize::MAX),
        Target::Object(i) if (i as usize) < n && !s.objects[i as usize].removed => (
            s.boxes[i as usize],
            &s.objects[i as usize].log_odds,
            i as usize,
        ),
        _ => return None,
    };
    let counted = counted.map_or(u8::MAX, |d| d.counted(skip));
    Some((b, needed_cells(lo, c_t) & counted, skip))
}

/// The cells whose log-odds are still below `c_t`, as an 8-cell mask: what a
/// view must show for the declaring rule to come closer.
pub(crate) fn needed_cells(log_odds: &[f32; 8], c_t: f32) -> u8 {
    log_odds
        .iter()
        .enumerate()
        .filter(|(_, l)| **l < c_t)
        .fold(0u8, |m, (c, _)| m | (1 << c))
}

/// The first move on the way from `from` to `to`: base, then lift, then
/// head; at `to` already, look again (the current head preset).
pub(crate) fn step_towards(from: RobotConf, to: RobotConf) -> Action {
    if from.waypoint != to.waypoint {
        Action::MoveBase(to.waypoint)
    } else if from.lift != to.lift {
        Action::MoveLift(to.lift)
    } else {
        Action::MoveHead(to.head)
    }
}

/// Moves still needed to reach `to` from `from`.
fn distance(from: RobotConf, to: RobotConf) -> u32 {
    u32::from(from.waypoint != to.waypoint)
        + u32::from(from.lift != to.lift)
        + u32::from(from.head != to.head)
}

/// The best view of `needed` cells: most new cells, then fewest moves away.
fn best_view(views: &[(u16, u8)], needed: u8, dims: Dims, from: RobotConf) -> Option<RobotConf> {
    views
        .iter()
        .filter(|(_, m)| m & needed != 0)
        .map(|&(c, m)| (dims.conf(c), (m & needed).count_ones()))
        .max_by_key(|&(conf, gain)| (gain, std::cmp::Reverse(distance(from, conf))))
        .map(|(conf, _)| conf)
}

/// What the seeking policy needs of the problem.
pub struct Seeker<'a> {
    pub sight: &'a Sight,
    /// The delivered-cells records the tree reads, if any.
    pub delivered: Option<&'a Delivered>,
    /// The records of the cells each object's declaring rule counts, if
    /// they apply ([`crate::SearchParams::deliverable_cells`]).
    pub counted: Option<&'a Delivered>,
    pub table: &'a ViewTable,
    pub dims: Dims,
    pub c_t: f32,
}

impl Seeker<'_> {
    /// One seeking step (no declare: the caller declares first when the rule
    /// holds). `None` when the target cannot be seen even after one removal:
    /// the caller then moves at random.
    pub fn action<R: Rng + ?Sized>(&self, s: &SearchState, rng: &mut R) -> Option<Action> {
        self.seek(s, true, rng)
    }

    /// The removal half of [`Self::action`] alone: `None` unless every
    /// view of the particle's still-needed target cells is blocked, then the
    /// occluder removal (or the approach to it) that opens one.
    pub fn unblock<R: Rng + ?Sized>(&self, s: &SearchState, rng: &mut R) -> Option<Action> {
        self.seek(s, false, rng)
    }

    /// [`Self::action`], driving to the best view only when `drive` is set.
    fn seek<R: Rng + ?Sized>(&self, s: &SearchState, drive: bool, rng: &mut R) -> Option<Action> {
        if rng.random::<f32>() < EXPLORE {
            return None;
        }
        let (tbox, needed, skip) = target_of(s, self.c_t, self.counted)?;
        if needed == 0 {
            return None;
        }
        let n = s.n as usize;
        let views = self.table.views(
            self.sight,
            self.delivered,
            &tbox,
            &s.boxes[..n],
            s.active_mask(),
            skip,
        );
        if let Some(to) = best_view(&views, needed, self.dims, s.conf) {
            return drive.then(|| step_towards(s.conf, to));
        }
        self.open_a_view(s, &tbox, needed, skip)
    }

    /// Every view is blocked: the first graspable, movable occluder whose
    /// removal opens a view of a needed cell, approached or removed.
    fn open_a_view(&self, s: &SearchState, tbox: &OBox, needed: u8, skip: usize) -> Option<Action> {
        let n = s.n as usize;
        let active = s.active_mask();
        let base = 1u64 << s.conf.waypoint;
        (0..n)
            .filter(|&j| j != skip && active & (1 << j) != 0)
            .filter(|&j| s.objects[j].movable && s.objects[j].grasp_from != 0)
            .find_map(|j| {
                let opened = self.table.views(
                    self.sight,
                    self.delivered,
                    tbox,
                    &s.boxes[..n],
                    active & !(1 << j),
                    skip,
                );
                best_view(&opened, needed, self.dims, s.conf)?;
                let o = &s.objects[j];
                if o.grasp_from & base != 0 && s.grasp_failed_here & (1 << j) == 0 {
                    Some(Action::RemoveObject(j as u8))
                } else {
                    let w = (0..64u8)
                        .find(|&w| o.grasp_from & (1 << w) != 0 && w != s.conf.waypoint)?;
                    Some(Action::MoveBase(w))
                }
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_go_base_then_lift_then_head() {
        let a = RobotConf {
            waypoint: 1,
            lift: 0,
            head: 3,
        };
        let b = RobotConf {
            waypoint: 2,
            lift: 1,
            head: 5,
        };
        assert_eq!(step_towards(a, b), Action::MoveBase(2));
        let a2 = RobotConf { waypoint: 2, ..a };
        assert_eq!(step_towards(a2, b), Action::MoveLift(1));
        let a3 = RobotConf { lift: 1, ..a2 };
        assert_eq!(step_towards(a3, b), Action::MoveHead(5));
        assert_eq!(step_towards(b, b), Action::MoveHead(5), "look again");
        assert_eq!(distance(a, b), 3);
    }

    #[test]
    fn the_best_view_sees_most_needed_cells_then_is_nearest() {
        let dims = Dims { lifts: 3, heads: 9 };
        let from = dims.conf(0);
        // config 40 sees cells 0-3, config 1 sees 0-1, config 100 sees 4-7.
        let views = [(40u16, 0x0F), (1, 0x03), (100, 0xF0)];
        assert_eq!(best_view(&views, 0x0F, dims, from), Some(dims.conf(40)));
        assert_eq!(
            best_view(&views, 0x03, dims, from),
            Some(dims.conf(1)),
            "same gain, nearer"
        );
        assert_eq!(best_view(&views, 0xF0, dims, from), Some(dims.conf(100)));
        assert_eq!(best_view(&views, 0x00, dims, from), None);
        let c = dims.conf(40);
        assert_eq!(
            (c.waypoint, c.lift, c.head),
            (1, 1, 4),
            "40 = (1 * 3 + 1) * 9 + 4"
        );
    }
}
