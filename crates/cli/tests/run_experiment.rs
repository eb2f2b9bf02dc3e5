//! Integration tests of the `gpomcp` binary: `run` and `experiment`.

mod common;

use std::path::Path;

use common::{fails, json_lines, ok, run, text, tmp};

#[test]
fn run_writes_a_complete_report() {
    let dir = tmp("run-report");
    let rep = dir.join("rep");
    let out = run(&[
        "run",
        "--sims",
        "200",
        "--scenario",
        "hidden_1",
        "--report",
        rep.to_str().unwrap(),
    ]);
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert!(out.status.success(), "stdout:\n{so}\nstderr:\n{se}");

    let ep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("episode.json")).unwrap()).unwrap();
    assert_eq!(ep["status"], "finished");
    assert_eq!(ep["scene"], "hidden_1");
    assert_eq!(ep["config"]["sims"], 200);
    assert_eq!(ep["config"]["planner"], "gpomcp_m");
    assert_eq!(ep["config"]["seed"], 0);
    assert!(ep["config"]["time_ms"].is_null());
    let log = &ep["log"];
    let steps = log["steps"].as_array().unwrap();
    assert!(!steps.is_empty());
    assert_eq!(log["n_steps"].as_u64().unwrap() as usize, steps.len());
    assert!(steps.len() <= 50);
    for (i, s) in steps.iter().enumerate() {
        assert_eq!(s["step"].as_u64().unwrap() as usize, i + 1);
        // A sims budget is a fixed count, fresh simulations plus the
        // histories the last growth replayed (fair budgets).
        let (fresh, replayed) = (s["sims"].as_u64().unwrap(), s["replayed"].as_u64().unwrap());
        assert_eq!(
            fresh + replayed.min(199),
            200,
            "step {}: {fresh} + {replayed}",
            i + 1
        );
        assert!(s["action"].as_str().unwrap().len() > 3);
    }
    // The discounted return is the rewards' discounted sum.
    let gamma = ep["config"]["params"]["gamma"].as_f64().unwrap();
    let ret: f64 = steps
        .iter()
        .enumerate()
        .map(|(k, s)| gamma.powi(k as i32) * s["reward"].as_f64().unwrap())
        .sum();
    assert!((ret - log["discounted_return"].as_f64().unwrap()).abs() < 1e-6 * ret.abs().max(1.0));
    assert!(log["error"].is_null());

    // One picture per step, real PNGs, all referenced from index.html.
    let pictures = ep["pictures"].as_array().unwrap();
    assert_eq!(pictures.len(), steps.len());
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    for p in pictures {
        let name = p.as_str().expect("every step has a picture");
        let img = image::open(rep.join(name)).expect("a readable PNG");
        assert!(img.width() > 100 && img.height() > 100);
        assert!(
            html.contains(&format!("src=\"{name}\"")),
            "index.html shows {name}"
        );
    }
    assert!(rep.join("step_001.png").exists());
    assert_eq!(html.matches("<section").count(), steps.len());

    // Stdout: one line per step and the summary.
    assert_eq!(
        so.lines().filter(|l| l.starts_with("step ")).count(),
        steps.len()
    );
    let success = log["success"].as_bool().unwrap();
    assert!(
        so.contains(if success { "SUCCESS" } else { "FAILURE" }),
        "{so}"
    );
    assert!(so.contains(&format!("{} steps", steps.len())));
}

#[test]
fn run_no_pictures_quiet() {
    let dir = tmp("run-quiet");
    let out = run(&[
        "run",
        "--sims",
        "50",
        "--particles",
        "200",
        "--planner",
        "pomcp_f",
        "--seed",
        "3",
        "--no-pictures",
        "--quiet",
        "--report",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let so = text(&out.stdout);
    assert_eq!(
        so.lines().filter(|l| l.starts_with("step ")).count(),
        0,
        "{so}"
    );
    let ep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("episode.json")).unwrap()).unwrap();
    assert_eq!(ep["config"]["planner"], "pomcp_f");
    assert_eq!(ep["config"]["particles"], 200);
    assert_eq!(ep["config"]["seed"], 3);
    assert!(
        ep["pictures"]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p.is_null())
    );
    let pngs = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(pngs, 0);
    assert!(dir.join("index.html").exists());
}

#[test]
fn bad_scenario_path_names_the_file() {
    let dir = tmp("bad-scene");
    let missing = dir.join("no_such_scene.toml");
    let out = run(&[
        "run",
        "--sims",
        "10",
        "--scenario",
        missing.to_str().unwrap(),
        "--report",
        dir.join("rep").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let se = text(&out.stderr);
    assert!(se.contains("no_such_scene.toml"), "{se}");

    let broken = dir.join("broken.toml");
    std::fs::write(&broken, "name = \"x\"\nroom = 3\n").unwrap();
    let out = run(&[
        "run",
        "--sims",
        "10",
        "--scenario",
        broken.to_str().unwrap(),
        "--report",
        dir.join("rep").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let se = text(&out.stderr);
    assert!(se.contains("broken.toml"), "{se}");

    let out = run(&["run", "--sims", "10", "--scenario", "hidden_99"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("hidden_99"));
}

#[test]
fn sims_and_time_ms_are_exclusive() {
    for sub in ["run", "experiment"] {
        let out = run(&[sub, "--sims", "100", "--time-ms", "50"]);
        assert!(!out.status.success(), "{sub} accepted both");
        assert_eq!(out.status.code(), Some(2), "a usage error");
        let se = text(&out.stderr);
        assert!(se.contains("--sims") && se.contains("--time-ms"), "{se}");
    }
    let out = run(&["run", "--planner", "mcts"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("unknown planner 'mcts'"));
}

#[test]
fn pointcloud_perception_runs_an_episode_from_rendered_frames() {
    let dir = tmp("pointcloud");
    let out = run(&[
        "run",
        "--sims",
        "20",
        "--particles",
        "100",
        "--perception",
        "pointcloud",
        "--no-pictures",
        "--report",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let ep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("episode.json")).unwrap()).unwrap();
    assert_eq!(ep["log"]["perception"], "pointcloud", "{ep}");
    assert!(ep.get("pipeline").is_none(), "no overrides, none recorded");
    assert!(ep["log"]["steps"].as_array().is_some_and(|s| !s.is_empty()));
    assert!(
        ep["log"]["objects_detected"].as_u64().unwrap() >= 1,
        "the pipeline finds objects in rendered frames"
    );
}

/// One end-to-end scenario, so one function: each step (rerun, interrupted run,
/// tables from the jsonl, retried error, refused configuration) works on the results
/// folder the steps before it left.
#[test]
fn experiment_writes_resumes_and_tabulates() {
    let dir = tmp("experiment");
    let out_dir = dir.join("exp");
    let args = [
        "experiment",
        "--planners",
        "gpomcp_m,pomcp",
        "--scenes",
        "hidden_1",
        "--trials",
        "2",
        "--sims",
        "100",
        "--particles",
        "300",
        "--jobs",
        "2",
        "--out",
        out_dir.to_str().unwrap(),
    ];
    let out = run(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let jsonl = out_dir.join("trials.jsonl");
    let rows = json_lines(&jsonl);
    assert_eq!(rows.len(), 4);
    let mut keys: Vec<(String, u64)> = rows
        .iter()
        .map(|r| {
            (
                r["planner"].as_str().unwrap().to_string(),
                r["trial"].as_u64().unwrap(),
            )
        })
        .collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            ("gpomcp_m".into(), 0),
            ("gpomcp_m".into(), 1),
            ("pomcp".into(), 0),
            ("pomcp".into(), 1)
        ]
    );
    for r in &rows {
        assert_eq!(r["scene"], "hidden_1");
        assert!(r["error"].is_null(), "{r}");
        assert_eq!(r["sims"], 100);
        assert_eq!(r["particles"], 300);
        let steps = r["steps"].as_u64().unwrap();
        assert!((1..=50).contains(&steps));
        assert_eq!(r["step_sims"].as_array().unwrap().len() as u64, steps);
        // Fresh simulations: the budget less what growths replayed.
        let per_step = r["sims_per_step"].as_f64().unwrap();
        assert!(per_step <= 100.0 && per_step > 50.0, "{per_step}");
        if r["planner"] == "pomcp" {
            assert_eq!(per_step, 100.0, "a planner without reuse replays nothing");
        }
        assert!(r["planning_ms_per_step"].as_f64().unwrap() > 0.0);
    }
    // Same trial index, same seed for both planners; different trials differ.
    let seed = |p: &str, t: u64| {
        rows.iter()
            .find(|r| r["planner"] == p && r["trial"] == t)
            .unwrap()["seed"]
            .as_u64()
            .unwrap()
    };
    assert_eq!(seed("gpomcp_m", 0), seed("pomcp", 0));
    assert_ne!(seed("gpomcp_m", 0), seed("gpomcp_m", 1));

    let md = std::fs::read_to_string(out_dir.join("table.md")).unwrap();
    assert!(md.contains("| scene | gpomcp_m | pomcp |"), "{md}");
    assert!(
        md.lines()
            .any(|l| l.starts_with("| hidden_1 |") && l.contains('%')),
        "{md}"
    );
    let so = text(&out.stdout);
    assert!(
        so.contains("| scene | gpomcp_m | pomcp |"),
        "the table goes to stdout"
    );
    let csv = std::fs::read_to_string(out_dir.join("table.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 2);
    assert!(lines[0].starts_with("scene,gpomcp_m_n,"));
    assert_eq!(lines[0].split(',').count(), lines[1].split(',').count());
    assert!(lines[1].starts_with("hidden_1,2,0,"));

    // The table's success rate matches the rows.
    let succ = rows
        .iter()
        .filter(|r| r["planner"] == "pomcp" && r["success"] == true)
        .count();
    let pomcp_success_col = lines[0]
        .split(',')
        .position(|h| h == "pomcp_success_pct")
        .unwrap();
    let v: f64 = lines[1]
        .split(',')
        .nth(pomcp_success_col)
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(v, 50.0 * succ as f64);

    // Rerun: everything is there, nothing is added.
    let out = run(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("4 already in"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(json_lines(&jsonl).len(), 4);

    // An interrupted run: drop the last line, cut the one before mid-way; the
    // rerun redoes exactly those two and gets the same results (determinism).
    let text_before = std::fs::read_to_string(&jsonl).unwrap();
    let mut kept: Vec<&str> = text_before.lines().collect();
    let last = serde_json::from_str::<serde_json::Value>(kept.pop().unwrap()).unwrap();
    let cut = serde_json::from_str::<serde_json::Value>(kept.last().unwrap()).unwrap();
    let cut_line = kept.pop().unwrap();
    let mut truncated = kept.join("\n");
    truncated.push('\n');
    truncated.push_str(&cut_line[..cut_line.len() / 2]);
    std::fs::write(&jsonl, truncated).unwrap();
    let out = run(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("2 to run"),
        "{}",
        text(&out.stderr)
    );
    let rows = json_lines_lenient(&jsonl);
    assert_eq!(rows.len(), 4);
    for old in [last, cut] {
        let new = rows
            .iter()
            .find(|r| r["planner"] == old["planner"] && r["trial"] == old["trial"])
            .unwrap();
        for f in [
            "seed",
            "config_hash",
            "discounted_return",
            "steps",
            "success",
            "declared",
            "step_sims",
        ] {
            assert_eq!(new[f], old[f], "field {f} of a rerun trial");
        }
    }

    // Tables from the jsonl alone.
    std::fs::remove_file(out_dir.join("table.md")).unwrap();
    let out = run(&[
        "experiment",
        "--out",
        out_dir.to_str().unwrap(),
        "--tables-only",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let md2 = std::fs::read_to_string(out_dir.join("table.md")).unwrap();
    assert!(md2.contains("| scene | gpomcp_m | pomcp |"));
    assert!(md2.contains("| hidden_1 | 2 / 0 | 2 / 0 |"), "{md2}");

    // A trial that ended on an error is retried; the new line supersedes it.
    let lines: Vec<String> = std::fs::read_to_string(&jsonl)
        .unwrap()
        .lines()
        .filter(|l| serde_json::from_str::<serde_json::Value>(l).is_ok())
        .map(String::from)
        .collect();
    let mut failed: serde_json::Value = serde_json::from_str(&lines[0]).unwrap();
    let original = failed.clone();
    failed["error"] = "robot: robot connection lost: test".into();
    failed["discounted_return"] = 0.0.into();
    std::fs::write(&jsonl, format!("{}\n{}\n", lines[1..].join("\n"), failed)).unwrap();
    let out = run(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("3 already in"),
        "{}",
        text(&out.stderr)
    );
    let rows = json_lines(&jsonl);
    assert_eq!(rows.len(), 5, "the error line stays, the retry is appended");
    assert_eq!(rows[4]["discounted_return"], original["discounted_return"]);
    assert!(rows[4]["error"].is_null());
    let md3 = std::fs::read_to_string(out_dir.join("table.md")).unwrap();
    assert!(md3.contains("| hidden_1 | 2 / 0 | 2 / 0 |"), "{md3}");

    // A different configuration in the same folder is refused, not mixed in.
    let mut other = args.to_vec();
    other[8] = "120";
    let out = run(&other);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("another configuration"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(json_lines_lenient(&jsonl).len(), 5);
}

/// Lines that parse (a cut line left by an interruption is skipped, as the binary does).
fn json_lines_lenient(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

#[test]
fn a_trial_reproduces_as_a_run() {
    let dir = tmp("reproduce");
    let exp = dir.join("exp");
    let out = run(&[
        "experiment",
        "--planners",
        "gpomcp_b",
        "--scenes",
        "hidden_2",
        "--trials",
        "1",
        "--sims",
        "60",
        "--particles",
        "200",
        "--seed",
        "7",
        "--out",
        exp.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let row = &json_lines(&exp.join("trials.jsonl"))[0];
    let seed = row["seed"].as_u64().unwrap().to_string();
    // `run` defaults to the point cloud, `experiment` to the oracle: the
    // trial's row says which one to reproduce it with.
    let perception = row["perception"].as_str().unwrap().to_string();
    assert_eq!(perception, "oracle");
    let rep = dir.join("rep");
    let out = run(&[
        "run",
        "--perception",
        &perception,
        "--planner",
        "gpomcp_b",
        "--scenario",
        "hidden_2",
        "--sims",
        "60",
        "--particles",
        "200",
        "--seed",
        &seed,
        "--no-pictures",
        "-q",
        "--report",
        rep.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let ep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("episode.json")).unwrap()).unwrap();
    assert_eq!(ep["log"]["discounted_return"], row["discounted_return"]);
    assert_eq!(ep["log"]["n_steps"], row["steps"]);
    assert_eq!(ep["log"]["success"], row["success"]);
}

#[test]
fn unknown_scene_fails_before_any_trial() {
    let dir = tmp("shorthand");
    let out = run(&[
        "experiment",
        "--scenes",
        "hidden,nowhere_5",
        "--trials",
        "1",
        "--sims",
        "10",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("nowhere_5"));
    assert!(!dir.join("trials.jsonl").exists());
}

/// `--pipeline-config` reaches the point-cloud pipeline of `run` and of
/// `experiment` (a cluster floor no object reaches, peeks off: nothing is
/// detected), is recorded and hashed by `experiment`, and refuses unknown
/// keys and a perception without a pipeline.
#[test]
fn a_pipeline_config_reaches_the_point_cloud_of_run_and_experiment() {
    let dir = tmp("pipeline-config");
    let blind = dir.join("blind.toml");
    std::fs::write(
        &blind,
        "[pipeline]\nmin_cluster = 59000\npeek_min_cluster = 59000\n",
    )
    .unwrap();
    let b = blind.to_str().unwrap();
    let report = dir.join("run");
    let small = ["--sims", "20", "--particles", "100"];
    let mut argv = vec!["run", "--pipeline-config", b, "--no-pictures", "--quiet"];
    argv.extend_from_slice(&small);
    argv.extend_from_slice(&["--report", report.to_str().unwrap()]);
    ok(&argv);
    let ep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("episode.json")).unwrap())
            .unwrap();
    assert_eq!(ep["log"]["objects_detected"], 0, "{}", ep["log"]);
    assert_eq!(
        ep["pipeline"]["min_cluster"], 59000,
        "recorded: {}",
        ep["pipeline"]
    );

    let out = dir.join("exp");
    let o = out.to_str().unwrap();
    let mut base = vec![
        "experiment",
        "--scenes",
        "hidden_1",
        "--planners",
        "gpomcp_m",
    ];
    base.extend_from_slice(&["--trials", "1", "--perception", "pointcloud", "--out", o]);
    base.extend_from_slice(&small);
    let mut with_file = base.clone();
    with_file.extend_from_slice(&["--pipeline-config", b]);
    ok(&with_file);
    let rows = json_lines_lenient(&out.join("trials.jsonl"));
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["objects_detected"], 0, "{}", rows[0]);
    let file = std::fs::read_to_string(out.join("experiment.json")).unwrap();
    assert!(
        file.contains("\"min_cluster\": 59000") || file.contains("\"min_cluster\":59000"),
        "{file}"
    );
    // the same folder with the default pipeline is another configuration: refused, not mixed
    let e = fails(&base);
    assert!(e.contains("--pipeline-config"), "{e}");
    assert_eq!(json_lines_lenient(&out.join("trials.jsonl")).len(), 1);

    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[pipeline]\nmin_clusterr = 10\n").unwrap();
    let e = fails(&[
        "run",
        "--pipeline-config",
        bad.to_str().unwrap(),
        "--sims",
        "20",
    ]);
    assert!(e.contains("min_clusterr") && e.contains("bad.toml"), "{e}");
    let e = fails(&[
        "experiment",
        "--scenes",
        "hidden_1",
        "--perception",
        "oracle",
        "--pipeline-config",
        b,
        "--out",
        dir.join("oracle").to_str().unwrap(),
    ]);
    assert!(
        e.contains("--pipeline-config") && e.contains("pointcloud"),
        "{e}"
    );
}
