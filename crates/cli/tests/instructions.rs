//! The planner's cost per simulation as instructions counted under valgrind
//! (cachegrind without cache simulation): deterministic to about 100
//! instructions in 100 million, so a regression of the hot path shows here
//! whatever the load on the machine (issue 17 item 4). Two plans of 1000 and
//! 3000 simulations from the initial belief; their difference over 2000 is the
//! cost of one simulation, start-up and belief sampling cancelled out.
//!
//! The baselines were measured at the commit that adds this file (rustc
//! 1.95, release profile). A change that moves a count by more than
//! [`TOLERANCE`] must update the baseline in the same commit, saying why; a
//! newer compiler may move them too.

mod common;

/// Instructions per simulation, uniform rollouts, from the initial belief.
/// Tag was 18,553 until its step became table lookups (the opponent's flight
/// and the robot's move; 15,395, and half the time: the branches it dropped
/// were mispredicted ones). RockSample 35,991 and Tag 15,395 until the
/// particle sets moved into one arena and the sibling links out of the nodes
/// (fewer mallocs, one more link write per particle). Tag 15,034 until it
/// gave the tree a dense observation index (`Pomdp::obs_index`: no hash
/// lookup per tree step). RockSample 35,047 and Tag 14,775 until RockSample's
/// check counters shared a byte per rock (saturating byte arithmetic per
/// check) and UCB's exploration term became two table lookups (no division
/// or square root per action).
const BASELINES: [(&str, f64); 2] = [("rocksample-11-11", 35_317.0), ("tag", 14_616.0)];
/// Allowed relative change either way.
const TOLERANCE: f64 = 0.05;

/// Instructions of one `gpomcp bench --throughput` plan of `sims` simulations.
fn instructions(valgrind: &std::path::Path, problem: &str, sims: u32) -> f64 {
    let out = std::process::Command::new(valgrind)
        .args([
            "--tool=cachegrind",
            "--cache-sim=no",
            "--cachegrind-out-file=/dev/null",
            env!("CARGO_BIN_EXE_gpomcp"),
            "bench",
            "--problem",
            problem,
            "--throughput",
            "--sims",
            &sims.to_string(),
            "--episodes",
            "1",
            "--threads",
            "1",
        ])
        .output()
        .expect("valgrind runs");
    let err = common::text(&out.stderr);
    assert!(out.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("I   refs:") || l.contains("I refs:"))
        .unwrap_or_else(|| panic!("no instruction count in {err}"));
    line.rsplit(' ')
        .next()
        .unwrap()
        .replace(',', "")
        .parse()
        .unwrap_or_else(|e| panic!("{line}: {e}"))
}

#[test]
fn instructions_per_simulation_stay_near_their_baseline() {
    if cfg!(debug_assertions) {
        eprintln!(
            "skipped: instruction baselines are for the release profile (cargo test --release)"
        );
        return;
    }
    let Some(valgrind) = common::which("valgrind", &[]) else {
        assert!(
            !common::under_ci(),
            "valgrind is missing (.ci/run installs it)"
        );
        eprintln!("skipped: valgrind not found");
        return;
    };
    for (problem, baseline) in BASELINES {
        let per_sim = (instructions(&valgrind, problem, 3000)
            - instructions(&valgrind, problem, 1000))
            / 2000.0;
        let change = per_sim / baseline - 1.0;
        eprintln!(
            "{problem}: {per_sim:.0} instructions per simulation ({:+.2} % against {baseline})",
            100.0 * change
        );
        assert!(
            change.abs() <= TOLERANCE,
            "{problem}: {per_sim:.0} instructions per simulation, {:+.1} % against the baseline {baseline} (tolerance {:.0} %)",
            100.0 * change,
            100.0 * TOLERANCE
        );
    }
}
