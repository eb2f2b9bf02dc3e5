//! The robot the episode loop talks to (ARCHITECTURE.md: `Robot` is a trait).
//!
//! The simulated robot executes on the true scene; a real robot bridge is
//! another implementation of the same trait.

use nalgebra::Isometry3;
use world::{OBox, RgbdFrame};

use crate::state::RobotConf;

/// A command the robot can execute. Object commands carry the estimated box,
/// since the robot knows objects only through perception.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    MoveBase(usize),
    MoveLift(usize),
    MoveHead(usize),
    /// Grasp the object in this box and put it away.
    Remove(OBox),
    /// Announce this object as the target; the episode ends.
    Declare(OBox),
}

/// Ground truth that only a simulator can give: used by the oracle
/// perception and to score episodes, never by the planner.
#[derive(Clone, Debug, PartialEq)]
pub struct SimTruth {
    /// The camera pose the frame was really taken from.
    pub camera_pose: Isometry3<f32>,
    /// Which scene objects are still in the room (not removed).
    pub present: Vec<bool>,
    /// For a `Declare`: whether the declared box is the true target.
    pub declared_target: Option<bool>,
}

/// What the robot returns after every command.
#[derive(Clone, Debug)]
pub struct SensorFrame {
    /// The configuration now reached (indices into waypoints, lifts, heads).
    pub conf: RobotConf,
    /// The base pose the robot believes it has (AMCL/odometry), `(x, y, yaw)`.
    pub believed_base: [f32; 3],
    /// The camera pose the robot believes it has (camera -> world).
    pub believed_camera: Isometry3<f32>,
    /// The RGB-D frame, when the robot renders or captures one.
    pub rgbd: Option<RgbdFrame>,
    /// For a `Remove`: whether the object was grasped and put away.
    pub removed: Option<bool>,
    /// For a successful `Remove`: the box that was taken away.
    pub removed_box: Option<OBox>,
    /// Simulator ground truth; `None` on a real robot.
    pub truth: Option<SimTruth>,
}

/// Why a robot command failed.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("robot did not answer within {0:.1} s")]
    Timeout(f32),
    #[error("robot connection lost: {0}")]
    Disconnected(String),
    #[error("robot refused the command {command:?}: {reason}")]
    Refused { command: Command, reason: String },
}

/// Refuses `command` when its `what` index `i` is not below `n` (the
/// waypoints, lifts or heads the robot has): every robot checks a command
/// against its own model the same way, with the same words.
pub fn check_index(what: &str, i: usize, n: usize, command: Command) -> Result<(), RobotError> {
    if i < n {
        Ok(())
    } else {
        Err(RobotError::Refused {
            command,
            reason: format!("{what} index {i} out of range (have {n})"),
        })
    }
}

/// A robot, simulated or real.
pub trait Robot {
    /// Executes one command and reports the new sensor frame.
    fn execute(&mut self, command: Command) -> Result<SensorFrame, RobotError>;
    /// The sensor frame at the current configuration, without moving (the
    /// episode's first observation).
    fn sense(&mut self) -> Result<SensorFrame, RobotError>;
}
