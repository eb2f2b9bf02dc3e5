//! `gpomcp run`: one object-search episode in the simulator, printed step by
//! step, with a report folder (`episode.json`, one picture per step,
//! `index.html`). The flags it shares with `experiment` are in [`crate::settings`].

use std::path::{Path, PathBuf};

use search::episode::{EpisodeConfig, EpisodeLog, PlannerKind, StepView};
use world::Scene;

use crate::eval::pipeline::PipelineOverrides;
use crate::lines::step_line;
use crate::report::{EpisodeReport, ReportWriter};
use crate::settings::{
    PerceptionKind, SolverArgs, episode_config, load_scene, mean, panic_message, parse_planner,
    simulate, slug,
};

#[derive(clap::Args)]
pub struct RunArgs {
    /// Built-in scene name (e.g. hidden_1) or path to a scene TOML file.
    #[arg(long, default_value = "hidden_1")]
    pub scenario: String,
    /// Planner: pomcp, pomcp_f, gpomcp_b or gpomcp_m.
    #[arg(long, default_value = "gpomcp_m", value_parser = parse_planner)]
    pub planner: PlannerKind,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Seed of the planner, the robot's localisation noise and the perception noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Root-parallel search trees.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Report folder (default `reports/<scene>-<planner>-<seed>`).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Skip the per-step pictures (episode.json and index.html are still written).
    #[arg(long)]
    pub no_pictures: bool,
    /// Print only the final summary.
    #[arg(long, short)]
    pub quiet: bool,
    /// Robot: `sim` (in process) or `ros` (a ROS 1 robot; needs the `ros` feature).
    #[arg(long, value_enum, default_value = "sim")]
    pub robot: crate::ros::RobotKind,
    #[command(flatten)]
    pub ros: crate::ros::RosArgs,
}

pub fn run(mut args: RunArgs) -> anyhow::Result<()> {
    // `run` shows the whole system: the camera and the pipeline, not the truth.
    args.solver
        .perception
        .get_or_insert(PerceptionKind::Pointcloud);
    if args.robot == crate::ros::RobotKind::Ros {
        return crate::ros::run(args);
    }
    anyhow::ensure!(args.threads >= 1, "--threads must be at least 1");
    let scene = load_scene(&args.scenario)?;
    let cfg = episode_config(&scene, args.planner, &args.solver, args.seed, args.threads)?;
    let pipeline = args.solver.pipeline()?;
    let (dir, mut writer) = open_report(&args, &scene, &cfg, &pipeline, "")?;
    let budget = match cfg.time_ms {
        Some(t) => format!("{t} ms per step"),
        None => format!("{} sims per step", cfg.sims),
    };
    println!(
        "scene {} | planner {} | {} | {} particles | n_odds {} | grid {:.3} m | perception {} (min cells seen {}) | seed {} | report {}",
        scene.name,
        cfg.planner.name(),
        budget,
        cfg.particles,
        cfg.params.n_odds,
        cfg.grid_resolution,
        args.solver.perception_kind().name(),
        cfg.params.min_cells_seen,
        cfg.seed,
        dir.display()
    );
    let quiet = args.quiet;
    // A panic inside the loop must not lose the steps already taken.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        simulate(
            &scene,
            &cfg,
            args.solver.perception_kind(),
            &pipeline,
            &mut |view: &StepView| {
                if !quiet {
                    println!("{}", step_line(view.log));
                }
                writer.step(view);
            },
        )
    }));
    let report: EpisodeReport = match result {
        Ok(Ok(log)) => writer.finish(Ok(log)),
        Ok(Err(e)) => writer.finish(Err(format!("{e:#}"))),
        Err(panic) => writer.finish(Err(format!(
            "the episode panicked: {}",
            panic_message(&panic)
        ))),
    };
    close(&scene, &report, &dir)
}

/// The report folder (`--report`, else `reports/SCENE-PLANNER-SEED` plus
/// `suffix`) and its writer: one for the in-process and the ROS runs.
pub fn open_report(
    args: &RunArgs,
    scene: &Scene,
    cfg: &EpisodeConfig,
    pipeline: &PipelineOverrides,
    suffix: &str,
) -> anyhow::Result<(PathBuf, ReportWriter)> {
    let dir = args.report.clone().unwrap_or_else(|| {
        Path::new("reports").join(format!(
            "{}-{}-{}{suffix}",
            slug(&scene.name),
            cfg.planner.name(),
            cfg.seed
        ))
    });
    let writer = ReportWriter::create(
        &dir,
        scene,
        &args.scenario,
        cfg,
        args.solver.perception_kind(),
        pipeline.recorded(),
        !args.no_pictures,
    )?;
    Ok((dir, writer))
}

/// The end of a run, in process or over ROS: the warnings, the outcome and
/// where the report is, then the command's result: an error when the report
/// is incomplete, the episode stopped on an error, or it has no log at all.
pub fn close(scene: &Scene, report: &EpisodeReport, dir: &Path) -> anyhow::Result<()> {
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    // The result is printed even when the report could not be saved, so that
    // a full disk never loses it silently.
    if let Some(log) = &report.log {
        print_summary(scene, log, dir);
    }
    check_written(report, dir)?;
    match &report.log {
        Some(log) => match &log.error {
            Some(e) => anyhow::bail!(
                "the episode stopped after {} steps on an error: {e} (report kept in {})",
                log.n_steps,
                dir.display()
            ),
            None => Ok(()),
        },
        None => anyhow::bail!(
            "{} (episode.json written in {})",
            report.error.as_deref().unwrap_or("episode failed"),
            dir.display()
        ),
    }
}

/// The closing lines of `run`: the outcome and where the report is.
fn print_summary(scene: &Scene, log: &EpisodeLog, dir: &Path) {
    println!(
        "{}: {} | discounted return {:.1} | {} steps | declared {} | {} objects detected | mean planning {:.1} ms/step",
        if log.success { "SUCCESS" } else { "FAILURE" },
        scene.name,
        log.discounted_return,
        log.n_steps,
        log.declared
            .map_or("nothing".to_string(), |i| format!("object_{i}")),
        log.objects_detected,
        mean(log.steps.iter().map(|s| s.planning_ms)),
    );
    println!("report: {}", dir.join("index.html").display());
}

/// An error naming every report file that could not be written (each keeps
/// its previous complete version, if it had one), `Ok` when all were.
fn check_written(report: &EpisodeReport, dir: &Path) -> anyhow::Result<()> {
    if report.not_written.is_empty() {
        return Ok(());
    }
    anyhow::bail!(
        "the report in {} is incomplete: {} (the files written before are kept, each whole)",
        dir.display(),
        report.not_written.join("; ")
    )
}
