//! `gpomcp eval ...`: parts of the system scored against the simulator's
//! truth. Each subcommand prints its tables and writes them, with the
//! command line and a JSON of the numbers, into a report folder
//! (`--out DIR`, else `reports/eval/<subcommand>-<UTC date-time>/`).
//!
//! These replace the environment-driven harness that was
//! `crates/search/tests/perception_eval.rs`: every setting is a flag, and the
//! point-cloud pipeline's tunables are [`pipeline::PipelineOverrides`]
//! (flags, or a `[pipeline]` table in a `--config` TOML file).

mod episode;
mod episodes;
mod harness;
mod output;
pub mod pipeline;
mod scores;
mod sensor_model;
mod textures;
mod timing;
mod tour;
mod view;

pub use output::Report;
pub use pipeline::{PipelineArgs, PipelineOverrides};

#[derive(clap::Args)]
pub struct EvalArgs {
    #[command(subcommand)]
    pub what: EvalCommand,
}

#[derive(clap::Subcommand)]
pub enum EvalCommand {
    /// Tours every configuration of each scene and compares, per view and
    /// object, the planner's predicted seen cells with the pipeline's reports.
    SensorModel(sensor_model::SensorModelArgs),
    /// The look-around tour of each scene through the point-cloud pipeline:
    /// pose, box, score and move-ability accuracy, detection by apparent size.
    Tour(tour::TourArgs),
    /// Per-stage pipeline timings over one scene's tour, at one or more resolutions.
    Timing(timing::TimingArgs),
    /// gpomcp_m episodes with the point-cloud perception next to the oracle.
    Episodes(episodes::EpisodesArgs),
    /// One gpomcp_m episode, each step's reports beside the true objects.
    Episode(episode::EpisodeArgs),
    /// One view of a scene through a fresh pipeline: its reports beside the truth.
    View(view::ViewArgs),
    /// The detector's raw parts over gpomcp_m episodes: ROC areas and the
    /// class-balanced logistic fits the score calibration is taken from.
    Scores(scores::ScoresArgs),
    /// Colour similarity of every object's whole texture with the target's references.
    Textures(textures::TexturesArgs),
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    match args.what {
        EvalCommand::SensorModel(a) => sensor_model::run(a),
        EvalCommand::Tour(a) => tour::run(a),
        EvalCommand::Timing(a) => timing::run(a),
        EvalCommand::Episodes(a) => episodes::run(a),
        EvalCommand::Episode(a) => episode::run(a),
        EvalCommand::View(a) => view::run(a),
        EvalCommand::Scores(a) => scores::run(a),
        EvalCommand::Textures(a) => textures::run(a),
    }
}

/// The `--scenes` list (groups expanded), loaded; a bad name is an error naming it.
pub fn load_scenes(list: &[String]) -> anyhow::Result<Vec<world::Scene>> {
    let names = crate::experiment::expand_scenes(list);
    anyhow::ensure!(!names.is_empty(), "--scenes names no scene");
    names
        .iter()
        .map(|n| crate::settings::load_scene(n))
        .collect()
}

/// The `--scenes` list as [`load_scenes`] loads it, or every built-in scene
/// when the list is empty.
pub fn load_scenes_or_builtin(list: &[String]) -> anyhow::Result<Vec<world::Scene>> {
    if list.is_empty() {
        world::Scene::builtin_names()
            .into_iter()
            .map(|n| world::Scene::builtin(n).map_err(anyhow::Error::from))
            .collect()
    } else {
        load_scenes(list)
    }
}

/// `(scene index, seed)` for `n_scenes` scenes, each with `seeds` seeds
/// `first`, `first + 1`, ...: the jobs of a per-scene, per-seed run.
pub fn scene_seeds(n_scenes: usize, seeds: u64, first: u64) -> Vec<(usize, u64)> {
    (0..n_scenes)
        .flat_map(|i| (0..seeds).map(move |k| (i, first + k)))
        .collect()
}

/// `f` of every job, run in `pool` under a progress bar counting `what`;
/// the results in the order of `jobs`.
pub fn run_jobs<J: Sync, R: Send>(
    pool: &rayon::ThreadPool,
    jobs: &[J],
    what: &str,
    f: impl Fn(&J) -> R + Sync,
) -> Vec<R> {
    use rayon::prelude::*;
    let bar = progress(jobs.len(), what);
    let results = pool.install(|| {
        jobs.par_iter()
            .map(|j| {
                let r = f(j);
                bar.inc(1);
                r
            })
            .collect()
    });
    bar.finish_and_clear();
    results
}

/// A rayon pool of `--jobs` threads (every core when unset).
pub fn pool(jobs: Option<usize>) -> anyhow::Result<rayon::ThreadPool> {
    use anyhow::Context;
    anyhow::ensure!(jobs != Some(0), "--jobs must be at least 1");
    rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .context("starting the worker threads")
}

/// A progress bar on stderr with `n` steps, hidden when stderr is not a terminal.
pub fn progress(n: usize, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(&format!(
        "{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {what} (eta {{eta}})"
    )) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// Checks a `--seeds` count.
pub fn check_seeds(seeds: u64) -> anyhow::Result<()> {
    anyhow::ensure!(seeds >= 1, "--seeds must be at least 1");
    Ok(())
}

/// Checks a `--sims` budget.
pub fn check_sims(sims: u64) -> anyhow::Result<()> {
    anyhow::ensure!(sims >= 1, "--sims must be at least 1");
    Ok(())
}

/// Checks a `--min-cells-seen` rule.
pub fn check_min_cells(k: Option<u32>) -> anyhow::Result<()> {
    if let Some(k) = k {
        anyhow::ensure!(
            (1..=8).contains(&k),
            "--min-cells-seen must be in 1..=8 (an object has 8 cells), got {k}"
        );
    }
    Ok(())
}
