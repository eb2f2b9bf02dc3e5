//! The simulated robot: executes commands on the true scene, standing in for
//! Gazebo. Moving the base lands with a localization error (MODEL.md section
//! 1: sigma 3 cm, 1.5 deg) that the robot does not know; removal succeeds by
//! the object's true move-ability.

use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use world::robot::{Config, PoseError};
use world::{OBox, Scene};

use crate::robot_io::{Command, Robot, RobotError, SensorFrame, SimTruth, check_index};
use crate::state::RobotConf;

/// Noise of the simulated base localization.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LocalizationNoise {
    /// Standard deviation of x and y (m).
    pub sigma_xy: f32,
    /// Standard deviation of yaw (rad).
    pub sigma_yaw: f32,
}

impl Default for LocalizationNoise {
    fn default() -> Self {
        Self {
            sigma_xy: 0.03,
            sigma_yaw: 1.5f32.to_radians(),
        }
    }
}

/// The simulated robot on a scene.
pub struct SimRobot {
    pub scene: Scene,
    pub conf: Config,
    pub error: PoseError,
    pub present: Vec<bool>,
    pub noise: LocalizationNoise,
    /// Renders RGB-D frames when set (point-cloud perception needs them, the oracle not).
    renderer: Option<world::render::Renderer>,
    /// Sensor noise of rendered frames.
    pub sensor_noise: world::render::NoiseModel,
    rng: Pcg64Mcg,
}

impl SimRobot {
    /// A robot at the scene's start configuration, with its own seeded rng.
    pub fn new(scene: Scene, noise: LocalizationNoise, render: bool, seed: u64) -> Self {
        let conf = scene.robot.start;
        let present = vec![true; scene.objects.len()];
        let renderer = render.then(|| world::render::Renderer::new(&scene));
        let sensor_noise = world::render::NoiseModel::realistic();
        Self {
            scene,
            conf,
            error: PoseError::ZERO,
            present,
            noise,
            renderer,
            sensor_noise,
            rng: Pcg64Mcg::seed_from_u64(seed),
        }
    }

    /// The scene object an estimated box refers to: among the present ones
    /// whose box overlaps it, the one whose centre is nearest, within 15 cm.
    /// Overlap is required so that a grasp or declare aimed at an empty spot
    /// (an object already put away, a box beside the target) does not land
    /// on a neighbour.
    pub fn match_object(&self, b: &OBox) -> Option<usize> {
        self.scene
            .objects
            .iter()
            .enumerate()
            .filter(|(i, o)| self.present[*i] && o.obox.overlaps(b, 0.0))
            .map(|(i, o)| (i, (o.obox.center - b.center).norm()))
            .filter(|(_, d)| *d < 0.15)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }

    fn gaussian(&mut self) -> f32 {
        std_normal(&mut self.rng)
    }

    fn true_camera(&self) -> Isometry3<f32> {
        self.scene
            .robot
            .camera_pose(&self.conf, &self.error)
            .unwrap_or_else(Isometry3::identity)
    }

    fn believed_camera(&self) -> Isometry3<f32> {
        self.scene
            .robot
            .camera_pose(&self.conf, &PoseError::ZERO)
            .unwrap_or_else(Isometry3::identity)
    }

    fn frame(&mut self, removed: Option<bool>, declared_target: Option<bool>) -> SensorFrame {
        self.frame_with(removed, None, declared_target)
    }

    fn frame_with(
        &mut self,
        removed: Option<bool>,
        removed_box: Option<OBox>,
        declared_target: Option<bool>,
    ) -> SensorFrame {
        let w = self.scene.robot.waypoints[self.conf.waypoint];
        let truth = SimTruth {
            camera_pose: self.true_camera(),
            present: self.present.clone(),
            declared_target,
        };
        let rgbd = self.render_frame(&truth.camera_pose);
        SensorFrame {
            conf: RobotConf {
                waypoint: self.conf.waypoint as u8,
                lift: self.conf.lift as u8,
                head: self.conf.head as u8,
            },
            believed_base: [w.x, w.y, w.yaw],
            believed_camera: self.believed_camera(),
            rgbd,
            removed,
            removed_box,
            truth: Some(truth),
        }
    }

    /// Renders from the true pose; the frame reports the believed pose, as a
    /// real robot's AMCL estimate would (ICP corrects it).
    fn render_frame(&mut self, true_pose: &Isometry3<f32>) -> Option<world::RgbdFrame> {
        let r = self.renderer.as_ref()?;
        let intr = self.scene.robot.intrinsics();
        let believed = self.believed_camera();
        let mut f = world::RgbdFrame {
            intrinsics: intr,
            color: Vec::new(),
            depth: Vec::new(),
            camera_pose: believed,
        };
        r.render_into(
            &self.present,
            true_pose,
            &believed,
            &intr,
            &self.sensor_noise,
            &mut self.rng,
            &mut f,
        );
        Some(f)
    }
}

impl Robot for SimRobot {
    fn execute(&mut self, command: Command) -> Result<SensorFrame, RobotError> {
        let r = &self.scene.robot;
        let (nw, nl, nh) = (r.waypoints.len(), r.lifts.len(), r.heads.len());
        match command {
            Command::MoveBase(i) => {
                check_index("waypoint", i, nw, command)?;
                self.conf.waypoint = i;
                let (sx, sy) = (self.noise.sigma_xy, self.noise.sigma_yaw);
                self.error = PoseError {
                    dx: sx * self.gaussian(),
                    dy: sx * self.gaussian(),
                    dyaw: sy * self.gaussian(),
                };
            }
            Command::MoveLift(k) => {
                check_index("lift", k, nl, command)?;
                self.conf.lift = k;
            }
            Command::MoveHead(j) => {
                check_index("head", j, nh, command)?;
                self.conf.head = j;
            }
            Command::Remove(b) => {
                let base = self.scene.robot.base_pose(self.conf.waypoint, &self.error);
                let ok = match (self.match_object(&b), base) {
                    (Some(i), Some(base)) => {
                        let o = &self.scene.objects[i];
                        let grasp = self.scene.robot.can_grasp(&base, &o.obox);
                        let success = grasp && self.rng.random::<f32>() < o.movable;
                        if success {
                            self.present[i] = false;
                        }
                        success
                    }
                    _ => false,
                };
                return Ok(self.frame_with(Some(ok), ok.then_some(b), None));
            }
            Command::Declare(b) => {
                let hit = self
                    .match_object(&b)
                    .is_some_and(|i| i == self.scene.target);
                return Ok(self.frame(None, Some(hit)));
            }
        }
        Ok(self.frame(None, None))
    }

    fn sense(&mut self) -> Result<SensorFrame, RobotError> {
        Ok(self.frame(None, None))
    }
}

pub use world::render::std_normal;

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn a_box_beside_an_object_is_not_that_object() {
        let scene = Scene::builtin("hidden_2").unwrap();
        let can = scene
            .objects
            .iter()
            .position(|o| o.name == "can_t")
            .unwrap();
        let robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), false, 1);
        let b = scene.objects[can].obox;
        assert_eq!(robot.match_object(&b), Some(can));
        let shifted = OBox {
            center: b.center + Vector3::new(0.02, 0.02, 0.0),
            ..b
        };
        assert_eq!(robot.match_object(&shifted), Some(can), "a few cm off");
        // 10 cm to the side: within 15 cm of the can's centre, but empty
        let beside = OBox {
            center: b.center + Vector3::new(0.0, 0.1, 0.0),
            ..b
        };
        assert_eq!(robot.match_object(&beside), None);
    }
}
