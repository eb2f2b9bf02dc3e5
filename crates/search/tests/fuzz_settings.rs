//! Generated flag combinations (issue 15's target): the values `gpomcp run`
//! and `experiment` take for `--sims`, `--time-ms`, `--particles`,
//! `--n-odds`, `--grid-resolution`, `--min-cells-seen` and `--threads`,
//! as text parsed the way clap parses them (`FromStr`), applied over a
//! built-in scene's overrides, then checked by the library's rules
//! ([`search::params::check_limits`], [`search::SearchParams::validate`]).
//! No combination may panic; an accepted one must be within the limits and
//! must build the problem and its guess grid's cell count.
//!
//! CI runs 5000 combinations; the full count is
//!
//! ```sh
//! cargo test --release -p search --test fuzz_settings -- --ignored --nocapture
//! ```
//!
//! (100,000).

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use search::episode::{EpisodeConfig, PlannerKind};
use search::params::{MAX_GRID_CELLS, check_limits, grid_cell_count};
use search::{ObjectSearch, RolloutPolicy};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Instant;
use world::Scene;
use world::limits;

/// Integer flag values at and around every limit, as a user could type them.
const INTS: &[&str] = &[
    "0",
    "1",
    "2",
    "3",
    "8",
    "9",
    "256",
    "257",
    "4294967297",
    "10000000",
    "10000001",
    "600000",
    "600001",
    "1000000",
    "1000001",
    "1000000000000",
    "18446744073709551615",
];
/// Float flag values (`--grid-resolution`).
const FLOATS: &[&str] = &[
    "0.005", "0.004", "0.02", "0.1", "1", "1.01", "0", "-0.02", "1e-9", "nan", "inf", "-inf",
    "1e30",
];
/// Text clap cannot parse as a number (or not as this one).
const JUNK: &[&str] = &["-1", "abc", "", "1.5", "18446744073709551616", "0x10"];

fn int_text() -> impl Strategy<Value = Option<String>> {
    prop_oneof![
        6 => Just(None),
        3 => prop::sample::select(INTS).prop_map(|s| Some(s.to_string())),
        1 => any::<u64>().prop_map(|v| Some(v.to_string())),
        5 => (1u64..3000).prop_map(|v| Some(v.to_string())),
        1 => prop::sample::select(JUNK).prop_map(|s| Some(s.to_string())),
    ]
}

fn float_text() -> impl Strategy<Value = Option<String>> {
    prop_oneof![
        6 => Just(None),
        3 => prop::sample::select(FLOATS).prop_map(|s| Some(s.to_string())),
        1 => any::<f32>().prop_map(|v| Some(format!("{v:?}"))),
        5 => (0.0f32..1.2).prop_map(|v| Some(format!("{v:?}"))),
        1 => prop::sample::select(JUNK).prop_map(|s| Some(s.to_string())),
    ]
}

/// One command line's solver flags, as text (`None`: flag left out).
#[derive(Clone, Debug)]
struct Flags {
    scene: usize,
    planner: usize,
    sims: Option<String>,
    time_ms: Option<String>,
    particles: Option<String>,
    n_odds: Option<String>,
    grid_resolution: Option<String>,
    min_cells_seen: Option<String>,
    threads: Option<String>,
}

fn flags(n_scenes: usize) -> impl Strategy<Value = Flags> {
    (
        0..n_scenes,
        0..PlannerKind::ALL.len(),
        (int_text(), int_text(), int_text()),
        (int_text(), float_text(), int_text(), int_text()),
    )
        .prop_map(
            |(scene, planner, (sims, time_ms, particles), (n, g, m, t))| Flags {
                scene,
                planner,
                sims,
                time_ms,
                particles,
                n_odds: n,
                grid_resolution: g,
                min_cells_seen: m,
                threads: t,
            },
        )
}

/// What a refusal was: clap's parse of the text, or the library's rules.
enum Outcome {
    Unparsable,
    Refused(String),
    Accepted(Box<EpisodeConfig>),
}

fn parse<T: std::str::FromStr>(v: &Option<String>) -> Result<Option<T>, ()> {
    v.as_deref().map(str::parse).transpose().map_err(drop)
}

/// The flags applied as `episode_config` applies them (scene overrides
/// first, then each flag given), then the library's checks.
fn apply(f: &Flags, scene: &Scene) -> Outcome {
    let parsed = (|| {
        Ok::<_, ()>((
            parse::<u64>(&f.sims)?,
            parse::<u64>(&f.time_ms)?,
            parse::<usize>(&f.particles)?,
            parse::<usize>(&f.n_odds)?,
            parse::<f32>(&f.grid_resolution)?,
            parse::<u32>(&f.min_cells_seen)?,
            parse::<usize>(&f.threads)?,
        ))
    })();
    let Ok((sims, time_ms, particles, n_odds, grid, min_cells, threads)) = parsed else {
        return Outcome::Unparsable;
    };
    let mut cfg = EpisodeConfig {
        planner: PlannerKind::ALL[f.planner],
        ..EpisodeConfig::default()
    }
    .with_scene_overrides(scene);
    if let Some(n) = sims {
        cfg.sims = n;
        cfg.time_ms = None;
    }
    if let Some(t) = time_ms {
        cfg.time_ms = Some(t);
    }
    if let Some(p) = particles {
        cfg.particles = p;
    }
    if let Some(k) = n_odds {
        cfg.params.n_odds = k;
    }
    if let Some(r) = grid {
        cfg.grid_resolution = r;
    }
    if let Some(k) = min_cells {
        cfg.params.min_cells_seen = k;
    }
    if let Some(t) = threads {
        cfg.threads = t;
    }
    if let Err(e) = check_limits(&cfg, scene) {
        return Outcome::Refused(e.to_string());
    }
    match cfg.params.validate() {
        Err(e) => Outcome::Refused(e.to_string()),
        Ok(()) => Outcome::Accepted(Box::new(cfg)),
    }
}

/// An accepted configuration is within every limit and builds the problem.
fn check_accepted(cfg: &EpisodeConfig, scene: &Scene) -> Result<(), TestCaseError> {
    match cfg.time_ms {
        Some(t) => prop_assert!((1..=limits::MAX_TIME_MS).contains(&t)),
        None => prop_assert!((1..=limits::MAX_SIMS).contains(&cfg.sims)),
    }
    prop_assert!((1..=limits::MAX_PARTICLES as usize).contains(&cfg.particles));
    prop_assert!((1..=limits::MAX_THREADS as usize).contains(&cfg.threads));
    prop_assert!((0.005..=1.0).contains(&cfg.grid_resolution));
    prop_assert!(grid_cell_count(&scene.surfaces, cfg.grid_resolution) <= MAX_GRID_CELLS);
    let problem = ObjectSearch::new(scene, cfg.params, RolloutPolicy::default(), true);
    prop_assert!(problem.is_ok(), "{:?}", problem.err());
    Ok(())
}

#[derive(Default)]
struct Tally {
    unparsable: u64,
    refused: u64,
    accepted: u64,
}

fn fuzz(default: u32) {
    let cases = default;
    let scenes: Vec<Scene> = Scene::builtin_names()
        .into_iter()
        .map(|n| Scene::builtin(n).expect("built-in"))
        .collect();
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    });
    let tally = std::cell::RefCell::new(Tally::default());
    let t0 = Instant::now();
    let result = runner.run(&flags(scenes.len()), |f| {
        let scene = &scenes[f.scene];
        let out = catch_unwind(AssertUnwindSafe(|| apply(&f, scene)))
            .map_err(|_| TestCaseError::fail(format!("panicked on {f:?}")))?;
        let mut t = tally.borrow_mut();
        match out {
            Outcome::Unparsable => t.unparsable += 1,
            Outcome::Refused(msg) => {
                t.refused += 1;
                prop_assert!(msg.contains(" must "), "unclear refusal `{msg}` for {f:?}");
            }
            Outcome::Accepted(cfg) => {
                t.accepted += 1;
                check_accepted(&cfg, scene)?;
            }
        }
        Ok(())
    });
    let t = tally.borrow();
    println!(
        "{cases} generated flag combinations in {:.1} s: {} accepted, {} refused by the limits, {} not parsed (clap would refuse)",
        t0.elapsed().as_secs_f64(),
        t.accepted,
        t.refused,
        t.unparsable
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}

#[test]
fn generated_flag_combinations_never_panic() {
    fuzz(5000);
}

/// The full count of issue 15 (run by hand, see the module doc).
#[test]
#[ignore]
fn generated_flag_combinations_never_panic_full() {
    fuzz(100_000);
}
