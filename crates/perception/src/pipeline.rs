//! Algorithm 7 end to end: one RGB-D frame in, one [`Observation`] out.
//!
//! `Pipeline::process` runs lines 1-8 in order; each stage is a function of
//! its own module, and this file only moves data between them and times
//! them. The pipeline keeps the state that spans frames: the fused cloud,
//! the known objects, the visited base poses, its rng.

use std::time::Instant;

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use world::RgbdFrame;

use crate::appearance::{ColorHistogram, ReferenceView};
use crate::association::{AssociationConfig, ObjectTracker, seen_cells};
use crate::backproject::{BackprojectionConfig, TargetModel, split_target};
use crate::cloud::{FrameCloud, frame_points, smooth_depth};
use crate::detector::{
    Candidate, DetectorConfig, PixelRect, RgbView, SemanticScorer, SiftMatcher, SizeColorScorer,
    TargetClass, associate_proposals, crop_gray, project_cluster,
};
use crate::filter::{crop_to_workspace, remove_map_explained_planes};
use crate::freespace::{depth_seen_cells, seen_through};
use crate::fusion::VoxelCloud;
use crate::grasp::{BasePose, GraspConfig, Obstacles, ReachModel, estimate_move_ability};
use crate::icp::{IcpConfig, IcpResult, PriorMap, icp_align};
use crate::obb::{ObbConfig, complete_to_size, fit_obox};
use crate::segment::{ClusterConfig, euclidean_clusters};
use crate::{
    GrayImage, ObjectReport, Observation, PerceptionError, PointIndex, Surface, Workspace,
};

/// The smallest depth difference (m) within which a neighbour joins a pixel's
/// smoothing window, where 3 sigma of the noise is less (near range).
const SMOOTHING_MIN_TOLERANCE: f32 = 0.01;

/// Every stage's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct PipelineConfig {
    /// Run ICP (line 1); off means the believed pose is taken as is.
    pub icp_enabled: bool,
    pub icp: IcpConfig,
    /// Neighbour radius of the map's PCA normals (m).
    pub map_normal_radius: f32,
    /// Use every `pixel_stride`-th pixel of the frame in both directions.
    pub pixel_stride: usize,
    /// Half-width of the edge-preserving depth smoothing window (pixels; 0:
    /// off). Neighbours count when within `map_noise_k z^2` (3 sigma), at
    /// least 1 cm, of the pixel's depth ([`crate::cloud::smooth_depth`]).
    pub depth_smoothing_radius: usize,
    /// Fusion voxel (m), 1 cm for objects.
    pub fusion_voxel: f32,
    /// Points within this of the tangent plane of a map point no farther than
    /// `map_radius` are explained by the map (m).
    pub map_distance: f32,
    pub map_radius: f32,
    /// `map_distance` grows to `map_noise_k r^2` at range r (m^-1): 3 sigma of
    /// the depth noise (sigma = 0.0015 r^2 for `NoiseModel::realistic`).
    pub map_noise_k: f32,
    /// A cluster's voxels seen only from farther than `range_ratio r_min +
    /// range_slack` (r_min: the nearest any of its voxels was seen from) are
    /// left out of it.
    pub range_ratio: f32,
    pub range_slack: f32,
    /// A cluster with more than this share of its points within
    /// `fragment_distance` of a mapped surface (plane distance, nearest map point
    /// within `map_radius`) is furniture or wall left over by map removal and dropped.
    pub fragment_share: f32,
    pub fragment_distance: f32,
    /// Clusters whose two smaller horizontal/vertical extents are both below this
    /// are lines (grazing-angle stripes, edges) and dropped (m).
    pub min_thickness: f32,
    /// Points this close above a support surface are the surface (m).
    pub min_height: f32,
    pub cluster: ClusterConfig,
    /// Splitting the target off clusters it merged into.
    pub backprojection: BackprojectionConfig,
    pub obb: ObbConfig,
    pub detector: DetectorConfig,
    pub grasp: GraspConfig,
    pub association: AssociationConfig,
    /// An object counts as seen in a frame with this many of the frame's points in its box.
    pub min_frame_points: usize,
    /// Base poses closer than this (m, and same lift) count as one visited pose.
    pub visited_merge_distance: f32,
    /// Seed of the pipeline's own rng (`process`); `process_with_rng` takes one instead.
    pub seed: u64,
    /// While the believed base pose is unchanged (head or lift moves, manipulation),
    /// the base's localization error is the same: ICP starts from the last
    /// correction at that base, with this first correspondence threshold (m).
    pub icp_warm_dist_start: f32,
    /// Objects scored in this many frames keep their score and are not
    /// scored again (0: always score).
    pub settle_frames: u32,
    /// Weight of the newest frame in the moving average of an object's per-frame
    /// score. The colour prior is computed on the fused cloud, which already
    /// holds every view, and an object first seen as a sliver (a box's
    /// target-coloured face) looks more like the target than it does once
    /// seen whole: a running mean (1/n) kept such early scores for the whole
    /// episode, and the planner declared them (hidden_2).
    pub score_ema: f32,
    /// A known object unseen in a frame that sees through at least this many
    /// of its octant centres (and onto none) is reported absent
    /// ([`Pipeline::report_absent`]); 9 turns the check off.
    pub absent_min_cells: u32,
    /// Least depth margin (m) between an octant centre and the surface seen
    /// behind it for the centre to count as free (3 sigma of the noise when
    /// larger); also the least margin by which a nearer return blocks a patch
    /// sample in the seen-cell test (`cells_from_depth`).
    pub absent_tolerance: f32,
    /// An object scored above this (as the target) is reported with its box
    /// completed to the target's nominal size ([`crate::obb::complete_to_size`]):
    /// a target seen only in part (its top over the object in front) had a
    /// sliver for a box, whose 8 cells the planner then tried to see in
    /// views that saw the object, not the sliver. Above 1: off.
    pub complete_target_above: f32,
    /// Seen cells by the planner's patch rule with the depth image as the
    /// occlusion test ([`crate::freespace::depth_seen_cells`]); off: by the
    /// frame points on each octant's faces ([`crate::association::seen_cells`]).
    pub cells_from_depth: bool,
    /// New clusters also match a known object's completed box
    /// ([`crate::association::KnownObject::completed`]).
    pub match_completed: bool,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            icp_enabled: true,
            icp: IcpConfig::default(),
            map_normal_radius: 0.05,
            pixel_stride: 1,
            depth_smoothing_radius: 2,
            fusion_voxel: 0.01,
            map_distance: 0.02,
            map_radius: 0.04,
            map_noise_k: 0.0045,
            range_ratio: 1.3,
            range_slack: 0.2,
            fragment_share: 0.75,
            fragment_distance: 0.04,
            min_thickness: 0.025,
            min_height: 0.01,
            cluster: ClusterConfig::default(),
            backprojection: BackprojectionConfig::default(),
            obb: ObbConfig::default(),
            detector: DetectorConfig::default(),
            grasp: GraspConfig::default(),
            association: AssociationConfig::default(),
            min_frame_points: 20,
            visited_merge_distance: 0.05,
            seed: 0x5EED,
            icp_warm_dist_start: 0.08,
            settle_frames: 0,
            score_ema: 0.5,
            absent_min_cells: 4,
            absent_tolerance: 0.02,
            complete_target_above: 0.5,
            cells_from_depth: true,
            match_completed: true,
        }
    }
}

/// Wall-clock milliseconds per stage of the last `process` call.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimings {
    pub backproject_ms: f64,
    pub icp_ms: f64,
    pub filter_ms: f64,
    pub fusion_ms: f64,
    pub segmentation_ms: f64,
    pub obb_ms: f64,
    pub detector_ms: f64,
    pub grasp_ms: f64,
    pub association_ms: f64,
    pub total_ms: f64,
}

/// The last frame's intermediate clouds, for [`crate::ply::write_ply`].
#[derive(Clone, Debug, Default)]
pub struct FrameDebug {
    /// The frame's points under the corrected pose.
    pub frame: FrameCloud,
    /// Those that passed the filter.
    pub filtered: FrameCloud,
    /// The fused (filtered) cloud and its cluster label per point (`usize::MAX`: none).
    pub fused: FrameCloud,
    pub labels: Vec<usize>,
    pub icp: Option<IcpResult>,
    /// Per reported object (the observation's order): the raw SIFT result and
    /// the semantic score, where the object had a sub-image.
    pub detections: Vec<DetectionDebug>,
}

/// The detector's parts for one reported object.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DetectionDebug {
    pub sift: Option<crate::detector::DetectionScore>,
    pub semantic: Option<f32>,
    pub rect: Option<PixelRect>,
}

/// Algorithm 7 with its cross-frame state.
pub struct Pipeline {
    cfg: PipelineConfig,
    map: PriorMap,
    ws: Workspace,
    matcher: SiftMatcher,
    semantic: Option<Box<dyn SemanticScorer>>,
    target_class: Option<TargetClass>,
    /// The target's colours (reference views' target pixels), for the split.
    target_hist: Option<ColorHistogram>,
    reach: ReachModel,
    fused: VoxelCloud,
    tracker: ObjectTracker,
    visited: Vec<BasePose>,
    rng: Pcg64Mcg,
    frame_index: u32,
    timings: StageTimings,
    debug: FrameDebug,
    gray: GrayImage,
    /// The smoothed depth image (reused between frames).
    depth: Vec<f32>,
    idx: Vec<usize>,
    detections: Vec<DetectionDebug>,
    /// Base configurations move-ability is judged from besides the visited ones.
    grasp_poses: Vec<BasePose>,
    /// The believed base pose of the last frame and ICP's correction there.
    base_correction: Option<((f32, f32, f32), Isometry3<f32>)>,
}

/// One cluster of the fused cloud in this frame.
struct ClusterView {
    points: Vec<Point3<f32>>,
    colors: Vec<[u8; 3]>,
    obox: world::OBox,
    frame_points: Vec<Point3<f32>>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Pipeline {
    /// Builds the map's k-d tree and normals and the reference features once.
    /// With a `target_class`, the semantic scorer is the [`SizeColorScorer`]
    /// (replace it with [`Pipeline::set_semantic_scorer`]).
    pub fn new(
        cfg: PipelineConfig,
        prior_map: Vec<Point3<f32>>,
        surfaces: Vec<Surface>,
        room: ((f32, f32), (f32, f32)),
        target_refs: Vec<ReferenceView>,
        target_class: Option<TargetClass>,
        reach: ReachModel,
    ) -> Result<Self, PerceptionError> {
        let ((x0, y0), (x1, y1)) = room;
        if !(x0 < x1 && y0 < y1) {
            return Err(PerceptionError::InvalidConfig(format!("room {room:?}")));
        }
        let map = PriorMap::new(prior_map, cfg.map_normal_radius)?;
        let ws = Workspace {
            room_min: Point2::new(x0, y0),
            room_max: Point2::new(x1, y1),
            surfaces,
            min_height: cfg.min_height,
        };
        let matcher = SiftMatcher::new(cfg.detector.clone(), target_refs.iter().map(|r| &r.image))?;
        let target_hist = ColorHistogram::of_target(&target_refs);
        let semantic: Option<Box<dyn SemanticScorer>> = target_class.as_ref().map(|_| {
            Box::new(SizeColorScorer::with_histogram(
                target_hist,
                cfg.detector.size_sigma,
            )) as Box<dyn SemanticScorer>
        });
        Ok(Self {
            fused: VoxelCloud::new(cfg.fusion_voxel),
            tracker: ObjectTracker::new(cfg.association.clone()),
            rng: Pcg64Mcg::seed_from_u64(cfg.seed),
            cfg,
            map,
            ws,
            matcher,
            semantic,
            target_class,
            target_hist,
            reach,
            visited: Vec::new(),
            frame_index: 0,
            timings: StageTimings::default(),
            debug: FrameDebug::default(),
            gray: GrayImage::default(),
            depth: Vec::new(),
            idx: Vec::new(),
            detections: Vec::new(),
            grasp_poses: Vec::new(),
            base_correction: None,
        })
    }

    /// Base configurations the robot can stand at (its waypoints x lifts):
    /// move-ability is judged from these and the visited ones. Appendix D
    /// judges from the visited poses only; but the planner's
    /// `remove_object_i` checks reach separately (MODEL.md section 2) and
    /// reads `r_move` as "graspable once within reach", so an object seen
    /// from afar only would otherwise be reported immovable (as movable
    /// objects on the built-in tours were).
    pub fn set_grasp_poses(&mut self, poses: Vec<BasePose>) {
        self.grasp_poses = poses;
    }

    /// Replaces the semantic scorer (e.g. a learned detector).
    pub fn set_semantic_scorer(&mut self, s: Box<dyn SemanticScorer>) {
        self.semantic = Some(s);
    }

    /// Per-stage timings of the last `process` call.
    pub fn timings(&self) -> StageTimings {
        self.timings
    }

    /// The last frame's intermediate clouds.
    pub fn debug(&self) -> &FrameDebug {
        &self.debug
    }

    /// The known objects (all frames).
    pub fn tracker(&self) -> &ObjectTracker {
        &self.tracker
    }

    /// The visited base configurations move-ability is judged from.
    pub fn visited(&self) -> &[BasePose] {
        &self.visited
    }

    /// Forget an object's points (after `remove_object_i` took it away).
    pub fn forget_region(&mut self, b: &world::OBox) {
        self.fused.clear_box(b, self.cfg.fusion_voxel * 2.0);
    }

    /// Algorithm 7 on one frame with the pipeline's own rng.
    pub fn process(
        &mut self,
        frame: &RgbdFrame,
        base_pose_believed: (f32, f32, f32),
        lift: f32,
    ) -> Result<Observation, PerceptionError> {
        let mut rng = std::mem::replace(&mut self.rng, Pcg64Mcg::seed_from_u64(0));
        let r = self.process_with_rng(frame, base_pose_believed, lift, &mut rng);
        self.rng = rng;
        r
    }

    /// Algorithm 7 on one frame; every random draw (grasp sampling, k-means) from `rng`.
    pub fn process_with_rng<R: Rng + ?Sized>(
        &mut self,
        frame: &RgbdFrame,
        base_pose_believed: (f32, f32, f32),
        lift: f32,
        rng: &mut R,
    ) -> Result<Observation, PerceptionError> {
        let t_all = Instant::now();
        let mut tm = StageTimings::default();
        self.frame_index += 1;

        let t = Instant::now();
        smooth_depth(
            &frame.depth,
            frame.intrinsics.width as usize,
            self.cfg.depth_smoothing_radius,
            self.cfg.map_noise_k,
            SMOOTHING_MIN_TOLERANCE,
            &mut self.depth,
        );
        let mut cloud = frame_points(
            frame,
            &self.depth,
            &frame.camera_pose,
            self.cfg.pixel_stride,
        )?;
        tm.backproject_ms = ms(t);

        // line 1: localization correction
        let t = Instant::now();
        let icp = self.localize(&cloud.points, base_pose_believed)?;
        let corr = icp.as_ref().map_or(Isometry3::identity(), |r| r.correction);
        if corr != Isometry3::identity() {
            cloud.points.iter_mut().for_each(|p| *p = corr * *p);
        }
        let camera_pose = corr * frame.camera_pose;
        self.record_visit(&corr, base_pose_believed, lift);
        tm.icp_ms = ms(t);

        // line 3 (per frame, see fusion's module doc): crop, then map removal
        let t = Instant::now();
        crop_to_workspace(&cloud.points, &self.ws, &mut self.idx);
        remove_map_explained_planes(
            &cloud.points,
            &mut self.idx,
            &self.map.index,
            &self.map.points,
            &self.map.normals,
            self.cfg.map_distance,
            self.cfg.map_radius,
            &Point3::from(camera_pose.translation.vector),
            self.cfg.map_noise_k,
        );
        let filtered = FrameCloud {
            points: self.idx.iter().map(|&i| cloud.points[i]).collect(),
            colors: self.idx.iter().map(|&i| cloud.colors[i]).collect(),
        };
        tm.filter_ms = ms(t);

        // line 2: fusion
        let t = Instant::now();
        let cam = Point3::from(camera_pose.translation.vector);
        self.fused
            .insert_from(&filtered.points, &filtered.colors, Some(&cam));
        let mut fused = FrameCloud::default();
        self.fused.points(&mut fused.points, &mut fused.colors);
        let mut ranges = Vec::new();
        self.fused.min_ranges(&mut ranges);
        tm.fusion_ms = ms(t);

        // line 4: segmentation of the fused cloud
        let t = Instant::now();
        let fused_index = PointIndex::new(&fused.points)?;
        let mut clusters = euclidean_clusters(&fused.points, &fused_index, &self.cfg.cluster)?;
        clusters.retain(|m| !self.is_map_fragment(&fused.points, m));
        let clusters = self.split_targets(&fused, clusters)?;
        // depth noise grows as r^2: once an object has been seen from nearby,
        // its voxels seen only from much farther away (a noisy shell, 2 sigma =
        // 5 cm at 4 m) are left out of its box
        // (they keep the cluster's label: the grasp check must not take them
        // for another object's points)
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
            if m.len() >= self.cfg.cluster.min_size {
                kept_clusters.push(m);
                shells.push(shell);
            }
        }
        let clusters = kept_clusters;
        let mut labels = vec![usize::MAX; fused.points.len()];
        for (c, (members, shell)) in clusters.iter().zip(&shells).enumerate() {
            members.iter().chain(shell).for_each(|&i| labels[i] = c);
        }
        tm.segmentation_ms = ms(t);

        // line 5: boxes; a cluster is seen in this frame when enough filtered frame points fall in its box
        let t = Instant::now();
        let mut views = Vec::with_capacity(clusters.len());
        let mut kept = Vec::with_capacity(clusters.len());
        for (ci, members) in clusters.iter().enumerate() {
            let obox = fit_obox(&fused.points, members, Some(&self.ws), &self.cfg.obb)?;
            let mut ext = [obox.half.x, obox.half.y, obox.half.z].map(|h| 2.0 * h);
            ext.sort_by(f32::total_cmp);
            if ext[1] < self.cfg.min_thickness {
                // a line: grazing-angle stripe or an edge
                members.iter().for_each(|&i| labels[i] = usize::MAX);
                continue;
            }
            kept.push(ci);
            let margin = self.cfg.association.box_margin;
            let g = obox.half + Vector3::repeat(margin);
            let fp: Vec<Point3<f32>> = filtered
                .points
                .iter()
                .filter(|p| {
                    let l = obox.to_local(p);
                    l.x.abs() <= g.x && l.y.abs() <= g.y && l.z.abs() <= g.z
                })
                .copied()
                .collect();
            views.push(ClusterView {
                points: members.iter().map(|&i| fused.points[i]).collect(),
                colors: members.iter().map(|&i| fused.colors[i]).collect(),
                obox,
                frame_points: fp,
            });
        }
        tm.obb_ms = ms(t);

        // line 8 (first half): identities
        let t = Instant::now();
        let boxes: Vec<world::OBox> = views.iter().map(|v| v.obox).collect();
        let assoc = self.tracker.associate(&boxes, self.frame_index);
        for (v, a) in views.iter_mut().zip(&assoc) {
            v.obox = self.tracker.objects[a.id].obox; // yaw aligned with the known box
        }
        let reported: Vec<usize> = (0..views.len())
            .filter(|&c| {
                views[c].frame_points.len() >= self.cfg.min_frame_points || assoc[c].is_new
            })
            .collect();
        tm.association_ms = ms(t);

        // line 6: detection scores of the reported clusters
        let t = Instant::now();
        let settled: Vec<bool> = assoc
            .iter()
            .map(|a| {
                let n = self.cfg.settle_frames;
                n > 0 && self.tracker.objects[a.id].score_count >= n
            })
            .collect();
        let scores = self.detect(frame, &camera_pose, &views, &reported, &settled)?;
        tm.detector_ms = ms(t);

        // line 7: move-ability
        let t = Instant::now();
        let obstacles = Obstacles {
            map: &self.map.index,
            objects: &fused_index,
            labels: &labels,
        };
        let mut r_moves = Vec::with_capacity(reported.len());
        let poses: Vec<BasePose> = self
            .visited
            .iter()
            .chain(&self.grasp_poses)
            .copied()
            .collect();
        for &c in &reported {
            let r = estimate_move_ability(
                &views[c].points,
                &views[c].obox,
                kept[c],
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
        tm.grasp_ms = ms(t);

        // line 8 (second half): summarise
        let t = Instant::now();
        let mut objects = Vec::with_capacity(reported.len());
        let mut new_objects = Vec::new();
        let view = world::View::new(camera_pose, &frame.intrinsics);
        let world_to_cam = camera_pose.inverse();
        for (k, &c) in reported.iter().enumerate() {
            let a = assoc[c];
            let o = &mut self.tracker.objects[a.id];
            if let Some(s) = scores[k] {
                o.add_score(s, self.cfg.score_ema);
            }
            o.add_move_ability(r_moves[k], views[c].points.len());
            // the reported score is the moving average of the object's
            // per-frame scores (see `PipelineConfig::score_ema`); each frame's
            // is calibrated in its own regime (SIFT features or not), so
            // frames of both regimes average on one scale
            let score = if o.score_count == 0 { 0.5 } else { o.score_ema };
            let obox = match &self.target_class {
                Some(t) if o.score_count > 0 && score > self.cfg.complete_target_above => {
                    let bottom = Point3::new(o.obox.center.x, o.obox.center.y, o.obox.z_range().0);
                    let floor = self
                        .ws
                        .support_below(&bottom, self.cfg.obb.support_margin, 0.0)
                        .map(|s| s.z);
                    complete_to_size(&o.obox, &t.nominal_size, &cam, floor)
                }
                _ => o.obox,
            };
            o.completed = (obox != o.obox && self.cfg.match_completed).then_some(obox);
            let mask = if self.cfg.cells_from_depth {
                depth_seen_cells(
                    &obox,
                    &view,
                    &self.depth,
                    &world_to_cam,
                    self.cfg.map_noise_k,
                    self.cfg.absent_tolerance,
                )
            } else {
                seen_cells(&obox, &views[c].frame_points, &self.cfg.association)
            };
            objects.push(ObjectReport {
                id: a.id,
                obox,
                score,
                r_move: o.r_move,
                seen_cells: mask,
            });
            if a.is_new {
                new_objects.push(a.id);
            }
        }
        self.report_absent(frame, &camera_pose, &mut objects);
        tm.association_ms += ms(t);

        tm.total_ms = ms(t_all);
        self.timings = tm;
        self.debug = FrameDebug {
            frame: cloud,
            filtered,
            fused,
            labels,
            icp,
            detections: std::mem::take(&mut self.detections),
        };
        Ok(Observation {
            camera_pose,
            objects,
            new_objects,
        })
    }

    /// Line 1, tolerant of frames ICP cannot use (too few points: keep the
    /// believed pose, or the last correction at the same believed base).
    fn localize(
        &mut self,
        points: &[Point3<f32>],
        base: (f32, f32, f32),
    ) -> Result<Option<IcpResult>, PerceptionError> {
        if !self.cfg.icp_enabled || self.map.index.is_empty() {
            return Ok(None);
        }
        let same = |b: &(f32, f32, f32)| {
            (b.0 - base.0).abs() < 1e-3
                && (b.1 - base.1).abs() < 1e-3
                && (b.2 - base.2).abs() < 1e-3
        };
        let prior = self
            .base_correction
            .filter(|(b, _)| same(b))
            .map(|(_, c)| c);
        let r = match prior {
            Some(c) => {
                let moved: Vec<Point3<f32>> = points.iter().map(|p| c * p).collect();
                let cfg = IcpConfig {
                    max_dist_start: self.cfg.icp_warm_dist_start.max(self.cfg.icp.max_dist_end),
                    ..self.cfg.icp.clone()
                };
                icp_align(&self.map, &moved, &cfg).map(|mut r| {
                    r.correction *= c;
                    r
                })
            }
            None => icp_align(&self.map, points, &self.cfg.icp),
        };
        match r {
            Ok(r) => {
                self.base_correction = Some((base, r.correction));
                Ok(Some(r))
            }
            Err(PerceptionError::TooFewPoints { .. }) | Err(PerceptionError::EmptyCloud(_)) => {
                let c = prior.unwrap_or_else(Isometry3::identity);
                self.base_correction = Some((base, c));
                Ok(prior.map(|c| IcpResult {
                    correction: c,
                    rms: f32::NAN,
                    inlier_fraction: f32::NAN,
                    initial_rms: f32::NAN,
                    initial_inlier_fraction: f32::NAN,
                    iterations: 0,
                    converged: false,
                    accepted: false,
                }))
            }
            Err(e) => Err(e),
        }
    }

    /// Line 4, refined ([`crate::backproject`]): the target split off the
    /// clusters it merged into; without a target class, the clusters as they are.
    fn split_targets(
        &self,
        fused: &FrameCloud,
        clusters: Vec<Vec<usize>>,
    ) -> Result<Vec<Vec<usize>>, PerceptionError> {
        let (Some(colors), Some(class)) = (&self.target_hist, &self.target_class) else {
            return Ok(clusters);
        };
        let model = TargetModel {
            colors,
            nominal_size: class.largest_size(),
            size_sigma: self.cfg.detector.size_sigma,
        };
        let mut out = Vec::with_capacity(clusters.len() + 1);
        for m in clusters {
            let split = split_target(
                &fused.points,
                &fused.colors,
                &m,
                &model,
                &self.cfg.backprojection,
                &self.cfg.cluster,
                Some(&self.ws),
                &self.cfg.obb,
            )?;
            match split {
                Some(s) => {
                    out.push(s.candidate);
                    // a handful of the neighbour's points is what stretched the box: dropped
                    if s.rest.len() >= self.cfg.cluster.min_size {
                        out.push(s.rest);
                    }
                }
                None => out.push(m),
            }
        }
        Ok(out)
    }

    /// Whether most of a cluster's points lie on a mapped surface (plane
    /// distance, see [`PipelineConfig::fragment_share`]).
    fn is_map_fragment(&self, pts: &[Point3<f32>], members: &[usize]) -> bool {
        let d = self.cfg.fragment_distance;
        let near = members
            .iter()
            .filter(|&&i| {
                let p = &pts[i];
                self.map
                    .index
                    .nearest_within(p, self.cfg.map_radius.max(d))
                    .is_some_and(|(j, d2)| {
                        let n = self.map.normals[j];
                        if n == Vector3::zeros() {
                            d2.sqrt() <= d
                        } else {
                            (p - self.map.points[j]).dot(&n).abs() <= d
                        }
                    })
            })
            .count();
        near as f32 > self.cfg.fragment_share * members.len() as f32
    }

    /// The corrected base pose joins the visited set (appendix D uses only those).
    fn record_visit(&mut self, corr: &Isometry3<f32>, (x, y, yaw): (f32, f32, f32), lift: f32) {
        let p = corr * Point3::new(x, y, 0.0);
        let dyaw = corr.rotation.euler_angles().2;
        let pose = BasePose {
            x: p.x,
            y: p.y,
            yaw: yaw + dyaw,
            lift,
        };
        let d = self.cfg.visited_merge_distance;
        let known = self
            .visited
            .iter()
            .any(|v| (v.x - pose.x).hypot(v.y - pose.y) < d && (v.lift - lift).abs() < 1e-3);
        if !known && pose.x.is_finite() && pose.y.is_finite() {
            self.visited.push(pose);
        }
    }

    /// Free-space evidence: a known object that this frame did not report,
    /// whose box the camera sees through (the depth behind its octant
    /// centres, with none of them on a surface), is not there. It is
    /// reported with the lowest score on the cells seen empty, so that the
    /// planner's belief marks it not the target, and its fused points are
    /// dropped so that it is not clustered again. Why: the `Observation` has
    /// no "gone" report, and a phantom (hidden_2: a sliver of box_front's top
    /// face, scored 0.73 once, left behind when the box was removed) kept a
    /// third of the belief for the rest of the episode.
    fn report_absent(
        &mut self,
        frame: &RgbdFrame,
        camera_pose: &Isometry3<f32>,
        objects: &mut Vec<ObjectReport>,
    ) {
        let world_to_cam = camera_pose.inverse();
        for o in &self.tracker.objects {
            if objects.iter().any(|r| r.id == o.id) {
                continue;
            }
            let s = seen_through(
                &o.obox,
                &self.depth,
                &frame.intrinsics,
                &world_to_cam,
                self.cfg.map_noise_k,
                self.cfg.absent_tolerance,
            );
            if s.absent(self.cfg.absent_min_cells) {
                objects.push(ObjectReport {
                    id: o.id,
                    obox: o.obox,
                    score: self.cfg.detector.score_min,
                    r_move: o.r_move,
                    seen_cells: s.free,
                });
                self.fused.clear_box(&o.obox, self.cfg.fusion_voxel * 2.0);
            }
        }
    }

    /// Line 6 / appendix C on the reported clusters: `Some(score)` where the
    /// cluster has a visible sub-image this frame: the calibrated probability
    /// with a semantic scorer, the SIFT ratio without one.
    fn detect(
        &mut self,
        frame: &RgbdFrame,
        camera_pose: &Isometry3<f32>,
        views: &[ClusterView],
        reported: &[usize],
        settled: &[bool],
    ) -> Result<Vec<Option<f32>>, PerceptionError> {
        let k = &frame.intrinsics;
        let img = RgbView {
            width: k.width,
            height: k.height,
            pixels: &frame.color,
        };
        self.detections.clear();
        let mut rects: Vec<Option<PixelRect>> = Vec::with_capacity(reported.len());
        let mut sd: Vec<Option<f32>> = Vec::with_capacity(reported.len());
        for &c in reported {
            if settled[c] {
                rects.push(None);
                sd.push(None);
                self.detections.push(DetectionDebug::default());
                continue;
            }
            let r = project_cluster(
                &views[c].points,
                camera_pose,
                k,
                &frame.depth,
                &self.cfg.detector,
            )
            .map(|(r, _)| r);
            let s = match r {
                Some(rect) => {
                    crop_gray(img, &rect, &mut self.gray);
                    let d = self.matcher.score(&self.gray)?;
                    self.detections.push(DetectionDebug {
                        sift: Some(d),
                        semantic: None,
                        rect: r,
                    });
                    Some(d.score)
                }
                None => {
                    self.detections.push(DetectionDebug::default());
                    None
                }
            };
            rects.push(r);
            sd.push(s);
        }
        let (Some(sem), Some(class)) = (self.semantic.as_mut(), self.target_class.as_ref()) else {
            return Ok(sd);
        };
        let cand_idx: Vec<usize> = (0..reported.len())
            .filter(|&i| rects[i].is_some())
            .collect();
        let cands: Vec<Candidate> = cand_idx
            .iter()
            .filter_map(|&i| {
                rects[i].map(|rect| Candidate {
                    rect,
                    obox: views[reported[i]].obox,
                    colors: &views[reported[i]].colors,
                })
            })
            .collect();
        let props = sem.propose(img, &cands, class);
        let cand_rects: Vec<PixelRect> = cands.iter().map(|c| c.rect).collect();
        let assoc = associate_proposals(&cand_rects, &props, self.cfg.detector.min_iou);
        for (ci, &i) in cand_idx.iter().enumerate() {
            let sy = assoc[ci].map_or(self.cfg.detector.unmatched_semantic, |j| props[j].score);
            self.detections[i].semantic = Some(sy);
            // a sub-image with too few features has no SIFT evidence (an
            // object 10-20 px across): s^y alone, not averaged with a prior
            let informative = self.detections[i]
                .sift
                .is_some_and(|d| d.features >= self.cfg.detector.min_features);
            let raw = |d: f32| if informative { 0.5 * (d + sy) } else { sy };
            sd[i] = sd[i].map(|d| self.cfg.detector.calibrate(raw(d), informative));
        }
        Ok(sd)
    }
}
