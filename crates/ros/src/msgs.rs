//! The ROS 1 messages the bridge and the simulated Fetch speak, written by
//! hand as serde structs in wire order (TCPROS serialises fields in
//! declaration order, little endian, arrays with a `u32` length unless
//! fixed-size).
//!
//! Why by hand rather than roslibrust's codegen: codegen needs the `.msg`
//! files of every package at build time, which the default build must not
//! require. The md5 sums and full definitions come from
//! `scripts/ros_msg_defs.py` (Debian's message packages, plus
//! `crates/ros/msg/` for `control_msgs` and `gpomcp_msgs`, which Debian
//! lacks) and are checked against `rosmsg md5` by the integration tests.

use serde::{Deserialize, Serialize};

use crate::defs;

/// Declares that a struct is a ROS message (only with the `ros` feature,
/// where roslibrust is present); the constants exist either way so that
/// tests and tools can compare them.
macro_rules! ros_message {
    ($t:ty, $name:literal, $md5:expr, $def:expr) => {
        impl RosType for $t {
            const NAME: &'static str = $name;
            const MD5: &'static str = $md5;
            const DEF: &'static str = $def;
        }
        #[cfg(feature = "ros")]
        impl roslibrust::RosMessageType for $t {
            const DESCRIPTION: roslibrust::MessageDescriptor =
                roslibrust::MessageDescriptor::new::<Self>($name, $md5, $def, "", &[0; 32]);
        }
    };
}

/// Decodes one TCPROS message (4-byte little-endian length, then the
/// fields). The length must match the bytes given: the deserialiser trusts
/// it to bound every array it allocates, so a forged length must never
/// reach it (roslibrust's transport reads exactly that many bytes; this
/// check makes the same true of bytes from anywhere else).
pub fn from_wire<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    let Some(head) = bytes.get(..4) else {
        return Err(format!(
            "{} bytes: shorter than the 4-byte length",
            bytes.len()
        ));
    };
    let n = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
    if n != bytes.len() - 4 {
        return Err(format!(
            "length field says {n} bytes, {} follow",
            bytes.len() - 4
        ));
    }
    roslibrust_serde_rosmsg::from_slice(bytes).map_err(|e| e.to_string())
}

/// Encodes one message as TCPROS sends it.
pub fn to_wire<T: Serialize>(m: &T) -> Result<Vec<u8>, String> {
    roslibrust_serde_rosmsg::to_vec(m).map_err(|e| e.to_string())
}

/// A message type's ROS identity, available without roslibrust.
pub trait RosType {
    const NAME: &'static str;
    const MD5: &'static str;
    const DEF: &'static str;
}

/// `uint8[]` as one byte block: element-wise serde would cost milliseconds
/// per 320x240 image, a bulk copy microseconds.
mod bytes {
    use serde::{Deserializer, Serializer, de};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    struct V;
    impl<'de> de::Visitor<'de> for V {
        type Value = Vec<u8>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a uint8 array")
        }
        fn visit_byte_buf<E: de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
            Ok(v)
        }
        fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
            Ok(v.to_vec())
        }
        fn visit_seq<A: de::SeqAccess<'de>>(self, mut a: A) -> Result<Vec<u8>, A::Error> {
            let mut out = Vec::with_capacity(a.size_hint().unwrap_or(0).min(1 << 20));
            while let Some(b) = a.next_element()? {
                out.push(b);
            }
            Ok(out)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        d.deserialize_byte_buf(V)
    }
}

/// ROS `time`.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    pub secs: u32,
    pub nsecs: u32,
}

impl Time {
    /// Seconds since the epoch.
    pub fn as_secs_f64(self) -> f64 {
        self.secs as f64 + self.nsecs as f64 * 1e-9
    }

    /// The wall clock now (ROS 1 without `/use_sim_time` stamps with it).
    pub fn now() -> Self {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Self {
            secs: d.as_secs() as u32,
            nsecs: d.subsec_nanos(),
        }
    }
}

/// ROS `duration`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RosDuration {
    pub secs: i32,
    pub nsecs: i32,
}

impl RosDuration {
    pub fn from_secs_f64(s: f64) -> Self {
        let secs = s.floor();
        Self {
            secs: secs as i32,
            nsecs: ((s - secs) * 1e9) as i32,
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub seq: u32,
    pub stamp: Time,
    pub frame_id: String,
}
ros_message!(
    Header,
    "std_msgs/Header",
    defs::STD_MSGS_HEADER_MD5,
    defs::STD_MSGS_HEADER_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Bool {
    pub data: bool,
}
ros_message!(
    Bool,
    "std_msgs/Bool",
    defs::STD_MSGS_BOOL_MD5,
    defs::STD_MSGS_BOOL_DEF
);

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}
ros_message!(
    PoseStamped,
    "geometry_msgs/PoseStamped",
    defs::GEOMETRY_MSGS_POSESTAMPED_MD5,
    defs::GEOMETRY_MSGS_POSESTAMPED_DEF
);

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}
ros_message!(
    TFMessage,
    "tf2_msgs/TFMessage",
    defs::TF2_MSGS_TFMESSAGE_MD5,
    defs::TF2_MSGS_TFMESSAGE_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    #[serde(with = "bytes")]
    pub data: Vec<u8>,
}
ros_message!(
    Image,
    "sensor_msgs/Image",
    defs::SENSOR_MSGS_IMAGE_MD5,
    defs::SENSOR_MSGS_IMAGE_DEF
);

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    pub x_offset: u32,
    pub y_offset: u32,
    pub height: u32,
    pub width: u32,
    pub do_rectify: bool,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    #[serde(rename = "D")]
    pub d: Vec<f64>,
    #[serde(rename = "K")]
    pub k: [f64; 9],
    #[serde(rename = "R")]
    pub r: [f64; 9],
    #[serde(rename = "P")]
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: RegionOfInterest,
}
ros_message!(
    CameraInfo,
    "sensor_msgs/CameraInfo",
    defs::SENSOR_MSGS_CAMERAINFO_MD5,
    defs::SENSOR_MSGS_CAMERAINFO_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GoalID {
    pub stamp: Time,
    pub id: String,
}
ros_message!(
    GoalID,
    "actionlib_msgs/GoalID",
    defs::ACTIONLIB_MSGS_GOALID_MD5,
    defs::ACTIONLIB_MSGS_GOALID_DEF
);

/// actionlib's goal states (actionlib_msgs/GoalStatus constants).
pub mod status {
    pub const PENDING: u8 = 0;
    pub const ACTIVE: u8 = 1;
    pub const PREEMPTED: u8 = 2;
    pub const SUCCEEDED: u8 = 3;
    pub const ABORTED: u8 = 4;
    pub const REJECTED: u8 = 5;
    pub const RECALLED: u8 = 8;
    pub const LOST: u8 = 9;

    /// The constant's name, for error messages.
    pub fn name(s: u8) -> &'static str {
        match s {
            0 => "PENDING",
            1 => "ACTIVE",
            2 => "PREEMPTED",
            3 => "SUCCEEDED",
            4 => "ABORTED",
            5 => "REJECTED",
            6 => "PREEMPTING",
            7 => "RECALLING",
            8 => "RECALLED",
            9 => "LOST",
            _ => "an unknown status",
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalStatus {
    pub goal_id: GoalID,
    pub status: u8,
    pub text: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalStatusArray {
    pub header: Header,
    pub status_list: Vec<GoalStatus>,
}
ros_message!(
    GoalStatusArray,
    "actionlib_msgs/GoalStatusArray",
    defs::ACTIONLIB_MSGS_GOALSTATUSARRAY_MD5,
    defs::ACTIONLIB_MSGS_GOALSTATUSARRAY_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MoveBaseGoal {
    pub target_pose: PoseStamped,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MoveBaseActionGoal {
    pub header: Header,
    pub goal_id: GoalID,
    pub goal: MoveBaseGoal,
}
ros_message!(
    MoveBaseActionGoal,
    "move_base_msgs/MoveBaseActionGoal",
    defs::MOVE_BASE_MSGS_MOVEBASEACTIONGOAL_MD5,
    defs::MOVE_BASE_MSGS_MOVEBASEACTIONGOAL_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MoveBaseResult {}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MoveBaseActionResult {
    pub header: Header,
    pub status: GoalStatus,
    pub result: MoveBaseResult,
}
ros_message!(
    MoveBaseActionResult,
    "move_base_msgs/MoveBaseActionResult",
    defs::MOVE_BASE_MSGS_MOVEBASEACTIONRESULT_MD5,
    defs::MOVE_BASE_MSGS_MOVEBASEACTIONRESULT_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MoveBaseFeedback {
    pub base_position: PoseStamped,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MoveBaseActionFeedback {
    pub header: Header,
    pub status: GoalStatus,
    pub feedback: MoveBaseFeedback,
}
ros_message!(
    MoveBaseActionFeedback,
    "move_base_msgs/MoveBaseActionFeedback",
    defs::MOVE_BASE_MSGS_MOVEBASEACTIONFEEDBACK_MD5,
    defs::MOVE_BASE_MSGS_MOVEBASEACTIONFEEDBACK_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub accelerations: Vec<f64>,
    pub effort: Vec<f64>,
    pub time_from_start: RosDuration,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub points: Vec<JointTrajectoryPoint>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTolerance {
    pub name: String,
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryGoal {
    pub trajectory: JointTrajectory,
    pub path_tolerance: Vec<JointTolerance>,
    pub goal_tolerance: Vec<JointTolerance>,
    pub goal_time_tolerance: RosDuration,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryActionGoal {
    pub header: Header,
    pub goal_id: GoalID,
    pub goal: FollowJointTrajectoryGoal,
}
ros_message!(
    FollowJointTrajectoryActionGoal,
    "control_msgs/FollowJointTrajectoryActionGoal",
    defs::CONTROL_MSGS_FOLLOWJOINTTRAJECTORYACTIONGOAL_MD5,
    defs::CONTROL_MSGS_FOLLOWJOINTTRAJECTORYACTIONGOAL_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryResult {
    pub error_code: i32,
    pub error_string: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryActionResult {
    pub header: Header,
    pub status: GoalStatus,
    pub result: FollowJointTrajectoryResult,
}
ros_message!(
    FollowJointTrajectoryActionResult,
    "control_msgs/FollowJointTrajectoryActionResult",
    defs::CONTROL_MSGS_FOLLOWJOINTTRAJECTORYACTIONRESULT_MD5,
    defs::CONTROL_MSGS_FOLLOWJOINTTRAJECTORYACTIONRESULT_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RemoveObjectGoal {
    pub pose: PoseStamped,
    pub size: Vector3,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RemoveObjectActionGoal {
    pub header: Header,
    pub goal_id: GoalID,
    pub goal: RemoveObjectGoal,
}
ros_message!(
    RemoveObjectActionGoal,
    "gpomcp_msgs/RemoveObjectActionGoal",
    defs::GPOMCP_MSGS_REMOVEOBJECTACTIONGOAL_MD5,
    defs::GPOMCP_MSGS_REMOVEOBJECTACTIONGOAL_DEF
);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RemoveObjectResult {
    pub removed: bool,
    pub message: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RemoveObjectActionResult {
    pub header: Header,
    pub status: GoalStatus,
    pub result: RemoveObjectResult,
}
ros_message!(
    RemoveObjectActionResult,
    "gpomcp_msgs/RemoveObjectActionResult",
    defs::GPOMCP_MSGS_REMOVEOBJECTACTIONRESULT_MD5,
    defs::GPOMCP_MSGS_REMOVEOBJECTACTIONRESULT_DEF
);

/// visualization_msgs/Marker types and actions.
pub mod marker {
    pub const CUBE: i32 = 1;
    pub const CUBE_LIST: i32 = 6;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const ADD: i32 = 0;
    pub const DELETEALL: i32 = 3;
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub kind: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    pub lifetime: RosDuration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_use_embedded_materials: bool,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}
ros_message!(
    MarkerArray,
    "visualization_msgs/MarkerArray",
    defs::VISUALIZATION_MSGS_MARKERARRAY_MD5,
    defs::VISUALIZATION_MSGS_MARKERARRAY_DEF
);

/// Every message type published or subscribed, for the md5 check against
/// the ROS tools: (name, md5).
pub const ALL: &[(&str, &str)] = &[
    (Header::NAME, Header::MD5),
    (Bool::NAME, Bool::MD5),
    (PoseStamped::NAME, PoseStamped::MD5),
    (TFMessage::NAME, TFMessage::MD5),
    (Image::NAME, Image::MD5),
    (CameraInfo::NAME, CameraInfo::MD5),
    (GoalID::NAME, GoalID::MD5),
    (GoalStatusArray::NAME, GoalStatusArray::MD5),
    (MoveBaseActionGoal::NAME, MoveBaseActionGoal::MD5),
    (MoveBaseActionResult::NAME, MoveBaseActionResult::MD5),
    (MoveBaseActionFeedback::NAME, MoveBaseActionFeedback::MD5),
    (
        FollowJointTrajectoryActionGoal::NAME,
        FollowJointTrajectoryActionGoal::MD5,
    ),
    (
        FollowJointTrajectoryActionResult::NAME,
        FollowJointTrajectoryActionResult::MD5,
    ),
    (RemoveObjectActionGoal::NAME, RemoveObjectActionGoal::MD5),
    (
        RemoveObjectActionResult::NAME,
        RemoveObjectActionResult::MD5,
    ),
    (MarkerArray::NAME, MarkerArray::MD5),
];
