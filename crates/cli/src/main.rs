//! `gpomcp`: the command-line face of the object-search planner.
//!
//! Subcommands: `run` (one episode, the main job), `experiment` (the paper's
//! tables), `bench` (solver and world throughput, classic POMDPs), `render`
//! (pictures of a scene), `eval` (parts scored against the simulator's truth,
//! each run into a dated report folder).

mod alloc;
mod atomic;
mod bench;
mod eval;
mod experiment;
mod folder;
mod lines;
mod merge;
mod render;
mod report;
mod ros;
mod run;
mod settings;
mod table;
mod trials;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "gpomcp",
    version,
    about = "Online POMDP object search with a growing state space (GPOMCP)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one object-search episode in the simulator and write a report folder.
    Run(run::RunArgs),
    /// Planners x scenes x trials: trials.jsonl (resumable) and the paper's tables;
    /// `--shard I/N` runs one slice, `experiment merge` combines the slices.
    Experiment(experiment::ExperimentArgs),
    /// Benchmark a planner on a classic POMDP (or the world's hot paths).
    Bench(bench::BenchArgs),
    /// Draw a scene: top-down map, camera colour or depth image, the target's reference views.
    Render(render::RenderArgs),
    /// Evaluations that score a part against the simulator's truth: `eval sensor-model`,
    /// `tour`, `timing`, `episodes`, `episode`, `view`, `scores`, `textures`.
    Eval(eval::EvalArgs),
    /// A simulated Fetch on a ROS 1 master, serving a real Fetch's topics and actions.
    SimRos(ros::SimRosArgs),
}

fn main() -> std::process::ExitCode {
    alloc::fix_mmap_threshold();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run::run(args),
        Command::Experiment(args) => experiment::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Render(args) => render::run(args),
        Command::Eval(args) => eval::run(args),
        Command::SimRos(args) => ros::sim_ros(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
