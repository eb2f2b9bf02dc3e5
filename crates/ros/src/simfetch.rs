//! The simulated Fetch: a ROS 1 node that serves the interfaces of a real
//! Fetch (profile names) from the world crate, so the bridge can be proved
//! end to end against a real rosmaster.
//!
//! - RGB-D frames (`rgb8`, `32FC1` or `16UC1`) and camera_info at the
//!   camera's rate, and `/tf` (odom -> base_link -> torso -> head pan ->
//!   head tilt) with `/tf_static` (map -> odom, the camera links);
//! - move_base, torso and head follow_joint_trajectory, and remove
//!   actionlib servers that take the time a Fetch would (scaled by
//!   `time_scale`) and fail as the in-process simulator's actions fail;
//! - the declare topic, answered on the simulator's truth topic.
//!
//! Determinism: the effects run on [`search::sim::SimRobot`] with the seed
//! the in-process episode gives it, one command at a time in arrival
//! order. A frame is rendered when a command completes (and when the bridge
//! asks on the capture topic) and republished at the camera's rate with its
//! capture stamp, so sensor noise is drawn exactly where the in-process
//! simulator draws it, whatever the timing. Faults (`abort_goals`,
//! `drop_every`, `latency_ms`) are deterministic too.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use nalgebra::{Isometry3, Vector3};
use roslibrust::RosMessageType;
use roslibrust::ros1::NodeHandle;
use search::robot_io::{Command, Robot};
use search::sim::{LocalizationNoise, SimRobot};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use world::{OBox, Scene};

use crate::action;
use crate::decode;
use crate::msgs::{
    self, Bool, CameraInfo, FollowJointTrajectoryActionGoal, FollowJointTrajectoryActionResult,
    FollowJointTrajectoryGoal, FollowJointTrajectoryResult, GoalID, GoalStatus, GoalStatusArray,
    Header, Image, MarkerArray, MoveBaseActionFeedback, MoveBaseActionGoal, MoveBaseActionResult,
    MoveBaseFeedback, MoveBaseResult, PoseStamped, RemoveObjectActionGoal,
    RemoveObjectActionResult, RemoveObjectGoal, RemoveObjectResult, TFMessage, Time, Transform,
    TransformStamped,
};
use crate::node::{self, ActionResult, NodeError, Pub};
use crate::profile::RobotProfile;
use crate::tf::Rigid;

/// How the simulated Fetch behaves.
#[derive(Clone, Debug)]
pub struct SimOptions {
    pub profile: RobotProfile,
    /// Camera frames per second.
    pub rate_hz: f64,
    /// Multiplies every action's realistic duration (1: a Fetch's pace; 0: instant).
    pub time_scale: f64,
    /// Added to every published frame and action result.
    pub latency_ms: u64,
    /// Drops one camera frame in this many (0: none).
    pub drop_every: u64,
    /// Goals (1-based, counted over all actions) the servers abort.
    pub abort_goals: Vec<u64>,
    /// Publish depth as 16UC1 millimetres instead of 32FC1 metres.
    pub depth_mm: bool,
    /// Frame names of the links the simulator publishes.
    pub frames: Frames,
}

/// The TF frame names of the simulated Fetch (fetch_description's).
#[derive(Clone, Debug)]
pub struct Frames {
    pub odom: String,
    pub torso: String,
    pub head_pan: String,
    pub head_tilt: String,
    pub camera_link: String,
    pub rgb_frame: String,
}

impl Default for Frames {
    fn default() -> Self {
        Self {
            odom: "odom".into(),
            torso: "torso_lift_link".into(),
            head_pan: "head_pan_link".into(),
            head_tilt: "head_tilt_link".into(),
            camera_link: "head_camera_link".into(),
            rgb_frame: "head_camera_rgb_frame".into(),
        }
    }
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            profile: RobotProfile::sim_fetch(),
            rate_hz: 15.0,
            time_scale: 1.0,
            latency_ms: 0,
            drop_every: 0,
            abort_goals: Vec::new(),
            depth_mm: false,
            frames: Frames::default(),
        }
    }
}

impl SimOptions {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 120.0) {
            return Err(format!(
                "--rate must be in (0, 120] Hz, got {}",
                self.rate_hz
            ));
        }
        if !(self.time_scale.is_finite() && (0.0..=100.0).contains(&self.time_scale)) {
            return Err(format!(
                "--time-scale must be in [0, 100], got {}",
                self.time_scale
            ));
        }
        if self.latency_ms > 10_000 {
            return Err(format!(
                "--latency-ms must be at most 10000, got {}",
                self.latency_ms
            ));
        }
        if self.drop_every == 1 {
            return Err("--drop-every 1 would drop every frame".into());
        }
        self.profile
            .validate("the simulator's profile")
            .map_err(|e| e.to_string())
    }
}

/// One thing for the robot to do, in arrival order.
enum Job {
    Base(MoveBaseActionGoal),
    Torso(FollowJointTrajectoryActionGoal),
    Head(FollowJointTrajectoryActionGoal),
    Remove(RemoveObjectActionGoal),
    Declare(OBox),
    Capture,
}

/// The latest capture, encoded once, republished at the camera's rate.
struct Capture {
    rgb: Image,
    depth: Image,
    info: CameraInfo,
}

struct SimState {
    robot: SimRobot,
    /// Renders frames that the in-process simulator would not (the frame
    /// before the first request, after an aborted goal) with its own rng,
    /// so that the robot's rng stays in step with the in-process run.
    idle: SimRobot,
    capture: Option<Capture>,
    /// Goals received, all actions together.
    goals: u64,
    /// Frames the camera tick has produced (for dropping one in N).
    ticks: u64,
    active: Vec<(String, GoalStatus)>,
}

struct Sim {
    state: Mutex<SimState>,
    opts: SimOptions,
    scene: Scene,
    optical: Isometry3<f32>,
}

impl Sim {
    fn lock(&self) -> MutexGuard<'_, SimState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The links of a configuration, as f32 isometries (the world crate's
/// kinematic chain, link by link, so the bridge recomposes it exactly).
fn dynamic_links(sim: &Sim, st: &SimState) -> Vec<(String, String, Isometry3<f32>)> {
    let r = &st.robot;
    let m = &sim.scene.robot;
    let p = &sim.opts.profile;
    let f = &sim.opts.frames;
    let w = m.waypoints[r.conf.waypoint];
    let lift = m.lifts[r.conf.lift];
    let h = m.heads[r.conf.head];
    let t = |v: [f32; 3]| Isometry3::translation(v[0], v[1], v[2]);
    use world::robot::{HEAD_PAN_OFFSET, HEAD_TILT_OFFSET, TORSO_OFFSET};
    vec![
        (
            f.odom.clone(),
            p.base_frame.clone(),
            world::robot::planar(w.x, w.y, w.yaw),
        ),
        (
            p.base_frame.clone(),
            f.torso.clone(),
            t([TORSO_OFFSET[0], TORSO_OFFSET[1], TORSO_OFFSET[2] + lift]),
        ),
        (
            f.torso.clone(),
            f.head_pan.clone(),
            t(HEAD_PAN_OFFSET) * Isometry3::rotation(Vector3::z() * h.pan),
        ),
        (
            f.head_pan.clone(),
            f.head_tilt.clone(),
            t(HEAD_TILT_OFFSET) * Isometry3::rotation(Vector3::y() * h.tilt),
        ),
    ]
}

fn static_links(sim: &Sim) -> Vec<(String, String, Isometry3<f32>)> {
    let p = &sim.opts.profile;
    let f = &sim.opts.frames;
    let c = world::robot::CAMERA_OFFSET;
    vec![
        (p.map_frame.clone(), f.odom.clone(), Isometry3::identity()),
        (
            f.head_tilt.clone(),
            f.camera_link.clone(),
            Isometry3::translation(c[0], c[1], c[2]),
        ),
        (
            f.camera_link.clone(),
            f.rgb_frame.clone(),
            Isometry3::identity(),
        ),
        (f.rgb_frame.clone(), p.camera_frame.clone(), sim.optical),
    ]
}

fn tf_message(
    links: &[(String, String, Isometry3<f32>)],
    stamp: Time,
    base_yaw: Option<f32>,
) -> TFMessage {
    TFMessage {
        transforms: links
            .iter()
            .enumerate()
            .map(|(i, (parent, child, iso))| {
                let r = Rigid::from_f32(iso);
                // The base's rotation in f64 from its yaw, so that the yaw
                // read back from it is the waypoint's f32 yaw exactly.
                let q = match (i, base_yaw) {
                    (0, Some(y)) => action::yaw_quaternion(y),
                    _ => msgs::Quaternion {
                        x: r.q[0],
                        y: r.q[1],
                        z: r.q[2],
                        w: r.q[3],
                    },
                };
                TransformStamped {
                    header: action::header(parent, stamp),
                    child_frame_id: child.clone(),
                    transform: Transform {
                        translation: msgs::Vector3 {
                            x: r.t[0],
                            y: r.t[1],
                            z: r.t[2],
                        },
                        rotation: q,
                    },
                }
            })
            .collect(),
    }
}

/// The two topics an actionlib server answers on besides its goal
/// (`<ns>/result` and `<ns>/status`): one per served action, so that every
/// server is advertised, reported and answered by the same code.
struct Server<R> {
    ns: String,
    result: Pub<R>,
    status: Pub<GoalStatusArray>,
}

impl<R: RosMessageType> Server<R> {
    /// Advertises `<ns>/result`, then `<ns>/status`.
    async fn advertise(nh: &NodeHandle, ns: &str) -> Result<Self, NodeError> {
        Ok(Self {
            ns: ns.to_string(),
            result: Arc::new(node::advertise(nh, &format!("{ns}/result"), 10, false).await?),
            status: Arc::new(node::advertise(nh, &format!("{ns}/status"), 10, false).await?),
        })
    }
}

/// What the simulated Fetch publishes.
struct Pubs {
    rgb: Pub<Image>,
    depth: Pub<Image>,
    info: Pub<CameraInfo>,
    tf: Pub<TFMessage>,
    tf_static: Pub<TFMessage>,
    move_base: Server<MoveBaseActionResult>,
    mb_feedback: Pub<MoveBaseActionFeedback>,
    torso: Server<FollowJointTrajectoryActionResult>,
    head: Server<FollowJointTrajectoryActionResult>,
    remove: Server<RemoveObjectActionResult>,
    truth: Pub<Bool>,
}

impl Pubs {
    /// Advertises every topic the simulated Fetch publishes, in this order:
    /// the camera, TF, the action servers (move_base's feedback after its
    /// status), the truth topic.
    async fn advertise(nh: &NodeHandle, p: &RobotProfile) -> Result<Self, NodeError> {
        Ok(Self {
            rgb: Arc::new(node::advertise(nh, &p.rgb_topic, 2, false).await?),
            depth: Arc::new(node::advertise(nh, &p.depth_topic, 2, false).await?),
            info: Arc::new(node::advertise(nh, &p.camera_info_topic, 2, false).await?),
            tf: Arc::new(node::advertise(nh, &p.tf_topic, 100, false).await?),
            tf_static: Arc::new(node::advertise(nh, &p.tf_static_topic, 10, true).await?),
            move_base: Server::advertise(nh, &p.move_base_action).await?,
            mb_feedback: Arc::new(
                node::advertise(nh, &format!("{}/feedback", p.move_base_action), 10, false).await?,
            ),
            torso: Server::advertise(nh, &p.torso_action).await?,
            head: Server::advertise(nh, &p.head_action).await?,
            remove: Server::advertise(nh, &p.remove_action).await?,
            truth: Arc::new(node::advertise(nh, &p.sim_truth_topic, 4, false).await?),
        })
    }

    /// Each server's status topic with its namespace.
    fn statuses(&self) -> [(&Pub<GoalStatusArray>, &str); 4] {
        [
            (&self.move_base.status, &self.move_base.ns),
            (&self.torso.status, &self.torso.ns),
            (&self.head.status, &self.head.ns),
            (&self.remove.status, &self.remove.ns),
        ]
    }
}

/// Where the subscriptions put their jobs, for the robot loop.
type Jobs = mpsc::UnboundedSender<Job>;

/// Serves the simulated Fetch until `stop` is set (or the process ends).
/// `seed` is the robot's seed (the in-process episode's `robot_seed`).
pub fn serve(
    master_uri: &str,
    scene: Scene,
    seed: u64,
    opts: SimOptions,
    stop: Arc<AtomicBool>,
) -> Result<(), NodeError> {
    opts.validate().map_err(NodeError::Missing)?;
    let rt = node::runtime()?;
    let sim = Arc::new(Sim::new(scene, seed, opts));
    rt.block_on(run_node(sim, master_uri.to_string(), stop))
}

impl Sim {
    /// The robot with the episode's robot seed, and the idle camera with a
    /// stream of its own (see [`SimState::idle`]).
    fn new(scene: Scene, seed: u64, opts: SimOptions) -> Self {
        let robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), true, seed);
        let idle = SimRobot::new(
            scene.clone(),
            LocalizationNoise::default(),
            true,
            pomdp_mix(seed),
        );
        let optical = world::robot::camera_pose(&Isometry3::identity(), 0.0, 0.0, 0.0).rotation;
        Self {
            state: Mutex::new(SimState {
                robot,
                idle,
                capture: None,
                goals: 0,
                ticks: 0,
                active: Vec::new(),
            }),
            opts,
            scene,
            optical: Isometry3::from_parts(nalgebra::Translation3::identity(), optical),
        }
    }
}

/// The node from start to `stop`: connects, advertises, publishes the
/// static transforms and a first frame, subscribes, then runs the camera,
/// the actionlib status and the robot until `stop` is set.
async fn run_node(sim: Arc<Sim>, uri: String, stop: Arc<AtomicBool>) -> Result<(), NodeError> {
    let p = &sim.opts.profile;
    let nh = node::connect(&uri, "gpomcp_sim_fetch", p.connect_timeout_s).await?;
    let pubs = Arc::new(Pubs::advertise(&nh, p).await?);
    publish_static(&sim, &pubs).await?;
    first_frame(&sim)?;
    let (tx, rx) = mpsc::unbounded_channel::<Job>();
    let mut tasks = subscribe(&nh, p, &tx).await?;
    tasks.push(spawn_camera(sim.clone(), pubs.clone()));
    tasks.push(spawn_status(sim.clone(), pubs.clone()));
    tasks.push(spawn_robot(sim.clone(), pubs, rx));
    tracing::info!("simulated Fetch serving scene {} on {uri}", sim.scene.name);
    while !stop.load(Ordering::Relaxed) {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    for t in tasks {
        t.abort();
    }
    drop(nh);
    Ok(())
}

/// Static transforms, latched.
async fn publish_static(sim: &Sim, pubs: &Pubs) -> Result<(), NodeError> {
    let stat = tf_message(&static_links(sim), Time::now(), None);
    pubs.tf_static
        .publish(&stat)
        .await
        .map_err(|e| NodeError::Missing(format!("tf_static: {e}")))
}

/// The first frame, before anyone asks (rostopic echo sees one at once),
/// from the idle camera so that the robot's rng stays untouched.
fn first_frame(sim: &Sim) -> Result<(), NodeError> {
    let mut st = sim.lock();
    let f = st
        .idle
        .sense()
        .map_err(|e| NodeError::Missing(e.to_string()))?;
    st.capture = Some(encode(sim, &f, Time::now()));
    Ok(())
}

/// A message the simulated Fetch could not read.
fn ignored(why: String) {
    tracing::warn!("simulated Fetch ignored a message: {why}");
}

/// Every topic the simulated Fetch listens on, in this order: the four
/// servers' goals, their cancel topics, the declared box, the capture
/// requests. Each message becomes a job for the robot, in arrival order.
async fn subscribe(
    nh: &NodeHandle,
    p: &RobotProfile,
    tx: &Jobs,
) -> Result<Vec<JoinHandle<()>>, NodeError> {
    let mut tasks = vec![
        goals(nh, &p.move_base_action, tx, Job::Base).await?,
        goals(nh, &p.torso_action, tx, Job::Torso).await?,
        goals(nh, &p.head_action, tx, Job::Head).await?,
        goals(nh, &p.remove_action, tx, Job::Remove).await?,
    ];
    // Cancel topics are subscribed (actionlib clients wait for them) but
    // a goal, once started, runs to its end, as a short Fetch motion does.
    for ns in [
        &p.move_base_action,
        &p.torso_action,
        &p.head_action,
        &p.remove_action,
    ] {
        tasks.push(
            node::subscribe_decoded::<GoalID, _, _>(
                nh,
                &format!("{ns}/cancel"),
                4,
                |_, _| {},
                ignored,
            )
            .await?,
        );
    }
    tasks.push(declares(nh, p, tx).await?);
    if !p.capture_topic.is_empty() {
        tasks.push(captures(nh, &p.capture_topic, tx).await?);
    }
    Ok(tasks)
}

/// One server's `<ns>/goal`: each goal becomes `job(goal)`.
async fn goals<T: RosMessageType>(
    nh: &NodeHandle,
    ns: &str,
    tx: &Jobs,
    job: fn(T) -> Job,
) -> Result<JoinHandle<()>, NodeError> {
    let tx = tx.clone();
    node::subscribe_decoded::<T, _, _>(
        nh,
        &format!("{ns}/goal"),
        10,
        move |g: T, _| {
            let _ = tx.send(job(g));
        },
        ignored,
    )
    .await
}

/// The declared box (`<declare_topic>/box`): a readable one becomes a
/// declare job, any other is refused with a warning.
async fn declares(
    nh: &NodeHandle,
    p: &RobotProfile,
    tx: &Jobs,
) -> Result<JoinHandle<()>, NodeError> {
    let tx = tx.clone();
    let map = p.map_frame.clone();
    node::subscribe_decoded::<MarkerArray, _, _>(
        nh,
        &format!("{}/box", p.declare_topic),
        4,
        move |m: MarkerArray, _| match declared_box(&m, &map) {
            Ok(b) => {
                let _ = tx.send(Job::Declare(b));
            }
            Err(e) => tracing::warn!("declare refused: {e}"),
        },
        ignored,
    )
    .await
}

/// The box a declare names: its first marker's pose and size, in `map`.
fn declared_box(m: &MarkerArray, map: &str) -> Result<OBox, String> {
    m.markers
        .first()
        .ok_or_else(|| "an empty declare".to_string())
        .and_then(|mk| {
            let pose = PoseStamped {
                header: mk.header.clone(),
                pose: mk.pose,
            };
            action::goal_box(&pose, &mk.scale, map)
        })
}

/// Capture requests: each becomes a capture job.
async fn captures(nh: &NodeHandle, topic: &str, tx: &Jobs) -> Result<JoinHandle<()>, NodeError> {
    let tx = tx.clone();
    node::subscribe_decoded::<Header, _, _>(
        nh,
        topic,
        4,
        move |_: Header, _| {
            let _ = tx.send(Job::Capture);
        },
        ignored,
    )
    .await
}

/// The camera, with TF at its stamps: every tick publishes (after the
/// configured latency, in a task of its own so that the tick keeps its
/// rate) the TF of now and, unless the tick is dropped, the latest capture.
fn spawn_camera(sim: Arc<Sim>, pubs: Arc<Pubs>) -> JoinHandle<()> {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / sim.opts.rate_hz));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tick.tick().await;
            let (frame, tf) = camera_tick(&sim);
            let pubs = pubs.clone();
            let lat = sim.opts.latency_ms;
            tokio::spawn(async move {
                if lat > 0 {
                    tokio::time::sleep(Duration::from_millis(lat)).await;
                }
                let _ = pubs.tf.publish(&tf).await;
                if let Some((rgb, depth, info)) = frame {
                    let _ = pubs.info.publish(&info).await;
                    let _ = pubs.rgb.publish(&rgb).await;
                    let _ = pubs.depth.publish(&depth).await;
                }
            });
        }
    })
}

/// One camera tick, under the lock: counts it, takes the TF of now and,
/// unless this is the one-in-`drop_every` tick, the latest capture.
fn camera_tick(sim: &Sim) -> (Option<(Image, Image, CameraInfo)>, TFMessage) {
    let mut st = sim.lock();
    st.ticks += 1;
    let drop = sim.opts.drop_every > 0 && st.ticks.is_multiple_of(sim.opts.drop_every);
    let now = Time::now();
    let w = sim.scene.robot.waypoints[st.robot.conf.waypoint];
    let tf = tf_message(&dynamic_links(sim, &st), now, Some(w.yaw));
    let frame = if drop {
        None
    } else {
        st.capture
            .as_ref()
            .map(|c| (c.rgb.clone(), c.depth.clone(), c.info.clone()))
    };
    (frame, tf)
}

/// actionlib status at 5 Hz (clients use it to find the server): each
/// server's active goals.
fn spawn_status(sim: Arc<Sim>, pubs: Arc<Pubs>) -> JoinHandle<()> {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(200));
        loop {
            tick.tick().await;
            let active = sim.lock().active.clone();
            for (pub_, name) in pubs.statuses() {
                let list = active
                    .iter()
                    .filter(|(n, _)| n == name)
                    .map(|(_, s)| s.clone())
                    .collect();
                let _ = pub_
                    .publish(&GoalStatusArray {
                        header: action::header("", Time::now()),
                        status_list: list,
                    })
                    .await;
            }
        }
    })
}

/// The robot: one command at a time, in arrival order.
fn spawn_robot(
    sim: Arc<Sim>,
    pubs: Arc<Pubs>,
    mut rx: mpsc::UnboundedReceiver<Job>,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        while let Some(job) = rx.recv().await {
            if let Err(e) = run_job(&sim, &pubs, job).await {
                tracing::warn!("simulated Fetch: {e}");
            }
        }
    })
}

fn pomdp_mix(seed: u64) -> u64 {
    // Any fixed bijection works: the idle camera only needs its own stream.
    seed.rotate_left(17) ^ 0x1d1e_ca3e_5eed_0001
}

fn encode(sim: &Sim, f: &search::robot_io::SensorFrame, stamp: Time) -> Capture {
    let cam = &sim.opts.profile.camera_frame;
    let h = action::header(cam, stamp);
    let rgbd = f.rgbd.as_ref().expect("the simulated Fetch always renders");
    Capture {
        rgb: decode::encode_color(rgbd, h.clone()),
        depth: if sim.opts.depth_mm {
            decode::encode_depth_mm(rgbd, h.clone())
        } else {
            decode::encode_depth(rgbd, h.clone())
        },
        info: decode::encode_info(&rgbd.intrinsics, h),
    }
}

fn status(id: &GoalID, s: u8, text: impl Into<String>) -> GoalStatus {
    GoalStatus {
        goal_id: id.clone(),
        status: s,
        text: text.into(),
    }
}

/// Seconds the motion takes at a Fetch's pace (0.5 m/s and 1 rad/s base,
/// 0.1 m/s torso, 1.5 rad/s head, 8 s for a pick and place), scaled.
fn pace(sim: &Sim, secs: f64) -> Duration {
    Duration::from_secs_f64((secs * sim.opts.time_scale).max(0.0))
}

/// Completes a command: renders, stamps the frame and the new TF with one
/// stamp, and returns the stamp for the result. `Err` text: a refused goal.
fn complete(sim: &Sim, step: Step) -> (Time, Option<search::robot_io::SensorFrame>, TFMessage) {
    let mut st = sim.lock();
    let frame = match step {
        Step::Command(c) => st.robot.execute(c).ok(),
        Step::Sense => st.robot.sense().ok(),
        Step::Idle => {
            // An aborted goal: nothing moved; a fresh frame from the idle camera.
            let (conf, err, present) = (st.robot.conf, st.robot.error, st.robot.present.clone());
            st.idle.conf = conf;
            st.idle.error = err;
            st.idle.present = present;
            st.idle.sense().ok()
        }
    };
    let stamp = Time::now();
    if let Some(f) = &frame {
        st.capture = Some(encode(sim, f, stamp));
    }
    let w = sim.scene.robot.waypoints[st.robot.conf.waypoint];
    let tf = tf_message(&dynamic_links(sim, &st), stamp, Some(w.yaw));
    (stamp, frame, tf)
}

async fn delay(sim: &Sim) {
    if sim.opts.latency_ms > 0 {
        tokio::time::sleep(Duration::from_millis(sim.opts.latency_ms)).await;
    }
}

/// Runs one job to its end and publishes its answer.
async fn run_job(sim: &Arc<Sim>, pubs: &Arc<Pubs>, job: Job) -> Result<(), String> {
    match job {
        Job::Capture => capture_job(sim, pubs).await,
        Job::Declare(b) => declare_job(sim, pubs, b).await,
        Job::Base(g) => {
            let target = &g.goal.target_pose;
            let motion = || base_motion(sim, target);
            answer(
                sim,
                pubs,
                &pubs.move_base,
                &g.goal_id,
                motion,
                Some(target.clone()),
                |_| MoveBaseResult {},
            )
            .await
        }
        Job::Torso(g) => {
            let motion = || lift_motion(sim, &g.goal);
            answer(sim, pubs, &pubs.torso, &g.goal_id, motion, None, |_| {
                FollowJointTrajectoryResult::default()
            })
            .await
        }
        Job::Head(g) => {
            let motion = || head_motion(sim, &g.goal);
            answer(sim, pubs, &pubs.head, &g.goal_id, motion, None, |_| {
                FollowJointTrajectoryResult::default()
            })
            .await
        }
        Job::Remove(g) => {
            let motion = || remove_motion(sim, &g.goal);
            answer(sim, pubs, &pubs.remove, &g.goal_id, motion, None, removal).await
        }
    }
}

/// A capture request: a fresh frame from the robot, and its TF.
async fn capture_job(sim: &Arc<Sim>, pubs: &Arc<Pubs>) -> Result<(), String> {
    let (_, _, tf) = complete(sim, Step::Sense);
    pubs.tf.publish(&tf).await.map_err(|e| e.to_string())?;
    Ok(())
}

/// A declare: the robot judges the box; its TF, then the verdict on the
/// truth topic.
async fn declare_job(sim: &Arc<Sim>, pubs: &Arc<Pubs>, b: OBox) -> Result<(), String> {
    let (_, frame, tf) = complete(sim, Step::Command(Command::Declare(b)));
    let hit = frame
        .and_then(|f| f.truth)
        .and_then(|t| t.declared_target)
        .unwrap_or(false);
    delay(sim).await;
    pubs.tf.publish(&tf).await.map_err(|e| e.to_string())?;
    pubs.truth
        .publish(&Bool { data: hit })
        .await
        .map_err(|e| e.to_string())
}

/// One goal of one server, numbered, run (see [`finish`]) and answered on
/// `<ns>/result`: the path every served action shares. `motion` reads what
/// the goal asks and how long it takes; `payload` is the result's content.
async fn answer<R: ActionResult>(
    sim: &Arc<Sim>,
    pubs: &Arc<Pubs>,
    server: &Server<R>,
    id: &GoalID,
    motion: impl FnOnce() -> Result<(Command, f64), String>,
    feedback: Option<PoseStamped>,
    payload: impl FnOnce(&GoalStatus) -> R::Payload,
) -> Result<(), String> {
    let ordinal = next_goal(sim);
    let cmd = motion();
    let (h, st) = finish(sim, pubs, &server.ns, id, ordinal, cmd, feedback).await?;
    let payload = payload(&st);
    let r = R::new(h, st, payload);
    server.result.publish(&r).await.map_err(|e| e.to_string())
}

/// A move_base goal: the waypoint its pose names, and the time to drive
/// there (0.5 m/s, turning at 1 rad/s, plus 0.5 s).
fn base_motion(sim: &Sim, pose: &PoseStamped) -> Result<(Command, f64), String> {
    let m = &sim.scene.robot;
    let target = action::waypoint_of(pose, m, &sim.opts.profile.map_frame);
    let secs = target.as_ref().map_or(0.0, |&i| {
        let st = sim.lock();
        let a = m.waypoints[st.robot.conf.waypoint];
        let b = m.waypoints[i];
        let d = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt() as f64;
        let dyaw = ((b.yaw - a.yaw) as f64 + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        d / 0.5 + dyaw.abs() / 1.0 + 0.5
    });
    target.map(|i| (Command::MoveBase(i), secs))
}

/// A torso trajectory: the lift preset it ends at (0.1 m/s, plus 0.3 s).
fn lift_motion(sim: &Sim, goal: &FollowJointTrajectoryGoal) -> Result<(Command, f64), String> {
    let (m, p) = (&sim.scene.robot, &sim.opts.profile);
    action::final_positions(goal, &[&p.torso_joint])
        .and_then(|v| action::lift_of(m, v[0], p.joint_tolerance))
        .map(|k| {
            let cur = m.lifts[sim.lock().robot.conf.lift];
            (
                Command::MoveLift(k),
                ((m.lifts[k] - cur).abs() / 0.1) as f64 + 0.3,
            )
        })
}

/// A head trajectory: the head preset it ends at (1.5 rad/s on the
/// larger of pan and tilt, plus 0.3 s).
fn head_motion(sim: &Sim, goal: &FollowJointTrajectoryGoal) -> Result<(Command, f64), String> {
    let (m, p) = (&sim.scene.robot, &sim.opts.profile);
    action::final_positions(goal, &[&p.head_pan_joint, &p.head_tilt_joint])
        .and_then(|v| action::head_of(m, v[0], v[1], p.joint_tolerance))
        .map(|j| {
            let cur = m.heads[sim.lock().robot.conf.head];
            let h = m.heads[j];
            (
                Command::MoveHead(j),
                ((h.pan - cur.pan).abs().max((h.tilt - cur.tilt).abs()) / 1.5) as f64 + 0.3,
            )
        })
}

/// A remove goal: the box to pick (8 s for a pick and place).
fn remove_motion(sim: &Sim, goal: &RemoveObjectGoal) -> Result<(Command, f64), String> {
    action::goal_box(&goal.pose, &goal.size, &sim.opts.profile.map_frame)
        .map(|b| (Command::Remove(b), 8.0))
}

/// The remove result: removed when the goal succeeded, else why not.
fn removal(st: &GoalStatus) -> RemoveObjectResult {
    let removed = st.status == msgs::status::SUCCEEDED;
    let message = if removed {
        String::new()
    } else {
        st.text.clone()
    };
    RemoveObjectResult { removed, message }
}

/// What completes: a command on the robot, a sense (capture request), or
/// nothing (an aborted goal: the idle camera gives a fresh frame).
enum Step {
    Command(Command),
    Sense,
    Idle,
}

fn next_goal(sim: &Sim) -> u64 {
    let mut st = sim.lock();
    st.goals += 1;
    st.goals
}

/// Runs one goal to its end: rejected at once when `cmd` is `Err`, else
/// active for its duration, then aborted (fault injection, failed grasp)
/// or succeeded. Publishes the new TF; returns the result's header and
/// status for the caller to publish with its payload.
async fn finish(
    sim: &Arc<Sim>,
    pubs: &Arc<Pubs>,
    ns: &str,
    id: &GoalID,
    ordinal: u64,
    cmd: Result<(Command, f64), String>,
    feedback: Option<PoseStamped>,
) -> Result<(Header, GoalStatus), String> {
    let (cmd, secs) = match cmd {
        Ok(c) => c,
        Err(why) => {
            delay(sim).await;
            return Ok((
                action::header("", Time::now()),
                status(id, msgs::status::REJECTED, why),
            ));
        }
    };
    sim.lock()
        .active
        .push((ns.to_string(), status(id, msgs::status::ACTIVE, "")));
    if let Some(target) = feedback {
        let fb = MoveBaseActionFeedback {
            header: action::header("", Time::now()),
            status: status(id, msgs::status::ACTIVE, ""),
            feedback: MoveBaseFeedback {
                base_position: target,
            },
        };
        let _ = pubs.mb_feedback.publish(&fb).await;
    }
    tokio::time::sleep(pace(sim, secs)).await;
    let abort = sim.opts.abort_goals.contains(&ordinal);
    let step = if abort {
        Step::Idle
    } else {
        Step::Command(cmd)
    };
    let (stamp, frame, tf) = complete(sim, step);
    sim.lock().active.retain(|(_, s)| s.goal_id.id != id.id);
    let st = outcome(id, ordinal, abort, frame.as_ref());
    delay(sim).await;
    pubs.tf.publish(&tf).await.map_err(|e| e.to_string())?;
    Ok((action::header("", stamp), st))
}

/// How a started goal ended: aborted by fault injection, aborted because
/// the grasp failed (as a real grasping stack reports it) or because the
/// simulator refused the command, else succeeded.
fn outcome(
    id: &GoalID,
    ordinal: u64,
    abort: bool,
    frame: Option<&search::robot_io::SensorFrame>,
) -> GoalStatus {
    if abort {
        status(
            id,
            msgs::status::ABORTED,
            format!("goal {ordinal} aborted (fault injection)"),
        )
    } else if frame.and_then(|f| f.removed) == Some(false) {
        status(id, msgs::status::ABORTED, "grasp failed")
    } else if frame.is_none() {
        status(
            id,
            msgs::status::ABORTED,
            "the simulator refused the command",
        )
    } else {
        status(id, msgs::status::SUCCEEDED, "")
    }
}
