//! `gpomcp run --robot ros` (an episode on a ROS 1 robot through the
//! bridge) and `gpomcp sim-ros` (the simulated Fetch node). Both need the
//! `ros` cargo feature (roslibrust); without it they say so.

/// Which robot runs the episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum RobotKind {
    /// The in-process simulator.
    #[default]
    Sim,
    /// A ROS 1 robot (or `gpomcp sim-ros`) through the bridge.
    Ros,
}

/// Flags of `run --robot ros`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct RosArgs {
    /// ROS master URI (default: $ROS_MASTER_URI, else http://localhost:11311).
    #[arg(long = "master-uri")]
    pub master_uri: Option<String>,
    /// Robot profile: `fetch` (a real Fetch, the default), `sim` (the
    /// simulated Fetch of `gpomcp sim-ros`) or a TOML file (see robots/fetch.toml).
    #[arg(long = "robot-profile")]
    pub robot_profile: Option<String>,
}

/// `gpomcp sim-ros`: a simulated Fetch on a ROS master.
#[derive(clap::Args, Clone, Debug)]
pub struct SimRosArgs {
    /// Built-in scene name or path to a scene TOML file.
    #[arg(long, default_value = "hidden_1")]
    pub scenario: String,
    /// The episode seed whose robot to simulate (`run --seed S` on the same
    /// scene then meets the same localisation, sensor and grasp noise as in process).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// ROS master URI (default: $ROS_MASTER_URI, else http://localhost:11311).
    #[arg(long = "master-uri")]
    pub master_uri: Option<String>,
    /// Camera frames per second.
    #[arg(long, default_value_t = 15.0)]
    pub rate: f64,
    /// Multiplies each action's duration at a Fetch's pace (0: instant).
    #[arg(long = "time-scale", default_value_t = 1.0)]
    pub time_scale: f64,
    /// Latency added to every frame and action result (ms).
    #[arg(long = "latency-ms", default_value_t = 0)]
    pub latency_ms: u64,
    /// Drop one camera frame in this many (0: none).
    #[arg(long = "drop-every", default_value_t = 0)]
    pub drop_every: u64,
    /// Goals to abort, 1-based over all actions (e.g. `2,5`).
    #[arg(long = "abort-goals", value_delimiter = ',')]
    pub abort_goals: Vec<u64>,
    /// Publish depth as 16UC1 millimetres instead of 32FC1 metres.
    #[arg(long = "depth-mm")]
    pub depth_mm: bool,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long = "duration-s")]
    pub duration_s: Option<f64>,
}

#[cfg(not(feature = "ros"))]
pub fn run(_args: crate::run::RunArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "--robot ros needs the ROS bridge: build with `cargo build --release --features ros` (needs libssl-dev and pkg-config)"
    )
}

#[cfg(not(feature = "ros"))]
pub fn sim_ros(_args: SimRosArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "sim-ros needs the ROS bridge: build with `cargo build --release --features ros` (needs libssl-dev and pkg-config)"
    )
}

#[cfg(feature = "ros")]
pub use with_ros::{run, sim_ros};

#[cfg(feature = "ros")]
mod with_ros {
    use super::*;
    use std::path::Path;
    use std::sync::Arc;
    use std::sync::atomic::AtomicBool;

    use anyhow::Context;
    use gpomcp_ros::bridge::{FrameTiming, MarkerSink, RosRobot};
    use gpomcp_ros::node::master_uri;
    use gpomcp_ros::simfetch::{SimOptions, serve};
    use gpomcp_ros::{RobotProfile, markers};
    use search::episode::{EpisodeConfig, StepView, run_episode};
    use search::perceive::Perceiver;
    use world::Scene;

    use crate::lines::step_line;
    use crate::report::{EpisodeReport, ReportWriter};
    use crate::run::RunArgs;
    use crate::settings::{
        PerceptionKind, episode_config, load_scene, make_perceiver, panic_message, perception_seed,
        robot_seed,
    };

    fn profile(arg: Option<&str>) -> anyhow::Result<RobotProfile> {
        Ok(match arg {
            None | Some("fetch") => RobotProfile::fetch(),
            Some("sim") => RobotProfile::sim_fetch(),
            Some(path) => RobotProfile::load(Path::new(path))?,
        })
    }

    pub fn run(args: RunArgs) -> anyhow::Result<()> {
        anyhow::ensure!(args.threads >= 1, "--threads must be at least 1");
        anyhow::ensure!(
            args.solver.perception_kind() == PerceptionKind::Pointcloud,
            "--robot ros needs --perception pointcloud: the oracle reads simulator truth, which a ROS robot does not send"
        );
        let scene = load_scene(&args.scenario)?;
        let cfg = episode_config(&scene, args.planner, &args.solver, args.seed, args.threads)?;
        let prof = profile(args.ros.robot_profile.as_deref())?;
        let uri = master_uri(args.ros.master_uri.as_deref());
        let pipeline = args.solver.pipeline()?;
        let (dir, writer) = crate::run::open_report(&args, &scene, &cfg, &pipeline, "-ros")?;
        println!(
            "scene {} | planner {} | robot ros at {uri} | perception {} | seed {} | report {}",
            scene.name,
            cfg.planner.name(),
            args.solver.perception_kind().name(),
            cfg.seed,
            dir.display()
        );
        let mut robot = RosRobot::connect(&uri, prof, scene.robot.clone(), scene.robot.start)
            .with_context(|| format!("cannot reach the robot through ROS master {uri}"))?;
        let sink = robot.marker_sink();
        let mut perceiver = make_perceiver(
            args.solver.perception_kind(),
            &pipeline,
            &scene,
            perception_seed(cfg.seed),
        )?;
        let report = episode(
            &scene,
            &cfg,
            &mut robot,
            perceiver.as_mut(),
            &sink,
            writer,
            args.quiet,
        );
        print_timing(&robot.timings);
        print_rejected(&robot);
        crate::run::close(&scene, &report, &dir)
    }

    /// The episode through the bridge, each step printed (unless `quiet`),
    /// shown in RViz and written to the report. A panic inside the loop
    /// must not lose the steps already taken: it ends the report too.
    fn episode(
        scene: &Scene,
        cfg: &EpisodeConfig,
        robot: &mut RosRobot,
        perceiver: &mut dyn Perceiver,
        sink: &MarkerSink,
        mut writer: ReportWriter,
        quiet: bool,
    ) -> EpisodeReport {
        let mut marker_errors = 0usize;
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run_episode(scene, cfg, robot, perceiver, &mut |view: &StepView| {
                if !quiet {
                    println!("{}", step_line(view.log));
                }
                publish_markers(sink, view, &mut marker_errors);
                writer.step(view);
            })
        }));
        match result {
            Ok(Ok(log)) => writer.finish(Ok(log)),
            Ok(Err(e)) => writer.finish(Err(search::episode::error_chain(&e))),
            Err(panic) => writer.finish(Err(format!(
                "the episode panicked: {}",
                panic_message(&panic)
            ))),
        }
    }

    /// The step's RViz markers; only the first failure is reported (the
    /// episode goes on without them).
    fn publish_markers(sink: &MarkerSink, view: &StepView, errors: &mut usize) {
        let m = markers::from_step(view, &sink.frame, gpomcp_ros::msgs::Time::now());
        if let Err(e) = sink.publish(&m) {
            *errors += 1;
            if *errors == 1 {
                eprintln!("warning: {e}");
            }
        }
    }

    /// How many received messages the bridge refused, when any.
    fn print_rejected(robot: &RosRobot) {
        let (rejected, last) = robot.rejected();
        if rejected > 0 {
            println!(
                "bridge: {rejected} received messages refused or skipped (malformed, or dropped by a full queue; last: {})",
                last.as_deref().unwrap_or("?")
            );
        }
    }

    /// One line of the bridge's cost per frame, and its JSON twin for scripts.
    fn print_timing(t: &[FrameTiming]) {
        if t.is_empty() {
            return;
        }
        let n = t.len() as f64;
        let avg = |f: fn(&FrameTiming) -> f64| t.iter().map(f).sum::<f64>() / n;
        let max = t.iter().map(FrameTiming::overhead_ms).fold(0.0, f64::max);
        let (de, dc, tr, w) = (
            avg(|x| x.deserialize_us) * 1e-3,
            avg(|x| x.decode_us) * 1e-3,
            avg(|x| x.transform_us) * 1e-3,
            avg(|x| x.wait_ms),
        );
        println!(
            "bridge: {} frames, overhead {:.2} ms mean ({de:.2} deserialize + {dc:.2} decode + {tr:.3} transform), {max:.2} ms max; waiting for frames {w:.1} ms mean",
            t.len(),
            de + dc + tr
        );
        println!(
            "bridge-timing-json: {{\"frames\":{},\"overhead_ms_mean\":{:.4},\"overhead_ms_max\":{max:.4},\"deserialize_ms\":{de:.4},\"decode_ms\":{dc:.4},\"transform_ms\":{tr:.4},\"wait_ms\":{w:.3}}}",
            t.len(),
            de + dc + tr
        );
    }

    pub fn sim_ros(args: SimRosArgs) -> anyhow::Result<()> {
        let scene = load_scene(&args.scenario)?;
        let opts = SimOptions {
            rate_hz: args.rate,
            time_scale: args.time_scale,
            latency_ms: args.latency_ms,
            drop_every: args.drop_every,
            abort_goals: args.abort_goals.clone(),
            depth_mm: args.depth_mm,
            ..SimOptions::default()
        };
        opts.validate().map_err(|e| anyhow::anyhow!(e))?;
        if let Some(d) = args.duration_s {
            anyhow::ensure!(
                d.is_finite() && d > 0.0,
                "--duration-s must be positive, got {d}"
            );
        }
        let uri = master_uri(args.master_uri.as_deref());
        let stop = Arc::new(AtomicBool::new(false));
        if let Some(d) = args.duration_s {
            let s = stop.clone();
            std::thread::spawn(move || {
                std::thread::sleep(std::time::Duration::from_secs_f64(d));
                s.store(true, std::sync::atomic::Ordering::Relaxed);
            });
        }
        println!(
            "simulated Fetch: scene {} | seed {} | master {uri} | camera {} Hz | time scale {}",
            scene.name, args.seed, args.rate, args.time_scale
        );
        serve(&uri, scene, robot_seed(args.seed), opts, stop)
            .with_context(|| format!("the simulated Fetch could not serve on {uri}"))?;
        Ok(())
    }
}
