//! ROS 1 for gpomcp: a [`search::robot::Robot`] over a rosmaster (the
//! bridge, [`bridge::RosRobot`]), and a simulated Fetch that serves the
//! same topics and actions from the world crate ([`simfetch`]).
//!
//! The message structs, the decoders, the transform buffer, the robot
//! profile and the RViz markers need no ROS and build by default (so their
//! tests, including the malformed-message fuzz, run in every `cargo test`);
//! the network side needs the `ros` feature (roslibrust, tokio and, through
//! roslibrust's HTTP client, the system's OpenSSL headers).

pub mod action;
pub mod decode;
pub mod defs;
pub mod markers;
pub mod msgs;
pub mod profile;
pub mod tf;

#[cfg(feature = "ros")]
pub mod bridge;
#[cfg(feature = "ros")]
pub mod node;
#[cfg(feature = "ros")]
pub mod simfetch;

pub use profile::{ProfileError, RobotProfile};
