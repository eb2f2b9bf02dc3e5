use proptest::prelude::*;
use world::*;

const GOOD: &str = r#"name = "tiny"
[room]
size = [4.0, 4.0]

[[furniture]]
name = "t"
kind = "table"
pose = [2.0, 2.0, 0.0]
size = [1.0, 0.6, 0.7]

[[objects]]
name = "c"
class = "cup"
size = [0.08, 0.08, 0.1]
on = "t"
at = [0.1, 0.0]
target = true

[[objects]]
name = "b"
class = "box"
size = [0.1, 0.1, 0.1]
on = "t"
at = [-0.2, 0.0]

[robot]
waypoints = [[2.0, 1.0, 1.57], [3.2, 2.0, 3.14]]
start = { waypoint = 1, lift = 2, head = 4 }

[target]
class = "cup"
size = [0.08, 0.08, 0.1]
"#;

fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle")
        + 1
}

/// Replaces `from` by `to`, loads, and checks the error names `field` on the line holding `to`.
fn expect_err(from: &str, to: &str, field: &str) -> SceneError {
    assert!(GOOD.contains(from), "{from}");
    let text = GOOD.replacen(from, to, 1);
    let e = Scene::from_toml_str(&text, "bad.toml").expect_err("must be refused");
    let msg = e.to_string();
    assert!(msg.starts_with("bad.toml:"), "{msg}");
    assert!(
        e.field().contains(field),
        "field `{}` should name `{field}`: {msg}",
        e.field()
    );
    let at = GOOD.find(from).unwrap_or(0);
    let want = GOOD[..at].matches('\n').count() + 1 + to.matches('\n').count();
    assert_eq!(e.line(), want, "{msg}");
    e
}

#[test]
fn good_scene_loads() {
    let s = Scene::from_toml_str(GOOD, "good.toml").expect("valid");
    assert_eq!(s.objects.len(), 2);
    assert_eq!(s.target, 0);
    assert!((s.objects[0].obox.center.z - 0.75).abs() < 1e-6);
    assert_eq!(s.robot.lifts, vec![0.0, 0.19, 0.386]);
    assert_eq!(s.robot.heads.len(), 9);
    assert_eq!(
        s.robot.start,
        Config {
            waypoint: 1,
            lift: 2,
            head: 4
        }
    );
    assert!((s.robot.camera.hfov - 60f32.to_radians()).abs() < 1e-6);
    assert_eq!(s.reward, RewardOverrides::default());
}

#[test]
fn unknown_key() {
    let e = expect_err("class = \"box\"", "class = \"box\"\ncolour = 3", "colour");
    assert!(e.to_string().contains("unknown field"), "{e}");
    assert!(e.field().starts_with("objects"), "{}", e.field());
}

#[test]
fn wrong_type() {
    expect_err("size = [1.0, 0.6, 0.7]", "size = \"big\"", "size");
}

#[test]
fn floating_object() {
    expect_err(
        "on = \"t\"\nat = [-0.2, 0.0]",
        "position = [1.8, 2.0, 0.8]",
        "position",
    );
    expect_err("at = [-0.2, 0.0]", "at = [-0.6, 0.0]", "at");
}

#[test]
fn absolute_position_on_surface_is_accepted() {
    let text = GOOD.replacen(
        "on = \"t\"\nat = [-0.2, 0.0]",
        "position = [1.8, 2.0, 0.705]",
        1,
    );
    let s = Scene::from_toml_str(&text, "ok.toml").expect("rests within 1 cm");
    assert_eq!(s.objects[1].surface, 0);
}

#[test]
fn intersecting_objects() {
    expect_err("at = [-0.2, 0.0]", "at = [0.05, 0.0]", "objects[1]");
}

#[test]
fn object_intersecting_furniture() {
    let text = GOOD.replacen("[robot]", "[[furniture]]\nname = \"c2\"\nkind = \"cabinet\"\npose = [2.0, 3.0, 0.0]\nsize = [0.5, 0.5, 0.5]\n\n[robot]", 1);
    let text = text.replacen(
        "size = [0.1, 0.1, 0.1]\non = \"t\"\nat = [-0.2, 0.0]",
        "size = [0.1, 0.1, 0.1]\nposition = [2.0, 2.0, 0.7]",
        1,
    );
    assert!(Scene::from_toml_str(&text, "x").is_ok());
    // A box standing on the cabinet top but pushed into a second cabinet piece's volume is refused.
    let text2 = text.replacen("size = [0.5, 0.5, 0.5]", "size = [0.5, 0.5, 0.5]\n\n[[furniture]]\nname = \"c3\"\nkind = \"cabinet\"\npose = [2.0, 3.5, 0.0]\nsize = [0.5, 0.5, 0.9]", 1);
    let text2 = text2.replacen(
        "position = [2.0, 2.0, 0.7]",
        "position = [2.0, 3.21, 0.5]",
        1,
    );
    let e = Scene::from_toml_str(&text2, "x.toml").expect_err("intersects c3");
    assert!(e.to_string().contains("intersects furniture `c3`"), "{e}");
    assert_eq!(e.line(), line_of(&text2, "position = [2.0, 3.21"));
}

#[test]
fn no_target_and_two_targets() {
    let text = GOOD.replacen("target = true\n", "", 1);
    let e = Scene::from_toml_str(&text, "x.toml").expect_err("no target");
    assert!(e.field().contains("target"), "{e}");
    expect_err(
        "at = [-0.2, 0.0]",
        "at = [-0.2, 0.0]\ntarget = true",
        "objects[1].target",
    );
}

#[test]
fn waypoint_inside_furniture_or_outside_room() {
    expect_err(
        "waypoints = [[2.0, 1.0, 1.57]",
        "waypoints = [[2.0, 2.0, 1.57]",
        "robot.waypoints[0]",
    );
    let e = expect_err(
        "waypoints = [[2.0, 1.0, 1.57]",
        "waypoints = [[2.0, 1.0, 1.57], [5.0, 1.0, 0.0]",
        "robot.waypoints[1]",
    );
    assert!(e.to_string().contains("outside the room"), "{e}");
}

#[test]
fn indices_out_of_range() {
    expect_err(
        "start = { waypoint = 1, lift = 2, head = 4 }",
        "start = { waypoint = 2, lift = 2, head = 4 }",
        "robot.start.waypoint",
    );
    expect_err(
        "start = { waypoint = 1, lift = 2, head = 4 }",
        "start = { waypoint = 1, lift = 3, head = 4 }",
        "robot.start.lift",
    );
    expect_err(
        "start = { waypoint = 1, lift = 2, head = 4 }",
        "start = { waypoint = 1, lift = 0, head = 9 }",
        "robot.start.head",
    );
}

#[test]
fn non_positive_sizes_and_nan() {
    expect_err(
        "size = [0.08, 0.08, 0.1]",
        "size = [0.08, 0.0, 0.1]",
        "objects[0].size",
    );
    expect_err(
        "size = [1.0, 0.6, 0.7]",
        "size = [1.0, -0.6, 0.7]",
        "furniture[0].size",
    );
    expect_err(
        "size = [1.0, 0.6, 0.7]",
        "size = [1.0, nan, 0.7]",
        "furniture[0].size",
    );
    expect_err(
        "pose = [2.0, 2.0, 0.0]",
        "pose = [2.0, inf, 0.0]",
        "furniture[0].pose",
    );
}

#[test]
fn reward_and_solver_overrides() {
    let text =
        format!("{GOOD}\n[reward]\nr_max = 10.0\nn_odds = 3\n\n[solver]\nsims = 500\nc_b = 2.0\n");
    let s = Scene::from_toml_str(&text, "x").expect("valid");
    assert_eq!(s.reward.r_max, Some(10.0));
    assert_eq!(s.reward.n_odds, Some(3));
    assert_eq!(s.reward.gamma, None);
    assert_eq!(s.solver.sims, Some(500));
    let bad = format!("{GOOD}\n[solver]\nsimz = 5\n");
    let e = Scene::from_toml_str(&bad, "x.toml").expect_err("unknown");
    assert_eq!(e.line(), line_of(&bad, "simz"));
    assert!(e.field().contains("simz"), "{e}");
}

#[test]
fn builtin_lookup() {
    assert!(Scene::builtin_names().len() >= 9);
    assert!(matches!(
        Scene::builtin("nope"),
        Err(SceneError::UnknownBuiltin { .. })
    ));
    assert!(matches!(
        Scene::from_path("/nonexistent/x.toml"),
        Err(SceneError::Io { .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn mutated_toml_never_panics(pos in 0usize..2000, len in 0usize..40, junk in "[ -~\n]{0,30}") {
        let base = world::scene::BUILTIN[0].1;
        let start = pos.min(base.len());
        let end = (start + len).min(base.len());
        if base.is_char_boundary(start) && base.is_char_boundary(end) {
            let text = format!("{}{}{}", &base[..start], junk, &base[end..]);
            let _ = Scene::from_toml_str(&text, "fuzz.toml");
        }
    }

    #[test]
    fn numeric_mutations_never_panic(idx in 0usize..400, val in prop_oneof![Just("nan".to_string()), Just("-inf".to_string()), Just("-1".to_string()), Just("1e30".to_string()), Just("0".to_string()), Just("99999999999".to_string())]) {
        let base = world::scene::BUILTIN[1].1;
        let mut k = 0;
        let mut out = String::new();
        let mut rest = base;
        // Replace the idx-th number in the file.
        while let Some(p) = rest.find(|c: char| c.is_ascii_digit()) {
            let e = rest[p..].find(|c: char| !(c.is_ascii_digit() || c == '.')).map(|e| p + e).unwrap_or(rest.len());
            out.push_str(&rest[..p]);
            out.push_str(if k == idx { &val } else { &rest[p..e] });
            rest = &rest[e..];
            k += 1;
        }
        out.push_str(rest);
        let _ = Scene::from_toml_str(&out, "fuzz.toml");
    }

    #[test]
    fn random_text_never_panics(text in "\\PC{0,300}") {
        let _ = Scene::from_toml_str(&text, "fuzz.toml");
    }
}
