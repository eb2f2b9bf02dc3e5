//! Helpers shared by the integration tests of the `gpomcp` binary.
#![allow(dead_code)] // each test crate uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gpomcp"))
}

/// A fresh, empty folder for one test.
pub fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the gpomcp binary runs")
}

pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Runs and asserts success, showing stderr otherwise; returns (stdout, stderr).
pub fn ok(args: &[&str]) -> (String, String) {
    let out = run(args);
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert!(
        out.status.success(),
        "gpomcp {args:?} failed\nstdout:\n{so}\nstderr:\n{se}"
    );
    (so, se)
}

/// Runs and asserts failure (not a panic: exit code 1); returns stderr.
pub fn fails(args: &[&str]) -> String {
    let out = run(args);
    let se = text(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(1),
        "gpomcp {args:?} should fail cleanly\nstderr:\n{se}"
    );
    assert!(!se.contains("panicked"), "{se}");
    se
}

pub fn json_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).expect("each line is JSON"))
        .collect()
}

pub fn json_file(path: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

/// The fields of a trial row that its seed and configuration determine
/// (timings left out): equal for the same trial run anywhere.
pub const OUTCOME_FIELDS: [&str; 11] = [
    "scene",
    "scenario",
    "planner",
    "trial",
    "seed",
    "config_hash",
    "discounted_return",
    "steps",
    "success",
    "declared",
    "step_sims",
];

/// Rows keyed by (scene, planner, trial), with only the outcome fields.
pub fn outcomes(
    rows: &[serde_json::Value],
) -> std::collections::BTreeMap<(String, String, u64), Vec<serde_json::Value>> {
    rows.iter()
        .map(|r| {
            (
                (
                    r["scene"].as_str().unwrap().to_string(),
                    r["planner"].as_str().unwrap().to_string(),
                    r["trial"].as_u64().unwrap(),
                ),
                OUTCOME_FIELDS.iter().map(|f| r[*f].clone()).collect(),
            )
        })
        .collect()
}

/// The first table of table.md (returns, steps, success: no timings).
pub fn outcome_table(md: &str) -> Vec<String> {
    md.lines()
        .skip_while(|l| !l.starts_with("| scene |"))
        .take_while(|l| l.starts_with('|'))
        .map(String::from)
        .collect()
}

/// Where a program is, as the shell finds it (its PATH, then `extra`
/// folders): the tests read no environment variable themselves.
pub fn which(name: &str, extra: &[&str]) -> Option<PathBuf> {
    let script = if extra.is_empty() {
        "command -v \"$1\"".to_string()
    } else {
        format!("PATH=\"$PATH:{}\"; command -v \"$1\"", extra.join(":"))
    };
    let out = Command::new("/bin/sh")
        .args(["-c", &script, "sh", name])
        .output()
        .ok()?;
    let p = PathBuf::from(text(&out.stdout).trim());
    (out.status.success() && p.is_file()).then_some(p)
}

/// Whether the tests were built under CI (`CI` set when cargo compiled
/// them; cargo rebuilds when it changes): then a test that cannot run fails
/// instead of skipping.
pub fn under_ci() -> bool {
    option_env!("CI").is_some()
}
