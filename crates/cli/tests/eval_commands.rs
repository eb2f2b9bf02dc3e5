//! The `gpomcp eval` subcommands that replaced the environment-driven
//! harness, on hidden_1 with small budgets: each writes its report folder
//! (command line, printed table, numbers), the numbers are the expected ones,
//! and bad input is a clean error naming the flag.

mod common;
use common::*;

/// The report folder's three files; returns (table.md, the JSON).
fn report(dir: &std::path::Path, name: &str, argv_has: &str) -> (String, serde_json::Value) {
    let cmd = std::fs::read_to_string(dir.join("command.txt")).unwrap();
    assert!(cmd.contains(argv_has), "{cmd}");
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    (table, json_file(&dir.join(format!("{name}.json"))))
}

#[test]
fn the_tour_of_hidden_1_scores_its_frames() {
    let dir = tmp("eval-tour");
    let d = dir.to_str().unwrap();
    let (out, err) = ok(&[
        "eval", "tour", "--scenes", "hidden_1", "--seeds", "1", "--out", d,
    ]);
    assert!(err.contains(&format!("report folder: {d}")), "{err}");
    let (table, j) = report(&dir, "tour", "eval tour --scenes hidden_1");
    assert_eq!(
        table.trim_end(),
        out.trim_end(),
        "table.md is what it printed"
    );
    assert!(table.contains("| hidden_1 | 49 |"), "{table}");
    let all = &j["all"];
    let f = |k: &str| all[k].as_f64().unwrap_or_else(|| panic!("{k} in {all}"));
    // every waypoint: the move and 4 heads, and the lift round (3 frames), plus the start
    assert_eq!(f("frames"), 49.0);
    assert!(all["pose_error_before"]["cm_median"].as_f64().unwrap() > 2.0);
    assert!(
        all["pose_error_after"]["cm_median"].as_f64().unwrap() < 0.5,
        "{all}"
    );
    assert!(f("iou_median") > 0.8, "{all}");
    assert!(f("roc_area") > 0.99, "{all}");
    assert!(f("target_reports") >= 5.0, "{all}");
    assert_eq!(j["scenes"][0]["scene"], "hidden_1");
    assert!(j["stage_ms"]["total"]["median"].is_number());
}

#[test]
fn a_view_prints_its_reports_beside_the_truth_with_the_overrides() {
    let dir = tmp("eval-view");
    let cfg = dir.join("p.toml");
    std::fs::write(&cfg, "[pipeline]\nmin_cluster = 30\nsettle_frames = 4\n").unwrap();
    let out_dir = dir.join("out");
    let (out, _) = ok(&[
        "eval",
        "view",
        "--scene",
        "hidden_1",
        "--view",
        "2,4,0",
        "--config",
        cfg.to_str().unwrap(),
        "--settle-frames",
        "2",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(out.contains("  0 icp "), "{out}");
    assert!(out.contains("target-box points: frame "), "{out}");
    let (_, j) = report(&out_dir, "view", "--view 2,4,0");
    assert_eq!(j["view"]["waypoint"], 2);
    let o = &j["pipeline_overrides"];
    assert_eq!(o["min_cluster"], 30, "from the file: {o}");
    assert_eq!(o["settle_frames"], 2, "the flag wins over the file: {o}");
    let reports = j["reports"].as_array().unwrap();
    assert!(!reports.is_empty(), "{j}");
    // each report line names the true object it overlaps most
    for r in reports {
        if let Some(name) = r["truth"].as_str() {
            assert!(out.contains(&format!("-> {name}")), "{name} in {out}");
        }
    }
    assert!(j["pose_error_after"]["cm"].as_f64().unwrap() < 1.0, "{j}");
    // a misspelt key of the file, and a value out of range, are named
    std::fs::write(&cfg, "[pipeline]\ndepth_smothing = 0\n").unwrap();
    let e = fails(&["eval", "view", "--config", cfg.to_str().unwrap()]);
    assert!(e.contains("depth_smothing"), "{e}");
    let e = fails(&["eval", "view", "--score-ema", "2"]);
    assert!(e.contains("--score-ema"), "{e}");
}

/// `field` of each report of one view (`eval view --scene SCENE --view VIEW`
/// plus `extra`) whose truth is `truth`.
fn view_reports(scene: &str, view: &str, extra: &[&str], truth: &str, field: &str) -> Vec<f64> {
    // one folder per scene and view: tests run side by side
    let dir = tmp(&format!("eval-view-{scene}-{}", view.replace(',', "-")));
    let d = dir.to_str().unwrap().to_string();
    let mut argv = vec![
        "eval", "view", "--scene", scene, "--view", view, "--out", &d,
    ];
    argv.extend_from_slice(extra);
    ok(&argv);
    let (_, j) = report(&dir, "view", &format!("--view {view}"));
    j["reports"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["truth"] == truth)
        .map(|r| r[field].as_f64().unwrap())
        .collect()
}

/// large_room's cup behind the picture frame shows 25 fused points from
/// waypoint 5: too few for a cluster, enough for a target-coloured peek.
#[test]
fn a_target_peeking_past_the_object_in_front_is_reported_unless_peeks_are_off() {
    let cup_scores = |extra: &[&str]| view_reports("large_room", "5,4,0", extra, "cup_t", "score");
    let on = cup_scores(&[]);
    assert_eq!(on.len(), 1, "{on:?}");
    assert!(on[0] > 0.9, "{on:?}");
    assert!(cup_scores(&["--peek-min-cluster", "30"]).is_empty());
}

/// two_deep's jar (18 cm high) and flour bag (28 cm) stand 1.5 cm apart:
/// one cluster, too wide to grasp, unless split at the step of its top.
#[test]
fn two_objects_fused_into_one_cluster_are_split_where_the_top_steps_unless_off() {
    let jar_ious = |extra: &[&str]| view_reports("two_deep", "1,4,2", extra, "jar", "iou");
    let on = jar_ious(&[]);
    assert_eq!(on.len(), 1, "{on:?}");
    assert!(on[0] > 0.3, "{on:?}");
    assert!(jar_ious(&["--top-step", "0"]).is_empty());
}

#[test]
fn bad_views_scenes_and_resolutions_are_named() {
    for v in ["2,4", "2,4,x", "99,0,0"] {
        let e = fails(&["eval", "view", "--scene", "hidden_1", "--view", v]);
        assert!(e.contains("--view") && e.contains(v), "{e}");
    }
    let e = fails(&["eval", "view", "--scene", "no_such_scene"]);
    assert!(e.contains("no_such_scene"), "{e}");
    let e = fails(&["eval", "tour", "--scenes", "hidden_1,nope"]);
    assert!(e.contains("nope"), "{e}");
    let e = fails(&["eval", "timing", "--resolution", "320"]);
    assert!(e.contains("--resolution"), "{e}");
    let e = fails(&["eval", "episodes", "--seeds", "0"]);
    assert!(e.contains("--seeds"), "{e}");
    let e = fails(&["eval", "scores", "--sims", "0"]);
    assert!(e.contains("--sims"), "{e}");
    let e = fails(&["eval", "episode", "--oracle", "--detail"]);
    assert!(e.contains("--detail"), "{e}");
}

#[test]
fn episodes_write_the_table_and_each_episode() {
    let dir = tmp("eval-episodes");
    let d = dir.to_str().unwrap();
    ok(&[
        "eval",
        "episodes",
        "--scenes",
        "hidden_1",
        "--seeds",
        "1",
        "--sims",
        "50",
        "--why",
        "--actions",
        "--out",
        d,
    ]);
    let (table, j) = report(&dir, "episodes", "--sims 50");
    assert!(table.contains("| hidden_1 | oracle | "), "{table}");
    assert!(table.contains("| hidden_1 | pointcloud | "), "{table}");
    assert!(
        table.contains("  actions hidden_1 pointcloud: base "),
        "{table}"
    );
    let rows = j["table"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let eps = j["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 2);
    for e in eps {
        assert_eq!(e["seed"], 1);
        assert!(e["steps"].as_u64().unwrap() >= 2, "{e}");
        // a failed episode says why
        if e["success"] == false {
            assert!(e["why"].is_string(), "{e}");
        }
    }
}

#[test]
fn one_episode_prints_every_step() {
    let dir = tmp("eval-episode");
    let d = dir.to_str().unwrap();
    let (out, _) = ok(&[
        "eval", "episode", "--scene", "hidden_1", "--sims", "50", "--oracle", "--out", d,
    ]);
    let (_, j) = report(&dir, "episode", "--oracle");
    let steps = j["steps"].as_u64().unwrap() as usize;
    assert_eq!(j["step_lines"].as_array().unwrap().len(), steps);
    assert_eq!(out.lines().count(), steps + 1, "{out}");
    assert!(out.lines().last().unwrap().starts_with("success "), "{out}");
}

/// `--as-run` replays a `gpomcp run` episode step for step (its seeds
/// derive as run's), where the eval derivation plays another episode.
#[test]
fn as_run_replays_the_run_of_that_seed() {
    let dir = tmp("eval-as-run");
    let run_dir = dir.join("run");
    ok(&[
        "run",
        "--scenario",
        "hidden_1",
        "--seed",
        "3",
        "--sims",
        "60",
        "--perception",
        "oracle",
        "--no-pictures",
        "--quiet",
        "--report",
        run_dir.to_str().unwrap(),
    ]);
    let log = json_file(&run_dir.join("episode.json"));
    let actions = |steps: &serde_json::Value| -> Vec<String> {
        steps
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["action"].as_str().unwrap().to_string())
            .collect()
    };
    let run_actions = actions(&log["log"]["steps"]);
    let replay = |extra: &[&str], name: &str| {
        let out = dir.join(name);
        let mut args = vec![
            "eval", "episode", "--scene", "hidden_1", "--seed", "3", "--sims", "60", "--oracle",
            "--out",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        ok(&args);
        let j = json_file(&out.join("episode.json"));
        actions(&j["step_lines"])
    };
    assert_eq!(replay(&["--as-run"], "as-run"), run_actions);
    assert_ne!(
        replay(&[], "eval"),
        run_actions,
        "the eval seeds play another episode"
    );
}

#[test]
fn without_out_the_report_folder_is_dated() {
    let dir = tmp("eval-dated");
    let out = bin()
        .current_dir(&dir)
        .args(["eval", "textures", "--scenes", "hidden_1"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("cup_t*:1.00"),
        "{}",
        text(&out.stdout)
    );
    let made: Vec<_> = std::fs::read_dir(dir.join("reports/eval"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(made.len(), 1, "{made:?}");
    let name = &made[0];
    // textures-YYYYMMDD-HHMMSS
    let stamp = name.strip_prefix("textures-").unwrap();
    assert_eq!(stamp.len(), 15, "{name}");
    assert!(stamp[..8].chars().all(|c| c.is_ascii_digit()) && &stamp[8..9] == "-");
    let folder = dir.join("reports/eval").join(name);
    for f in ["command.txt", "table.md", "textures.json"] {
        assert!(folder.join(f).is_file(), "{f} in {}", folder.display());
    }
    assert!(text(&out.stderr).contains(&format!("reports/eval/{name}")));
}
