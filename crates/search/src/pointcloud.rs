//! Point-cloud perception (Algorithm 7) as a [`Perceiver`]: the
//! `perception` crate's pipeline fed with the robot's RGB-D frames, set up
//! from what a real deployment also has: the prior map (sampled from the
//! scene's furniture), the support surfaces, the room, the target's
//! reference images and class, and the arm's reach.

use perception::{
    Observation, Pipeline, PipelineConfig, ReachModel, ReferenceView, RgbImage, StageTimings,
    Surface, TargetClass,
};
use world::Scene;

use crate::perceive::{PerceiveError, Perceiver};
use crate::robot_io::SensorFrame;

/// Spacing of the prior-map cloud (m).
pub const MAP_SPACING: f32 = 0.02;
/// [`crate::SearchParams::min_cells_seen`] when planning with this
/// perception: the fewest of an object's cells a view must show for the
/// planner to count the object seen, since the pipeline rarely detects an
/// object from a sliver of one or two cells (the oracle reports any sliver,
/// and keeps 1): see docs/results.md, "Sensor model".
pub const MIN_CELLS_SEEN: u32 = 3;
/// [`crate::SearchParams::correlated_scores`] when planning with this
/// perception: its score of an object is a moving average over the frames
/// (`perception::PipelineConfig::score_ema`), not a fresh draw per view.
pub const CORRELATED_SCORES: bool = true;
/// [`crate::SearchParams::delivered_views`] when planning with this
/// perception: the tree expects from a view what the pipeline last reported
/// from it ([`crate::delivered`]).
pub const DELIVERED_VIEWS: bool = true;
/// [`crate::SearchParams::deliverable_cells`] when planning with this
/// perception: a detected object's declaring rule counts only the cells
/// some view still delivers.
pub const DELIVERABLE_CELLS: bool = true;

/// A [`crate::SearchParams::sensor_range`] for this perception (an option,
/// `--sensor-range`; off by default): where one standard deviation of the
/// depth noise reaches the clustering radius
/// ([`PipelineConfig::reliable_range`], 3.46 m). Farther out, noise splits
/// one object into several clusters and bridges neighbours: large_room's
/// bowl seen from 4 m came out as three tracks that, reported once at 0.05
/// and never matched again, held a sixth of the belief each for the rest
/// of the episode. On the held-out tuning scenes the cut did no better
/// and declared wrongly more often, and on the built-in ones it lost 5
/// points (a start that sees the target's shelf from 4 m no longer does;
/// docs/results.md, "Point cloud against the oracle").
pub fn sensor_range() -> f32 {
    PipelineConfig::default().reliable_range()
}

/// The planner's sensor model for a perception, in one place for every
/// command (`run`, `experiment`, the eval harness); flags override it after.
/// With this pipeline: [`MIN_CELLS_SEEN`], [`CORRELATED_SCORES`],
/// [`DELIVERED_VIEWS`] and [`DELIVERABLE_CELLS`]. With the oracle, which
/// reports what the sight model says with an independent score per view:
/// none of the three corrections, and `min_cells_seen` as the defaults and
/// the scene set it.
pub fn apply_sensor_model(params: &mut crate::SearchParams, pointcloud: bool) {
    if pointcloud {
        params.min_cells_seen = MIN_CELLS_SEEN;
    }
    params.correlated_scores = pointcloud && CORRELATED_SCORES;
    params.delivered_views = pointcloud && DELIVERED_VIEWS;
    params.deliverable_cells = pointcloud && DELIVERABLE_CELLS;
}

/// The rollout policy of the default profile with this pipeline:
/// view-seeking towards detected targets. Its declares need a score above the
/// ceiling's 0.73 at views that show the cells still short of `C_t`, which
/// random moves rarely string together (one_side seed 1: the mill at 0.99
/// of the belief for 42 steps, undeclared). Chosen on the held-out tuning
/// scenes, at the edge of its interval over 240 pairs; level with
/// declare-or-move on the built-in ones (docs/results.md, "The point cloud's
/// rollout, chosen on held-out scenes").
pub const ROLLOUT: crate::RolloutPolicy = crate::RolloutPolicy::SeekDetected;

/// Reference views of the target rendered for the SIFT detector.
pub const REFERENCE_VIEWS: usize = 6;
/// Their size: large enough that the target covers enough pixels in the
/// reference views for SIFT to find features on it (at a third of this size
/// SIFT on rendered frames was at chance; measured in docs/results.md as it
/// was before commit 9edbba8).
pub const REFERENCE_SIZE: (u32, u32) = (480, 360);

/// What the user tells the robot the target is: its class with the nominal
/// size and tolerance the scene states (or the class catalogue's), never the
/// instance's size.
pub fn target_class(scene: &Scene) -> TargetClass {
    TargetClass {
        name: scene.target_class.clone(),
        nominal_size: scene.target_size,
        tolerance: scene.target_tolerance,
    }
}

/// The target's reference views: the scene's `[target] images` when it
/// names any (PNG photographs, alpha as matte), else [`REFERENCE_VIEWS`]
/// studio renders of the target object ([`world::render_reference_views`]),
/// which know its look but not where it stands or how it is turned.
pub fn reference_views(scene: &Scene) -> Result<Vec<ReferenceView>, PerceiveError> {
    let paths = scene.target_image_paths();
    if !paths.is_empty() {
        return paths
            .iter()
            .map(|p| ReferenceView::load_png(p).map_err(PerceiveError::from))
            .collect();
    }
    world::render::render_target_reference(
        scene,
        REFERENCE_VIEWS,
        REFERENCE_SIZE.0,
        REFERENCE_SIZE.1,
    )
    .into_iter()
    .map(|f| {
        // the rendered view's depth is the target's matte
        let mask = f.depth.iter().map(|&d| d > 0.0).collect();
        RgbImage::new(f.intrinsics.width, f.intrinsics.height, f.color).map(|image| ReferenceView {
            image,
            mask: Some(mask),
        })
    })
    .collect::<Result<Vec<_>, _>>()
    .map_err(PerceiveError::from)
}

/// The point-cloud pipeline behind the [`Perceiver`] interface.
pub struct PointCloudPerception {
    pipeline: Pipeline,
    lifts: Vec<f32>,
    /// Per-stage timings of every frame so far.
    pub timings: Vec<StageTimings>,
}

impl PointCloudPerception {
    /// A pipeline for `scene` with the default configuration.
    pub fn new(scene: &Scene, seed: u64) -> Result<Self, PerceiveError> {
        Self::with_config(
            scene,
            PipelineConfig {
                seed,
                ..PipelineConfig::default()
            },
        )
    }

    pub fn with_config(scene: &Scene, cfg: PipelineConfig) -> Result<Self, PerceiveError> {
        let prior = world::render::prior_map_cloud(scene, MAP_SPACING);
        let surfaces = scene
            .surfaces
            .iter()
            .map(|s| Surface {
                center_xy: s.center_xy,
                yaw: s.yaw,
                half_xy: s.half_xy,
                z: s.z,
                clearance: s.clearance,
            })
            .collect();
        let room = (
            (scene.room.min.x, scene.room.min.y),
            (scene.room.max.x, scene.room.max.y),
        );
        let refs = reference_views(scene)?;
        let class = target_class(scene);
        let arm = &scene.robot.arm;
        let reach = ReachModel {
            shoulder_height: arm.shoulder_height,
            reach: arm.reach,
            gripper_opening: arm.gripper_opening,
        };
        let mut pipeline = Pipeline::new(cfg, prior, surfaces, room, refs, Some(class), reach)
            .map_err(PerceiveError::from)?;
        let r = &scene.robot;
        pipeline.set_grasp_poses(
            r.waypoints
                .iter()
                .flat_map(|w| {
                    r.lifts.iter().map(move |&lift| perception::BasePose {
                        x: w.x,
                        y: w.y,
                        yaw: w.yaw,
                        lift,
                    })
                })
                .collect(),
        );
        Ok(Self {
            pipeline,
            lifts: scene.robot.lifts.clone(),
            timings: Vec::new(),
        })
    }

    /// The underlying pipeline (its tracker, debug clouds, visited poses).
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }
}

impl Perceiver for PointCloudPerception {
    fn perceive(&mut self, frame: &SensorFrame) -> Result<Observation, PerceiveError> {
        let rgbd = frame.rgbd.as_ref().ok_or(PerceiveError::NoFrame)?;
        if let Some(b) = &frame.removed_box {
            // The object was put away: its fused points are stale.
            self.pipeline.forget_region(b);
        }
        let lift = self
            .lifts
            .get(frame.conf.lift as usize)
            .copied()
            .unwrap_or(0.0);
        let [x, y, yaw] = frame.believed_base;
        let obs = self
            .pipeline
            .process(rgbd, (x, y, yaw), lift)
            .map_err(PerceiveError::from)?;
        self.timings.push(self.pipeline.timings());
        Ok(obs)
    }

    fn name(&self) -> &'static str {
        "pointcloud"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The range depth noise allows is the clustering radius over the noise's
    /// standard deviation per squared metre; neither perception cuts by default.
    #[test]
    fn the_noise_limited_range_is_derived_and_off_by_default() {
        let r = sensor_range();
        assert!((r - (0.018f32 / 0.0015).sqrt()).abs() < 1e-4, "{r}");
        let mut p = crate::SearchParams::default();
        for pointcloud in [true, false] {
            apply_sensor_model(&mut p, pointcloud);
            assert_eq!(p.sensor_range, None);
        }
    }
}
