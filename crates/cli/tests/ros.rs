//! The ROS 1 bridge end to end (issue 14): a real `rosmaster` on 127.0.0.1
//! on a free port, the simulated Fetch (`gpomcp sim-ros`), an episode
//! through the bridge (`gpomcp run --robot ros`) compared with the same
//! scene and seed in process, ROS's own tools (`rostopic echo`/`hz`,
//! `rosmsg md5`, `rosbag record`/`info`, a rospy actionlib client), and the
//! faults: aborted goals, added latency, dropped frames, 16-bit depth, and
//! the simulated Fetch killed mid-episode.
//!
//! Needs the `ros` feature and Debian's ROS 1 packages (`.ci/run` installs
//! them). Without them each test prints a `skipped:` line and passes,
//! unless the environment variable `CI` is set: then it fails, so CI
//! cannot silently skip it. Every process started is stopped by a drop
//! guard, also when an assertion fails.

mod common;

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

const TOOLS: [&str; 4] = ["rosmaster", "rostopic", "rosbag", "rosmsg"];

/// The episode settings every test uses (small, so 2 cores finish fast).
const EPISODE: [&str; 8] = [
    "--perception",
    "pointcloud",
    "--sims",
    "60",
    "--particles",
    "200",
    "--no-pictures",
    "--quiet",
];

fn find(name: &str) -> Option<PathBuf> {
    which(name, &[])
}

/// Skips (prints why, returns false) or, under CI, fails.
fn can_run() -> bool {
    let why = if !cfg!(feature = "ros") {
        "built without the `ros` feature (cargo test --features gpomcp/ros)".to_string()
    } else {
        let missing: Vec<&str> = TOOLS
            .iter()
            .copied()
            .filter(|b| find(b).is_none())
            .collect();
        let py = Command::new("/usr/bin/python3")
            .args([
                "-c",
                "import rospy, actionlib, move_base_msgs.msg, sensor_msgs.msg",
            ])
            .output()
            .is_ok_and(|o| o.status.success());
        if !missing.is_empty() || !py {
            format!(
                "ROS 1 not installed (missing {}{}): see .ci/run for the apt-get line",
                missing.join(", "),
                if py {
                    ""
                } else {
                    " python3-rospy/actionlib/messages"
                }
            )
        } else {
            return true;
        }
    };
    assert!(!under_ci(), "CI is set but the ROS test cannot run: {why}");
    println!("skipped: {why}");
    false
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Processes to stop when the test ends, however it ends.
struct Procs(Vec<(String, Child)>);

impl Drop for Procs {
    fn drop(&mut self) {
        for (_, c) in self.0.iter_mut().rev() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A master on a free port and the environment that points at it.
struct Ros {
    uri: String,
    home: PathBuf,
    procs: Procs,
}

impl Ros {
    fn start(name: &str) -> Ros {
        let port = free_port();
        let uri = format!("http://127.0.0.1:{port}");
        let home = tmp(&format!("ros-{name}"));
        let mut ros = Ros {
            uri,
            home,
            procs: Procs(Vec::new()),
        };
        let master = ros
            .cmd("rosmaster")
            .args(["--core", "-p", &port.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("rosmaster starts");
        ros.procs.0.push(("rosmaster".into(), master));
        let t = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                t.elapsed() < Duration::from_secs(20),
                "rosmaster did not listen on {port}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        ros
    }

    fn env(&self, c: &mut Command) {
        c.env("ROS_MASTER_URI", &self.uri)
            .env("ROS_IP", "127.0.0.1")
            .env("ROS_HOME", &self.home)
            .env("ROS_PACKAGE_PATH", "/usr/share")
            .env("ROS_LOG_DIR", self.home.join("log"));
    }

    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        self.env(&mut c);
        c
    }

    /// `gpomcp run --robot ros` on hidden_1 with the simulated Fetch's
    /// profile and the shared episode flags, reporting into `report`.
    fn run_episode(&self, seed: &str, report: &std::path::Path) -> std::process::Output {
        self.gpomcp()
            .args([
                "run",
                "--robot",
                "ros",
                "--robot-profile",
                "sim",
                "--master-uri",
                &self.uri,
                "--scenario",
                "hidden_1",
                "--seed",
                seed,
                "--report",
                report.to_str().unwrap(),
            ])
            .args(EPISODE)
            .output()
            .expect("run --robot ros")
    }

    fn gpomcp(&self) -> Command {
        let mut c = bin();
        self.env(&mut c);
        c
    }

    /// Starts the simulated Fetch and waits until its camera publishes.
    fn sim(&mut self, scene: &str, seed: u64, extra: &[&str]) -> usize {
        let mut c = self.gpomcp();
        c.args(["sim-ros", "--scenario", scene, "--seed", &seed.to_string()])
            .args(["--master-uri", &self.uri])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let child = c.spawn().expect("sim-ros starts");
        self.procs.0.push(("sim-ros".into(), child));
        let out = self.tool(
            &[
                "rostopic",
                "echo",
                "-n",
                "1",
                "/head_camera/rgb/camera_info",
            ],
            30,
        );
        assert!(
            out.contains("width: 320") && out.contains("height: 240"),
            "camera_info: {out}"
        );
        self.procs.0.len() - 1
    }

    /// Runs a ROS tool with a time limit (killed after `secs`), returns stdout+stderr.
    fn tool(&self, args: &[&str], secs: u64) -> String {
        self.tools(&[(args, secs)]).remove(0)
    }

    /// Runs several ROS tools at once (each a Python start-up of about a
    /// second), each with its time limit in seconds; their stdout+stderr in
    /// order.
    fn tools(&self, each: &[(&[&str], u64)]) -> Vec<String> {
        let children: Vec<(Child, u64)> = each
            .iter()
            .map(|&(args, secs)| {
                let mut c = self.cmd(args[0]);
                c.args(&args[1..])
                    .stdout(Stdio::piped())
                    .stderr(Stdio::piped());
                (
                    c.spawn().unwrap_or_else(|e| panic!("{}: {e}", args[0])),
                    secs,
                )
            })
            .collect();
        let t = Instant::now();
        children
            .into_iter()
            .map(|(mut child, secs)| {
                while child.try_wait().ok().flatten().is_none()
                    && t.elapsed() < Duration::from_secs(secs)
                {
                    std::thread::sleep(Duration::from_millis(50));
                }
                if child.try_wait().ok().flatten().is_none() {
                    // rostopic hz prints its figures on SIGINT, as on Ctrl-C
                    let _ = signal(&child, "INT");
                    std::thread::sleep(Duration::from_millis(300));
                    let _ = child.kill();
                }
                let o = child.wait_with_output().expect("tool output");
                format!("{}{}", text(&o.stdout), text(&o.stderr))
            })
            .collect()
    }
}

fn signal(c: &Child, sig: &str) -> std::io::Result<std::process::ExitStatus> {
    Command::new("kill")
        .args([&format!("-{sig}"), &c.id().to_string()])
        .stderr(Stdio::null())
        .status()
}

fn episode(dir: &Path) -> serde_json::Value {
    let v = json_file(&dir.join("episode.json"));
    v.get("log").cloned().unwrap_or(serde_json::Value::Null)
}

fn actions(log: &serde_json::Value) -> Vec<String> {
    log["steps"]
        .as_array()
        .map(|s| {
            s.iter()
                .map(|x| x["action"].as_str().unwrap_or("?").to_string())
                .collect()
        })
        .unwrap_or_default()
}

/// One end-to-end scenario, so one function: the ROS tools check the message sums,
/// an episode is recorded over ROS and rerun in process, and the bag, its markers and
/// an actionlib client are checked against that same running robot and episode.
#[test]
fn an_episode_over_ros_equals_the_in_process_one_and_ros_tools_read_the_robot() {
    if !can_run() {
        return;
    }
    let mut ros = Ros::start("episode");
    ros.sim("hidden_1", 3, &["--time-scale", "0.02"]);
    // Our md5 sums are the ROS tools' (Debian's packages; control_msgs is
    // not packaged: its sums are checked against the published ones in the crate).
    // Record the episode (rosbag subscribes while the tools below run).
    let bag = ros.home.join("episode.bag");
    let mut rec = ros.cmd("rosbag");
    rec.args([
        "record",
        "-O",
        bag.to_str().unwrap(),
        "/tf",
        "/tf_static",
        "/head_camera/rgb/camera_info",
        "/move_base/goal",
        "/move_base/result",
        "/gpomcp/markers",
        "/gpomcp/declared_object",
    ])
    .stdout(Stdio::null())
    .stderr(Stdio::null());
    let rec = rec.spawn().expect("rosbag record starts");
    ros.procs.0.push(("rosbag".into(), rec));
    // The tools at once: the depth rate over 8 s (rospy's start-up alone
    // took most of 4 s on a loaded machine, and hz then printed no rate), one depth frame, and our
    // md5 sums against the ROS tools' (Debian's packages; control_msgs is
    // not packaged: its sums are checked against the published ones in the crate).
    let types = [
        "sensor_msgs/Image",
        "sensor_msgs/CameraInfo",
        "tf2_msgs/TFMessage",
        "move_base_msgs/MoveBaseActionGoal",
        "move_base_msgs/MoveBaseActionResult",
        "visualization_msgs/MarkerArray",
        "geometry_msgs/PoseStamped",
    ];
    let md5: Vec<[&str; 3]> = types.iter().map(|t| ["rosmsg", "md5", t]).collect();
    let depth = "/head_camera/depth_registered/image_raw";
    let hz_call = ["rostopic", "hz", depth];
    let echo_call = ["rostopic", "echo", "-n", "1", "--noarr", depth];
    let mut calls: Vec<(&[&str], u64)> = vec![(&hz_call[..], 8), (&echo_call[..], 20)];
    calls.extend(md5.iter().map(|c| (&c[..], 20)));
    let mut outs = ros.tools(&calls).into_iter();
    let (hz, echo) = (outs.next().unwrap(), outs.next().unwrap());
    for (t, out) in types.iter().zip(outs) {
        assert_eq!(out.trim(), gpomcp_ros_md5(t), "rosmsg md5 {t}");
    }
    let rate: f64 = hz
        .lines()
        .rev()
        .filter_map(|l| l.trim().strip_prefix("average rate: "))
        .filter_map(|v| v.trim().parse().ok())
        .next()
        .unwrap_or_else(|| panic!("rostopic hz printed no rate: {hz}"));
    assert!(
        (10.0..=20.0).contains(&rate),
        "depth at {rate} Hz, expected about 15: {hz}"
    );
    assert!(
        echo.contains("encoding: \"32FC1\"")
            && echo.contains("frame_id: \"head_camera_rgb_optical_frame\""),
        "{echo}"
    );
    // The same episode in process, alongside.
    let dir_sim = tmp("ros-episode-in-process");
    let in_process = bin()
        .args([
            "run",
            "--scenario",
            "hidden_1",
            "--seed",
            "3",
            "--report",
            dir_sim.to_str().unwrap(),
        ])
        .args(EPISODE)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run starts");
    let dir_ros = tmp("ros-episode-over-ros");
    let out = ros.run_episode("3", &dir_ros);
    let stdout = text(&out.stdout);
    assert!(
        out.status.success(),
        "run --robot ros failed: {stdout}{}",
        text(&out.stderr)
    );
    assert!(stdout.contains("bridge-timing-json"), "{stdout}");
    let sim_out = in_process.wait_with_output().expect("run ends");
    assert!(sim_out.status.success(), "{}", text(&sim_out.stderr));
    let (a, b) = (episode(&dir_ros), episode(&dir_sim));
    assert!(a["error"].is_null(), "over ROS: {}", a["error"]);
    assert_eq!(actions(&a), actions(&b), "actions over ROS vs in process");
    assert_eq!(a["success"], b["success"]);
    assert_eq!(a["discounted_return"], b["discounted_return"]);
    assert_eq!(a["objects_detected"], b["objects_detected"]);
    assert!(!actions(&a).is_empty());
    // rosbag saw the episode.
    let i = ros.procs.0.iter().position(|(n, _)| n == "rosbag").unwrap();
    let (_, mut rec) = ros.procs.0.remove(i);
    let _ = signal(&rec, "INT");
    let t = Instant::now();
    while rec.try_wait().ok().flatten().is_none() && t.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = rec.kill();
    let _ = rec.wait();
    let info = ros.tool(&["rosbag", "info", bag.to_str().unwrap()], 30);
    for topic in [
        "/gpomcp/markers",
        "/move_base/goal",
        "/move_base/result",
        "/tf",
        "/head_camera/rgb/camera_info",
        "visualization_msgs/MarkerArray",
    ] {
        assert!(info.contains(topic), "rosbag info lacks {topic}: {info}");
    }
    // The markers of every step, read back from the bag by rosbag's Python API:
    // boxes (CUBE), the guess grid (CUBE_LIST with one colour per cell), the action (TEXT).
    let read = format!(
        "import rosbag\nb = rosbag.Bag('{}')\nn = 0\nfor _, m, _ in b.read_messages(topics=['/gpomcp/markers']):\n    n += 1\n    kinds = sorted(set(x.type for x in m.markers))\n    grid = [x for x in m.markers if x.ns == 'guess_grid'][0]\n    text = [x.text for x in m.markers if x.ns == 'action'][0]\n    assert len(grid.points) == len(grid.colors) > 100, len(grid.points)\n    assert text.startswith('step '), text\nprint('markers', n, kinds, text)\n",
        bag.display()
    );
    let out = ros.tool(&["/usr/bin/python3", "-c", &read], 60);
    let n_steps = a["n_steps"].as_u64().unwrap();
    let line = out
        .lines()
        .find(|l| l.starts_with("markers "))
        .unwrap_or_else(|| panic!("bag markers: {out}"));
    let n: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert_eq!(n, n_steps, "one MarkerArray per step: {line}");
    assert!(
        line.contains("[1, 6, 9]") && line.contains(&format!("step {n_steps}: declare_object")),
        "{line}"
    );
    // A rospy actionlib client drives the base to W0, and a goal off the
    // roadmap is rejected, not a crash.
    let scene_w0 = waypoint0("hidden_1");
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/ros_move_base_client.py");
    let out = ros.tool(
        &[
            "/usr/bin/python3",
            script.to_str().unwrap(),
            &scene_w0[0],
            &scene_w0[1],
            &scene_w0[2],
            "--timeout",
            "20",
        ],
        40,
    );
    assert!(out.contains("result: SUCCEEDED"), "rospy client: {out}");
    let out = ros.tool(
        &[
            "/usr/bin/python3",
            script.to_str().unwrap(),
            "40.0",
            "40.0",
            "0.0",
            "--timeout",
            "20",
        ],
        40,
    );
    assert!(
        out.contains("result: REJECTED no waypoint at"),
        "rospy client off the roadmap: {out}"
    );
}

/// Waypoint 0 of a scene (`[x, y, yaw]` in its file) as strings.
fn waypoint0(scene: &str) -> [String; 3] {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{scene}.toml"));
    let text = std::fs::read_to_string(&path).expect("scene file");
    let v: toml::Value = toml::from_str(&text).expect("scene toml");
    let w = v["robot"]["waypoints"][0]
        .as_array()
        .expect("waypoints are [x, y, yaw]");
    let f = |i: usize| {
        w[i].as_float()
            .or_else(|| w[i].as_integer().map(|x| x as f64))
            .expect("a number")
    };
    [f(0).to_string(), f(1).to_string(), f(2).to_string()]
}

fn gpomcp_ros_md5(t: &str) -> String {
    // The crate's sums, read from the generated definitions file.
    let defs = include_str!("../../ros/src/defs.rs");
    let key = format!("pub const {}_MD5: &str", t.replace('/', "_").to_uppercase());
    let i = defs
        .find(&key)
        .unwrap_or_else(|| panic!("{t} not in defs.rs"))
        + key.len();
    let q = defs[i..].find('"').expect("a quoted md5") + i + 1;
    defs[q..q + 32].to_string()
}

/// Two end-to-end scenarios run one after the other, each on its own ROS master and
/// each a chain of dependent steps (start the simulated robot, run the episode, read
/// its report): an episode survives aborted goals, latency and dropped frames, and a
/// robot killed mid-episode ends the run with a clear error.
#[test]
fn faults_are_survived_and_a_killed_robot_is_a_clear_error() {
    if !can_run() {
        return;
    }
    let mut ros = Ros::start("faults");
    // Aborted goals (the 1st and 3rd), 200 ms latency, 1 frame in 5 dropped, 16-bit depth.
    // Seed 2: hidden_1's shortest episode of the first few (10 steps in process).
    ros.sim(
        "hidden_1",
        2,
        &[
            "--time-scale",
            "0.02",
            "--abort-goals",
            "1,3",
            "--latency-ms",
            "200",
            "--drop-every",
            "5",
            "--depth-mm",
        ],
    );
    let dir = tmp("ros-faults");
    let out = ros.run_episode("2", &dir);
    let log = episode(&dir);
    assert!(
        out.status.success(),
        "with faults: {}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    assert!(log["error"].is_null(), "{}", log["error"]);
    assert!(log["n_steps"].as_u64().unwrap_or(0) >= 2, "{log}");

    // Killed mid-episode: actions at a quarter of a Fetch's pace, so one is
    // in flight; kill after the first step. The robot profile is a file (the
    // simulated Fetch's topics, and a 2 s frame timeout instead of 5 s).
    let mut ros = Ros::start("killed");
    let sim = ros.sim("hidden_2", 0, &["--time-scale", "0.25"]);
    let dir = tmp("ros-killed");
    let profile = dir.join("sim_fetch.toml");
    std::fs::write(
        &profile,
        "capture_topic = \"/gpomcp_sim/capture\"\n\
         sim_truth_topic = \"/gpomcp_sim/declared_target\"\n\
         frame_timeout_s = 2.0\n",
    )
    .unwrap();
    let mut run = ros.gpomcp();
    run.args([
        "run",
        "--robot",
        "ros",
        "--robot-profile",
        profile.to_str().unwrap(),
        "--master-uri",
        &ros.uri,
        "--scenario",
        "hidden_2",
        "--seed",
        "0",
        "--report",
        dir.to_str().unwrap(),
    ])
    .args(&EPISODE[..7])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    let mut child = run.spawn().expect("run starts");
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    // wait for the first step line
    let t = Instant::now();
    loop {
        let l = lines
            .next()
            .expect("a step line before the end")
            .expect("utf-8");
        if l.starts_with("step  1") {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(120), "no first step");
    }
    let killed = Instant::now();
    let (_, mut s) = ros.procs.0.remove(sim);
    let _ = s.kill();
    let _ = s.wait();
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().expect("run ends");
    let took = killed.elapsed();
    println!("killed robot noticed after {:.1} s", took.as_secs_f64());
    let mut err = String::new();
    use std::io::Read;
    let _ = child.stderr.take().unwrap().read_to_string(&mut err);
    assert!(!status.success(), "a killed robot must fail the run");
    // frame_timeout_s (2 s) plus one action in flight
    assert!(took < Duration::from_secs(15), "took {took:?} to notice");
    assert!(
        err.contains("robot connection lost: nothing on /head_camera/rgb/image_raw"),
        "stderr: {err}\nstdout: {rest:?}"
    );
    let log = episode(&dir);
    assert!(log["n_steps"].as_u64().unwrap_or(0) >= 1, "{log}");
    assert!(
        log["error"]
            .as_str()
            .unwrap_or("")
            .contains("robot connection lost"),
        "{log}"
    );
}
