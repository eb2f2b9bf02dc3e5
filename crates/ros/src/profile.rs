//! A robot profile: every topic, action, frame and joint name the bridge
//! uses, with Fetch's names as defaults (`robots/fetch.toml` spells them
//! out), and the timeouts. Why a file: another robot, or a Fetch whose
//! camera driver is remapped, must not need a rebuild.

use serde::{Deserialize, Serialize};

/// Why a profile could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    #[error("cannot read robot profile {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("robot profile {path}: {source}")]
    Parse {
        path: String,
        #[source]
        source: toml::de::Error,
    },
    #[error("robot profile {path}: {field} {problem}")]
    Invalid {
        path: String,
        field: &'static str,
        problem: String,
    },
}

/// Names and limits of one robot's ROS interfaces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotProfile {
    /// The fixed frame goals and the camera pose are expressed in.
    pub map_frame: String,
    /// The robot's base frame (its floor projection is the believed base pose).
    pub base_frame: String,
    /// The optical frame of the head camera's colour and depth images.
    pub camera_frame: String,
    /// `move_base` action namespace (`<ns>/goal`, `<ns>/result`, ...).
    pub move_base_action: String,
    pub torso_action: String,
    pub torso_joint: String,
    pub head_action: String,
    pub head_pan_joint: String,
    pub head_tilt_joint: String,
    /// The action that grasps the object in a box and puts it away.
    pub remove_action: String,
    pub rgb_topic: String,
    pub depth_topic: String,
    pub camera_info_topic: String,
    pub tf_topic: String,
    pub tf_static_topic: String,
    /// The declared object's pose is published here.
    pub declare_topic: String,
    /// RViz markers of every step.
    pub markers_topic: String,
    /// Optional: a topic on which the robot asks the camera for a fresh
    /// frame (`std_msgs/Header`). Empty on a real Fetch, whose camera runs
    /// free; the simulated Fetch serves it so that a re-sense draws sensor
    /// noise exactly when the in-process simulator does.
    pub capture_topic: String,
    /// Optional: where a simulator reports whether a declare hit the true
    /// target (`std_msgs/Bool`). Empty on a real robot (no ground truth).
    pub sim_truth_topic: String,
    /// Seconds an action may take before the robot counts as lost.
    pub action_timeout_s: f64,
    /// Seconds to wait for a camera frame (and its transforms) after an action.
    pub frame_timeout_s: f64,
    /// Seconds to wait for the action servers and topics at start-up.
    pub connect_timeout_s: f64,
    /// Colour and depth frames within this many seconds are one RGB-D frame.
    pub sync_tolerance_s: f64,
    /// Seconds a joint trajectory is given to reach its point.
    pub joint_move_s: f64,
    /// Joint positions within this of a preset count as that preset.
    pub joint_tolerance: f64,
}

impl Default for RobotProfile {
    fn default() -> Self {
        Self {
            map_frame: "map".into(),
            base_frame: "base_link".into(),
            camera_frame: "head_camera_rgb_optical_frame".into(),
            move_base_action: "/move_base".into(),
            torso_action: "/torso_controller/follow_joint_trajectory".into(),
            torso_joint: "torso_lift_joint".into(),
            head_action: "/head_controller/follow_joint_trajectory".into(),
            head_pan_joint: "head_pan_joint".into(),
            head_tilt_joint: "head_tilt_joint".into(),
            remove_action: "/gpomcp/remove_object".into(),
            rgb_topic: "/head_camera/rgb/image_raw".into(),
            depth_topic: "/head_camera/depth_registered/image_raw".into(),
            camera_info_topic: "/head_camera/rgb/camera_info".into(),
            tf_topic: "/tf".into(),
            tf_static_topic: "/tf_static".into(),
            declare_topic: "/gpomcp/declared_object".into(),
            markers_topic: "/gpomcp/markers".into(),
            capture_topic: String::new(),
            sim_truth_topic: String::new(),
            action_timeout_s: 60.0,
            frame_timeout_s: 5.0,
            connect_timeout_s: 10.0,
            sync_tolerance_s: 0.02,
            joint_move_s: 2.0,
            joint_tolerance: 0.01,
        }
    }
}

impl RobotProfile {
    /// Fetch's names (what `robots/fetch.toml` holds).
    pub fn fetch() -> Self {
        Self::default()
    }

    /// The profile the simulated Fetch serves: Fetch's names plus the
    /// simulator's capture and truth topics.
    pub fn sim_fetch() -> Self {
        Self {
            capture_topic: "/gpomcp_sim/capture".into(),
            sim_truth_topic: "/gpomcp_sim/declared_target".into(),
            ..Self::default()
        }
    }

    /// Parses a profile file's text; `path` only names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, ProfileError> {
        let p: Self = toml::from_str(text).map_err(|source| ProfileError::Parse {
            path: path.into(),
            source,
        })?;
        p.validate(path)?;
        Ok(p)
    }

    pub fn load(path: &std::path::Path) -> Result<Self, ProfileError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Read {
            path: shown.clone(),
            source,
        })?;
        Self::parse(&text, &shown)
    }

    /// Refuses empty names where one is needed and non-positive timeouts.
    pub fn validate(&self, path: &str) -> Result<(), ProfileError> {
        let bad = |field: &'static str, problem: String| ProfileError::Invalid {
            path: path.into(),
            field,
            problem,
        };
        let names: [(&'static str, &str); 16] = [
            ("map_frame", &self.map_frame),
            ("base_frame", &self.base_frame),
            ("camera_frame", &self.camera_frame),
            ("move_base_action", &self.move_base_action),
            ("torso_action", &self.torso_action),
            ("torso_joint", &self.torso_joint),
            ("head_action", &self.head_action),
            ("head_pan_joint", &self.head_pan_joint),
            ("head_tilt_joint", &self.head_tilt_joint),
            ("remove_action", &self.remove_action),
            ("rgb_topic", &self.rgb_topic),
            ("depth_topic", &self.depth_topic),
            ("camera_info_topic", &self.camera_info_topic),
            ("tf_topic", &self.tf_topic),
            ("tf_static_topic", &self.tf_static_topic),
            ("declare_topic", &self.declare_topic),
        ];
        for (field, v) in names {
            if v.trim().is_empty() {
                return Err(bad(field, "must not be empty".into()));
            }
            if v.chars().any(char::is_whitespace) {
                return Err(bad(field, format!("must not contain spaces, got {v:?}")));
            }
        }
        let times: [(&'static str, f64); 6] = [
            ("action_timeout_s", self.action_timeout_s),
            ("frame_timeout_s", self.frame_timeout_s),
            ("connect_timeout_s", self.connect_timeout_s),
            ("sync_tolerance_s", self.sync_tolerance_s),
            ("joint_move_s", self.joint_move_s),
            ("joint_tolerance", self.joint_tolerance),
        ];
        for (field, v) in times {
            if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
                return Err(bad(field, format!("must be in (0, 3600], got {v}")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fetch_file_is_the_default() {
        let text = include_str!("../../../robots/fetch.toml");
        let p = RobotProfile::parse(text, "robots/fetch.toml").unwrap();
        assert_eq!(p, RobotProfile::fetch());
    }

    #[test]
    fn bad_profiles_name_the_field() {
        let e = RobotProfile::parse("rgb_topic = \"\"", "x.toml").unwrap_err();
        assert!(e.to_string().contains("rgb_topic must not be empty"), "{e}");
        let e = RobotProfile::parse("action_timeout_s = -1.0", "x.toml").unwrap_err();
        assert!(e.to_string().contains("action_timeout_s must be in"), "{e}");
        let e = RobotProfile::parse("rgb_topik = \"/a\"", "x.toml").unwrap_err();
        assert!(e.to_string().contains("rgb_topik"), "{e}");
        let e = RobotProfile::parse("frame_timeout_s = nan", "x.toml").unwrap_err();
        assert!(e.to_string().contains("frame_timeout_s"), "{e}");
    }
}
