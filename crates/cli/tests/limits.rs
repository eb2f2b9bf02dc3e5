//! Issue 15, findings 6-10 through the `gpomcp` binary: sizes and settings
//! that input controls are refused with a message that names the limit,
//! before anything runs (each of these ran, aborted or hung before).

use std::path::{Path, PathBuf};
use std::process::Output;

fn gpomcp(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gpomcp"))
        .args(args)
        .output()
        .expect("the gpomcp binary runs")
}

/// Runs `args`, checks it failed, returns stderr.
fn refused(args: &[&str]) -> String {
    let out = gpomcp(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{args:?} was accepted: {err}");
    err
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("limits-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn report(dir: &Path) -> String {
    dir.join("rep").display().to_string()
}

#[test]
fn run_refuses_huge_budgets_and_particles() {
    let dir = tmp("run");
    let rep = report(&dir);
    let e = refused(&["run", "--sims", "1000000000000", "--report", &rep]);
    assert!(e.contains("sims must be in 1..=10000000"), "{e}");
    let e = refused(&["run", "--time-ms", "1000000000000", "--report", &rep]);
    assert!(e.contains("time_ms must be in 1..=600000"), "{e}");
    let e = refused(&["run", "--particles", "100000000", "--report", &rep]);
    assert!(e.contains("particles must be in 1..=1000000"), "{e}");
    let e = refused(&["run", "--memory-mib", "8", "--report", &rep]);
    assert!(e.contains("memory_mib must be in 16..=1048576"), "{e}");
    let e = refused(&["run", "--replay-share", "1.5", "--report", &rep]);
    assert!(e.contains("--replay-share must be a share"), "{e}");
    assert!(!dir.join("rep").exists(), "nothing ran");
}

#[test]
fn run_refuses_an_endless_scene_file() {
    if Path::new("/dev/zero").exists() {
        let e = refused(&["run", "--scenario", "/dev/zero", "--sims", "10"]);
        assert!(e.contains("at most 1 MiB"), "{e}");
    }
}

#[test]
fn scene_settings_are_refused_like_the_flags() {
    let dir = tmp("scene");
    let text = world::scene::BUILTIN[0].1;
    let path = dir.join("steps.toml");
    std::fs::write(&path, format!("{text}\n[reward]\nmax_steps = 4294967297\n")).expect("write");
    let e = refused(&[
        "run",
        "--scenario",
        path.to_str().expect("utf-8"),
        "--report",
        &report(&dir),
    ]);
    let line = text.lines().count() + 3;
    assert!(
        e.contains(&format!(
            "steps.toml:{line}: reward.max_steps: max_steps must be in 1..=10000"
        )),
        "{e}"
    );
    let path = dir.join("sims.toml");
    std::fs::write(&path, format!("{text}\n[solver]\nsims = 0\n")).expect("write");
    let e = refused(&[
        "run",
        "--scenario",
        path.to_str().expect("utf-8"),
        "--report",
        &report(&dir),
    ]);
    assert!(
        e.contains("solver.sims: sims must be in 1..=10000000"),
        "{e}"
    );
}

#[test]
fn render_refuses_a_scale_it_cannot_draw() {
    let dir = tmp("render");
    let png = dir.join("top.png").display().to_string();
    for scale in ["0", "-1", "nan", "1e9"] {
        let e = refused(&["render", &format!("--scale={scale}"), "-o", &png]);
        assert!(
            e.contains("--scale must be in [10, 1000] pixels per metre"),
            "{scale}: {e}"
        );
    }
    assert!(!Path::new(&png).exists());
    let e = refused(&[
        "render", "--view", "depth", "--width", "4096", "--height", "4096", "-o", &png,
    ]);
    assert!(e.contains("at most 4194304 pixels"), "{e}");
}

#[test]
fn bench_refuses_zero_sims_naming_the_flag() {
    let e = refused(&[
        "bench",
        "--problem",
        "tiger",
        "--sims",
        "0",
        "--episodes",
        "1",
    ]);
    assert!(e.contains("--sims: sims must be in 1..=10000000"), "{e}");
    assert!(!e.contains("no legal action"), "{e}");
}

#[test]
fn run_refuses_a_rollout_cutoff_outside_0_1() {
    for c in ["1", "-0.1", "NaN"] {
        let e = refused(&[
            "run",
            "--scenario",
            "hidden_1",
            "--sims",
            "10",
            &format!("--rollout-cutoff={c}"),
            "--no-pictures",
        ]);
        assert!(e.contains("--rollout-cutoff must be in [0, 1)"), "{c}: {e}");
    }
}

#[test]
fn run_refuses_a_cover_prior_without_its_rollout_or_with_a_bad_value() {
    let base = [
        "run",
        "--scenario",
        "hidden_1",
        "--sims",
        "10",
        "--no-pictures",
    ];
    let e = refused(&[&base[..], &["--cover-prior", "10,50000"]].concat());
    assert!(e.contains("--cover-prior needs --rollout cover"), "{e}");
    for bad in ["10", "x,1", "10,inf", "-1,5"] {
        let flag = format!("--cover-prior={bad}");
        let e = refused(&[&base[..], &["--rollout", "cover", flag.as_str()]].concat());
        assert!(e.contains("--cover-prior takes VISITS,VALUE"), "{bad}: {e}");
    }
}
