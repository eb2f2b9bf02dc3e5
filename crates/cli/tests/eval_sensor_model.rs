//! `gpomcp eval sensor-model` on one scene: the tour covers every
//! configuration, the counts add up, and on a scene whose target is in view
//! the planner's predictions of the target are reported by the pipeline.
//! The scene is objects_2 from two of its six waypoints (a scene file, so
//! the tour is a third as long: 63 frames instead of 187).

mod common;
use common::*;

#[test]
fn the_sensor_model_tour_counts_every_configuration() {
    let dir = tmp("eval-sensor-model");
    let d = dir.to_str().unwrap();
    let scene = dir.join("objects_2_two_waypoints.toml");
    let full = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/objects_2.toml"),
    )
    .unwrap();
    let (i, j) = (
        full.find("waypoints = [").unwrap(),
        full.find("lifts = ").unwrap(),
    );
    let two = "waypoints = [\n  [2.0, 1.15, 1.5708],\n  [3.2, 2.2, 3.1416],\n]\n";
    let text = format!("{}{two}{}", &full[..i], &full[j..])
        .replace("start = { waypoint = 2,", "start = { waypoint = 1,");
    std::fs::write(&scene, text).unwrap();
    let path = scene.to_str().unwrap();
    let (table, _) = ok(&["eval", "sensor-model", "--scenes", path, "--out", d]);
    assert!(table.contains("| objects_2 | 63 |"), "{table}");
    let md = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert_eq!(md.trim_end(), table.trim_end());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sensor_model.json")).unwrap())
            .unwrap();
    let c = &json[0]["counts"];
    let n = |k: &str| c[k].as_u64().unwrap_or_else(|| panic!("{k} in {c}"));
    // the start frame, then per waypoint: the move, and per lift the move and every head
    let s = world::Scene::load(path).unwrap();
    let r = &s.robot;
    assert_eq!(r.waypoints.len(), 2);
    let want = 1 + r.waypoints.len() * (1 + r.lifts.len() * (1 + r.heads.len()));
    assert_eq!(n("frames") as usize, want);
    assert!(n("target_both") >= 5, "the target in view is reported: {c}");
    let agree = n("both") as f64;
    let disagree = (n("predicted_only") + n("reported_only")) as f64;
    assert!(disagree / (agree + disagree) < 0.35, "{c}");
    // a refused rule names the flag
    let e = fails(&[
        "eval",
        "sensor-model",
        "--scenes",
        "objects_2",
        "--min-cells-seen",
        "9",
    ]);
    assert!(e.contains("--min-cells-seen"), "{e}");
}
