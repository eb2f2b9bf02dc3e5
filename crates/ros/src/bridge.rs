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

use search::robot_io::{Command, Robot, RobotError, SensorFrame, SimTruth};
use search::state::RobotConf;
use tokio::sync::Notify;
use world::RobotModel;

use crate::action;
use crate::decode;
use crate::msgs::{
    self, Bool, CameraInfo, FollowJointTrajectoryActionGoal, FollowJointTrajectoryActionResult,
    GoalID, GoalStatus, Header, Image, MarkerArray, MoveBaseActionGoal, MoveBaseActionResult,
    MoveBaseGoal, PoseStamped, RemoveObjectActionGoal, RemoveObjectActionResult, TFMessage, Time,
};
use crate::node::{self, ActionGoal, ActionResult, NodeError, Pub};
use crate::profile::RobotProfile;
use crate::tf::TfBuffer;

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

/// The ROS 1 robot.
pub struct RosRobot {
    rt: tokio::runtime::Runtime,
    _nh: roslibrust::ros1::NodeHandle,
    profile: RobotProfile,
    model: RobotModel,
    conf: RobotConf,
    shared: Arc<Shared>,
    move_base: Pub<MoveBaseActionGoal>,
    torso: Pub<FollowJointTrajectoryActionGoal>,
    head: Pub<FollowJointTrajectoryActionGoal>,
    remove: Pub<RemoveObjectActionGoal>,
    declare: Pub<PoseStamped>,
    /// The declared box with its size, as a marker (RViz, and the simulator's judge).
    declare_box: Pub<MarkerArray>,
    markers: Pub<MarkerArray>,
    capture: Option<Pub<Header>>,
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
        let p = profile.clone();
        let shared = Arc::new(Shared {
            state: Mutex::new(State::default()),
            notify: Notify::new(),
        });
        let sh = shared.clone();
        let nm = name.clone();
        let uri = master_uri.to_string();
        let (nh, pubs, tasks) = rt.block_on(async move {
            let nh = node::connect(&uri, &nm, p.connect_timeout_s).await?;
            let mut tasks = Vec::new();
            let s = sh.clone();
            let bad = move |s: Arc<Shared>| move |why: String| s.reject(why);
            for (topic, is_rgb) in [(&p.rgb_topic, true), (&p.depth_topic, false)] {
                let s2 = s.clone();
                tasks.push(
                    node::subscribe_decoded::<Image, _, _>(
                        &nh,
                        topic,
                        4,
                        move |img, dt| {
                            s2.update(|st| {
                                st.arrivals += 1;
                                st.last_camera = Some(Instant::now());
                                let q = if is_rgb { &mut st.rgb } else { &mut st.depth };
                                q.push_back((st.arrivals, dt, img));
                                while q.len() > KEEP_FRAMES {
                                    q.pop_front();
                                }
                            })
                        },
                        bad(s.clone()),
                    )
                    .await?,
                );
            }
            let s2 = s.clone();
            tasks.push(
                node::subscribe_decoded::<CameraInfo, _, _>(
                    &nh,
                    &p.camera_info_topic,
                    2,
                    move |info, _| {
                        s2.update(|st| {
                            st.last_camera = Some(Instant::now());
                            st.info = Some(info);
                        })
                    },
                    bad(s.clone()),
                )
                .await?,
            );
            for (topic, is_static) in [(&p.tf_topic, false), (&p.tf_static_topic, true)] {
                let s2 = s.clone();
                tasks.push(
                    node::subscribe_decoded::<TFMessage, _, _>(
                        &nh,
                        topic,
                        100,
                        move |m, _| {
                            let mut errs = Vec::new();
                            s2.update(|st| {
                                for t in &m.transforms {
                                    if let Err(e) = st.tf.insert(t, is_static) {
                                        errs.push(e.to_string());
                                    }
                                }
                            });
                            for e in errs {
                                s2.reject(e);
                            }
                        },
                        bad(s.clone()),
                    )
                    .await?,
                );
            }
            macro_rules! results {
                ($t:ty, $ns:expr, $remove:expr) => {{
                    let s2 = s.clone();
                    tasks.push(
                        node::subscribe_decoded::<$t, _, _>(
                            &nh,
                            &format!("{}/result", $ns),
                            10,
                            move |r: $t, _| {
                                let st_ = r.status().clone();
                                let stamp = r.header().stamp;
                                let payload = $remove(&r);
                                s2.update(|st| {
                                    st.results
                                        .insert(st_.goal_id.id.clone(), (st_, stamp, payload));
                                })
                            },
                            bad(s.clone()),
                        )
                        .await?,
                    );
                }};
            }
            results!(
                MoveBaseActionResult,
                p.move_base_action,
                |_: &MoveBaseActionResult| None
            );
            results!(
                FollowJointTrajectoryActionResult,
                p.torso_action,
                |_: &FollowJointTrajectoryActionResult| None
            );
            if p.head_action != p.torso_action {
                results!(
                    FollowJointTrajectoryActionResult,
                    p.head_action,
                    |_: &FollowJointTrajectoryActionResult| None
                );
            }
            results!(
                RemoveObjectActionResult,
                p.remove_action,
                |r: &RemoveObjectActionResult| Some(r.result.clone())
            );
            if !p.sim_truth_topic.is_empty() {
                let s2 = s.clone();
                tasks.push(
                    node::subscribe_decoded::<Bool, _, _>(
                        &nh,
                        &p.sim_truth_topic,
                        4,
                        move |b, _| s2.update(|st| st.truth.push_back(b.data)),
                        bad(s.clone()),
                    )
                    .await?,
                );
            }
            let mb = Arc::new(
                node::advertise::<MoveBaseActionGoal>(
                    &nh,
                    &format!("{}/goal", p.move_base_action),
                    4,
                    false,
                )
                .await?,
            );
            let torso = Arc::new(
                node::advertise::<FollowJointTrajectoryActionGoal>(
                    &nh,
                    &format!("{}/goal", p.torso_action),
                    4,
                    false,
                )
                .await?,
            );
            let head = if p.head_action == p.torso_action {
                torso.clone()
            } else {
                Arc::new(
                    node::advertise::<FollowJointTrajectoryActionGoal>(
                        &nh,
                        &format!("{}/goal", p.head_action),
                        4,
                        false,
                    )
                    .await?,
                )
            };
            let remove = Arc::new(
                node::advertise::<RemoveObjectActionGoal>(
                    &nh,
                    &format!("{}/goal", p.remove_action),
                    4,
                    false,
                )
                .await?,
            );
            let declare =
                Arc::new(node::advertise::<PoseStamped>(&nh, &p.declare_topic, 4, true).await?);
            let declare_box = Arc::new(
                node::advertise::<MarkerArray>(&nh, &format!("{}/box", p.declare_topic), 4, true)
                    .await?,
            );
            let markers =
                Arc::new(node::advertise::<MarkerArray>(&nh, &p.markers_topic, 2, true).await?);
            let capture = if p.capture_topic.is_empty() {
                None
            } else {
                Some(Arc::new(
                    node::advertise::<Header>(&nh, &p.capture_topic, 4, false).await?,
                ))
            };
            // Wait for the servers and the camera.
            let deadline = Instant::now() + Duration::from_secs_f64(p.connect_timeout_s);
            loop {
                let mut missing = Vec::new();
                for (ns, ok) in [
                    (&p.move_base_action, mb.has_connected_clients()),
                    (&p.torso_action, torso.has_connected_clients()),
                    (&p.head_action, head.has_connected_clients()),
                    (&p.remove_action, remove.has_connected_clients()),
                ] {
                    if !ok {
                        missing.push(format!("no action server listens on {ns}/goal"));
                    }
                }
                if !p.sim_truth_topic.is_empty() && !declare_box.has_connected_clients() {
                    missing.push(format!(
                        "the simulator does not listen on {}/box",
                        p.declare_topic
                    ));
                }
                if let Some(c) = &capture
                    && !c.has_connected_clients()
                {
                    missing.push(format!("nobody listens on {}", p.capture_topic));
                }
                if sh.lock().info.is_none() {
                    missing.push(format!("no camera_info on {}", p.camera_info_topic));
                }
                if missing.is_empty() {
                    break;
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
            Ok::<_, NodeError>((
                nh,
                (
                    mb,
                    torso,
                    head,
                    remove,
                    declare,
                    declare_box,
                    markers,
                    capture,
                ),
                tasks,
            ))
        })?;
        let (move_base, torso, head, remove, declare, declare_box, markers, capture) = pubs;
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
            move_base,
            torso,
            head,
            remove,
            declare,
            declare_box,
            markers,
            capture,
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
            publisher: self.markers.clone(),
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
        let tol = self.profile.sync_tolerance_s;
        let (map, base, cam) = (
            self.profile.map_frame.clone(),
            self.profile.base_frame.clone(),
            self.profile.camera_frame.clone(),
        );
        let (near, far) = (self.model.camera.near, self.model.camera.far);
        let ref_yaw = self
            .model
            .waypoints
            .get(self.conf.waypoint as usize)
            .map_or(0.0, |w| w.yaw as f64);
        let mut last_problem: Option<String> = None;
        let mut timing = FrameTiming::default();
        let frame = self
            .wait(self.profile.frame_timeout_s, "a camera frame", |st| {
                let info = st.info.clone()?;
                // newest depth frame that qualifies, with a colour partner
                let pick = st.depth.iter().rev().find_map(|(n, ddt, d)| {
                    let fresh = match after {
                        Some(t) => d.header.stamp >= t,
                        None => *n > arrivals,
                    };
                    if !fresh {
                        return None;
                    }
                    st.rgb
                        .iter()
                        .rev()
                        .find(|(_, _, c)| {
                            node::secs_between(c.header.stamp, d.header.stamp).abs() <= tol
                        })
                        .map(|(_, cdt, c)| (c.clone(), d.clone(), *cdt + *ddt))
                })?;
                let (rgb, depth, dt) = pick;
                let t0 = Instant::now();
                let stamp = depth.header.stamp;
                let pose = st
                    .tf
                    .planar(&map, &base, Some(stamp))
                    .and_then(|[x, y, yaw]| {
                        // The yaw in the branch of the waypoint's (a scene may
                        // say 3.1416 where TF's quaternion gives -3.14158).
                        let yaw = action::yaw_near(yaw, ref_yaw);
                        let b = world::robot::planar(x as f32, y as f32, yaw as f32);
                        Ok((
                            [x as f32, y as f32, yaw as f32],
                            st.tf.lookup_from(b, &base, &cam, Some(stamp))?,
                        ))
                    });
                let (believed_base, camera) = match pose {
                    Ok(p) => p,
                    Err(e) => {
                        // NotYet: the transforms of this stamp are still on their way.
                        last_problem = Some(e.to_string());
                        return None;
                    }
                };
                let t1 = Instant::now();
                let intr = match decode::intrinsics(&info, near, far) {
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
                        let why = e.to_string();
                        st.depth.retain(|(_, _, d)| d.header.stamp != stamp);
                        st.rejected_messages += 1;
                        st.last_rejected = Some(why.clone());
                        last_problem = Some(why);
                        return None;
                    }
                };
                let t2 = Instant::now();
                timing = FrameTiming {
                    deserialize_us: dt.as_secs_f64() * 1e6,
                    decode_us: (t2 - t1).as_secs_f64() * 1e6,
                    transform_us: (t1 - t0).as_secs_f64() * 1e6,
                    wait_ms: started.elapsed().as_secs_f64() * 1e3,
                };
                Some(Ok((believed_base, camera, rgbd)))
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

    fn arrivals(&self) -> u64 {
        self.shared.lock().arrivals
    }

    fn check(&self, what: &str, i: usize, n: usize, command: Command) -> Result<(), RobotError> {
        if i < n {
            Ok(())
        } else {
            Err(RobotError::Refused {
                command,
                reason: format!("{what} index {i} out of range (have {n})"),
            })
        }
    }

    fn joints(&mut self, head: bool, positions: Vec<f64>) -> Result<(bool, Time), RobotError> {
        let p = &self.profile;
        let (publisher, ns, names) = if head {
            (
                self.head.clone(),
                p.head_action.clone(),
                vec![p.head_pan_joint.clone(), p.head_tilt_joint.clone()],
            )
        } else {
            (
                self.torso.clone(),
                p.torso_action.clone(),
                vec![p.torso_joint.clone()],
            )
        };
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let goal = action::joint_goal(&refs, &positions, p.joint_move_s, Time::now());
        let (ok, t, _) = self.run_goal(publisher, &ns, goal)?;
        Ok((ok, t))
    }
}

impl Robot for RosRobot {
    fn execute(&mut self, command: Command) -> Result<SensorFrame, RobotError> {
        let m = &self.model;
        let (nw, nl, nh) = (m.waypoints.len(), m.lifts.len(), m.heads.len());
        let map = self.profile.map_frame.clone();
        let (ok, stamp, removed) = match command {
            Command::MoveBase(i) => {
                self.check("waypoint", i, nw, command)?;
                let goal = MoveBaseGoal {
                    target_pose: action::waypoint_goal(&self.model.waypoints[i], &map, Time::now()),
                };
                let ns = self.profile.move_base_action.clone();
                let (ok, t, _) = self.run_goal(self.move_base.clone(), &ns, goal)?;
                if ok {
                    self.conf.waypoint = i as u8;
                }
                (ok, t, None)
            }
            Command::MoveLift(k) => {
                self.check("lift", k, nl, command)?;
                let (ok, t) = self.joints(false, vec![self.model.lifts[k] as f64])?;
                if ok {
                    self.conf.lift = k as u8;
                }
                (ok, t, None)
            }
            Command::MoveHead(j) => {
                self.check("head", j, nh, command)?;
                let h = self.model.heads[j];
                let (ok, t) = self.joints(true, vec![h.pan as f64, h.tilt as f64])?;
                if ok {
                    self.conf.head = j as u8;
                }
                (ok, t, None)
            }
            Command::Remove(b) => {
                let goal = action::remove_goal(&b, &map, Time::now());
                let ns = self.profile.remove_action.clone();
                let (ok, t, r) = self.run_goal(self.remove.clone(), &ns, goal)?;
                let removed = ok && r.is_some_and(|r| r.removed);
                (ok, t, Some(removed))
            }
            Command::Declare(b) => {
                let stamp = Time::now();
                let started = Instant::now();
                let arrivals = self.arrivals();
                self.shared.lock().truth.clear();
                let msg = action::box_pose(&b, &map, stamp);
                let boxed = MarkerArray {
                    markers: vec![crate::msgs::Marker {
                        header: msg.header.clone(),
                        ns: "declared".into(),
                        kind: crate::msgs::marker::CUBE,
                        pose: msg.pose,
                        scale: crate::msgs::Vector3 {
                            x: 2.0 * b.half.x as f64,
                            y: 2.0 * b.half.y as f64,
                            z: 2.0 * b.half.z as f64,
                        },
                        color: crate::msgs::ColorRGBA {
                            r: 1.0,
                            g: 0.8,
                            b: 0.0,
                            a: 0.9,
                        },
                        ..Default::default()
                    }],
                };
                let (p, pb) = (self.declare.clone(), self.declare_box.clone());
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
                return Ok(f);
            }
        };
        let _ = ok;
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
        match self.capture.clone() {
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
