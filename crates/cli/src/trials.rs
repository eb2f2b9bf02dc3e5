//! `trials.jsonl`: one finished trial per line, the record every table and
//! merge is computed from.
//!
//! Reading never refuses a folder because of a few bad lines (a line cut by an
//! interruption, a flipped byte): they are skipped and reported, and the
//! trials they held are simply run again on resume. Several rows for one
//! deterministic trial are reduced to one by an explicit, reported rule.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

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
    /// Hash of everything but the seed that fixes the trial (the episode
    /// config, the perception, the base seed, the scene's content and the
    /// program's version).
    pub config_hash: String,
    /// Hash of the scene's content (what it holds, not its file's bytes);
    /// empty in rows written before it was recorded.
    #[serde(default)]
    pub scene_hash: String,
    /// The version of the gpomcp that ran the trial; empty in rows written
    /// before it was recorded.
    #[serde(default)]
    pub program_version: String,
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

impl TrialRow {
    /// What makes two rows the same deterministic trial: same scene, planner,
    /// trial index and configuration (hence the same seed and outcome).
    pub fn key(&self) -> (String, String, usize, String) {
        (
            self.scene.clone(),
            self.planner.clone(),
            self.trial,
            self.config_hash.clone(),
        )
    }

    /// "trial 3 of hidden_1 / pomcp", for messages.
    pub fn label(&self) -> String {
        format!("trial {} of {} / {}", self.trial, self.scene, self.planner)
    }

    /// Whether two rows report the same outcome (timings aside).
    fn same_outcome(&self, o: &TrialRow) -> bool {
        self.discounted_return.to_bits() == o.discounted_return.to_bits()
            && self.steps == o.steps
            && self.success == o.success
            && self.declared == o.declared
            && self.step_sims == o.step_sims
            && self.error == o.error
    }
}

/// A row with where it was read (`FILE:LINE`), for messages.
#[derive(Clone, Debug)]
pub struct Sourced {
    pub at: String,
    pub row: TrialRow,
}

/// Reads `trials.jsonl` (a missing file holds no rows). Lines that are not a
/// row (cut short, invalid UTF-8, not JSON) are skipped, each reported in the
/// returned warnings with its line number; only an unreadable file is an error.
pub fn read_rows(path: &Path) -> anyhow::Result<(Vec<Sourced>, Vec<String>)> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), Vec::new())),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let mut rows = Vec::new();
    let mut warnings = Vec::new();
    for (i, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let at = format!("{}:{}", path.display(), i + 1);
        if line.trim_ascii().is_empty() {
            continue;
        }
        match parse_line(line) {
            Ok(row) => rows.push(Sourced { at, row }),
            Err(why) => warnings.push(format!("{at}: skipped an unreadable line ({why})")),
        }
    }
    Ok((rows, warnings))
}

/// One line as a row, or why it is not one.
fn parse_line(line: &[u8]) -> Result<TrialRow, String> {
    match std::str::from_utf8(line) {
        Ok(text) => serde_json::from_str(text).map_err(|e| e.to_string()),
        Err(e) => Err(format!("invalid UTF-8 at byte {}", e.valid_up_to() + 1)),
    }
}

/// Which of several finished rows for one deterministic trial counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Prefer {
    /// The first one (the default: a later duplicate is an accident, e.g. a
    /// file appended twice, and must not silently replace a result).
    First,
    /// The last one (`--prefer-last`: the newest run is the one wanted).
    Last,
}

impl Prefer {
    /// The choice of a `--prefer-last` flag.
    pub fn from_flag(prefer_last: bool) -> Self {
        if prefer_last {
            Prefer::Last
        } else {
            Prefer::First
        }
    }
}

/// One row per deterministic trial ([`TrialRow::key`]), in first-seen order.
/// A finished row always beats an error row (an error is retried and the
/// retry supersedes it, silently: that is what resume is for). Among
/// finished rows `prefer` decides, and every extra one is reported.
pub fn one_per_trial(rows: Vec<Sourced>, prefer: Prefer) -> (Vec<TrialRow>, Vec<String>) {
    let mut index: HashMap<(String, String, usize, String), usize> = HashMap::new();
    let mut kept: Vec<Sourced> = Vec::new();
    let mut warnings = Vec::new();
    for r in rows {
        let Some(&i) = index.get(&r.row.key()) else {
            index.insert(r.row.key(), kept.len());
            kept.push(r);
            continue;
        };
        let old = &kept[i];
        let replace = match (old.row.error.is_some(), r.row.error.is_some()) {
            (true, _) => true,
            (false, true) => false,
            (false, false) => {
                warnings.push(duplicate_warning(old, &r, prefer));
                prefer == Prefer::Last
            }
        };
        if replace {
            kept[i] = r;
        }
    }
    (kept.into_iter().map(|s| s.row).collect(), warnings)
}

/// The warning for a second finished row of one trial.
fn duplicate_warning(first: &Sourced, second: &Sourced, prefer: Prefer) -> String {
    let agree = if first.row.same_outcome(&second.row) {
        "the same outcome"
    } else {
        "a DIFFERENT outcome"
    };
    let choice = match prefer {
        Prefer::First => format!(
            "kept the first ({}; --prefer-last keeps the last)",
            first.at
        ),
        Prefer::Last => format!("kept the last ({}, --prefer-last)", second.at),
    };
    format!(
        "{}: a second row for {} (same configuration, {agree} as {}); {choice}",
        second.at,
        second.row.label(),
        first.at
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(trial: usize, ret: f64, error: Option<&str>) -> TrialRow {
        serde_json::from_value(serde_json::json!({
            "scene": "hidden_1", "planner": "pomcp", "trial": trial, "seed": 1,
            "config_hash": "h", "discounted_return": ret, "steps": 3, "success": true,
            "error": error,
        }))
        .unwrap()
    }

    fn src(at: &str, r: TrialRow) -> Sourced {
        Sourced {
            at: at.into(),
            row: r,
        }
    }

    #[test]
    fn bad_bytes_and_bad_json_are_skipped_and_named() {
        let d = std::env::temp_dir().join(format!("gpomcp-trials-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("trials.jsonl");
        let good = serde_json::to_string(&row(0, 5.0, None)).unwrap();
        let mut bytes = good.clone().into_bytes();
        bytes.extend_from_slice(b"\n{\"scene\": \"hid\xffden\"}\n{not json\n\n");
        bytes.extend_from_slice(good.replace("\"trial\":0", "\"trial\":1").as_bytes());
        std::fs::write(&p, bytes).unwrap();
        let (rows, warnings) = read_rows(&p).unwrap();
        assert_eq!(rows.iter().map(|r| r.row.trial).collect::<Vec<_>>(), [0, 1]);
        assert!(rows[1].at.ends_with("trials.jsonl:5"), "{}", rows[1].at);
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(warnings[0].contains(":2: ") && warnings[0].contains("invalid UTF-8"));
        assert!(warnings[1].contains(":3: "), "{}", warnings[1]);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn duplicates_keep_the_first_unless_told_and_retries_replace_errors() {
        let rows = || {
            vec![
                src("f:1", row(0, 1.0, None)),
                src("f:2", row(1, 0.0, Some("lost"))),
                src("f:3", row(0, 2.0, None)),
                src("f:4", row(1, 7.0, None)),
                src("f:5", row(1, 0.0, Some("lost again"))),
            ]
        };
        let (kept, warnings) = one_per_trial(rows(), Prefer::First);
        let rets: Vec<f64> = kept.iter().map(|r| r.discounted_return).collect();
        assert_eq!(
            rets,
            [1.0, 7.0],
            "the first result; the retry beats the error"
        );
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].starts_with("f:3: a second row for trial 0 of hidden_1 / pomcp"));
        assert!(warnings[0].contains("DIFFERENT") && warnings[0].contains("kept the first (f:1"));
        let (kept, _) = one_per_trial(rows(), Prefer::Last);
        assert_eq!(kept[0].discounted_return, 2.0);
        assert_eq!(
            kept[1].discounted_return, 7.0,
            "an error never replaces a result"
        );
    }
}
