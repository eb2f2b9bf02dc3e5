//! The simulated robot driven through the point-cloud perception, each
//! frame scored against the scene's truth (shared by `eval tour`, `timing`
//! and `view`); the set-up of a gpomcp_m episode (shared by `eval episode`,
//! `episodes` and `scores`); and the statistics the tables use.

use anyhow::Context;
use nalgebra::Isometry3;
use perception::Observation;
use search::episode::{EpisodeConfig, EpisodeLog, PlannerKind, StepView};
use search::perceive::{OracleNoise, OraclePerception, Perceiver};
use search::pointcloud::PointCloudPerception;
use search::robot_io::{Command, Robot, SensorFrame};
use search::sim::{LocalizationNoise, SimRobot};
use world::view::View;
use world::visibility::{Occluders, visible_cells};
use world::{OBox, Scene};

use super::PipelineOverrides;

/// Pose error (cm, deg) of `est` against `truth`.
pub fn pose_error(est: &Isometry3<f32>, truth: &Isometry3<f32>) -> (f32, f32) {
    let d = est.inverse() * truth;
    let (r, p, y) = d.rotation.euler_angles();
    let t = est.translation.vector - truth.translation.vector;
    let ang = (r * r + p * p + y * y).sqrt();
    (t.norm() * 100.0, ang.to_degrees())
}

/// IoU of two oriented boxes.
pub fn iou(a: &OBox, b: &OBox) -> f32 {
    perception::obb::box_iou(a, b)
}

/// Share of the smaller box inside the larger one.
pub fn containment(a: &OBox, b: &OBox) -> f32 {
    perception::obb::smaller_inside_share(a, b, iou(a, b))
}

/// Whether a reported box stands for the true target `truth` (most of it
/// inside, or overlapping enough).
pub fn on_target(b: &OBox, truth: &OBox) -> bool {
    containment(b, truth) > 0.5 || iou(b, truth) > 0.2
}

/// One frame's comparison with the truth.
#[derive(Clone, Debug, Default)]
pub struct FrameEval {
    pub icp_before: (f32, f32),
    pub icp_after: (f32, f32),
    /// True objects the camera sees (visible cells != 0), by scene index.
    pub visible: Vec<usize>,
    /// Per visible object: its apparent size in pixels and how many cells show.
    pub apparent: Vec<(f32, u32)>,
    /// Per report: (id, best true object, IoU, score, r_move).
    pub reports: Vec<(usize, Option<usize>, f32, f32, f32)>,
    pub boxes: Vec<OBox>,
    pub det: Vec<perception::pipeline::DetectionDebug>,
    pub ms: f64,
}

/// Drives a robot with the point-cloud perception, evaluating each frame.
pub struct Harness {
    pub scene: Scene,
    pub robot: SimRobot,
    pub perc: PointCloudPerception,
    occ: Occluders,
    pub frames: Vec<FrameEval>,
    /// Each frame's ICP debug record, when asked for (`--icp-debug`).
    pub icp_debug: Option<Vec<String>>,
}

impl Harness {
    /// The robot (rendering, seeded `seed`) and the pipeline (`cfg`) on `scene`.
    pub fn new(scene: Scene, seed: u64, cfg: perception::PipelineConfig) -> anyhow::Result<Self> {
        let robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), true, seed);
        let perc = PointCloudPerception::with_config(&scene, cfg)
            .with_context(|| format!("point-cloud perception for scene '{}'", scene.name))?;
        let occ = Occluders::from_scene(&scene);
        Ok(Self {
            scene,
            robot,
            perc,
            occ,
            frames: Vec::new(),
            icp_debug: None,
        })
    }

    /// One frame: after `cmd`, or where the robot stands.
    pub fn step(&mut self, cmd: Option<Command>) -> anyhow::Result<(SensorFrame, Observation)> {
        let f = match cmd {
            Some(c) => self
                .robot
                .execute(c)
                .with_context(|| format!("executing {c:?}"))?,
            None => self.robot.sense().context("sensing")?,
        };
        let obs = self.perc.perceive(&f).context("perceiving")?;
        let e = self.evaluate(&f, &obs)?;
        if let Some(d) = &mut self.icp_debug {
            d.push(format!("icp {:?}", self.perc.pipeline().debug().icp));
        }
        self.frames.push(e);
        Ok((f, obs))
    }

    /// The tour from where the robot stands: the first frame, then each command.
    pub fn run(&mut self, cmds: Vec<Command>) -> anyhow::Result<()> {
        self.step(None)?;
        for c in cmds {
            self.step(Some(c))?;
        }
        Ok(())
    }

    fn evaluate(&self, f: &SensorFrame, obs: &Observation) -> anyhow::Result<FrameEval> {
        let truth = f.truth.as_ref().context("the simulator gives its truth")?;
        let view = View::new(truth.camera_pose, &self.scene.robot.intrinsics());
        let boxes: Vec<OBox> = self.scene.objects.iter().map(|o| o.obox).collect();
        let active = world::active_mask(truth.present.iter().copied());
        let cells: Vec<u8> = (0..boxes.len())
            .map(|i| {
                if truth.present[i] {
                    visible_cells(&view, &boxes[i], &self.occ, &boxes, active, i)
                } else {
                    0
                }
            })
            .collect();
        let visible: Vec<usize> = (0..boxes.len()).filter(|&i| cells[i] != 0).collect();
        let apparent = visible
            .iter()
            .map(|&i| (view.apparent_pixels(&boxes[i]), cells[i].count_ones()))
            .collect();
        let reports = obs
            .objects
            .iter()
            .map(
                |r| match perception::obb::best_overlap(&r.obox, &boxes, |i| truth.present[i]) {
                    Some((i, v)) => (r.id, Some(i), v, r.score, r.r_move),
                    None => (r.id, None, 0.0, r.score, r.r_move),
                },
            )
            .collect();
        Ok(FrameEval {
            icp_before: pose_error(&f.believed_camera, &truth.camera_pose),
            icp_after: pose_error(&obs.camera_pose, &truth.camera_pose),
            visible,
            apparent,
            reports,
            boxes: obs.objects.iter().map(|r| r.obox).collect(),
            det: self.perc.pipeline().debug().detections.clone(),
            ms: self.perc.timings.last().map_or(0.0, |t| t.total_ms),
        })
    }
}

/// The gpomcp_m configuration of the episodes: `sims` per step, 1000
/// particles, the scene's overrides, and the planner's sensor model for the
/// perception in use (`min_cells_seen` overrides it).
pub fn episode_config(
    scene: &Scene,
    sims: u64,
    seed: u64,
    pointcloud: bool,
    min_cells_seen: Option<u32>,
) -> anyhow::Result<EpisodeConfig> {
    let mut cfg = EpisodeConfig {
        planner: PlannerKind::GpomcpM,
        sims,
        particles: 1000,
        seed,
        ..Default::default()
    }
    .with_scene_overrides(scene);
    search::pointcloud::apply_sensor_model(&mut cfg.params, pointcloud);
    if pointcloud {
        cfg.rollout = search::pointcloud::ROLLOUT;
    }
    if let Some(k) = min_cells_seen {
        cfg.params.min_cells_seen = k;
    }
    search::params::check_limits(&cfg, scene)
        .map_err(|e| anyhow::anyhow!("invalid settings for scene {}: {e}", scene.name))?;
    Ok(cfg)
}

/// The robot's and the perception's seeds, derived from the episode's seed
/// (which the planner takes as it is).
#[derive(Clone, Copy, Debug)]
pub struct Seeds {
    pub robot: u64,
    pub perception: u64,
}

impl Seeds {
    /// The eval commands' derivation: robot `seed ^ 1`, perception `seed ^ 2`.
    pub fn eval(seed: u64) -> Self {
        Self {
            robot: seed ^ 1,
            perception: seed ^ 2,
        }
    }

    /// `gpomcp run --seed`'s (an experiment trial's `seed`), to replay one of
    /// its episodes.
    pub fn run(seed: u64) -> Self {
        Self {
            robot: crate::settings::robot_seed(seed),
            perception: crate::settings::perception_seed(seed),
        }
    }
}

/// The simulated robot of an episode, rendering frames when `rendering`
/// (the point cloud needs them).
pub fn episode_robot(scene: &Scene, rendering: bool, seeds: Seeds) -> SimRobot {
    SimRobot::new(
        scene.clone(),
        LocalizationNoise::default(),
        rendering,
        seeds.robot,
    )
}

/// The point-cloud perception of an episode.
pub fn episode_pointcloud(
    scene: &Scene,
    overrides: &PipelineOverrides,
    seeds: Seeds,
) -> anyhow::Result<PointCloudPerception> {
    PointCloudPerception::with_config(scene, overrides.config(seeds.perception))
        .with_context(|| format!("point-cloud perception for scene '{}'", scene.name))
}

/// The perceiver of an arm of an episode: the point cloud or the oracle.
pub fn episode_perceiver(
    scene: &Scene,
    pointcloud: bool,
    overrides: &PipelineOverrides,
    seeds: Seeds,
) -> anyhow::Result<Box<dyn Perceiver>> {
    Ok(if pointcloud {
        Box::new(episode_pointcloud(scene, overrides, seeds)?)
    } else {
        Box::new(OraclePerception::new(
            scene.clone(),
            OracleNoise::default(),
            seeds.perception,
        ))
    })
}

/// [`search::episode::run_episode`], an episode that cannot start an error naming the scene.
pub fn episode(
    scene: &Scene,
    cfg: &EpisodeConfig,
    robot: &mut SimRobot,
    perc: &mut dyn Perceiver,
    observer: &mut dyn FnMut(&StepView),
) -> anyhow::Result<EpisodeLog> {
    search::episode::run_episode(scene, cfg, robot, perc, observer)
        .with_context(|| format!("episode on scene '{}' could not start", scene.name))
}

/// The standard look-around: every waypoint, heads 4, 1, 7, 5 at lift 0,
/// then (with more than two lifts) lift 2 with head 4.
pub fn full_tour(scene: &Scene) -> Vec<Command> {
    let mut c = Vec::new();
    for w in 0..scene.robot.waypoints.len() {
        c.push(Command::MoveBase(w));
        for h in [4, 1, 7, 5] {
            c.push(Command::MoveHead(h));
        }
        if scene.robot.lifts.len() > 2 {
            c.push(Command::MoveLift(2));
            c.push(Command::MoveHead(4));
            c.push(Command::MoveLift(0));
        }
    }
    c
}

/// Frame `k`'s pose errors, visible objects, and each report beside the truth.
pub fn frame_lines(k: usize, e: &FrameEval, scene: &Scene) -> Vec<String> {
    let name = |i: Option<usize>| i.map_or("-".to_string(), |i| scene.objects[i].name.clone());
    let mut out = vec![format!(
        "{k:>3} icp {:.1}cm/{:.2}deg -> {:.2}cm/{:.2}deg visible {:?} {:.0}ms",
        e.icp_before.0,
        e.icp_before.1,
        e.icp_after.0,
        e.icp_after.1,
        e.visible
            .iter()
            .map(|&i| scene.objects[i].name.as_str())
            .collect::<Vec<_>>(),
        e.ms
    )];
    for ((id, t, v, s, r), b) in e.reports.iter().zip(&e.boxes) {
        out.push(format!(
            "      id {id:>2} -> {:<8} iou {v:.2} score {s:.2} r_move {r:.2}  c ({:.2},{:.2},{:.2}) size ({:.2},{:.2},{:.2}) yaw {:.2}",
            name(*t),
            b.center.x,
            b.center.y,
            b.center.z,
            2.0 * b.half.x,
            2.0 * b.half.y,
            2.0 * b.half.z,
            b.yaw
        ));
        if let Some(d) = e
            .boxes
            .iter()
            .position(|x| x == b)
            .and_then(|i| e.det.get(i))
        {
            out.push(format!(
                "          sift {:?} sem {:?} rect {:?}",
                d.sift, d.semantic, d.rect
            ));
        }
    }
    out
}

/// Area under the ROC curve of `pos` over `neg` (ties count half).
pub fn auc(pos: &[f32], neg: &[f32]) -> f32 {
    if pos.is_empty() || neg.is_empty() {
        return f32::NAN;
    }
    let mut s = 0.0f64;
    for p in pos {
        for n in neg {
            s += if p > n {
                1.0
            } else if p == n {
                0.5
            } else {
                0.0
            };
        }
    }
    (s / (pos.len() * neg.len()) as f64) as f32
}

/// The `q` quantile of the finite values of `v` (nearest rank), NaN when none.
pub fn quantile(v: &[f32], q: f32) -> f32 {
    let mut v: Vec<f32> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f32 * q).round() as usize]
}

/// The upper median of `v` (sorted in place), NaN when empty.
pub fn median_f64(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A JSON number, or null for NaN and infinities.
pub fn num(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roc_area_and_quantiles() {
        assert_eq!(auc(&[1.0, 2.0], &[0.0]), 1.0);
        assert_eq!(auc(&[1.0], &[1.0]), 0.5);
        assert!(auc(&[], &[1.0]).is_nan());
        assert_eq!(quantile(&[3.0, 1.0, 2.0, f32::NAN], 0.5), 2.0);
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(median_f64(&mut [4.0, 1.0, 3.0, 2.0]), 3.0);
    }
}
