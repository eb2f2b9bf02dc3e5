//! `gpomcp experiment merge`: the shard folders of one experiment (each from
//! `gpomcp experiment --shard I/N`) combined into one folder whose rows and
//! tables are those of the unsharded run, trial by trial.
//!
//! Nothing is mixed: shards of different configurations (another flag, an
//! edited scene, another program version, another shard count) are refused
//! with the folder and the key that differ; a missing shard or trial is
//! refused unless `--partial` says a partial table is wanted. The shard
//! folders are only read, so a merge can always be redone.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::experiment::{Shard, job_position, tabulate};
use crate::folder::{self, Configuration, ExperimentFile, Record};
use crate::trials::{self, Prefer, Sourced, TrialRow};

#[derive(clap::Args)]
pub struct MergeArgs {
    /// The merged folder: trials.jsonl (one row per trial, in job order),
    /// experiment.json (the configuration and the shards merged), tables.
    #[arg(long)]
    pub out: PathBuf,
    /// The shard folders, e.g. OUT/shard-*-of-4.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,
    /// Merge even when shards or trials are missing (the tables then count
    /// fewer trials; a warning says which are missing).
    #[arg(long)]
    pub partial: bool,
    /// When two finished rows exist for one trial, let the last one count
    /// (default: the first; either way a warning names both).
    #[arg(long)]
    pub prefer_last: bool,
}

/// One shard folder as read.
struct ShardDir {
    dir: PathBuf,
    config: Configuration,
    shard: Shard,
    rows: Vec<Sourced>,
}

pub fn run(args: MergeArgs) -> anyhow::Result<()> {
    let mut shards = args
        .shards
        .iter()
        .map(|d| read_shard(d))
        .collect::<anyhow::Result<Vec<_>>>()?;
    shards.sort_by_key(|s| s.shard.index);
    check_same_experiment(&shards)?;
    check_all_shards(&shards, args.partial)?;
    let config = shards[0].config.unsharded();
    let count = shards[0].shard.count;
    let mut all = Vec::new();
    for s in &mut shards {
        for r in std::mem::take(&mut s.rows) {
            check_row(&r, &s.config, s.shard, &s.dir)?;
            all.push(r);
        }
    }
    let prefer = Prefer::from_flag(args.prefer_last);
    let rows = merged_rows(all, &config, count, prefer, args.partial)?;
    write_merged(&args.out, &shards, &config, &rows)
}

/// Reads a shard folder's record and rows; a folder that is not one shard
/// of one configuration is refused, naming the folder.
fn read_shard(dir: &Path) -> anyhow::Result<ShardDir> {
    let file = match folder::read(dir)? {
        Record::Read(f) => f,
        Record::Missing => anyhow::bail!(
            "{} holds no {}: not an experiment folder",
            dir.display(),
            folder::FILE
        ),
        Record::Unreadable(why) => anyhow::bail!(
            "{} is unreadable ({why}): cannot tell which configuration the shard ran",
            dir.join(folder::FILE).display()
        ),
    };
    let configs = file.parsed();
    anyhow::ensure!(
        file.configurations.len() == 1 && configs.len() == 1,
        "{} records {} configurations{}: a shard folder must hold one (it was resumed with other settings, or by an older gpomcp); rerun that shard into a fresh folder",
        dir.join(folder::FILE).display(),
        file.configurations.len(),
        if configs.len() < file.configurations.len() {
            " of which some are from an older gpomcp"
        } else {
            ""
        }
    );
    let config = configs.into_iter().next().context("one configuration")?;
    let shard = config.shard.with_context(|| {
        format!(
            "{} is not a shard folder (it was run without --shard); merge combines the folders of `experiment --shard I/N`",
            dir.display()
        )
    })?;
    // The record is input like any other: a hand-edited shard must not divide by zero.
    anyhow::ensure!(
        shard.index < shard.count,
        "{} names shard {shard}, which does not exist (0 <= I < N)",
        dir.join(folder::FILE).display()
    );
    let (rows, warnings) = trials::read_rows(&dir.join("trials.jsonl"))?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    Ok(ShardDir {
        dir: dir.to_path_buf(),
        config,
        shard,
        rows,
    })
}

/// All shards come from one experiment: the same shard count and the same
/// configuration apart from the shard index; no shard is given twice.
fn check_same_experiment(shards: &[ShardDir]) -> anyhow::Result<()> {
    let first = shards.first().context("no shard folders given")?;
    let base = first.config.unsharded();
    for s in &shards[1..] {
        anyhow::ensure!(
            s.shard.count == first.shard.count,
            "{} is shard {} but {} is shard {}: the shard count differs, so they are slices of different splits",
            s.dir.display(),
            s.shard,
            first.dir.display(),
            first.shard
        );
        if let Some((key, a, b)) = folder::first_difference(&base, &s.config.unsharded()) {
            anyhow::bail!(
                "{} holds another configuration than {}: `{key}` is {b} there, {a} here; only the shards of one experiment merge",
                s.dir.display(),
                first.dir.display()
            );
        }
    }
    for w in shards.windows(2) {
        anyhow::ensure!(
            w[0].shard.index != w[1].shard.index,
            "{} and {} are both shard {}",
            w[0].dir.display(),
            w[1].dir.display(),
            w[0].shard
        );
    }
    Ok(())
}

/// Every shard index is present, unless a partial merge is asked for.
fn check_all_shards(shards: &[ShardDir], partial: bool) -> anyhow::Result<()> {
    let n = shards[0].shard.count;
    let given: HashSet<usize> = shards.iter().map(|s| s.shard.index).collect();
    let missing: Vec<String> = (0..n)
        .filter(|i| !given.contains(i))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    let msg = format!(
        "shard {} not given (folders shard-I-of-{n})",
        missing.join(", ")
    );
    anyhow::ensure!(
        partial,
        "{msg}: give all {n} shard folders, or --partial for a partial table"
    );
    eprintln!("warning: {msg}; merging the others (--partial)");
    Ok(())
}

/// The row's position in the full job list under configuration `c`, or
/// why the configuration could not have produced it.
fn locate(row: &TrialRow, c: &Configuration) -> Result<usize, String> {
    let si = c.scenes.iter().position(|s| *s == row.scenario);
    let pi = c.planners.iter().position(|p| *p == row.planner);
    let (Some(si), Some(pi)) = (si, pi) else {
        return Err(format!(
            "its scene entry `{}` or planner is not in the configuration",
            row.scenario
        ));
    };
    if row.trial >= c.trials {
        return Err(format!(
            "it is beyond the {} trials of the configuration",
            c.trials
        ));
    }
    Ok(job_position(si, pi, row.trial, c.planners.len(), c.trials))
}

/// Checks that a shard's row is one its configuration and shard index would
/// have produced; refuses it otherwise, naming file and line.
fn check_row(r: &Sourced, c: &Configuration, shard: Shard, dir: &Path) -> anyhow::Result<()> {
    let pos = locate(&r.row, c).map_err(|why| {
        anyhow::anyhow!(
            "{}: {} does not belong in {}: {why}",
            r.at,
            r.row.label(),
            dir.display()
        )
    })?;
    anyhow::ensure!(
        shard.holds(pos),
        "{}: {} belongs to shard {}/{}, not to shard {shard} whose folder holds it",
        r.at,
        r.row.label(),
        pos % shard.count,
        shard.count
    );
    Ok(())
}

/// One row per trial, in job order; missing trials are refused unless the
/// merge is partial, trials that ended on an error are reported.
fn merged_rows(
    rows: Vec<Sourced>,
    c: &Configuration,
    count: usize,
    prefer: Prefer,
    partial: bool,
) -> anyhow::Result<Vec<TrialRow>> {
    let (rows, warnings) = trials::one_per_trial(rows, prefer);
    for w in warnings {
        eprintln!("warning: {w}");
    }
    // Every row passed check_row, so every row has a position.
    let mut keyed: Vec<(usize, TrialRow)> = rows
        .into_iter()
        .map(|r| (locate(&r, c).unwrap_or(usize::MAX), r))
        .collect();
    keyed.sort_by_key(|(p, _)| *p);
    let total = c.scenes.len() * c.planners.len() * c.trials;
    let present: HashSet<usize> = keyed.iter().map(|(p, _)| *p).collect();
    let missing: Vec<usize> = (0..total).filter(|p| !present.contains(p)).collect();
    if !missing.is_empty() {
        let msg = format!(
            "{} of {total} trials are missing from the shards, e.g. {} (shard {}/{})",
            missing.len(),
            describe(missing[0], c),
            missing[0] % count,
            count
        );
        anyhow::ensure!(
            partial,
            "{msg}: resume that shard (run its command again) or merge with --partial"
        );
        eprintln!("warning: {msg} (--partial)");
    }
    let errors = keyed.iter().filter(|(_, r)| r.error.is_some()).count();
    if errors > 0 {
        eprintln!(
            "warning: {errors} trials ended on an error and stay out of the tables; resuming their shards retries them"
        );
    }
    Ok(keyed.into_iter().map(|(_, r)| r).collect())
}

/// Refuses to overwrite `OUT/trials.jsonl` unless `OUT` is an earlier merge
/// and every trial it holds is among the new rows: a folder with trials of
/// its own (an unsharded run, or trials resumed into a partial merge) never
/// loses them to a merge.
fn check_overwrite(out: &Path, jsonl: &Path, rows: &[TrialRow]) -> anyhow::Result<()> {
    if !jsonl.exists() {
        return Ok(());
    }
    let is_merge = matches!(folder::read(out)?, Record::Read(ref f) if !f.merged_from.is_empty());
    anyhow::ensure!(
        is_merge,
        "{} already holds trials of its own: merge into a new folder",
        jsonl.display()
    );
    let new: HashSet<_> = rows.iter().map(TrialRow::key).collect();
    let (old, _) = trials::read_rows(jsonl)?;
    let lost: Vec<&Sourced> = old.iter().filter(|s| !new.contains(&s.row.key())).collect();
    if let Some(first) = lost.first() {
        anyhow::bail!(
            "{} holds {} trials that the shards do not (e.g. {} at {}): merge into a new folder",
            jsonl.display(),
            lost.len(),
            first.row.label(),
            first.at
        );
    }
    Ok(())
}

/// "trial 3 of hidden_1 / pomcp" for a job position.
fn describe(pos: usize, c: &Configuration) -> String {
    let (per_scene, t) = (c.planners.len() * c.trials, c.trials);
    format!(
        "trial {} of {} / {}",
        pos % t,
        c.scenes[pos / per_scene],
        c.planners[(pos % per_scene) / t]
    )
}

/// Writes the merged folder: rows, record, tables.
fn write_merged(
    out: &Path,
    shards: &[ShardDir],
    config: &Configuration,
    rows: &[TrialRow],
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let jsonl = out.join("trials.jsonl");
    check_overwrite(out, &jsonl, rows)?;
    let mut text = String::new();
    for r in rows {
        text.push_str(&serde_json::to_string(r)?);
        text.push('\n');
    }
    crate::atomic::write(&jsonl, text.as_bytes())?;
    let record = ExperimentFile {
        configurations: vec![serde_json::to_value(config)?],
        merged_from: shards.iter().map(|s| s.dir.display().to_string()).collect(),
    };
    folder::write(out, &record)?;
    eprintln!(
        "merged {} shard folders: {} trials into {}",
        shards.len(),
        rows.len(),
        jsonl.display()
    );
    tabulate(out, rows)
}
