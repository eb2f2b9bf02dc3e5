//! The stages of [`Pipeline::process_with_rng`], one method per line of
//! Algorithm 7, each returning a typed output that the next stage takes.
//! The modules named in the crate doc do the work; these methods feed them
//! the pipeline's configuration and cross-frame state.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;
use world::{OBox, RgbdFrame};

use super::{DetectionDebug, Pipeline, SMOOTHING_MIN_TOLERANCE};
use crate::association::{Association, KnownObject, seen_cells};
use crate::cloud::{FrameCloud, frame_points, smooth_depth};
use crate::detector::{
    Candidate, PixelRect, RgbView, associate_proposals, crop_gray, project_cluster,
};
use crate::filter::{crop_to_workspace, remove_map_explained_planes};
use crate::freespace::depth_seen_cells;
use crate::grasp::{BasePose, Obstacles, estimate_move_ability};
use crate::icp::IcpResult;
use crate::obb::{complete_to_size, fit_obox};
use crate::segment::euclidean_clusters_and_peeks;
use crate::{ObjectReport, Observation, PerceptionError, PointIndex};

/// Line 1's output: the frame under the corrected pose.
pub(super) struct ScanMatch {
    /// The frame's points under the corrected pose.
    pub(super) cloud: FrameCloud,
    /// ICP's result, whose `correction` is `T_r` (`None`: the believed pose kept).
    pub(super) icp: Option<IcpResult>,
    /// The camera pose under `T_r`.
    pub(super) camera_pose: Isometry3<f32>,
}

impl ScanMatch {
    /// The camera's position under `T_r`.
    fn camera(&self) -> Point3<f32> {
        Point3::from(self.camera_pose.translation.vector)
    }
}

/// Line 3's output: the frame's points inside the workspace and not explained by the map.
pub(super) struct Filtered {
    pub(super) cloud: FrameCloud,
}

/// Line 2's output: `P_j`, the fused cloud after this frame.
pub(super) struct Fused {
    pub(super) cloud: FrameCloud,
    /// Per point, the nearest range it was seen from.
    ranges: Vec<f32>,
}

/// Line 4's output: the clusters of the fused cloud.
pub(super) struct Segments {
    /// Member indices into the fused cloud, without their far shells.
    clusters: Vec<Vec<usize>>,
    /// Per fused point, its cluster (shells included; `usize::MAX`: none).
    labels: Vec<usize>,
    /// The fused cloud's k-d tree.
    index: PointIndex,
}

/// One cluster of the fused cloud in this frame.
struct ClusterView {
    points: Vec<Point3<f32>>,
    colors: Vec<[u8; 3]>,
    obox: OBox,
    /// The filtered frame points in the box (grown by the association's `box_margin`).
    frame_points: Vec<Point3<f32>>,
    /// Its label in [`Segments::labels`].
    label: usize,
}

/// Line 5's output: the clusters with their boxes, and the labelled fused
/// cloud (the obstacles of line 7).
pub(super) struct Boxes {
    views: Vec<ClusterView>,
    /// [`Segments::labels`] less the dropped clusters.
    pub(super) labels: Vec<usize>,
    index: PointIndex,
}

/// Line 8's first half: the boxes' identities.
pub(super) struct Tracked {
    /// The boxes, each aligned with its known object's box.
    pub(super) boxes: Boxes,
    /// Per box, its known object.
    ids: Vec<Association>,
    /// The boxes reported this frame (indices into `boxes.views`).
    reported: Vec<usize>,
    /// Known objects found to be slivers of a box matched this frame.
    absorbed: Vec<usize>,
}

/// Line 6's output, per reported box.
pub(super) struct Scored {
    /// The frame's detection score (`None`: no sub-image, or settled).
    scores: Vec<Option<f32>>,
    /// The detector's parts.
    pub(super) debug: Vec<DetectionDebug>,
}

/// Line 7's output, per reported box.
pub(super) struct Moveability {
    r_moves: Vec<f32>,
}

impl Pipeline {
    /// The input of line 1: the depth image smoothed (edge-preserving, into
    /// `self.depth`) and back-projected under the believed camera pose.
    pub(super) fn backproject(&mut self, frame: &RgbdFrame) -> Result<FrameCloud, PerceptionError> {
        smooth_depth(
            &frame.depth,
            frame.intrinsics.width as usize,
            self.cfg.depth_smoothing_radius,
            self.cfg.map_noise_k,
            SMOOTHING_MIN_TOLERANCE,
            &mut self.depth,
        );
        frame_points(
            frame,
            &self.depth,
            &frame.camera_pose,
            self.cfg.pixel_stride,
        )
    }

    /// Algorithm 7, line 1: ICP scan matching of the frame against the prior
    /// map gives the rigid transformation `T_r` of the believed (AMCL) pose
    /// ([`Pipeline::localize`]); the frame's points and the camera move under
    /// it, and the corrected base pose joins the visited ones.
    pub(super) fn scan_match(
        &mut self,
        frame: &RgbdFrame,
        mut cloud: FrameCloud,
        base_pose_believed: (f32, f32, f32),
        lift: f32,
    ) -> Result<ScanMatch, PerceptionError> {
        let icp = self.localize(&cloud.points, base_pose_believed)?;
        let corr = icp.as_ref().map_or(Isometry3::identity(), |r| r.correction);
        if corr != Isometry3::identity() {
            cloud.points.iter_mut().for_each(|p| *p = corr * *p);
        }
        let camera_pose = corr * frame.camera_pose;
        self.record_visit(&corr, base_pose_believed, lift);
        Ok(ScanMatch {
            cloud,
            icp,
            camera_pose,
        })
    }

    /// Algorithm 7, line 3, on each frame before it is fused (see
    /// [`crate::fusion`]'s module doc): the points outside the workspace
    /// cropped, then those the prior map's surfaces explain removed.
    pub(super) fn filter_workspace(&mut self, m: &ScanMatch) -> Filtered {
        let points = &m.cloud.points;
        crop_to_workspace(points, &self.ws, &mut self.idx);
        remove_map_explained_planes(
            points,
            &mut self.idx,
            &self.map.index,
            &self.map.points,
            &self.map.normals,
            self.cfg.map_distance,
            self.cfg.map_radius,
            &m.camera(),
            self.cfg.map_noise_k,
        );
        Filtered {
            cloud: FrameCloud {
                points: self.idx.iter().map(|&i| points[i]).collect(),
                colors: self.idx.iter().map(|&i| m.cloud.colors[i]).collect(),
            },
        }
    }

    /// Algorithm 7, line 2: `P_j = M u F_0 u ... u F_j`, the filtered frame
    /// fused into the voxel cloud, with the range each voxel was seen from.
    pub(super) fn fuse(&mut self, m: &ScanMatch, filtered: &Filtered) -> Fused {
        let cam = m.camera();
        self.fused
            .insert_from(&filtered.cloud.points, &filtered.cloud.colors, Some(&cam));
        let mut cloud = FrameCloud::default();
        self.fused.points(&mut cloud.points, &mut cloud.colors);
        let mut ranges = Vec::new();
        self.fused.min_ranges(&mut ranges);
        Fused { cloud, ranges }
    }

    /// Algorithm 7, line 4: Euclidean clusters of the fused cloud, less the
    /// map's leftover fragments, with the target split off the clusters it
    /// merged into ([`Pipeline::split_targets`]), clusters split where their
    /// top steps ([`Pipeline::split_steps`]) and each cluster's far shell
    /// left out ([`Pipeline::drop_far_shells`]); after them the target-coloured
    /// components too small for a cluster (`ClusterConfig::peek_min_size`):
    /// the oracle reports a target that peeks out on 2 cells (large_room's
    /// cup over the picture frame), the 30-point floor dropped it.
    pub(super) fn segment(&self, fused: &Fused) -> Result<Segments, PerceptionError> {
        let points = &fused.cloud.points;
        let index = PointIndex::new(points)?;
        let (mut clusters, mut peeks) =
            euclidean_clusters_and_peeks(points, &index, &self.cfg.cluster)?;
        clusters.retain(|m| !self.is_map_fragment(points, m));
        peeks.retain(|m| {
            self.is_target_coloured(&fused.cloud, m) && !self.is_map_fragment(points, m)
        });
        let clusters = self.split_targets(&fused.cloud, clusters)?;
        let clusters = self.split_steps(points, clusters)?;
        let (mut clusters, mut shells) =
            self.drop_far_shells(clusters, &fused.ranges, self.cfg.cluster.min_size);
        let (peeks, peek_shells) =
            self.drop_far_shells(peeks, &fused.ranges, self.cfg.cluster.peek_min_size);
        clusters.extend(peeks);
        shells.extend(peek_shells);
        let mut labels = vec![usize::MAX; points.len()];
        for (c, (members, shell)) in clusters.iter().zip(&shells).enumerate() {
            members.iter().chain(shell).for_each(|&i| labels[i] = c);
        }
        Ok(Segments {
            clusters,
            labels,
            index,
        })
    }

    /// Depth noise grows as r^2: once an object has been seen from nearby,
    /// its voxels seen only from much farther away (a noisy shell, 2 sigma =
    /// 5 cm at 4 m) are left out of its box (they keep the cluster's label:
    /// the grasp check must not take them for another object's points).
    /// Returns the clusters that keep `floor` points or more, and their shells.
    fn drop_far_shells(
        &self,
        clusters: Vec<Vec<usize>>,
        ranges: &[f32],
        floor: usize,
    ) -> (Vec<Vec<usize>>, Vec<Vec<usize>>) {
        let mut shells: Vec<Vec<usize>> = Vec::with_capacity(clusters.len());
        let mut kept_clusters = Vec::with_capacity(clusters.len());
        for mut m in clusters {
            let rmin = m.iter().map(|&i| ranges[i]).fold(f32::INFINITY, f32::min);
            let mut shell = Vec::new();
            if rmin.is_finite() {
                let keep = rmin * self.cfg.range_ratio + self.cfg.range_slack;
                m.retain(|&i| {
                    let k = ranges[i] <= keep;
                    if !k {
                        shell.push(i);
                    }
                    k
                });
            }
            if m.len() >= floor {
                kept_clusters.push(m);
                shells.push(shell);
            }
        }
        (kept_clusters, shells)
    }

    /// Algorithm 7, line 5: each cluster's minimal oriented bounding box.
    /// Clusters as thin as a line (grazing-angle stripes, edges) are dropped;
    /// each box collects the filtered frame points in it (whether the cluster
    /// is seen in this frame).
    pub(super) fn estimate_boxes(
        &self,
        fused: &Fused,
        filtered: &Filtered,
        segments: Segments,
    ) -> Result<Boxes, PerceptionError> {
        let Segments {
            clusters,
            mut labels,
            index,
        } = segments;
        let (points, colors) = (&fused.cloud.points, &fused.cloud.colors);
        let mut views = Vec::with_capacity(clusters.len());
        for (label, members) in clusters.iter().enumerate() {
            let obox = fit_obox(points, members, Some(&self.ws), &self.cfg.obb)?;
            let mut ext = [obox.half.x, obox.half.y, obox.half.z].map(|h| 2.0 * h);
            ext.sort_by(f32::total_cmp);
            if ext[1] < self.cfg.min_thickness {
                // a line: grazing-angle stripe or an edge
                members.iter().for_each(|&i| labels[i] = usize::MAX);
                continue;
            }
            let margin = self.cfg.association.box_margin;
            views.push(ClusterView {
                points: members.iter().map(|&i| points[i]).collect(),
                colors: members.iter().map(|&i| colors[i]).collect(),
                obox,
                frame_points: points_in_box(&filtered.cloud.points, &obox, margin),
                label,
            });
        }
        Ok(Boxes {
            views,
            labels,
            index,
        })
    }

    /// Algorithm 7, line 8, first half (it runs before line 6, which skips
    /// settled objects and scores the aligned boxes): the boxes matched to
    /// the known objects (unmatched ones become new objects), each box
    /// replaced by its known object's (yaw aligned with it). A box is
    /// reported when it holds enough of the frame's points or is new.
    pub(super) fn associate(&mut self, mut boxes: Boxes) -> Tracked {
        let oboxes: Vec<OBox> = boxes.views.iter().map(|v| v.obox).collect();
        let ids = self.tracker.associate(&oboxes, self.frame_index);
        let absorbed = self
            .tracker
            .absorb_slivers(&ids)
            .into_iter()
            .map(|(k, _)| k)
            .collect();
        for (v, a) in boxes.views.iter_mut().zip(&ids) {
            v.obox = self.tracker.objects[a.id].obox; // yaw aligned with the known box
        }
        let reported: Vec<usize> = (0..boxes.views.len())
            .filter(|&c| {
                boxes.views[c].frame_points.len() >= self.cfg.min_frame_points || ids[c].is_new
            })
            .collect();
        Tracked {
            boxes,
            ids,
            reported,
            absorbed,
        }
    }

    /// Algorithm 7, line 6 / appendix C on the reported boxes: `Some(score)`
    /// where the cluster has a visible sub-image this frame: with a semantic
    /// scorer the calibrated `(s^y + s^d) / 2` ([`Pipeline::semantic_scores`]),
    /// without one the SIFT ratio `s^d` ([`Pipeline::sift_scores`]).
    pub(super) fn detect(
        &mut self,
        frame: &RgbdFrame,
        m: &ScanMatch,
        tracked: &Tracked,
    ) -> Result<Scored, PerceptionError> {
        let k = &frame.intrinsics;
        let img = RgbView {
            width: k.width,
            height: k.height,
            pixels: &frame.color,
        };
        let mut scored = self.sift_scores(frame, img, &m.camera_pose, tracked)?;
        self.semantic_scores(img, tracked, &mut scored);
        Ok(scored)
    }

    /// Line 6, SIFT part: each reported cluster's sub-image (the rectangle
    /// of its projection) and its SIFT score `s^d`; objects scored in
    /// `settle_frames` frames are not scored again.
    fn sift_scores(
        &mut self,
        frame: &RgbdFrame,
        img: RgbView<'_>,
        camera_pose: &Isometry3<f32>,
        tracked: &Tracked,
    ) -> Result<Scored, PerceptionError> {
        let n = tracked.reported.len();
        let mut scored = Scored {
            scores: Vec::with_capacity(n),
            debug: Vec::with_capacity(n),
        };
        let settle = self.cfg.settle_frames;
        for &c in &tracked.reported {
            let settled =
                settle > 0 && self.tracker.objects[tracked.ids[c].id].score_count >= settle;
            let rect = if settled {
                None
            } else {
                project_cluster(
                    &tracked.boxes.views[c].points,
                    camera_pose,
                    &frame.intrinsics,
                    &frame.depth,
                    &self.cfg.detector,
                )
                .map(|(r, _)| r)
            };
            let Some(rect) = rect else {
                scored.scores.push(None);
                scored.debug.push(DetectionDebug::default());
                continue;
            };
            crop_gray(img, &rect, &mut self.gray);
            let d = self.matcher.score(&self.gray)?;
            scored.debug.push(DetectionDebug {
                sift: Some(d),
                semantic: None,
                rect: Some(rect),
            });
            scored.scores.push(Some(d.score));
        }
        Ok(scored)
    }

    /// Line 6, semantic part (with a semantic scorer and a target class):
    /// the scorer's proposals matched to the sub-images give `s^y`, averaged
    /// with `s^d` where the sub-image had enough SIFT features, and calibrated.
    fn semantic_scores(&mut self, img: RgbView<'_>, tracked: &Tracked, scored: &mut Scored) {
        let (Some(sem), Some(class)) = (self.semantic.as_mut(), self.target_class.as_ref()) else {
            return;
        };
        let views = &tracked.boxes.views;
        let cand_idx: Vec<usize> = (0..tracked.reported.len())
            .filter(|&i| scored.debug[i].rect.is_some())
            .collect();
        let cands: Vec<Candidate> = cand_idx
            .iter()
            .filter_map(|&i| {
                scored.debug[i].rect.map(|rect| Candidate {
                    rect,
                    obox: views[tracked.reported[i]].obox,
                    colors: &views[tracked.reported[i]].colors,
                })
            })
            .collect();
        let props = sem.propose(img, &cands, class);
        let cand_rects: Vec<PixelRect> = cands.iter().map(|c| c.rect).collect();
        let det = &self.cfg.detector;
        let assoc = associate_proposals(&cand_rects, &props, det.min_iou);
        for (ci, &i) in cand_idx.iter().enumerate() {
            let sy = assoc[ci].map_or(det.unmatched_semantic, |j| props[j].score);
            scored.debug[i].semantic = Some(sy);
            // a sub-image with too few features has no SIFT evidence (an
            // object 10-20 px across): s^y alone, not averaged with a prior
            let informative = scored.debug[i]
                .sift
                .is_some_and(|d| d.features >= det.min_features);
            let raw = |d: f32| if informative { 0.5 * (d + sy) } else { sy };
            scored.scores[i] = scored.scores[i].map(|d| det.calibrate(raw(d), informative));
        }
    }

    /// Algorithm 7, line 7 / appendix D: each reported cluster's move-ability
    /// `r_move` from its grasp candidates, reachable from the visited base
    /// poses or the grasp poses, with the map and the other clusters as
    /// obstacles (0 where it cannot be estimated). Every random draw is from `rng`.
    pub(super) fn estimate_moveability<R: Rng + ?Sized>(
        &self,
        tracked: &Tracked,
        rng: &mut R,
    ) -> Moveability {
        let b = &tracked.boxes;
        let obstacles = Obstacles {
            map: &self.map.index,
            objects: &b.index,
            labels: &b.labels,
        };
        let poses: Vec<BasePose> = self
            .visited
            .iter()
            .chain(&self.grasp_poses)
            .copied()
            .collect();
        let mut r_moves = Vec::with_capacity(tracked.reported.len());
        for &c in &tracked.reported {
            let v = &b.views[c];
            let r = estimate_move_ability(
                &v.points,
                &v.obox,
                v.label,
                &obstacles,
                &poses,
                &self.reach,
                &self.cfg.grasp,
                rng,
            )
            .map(|m| m.r_move)
            .unwrap_or(0.0);
            r_moves.push(r);
        }
        Moveability { r_moves }
    }

    /// Algorithm 7, line 8, second half: each reported object's measurements
    /// (detection score, move-ability) join its known object's, and the
    /// observation summarises them: the camera pose, and per object its box
    /// ([`Pipeline::reported_box`]), averaged score, move-ability and seen
    /// cells; known objects the frame sees through are reported absent
    /// ([`Pipeline::report_absent`]).
    pub(super) fn summarise(
        &mut self,
        frame: &RgbdFrame,
        m: &ScanMatch,
        tracked: &Tracked,
        scored: &Scored,
        moveable: &Moveability,
    ) -> Observation {
        let cam = m.camera();
        let view = world::View::new(m.camera_pose, &frame.intrinsics);
        let world_to_cam = m.camera_pose.inverse();
        let mut objects = Vec::with_capacity(tracked.reported.len());
        let mut new_objects = Vec::new();
        for (k, &c) in tracked.reported.iter().enumerate() {
            let a = tracked.ids[c];
            let v = &tracked.boxes.views[c];
            let o = &mut self.tracker.objects[a.id];
            if let Some(s) = scored.scores[k] {
                let n = v.points.len();
                o.add_score(s, self.cfg.score_weight(n, o.score_points));
                o.score_points = o.score_points.max(n);
            }
            o.add_move_ability(moveable.r_moves[k], v.points.len());
            // the reported score is the moving average of the object's
            // per-frame scores (see `PipelineConfig::score_ema`); each frame's
            // is calibrated in its own regime (SIFT features or not), so
            // frames of both regimes average on one scale
            let score = if o.score_count == 0 { 0.5 } else { o.score_ema };
            let obox = self.reported_box(&self.tracker.objects[a.id], score, &cam);
            let o = &mut self.tracker.objects[a.id];
            o.completed = (obox != o.obox && self.cfg.match_completed).then_some(obox);
            let r_move = o.r_move;
            let seen_cells = self.seen_mask(&obox, &view, &world_to_cam, &v.frame_points);
            objects.push(ObjectReport {
                id: a.id,
                obox,
                score,
                r_move,
                seen_cells,
            });
            if a.is_new {
                new_objects.push(a.id);
            }
        }
        self.report_absent(frame, &m.camera_pose, &mut objects);
        Observation {
            camera_pose: m.camera_pose,
            objects,
            new_objects,
            absorbed: tracked.absorbed.clone(),
        }
    }

    /// The box object `o` is reported with: its known box, or, once it
    /// scores above `complete_target_above` as the target, that box
    /// completed to the target's nominal size on the support below it
    /// ([`complete_to_size`]; `cam`: the camera's position).
    fn reported_box(&self, o: &KnownObject, score: f32, cam: &Point3<f32>) -> OBox {
        match &self.target_class {
            Some(t) if o.score_count > 0 && score > self.cfg.complete_target_above => {
                let bottom = Point3::new(o.obox.center.x, o.obox.center.y, o.obox.z_range().0);
                let floor = self
                    .ws
                    .support_below(&bottom, self.cfg.obb.support_margin, 0.0)
                    .map(|s| s.z);
                complete_to_size(&o.obox, &t.nominal_size, cam, floor)
            }
            _ => o.obox,
        }
    }

    /// The octants of `obox` this frame sees: by the depth image
    /// (`cells_from_depth`), or by the frame points on their faces.
    fn seen_mask(
        &self,
        obox: &OBox,
        view: &world::View,
        world_to_cam: &Isometry3<f32>,
        frame_points: &[Point3<f32>],
    ) -> u8 {
        if self.cfg.cells_from_depth {
            depth_seen_cells(
                obox,
                view,
                &self.depth,
                world_to_cam,
                self.cfg.map_noise_k,
                self.cfg.absent_tolerance,
            )
        } else {
            seen_cells(obox, frame_points, &self.cfg.association)
        }
    }
}

/// The points inside `obox` grown by `margin`.
fn points_in_box(points: &[Point3<f32>], obox: &OBox, margin: f32) -> Vec<Point3<f32>> {
    let g = obox.half + Vector3::repeat(margin);
    points
        .iter()
        .filter(|p| {
            let l = obox.to_local(p);
            l.x.abs() <= g.x && l.y.abs() <= g.y && l.z.abs() <= g.z
        })
        .copied()
        .collect()
}
