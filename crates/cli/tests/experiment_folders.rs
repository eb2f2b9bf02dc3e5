//! Experiment folders under sharding and hostile input: shards merge into
//! the unsharded run; edited scenes, bad bytes, duplicate rows, other
//! settings and failed writes neither mix nor lose results (issue 15).

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// A tiny sweep: 2 scenes x 2 planners x 3 trials = 12 trials of 40 sims.
const SWEEP: [&str; 12] = [
    "experiment",
    "--planners",
    "gpomcp_m,pomcp",
    "--scenes",
    "hidden_1,hidden_2",
    "--trials",
    "3",
    "--sims",
    "40",
    "--particles",
    "150",
    "--jobs=2",
];

fn sweep(extra: &[&str]) -> Vec<String> {
    SWEEP.iter().chain(extra).map(|s| s.to_string()).collect()
}

fn ok_s(args: &[String]) -> (String, String) {
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

fn fails_s(args: &[String]) -> String {
    fails(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

fn p(path: &Path) -> String {
    path.to_str().unwrap().to_string()
}

/// Runs shards `indices` of `n` of the sweep into `out`; returns their folders.
fn run_shards(out: &Path, n: usize, indices: &[usize], extra: &[&str]) -> Vec<PathBuf> {
    indices
        .iter()
        .map(|i| {
            let shard = format!("{i}/{n}");
            let mut args = sweep(extra);
            args.extend(["--out".into(), p(out), "--shard".into(), shard]);
            ok_s(&args);
            out.join(format!("shard-{i}-of-{n}"))
        })
        .collect()
}

/// Position of a row in the full job list (scene, then planner, then trial).
fn position(r: &serde_json::Value) -> usize {
    let s = ["hidden_1", "hidden_2"]
        .iter()
        .position(|x| r["scene"] == *x)
        .unwrap();
    let pl = ["gpomcp_m", "pomcp"]
        .iter()
        .position(|x| r["planner"] == *x)
        .unwrap();
    (s * 2 + pl) * 3 + r["trial"].as_u64().unwrap() as usize
}

#[test]
fn shards_merge_into_the_unsharded_run_trial_by_trial() {
    let dir = tmp("shard-merge");
    let full = dir.join("full");
    let mut args = sweep(&[]);
    args.extend(["--out".into(), p(&full)]);
    ok_s(&args);
    let full_rows = json_lines(&full.join("trials.jsonl"));
    assert_eq!(full_rows.len(), 12);

    let out = dir.join("sharded");
    let shards = run_shards(&out, 3, &[0, 1, 2], &[]);
    for (i, s) in shards.iter().enumerate() {
        let rows = json_lines(&s.join("trials.jsonl"));
        let mut pos: Vec<usize> = rows.iter().map(position).collect();
        pos.sort();
        let want: Vec<usize> = (0..12).filter(|k| k % 3 == i).collect();
        assert_eq!(pos, want, "shard {i}/3 runs positions {i} mod 3");
        let rec = json_file(&s.join("experiment.json"));
        assert_eq!(rec["configurations"][0]["shard"]["index"], i);
        assert_eq!(rec["configurations"][0]["shard"]["count"], 3);
    }
    let shard_args: Vec<String> = shards.iter().map(|s| p(s)).collect();
    let mut merge = vec![
        "experiment".to_string(),
        "merge".into(),
        "--out".into(),
        p(&out),
    ];
    merge.extend(shard_args.iter().rev().cloned()); // any order
    let (so, _) = ok_s(&merge);
    let merged = json_lines(&out.join("trials.jsonl"));
    assert_eq!(merged.len(), 12);
    assert_eq!(
        merged.iter().map(position).collect::<Vec<_>>(),
        (0..12).collect::<Vec<_>>(),
        "merged rows in job order"
    );
    assert_eq!(outcomes(&merged), outcomes(&full_rows), "trial by trial");
    let full_md = std::fs::read_to_string(full.join("table.md")).unwrap();
    let merged_md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert_eq!(outcome_table(&merged_md), outcome_table(&full_md));
    assert_eq!(outcome_table(&so), outcome_table(&full_md), "printed too");
    // The merged folder records the unsharded configuration and its inputs:
    // resuming it with the sweep's flags finds every trial done.
    let rec = json_file(&out.join("experiment.json"));
    assert_eq!(
        rec["configurations"],
        json_file(&full.join("experiment.json"))["configurations"]
    );
    assert_eq!(rec["merged_from"].as_array().unwrap().len(), 3);
    let mut resume = sweep(&[]);
    resume.extend(["--out".into(), p(&out)]);
    let (_, se) = ok_s(&resume);
    assert!(
        se.contains("12 already in") && se.contains("0 to run"),
        "{se}"
    );
    // A merge can be redone over its own output.
    ok_s(&merge);
}

#[test]
fn merge_refuses_shards_that_do_not_belong_together() {
    let dir = tmp("merge-refuse");
    let out = dir.join("a");
    let a = run_shards(&out, 3, &[0, 1, 2], &[]);
    let b = run_shards(&dir.join("b"), 3, &[1], &["--seed", "5"]);
    let m = p(&dir.join("m"));
    let merge = |dirs: &[&PathBuf], extra: &[&str]| {
        let mut v: Vec<String> = vec![
            "experiment".into(),
            "merge".into(),
            "--out".into(),
            m.clone(),
        ];
        v.extend(extra.iter().map(|s| s.to_string()));
        v.extend(dirs.iter().map(|d| p(d)));
        v
    };
    // Another configuration: the folder and the key are named.
    let se = fails_s(&merge(&[&a[0], &b[0], &a[2]], &[]));
    assert!(
        se.contains(&p(&b[0])) && se.contains("`seed` is 5 there, 0 here"),
        "{se}"
    );
    // A missing shard, unless a partial table is asked for.
    let se = fails_s(&merge(&[&a[0], &a[2]], &[]));
    assert!(se.contains("shard 1/3 not given"), "{se}");
    ok_s(&merge(&[&a[0], &a[2]], &["--partial"]));
    assert_eq!(json_lines(&dir.join("m/trials.jsonl")).len(), 8);
    // The partial merge resumed in place runs the 4 missing trials; merging
    // the partial shards over it again would lose them, so it is refused.
    let mut resume = sweep(&[]);
    resume.extend(["--out".into(), m.clone()]);
    let (_, se) = ok_s(&resume);
    assert!(
        se.contains("8 already in") && se.contains("4 to run"),
        "{se}"
    );
    let se = fails_s(&merge(&[&a[0], &a[2]], &["--partial"]));
    assert!(se.contains("holds 4 trials that the shards do not"), "{se}");
    assert_eq!(json_lines(&dir.join("m/trials.jsonl")).len(), 12);
    std::fs::remove_dir_all(dir.join("m")).unwrap();
    // The same shard twice; an unsharded folder; another shard count.
    let se = fails_s(&merge(&[&a[0], &a[0], &a[1], &a[2]], &[]));
    assert!(se.contains("are both shard 0/3"), "{se}");
    let mut full = sweep(&[]);
    full.extend(["--out".into(), p(&dir.join("full"))]);
    ok_s(&full);
    let se = fails_s(&merge(&[&dir.join("full")], &[]));
    assert!(se.contains("not a shard folder"), "{se}");
    let c = run_shards(&dir.join("c"), 2, &[0], &[]);
    let se = fails_s(&merge(&[&a[0], &c[0]], &[]));
    assert!(se.contains("shard count differs"), "{se}");
    // A hand-edited record naming an impossible shard is refused, not a panic.
    let bad = dir.join("bad-shard");
    std::fs::create_dir_all(&bad).unwrap();
    let mut rec = json_file(&a[0].join("experiment.json"));
    rec["configurations"][0]["shard"]["count"] = 0.into();
    std::fs::write(bad.join("experiment.json"), rec.to_string()).unwrap();
    let se = fails_s(&merge(&[&bad], &[]));
    assert!(se.contains("names shard 0/0, which does not exist"), "{se}");
    // A trial missing from a shard (interrupted) is refused too.
    let jsonl = a[1].join("trials.jsonl");
    let lines = std::fs::read_to_string(&jsonl).unwrap();
    std::fs::write(&jsonl, lines.lines().skip(1).collect::<Vec<_>>().join("\n")).unwrap();
    let se = fails_s(&merge(&[&a[0], &a[1], &a[2]], &[]));
    assert!(
        se.contains("1 of 12 trials are missing") && se.contains("(shard 1/3)"),
        "{se}"
    );
    // A merge never overwrites a folder with trials of its own.
    let mut into_full = merge(&[&a[0], &a[1], &a[2]], &["--partial"]);
    into_full[3] = p(&dir.join("full"));
    let se = fails_s(&into_full);
    assert!(se.contains("already holds trials of its own"), "{se}");
    assert_eq!(json_lines(&dir.join("full/trials.jsonl")).len(), 12);
}

#[test]
fn a_bad_shard_spec_is_a_usage_error() {
    for bad in ["3/3", "x", "1/0"] {
        let out = run(&["experiment", "--shard", bad, "--out", "/nonexistent"]);
        assert_eq!(out.status.code(), Some(2), "{bad}");
        assert!(
            text(&out.stderr).contains("0 <= I < N"),
            "{}",
            text(&out.stderr)
        );
    }
}

/// One trial of hidden_1 with pomcp into `out`, with `scenes` as the scene list.
fn one_trial(scenes: &str, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = [
        "experiment",
        "--planners",
        "pomcp",
        "--scenes",
        scenes,
        "--trials",
        "2",
        "--sims",
        "30",
        "--particles",
        "100",
        "--jobs=1",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    v.push(p(out));
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

#[test]
fn an_edited_scene_is_refused_not_mixed_into_a_resume() {
    let dir = tmp("edited-scene");
    let scene = dir.join("scene.toml");
    let original = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/hidden_1.toml"
    ))
    .unwrap();
    std::fs::write(&scene, &original).unwrap();
    let out = dir.join("exp");
    let args = one_trial(scene.to_str().unwrap(), &out, &[]);
    ok_s(&args);
    let jsonl = out.join("trials.jsonl");
    let before = std::fs::read(&jsonl).unwrap();
    // A comment changes no content: the resume finds both trials done.
    std::fs::write(&scene, format!("# a comment\n{original}")).unwrap();
    let (_, se) = ok_s(&args);
    assert!(se.contains("2 already in"), "{se}");
    // Move the target 5 cm: the old trials must not count for the new scene.
    assert_eq!(original.matches("at = [0.0, 0.15]").count(), 1);
    std::fs::write(
        &scene,
        original.replace("at = [0.0, 0.15]", "at = [0.05, 0.15]"),
    )
    .unwrap();
    let se = fails_s(&args);
    assert!(se.contains("under another configuration"), "{se}");
    assert!(se.contains("the scene's content changed"), "{se}");
    assert_eq!(std::fs::read(&jsonl).unwrap(), before, "nothing appended");
    // A row of a gpomcp that recorded no version (an older hash) is refused too.
    std::fs::write(&scene, &original).unwrap();
    let rows: Vec<String> = json_lines(&jsonl)
        .into_iter()
        .map(|mut r| {
            r["config_hash"] = "0123456789abcdef".into();
            r.as_object_mut().unwrap().remove("program_version");
            r.to_string()
        })
        .collect();
    std::fs::write(&jsonl, rows.join("\n") + "\n").unwrap();
    let se = fails_s(&args);
    assert!(
        se.contains("older than") && se.contains("recorded no version"),
        "{se}"
    );
}

#[test]
fn an_invalid_utf8_byte_is_skipped_and_reported_not_a_lock() {
    let dir = tmp("bad-utf8");
    let out = dir.join("exp");
    let args = one_trial("hidden_1", &out, &[]);
    ok_s(&args);
    let jsonl = out.join("trials.jsonl");
    let mut bytes = std::fs::read(&jsonl).unwrap();
    let rows = json_lines(&jsonl);
    // Flip one byte of the second line's scene name to 0xff.
    let second = bytes.iter().position(|&b| b == b'\n').unwrap() + 1;
    let at = second
        + bytes[second..]
            .windows(8)
            .position(|w| w == b"hidden_1")
            .unwrap();
    bytes[at] = 0xff;
    std::fs::write(&jsonl, &bytes).unwrap();
    let tables = [
        "experiment".to_string(),
        "--tables-only".into(),
        "--out".into(),
        p(&out),
    ];
    let (_, se) = ok_s(&tables);
    assert!(
        se.contains("trials.jsonl:2: skipped an unreadable line (invalid UTF-8"),
        "{se}"
    );
    let (_, se) = ok_s(&args);
    assert!(
        se.contains("invalid UTF-8") && se.contains("1 already in") && se.contains("1 to run"),
        "{se}"
    );
    // The rerun trial is the lost one, with the same outcome (determinism).
    let after: Vec<serde_json::Value> = std::fs::read(&jsonl)
        .unwrap()
        .split(|&b| b == b'\n')
        .filter_map(|l| serde_json::from_slice(l).ok())
        .collect();
    assert_eq!(after.len(), 2);
    assert_eq!(outcomes(&after), outcomes(&rows));
}

#[test]
fn a_second_row_for_a_trial_warns_and_keeps_the_first_unless_told() {
    let dir = tmp("duplicate");
    let out = dir.join("exp");
    ok_s(&one_trial("hidden_1", &out, &[]));
    let jsonl = out.join("trials.jsonl");
    let rows = json_lines(&jsonl);
    let first = rows.iter().find(|r| r["trial"] == 0).unwrap().clone();
    let mut second = first.clone();
    second["discounted_return"] = 1.0e6.into();
    let mut text = std::fs::read_to_string(&jsonl).unwrap();
    text.push_str(&format!("{second}\n"));
    std::fs::write(&jsonl, text).unwrap();
    let mean = |csv: &str| -> f64 {
        let lines: Vec<&str> = csv.lines().collect();
        let col = lines[0]
            .split(',')
            .position(|h| h == "pomcp_return_mean")
            .unwrap();
        lines[1].split(',').nth(col).unwrap().parse().unwrap()
    };
    let other = rows.iter().find(|r| r["trial"] == 1).unwrap()["discounted_return"]
        .as_f64()
        .unwrap();
    let base = [
        "experiment",
        "--tables-only",
        "--out",
        out.to_str().unwrap(),
    ];
    let (_, se) = ok(&base);
    assert!(
        se.contains("trials.jsonl:3: a second row for trial 0 of hidden_1 / pomcp"),
        "{se}"
    );
    assert!(
        se.contains("DIFFERENT outcome") && se.contains("kept the first"),
        "{se}"
    );
    let csv = std::fs::read_to_string(out.join("table.csv")).unwrap();
    let want = (first["discounted_return"].as_f64().unwrap() + other) / 2.0;
    assert!((mean(&csv) - want).abs() < 1e-3, "{csv}");
    let (_, se) = ok(&[&base[..], &["--prefer-last"]].concat());
    assert!(se.contains("kept the last"), "{se}");
    let csv = std::fs::read_to_string(out.join("table.csv")).unwrap();
    assert!((mean(&csv) - (1.0e6 + other) / 2.0).abs() < 1e-3, "{csv}");
}

#[test]
fn a_resume_with_other_settings_records_every_configuration() {
    let dir = tmp("configs");
    let out = dir.join("exp");
    ok_s(&one_trial("hidden_1", &out, &[]));
    let mut other = one_trial("hidden_2", &out, &[]);
    let sims = other.iter().position(|a| a == "--sims").unwrap();
    other[sims + 1] = "45".into();
    ok_s(&other);
    let rec = json_file(&out.join("experiment.json"));
    let configs = rec["configurations"].as_array().unwrap();
    assert_eq!(configs.len(), 2, "{rec}");
    assert_eq!(configs[0]["scenes"][0], "hidden_1");
    assert_eq!(configs[0]["sims"], 30);
    assert_eq!(configs[1]["scenes"][0], "hidden_2");
    assert_eq!(configs[1]["sims"], 45);
    assert_eq!(configs[1]["program_version"], env!("CARGO_PKG_VERSION"));
    assert!(configs[1]["scene_hashes"]["hidden_2"].is_string());
    // Resuming either again adds nothing.
    ok_s(&other);
    assert_eq!(
        json_file(&out.join("experiment.json"))["configurations"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    assert_eq!(json_lines(&out.join("trials.jsonl")).len(), 4);
}

/// Files whose name marks them as temporary, left in `dir`.
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect()
}

#[test]
fn run_says_what_was_not_written_and_keeps_the_rest() {
    let dir = tmp("run-unwritten");
    let rep = dir.join("rep");
    // Path collisions stand in for a full disk (tests run as root, where
    // read-only permissions would not stop a write).
    std::fs::create_dir_all(rep.join("index.html")).unwrap();
    std::fs::create_dir_all(rep.join("step_002.png")).unwrap();
    let out = run(&[
        "run",
        "--sims",
        "40",
        "--particles",
        "150",
        "--report",
        rep.to_str().unwrap(),
    ]);
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{so}\n{se}");
    assert!(se.contains("index.html was not written"), "{se}");
    assert!(
        se.contains("step 2: picture not drawn") && se.contains("step_002.png was not written"),
        "{se}"
    );
    // The result is printed and episode.json is whole.
    assert!(
        so.contains("SUCCESS: hidden_1") || so.contains("FAILURE: hidden_1"),
        "{so}"
    );
    let ep = json_file(&rep.join("episode.json"));
    assert_eq!(ep["status"], "finished");
    let n = ep["log"]["n_steps"].as_u64().unwrap();
    assert_eq!(ep["log"]["steps"].as_array().unwrap().len() as u64, n);
    assert!(ep["pictures"][1].is_null(), "step 2 has no picture");
    image::open(rep.join("step_001.png")).expect("the other pictures are whole PNGs");
    assert!(temporaries(&rep).is_empty(), "{:?}", temporaries(&rep));
}

#[test]
fn tables_say_what_was_not_written_and_keep_the_rest() {
    let dir = tmp("tables-unwritten");
    let out = dir.join("exp");
    std::fs::create_dir_all(out.join("table.md")).unwrap();
    let se = fails_s(&one_trial("hidden_1", &out, &[]));
    assert!(se.contains("table.md was not written"), "{se}");
    assert!(se.contains("--tables-only"), "{se}");
    assert!(
        out.join("table.csv").is_file(),
        "the other table is written"
    );
    assert_eq!(
        json_lines(&out.join("trials.jsonl")).len(),
        2,
        "no trial lost"
    );
    assert!(temporaries(&out).is_empty());
    std::fs::remove_dir(out.join("table.md")).unwrap();
    ok(&[
        "experiment",
        "--tables-only",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(out.join("table.md").is_file());
}

#[test]
fn progress_in_a_log_is_plain_lines_with_count_and_time_left() {
    let dir = tmp("progress");
    let (_, se) = ok_s(&one_trial("hidden_1", &dir.join("exp"), &[]));
    // stderr is a pipe here, as in a log: no bar, no control characters.
    assert!(!se.contains('\r') && !se.contains('\u{1b}'), "{se:?}");
    let lines: Vec<&str> = se.lines().filter(|l| l.starts_with('[')).collect();
    assert_eq!(lines.len(), 2, "{se}");
    assert!(
        lines[0].starts_with("[1/2, ") && lines[1].starts_with("[2/2, "),
        "{se}"
    );
    assert!(
        lines
            .iter()
            .all(|l| l.contains(" left] hidden_1 pomcp trial ")),
        "{se}"
    );
}
