//! `gpomcp experiment`: planners x scenes x trials, the paper's tables
//! (BENCHMARKS.md section 2).
//!
//! Trials run in parallel (rayon, one single-threaded search each); each is
//! fully determined by (seed, scene, planner, trial index). Each finished
//! trial is appended at once as one JSON line to `DIR/trials.jsonl`; a rerun
//! on the same folder skips the trials already there, so an interrupted run
//! loses at most the trials in flight. The tables (`table.md`, `table.csv`)
//! are computed from the jsonl alone (`--tables-only` redoes just that).
//!
//! For a cluster, `--shard I/N` runs the trials whose position in the full
//! ordered list (scene, then planner, then trial) is I modulo N, into
//! `DIR/shard-I-of-N/`; `gpomcp experiment merge` (see [`crate::merge`])
//! combines the N folders into the tables of one unsharded run.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::{IsTerminal, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::Context;
use rayon::prelude::*;
use search::episode::{EpisodeConfig, PlannerKind};
use serde::{Deserialize, Serialize};
use world::Scene;

use crate::eval::pipeline::PipelineOverrides;
use crate::folder::{self, Configuration, VERSION};
use crate::settings::{
    PerceptionKind, SolverArgs, episode_config, load_scene, panic_message, parse_planner, simulate,
};
use crate::table;
pub use crate::trials::TrialRow;
use crate::trials::{self, Prefer};

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub command: Option<ExperimentCommand>,
    /// Planners, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "gpomcp_m,gpomcp_b,pomcp_f,pomcp", value_parser = parse_planner)]
    pub planners: Vec<PlannerKind>,
    /// Scenes, comma-separated: built-in names or TOML paths; `hidden` = hidden_1..4,
    /// `objects` = objects_2..10 (the object-count sweep, target in view), `sweep` =
    /// sweep_4..12 (objects discovered on the way), `kinds` = the eight scenes of other kinds.
    #[arg(long, value_delimiter = ',', default_value = "hidden")]
    pub scenes: Vec<String>,
    /// Trials per (scene, planner).
    #[arg(long, default_value_t = 20)]
    pub trials: usize,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Base seed; trial seeds derive from it, the scene name and the trial index.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Trials run at once (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder (trials.jsonl, table.md, table.csv, experiment.json).
    #[arg(long, default_value = "reports/experiment")]
    pub out: PathBuf,
    /// Run only shard I of N (I counts from 0, like SLURM_ARRAY_TASK_ID): the
    /// trials whose position in the full ordered list is I modulo N, written
    /// to OUT/shard-I-of-N/. Combine the shards with `experiment merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
    /// Only (re)write the tables from DIR/trials.jsonl.
    #[arg(long)]
    pub tables_only: bool,
    /// When trials.jsonl holds two finished rows for one trial, let the last
    /// one count (default: the first; either way a warning names both).
    #[arg(long)]
    pub prefer_last: bool,
    /// Print one line per finished trial even on a terminal.
    #[arg(long, short)]
    pub verbose: bool,
}

#[derive(clap::Subcommand)]
pub enum ExperimentCommand {
    /// Combine the shard folders of one experiment (`--shard I/N`) into one
    /// folder with the tables of the unsharded run.
    Merge(crate::merge::MergeArgs),
}

/// One slice of an experiment's trials: those at positions `index` modulo
/// `count` in the full ordered job list (scene, then planner, then trial),
/// so every shard gets a mix of scenes and planners and the slices are
/// disjoint and cover everything.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Whether the job at `position` of the full list belongs to this shard.
    pub fn holds(&self, position: usize) -> bool {
        position % self.count == self.index
    }

    /// The shard's own folder under `out`, so that array tasks given one
    /// `--out` never write the same files.
    pub fn folder(&self, out: &Path) -> PathBuf {
        out.join(format!("shard-{}-of-{}", self.index, self.count))
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let usage =
            "expected I/N with 0 <= I < N, I counting from 0 like SLURM_ARRAY_TASK_ID (e.g. 0/4)";
        let (i, n) = s.trim().split_once('/').ok_or(format!("`{s}`: {usage}"))?;
        let parse = |x: &str| {
            x.trim()
                .parse::<usize>()
                .map_err(|_| format!("`{s}`: {usage}"))
        };
        let (index, count) = (parse(i)?, parse(n)?);
        if count == 0 || index >= count {
            return Err(format!("`{s}`: {usage}"));
        }
        Ok(Shard { index, count })
    }
}

/// `hidden` and `objects` shorthands expanded, duplicates dropped, order kept.
/// The built-in scenes of kinds the hidden set lacks (issue 12 item 6): the
/// `kinds` group of `--scenes`.
pub const KINDS: [&str; 8] = [
    "graspable_target",
    "two_deep",
    "high_low",
    "large_room",
    "same_class",
    "immovable_occluder",
    "one_side",
    "nominal_size",
];

pub fn expand_scenes(list: &[String]) -> Vec<String> {
    let builtin = Scene::builtin_names();
    let mut out: Vec<String> = Vec::new();
    for s in list.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
        let group: Vec<String> = match s {
            "kinds" => KINDS.iter().map(|n| n.to_string()).collect(),
            "hidden" | "objects" | "sweep" => {
                let mut g: Vec<&str> = builtin
                    .iter()
                    .copied()
                    .filter(|n| {
                        n.strip_prefix(s)
                            .and_then(|r| r.strip_prefix('_'))
                            .is_some_and(|r| r.parse::<u32>().is_ok())
                    })
                    .collect();
                g.sort_by_key(|n| table::natural_key(n));
                g.into_iter().map(String::from).collect()
            }
            _ => vec![s.to_string()],
        };
        for g in group {
            if !out.contains(&g) {
                out.push(g);
            }
        }
    }
    out
}

/// Planners with duplicates dropped, first occurrence kept (a planner named
/// twice must not run its trials twice).
fn unique_planners(list: &[PlannerKind]) -> Vec<PlannerKind> {
    let mut out: Vec<PlannerKind> = Vec::new();
    for &p in list {
        if !out.contains(&p) {
            out.push(p);
        }
    }
    out
}

/// FNV-1a, 64 bits, as 16 hex digits.
pub fn fnv_hex(bytes: &[u8]) -> String {
    format!("{:016x}", fnv(bytes))
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Hash of what a scene holds (room, furniture, objects, target, robot,
/// overrides), whatever file it came from: moving the target changes it,
/// reformatting the file or a comment does not. Its origin is left out so
/// that a copied file hashes as the original.
pub fn scene_hash(scene: &Scene) -> String {
    let content = Scene {
        origin: String::new(),
        ..scene.clone()
    };
    fnv_hex(format!("{content:?}").as_bytes())
}

/// The hash stored with each trial: the config without its seed, the
/// perception and its pipeline overrides, the base seed, the scene's content
/// and the program version. Two rows with one hash and one seed are the same
/// deterministic trial. Without overrides the hash is what it was before
/// `--pipeline-config` existed, so older folders still resume.
pub fn config_hash(
    cfg: &EpisodeConfig,
    perception: PerceptionKind,
    pipeline: &PipelineOverrides,
    base_seed: u64,
    scene_hash: &str,
) -> String {
    let mut c = cfg.clone();
    c.seed = 0;
    c.threads = 1;
    let text = match pipeline.recorded() {
        None => serde_json::to_string(&(c, perception, base_seed, scene_hash, VERSION)),
        Some(p) => serde_json::to_string(&(c, perception, base_seed, scene_hash, VERSION, p)),
    };
    fnv_hex(text.unwrap_or_default().as_bytes())
}

/// The seed of trial `trial` on `scene`: the same for every planner (common random numbers).
pub fn trial_seed(base: u64, scene: &str, trial: usize) -> u64 {
    pomdp::util::mix_seed(
        pomdp::util::mix_seed(base, fnv(scene.as_bytes())),
        trial as u64,
    )
}

/// Position of (scene, planner, trial) in the full ordered job list: scene
/// major, then planner, then trial. Sharding and merging both use it.
pub fn job_position(
    scene: usize,
    planner: usize,
    trial: usize,
    planners: usize,
    trials: usize,
) -> usize {
    (scene * planners + planner) * trials + trial
}

struct Job {
    scene: usize,
    planner: PlannerKind,
    trial: usize,
    cfg: EpisodeConfig,
    hash: String,
}

/// The scenes of a run, loaded, with their content hashes.
struct Scenes {
    /// (`--scenes` entry, scene, content hash), in order.
    list: Vec<(String, Scene, String)>,
}

impl Scenes {
    /// Loads every entry; two entries naming one scene are refused because
    /// rows are keyed by the scene's name.
    fn load(names: &[String]) -> anyhow::Result<Self> {
        let mut list = Vec::new();
        let mut seen = HashSet::new();
        for n in names {
            let s = load_scene(n)?;
            anyhow::ensure!(
                seen.insert(s.name.clone()),
                "two scenes are named `{}` (the second from {n}): trials are keyed by scene name",
                s.name
            );
            let h = scene_hash(&s);
            list.push((n.clone(), s, h));
        }
        Ok(Self { list })
    }
}

pub fn run(args: ExperimentArgs) -> anyhow::Result<()> {
    if let Some(ExperimentCommand::Merge(m)) = args.command {
        return crate::merge::run(m);
    }
    let dir = match args.shard {
        Some(s) => s.folder(&args.out),
        None => args.out.clone(),
    };
    let prefer = Prefer::from_flag(args.prefer_last);
    let jsonl = dir.join("trials.jsonl");
    if args.tables_only {
        anyhow::ensure!(
            jsonl.exists(),
            "{} does not exist: nothing to tabulate",
            jsonl.display()
        );
        return tables_from_file(&dir, &jsonl, prefer);
    }
    anyhow::ensure!(!args.planners.is_empty(), "--planners is empty");
    anyhow::ensure!(args.trials >= 1, "--trials must be at least 1");
    let names = expand_scenes(&args.scenes);
    anyhow::ensure!(!names.is_empty(), "--scenes is empty");
    let scenes = Scenes::load(&names)?;
    let planners = unique_planners(&args.planners);

    // A perception that cannot be built fails here, not once per trial.
    let pipeline = args.solver.pipeline()?;
    crate::settings::make_perceiver(
        args.solver.perception_kind(),
        &pipeline,
        &scenes.list[0].1,
        0,
    )?;
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let (existing, warnings) = trials::read_rows(&jsonl)?;
    print_warnings(&warnings);
    let all = plan_jobs(&args, &scenes, &planners, &pipeline)?;
    let total = all.len();
    let mine: Vec<Job> = all
        .into_iter()
        .enumerate()
        .filter(|(i, _)| args.shard.is_none_or(|s| s.holds(*i)))
        .map(|(_, j)| j)
        .collect();
    let in_shard = mine.len();
    let (jobs, skipped) = jobs_to_run(mine, &existing, &scenes, &args, &jsonl)?;
    print_warnings(&folder::record(
        &dir,
        &configuration(&args, &scenes, &planners, &pipeline),
    )?);

    let n_jobs = n_jobs(&args, &jobs);
    let shard_note = match args.shard {
        Some(s) => format!(", {in_shard} of them in shard {s}"),
        None => String::new(),
    };
    eprintln!(
        "experiment: {} scenes x {} planners x {} trials = {total} trials{shard_note}; {skipped} already in {}, {} to run on {n_jobs} jobs",
        scenes.list.len(),
        planners.len(),
        args.trials,
        jsonl.display(),
        jobs.len(),
    );
    if !jobs.is_empty() {
        run_jobs(&args, &scenes, jobs, &pipeline, n_jobs, &jsonl)?;
    }
    tables_from_file(&dir, &jsonl, prefer)
}

fn print_warnings(warnings: &[String]) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
}

/// The full ordered job list: every (scene, planner, trial), at the
/// positions [`job_position`] gives.
fn plan_jobs(
    args: &ExperimentArgs,
    scenes: &Scenes,
    planners: &[PlannerKind],
    pipeline: &PipelineOverrides,
) -> anyhow::Result<Vec<Job>> {
    let mut jobs = Vec::new();
    for (si, (_, scene, scene_h)) in scenes.list.iter().enumerate() {
        for &p in planners {
            for t in 0..args.trials {
                let seed = trial_seed(args.seed, &scene.name, t);
                let cfg = episode_config(scene, p, &args.solver, seed, 1)
                    .with_context(|| format!("configuration for scene {}", scene.name))?;
                let hash = config_hash(
                    &cfg,
                    args.solver.perception_kind(),
                    pipeline,
                    args.seed,
                    scene_h,
                );
                jobs.push(Job {
                    scene: si,
                    planner: p,
                    trial: t,
                    cfg,
                    hash,
                });
            }
        }
    }
    Ok(jobs)
}

/// The jobs not yet in the file and how many are. A trial there under
/// another configuration is refused (with the reason) rather than mixed into
/// the tables; trials that ended on an error run again.
fn jobs_to_run(
    jobs: Vec<Job>,
    existing: &[trials::Sourced],
    scenes: &Scenes,
    args: &ExperimentArgs,
    jsonl: &Path,
) -> anyhow::Result<(Vec<Job>, usize)> {
    let done: HashMap<(&str, &str, usize), &TrialRow> = existing
        .iter()
        .map(|s| &s.row)
        .filter(|r| r.error.is_none())
        .map(|r| ((r.scene.as_str(), r.planner.as_str(), r.trial), r))
        .collect();
    let mut todo = Vec::new();
    let mut skipped = 0;
    for job in jobs {
        let (_, scene, scene_h) = &scenes.list[job.scene];
        match done.get(&(scene.name.as_str(), job.planner.name(), job.trial)) {
            Some(row) if row.config_hash == job.hash => skipped += 1,
            Some(row) => anyhow::bail!(
                "{} already holds {} under another configuration: {} (hash {}, now {}); resume with the same flags, files and program, or use another --out",
                jsonl.display(),
                row.label(),
                mismatch_reason(row, &job, scene_h, args),
                row.config_hash,
                job.hash
            ),
            None => todo.push(job),
        }
    }
    Ok((todo, skipped))
}

/// Why a stored row's configuration differs from the job's, most telling
/// cause first: the program, the scene's content, then a setting by name.
fn mismatch_reason(row: &TrialRow, job: &Job, scene_h: &str, args: &ExperimentArgs) -> String {
    if row.program_version.is_empty() {
        return format!("it was run by a gpomcp older than {VERSION} that recorded no version");
    }
    if row.program_version != VERSION {
        return format!(
            "it was run by gpomcp {}, this is {VERSION}",
            row.program_version
        );
    }
    if row.scene_hash != scene_h {
        return format!(
            "the scene's content changed since (scene hash {} then, {scene_h} now): trials of an edited scene are not mixed with the old one's",
            row.scene_hash
        );
    }
    let c = &job.cfg;
    let settings = [
        ("--sims", row.sims.to_string(), c.sims.to_string()),
        (
            "--time-ms",
            format!("{:?}", row.time_ms),
            format!("{:?}", c.time_ms),
        ),
        (
            "--particles",
            row.particles.to_string(),
            c.particles.to_string(),
        ),
        (
            "--n-odds",
            row.n_odds.to_string(),
            c.params.n_odds.to_string(),
        ),
        (
            "--grid-resolution",
            row.grid_resolution.to_string(),
            c.grid_resolution.to_string(),
        ),
        (
            "--perception",
            row.perception.clone(),
            args.solver.perception_kind().name().to_string(),
        ),
        (
            "--min-cells-seen",
            row.min_cells_seen.to_string(),
            c.params.min_cells_seen.to_string(),
        ),
    ];
    settings
        .iter()
        .find(|(_, then, now)| then != now)
        .map(|(flag, then, now)| format!("{flag} was {then}, now {now}"))
        .unwrap_or_else(|| {
            "other settings differ (the base seed, the scene's overrides, the search parameters or the --pipeline-config)"
                .into()
        })
}

/// The configuration this invocation records in `experiment.json`.
fn configuration(
    args: &ExperimentArgs,
    scenes: &Scenes,
    planners: &[PlannerKind],
    pipeline: &PipelineOverrides,
) -> Configuration {
    Configuration {
        program_version: VERSION.into(),
        planners: planners.iter().map(|p| p.name().to_string()).collect(),
        scenes: scenes.list.iter().map(|(n, _, _)| n.clone()).collect(),
        scene_hashes: scenes
            .list
            .iter()
            .map(|(n, _, h)| (n.clone(), h.clone()))
            .collect::<BTreeMap<_, _>>(),
        trials: args.trials,
        seed: args.seed,
        sims: args.solver.sims,
        time_ms: args.solver.time_ms,
        particles: args.solver.particles,
        n_odds: args.solver.n_odds,
        grid_resolution: args.solver.grid_resolution,
        min_cells_seen: args.solver.min_cells_seen,
        perception: args.solver.perception_kind().name().into(),
        pipeline: pipeline.recorded(),
        shard: args.shard,
    }
}

/// Trials at once: `--jobs`, else the cores; warns when a time budget would
/// be shared by more trials than cores.
fn n_jobs(args: &ExperimentArgs, jobs: &[Job]) -> usize {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let n = args.jobs.unwrap_or(cores).max(1);
    if n > cores && jobs.iter().any(|j| j.cfg.time_ms.is_some()) {
        eprintln!(
            "warning: --jobs {n} > {cores} cores with a planning-time budget: trials share cores and plan fewer simulations"
        );
    }
    n
}

/// Opens `trials.jsonl` for appending; a line cut short by an interruption
/// gets its newline first, so that it cannot swallow the next row.
fn open_for_append(jsonl: &Path) -> anyhow::Result<std::fs::File> {
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .read(true)
        .append(true)
        .open(jsonl)
        .with_context(|| format!("cannot open {}", jsonl.display()))?;
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    if len > 0 {
        let mut last = [0u8; 1];
        file.seek(SeekFrom::Start(len - 1))
            .and_then(|_| file.read_exact(&mut last))
            .with_context(|| format!("cannot read {}", jsonl.display()))?;
        if last[0] != b'\n' {
            file.write_all(b"\n")
                .with_context(|| format!("cannot write {}", jsonl.display()))?;
        }
    }
    Ok(file)
}

/// Progress of the trials: a bar with the count and the time left on a
/// terminal; on anything else (a log, a SLURM output file) no bar at all,
/// only one plain line per finished trial with the count and the time left.
struct Progress {
    bar: indicatif::ProgressBar,
    tty: bool,
    verbose: bool,
    total: usize,
    start: Instant,
}

impl Progress {
    fn new(total: usize, verbose: bool) -> Self {
        let tty = std::io::stderr().is_terminal();
        let bar = if tty {
            indicatif::ProgressBar::new(total as u64)
        } else {
            indicatif::ProgressBar::hidden()
        };
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} trials (eta {eta}) {msg}",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        Self {
            bar,
            tty,
            verbose,
            total,
            start: Instant::now(),
        }
    }

    /// One more trial done (`done` of them so far).
    fn finished(&self, row: &TrialRow, done: usize) {
        self.bar.inc(1);
        self.bar.set_message(format!(
            "last: {} {} #{} {}",
            row.scene,
            row.planner,
            row.trial,
            outcome(row)
        ));
        let left = self.time_left(done);
        let msg = format!(
            "[{done}/{}, {} left] {}",
            self.total,
            indicatif::HumanDuration(left),
            trial_line(row)
        );
        if !self.tty {
            eprintln!("{msg}");
        } else if self.verbose {
            self.bar.println(msg);
        }
    }

    /// The time left if the remaining trials take as long as the finished ones did.
    fn time_left(&self, done: usize) -> Duration {
        let per = self.start.elapsed().as_secs_f64() / done.max(1) as f64;
        Duration::from_secs_f64(per * self.total.saturating_sub(done) as f64)
    }
}

fn outcome(r: &TrialRow) -> &'static str {
    if r.error.is_some() {
        "error"
    } else if r.success {
        "success"
    } else {
        "failure"
    }
}

fn run_jobs(
    args: &ExperimentArgs,
    scenes: &Scenes,
    jobs: Vec<Job>,
    pipeline: &PipelineOverrides,
    n_jobs: usize,
    jsonl: &Path,
) -> anyhow::Result<()> {
    let file = open_for_append(jsonl)?;
    let progress = Progress::new(jobs.len(), args.verbose);
    let sink = Mutex::new((file, 0usize, None::<anyhow::Error>));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n_jobs)
        .build()
        .context("cannot start the trial threads")?;
    let perception = args.solver.perception_kind();
    pool.install(|| {
        jobs.par_iter().for_each(|job| {
            if sink.lock().map(|s| s.2.is_some()).unwrap_or(true) {
                return; // writing failed: stop starting trials
            }
            let (arg, scene, scene_h) = &scenes.list[job.scene];
            let row = run_trial(arg, scene, scene_h, job, perception, pipeline);
            let Ok(mut s) = sink.lock() else { return };
            if let Err(e) = append_row(&mut s.0, &row) {
                s.2.get_or_insert(e.context(format!(
                    "{} was not saved to {} (the rows before it are kept; it runs again on resume)",
                    row.label(),
                    jsonl.display()
                )));
                return;
            }
            s.1 += 1;
            let done = s.1;
            drop(s);
            progress.finished(&row, done);
        })
    });
    progress.bar.finish_and_clear();
    let (_, _, err) = sink
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a trial thread panicked while writing"))?;
    match err {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Appends one row as one line, in one write, flushed.
fn append_row(file: &mut std::fs::File, row: &TrialRow) -> anyhow::Result<()> {
    let mut line = serde_json::to_string(row)?;
    line.push('\n');
    file.write_all(line.as_bytes())?;
    file.flush()?;
    Ok(())
}

fn trial_line(r: &TrialRow) -> String {
    match &r.error {
        Some(e) => format!("{} {} trial {}: ERROR {e}", r.scene, r.planner, r.trial),
        None => format!(
            "{} {} trial {}: {}, return {:.1}, {} steps, {:.1} ms/step, {:.0} sims/step",
            r.scene,
            r.planner,
            r.trial,
            outcome(r),
            r.discounted_return,
            r.steps,
            r.planning_ms_per_step,
            r.sims_per_step
        ),
    }
}

/// One trial; never fails (errors and panics go into the row).
fn run_trial(
    arg: &str,
    scene: &Scene,
    scene_h: &str,
    job: &Job,
    perception: PerceptionKind,
    pipeline: &PipelineOverrides,
) -> TrialRow {
    let cfg = &job.cfg;
    let start = Instant::now();
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        simulate(scene, cfg, perception, pipeline, &mut |_| {})
    }));
    let mut row = TrialRow {
        scene: scene.name.clone(),
        scenario: arg.to_string(),
        planner: job.planner.name().into(),
        trial: job.trial,
        seed: cfg.seed,
        config_hash: job.hash.clone(),
        scene_hash: scene_h.to_string(),
        program_version: VERSION.into(),
        sims: cfg.sims,
        time_ms: cfg.time_ms,
        particles: cfg.particles,
        n_odds: cfg.params.n_odds,
        grid_resolution: cfg.grid_resolution,
        perception: perception.name().into(),
        min_cells_seen: cfg.params.min_cells_seen,
        discounted_return: 0.0,
        steps: 0,
        success: false,
        declared: None,
        objects_detected: 0,
        planning_ms_per_step: 0.0,
        sims_per_step: 0.0,
        step_planning_ms: Vec::new(),
        step_sims: Vec::new(),
        wall_s: 0.0,
        error: None,
    };
    match result {
        Ok(Ok(log)) => {
            row.discounted_return = log.discounted_return;
            row.steps = log.n_steps;
            row.success = log.success;
            row.declared = log.declared;
            row.objects_detected = log.objects_detected;
            row.step_planning_ms = log.steps.iter().map(|s| s.planning_ms).collect();
            row.step_sims = log.steps.iter().map(|s| s.sims).collect();
            row.planning_ms_per_step = crate::settings::mean(row.step_planning_ms.iter().copied());
            row.sims_per_step = crate::settings::mean(row.step_sims.iter().map(|&s| s as f64));
            row.error = log.error;
        }
        Ok(Err(e)) => row.error = Some(format!("{e:#}")),
        Err(p) => row.error = Some(format!("panicked: {}", panic_message(&p))),
    }
    row.wall_s = start.elapsed().as_secs_f64();
    row
}

/// Reads `trials.jsonl`, reduces it to one row per trial and writes the tables.
fn tables_from_file(dir: &Path, jsonl: &Path, prefer: Prefer) -> anyhow::Result<()> {
    let (rows, warnings) = trials::read_rows(jsonl)?;
    print_warnings(&warnings);
    anyhow::ensure!(!rows.is_empty(), "{} holds no trials", jsonl.display());
    let (rows, warnings) = trials::one_per_trial(rows, prefer);
    print_warnings(&warnings);
    tabulate(dir, &rows)
}

/// Writes `table.md` and `table.csv` (each atomically; one that fails does
/// not stop the other, and the error names what was not written) and prints
/// the Markdown.
pub fn tabulate(dir: &Path, rows: &[TrialRow]) -> anyhow::Result<()> {
    let t = table::Tables::from_rows(rows);
    for ((scene, planner), c) in &t.cells {
        if c.hashes.len() > 1 {
            eprintln!(
                "warning: {scene} / {planner} mixes trials of {} configurations (see {}); its cell is marked",
                c.hashes.len(),
                dir.join(folder::FILE).display()
            );
        }
    }
    let md = t.markdown(&dir.display().to_string());
    let files = [("table.md", md.clone()), ("table.csv", t.csv())];
    let failures: Vec<String> = files
        .iter()
        .filter_map(|(name, text)| {
            crate::atomic::write(&dir.join(name), text.as_bytes())
                .err()
                .map(|e| format!("{e:#}"))
        })
        .collect();
    print!("{md}");
    anyhow::ensure!(
        failures.is_empty(),
        "{} (trials.jsonl is unchanged: `--tables-only` writes the tables again)",
        failures.join("; ")
    );
    eprintln!(
        "wrote {} and {}",
        dir.join("table.md").display(),
        dir.join("table.csv").display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shorthands_expand_in_order_without_duplicates() {
        let v = |xs: &[&str]| expand_scenes(&xs.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert_eq!(
            v(&["hidden"]),
            ["hidden_1", "hidden_2", "hidden_3", "hidden_4"]
        );
        assert_eq!(
            v(&["objects"]),
            [
                "objects_2",
                "objects_4",
                "objects_6",
                "objects_8",
                "objects_10"
            ]
        );
        assert_eq!(v(&["sweep"]), ["sweep_4", "sweep_8", "sweep_12"]);
        assert_eq!(v(&["kinds"]).len(), 8);
        assert!(
            v(&["kinds"]).iter().all(|n| Scene::builtin(n).is_ok()),
            "every kind is a built-in scene"
        );
        assert_eq!(
            v(&["hidden_2", "hidden", " x.toml "]),
            ["hidden_2", "hidden_1", "hidden_3", "hidden_4", "x.toml"]
        );
    }

    #[test]
    fn seeds_and_hashes() {
        assert_eq!(trial_seed(0, "hidden_1", 3), trial_seed(0, "hidden_1", 3));
        assert_ne!(trial_seed(0, "hidden_1", 3), trial_seed(0, "hidden_2", 3));
        assert_ne!(trial_seed(0, "hidden_1", 3), trial_seed(1, "hidden_1", 3));
        let a = EpisodeConfig {
            seed: 1,
            ..EpisodeConfig::default()
        };
        let b = EpisodeConfig {
            seed: 2,
            ..EpisodeConfig::default()
        };
        let c = EpisodeConfig {
            sims: 7,
            ..EpisodeConfig::default()
        };
        let none = PipelineOverrides::default();
        let h = |c: &EpisodeConfig| config_hash(c, PerceptionKind::Oracle, &none, 0, "s");
        assert_eq!(h(&a), h(&b), "the seed is not part of the hash");
        assert_ne!(h(&a), h(&c));
        let pc = |p: &PipelineOverrides| config_hash(&a, PerceptionKind::Pointcloud, p, 0, "s");
        assert_ne!(h(&a), pc(&none));
        assert_ne!(
            h(&a),
            config_hash(&a, PerceptionKind::Oracle, &none, 0, "t"),
            "the scene's content is"
        );
        let split_off = PipelineOverrides {
            top_step: Some(0.0),
            ..Default::default()
        };
        assert_ne!(pc(&none), pc(&split_off), "pipeline overrides are");
        // without overrides, the hash of the layout before they existed
        let mut c0 = a.clone();
        c0.seed = 0;
        c0.threads = 1;
        let before = serde_json::to_string(&(c0, PerceptionKind::Pointcloud, 0u64, "s", VERSION));
        assert_eq!(pc(&none), fnv_hex(before.unwrap().as_bytes()));
    }

    #[test]
    fn the_scene_hash_follows_content_not_origin() {
        let s = Scene::builtin("hidden_1").unwrap();
        let mut copy = s.clone();
        copy.origin = "/elsewhere/hidden_1.toml".into();
        assert_eq!(scene_hash(&s), scene_hash(&copy));
        assert_eq!(
            scene_hash(&s),
            scene_hash(&Scene::builtin("hidden_1").unwrap())
        );
        let mut moved = s.clone();
        let t = moved.target;
        moved.objects[t].obox.center.x += 0.1;
        assert_ne!(scene_hash(&s), scene_hash(&moved));
    }

    #[test]
    fn shards_partition_the_job_list() {
        assert_eq!("1/4".parse::<Shard>(), Ok(Shard { index: 1, count: 4 }));
        for bad in ["4/4", "0/0", "1", "a/2", "-1/2", ""] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.contains("0 <= I < N"), "{bad}: {e}");
        }
        let shards: Vec<Shard> = (0..3).map(|index| Shard { index, count: 3 }).collect();
        for pos in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.holds(pos)).count(), 1);
        }
        assert_eq!(job_position(1, 0, 2, 2, 3), 8);
        assert_eq!(
            Shard { index: 2, count: 4 }.folder(Path::new("out")),
            Path::new("out/shard-2-of-4")
        );
    }

    #[test]
    fn a_planner_named_twice_runs_once() {
        use PlannerKind::*;
        assert_eq!(unique_planners(&[Pomcp, GpomcpM, Pomcp]), [Pomcp, GpomcpM]);
    }
}
