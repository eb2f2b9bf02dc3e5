//! The bridge: [`search::robot_io::Robot`] over ROS 1.
//!
//! Commands become actionlib goals (move_base to the scene's waypoints in
//! the map frame, follow_joint_trajectory for the torso and head presets,
//! the remove action for a box); after the result the bridge takes the
//! first RGB-D pair stamped at or after the result and the camera pose from
//! `/tf` at that stamp. A declare is published as a pose and ends the
//! episode. An aborted or rejected goal is a failed action (the
//! configuration stays), never an error; a robot that stops talking is a
//! clear error within the profile's timeouts.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use roslibrust::RosMessageType;
use roslibrust::ros1::NodeHandle;
use search::robot_io::{Command, Robot, RobotError, SensorFrame, SimTruth, check_index};
use search::state::RobotConf;
use tokio::sync::Notify;
use tokio::task::JoinHandle;
use world::{OBox, RgbdFrame, RobotModel};

use crate::action;
use crate::decode;
use crate::msgs::{
    self, Bool, CameraInfo, FollowJointTrajectoryActionGoal, FollowJointTrajectoryActionResult,
    GoalID, GoalStatus, Header, Image, MarkerArray, MoveBaseActionGoal, MoveBaseActionResult,
    MoveBaseGoal, PoseStamped, RemoveObjectActionGoal, RemoveObjectActionResult, TFMessage, Time,
};
use crate::node::{self, ActionGoal, ActionResult, NodeError, Pub};
use crate::profile::RobotProfile;
use crate::tf::{TfBuffer, TfError};

/// Frames kept per image topic while waiting for their partner.
const KEEP_FRAMES: usize = 8;

/// What one frame cost the bridge, excluding the robot's motion.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTiming {
    /// Deserialising the colour and depth messages (receive side).
    pub deserialize_us: f64,
    /// Decoding them into an RGB-D frame (encodings, checks).
    pub decode_us: f64,
    /// Looking up and composing the camera pose.
    pub transform_us: f64,
    /// From the action's result (or the request) to a usable frame:
    /// waiting, not work (the robot's camera latency and rate).
    pub wait_ms: f64,
}

impl FrameTiming {
    /// Receive + decode + transform, in milliseconds.
    pub fn overhead_ms(&self) -> f64 {
        (self.deserialize_us + self.decode_us + self.transform_us) * 1e-3
    }
}

#[derive(Default)]
struct State {
    tf: TfBuffer,
    info: Option<CameraInfo>,
    /// (arrival order, deserialise time, image)
    rgb: VecDeque<(u64, Duration, Image)>,
    depth: VecDeque<(u64, Duration, Image)>,
    arrivals: u64,
    last_camera: Option<Instant>,
    results: HashMap<String, (GoalStatus, Time, Option<msgs::RemoveObjectResult>)>,
    truth: VecDeque<bool>,
    rejected_messages: u64,
    last_rejected: Option<String>,
}

struct Shared {
    state: Mutex<State>,
    notify: Notify,
}

impl State {
    /// Keeps an image with its arrival number, the last [`KEEP_FRAMES`] of
    /// its topic.
    fn keep_image(&mut self, is_rgb: bool, dt: Duration, img: Image) {
        self.arrivals += 1;
        self.last_camera = Some(Instant::now());
        let q = if is_rgb {
            &mut self.rgb
        } else {
            &mut self.depth
        };
        q.push_back((self.arrivals, dt, img));
        while q.len() > KEEP_FRAMES {
            q.pop_front();
        }
    }

    /// Drops the depth frames of `stamp` (a pair that would not decode) and
    /// counts `why` as rejected, to wait for the next pair; returns `why`.
    fn drop_pair(&mut self, stamp: Time, why: String) -> String {
        self.depth.retain(|(_, _, d)| d.header.stamp != stamp);
        self.rejected_messages += 1;
        self.last_rejected = Some(why.clone());
        why
    }
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic elsewhere while holding the lock leaves plain data behind.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn update(&self, f: impl FnOnce(&mut State)) {
        f(&mut self.lock());
        self.notify.notify_waiters();
    }

    fn reject(&self, why: String) {
        tracing::warn!("ignored a message: {why}");
        self.update(|s| {
            s.rejected_messages += 1;
            s.last_rejected = Some(why);
        });
    }
}

/// Publishes RViz markers from outside the episode loop (the observer
/// cannot borrow the robot while the loop does).
#[derive(Clone)]
pub struct MarkerSink {
    handle: tokio::runtime::Handle,
    publisher: Pub<MarkerArray>,
    pub frame: String,
}

impl MarkerSink {
    pub fn publish(&self, m: &MarkerArray) -> Result<(), String> {
        let p = self.publisher.clone();
        self.handle
            .block_on(async move { p.publish(m).await })
            .map_err(|e| format!("markers: {e}"))
    }
}

/// What the bridge publishes: the four action clients' goals, the declare,
/// the markers and the capture request.
struct Pubs {
    move_base: Pub<MoveBaseActionGoal>,
    torso: Pub<FollowJointTrajectoryActionGoal>,
    head: Pub<FollowJointTrajectoryActionGoal>,
    remove: Pub<RemoveObjectActionGoal>,
    declare: Pub<PoseStamped>,
    /// The declared box with its size, as a marker (RViz, and the simulator's judge).
    declare_box: Pub<MarkerArray>,
    markers: Pub<MarkerArray>,
    capture: Option<Pub<Header>>,
}

/// The ROS 1 robot.
pub struct RosRobot {
    rt: tokio::runtime::Runtime,
    _nh: roslibrust::ros1::NodeHandle,
    profile: RobotProfile,
    model: RobotModel,
    conf: RobotConf,
    shared: Arc<Shared>,
    pubs: Pubs,
    tasks: Vec<tokio::task::JoinHandle<()>>,
    goals_sent: u64,
    name: String,
    /// One entry per frame taken, in order.
    pub timings: Vec<FrameTiming>,
}

impl Drop for RosRobot {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

fn disconnected(e: impl std::fmt::Display) -> RobotError {
    RobotError::Disconnected(e.to_string())
}

impl RosRobot {
    /// Connects to the master, subscribes to the camera, TF and action
    /// results, advertises the goals and waits (up to
    /// `connect_timeout_s`) until the action servers listen and a
    /// camera_info arrived. `model` is the scene's robot: the waypoints,
    /// presets and camera range the planner's actions index.
    pub fn connect(
        master_uri: &str,
        profile: RobotProfile,
        model: RobotModel,
        start: world::Config,
    ) -> Result<Self, NodeError> {
        let rt = node::runtime()?;
        let name = format!("gpomcp_planner_{}", std::process::id());
        let shared = Arc::new(Shared {
            state: Mutex::new(State::default()),
            notify: Notify::new(),
        });
        let (nh, pubs, tasks) = rt.block_on(open(master_uri, &name, &profile, &shared))?;
        Ok(Self {
            rt,
            _nh: nh,
            profile,
            model,
            conf: RobotConf {
                waypoint: start.waypoint as u8,
                lift: start.lift as u8,
                head: start.head as u8,
            },
            shared,
            pubs,
            tasks,
            goals_sent: 0,
            name,
            timings: Vec::new(),
        })
    }
    /// A handle that publishes RViz markers.
    pub fn marker_sink(&self) -> MarkerSink {
        MarkerSink {
            handle: self.rt.handle().clone(),
            publisher: self.pubs.markers.clone(),
            frame: self.profile.map_frame.clone(),
        }
    }

    /// Messages refused so far (malformed, undecodable) and the last reason.
    pub fn rejected(&self) -> (u64, Option<String>) {
        let s = self.shared.lock();
        (s.rejected_messages, s.last_rejected.clone())
    }

    fn goal_id(&mut self, stamp: Time) -> GoalID {
        self.goals_sent += 1;
        GoalID {
            stamp,
            id: format!(
                "{}-{}-{}.{:09}",
                self.name, self.goals_sent, stamp.secs, stamp.nsecs
            ),
        }
    }

    /// Waits until `f` gives a value, the deadline passes (`Timeout`) or
    /// the camera falls silent for `frame_timeout_s` (`Disconnected`: a
    /// robot whose camera stops mid-action is gone).
    fn wait<T>(
        &self,
        secs: f64,
        what: &str,
        mut f: impl FnMut(&mut State) -> Option<Result<T, RobotError>>,
    ) -> Result<T, RobotError> {
        let shared = self.shared.clone();
        let silent = Duration::from_secs_f64(self.profile.frame_timeout_s);
        let camera = self.profile.rgb_topic.clone();
        let what = what.to_string();
        self.rt.block_on(async move {
            let deadline = Instant::now() + Duration::from_secs_f64(secs);
            loop {
                let notified = shared.notify.notified();
                tokio::pin!(notified);
                notified.as_mut().enable();
                {
                    let mut st = shared.lock();
                    if let Some(r) = f(&mut st) {
                        return r;
                    }
                    let quiet = st.last_camera.map_or(Duration::MAX, |t| t.elapsed());
                    if quiet > silent {
                        return Err(RobotError::Disconnected(format!(
                            "nothing on {camera} for {:.1} s while waiting for {what}",
                            quiet.min(Duration::from_secs(86400)).as_secs_f64()
                        )));
                    }
                }
                let now = Instant::now();
                if now >= deadline {
                    return Err(RobotError::Timeout(secs as f32));
                }
                // Wake at least every 100 ms to check the camera's silence.
                let nap = (deadline - now).min(Duration::from_millis(100));
                let _ = tokio::time::timeout(nap, notified).await;
            }
        })
    }

    /// Sends a goal and waits for its result: `Ok(true)` when it succeeded,
    /// `Ok(false)` when the server aborted, rejected or preempted it.
    fn run_goal<G: ActionGoal>(
        &mut self,
        publisher: Pub<G>,
        ns: &str,
        goal: G::Goal,
    ) -> Result<(bool, Time, Option<msgs::RemoveObjectResult>), RobotError> {
        let stamp = Time::now();
        let id = self.goal_id(stamp);
        let msg = G::new(action::header("", stamp), id.clone(), goal);
        let p = publisher.clone();
        self.rt
            .block_on(async move { p.publish(&msg).await })
            .map_err(|e| disconnected(format!("cannot send the goal to {ns}/goal: {e}")))?;
        let key = id.id.clone();
        let (status, rstamp, payload) = self.wait(
            self.profile.action_timeout_s,
            &format!("the result of {ns}"),
            |st| st.results.remove(&key).map(Ok),
        )?;
        let ok = status.status == msgs::status::SUCCEEDED;
        if !ok {
            tracing::warn!(
                "{ns}: goal {} ended {} ({})",
                key,
                msgs::status::name(status.status),
                status.text
            );
        }
        Ok((ok, rstamp, payload))
    }

    /// The first RGB-D pair stamped at or after `after` (or, with `None`,
    /// arriving after `arrivals`), decoded, with its camera pose.
    fn frame(
        &mut self,
        after: Option<Time>,
        arrivals: u64,
        started: Instant,
    ) -> Result<SensorFrame, RobotError> {
        let query = self.frame_query(after, arrivals, started);
        let mut last_problem: Option<String> = None;
        let mut timing = FrameTiming::default();
        let frame = self
            .wait(self.profile.frame_timeout_s, "a camera frame", |st| {
                query.take(st, &mut last_problem, &mut timing)
            })
            .map_err(|e| match (e, &last_problem) {
                (RobotError::Timeout(s), Some(p)) => {
                    RobotError::Disconnected(format!("no usable camera frame within {s:.1} s: {p}"))
                }
                (e, _) => e,
            })?;
        self.timings.push(timing);
        let (believed_base, camera, rgbd) = frame;
        Ok(SensorFrame {
            conf: self.conf,
            believed_base,
            believed_camera: camera,
            rgbd: Some(rgbd),
            removed: None,
            removed_box: None,
            truth: None,
        })
    }

    /// What [`Self::frame`] looks for, from the profile and the model.
    fn frame_query(&self, after: Option<Time>, arrivals: u64, started: Instant) -> FrameQuery {
        FrameQuery {
            after,
            arrivals,
            started,
            tol: self.profile.sync_tolerance_s,
            map: self.profile.map_frame.clone(),
            base: self.profile.base_frame.clone(),
            cam: self.profile.camera_frame.clone(),
            near: self.model.camera.near,
            far: self.model.camera.far,
            ref_yaw: self
                .model
                .waypoints
                .get(self.conf.waypoint as usize)
                .map_or(0.0, |w| w.yaw as f64),
        }
    }

    fn arrivals(&self) -> u64 {
        self.shared.lock().arrivals
    }

    fn joints(&mut self, head: bool, positions: Vec<f64>) -> Result<(bool, Time), RobotError> {
        let p = &self.profile;
        let (publisher, ns, names) = if head {
            (
                self.pubs.head.clone(),
                p.head_action.clone(),
                vec![p.head_pan_joint.clone(), p.head_tilt_joint.clone()],
            )
        } else {
            (
                self.pubs.torso.clone(),
                p.torso_action.clone(),
                vec![p.torso_joint.clone()],
            )
        };
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let goal = action::joint_goal(&refs, &positions, p.joint_move_s, Time::now());
        let (ok, t, _) = self.run_goal(publisher, &ns, goal)?;
        Ok((ok, t))
    }

    /// move_base to waypoint `i`; the configuration follows only when the
    /// goal succeeded. Returns the result's stamp.
    fn move_base(&mut self, i: usize, command: Command) -> Result<Time, RobotError> {
        check_index("waypoint", i, self.model.waypoints.len(), command)?;
        let goal = MoveBaseGoal {
            target_pose: action::waypoint_goal(
                &self.model.waypoints[i],
                &self.profile.map_frame,
                Time::now(),
            ),
        };
        let ns = self.profile.move_base_action.clone();
        let (ok, t, _) = self.run_goal(self.pubs.move_base.clone(), &ns, goal)?;
        if ok {
            self.conf.waypoint = i as u8;
        }
        Ok(t)
    }

    /// The torso to lift preset `k` (as [`Self::move_base`]).
    fn move_lift(&mut self, k: usize, command: Command) -> Result<Time, RobotError> {
        check_index("lift", k, self.model.lifts.len(), command)?;
        let (ok, t) = self.joints(false, vec![self.model.lifts[k] as f64])?;
        if ok {
            self.conf.lift = k as u8;
        }
        Ok(t)
    }

    /// The head to preset `j` (as [`Self::move_base`]).
    fn move_head(&mut self, j: usize, command: Command) -> Result<Time, RobotError> {
        check_index("head", j, self.model.heads.len(), command)?;
        let h = self.model.heads[j];
        let (ok, t) = self.joints(true, vec![h.pan as f64, h.tilt as f64])?;
        if ok {
            self.conf.head = j as u8;
        }
        Ok(t)
    }

    /// Picks box `b` away: the result's stamp, and whether it was removed.
    fn remove(&mut self, b: &OBox) -> Result<(Time, bool), RobotError> {
        let goal = action::remove_goal(b, &self.profile.map_frame, Time::now());
        let ns = self.profile.remove_action.clone();
        let (ok, t, r) = self.run_goal(self.pubs.remove.clone(), &ns, goal)?;
        Ok((t, ok && r.is_some_and(|r| r.removed)))
    }

    /// Declares box `b` (a pose, and the box as a marker), waits for the
    /// simulator's verdict when there is a simulator, and takes the frame
    /// after it (stamped after the declare with a simulator, else the next
    /// to arrive).
    fn declare(&mut self, b: &OBox) -> Result<SensorFrame, RobotError> {
        let stamp = Time::now();
        let started = Instant::now();
        let arrivals = self.arrivals();
        self.shared.lock().truth.clear();
        let msg = action::box_pose(b, &self.profile.map_frame, stamp);
        let boxed = declared_marker(b, &msg);
        let (p, pb) = (self.pubs.declare.clone(), self.pubs.declare_box.clone());
        self.rt
            .block_on(async move {
                p.publish(&msg).await?;
                pb.publish(&boxed).await
            })
            .map_err(|e| disconnected(format!("cannot publish the declare: {e}")))?;
        let truth = if self.profile.sim_truth_topic.is_empty() {
            None
        } else {
            Some(self.wait(
                self.profile.frame_timeout_s,
                "the simulator's declare verdict",
                |st| st.truth.pop_front().map(Ok),
            )?)
        };
        let mut f = if self.profile.sim_truth_topic.is_empty() {
            self.frame(None, arrivals, started)?
        } else {
            self.frame(Some(stamp), arrivals, started)?
        };
        f.truth = truth.map(|hit| SimTruth {
            camera_pose: f.believed_camera,
            present: Vec::new(),
            declared_target: Some(hit),
        });
        Ok(f)
    }
}

/// The node's side of [`RosRobot::connect`], in this order: connect,
/// subscribe (camera, TF, action results, the simulator's truth),
/// advertise, wait until the robot is ready.
async fn open(
    uri: &str,
    name: &str,
    p: &RobotProfile,
    shared: &Arc<Shared>,
) -> Result<(NodeHandle, Pubs, Vec<JoinHandle<()>>), NodeError> {
    let nh = node::connect(uri, name, p.connect_timeout_s).await?;
    let mut tasks = subscribe_camera(&nh, p, shared).await?;
    tasks.extend(subscribe_tf(&nh, p, shared).await?);
    tasks.extend(subscribe_results(&nh, p, shared).await?);
    if !p.sim_truth_topic.is_empty() {
        tasks.push(
            listen::<Bool>(&nh, &p.sim_truth_topic, 4, shared, |s, b, _| {
                s.update(|st| st.truth.push_back(b.data))
            })
            .await?,
        );
    }
    let pubs = Pubs::advertise(&nh, p).await?;
    wait_ready(p, &pubs, shared).await?;
    Ok((nh, pubs, tasks))
}

/// Subscribes to `topic` with `f` applied to each decoded message (and the
/// time deserialising it took); an undecodable one is counted as rejected.
async fn listen<T: RosMessageType>(
    nh: &NodeHandle,
    topic: &str,
    queue: usize,
    shared: &Arc<Shared>,
    mut f: impl FnMut(&Shared, T, Duration) + Send + 'static,
) -> Result<JoinHandle<()>, NodeError> {
    let (s, bad) = (shared.clone(), shared.clone());
    node::subscribe_decoded::<T, _, _>(
        nh,
        topic,
        queue,
        move |m, dt| f(&s, m, dt),
        move |why: String| bad.reject(why),
    )
    .await
}

/// The colour and depth images (each kept with its arrival number, the
/// last [`KEEP_FRAMES`] per topic) and camera_info.
async fn subscribe_camera(
    nh: &NodeHandle,
    p: &RobotProfile,
    shared: &Arc<Shared>,
) -> Result<Vec<JoinHandle<()>>, NodeError> {
    let mut tasks = Vec::new();
    for (topic, is_rgb) in [(&p.rgb_topic, true), (&p.depth_topic, false)] {
        tasks.push(
            listen::<Image>(nh, topic, 4, shared, move |s, img, dt| {
                s.update(|st| st.keep_image(is_rgb, dt, img))
            })
            .await?,
        );
    }
    tasks.push(
        listen::<CameraInfo>(nh, &p.camera_info_topic, 2, shared, |s, info, _| {
            s.update(|st| {
                st.last_camera = Some(Instant::now());
                st.info = Some(info);
            })
        })
        .await?,
    );
    Ok(tasks)
}

/// `/tf` and `/tf_static` into the transform buffer.
async fn subscribe_tf(
    nh: &NodeHandle,
    p: &RobotProfile,
    shared: &Arc<Shared>,
) -> Result<Vec<JoinHandle<()>>, NodeError> {
    let mut tasks = Vec::new();
    for (topic, is_static) in [(&p.tf_topic, false), (&p.tf_static_topic, true)] {
        tasks.push(
            listen::<TFMessage>(nh, topic, 100, shared, move |s, m, _| {
                insert_transforms(s, &m, is_static)
            })
            .await?,
        );
    }
    Ok(tasks)
}

/// Inserts a TF message's transforms; each one the buffer refuses is
/// counted as rejected (after the lock is released).
fn insert_transforms(s: &Shared, m: &TFMessage, is_static: bool) {
    let mut errs = Vec::new();
    s.update(|st| {
        for t in &m.transforms {
            if let Err(e) = st.tf.insert(t, is_static) {
                errs.push(e.to_string());
            }
        }
    });
    for e in errs {
        s.reject(e);
    }
}

/// Each action's `<ns>/result` (the head's only when its server is not the
/// torso's); the remove result keeps its payload.
async fn subscribe_results(
    nh: &NodeHandle,
    p: &RobotProfile,
    shared: &Arc<Shared>,
) -> Result<Vec<JoinHandle<()>>, NodeError> {
    let mut tasks = vec![
        results::<MoveBaseActionResult>(nh, &p.move_base_action, shared, |_| None).await?,
        results::<FollowJointTrajectoryActionResult>(nh, &p.torso_action, shared, |_| None).await?,
    ];
    if p.head_action != p.torso_action {
        tasks.push(
            results::<FollowJointTrajectoryActionResult>(nh, &p.head_action, shared, |_| None)
                .await?,
        );
    }
    tasks.push(
        results::<RemoveObjectActionResult>(nh, &p.remove_action, shared, |r| {
            Some(r.result.clone())
        })
        .await?,
    );
    Ok(tasks)
}

/// One action client's `<ns>/result`: status, stamp and `payload`, keyed
/// by goal id for [`RosRobot::run_goal`].
async fn results<R: ActionResult>(
    nh: &NodeHandle,
    ns: &str,
    shared: &Arc<Shared>,
    payload: fn(&R) -> Option<msgs::RemoveObjectResult>,
) -> Result<JoinHandle<()>, NodeError> {
    listen::<R>(nh, &format!("{ns}/result"), 10, shared, move |s, r, _| {
        let status = r.status().clone();
        let stamp = r.header().stamp;
        let payload = payload(&r);
        s.update(|st| {
            st.results
                .insert(status.goal_id.id.clone(), (status, stamp, payload));
        })
    })
    .await
}

/// One action client's `<ns>/goal`.
async fn goal_pub<G: ActionGoal>(nh: &NodeHandle, ns: &str) -> Result<Pub<G>, NodeError> {
    Ok(Arc::new(
        node::advertise::<G>(nh, &format!("{ns}/goal"), 4, false).await?,
    ))
}

impl Pubs {
    /// Advertises, in this order: the goals (the head's only when its
    /// server is not the torso's), the declare pose and box, the markers,
    /// the capture request.
    async fn advertise(nh: &NodeHandle, p: &RobotProfile) -> Result<Self, NodeError> {
        let move_base = goal_pub(nh, &p.move_base_action).await?;
        let torso = goal_pub(nh, &p.torso_action).await?;
        let head = if p.head_action == p.torso_action {
            torso.clone()
        } else {
            goal_pub(nh, &p.head_action).await?
        };
        let remove = goal_pub(nh, &p.remove_action).await?;
        let declare =
            Arc::new(node::advertise::<PoseStamped>(nh, &p.declare_topic, 4, true).await?);
        let declare_box = Arc::new(
            node::advertise::<MarkerArray>(nh, &format!("{}/box", p.declare_topic), 4, true)
                .await?,
        );
        let markers =
            Arc::new(node::advertise::<MarkerArray>(nh, &p.markers_topic, 2, true).await?);
        let capture = if p.capture_topic.is_empty() {
            None
        } else {
            Some(Arc::new(
                node::advertise::<Header>(nh, &p.capture_topic, 4, false).await?,
            ))
        };
        Ok(Self {
            move_base,
            torso,
            head,
            remove,
            declare,
            declare_box,
            markers,
            capture,
        })
    }

    /// Who does not listen yet: the action servers, the simulator on the
    /// declared box (when there is a simulator), the capture listener.
    fn not_listening(&self, p: &RobotProfile) -> Vec<String> {
        let mut missing = Vec::new();
        for (ns, ok) in [
            (&p.move_base_action, self.move_base.has_connected_clients()),
            (&p.torso_action, self.torso.has_connected_clients()),
            (&p.head_action, self.head.has_connected_clients()),
            (&p.remove_action, self.remove.has_connected_clients()),
        ] {
            if !ok {
                missing.push(format!("no action server listens on {ns}/goal"));
            }
        }
        if !p.sim_truth_topic.is_empty() && !self.declare_box.has_connected_clients() {
            missing.push(format!(
                "the simulator does not listen on {}/box",
                p.declare_topic
            ));
        }
        if let Some(c) = &self.capture
            && !c.has_connected_clients()
        {
            missing.push(format!("nobody listens on {}", p.capture_topic));
        }
        missing
    }
}

/// Waits for the servers and the camera: until every publisher has its
/// listener and a camera_info arrived, or `connect_timeout_s` passed.
async fn wait_ready(p: &RobotProfile, pubs: &Pubs, shared: &Shared) -> Result<(), NodeError> {
    let deadline = Instant::now() + Duration::from_secs_f64(p.connect_timeout_s);
    loop {
        let mut missing = pubs.not_listening(p);
        if shared.lock().info.is_none() {
            missing.push(format!("no camera_info on {}", p.camera_info_topic));
        }
        if missing.is_empty() {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err(NodeError::Missing(format!(
                "the robot is not ready after {:.1} s: {}",
                p.connect_timeout_s,
                missing.join("; ")
            )));
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}
/// A frame taken: the believed base `(x, y, yaw)`, the camera pose, the
/// decoded RGB-D frame.
type Taken = ([f32; 3], Isometry3<f32>, RgbdFrame);

/// What [`RosRobot::frame`] waits for: the pair (stamped at or after
/// `after`, else arriving after `arrivals`, colour and depth within `tol`
/// seconds), the frames of its pose, the camera's range, and the yaw of
/// the current waypoint (the branch the believed yaw is read in).
struct FrameQuery {
    after: Option<Time>,
    arrivals: u64,
    started: Instant,
    tol: f64,
    map: String,
    base: String,
    cam: String,
    near: f32,
    far: f32,
    ref_yaw: f64,
}

impl FrameQuery {
    /// One look under the lock: `None` to wait on (no fresh pair yet, its
    /// transforms still on their way, or a pair that would not decode,
    /// dropped; the reason in `last_problem`), an error for an unusable
    /// camera_info, else the frame, its costs in `timing`.
    fn take(
        &self,
        st: &mut State,
        last_problem: &mut Option<String>,
        timing: &mut FrameTiming,
    ) -> Option<Result<Taken, RobotError>> {
        let info = st.info.clone()?;
        let (rgb, depth, dt) = self.fresh_pair(st)?;
        let t0 = Instant::now();
        let stamp = depth.header.stamp;
        let (believed_base, camera) = match self.pose(&st.tf, stamp) {
            Ok(p) => p,
            Err(e) => {
                // NotYet: the transforms of this stamp are still on their way.
                *last_problem = Some(e.to_string());
                return None;
            }
        };
        let t1 = Instant::now();
        let intr = match decode::intrinsics(&info, self.near, self.far) {
            Ok(i) => i,
            Err(e) => {
                return Some(Err(RobotError::Disconnected(format!(
                    "unusable camera: {e}"
                ))));
            }
        };
        let rgbd = match decode::decode_rgbd(&rgb, &depth, &intr, camera) {
            Ok(f) => f,
            Err(e) => {
                // Drop the bad pair and wait for the next one.
                *last_problem = Some(st.drop_pair(stamp, e.to_string()));
                return None;
            }
        };
        let t2 = Instant::now();
        *timing = FrameTiming {
            deserialize_us: dt.as_secs_f64() * 1e6,
            decode_us: (t2 - t1).as_secs_f64() * 1e6,
            transform_us: (t1 - t0).as_secs_f64() * 1e6,
            wait_ms: self.started.elapsed().as_secs_f64() * 1e3,
        };
        Some(Ok((believed_base, camera, rgbd)))
    }

    /// The newest depth frame that qualifies, with a colour partner, and
    /// the time both took to deserialise.
    fn fresh_pair(&self, st: &State) -> Option<(Image, Image, Duration)> {
        st.depth.iter().rev().find_map(|(n, ddt, d)| {
            let fresh = match self.after {
                Some(t) => d.header.stamp >= t,
                None => *n > self.arrivals,
            };
            if !fresh {
                return None;
            }
            st.rgb
                .iter()
                .rev()
                .find(|(_, _, c)| {
                    node::secs_between(c.header.stamp, d.header.stamp).abs() <= self.tol
                })
                .map(|(_, cdt, c)| (c.clone(), d.clone(), *cdt + *ddt))
        })
    }

    /// The believed base `(x, y, yaw)` and the camera pose at `stamp`, the
    /// camera composed onto the base as `world::robot::camera_pose` does.
    fn pose(&self, tf: &TfBuffer, stamp: Time) -> Result<([f32; 3], Isometry3<f32>), TfError> {
        tf.planar(&self.map, &self.base, Some(stamp))
            .and_then(|[x, y, yaw]| {
                // The yaw in the branch of the waypoint's (a scene may
                // say 3.1416 where TF's quaternion gives -3.14158).
                let yaw = action::yaw_near(yaw, self.ref_yaw);
                let b = world::robot::planar(x as f32, y as f32, yaw as f32);
                Ok((
                    [x as f32, y as f32, yaw as f32],
                    tf.lookup_from(b, &self.base, &self.cam, Some(stamp))?,
                ))
            })
    }
}
/// The declared box as a marker at its declared pose (RViz, and the
/// simulator's judge).
fn declared_marker(b: &OBox, pose: &PoseStamped) -> MarkerArray {
    MarkerArray {
        markers: vec![crate::msgs::Marker {
            header: pose.header.clone(),
            ns: "declared".into(),
            kind: crate::msgs::marker::CUBE,
            pose: pose.pose,
            scale: action::box_size(b),
            color: crate::msgs::ColorRGBA {
                r: 1.0,
                g: 0.8,
                b: 0.0,
                a: 0.9,
            },
            ..Default::default()
        }],
    }
}

impl Robot for RosRobot {
    fn execute(&mut self, command: Command) -> Result<SensorFrame, RobotError> {
        let (stamp, removed) = match command {
            Command::MoveBase(i) => (self.move_base(i, command)?, None),
            Command::MoveLift(k) => (self.move_lift(k, command)?, None),
            Command::MoveHead(j) => (self.move_head(j, command)?, None),
            Command::Remove(b) => {
                let (t, removed) = self.remove(&b)?;
                (t, Some(removed))
            }
            Command::Declare(b) => return self.declare(&b),
        };
        let started = Instant::now();
        let arrivals = self.arrivals();
        let mut f = self.frame(Some(stamp), arrivals, started)?;
        f.removed = removed;
        f.removed_box = match (command, removed) {
            (Command::Remove(b), Some(true)) => Some(b),
            _ => None,
        };
        Ok(f)
    }
    fn sense(&mut self) -> Result<SensorFrame, RobotError> {
        let started = Instant::now();
        let arrivals = self.arrivals();
        match self.pubs.capture.clone() {
            Some(c) => {
                let stamp = Time::now();
                let h = action::header(&self.profile.camera_frame, stamp);
                self.rt
                    .block_on(async move { c.publish(&h).await })
                    .map_err(|e| disconnected(format!("cannot request a frame: {e}")))?;
                self.frame(Some(stamp), arrivals, started)
            }
            None => self.frame(None, arrivals, started),
        }
    }
}
