//! Algorithm 7, line 8: data association across frames and the per-frame
//! seen-cell masks.
//!
//! Known objects keep a stable id (index in discovery order). Each frame's
//! cluster boxes are matched to them by 3D IoU (centre distance for tiny
//! boxes, whose IoU is too sensitive to a voxel of noise), greedily, best
//! first; unmatched boxes become new objects. A matched object's box is
//! replaced by the new estimate (the fused cloud only grows, so the latest
//! box is the refined one), with its yaw re-expressed in the old box's
//! quarter-turn so that its octants keep their meaning.

use std::f32::consts::FRAC_PI_2;

use nalgebra::{Point3, Vector3};
use world::OBox;

use crate::obb::{box_iou, inside_share, smaller_inside_share, wrap_pi};

/// Association parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct AssociationConfig {
    /// Least IoU for a match.
    pub min_iou: f32,
    /// Or: least share of the smaller box inside the larger one.
    pub min_containment: f32,
    /// Boxes smaller than this volume (m^3) are matched by centre distance.
    pub tiny_volume: f32,
    /// Largest centre distance of a tiny-box match (m).
    pub max_center_distance: f32,
    /// Points within this of a box face lie on its face patches (m; capped at the half extent).
    pub face_tolerance: f32,
    /// Points needed on an octant's patches for it to count as seen. One:
    /// the planner predicts a cell seen when any of a few sample points of its
    /// patches is visible (`world::visibility::visible_cells`), and a patch
    /// seen at a grazing angle or past an occluder gives only a point or two;
    /// with more, cells the planner predicted seen went unreported and it
    /// repeated views it expected to complete a target's cells (see
    /// docs/results.md, "Sensor model").
    pub min_cell_points: usize,
    /// Margin by which boxes are grown when collecting their frame points (m).
    pub box_margin: f32,
    /// A known object this thin (its smallest full extent, m) that lies
    /// mostly inside a bigger box matched in a later frame is a sliver of
    /// that object tracked on its own ([`ObjectTracker::absorb_slivers`]).
    pub sliver_thickness: f32,
    /// Whether a known object of any thickness that lies mostly inside a
    /// bigger box matched in a later frame, and does not look like the
    /// target (score below 0.5), is absorbed too
    /// ([`ObjectTracker::absorb_slivers`]). Off: level with it on the
    /// tuning scenes and on the built-in ones (docs/results.md, "What the
    /// gap to the oracle is made of"); `gpomcp eval ... --absorb-contained`.
    pub absorb_contained: bool,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            min_iou: 0.2,
            min_containment: 0.6,
            tiny_volume: 0.06 * 0.06 * 0.06,
            max_center_distance: 0.05,
            face_tolerance: 0.02,
            min_cell_points: 1,
            box_margin: 0.015,
            sliver_thickness: 0.03,
            absorb_contained: false,
        }
    }
}

/// An object perception knows of.
#[derive(Clone, Debug, PartialEq)]
pub struct KnownObject {
    pub id: usize,
    pub obox: OBox,
    /// Frames the object was scored in.
    pub score_count: u32,
    /// Exponential moving average of the per-frame (calibrated) scores: what is reported.
    pub score_ema: f32,
    /// Most cluster points of a frame the object was scored in
    /// (`PipelineConfig::score_by_points`).
    pub score_points: usize,
    /// Move-ability: the mean of the per-frame estimates weighted by the
    /// cluster's point count (see [`KnownObject::add_move_ability`]).
    pub r_move: f32,
    /// Sum of the weights behind `r_move`.
    pub r_move_weight: f32,
    pub first_frame: u32,
    pub last_frame: u32,
    /// The box last reported when it differs from `obox` (a target-like
    /// object completed to the nominal size): new clusters match it too, so
    /// another part of the same object seen later (the top over an occluder
    /// after the side from across the room) keeps the object's id.
    pub completed: Option<OBox>,
    /// The object this one turned out to be a sliver of
    /// ([`ObjectTracker::absorb_slivers`]): no object of its own.
    pub absorbed_into: Option<usize>,
}

impl KnownObject {
    /// A new object first seen in `frame` with box `obox`, not yet scored.
    pub fn new(id: usize, obox: OBox, frame: u32) -> Self {
        Self {
            id,
            obox,
            score_count: 0,
            score_ema: 0.0,
            score_points: 0,
            r_move: 0.0,
            r_move_weight: 0.0,
            first_frame: frame,
            last_frame: frame,
            completed: None,
            absorbed_into: None,
        }
    }

    /// Adds one frame's raw detection score; `alpha` is the newest score's
    /// weight in the moving average (the first score is taken as it is).
    pub fn add_score(&mut self, s: f32, alpha: f32) {
        self.score_ema = if self.score_count == 0 {
            s
        } else {
            (1.0 - alpha) * self.score_ema + alpha * s
        };
        self.score_count += 1;
    }

    /// Adds one frame's move-ability estimate made from `points` cluster
    /// points. Per frame the estimate is a share of k grasp representatives
    /// of a partial cloud (a far view or a box inflated by noise gives 0 where
    /// the next gives 1); weighting by points lets the fuller views decide.
    pub fn add_move_ability(&mut self, r: f32, points: usize) {
        let w = points.max(1) as f32;
        self.r_move = (self.r_move * self.r_move_weight + r * w) / (self.r_move_weight + w);
        self.r_move_weight += w;
    }
}

/// The list of known objects and the matching rule.
#[derive(Clone, Debug, Default)]
pub struct ObjectTracker {
    pub objects: Vec<KnownObject>,
    pub cfg: AssociationConfig,
}

/// Result of associating one box.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Association {
    pub id: usize,
    pub is_new: bool,
}

impl ObjectTracker {
    pub fn new(cfg: AssociationConfig) -> Self {
        Self {
            objects: Vec::new(),
            cfg,
        }
    }

    /// Match quality in (0, 1], `None` when `a` and `b` cannot be the same object.
    fn affinity(&self, a: &OBox, b: &OBox) -> Option<f32> {
        if a.volume().min(b.volume()) < self.cfg.tiny_volume {
            let d = (a.center - b.center).norm();
            if d < self.cfg.max_center_distance {
                return Some(1.0 - d / self.cfg.max_center_distance);
            }
            // else: a sliver seen past an obstacle whose whole box, once the
            // obstacle is gone, centres farther away but contains it (below)
        }
        let iou = box_iou(a, b);
        if iou >= self.cfg.min_iou {
            return Some(iou);
        }
        // One box mostly inside the other: the same object seen from one side
        // first (a thin front slab) and from around it later (the whole box).
        // IoU is small there (0.1 for a 2 cm slab of a 20 cm deep box).
        let contained = smaller_inside_share(a, b, iou);
        if contained >= self.cfg.min_containment {
            return Some(self.cfg.min_iou * contained);
        }
        // Objects do not interpenetrate: a box whose centre lies inside the
        // other (grown by the box margin, for the slabs' noise) is the same
        // object (two perpendicular slabs of one can, seen from the side past
        // an obstacle and from the front once it is gone: IoU 0.2, half of
        // the smaller inside). Weakest of the rules.
        let m = self.cfg.box_margin;
        let inside = |x: &OBox, p: &Point3<f32>| {
            let l = x.to_local(p);
            l.x.abs() <= x.half.x + m && l.y.abs() <= x.half.y + m && l.z.abs() <= x.half.z + m
        };
        (inside(a, &b.center) || inside(b, &a.center)).then_some(0.5 * self.cfg.min_iou * contained)
    }

    /// Algorithm 7, line 8: ids for this frame's boxes (new objects appended),
    /// updating the matched objects' boxes.
    pub fn associate(&mut self, boxes: &[OBox], frame: u32) -> Vec<Association> {
        let mut pairs: Vec<(f32, usize, usize)> = Vec::new();
        for (i, b) in boxes.iter().enumerate() {
            for (j, o) in self.objects.iter().enumerate() {
                let completed = o.completed.and_then(|c| self.affinity(b, &c));
                let measured = self.affinity(b, &o.obox);
                if let Some(a) = measured.into_iter().chain(completed).reduce(f32::max) {
                    pairs.push((a, i, j));
                }
            }
        }
        pairs.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
        let mut out: Vec<Option<Association>> = vec![None; boxes.len()];
        let mut taken = vec![false; self.objects.len()];
        for (_, i, j) in pairs {
            if out[i].is_none() && !taken[j] {
                taken[j] = true;
                let o = &mut self.objects[j];
                o.obox = align_yaw(&boxes[i], &o.obox);
                o.last_frame = frame;
                out[i] = Some(Association {
                    id: o.id,
                    is_new: false,
                });
            }
        }
        out.iter()
            .enumerate()
            .map(|(i, a)| {
                a.unwrap_or_else(|| {
                    let id = self.objects.len();
                    self.objects.push(KnownObject::new(id, boxes[i], frame));
                    Association { id, is_new: true }
                })
            })
            .collect()
    }

    /// Known objects found, this frame, to be slivers of another: a thin box
    /// (below [`AssociationConfig::sliver_thickness`]), not matched this
    /// frame, lying mostly ([`AssociationConfig::min_containment`]) inside a
    /// bigger box that was. One view of an object can split into a face and
    /// the rest; once a fuller view merges them, the frame's one box matches
    /// one of the two and the other stays behind, never seen again, and the
    /// belief would keep it as a candidate target forever. Objects do not
    /// interpenetrate, so a thin box inside another is part of it. With
    /// [`AssociationConfig::absorb_contained`] an object of any thickness
    /// scored below 0.5 goes the same way (merged with a neighbour into one
    /// box). Each is returned once, as `(sliver id, id it is part of)`.
    pub fn absorb_slivers(&mut self, matched: &[Association]) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for k in 0..self.objects.len() {
            let o = &self.objects[k];
            let thin = 2.0 * o.obox.half.min() < self.cfg.sliver_thickness;
            // A thicker one inside a matched box was merged into it with a
            // neighbour or is part of it (tune_lab: a reagent bottle 3.5 cm
            // from a sample box, inside their merged box from the third
            // frame on): no view reports it on its own again, and one that
            // does not look like the target would stay a candidate the
            // belief can never rule out.
            let contained = self.cfg.absorb_contained && o.score_ema < 0.5;
            if !(thin || contained)
                || o.absorbed_into.is_some()
                || matched.iter().any(|a| a.id == k)
            {
                continue;
            }
            // A sliver that looks more like the target than its host is
            // another object standing close (a target boxed in by bigger ones).
            let host = matched.iter().map(|a| &self.objects[a.id]).find(|m| {
                m.absorbed_into.is_none()
                    && o.score_ema <= m.score_ema.max(0.5)
                    && m.obox.volume() > o.obox.volume()
                    && inside_share(&o.obox, &m.obox) >= self.cfg.min_containment
            });
            if let Some(m) = host.map(|m| m.id) {
                self.objects[k].absorbed_into = Some(m);
                out.push((k, m));
            }
        }
        out
    }
}

/// `b` re-expressed with the yaw (among `b.yaw + k pi/2`, half extents
/// swapped accordingly) closest to `reference.yaw`.
pub fn align_yaw(b: &OBox, reference: &OBox) -> OBox {
    let mut best = *b;
    let mut best_d = f32::INFINITY;
    let mut cand = *b;
    for _ in 0..4 {
        let d = wrap_pi(cand.yaw - reference.yaw).abs();
        if d < best_d {
            best_d = d;
            best = cand;
        }
        cand = OBox {
            yaw: wrap_pi(cand.yaw + FRAC_PI_2),
            half: Vector3::new(cand.half.y, cand.half.x, cand.half.z),
            ..cand
        };
    }
    best
}

/// Which octants of `b` the frame saw: its frame points (grown box) on the
/// outer-face patches (within `face_tolerance` of a face) of each octant,
/// octant index `ix + 2 iy + 4 iz` with `ix = 1` on the box's +x half.
pub fn seen_cells(b: &OBox, frame_points: &[Point3<f32>], cfg: &AssociationConfig) -> u8 {
    let mut counts = [0usize; 8];
    let grown = b.half + Vector3::repeat(cfg.box_margin);
    let tol = b.half.map(|h| cfg.face_tolerance.min(h));
    for p in frame_points {
        let l = b.to_local(p);
        if l.x.abs() > grown.x || l.y.abs() > grown.y || l.z.abs() > grown.z {
            continue;
        }
        let on_face = (0..3).any(|a| l[a].abs() >= b.half[a] - tol[a]);
        if !on_face {
            continue;
        }
        let cell = (l.x > 0.0) as usize + 2 * (l.y > 0.0) as usize + 4 * (l.z > 0.0) as usize;
        counts[cell] += 1;
    }
    counts.iter().enumerate().fold(0u8, |m, (i, &c)| {
        if c >= cfg.min_cell_points {
            m | (1 << i)
        } else {
            m
        }
    })
}

/// Number of points of `pts` inside `b` grown by `margin`.
pub fn points_in_box(b: &OBox, pts: &[Point3<f32>], margin: f32) -> usize {
    let g = b.half + Vector3::repeat(margin);
    pts.iter()
        .filter(|p| {
            let l = b.to_local(p);
            l.x.abs() <= g.x && l.y.abs() <= g.y && l.z.abs() <= g.z
        })
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::sample_box_surface;

    fn b(x: f32, y: f32, yaw: f32, s: f32) -> OBox {
        OBox::new(Point3::new(x, y, 0.8), yaw, Vector3::new(s, s * 0.8, 0.1))
    }

    fn sized(x: f32, y: f32, size: [f32; 3]) -> OBox {
        OBox::new(Point3::new(x, y, 0.9), 0.0, Vector3::from(size))
    }

    #[test]
    fn a_left_over_sliver_is_absorbed_unless_it_looks_like_the_target() {
        let mut t = ObjectTracker::new(AssociationConfig::default());
        // Frame 1: a machine's front and, 12 cm behind, a 1 cm sliver of its
        // back seen past its side.
        let front = sized(0.0, -0.05, [0.25, 0.2, 0.35]);
        let sliver = sized(0.0, 0.1, [0.2, 0.01, 0.3]);
        let ids = t.associate(&[front, sliver], 1);
        assert!(ids.iter().all(|a| a.is_new), "{ids:?}");
        assert!(
            t.absorb_slivers(&ids).is_empty(),
            "nothing bigger holds it yet"
        );
        // Frame 2: the whole machine.
        let whole = sized(0.0, 0.0, [0.25, 0.3, 0.35]);
        let ids = t.associate(&[whole], 2);
        assert_eq!(ids[0].id, 0);
        let mut target_like = t.clone();
        assert_eq!(
            t.absorb_slivers(&ids),
            vec![(1, 0)],
            "the sliver is part of the machine"
        );
        assert_eq!(t.objects[1].absorbed_into, Some(0));
        assert!(t.absorb_slivers(&ids).is_empty(), "reported once");
        // A sliver scored as the target is another object boxed in close.
        target_like.objects[1].add_score(0.9, 0.5);
        assert!(target_like.absorb_slivers(&ids).is_empty());
        // A thin object next to the machine, not inside it, stays an object.
        let mut t = ObjectTracker::new(AssociationConfig::default());
        let phone = sized(0.3, 0.0, [0.08, 0.16, 0.02]);
        let ids = t.associate(&[phone, whole], 1);
        let ids2 = t.associate(&[whole], 2);
        assert!(ids.iter().all(|a| a.is_new));
        assert!(t.absorb_slivers(&ids2).is_empty());
    }

    #[test]
    fn an_object_merged_into_its_neighbours_box_is_absorbed_unless_target_like() {
        let mut t = ObjectTracker::new(AssociationConfig {
            absorb_contained: true,
            ..AssociationConfig::default()
        });
        // Frame 1: a sample box and, 3.5 cm beside it, a bottle, apart.
        let sample_box = sized(0.0, 0.0, [0.2, 0.08, 0.18]);
        let bottle = sized(0.185, 0.0, [0.1, 0.09, 0.24]);
        let ids = t.associate(&[sample_box, bottle], 1);
        assert!(ids.iter().all(|a| a.is_new), "{ids:?}");
        t.objects[1].add_score(0.05, 0.5);
        // Frame 2: the fused cloud bridges the gap, one box holds both.
        let merged = sized(0.07, 0.0, [0.33, 0.09, 0.24]);
        let ids = t.associate(&[merged], 2);
        assert_eq!(ids[0].id, 0, "the merged box keeps the bigger object's id");
        let mut target_like = t.clone();
        assert_eq!(t.absorb_slivers(&ids), vec![(1, 0)]);
        // One that looks like the target stays an object of its own.
        target_like.objects[1].add_score(0.9, 1.0);
        assert!(target_like.absorb_slivers(&ids).is_empty());
        // And with the rule off (the default), only slivers go.
        let mut off = ObjectTracker::new(AssociationConfig::default());
        let ids = off.associate(&[sample_box, bottle], 1);
        off.objects[1].add_score(0.05, 0.5);
        assert!(ids.iter().all(|a| a.is_new));
        let ids = off.associate(&[merged], 2);
        assert!(off.absorb_slivers(&ids).is_empty());
    }

    #[test]
    fn scores_average_and_fuller_views_decide_move_ability() {
        let mut t = ObjectTracker::new(AssociationConfig::default());
        t.associate(&[b(0.0, 0.0, 0.0, 0.1)], 1);
        let o = &mut t.objects[0];
        o.add_score(0.8, 0.5);
        assert_eq!(o.score_ema, 0.8);
        o.add_score(0.2, 0.5);
        assert!((o.score_ema - 0.5).abs() < 1e-6);
        // a 20-point sliver says 0, the 180-point whole view says 1
        o.add_move_ability(0.0, 20);
        o.add_move_ability(1.0, 180);
        assert!((o.r_move - 0.9).abs() < 1e-6, "{}", o.r_move);
    }

    #[test]
    fn a_sliver_matches_the_whole_box_that_contains_it() {
        let mut t = ObjectTracker::new(AssociationConfig::default());
        // a 2 cm slab at the front of a can, then the whole can 6 cm behind its centre
        let slab = OBox::new(
            Point3::new(0.0, -0.05, 0.8),
            0.0,
            Vector3::new(0.06, 0.02, 0.1),
        );
        let whole = OBox::new(
            Point3::new(0.0, 0.01, 0.8),
            0.0,
            Vector3::new(0.07, 0.14, 0.12),
        );
        assert!(t.associate(&[slab], 1)[0].is_new);
        let a = t.associate(&[whole], 2)[0];
        assert_eq!((a.id, a.is_new), (0, false));
    }

    #[test]
    fn another_part_matches_the_completed_box() {
        // hidden_3's cup: its east side seen from across the room (3 x 10 x 10 cm),
        // then its top over the book from the front (8 x 5 x 4 cm, 2.5 x 2.5 cm of overlap)
        let side = OBox::new(
            Point3::new(1.73, 4.86, 0.15),
            0.0,
            Vector3::new(0.03, 0.10, 0.10),
        );
        let top = OBox::new(
            Point3::new(1.69, 4.91, 0.18),
            0.0,
            Vector3::new(0.08, 0.05, 0.04),
        );
        let completed = OBox::new(
            Point3::new(1.705, 4.86, 0.15),
            0.0,
            Vector3::new(0.08, 0.10, 0.10),
        );
        let mut t = ObjectTracker::new(AssociationConfig::default());
        t.associate(&[side], 1);
        assert!(
            t.associate(&[top], 2)[0].is_new,
            "the measured side alone does not match the top"
        );
        let mut t = ObjectTracker::new(AssociationConfig::default());
        t.associate(&[side], 1);
        t.objects[0].completed = Some(completed);
        let a = t.associate(&[top], 2)[0];
        assert_eq!((a.id, a.is_new), (0, false));
    }

    #[test]
    fn perpendicular_slabs_of_one_object_share_an_id() {
        // hidden_2's can: seen from the side past the box (4 x 11 cm), then
        // from the front once the box is gone (8 x 4 cm)
        let mut t = ObjectTracker::new(AssociationConfig::default());
        let side = OBox::new(
            Point3::new(1.72, 4.87, 0.56),
            0.38,
            Vector3::new(0.04, 0.11, 0.12),
        );
        let front = OBox::new(
            Point3::new(1.706, 4.846, 0.56),
            0.0,
            Vector3::new(0.08, 0.04, 0.12),
        );
        assert!(t.associate(&[side], 1)[0].is_new);
        assert_eq!(
            t.associate(&[front], 2)[0],
            Association {
                id: 0,
                is_new: false,
            }
        );
        // a can standing beside it (centres 6.6 cm apart) is another object
        let next = OBox::new(
            Point3::new(1.706, 4.912, 0.56),
            0.0,
            Vector3::new(0.066, 0.066, 0.12),
        );
        assert!(t.associate(&[next], 3)[0].is_new);
    }

    #[test]
    fn ids_are_stable_over_two_noisy_frames() {
        let mut t = ObjectTracker::new(AssociationConfig::default());
        let f0 = [
            b(0.0, 0.0, 0.1, 0.2),
            b(0.5, 0.0, 0.0, 0.15),
            b(0.0, 0.5, 0.3, 0.04),
        ];
        let a0 = t.associate(&f0, 0);
        assert_eq!(
            a0.iter().map(|a| (a.id, a.is_new)).collect::<Vec<_>>(),
            vec![(0, true), (1, true), (2, true)]
        );
        // same scene, small noise, other order, one yaw expressed a quarter turn off, one new object
        let f1 = [
            b(0.51, 0.005, 0.02, 0.15),
            OBox {
                yaw: 0.1 + FRAC_PI_2 + 0.01,
                half: Vector3::new(0.08, 0.1, 0.05),
                center: Point3::new(0.01, -0.01, 0.8),
            },
            b(0.0, 0.51, 0.3, 0.04),
            b(1.0, 1.0, 0.0, 0.1),
        ];
        let a1 = t.associate(&f1, 1);
        assert_eq!(
            a1.iter().map(|a| (a.id, a.is_new)).collect::<Vec<_>>(),
            vec![(1, false), (0, false), (2, false), (3, true)]
        );
        let o0 = &t.objects[0].obox;
        assert!(
            (o0.yaw - 0.11).abs() < 1e-4 && (o0.half.x - 0.1).abs() < 1e-5,
            "{o0:?}"
        );
    }

    #[test]
    fn front_view_sees_the_front_octants_only() {
        let obox = OBox::new(Point3::new(0.0, 0.0, 0.1), 0.0, Vector3::new(0.2, 0.2, 0.2));
        // points on the -x face and the top face only (a view from -x, above)
        let pts: Vec<Point3<f32>> = sample_box_surface(&obox, 0.01)
            .into_iter()
            .filter(|p| p.x < -0.099 || p.z > 0.199)
            .collect();
        let m = seen_cells(&obox, &pts, &AssociationConfig::default());
        // -x face: octants with ix = 0: 0, 2, 4, 6; top: iz = 1: 4, 5, 6, 7
        assert_eq!(m, 0b1111_0101);
        assert_eq!(seen_cells(&obox, &[], &AssociationConfig::default()), 0);
    }
}
