//! Algorithm 7 end to end: one RGB-D frame in, one [`Observation`] out.
//!
//! `Pipeline::process` runs lines 1-8, one stage method per line
//! (`pipeline/stages.rs`: `scan_match`, `filter_workspace`, `fuse`, `segment`,
//! `estimate_boxes`, `associate`, `detect`, `estimate_moveability`,
//! `summarise`), each returning a typed output that the next stage takes;
//! the work itself is done by each line's module, and this file only moves
//! data between the stages and times them. The pipeline keeps the state that
//! spans frames: the fused cloud, the known objects, the visited base poses,
//! its rng.

mod stages;

use std::time::Instant;

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use world::RgbdFrame;

use crate::appearance::{ColorHistogram, ReferenceView};
use crate::association::{AssociationConfig, ObjectTracker};
use crate::backproject::{BackprojectionConfig, TargetModel, similarity, split_target};
use crate::cloud::FrameCloud;
use crate::detector::{
    DetectorConfig, PixelRect, SemanticScorer, SiftMatcher, SizeColorScorer, TargetClass,
};
use crate::freespace::seen_through;
use crate::fusion::VoxelCloud;
use crate::grasp::{BasePose, GraspConfig, ReachModel};
use crate::icp::{IcpConfig, IcpResult, PriorMap, icp_align};
use crate::obb::{ObbConfig, fit_obox};
use crate::segment::{ClusterConfig, StepSplitConfig, split_at_top_step};
use crate::{GrayImage, ObjectReport, Observation, PerceptionError, Surface, Workspace};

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
    /// Splitting clusters where their top steps (two objects of different
    /// heights fused into one).
    pub step_split: StepSplitConfig,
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
    /// The newest frame's weight also grows to the share of the object's
    /// points its cluster holds against the fullest one scored before,
    /// `n / (n + n_max)` ([`PipelineConfig::score_weight`]): a whole object
    /// seen after a part of it (a picture frame's corner scored as the
    /// target, then the frame) is the better evidence. Off: measured
    /// (docs/results.md, "Point cloud against the oracle").
    pub score_by_points: bool,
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

impl PipelineConfig {
    /// The weight of a frame's score in an object's moving average, its
    /// cluster holding `points` points where the fullest scored before held
    /// `most_before`: `score_ema`, or with `score_by_points` at least
    /// `points / (points + most_before)`.
    pub fn score_weight(&self, points: usize, most_before: usize) -> f32 {
        if !self.score_by_points {
            return self.score_ema;
        }
        let share = points as f32 / (points + most_before).max(1) as f32;
        self.score_ema.max(share)
    }

    /// The range (m) at which one standard deviation of the depth noise,
    /// `map_noise_k / 3 r^2`, reaches the clustering radius: beyond it the
    /// noise alone splits and bridges clusters.
    pub fn reliable_range(&self) -> f32 {
        (self.cluster.radius / (self.map_noise_k / 3.0)).sqrt()
    }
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
            step_split: StepSplitConfig::default(),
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
            score_by_points: false,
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
    /// Base configurations move-ability is judged from besides the visited ones.
    grasp_poses: Vec<BasePose>,
    /// The believed base pose of the last frame and ICP's correction there.
    base_correction: Option<((f32, f32, f32), Isometry3<f32>)>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Runs `f`, adding its wall-clock milliseconds to `acc`.
fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let r = f();
    *acc += ms(t);
    r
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
            Box::new(SizeColorScorer::new(&target_refs, cfg.detector.size_sigma))
                as Box<dyn SemanticScorer>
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

    /// Algorithm 7 on one frame; every random draw (grasp sampling, k-means)
    /// from `rng`. One stage per line, in the order they run: line 3 filters
    /// each frame before line 2 fuses it (see [`crate::fusion`]'s module
    /// doc), and line 8 comes in two halves: the boxes' identities before
    /// line 6 (which skips settled objects and scores the aligned boxes),
    /// the summary last.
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
        let cloud = timed(&mut tm.backproject_ms, || self.backproject(frame))?;
        let matched = timed(&mut tm.icp_ms, || {
            self.scan_match(frame, cloud, base_pose_believed, lift)
        })?; // line 1
        let filtered = timed(&mut tm.filter_ms, || self.filter_workspace(&matched)); // line 3
        let fused = timed(&mut tm.fusion_ms, || self.fuse(&matched, &filtered)); // line 2
        let segments = timed(&mut tm.segmentation_ms, || self.segment(&fused))?; // line 4
        let boxes = timed(&mut tm.obb_ms, || {
            self.estimate_boxes(&fused, &filtered, segments)
        })?; // line 5
        let tracked = timed(&mut tm.association_ms, || self.associate(boxes)); // line 8, first half
        let scored = timed(&mut tm.detector_ms, || {
            self.detect(frame, &matched, &tracked)
        })?; // line 6
        let moveable = timed(&mut tm.grasp_ms, || {
            self.estimate_moveability(&tracked, rng)
        }); // line 7
        let observation = timed(&mut tm.association_ms, || {
            self.summarise(frame, &matched, &tracked, &scored, &moveable)
        }); // line 8, second half
        tm.total_ms = ms(t_all);
        self.timings = tm;
        self.debug = FrameDebug {
            frame: matched.cloud,
            filtered: filtered.cloud,
            fused: fused.cloud,
            labels: tracked.boxes.labels,
            icp: matched.icp,
            detections: scored.debug,
        };
        Ok(observation)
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

    /// Line 4, refined ([`split_at_top_step`]): each cluster whose top steps,
    /// split in two along its long horizontal axis.
    fn split_steps(
        &self,
        points: &[Point3<f32>],
        clusters: Vec<Vec<usize>>,
    ) -> Result<Vec<Vec<usize>>, PerceptionError> {
        if self.cfg.step_split.min_step <= 0.0 {
            return Ok(clusters);
        }
        let mut out = Vec::with_capacity(clusters.len() + 1);
        for m in clusters {
            let b = fit_obox(points, &m, Some(&self.ws), &self.cfg.obb)?;
            let yaw = if b.half.x >= b.half.y {
                b.yaw
            } else {
                b.yaw + std::f32::consts::FRAC_PI_2
            };
            let axis = nalgebra::Vector2::new(yaw.cos(), yaw.sin());
            match split_at_top_step(
                points,
                &m,
                axis,
                self.cfg.cluster.min_size,
                &self.cfg.step_split,
            ) {
                Some((l, r)) => {
                    out.push(l);
                    out.push(r);
                }
                None => out.push(m),
            }
        }
        Ok(out)
    }

    /// Whether a component too small for a cluster looks like the target:
    /// its colours' similarity with the target's reference views at least
    /// the backprojection's `min_similarity` (the bar a split-off target
    /// candidate must pass). Without a target, nothing does.
    fn is_target_coloured(&self, fused: &FrameCloud, members: &[usize]) -> bool {
        self.target_hist.as_ref().is_some_and(|t| {
            similarity(&fused.colors, members, t) >= self.cfg.backprojection.min_similarity
        })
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::association::KnownObject;
    use world::OBox;

    /// large_room's picture frame: 68 points of a corner scored 0.95 as the
    /// target, then the whole frame, 610 points, at 0.08.
    #[test]
    fn a_fuller_view_outweighs_a_part_only_with_score_by_points() {
        let score_after = |cfg: &PipelineConfig| {
            let obox = OBox::new(Point3::origin(), 0.0, Vector3::repeat(0.1));
            let mut o = KnownObject::new(0, obox, 0);
            for (s, n) in [(0.95, 68), (0.08, 610)] {
                o.add_score(s, cfg.score_weight(n, o.score_points));
                o.score_points = o.score_points.max(n);
            }
            o.score_ema
        };
        let off = PipelineConfig::default();
        let on = PipelineConfig {
            score_by_points: true,
            ..off.clone()
        };
        assert!(
            (score_after(&off) - 0.515).abs() < 1e-4,
            "{}",
            score_after(&off)
        );
        assert!((score_after(&on) - (0.1 * 0.95 + 0.9 * 0.08)).abs() < 1e-3);
        // a part seen after the whole weighs what it did, as does a view no fuller
        assert_eq!(on.score_weight(68, 610), on.score_ema);
        assert_eq!(on.score_weight(300, 300), on.score_ema);
        assert_eq!(off.score_weight(610, 68), off.score_ema);
    }
}
