//! What the bridge and the simulated Fetch share on the network side: a
//! tokio runtime of their own (the planner is synchronous), node start-up
//! with a timeout, the actionlib message shapes, and raw-byte subscriptions
//! decoded by us, so that a malformed message is counted and skipped with
//! its reason rather than ending a subscription.

use std::sync::Arc;
use std::time::Duration;

use roslibrust::RosMessageType;
use roslibrust::ros1::NodeHandle;

use crate::msgs::{
    FollowJointTrajectoryActionGoal, FollowJointTrajectoryActionResult, FollowJointTrajectoryGoal,
    GoalID, GoalStatus, Header, MoveBaseActionGoal, MoveBaseActionResult, MoveBaseGoal,
    RemoveObjectActionGoal, RemoveObjectActionResult, RemoveObjectGoal, Time,
};

/// Why the ROS side could not be used.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("cannot start the async runtime")]
    Runtime(#[source] std::io::Error),
    #[error(
        "no ROS master at {uri} within {secs:.1} s (is roscore/rosmaster running? is ROS_MASTER_URI right?)"
    )]
    NoMaster { uri: String, secs: f64 },
    #[error("ROS master at {uri} refused node {name}")]
    Node {
        uri: String,
        name: String,
        #[source]
        source: roslibrust::ros1::NodeError,
    },
    #[error("cannot {what} {topic}")]
    Topic {
        what: &'static str,
        topic: String,
        #[source]
        source: roslibrust::ros1::NodeError,
    },
    #[error("{0}")]
    Missing(String),
}

/// A multi-threaded runtime: subscriptions keep receiving on its workers
/// while the planner thinks between commands.
pub fn runtime() -> Result<tokio::runtime::Runtime, NodeError> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(NodeError::Runtime)
}

/// Connects a node, giving up after `secs`.
pub async fn connect(uri: &str, name: &str, secs: f64) -> Result<NodeHandle, NodeError> {
    match tokio::time::timeout(Duration::from_secs_f64(secs), NodeHandle::new(uri, name)).await {
        Err(_) => Err(NodeError::NoMaster {
            uri: uri.into(),
            secs,
        }),
        Ok(Err(source)) => Err(NodeError::Node {
            uri: uri.into(),
            name: name.into(),
            source,
        }),
        Ok(Ok(nh)) => Ok(nh),
    }
}

/// The master URI: `flag`, else `ROS_MASTER_URI`, else ROS's default.
pub fn master_uri(flag: Option<&str>) -> String {
    flag.map(str::to_string)
        .or_else(|| {
            std::env::var("ROS_MASTER_URI")
                .ok()
                .filter(|s| !s.is_empty())
        })
        .unwrap_or_else(|| "http://localhost:11311".into())
}

pub async fn advertise<T: RosMessageType>(
    nh: &NodeHandle,
    topic: &str,
    queue: usize,
    latch: bool,
) -> Result<roslibrust::ros1::Publisher<T>, NodeError> {
    nh.advertise::<T>(topic, queue, latch)
        .await
        .map_err(|source| NodeError::Topic {
            what: "advertise",
            topic: topic.into(),
            source,
        })
}

/// Subscribes to raw bytes and spawns a task that decodes each message and
/// hands it (with the time deserialising took) to `f`; undecodable ones go
/// to `bad` with the reason.
pub async fn subscribe_decoded<T, F, B>(
    nh: &NodeHandle,
    topic: &str,
    queue: usize,
    mut f: F,
    mut bad: B,
) -> Result<tokio::task::JoinHandle<()>, NodeError>
where
    T: RosMessageType,
    F: FnMut(T, Duration) + Send + 'static,
    B: FnMut(String) + Send + 'static,
{
    let mut sub = nh
        .subscribe_any(topic, queue)
        .await
        .map_err(|source| NodeError::Topic {
            what: "subscribe to",
            topic: topic.into(),
            source,
        })?;
    let topic = topic.to_string();
    Ok(tokio::spawn(async move {
        while let Some(msg) = sub.next().await {
            match msg {
                Ok(bytes) => {
                    let t = std::time::Instant::now();
                    match crate::msgs::from_wire::<T>(&bytes) {
                        Ok(m) => f(m, t.elapsed()),
                        Err(e) => bad(format!(
                            "{topic}: undecodable {}: {e}",
                            T::DESCRIPTION.ros_type_name
                        )),
                    }
                }
                // Lagging behind a fast camera drops old frames, as a queue would.
                Err(e) => bad(format!("{topic}: {e}")),
            }
        }
    }))
}

/// The goal side of an actionlib action (`<ns>/goal`).
pub trait ActionGoal: RosMessageType {
    type Goal: Clone + Send + 'static;
    fn new(header: Header, goal_id: GoalID, goal: Self::Goal) -> Self;
    fn goal_id(&self) -> &GoalID;
    fn goal(&self) -> &Self::Goal;
}

/// The result side (`<ns>/result`).
pub trait ActionResult: RosMessageType {
    type Payload: Clone + Default + Send + 'static;
    fn new(header: Header, status: GoalStatus, result: Self::Payload) -> Self;
    fn header(&self) -> &Header;
    fn status(&self) -> &GoalStatus;
    fn payload(&self) -> &Self::Payload;
}

macro_rules! action {
    ($goal:ty, $g:ty, $res:ty, $r:ty) => {
        impl ActionGoal for $goal {
            type Goal = $g;
            fn new(header: Header, goal_id: GoalID, goal: $g) -> Self {
                Self {
                    header,
                    goal_id,
                    goal,
                }
            }
            fn goal_id(&self) -> &GoalID {
                &self.goal_id
            }
            fn goal(&self) -> &$g {
                &self.goal
            }
        }
        impl ActionResult for $res {
            type Payload = $r;
            fn new(header: Header, status: GoalStatus, result: $r) -> Self {
                Self {
                    header,
                    status,
                    result,
                }
            }
            fn header(&self) -> &Header {
                &self.header
            }
            fn status(&self) -> &GoalStatus {
                &self.status
            }
            fn payload(&self) -> &$r {
                &self.result
            }
        }
    };
}

action!(
    MoveBaseActionGoal,
    MoveBaseGoal,
    MoveBaseActionResult,
    crate::msgs::MoveBaseResult
);
action!(
    FollowJointTrajectoryActionGoal,
    FollowJointTrajectoryGoal,
    FollowJointTrajectoryActionResult,
    crate::msgs::FollowJointTrajectoryResult
);
action!(
    RemoveObjectActionGoal,
    RemoveObjectGoal,
    RemoveObjectActionResult,
    crate::msgs::RemoveObjectResult
);

/// A shared publisher (roslibrust's is not `Clone`).
pub type Pub<T> = Arc<roslibrust::ros1::Publisher<T>>;

/// Wall-clock seconds between two ROS times (b - a).
pub fn secs_between(a: Time, b: Time) -> f64 {
    b.as_secs_f64() - a.as_secs_f64()
}
