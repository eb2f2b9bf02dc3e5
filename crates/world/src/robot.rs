//! The Fetch-like robot: base waypoints, torso lift, pan/tilt head, head
//! camera and arm reach, and the kinematic chain from a configuration to the
//! camera pose.
//!
//! Joint offsets follow the Fetch URDF (fetch_description, metres, parent frame):
//!
//! | joint | from -> to | offset (x, y, z) | motion |
//! |---|---|---|---|
//! | torso_lift | base_link -> torso_lift_link | (-0.086875, 0, 0.37743) | +z by lift |
//! | head_pan | torso_lift_link -> head_pan_link | (0.053125, 0, 0.603) | yaw by pan |
//! | head_tilt | head_pan_link -> head_tilt_link | (0.14253, 0, 0.057) | pitch by tilt (+ looks down) |
//! | head_camera | head_tilt_link -> head_camera_link | (0.055, 0, 0.0225) | fixed |
//! | shoulder_pan | torso_lift_link -> shoulder_pan_link | (0.119525, 0, 0.34858) | arm base |
//!
//! So the camera sits 1.0599 m + lift above the floor with the head level
//! and the shoulder at 0.726 m + lift (MODEL.md's "about 1.1 m" and "0.73 m").
//! The URDF's 2 cm lateral offset of the optical frame is dropped.

use crate::camera::Intrinsics;
use crate::geometry::OBox;
use crate::view::View;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// base_link -> torso_lift_link at lift 0.
pub const TORSO_OFFSET: [f32; 3] = [-0.086875, 0.0, 0.37743];
/// torso_lift_link -> head_pan_link.
pub const HEAD_PAN_OFFSET: [f32; 3] = [0.053125, 0.0, 0.603];
/// head_pan_link -> head_tilt_link.
pub const HEAD_TILT_OFFSET: [f32; 3] = [0.14253, 0.0, 0.057];
/// head_tilt_link -> head_camera_link.
pub const CAMERA_OFFSET: [f32; 3] = [0.055, 0.0, 0.0225];
/// torso_lift_link -> shoulder_pan_link.
pub const SHOULDER_OFFSET: [f32; 3] = [0.119525, 0.0, 0.34858];

/// A base waypoint on the floor: position and heading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    pub x: f32,
    pub y: f32,
    pub yaw: f32,
}

/// Localization error of the base, in the base's own frame: where the robot
/// really is relative to where it believes it is.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseError {
    pub dx: f32,
    pub dy: f32,
    pub dyaw: f32,
}

impl PoseError {
    pub const ZERO: PoseError = PoseError {
        dx: 0.0,
        dy: 0.0,
        dyaw: 0.0,
    };

    /// The error as an isometry applied on the right of the believed base pose.
    pub fn isometry(&self) -> Isometry3<f32> {
        planar(self.dx, self.dy, self.dyaw)
    }
}

/// A head preset: pan (rad, + turns left) and tilt (rad, + looks down).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Head {
    pub pan: f32,
    pub tilt: f32,
}

/// Indices into the waypoint, lift and head lists.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Config {
    pub waypoint: usize,
    pub lift: usize,
    pub head: usize,
}

/// Head camera parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSpec {
    /// Horizontal field of view (rad).
    pub hfov: f32,
    pub width: u32,
    pub height: u32,
    pub near: f32,
    pub far: f32,
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            hfov: 60f32.to_radians(),
            width: 320,
            height: 240,
            near: 0.35,
            far: 4.5,
        }
    }
}

/// Arm parameters for the remove action.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmSpec {
    /// Reach radius from the shoulder (m).
    pub reach: f32,
    /// Shoulder height above the floor at lift 0 (m).
    pub shoulder_height: f32,
    /// Largest graspable width (m).
    pub gripper_opening: f32,
}

impl Default for ArmSpec {
    fn default() -> Self {
        ArmSpec {
            reach: 0.95,
            shoulder_height: 0.73,
            gripper_opening: 0.10,
        }
    }
}

/// Everything the planner may set on the robot, from the scene file.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotModel {
    pub waypoints: Vec<Waypoint>,
    pub lifts: Vec<f32>,
    pub heads: Vec<Head>,
    pub start: Config,
    pub camera: CameraSpec,
    pub arm: ArmSpec,
}

/// A planar isometry (x, y, yaw) in 3D.
pub fn planar(x: f32, y: f32, yaw: f32) -> Isometry3<f32> {
    Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

fn translation(v: [f32; 3]) -> Isometry3<f32> {
    Isometry3::translation(v[0], v[1], v[2])
}

/// Rotation from the optical frame (x right, y down, z forward) to a ROS link
/// frame (x forward, y left, z up).
fn optical_to_link() -> UnitQuaternion<f32> {
    // Columns: optical x, y, z axes expressed in the link frame.
    let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Optical camera pose (camera -> world) for a base pose, lift height (m) and head angles.
pub fn camera_pose(base: &Isometry3<f32>, lift: f32, pan: f32, tilt: f32) -> Isometry3<f32> {
    let torso = translation([TORSO_OFFSET[0], TORSO_OFFSET[1], TORSO_OFFSET[2] + lift]);
    let pan_j = translation(HEAD_PAN_OFFSET) * Isometry3::rotation(Vector3::z() * pan);
    let tilt_j = translation(HEAD_TILT_OFFSET) * Isometry3::rotation(Vector3::y() * tilt);
    let cam = translation(CAMERA_OFFSET);
    let optical = Isometry3::from_parts(Translation3::identity(), optical_to_link());
    base * torso * pan_j * tilt_j * cam * optical
}

impl RobotModel {
    /// Base pose (base -> world) at waypoint `i` with a localization error.
    pub fn base_pose(&self, waypoint: usize, err: &PoseError) -> Option<Isometry3<f32>> {
        let w = self.waypoints.get(waypoint)?;
        Some(planar(w.x, w.y, w.yaw) * err.isometry())
    }

    /// Camera pose for a configuration, `None` when an index is out of range.
    pub fn camera_pose(&self, cfg: &Config, err: &PoseError) -> Option<Isometry3<f32>> {
        let base = self.base_pose(cfg.waypoint, err)?;
        let lift = *self.lifts.get(cfg.lift)?;
        let head = self.heads.get(cfg.head)?;
        Some(camera_pose(&base, lift, head.pan, head.tilt))
    }

    /// Intrinsics of the head camera at its configured resolution.
    pub fn intrinsics(&self) -> Intrinsics {
        self.intrinsics_at(self.camera.width, self.camera.height)
    }

    /// Intrinsics at another resolution with the same field of view.
    pub fn intrinsics_at(&self, width: u32, height: u32) -> Intrinsics {
        Intrinsics::from_hfov(
            width,
            height,
            self.camera.hfov,
            self.camera.near,
            self.camera.far,
        )
    }

    /// The precomputed [`View`] of a configuration.
    pub fn view(&self, cfg: &Config, err: &PoseError) -> Option<View> {
        Some(View::new(self.camera_pose(cfg, err)?, &self.intrinsics()))
    }

    /// Number of configurations (waypoints x lifts x heads).
    pub fn config_count(&self) -> usize {
        self.waypoints.len() * self.lifts.len() * self.heads.len()
    }

    /// Dense index of a configuration: `(waypoint * lifts + lift) * heads + head`.
    pub fn config_index(&self, cfg: &Config) -> usize {
        (cfg.waypoint * self.lifts.len() + cfg.lift) * self.heads.len() + cfg.head
    }

    /// Inverse of [`Self::config_index`].
    pub fn config_from_index(&self, i: usize) -> Config {
        let nh = self.heads.len().max(1);
        let nl = self.lifts.len().max(1);
        Config {
            waypoint: i / (nh * nl),
            lift: (i / nh) % nl,
            head: i % nh,
        }
    }

    /// One error-free view per configuration, indexed by [`Self::config_index`]:
    /// the table the planner caches.
    pub fn all_views(&self) -> Vec<View> {
        (0..self.config_count())
            .filter_map(|i| self.view(&self.config_from_index(i), &PoseError::ZERO))
            .collect()
    }

    /// Shoulder position (world) for a base pose and lift height. The shoulder
    /// height comes from [`ArmSpec::shoulder_height`]; its horizontal offset from the URDF.
    pub fn shoulder(&self, base: &Isometry3<f32>, lift: f32) -> Point3<f32> {
        let x = TORSO_OFFSET[0] + SHOULDER_OFFSET[0];
        base * Point3::new(x, 0.0, self.arm.shoulder_height + lift)
    }

    /// Whether the object's centre is inside the reach sphere.
    pub fn in_reach(&self, base: &Isometry3<f32>, lift: f32, obj: &OBox) -> bool {
        (obj.center - self.shoulder(base, lift)).norm() <= self.arm.reach
    }

    /// Whether the gripper can close on the object: its smaller horizontal side fits.
    pub fn fits_gripper(&self, obj: &OBox) -> bool {
        2.0 * obj.half.x.min(obj.half.y) <= self.arm.gripper_opening
    }

    /// Whether the object can be grasped from the base pose at some lift height
    /// (the remove action may raise the torso as part of the grasp).
    pub fn can_grasp(&self, base: &Isometry3<f32>, obj: &OBox) -> bool {
        self.fits_gripper(obj) && self.lifts.iter().any(|&l| self.in_reach(base, l, obj))
    }

    /// [`Self::can_grasp`] from waypoint `i` with no pose error.
    pub fn can_grasp_from(&self, waypoint: usize, obj: &OBox) -> bool {
        self.base_pose(waypoint, &PoseError::ZERO)
            .is_some_and(|b| self.can_grasp(&b, obj))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> RobotModel {
        RobotModel {
            waypoints: vec![Waypoint {
                x: 1.0,
                y: 2.0,
                yaw: std::f32::consts::FRAC_PI_2,
            }],
            lifts: vec![0.0, 0.19, 0.386],
            heads: vec![
                Head {
                    pan: 0.0,
                    tilt: 0.0,
                },
                Head {
                    pan: 0.0,
                    tilt: 0.8,
                },
                Head {
                    pan: 0.7,
                    tilt: 0.0,
                },
            ],
            start: Config::default(),
            camera: CameraSpec::default(),
            arm: ArmSpec::default(),
        }
    }

    #[test]
    fn camera_height_and_forward_axis() {
        let r = robot();
        let p = r
            .camera_pose(
                &Config {
                    waypoint: 0,
                    lift: 2,
                    head: 0,
                },
                &PoseError::ZERO,
            )
            .unwrap();
        let z = p.translation.vector.z;
        assert!((z - (1.0599 + 0.386)).abs() < 1e-3, "z = {z}");
        // Optical z looks along the base heading (+y in the world at yaw 90 deg).
        let fwd = p.rotation * Vector3::z();
        assert!((fwd - Vector3::y()).norm() < 1e-5, "{fwd:?}");
        // Optical y points down.
        assert!(((p.rotation * Vector3::y()) + Vector3::z()).norm() < 1e-5);
        // Camera is ahead of the base centre: x offsets sum to 0.16383 m.
        assert!((p.translation.vector.y - (2.0 + 0.16383)).abs() < 1e-4);
    }

    #[test]
    fn tilt_down_and_pan_left() {
        let r = robot();
        let down = r
            .camera_pose(
                &Config {
                    waypoint: 0,
                    lift: 0,
                    head: 1,
                },
                &PoseError::ZERO,
            )
            .unwrap();
        let f = down.rotation * Vector3::z();
        assert!((f.z + 0.8f32.sin()).abs() < 1e-5, "{f:?}");
        let left = r
            .camera_pose(
                &Config {
                    waypoint: 0,
                    lift: 0,
                    head: 2,
                },
                &PoseError::ZERO,
            )
            .unwrap();
        let f = left.rotation * Vector3::z();
        // Heading +y, panned left (+z rotation) -> towards -x.
        assert!(f.x < -0.6 && f.y > 0.7, "{f:?}");
    }

    #[test]
    fn pose_error_moves_camera() {
        let r = robot();
        let cfg = Config {
            waypoint: 0,
            lift: 0,
            head: 0,
        };
        let a = r.camera_pose(&cfg, &PoseError::ZERO).unwrap();
        let b = r
            .camera_pose(
                &cfg,
                &PoseError {
                    dx: 0.1,
                    dy: 0.0,
                    dyaw: 0.0,
                },
            )
            .unwrap();
        // dx is along the base heading (+y world).
        let d = b.translation.vector - a.translation.vector;
        assert!((d - Vector3::new(0.0, 0.1, 0.0)).norm() < 1e-5, "{d:?}");
    }

    #[test]
    fn reach_and_gripper() {
        let r = robot();
        let base = r.base_pose(0, &PoseError::ZERO).unwrap();
        let near = OBox::new(
            Point3::new(1.0, 2.6, 0.8),
            0.0,
            Vector3::new(0.066, 0.066, 0.12),
        );
        let far = OBox::new(
            Point3::new(1.0, 3.2, 0.8),
            0.0,
            Vector3::new(0.066, 0.066, 0.12),
        );
        let wide = OBox::new(
            Point3::new(1.0, 2.6, 0.8),
            0.0,
            Vector3::new(0.3, 0.2, 0.25),
        );
        assert!(r.can_grasp(&base, &near));
        assert!(!r.can_grasp(&base, &far));
        assert!(!r.can_grasp(&base, &wide));
        assert_eq!(
            r.config_from_index(r.config_index(&Config {
                waypoint: 0,
                lift: 2,
                head: 1
            })),
            Config {
                waypoint: 0,
                lift: 2,
                head: 1
            }
        );
    }
}
