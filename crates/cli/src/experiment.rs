//! `gpomcp experiment`: planners x scenes x trials, the paper's tables
//! (BENCHMARKS.md section 2).
//!
//! Trials run in parallel (rayon, one single-threaded search each); each is
//! fully determined by (seed, scene, planner, trial index). Each finished
//! trial is appended at once as one JSON line to `DIR/trials.jsonl`; a rerun
//! on the same folder skips the trials already there, so an interrupted run
//! loses at most the trials in flight. The tables (`table.md`, `table.csv`)
//! are computed from the jsonl alone (`--tables-only` redoes just that).

use std::collections::{HashMap, HashSet};
use std::io::{IsTerminal, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use rayon::prelude::*;
use search::episode::{EpisodeConfig, PlannerKind};
use serde::{Deserialize, Serialize};
use world::Scene;

use crate::run::{
    PerceptionKind, SolverArgs, episode_config, load_scene, panic_message, parse_planner, simulate,
};
use crate::table;

#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// Planners, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "gpomcp_m,gpomcp_b,pomcp_f,pomcp", value_parser = parse_planner)]
    pub planners: Vec<PlannerKind>,
    /// Scenes, comma-separated: built-in names or TOML paths; `hidden` = hidden_1..4,
    /// `objects` = objects_2..10 (the object-count sweep).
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
    /// Output folder (trials.jsonl, table.md, table.csv).
    #[arg(long, default_value = "reports/experiment")]
    pub out: PathBuf,
    /// Only (re)write the tables from DIR/trials.jsonl.
    #[arg(long)]
    pub tables_only: bool,
    /// Print one line per finished trial even on a terminal.
    #[arg(long, short)]
    pub verbose: bool,
}

/// One finished trial: one line of `trials.jsonl`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrialRow {
    pub scene: String,
    /// The `--scenes` entry it came from (built-in name or path).
    #[serde(default)]
    pub scenario: String,
    pub planner: String,
    pub trial: usize,
    pub seed: u64,
    /// Hash of everything but the seed that fixes the trial (the episode config, the perception, the base seed).
    pub config_hash: String,
    #[serde(default)]
    pub sims: u64,
    #[serde(default)]
    pub time_ms: Option<u64>,
    #[serde(default)]
    pub particles: usize,
    #[serde(default)]
    pub n_odds: usize,
    #[serde(default)]
    pub grid_resolution: f32,
    #[serde(default)]
    pub perception: String,
    /// The planner's sensor model (`SearchParams::min_cells_seen`); 1 in rows
    /// written before it existed.
    #[serde(default = "search::params::default_min_cells_seen")]
    pub min_cells_seen: u32,
    pub discounted_return: f64,
    pub steps: u32,
    pub success: bool,
    #[serde(default)]
    pub declared: Option<usize>,
    #[serde(default)]
    pub objects_detected: usize,
    /// Mean planning time per step (ms).
    #[serde(default)]
    pub planning_ms_per_step: f64,
    /// Mean simulations per step.
    #[serde(default)]
    pub sims_per_step: f64,
    #[serde(default)]
    pub step_planning_ms: Vec<f64>,
    #[serde(default)]
    pub step_sims: Vec<u64>,
    #[serde(default)]
    pub wall_s: f64,
    /// Set when the trial could not run or stopped on an error; such trials stay out of the tables.
    #[serde(default)]
    pub error: Option<String>,
}

/// `hidden` and `objects` shorthands expanded, duplicates dropped, order kept.
pub fn expand_scenes(list: &[String]) -> Vec<String> {
    let builtin = Scene::builtin_names();
    let mut out: Vec<String> = Vec::new();
    for s in list.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
        let group: Vec<String> = match s {
            "hidden" | "objects" => {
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

/// FNV-1a, 64 bits, as 16 hex digits.
pub fn fnv_hex(bytes: &[u8]) -> String {
    format!("{:016x}", fnv(bytes))
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The hash stored with each trial: the config without its seed, the perception and the base seed.
pub fn config_hash(cfg: &EpisodeConfig, perception: PerceptionKind, base_seed: u64) -> String {
    let mut c = cfg.clone();
    c.seed = 0;
    c.threads = 1;
    let text = serde_json::to_string(&(c, perception, base_seed)).unwrap_or_default();
    fnv_hex(text.as_bytes())
}

/// The seed of trial `trial` on `scene`: the same for every planner (common random numbers).
pub fn trial_seed(base: u64, scene: &str, trial: usize) -> u64 {
    pomdp::util::mix_seed(
        pomdp::util::mix_seed(base, fnv(scene.as_bytes())),
        trial as u64,
    )
}

/// Reads `trials.jsonl`; unreadable lines (a line cut by an interruption) are reported and skipped.
pub fn read_rows(path: &Path) -> anyhow::Result<(Vec<TrialRow>, Vec<String>)> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), Vec::new())),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let mut rows = Vec::new();
    let mut warnings = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<TrialRow>(line) {
            Ok(r) => rows.push(r),
            Err(e) => warnings.push(format!(
                "{}:{}: skipped an unreadable line ({e})",
                path.display(),
                i + 1
            )),
        }
    }
    Ok((rows, warnings))
}

struct Job {
    scene: usize,
    planner: PlannerKind,
    trial: usize,
    cfg: EpisodeConfig,
    hash: String,
}

pub fn run(args: ExperimentArgs) -> anyhow::Result<()> {
    let jsonl = args.out.join("trials.jsonl");
    if args.tables_only {
        anyhow::ensure!(
            jsonl.exists(),
            "{} does not exist: nothing to tabulate",
            jsonl.display()
        );
        return write_and_print_tables(&args.out, &jsonl);
    }
    anyhow::ensure!(!args.planners.is_empty(), "--planners is empty");
    anyhow::ensure!(args.trials >= 1, "--trials must be at least 1");
    let names = expand_scenes(&args.scenes);
    anyhow::ensure!(!names.is_empty(), "--scenes is empty");
    let scenes: Vec<(String, Scene)> = names
        .iter()
        .map(|n| load_scene(n).map(|s| (n.clone(), s)))
        .collect::<anyhow::Result<_>>()?;
    let mut seen_names = HashSet::new();
    for (arg, s) in &scenes {
        anyhow::ensure!(
            seen_names.insert(s.name.clone()),
            "two scenes are named `{}` (the second from {arg}): trials are keyed by scene name",
            s.name
        );
    }
    let mut planners = args.planners.clone();
    planners.dedup();

    // A perception that cannot be built fails here, not once per trial.
    crate::run::make_perceiver(args.solver.perception, &scenes[0].1, 0)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let (existing, warnings) = read_rows(&jsonl)?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    // Trials that ended on an error are run again (the newer line wins in the tables).
    let done: HashMap<(String, String, usize), String> = existing
        .iter()
        .filter(|r| r.error.is_none())
        .map(|r| {
            (
                (r.scene.clone(), r.planner.clone(), r.trial),
                r.config_hash.clone(),
            )
        })
        .collect();

    // Every (scene, planner, trial) not yet in the file; a trial there under
    // another configuration is refused rather than mixed into the tables.
    let mut jobs = Vec::new();
    let mut skipped = 0usize;
    for (si, (_, scene)) in scenes.iter().enumerate() {
        for &p in &planners {
            for t in 0..args.trials {
                let seed = trial_seed(args.seed, &scene.name, t);
                let cfg = episode_config(scene, p, &args.solver, seed, 1)
                    .with_context(|| format!("configuration for scene {}", scene.name))?;
                let hash = config_hash(&cfg, args.solver.perception, args.seed);
                match done.get(&(scene.name.clone(), p.name().to_string(), t)) {
                    Some(h) if *h == hash => skipped += 1,
                    Some(h) => anyhow::bail!(
                        "{} already holds trial {t} of {} / {} under another configuration (hash {h}, now {hash}); use another --out or the same flags",
                        jsonl.display(),
                        scene.name,
                        p.name()
                    ),
                    None => jobs.push(Job {
                        scene: si,
                        planner: p,
                        trial: t,
                        cfg,
                        hash,
                    }),
                }
            }
        }
    }
    let settings = serde_json::json!({
        "planners": planners.iter().map(|p| p.name()).collect::<Vec<_>>(),
        "scenes": names,
        "trials": args.trials,
        "seed": args.seed,
        "sims": args.solver.sims,
        "time_ms": args.solver.time_ms,
        "particles": args.solver.particles,
        "n_odds": args.solver.n_odds,
        "grid_resolution": args.solver.grid_resolution,
        "perception": args.solver.perception.name(),
    });
    let settings_path = args.out.join("experiment.json");
    std::fs::write(&settings_path, serde_json::to_string_pretty(&settings)?)
        .with_context(|| format!("cannot write {}", settings_path.display()))?;

    let n_jobs = args
        .jobs
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .max(1);
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    if n_jobs > cores && jobs.iter().any(|j| j.cfg.time_ms.is_some()) {
        eprintln!(
            "warning: --jobs {n_jobs} > {cores} cores with a planning-time budget: trials share cores and plan fewer simulations"
        );
    }
    eprintln!(
        "experiment: {} scenes x {} planners x {} trials = {} trials; {} already in {}, {} to run on {} jobs",
        scenes.len(),
        planners.len(),
        args.trials,
        scenes.len() * planners.len() * args.trials,
        skipped,
        jsonl.display(),
        jobs.len(),
        n_jobs
    );
    if !jobs.is_empty() {
        run_jobs(&args, &scenes, jobs, n_jobs, &jsonl)?;
    }
    write_and_print_tables(&args.out, &jsonl)
}

fn run_jobs(
    args: &ExperimentArgs,
    scenes: &[(String, Scene)],
    jobs: Vec<Job>,
    n_jobs: usize,
    jsonl: &Path,
) -> anyhow::Result<()> {
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .read(true)
        .append(true)
        .open(jsonl)
        .with_context(|| format!("cannot open {}", jsonl.display()))?;
    // A line cut short by an interruption must not swallow the next one.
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
    let tty = std::io::stderr().is_terminal();
    let total = jobs.len();
    let pb = if tty {
        indicatif::ProgressBar::new(total as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:30}] {pos}/{len} trials (eta {eta}) {msg}",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    let sink = Mutex::new((file, 0usize, None::<anyhow::Error>));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n_jobs)
        .build()
        .context("cannot start the trial threads")?;
    let perception = args.solver.perception;
    pool.install(|| {
        jobs.par_iter().for_each(|job| {
            if sink.lock().map(|s| s.2.is_some()).unwrap_or(true) {
                return; // writing failed: stop starting trials
            }
            let (arg, scene) = &scenes[job.scene];
            let row = run_trial(arg, scene, job, perception);
            let line = serde_json::to_string(&row).map(|mut l| {
                l.push('\n');
                l
            });
            let Ok(mut s) = sink.lock() else { return };
            let written = line.map_err(anyhow::Error::from).and_then(|l| {
                s.0.write_all(l.as_bytes())?;
                s.0.flush()?;
                Ok(())
            });
            if let Err(e) = written {
                s.2.get_or_insert(e.context(format!("cannot append to {}", jsonl.display())));
                return;
            }
            s.1 += 1;
            let done = s.1;
            drop(s);
            pb.inc(1);
            pb.set_message(format!(
                "last: {} {} #{} {}",
                row.scene,
                row.planner,
                row.trial,
                if row.error.is_some() {
                    "error"
                } else if row.success {
                    "success"
                } else {
                    "failure"
                }
            ));
            let msg = format!("[{done}/{total}] {}", trial_line(&row));
            if !tty {
                eprintln!("{msg}");
            } else if args.verbose {
                pb.println(msg);
            }
        })
    });
    pb.finish_and_clear();
    let (_, _, err) = sink
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a trial thread panicked while writing"))?;
    match err {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

fn trial_line(r: &TrialRow) -> String {
    match &r.error {
        Some(e) => format!("{} {} trial {}: ERROR {e}", r.scene, r.planner, r.trial),
        None => format!(
            "{} {} trial {}: {}, return {:.1}, {} steps, {:.1} ms/step, {:.0} sims/step",
            r.scene,
            r.planner,
            r.trial,
            if r.success { "success" } else { "failure" },
            r.discounted_return,
            r.steps,
            r.planning_ms_per_step,
            r.sims_per_step
        ),
    }
}

/// One trial; never fails (errors and panics go into the row).
fn run_trial(arg: &str, scene: &Scene, job: &Job, perception: PerceptionKind) -> TrialRow {
    let cfg = &job.cfg;
    let start = Instant::now();
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        simulate(scene, cfg, perception, &mut |_| {})
    }));
    let mut row = TrialRow {
        scene: scene.name.clone(),
        scenario: arg.to_string(),
        planner: job.planner.name().into(),
        trial: job.trial,
        seed: cfg.seed,
        config_hash: job.hash.clone(),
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
            row.planning_ms_per_step = crate::run::mean(row.step_planning_ms.iter().copied());
            row.sims_per_step = crate::run::mean(row.step_sims.iter().map(|&s| s as f64));
            row.error = log.error;
        }
        Ok(Err(e)) => row.error = Some(format!("{e:#}")),
        Err(p) => row.error = Some(format!("panicked: {}", panic_message(&p))),
    }
    row.wall_s = start.elapsed().as_secs_f64();
    row
}

/// One row per (scene, planner, trial): the last one in the file (a retried trial supersedes its error).
pub fn latest_rows(rows: Vec<TrialRow>) -> Vec<TrialRow> {
    let mut index: HashMap<(String, String, usize), usize> = HashMap::new();
    let mut out: Vec<TrialRow> = Vec::new();
    for r in rows {
        match index.get(&(r.scene.clone(), r.planner.clone(), r.trial)) {
            Some(&i) => out[i] = r,
            None => {
                index.insert((r.scene.clone(), r.planner.clone(), r.trial), out.len());
                out.push(r);
            }
        }
    }
    out
}

fn write_and_print_tables(dir: &Path, jsonl: &Path) -> anyhow::Result<()> {
    let (rows, warnings) = read_rows(jsonl)?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    anyhow::ensure!(!rows.is_empty(), "{} holds no trials", jsonl.display());
    let rows = latest_rows(rows);
    let t = table::Tables::from_rows(&rows);
    let md = t.markdown(&dir.display().to_string());
    let md_path = dir.join("table.md");
    std::fs::write(&md_path, &md).with_context(|| format!("cannot write {}", md_path.display()))?;
    let csv_path = dir.join("table.csv");
    std::fs::write(&csv_path, t.csv())
        .with_context(|| format!("cannot write {}", csv_path.display()))?;
    print!("{md}");
    eprintln!("wrote {} and {}", md_path.display(), csv_path.display());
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
        let h = |c: &EpisodeConfig| config_hash(c, PerceptionKind::Oracle, 0);
        assert_eq!(h(&a), h(&b), "the seed is not part of the hash");
        assert_ne!(h(&a), h(&c));
        assert_ne!(h(&a), config_hash(&a, PerceptionKind::Pointcloud, 0));
    }
}
