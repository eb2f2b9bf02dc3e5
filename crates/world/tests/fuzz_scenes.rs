//! Generated scene files: no input may panic, abort or hang the loader
//! (issue 15's target). Each case is a built-in scene with one to four
//! mutations: a number replaced by an extreme (huge, negative, NaN, inf,
//! beyond u32/u64), a line removed, duplicated or swapped, the file cut, raw
//! bytes (invalid UTF-8 included) inserted or overwritten, or a
//! `[solver]`/`[reward]`/`[robot.camera]` setting appended. Every case must
//! load or be refused with a clean error; a loaded scene must respect the
//! limits.
//!
//! CI runs a small count (`generated_scene_files_never_panic`, 5000 cases,
//! about a second). The full count is a documented command:
//!
//! ```sh
//! cargo test --release -p world --test fuzz_scenes -- --ignored --nocapture
//! ```
//!
//! (100,000 cases).

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, TestRunner};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};
use world::analysis::target_coverage;
use world::limits;
use world::scene::BUILTIN;
use world::{Scene, SceneError};

/// Floats that break naive validators.
const FLOATS: &[&str] = &[
    "nan",
    "+nan",
    "-nan",
    "inf",
    "-inf",
    "0.0",
    "-0.0",
    "-1.0",
    "1e-9",
    "1e-45",
    "1e30",
    "-1e30",
    "1e308",
    "4294967297.0",
    "0.5",
    "3.14",
    "7.0",
    "100.0",
    "1e6",
];
/// Integers that break naive validators (beyond u32, i64 and u64 included).
const INTS: &[&str] = &[
    "0",
    "-1",
    "1",
    "2",
    "8",
    "9",
    "255",
    "256",
    "4294967297",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551616",
    "1000000000",
    "1000000000000",
];
/// Values of the wrong type.
const WRONG: &[&str] = &[
    "\"text\"",
    "true",
    "[]",
    "[1.0, 2.0]",
    "{}",
    "1979-05-27",
    "\"\"",
];

/// Settings a scene may append, each with its table.
const SETTINGS: &[(&str, &str, bool)] = &[
    ("solver", "sims", false),
    ("solver", "time_ms", false),
    ("solver", "particles", false),
    ("solver", "grid_resolution", true),
    ("solver", "exploration", true),
    ("solver", "c_b", true),
    ("reward", "max_steps", false),
    ("reward", "n_odds", false),
    ("reward", "gamma", true),
    ("reward", "r_max", true),
    ("reward", "c_t", true),
    ("reward", "c_d", true),
    ("robot.camera", "width", false),
    ("robot.camera", "height", false),
    ("robot.camera", "far", true),
    ("room", "height", true),
];

/// A replacement value in both forms: the float one goes where a float
/// was (so that it reaches validation instead of a type error), the integer
/// one where an integer was.
#[derive(Clone, Debug)]
struct Value {
    float: String,
    int: String,
}

#[derive(Clone, Debug)]
enum Mutation {
    Number(Index, Value),
    RemoveLine(Index),
    DuplicateLine(Index),
    SwapLines(Index, Index),
    Truncate(Index),
    InsertBytes(Index, Vec<u8>),
    OverwriteBytes(Index, Vec<u8>),
    AppendSetting(Index, Value),
}

fn float() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => prop::sample::select(FLOATS).prop_map(str::to_string),
        1 => any::<f64>().prop_map(|v| format!("{v:?}")),
        2 => (-50.0f64..50.0).prop_map(|v| format!("{v:?}")),
        1 => prop::sample::select(WRONG).prop_map(str::to_string),
    ]
}

fn int() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => prop::sample::select(INTS).prop_map(str::to_string),
        1 => any::<i64>().prop_map(|v| v.to_string()),
        2 => (0u32..5000).prop_map(|v| v.to_string()),
        1 => prop::sample::select(WRONG).prop_map(str::to_string),
    ]
}

fn value() -> impl Strategy<Value = Value> {
    (float(), int()).prop_map(|(float, int)| Value { float, int })
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        6 => (any::<Index>(), value()).prop_map(|(i, v)| Mutation::Number(i, v)),
        1 => any::<Index>().prop_map(Mutation::RemoveLine),
        1 => any::<Index>().prop_map(Mutation::DuplicateLine),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        1 => (any::<Index>(), junk()).prop_map(|(i, b)| Mutation::InsertBytes(i, b)),
        1 => (any::<Index>(), junk()).prop_map(|(i, b)| Mutation::OverwriteBytes(i, b)),
        4 => (any::<Index>(), value()).prop_map(|(i, v)| Mutation::AppendSetting(i, v)),
    ]
}

/// A generated file: a built-in scene and the mutations applied to it.
fn scene_case() -> impl Strategy<Value = (usize, Vec<Mutation>)> {
    (0..BUILTIN.len(), prop::collection::vec(mutation(), 1..4))
}

/// Byte ranges of the numbers in `text`.
fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let starts = text[i].is_ascii_digit()
            && (i == 0 || !(text[i - 1].is_ascii_alphanumeric() || text[i - 1] == b'_'));
        if starts {
            let mut j = i;
            while j < text.len()
                && (text[j].is_ascii_digit() || matches!(text[j], b'.' | b'e' | b'-'))
            {
                j += 1;
            }
            let s = if i > 0 && text[i - 1] == b'-' {
                i - 1
            } else {
                i
            };
            out.push((s, j));
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// Sets `key = v` in `[table]`: replaces the key's line when the table has
/// it, else adds it under the header, else appends the table (a second
/// header or key would only make a duplicate-key parse error).
fn set_key(text: &mut Vec<u8>, table: &str, key: &str, v: &str) {
    let mut ls = lines(text);
    let header = format!("[{table}]");
    let line = format!("{key} = {v}").into_bytes();
    let Some(h) = ls.iter().position(|l| l.trim_ascii() == header.as_bytes()) else {
        text.extend_from_slice(format!("\n{header}\n{key} = {v}\n").as_bytes());
        return;
    };
    let end = (h + 1..ls.len())
        .find(|&k| ls[k].trim_ascii_start().starts_with(b"["))
        .unwrap_or(ls.len());
    let is_key = |l: &[u8]| {
        let l = l.trim_ascii_start();
        l.starts_with(key.as_bytes()) && l[key.len()..].trim_ascii_start().starts_with(b"=")
    };
    match (h + 1..end).find(|&k| is_key(&ls[k])) {
        Some(k) => ls[k] = line,
        None => ls.insert(h + 1, line),
    }
    *text = ls.join(&b'\n');
}

/// Bytes to insert: mostly TOML-ish ASCII, sometimes anything (invalid UTF-8).
fn junk() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        3 => "[ -~\n]{1,16}".prop_map(String::into_bytes),
        1 => prop::collection::vec(any::<u8>(), 1..16),
    ]
}

fn lines(text: &[u8]) -> Vec<Vec<u8>> {
    text.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect()
}

fn apply(text: &mut Vec<u8>, m: &Mutation) {
    match m {
        Mutation::Number(i, v) => {
            let nums = numbers(text);
            if !nums.is_empty() {
                let (a, b) = nums[i.index(nums.len())];
                let is_float = text[a..b].iter().any(|&c| matches!(c, b'.' | b'e'));
                let v = if is_float { &v.float } else { &v.int };
                text.splice(a..b, v.bytes());
            }
        }
        Mutation::RemoveLine(i) => {
            let mut ls = lines(text);
            let k = i.index(ls.len());
            ls.remove(k);
            *text = ls.join(&b'\n');
        }
        Mutation::DuplicateLine(i) => {
            let mut ls = lines(text);
            let k = i.index(ls.len());
            let l = ls[k].clone();
            ls.insert(k, l);
            *text = ls.join(&b'\n');
        }
        Mutation::SwapLines(a, b) => {
            let mut ls = lines(text);
            let n = ls.len();
            ls.swap(a.index(n), b.index(n));
            *text = ls.join(&b'\n');
        }
        Mutation::Truncate(i) => {
            let n = i.index(text.len() + 1);
            text.truncate(n);
        }
        Mutation::InsertBytes(i, b) => {
            let at = i.index(text.len() + 1);
            text.splice(at..at, b.iter().copied());
        }
        Mutation::OverwriteBytes(i, b) => {
            let at = i.index(text.len() + 1);
            let end = (at + b.len()).min(text.len());
            text.splice(at..end, b.iter().copied());
        }
        Mutation::AppendSetting(i, v) => {
            let (table, key, is_float) = SETTINGS[i.index(SETTINGS.len())];
            let v = if is_float { &v.float } else { &v.int };
            set_key(text, table, key, v);
        }
    }
}

/// What a loaded scene must satisfy: every bound of [`limits`] and the
/// fairness rule (all 8 target cells seen from somewhere).
fn check_loaded(s: &Scene) -> Result<(), String> {
    let r = &s.room;
    let ok = (r.max.x - r.min.x) <= limits::MAX_ROOM_SIDE
        && (r.max.y - r.min.y) <= limits::MAX_ROOM_SIDE
        && s.solver
            .sims
            .is_none_or(|n| (1..=limits::MAX_SIMS as usize).contains(&n))
        && s.solver
            .time_ms
            .is_none_or(|t| (1..=limits::MAX_TIME_MS).contains(&t))
        && s.solver
            .particles
            .is_none_or(|n| (1..=limits::MAX_PARTICLES as usize).contains(&n))
        && s.reward
            .max_steps
            .is_none_or(|n| (1..=limits::MAX_STEPS as usize).contains(&n))
        && s.reward.n_odds.is_none_or(|n| (1..=8).contains(&n))
        && s.solver
            .grid_resolution
            .is_none_or(|g| (0.005..=1.0).contains(&g))
        && u64::from(s.robot.camera.width) * u64::from(s.robot.camera.height)
            <= limits::MAX_CAMERA_PIXELS
        && s.objects
            .iter()
            .all(|o| o.obox.half.min() * 2.0 >= limits::MIN_OBJECT_SIDE * 0.999)
        && s.robot
            .waypoints
            .iter()
            .all(|w| w.yaw.abs() <= limits::MAX_ABS_YAW)
        && target_coverage(s).with_removal == 0xFF;
    if ok {
        Ok(())
    } else {
        Err(format!("a loaded scene breaks a limit: {s:?}"))
    }
}

/// Tallies of one run, printed at the end.
#[derive(Default, Debug)]
struct Tally {
    loaded: u64,
    parse: u64,
    invalid: u64,
    other: u64,
    slowest: Duration,
}

/// One case: load, catch any panic, check what loaded.
fn run_case(base: usize, muts: &[Mutation], tally: &mut Tally) -> Result<(), TestCaseError> {
    let mut text = BUILTIN[base].1.as_bytes().to_vec();
    for m in muts {
        apply(&mut text, m);
    }
    let t0 = Instant::now();
    let r = catch_unwind(AssertUnwindSafe(|| Scene::from_bytes(&text, "fuzz.toml")));
    let dt = t0.elapsed();
    tally.slowest = tally.slowest.max(dt);
    let text_lossy = String::from_utf8_lossy(&text);
    let r = r.map_err(|_| TestCaseError::fail(format!("panicked on:\n{text_lossy}")))?;
    // A hang guard, far above the slowest case seen (a few ms).
    prop_assert!(
        dt < Duration::from_secs(10),
        "took {dt:?} on:\n{text_lossy}"
    );
    match r {
        Ok(s) => {
            tally.loaded += 1;
            check_loaded(&s).map_err(TestCaseError::fail)?;
        }
        Err(e @ SceneError::Parse { .. }) => {
            tally.parse += 1;
            prop_assert!(e.to_string().starts_with("fuzz.toml:"), "{e}");
        }
        Err(e @ SceneError::Invalid { .. }) => {
            tally.invalid += 1;
            prop_assert!(e.to_string().starts_with("fuzz.toml:"), "{e}");
        }
        Err(_) => tally.other += 1,
    }
    Ok(())
}

/// Runs `default` cases and prints the tallies.
fn fuzz(default: u32) {
    let cases = default;
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    });
    let tally = std::cell::RefCell::new(Tally::default());
    let t0 = Instant::now();
    let result = runner.run(&scene_case(), |(base, muts)| {
        run_case(base, &muts, &mut tally.borrow_mut())
    });
    let t = tally.borrow();
    println!(
        "{cases} generated scene files in {:.1} s: {} loaded, {} parse errors, {} refused by validation, {} other errors; slowest case {:?}",
        t0.elapsed().as_secs_f64(),
        t.loaded,
        t.parse,
        t.invalid,
        t.other,
        t.slowest
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}

#[test]
fn generated_scene_files_never_panic() {
    fuzz(5000);
}

/// The full count of issue 15 (run by hand, see the module doc).
#[test]
#[ignore]
fn generated_scene_files_never_panic_full() {
    fuzz(100_000);
}

#[test]
fn builtin_load_time_with_the_fairness_check() {
    for (name, text) in BUILTIN {
        let t0 = Instant::now();
        let s = Scene::from_toml_str(text, name).expect("built-in loads");
        let load = t0.elapsed();
        let t0 = Instant::now();
        let c = target_coverage(&s);
        println!(
            "{name}: load {load:?} (target_coverage alone {:?}, {} configurations)",
            t0.elapsed(),
            s.robot.config_count()
        );
        assert_eq!(c.with_removal, 0xFF);
    }
}
