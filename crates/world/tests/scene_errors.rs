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

// ---------------------------------------------------------------- issue 15, findings 6-10

/// `GOOD` with `extra` appended (a `[reward]` or `[solver]` table), loaded.
fn with_tail(extra: &str) -> (String, Result<Scene, SceneError>) {
    let text = format!("{GOOD}\n{extra}");
    let r = Scene::from_toml_str(&text, "x.toml");
    (text, r)
}

/// Checks the error names `field`, sits on the line holding `needle` and says `says`.
fn assert_refused(text: &str, r: Result<Scene, SceneError>, needle: &str, field: &str, says: &str) {
    let e = r.expect_err("must be refused");
    assert_eq!(e.field(), field, "{e}");
    assert_eq!(e.line(), line_of(text, needle), "{e}");
    assert!(e.to_string().contains(says), "`{e}` should say `{says}`");
}

#[test]
fn max_steps_beyond_u32_is_refused_not_truncated() {
    let (t, r) = with_tail("[reward]\nr_max = 10.0\nmax_steps = 4294967297\n");
    assert_refused(
        &t,
        r,
        "max_steps",
        "reward.max_steps",
        "max_steps must be in 1..=10000 (steps per episode), got 4294967297",
    );
}

#[test]
fn zero_sims_and_time_and_tiny_grid_are_refused() {
    let (t, r) = with_tail("[solver]\nc_b = 2.0\nsims = 0\n");
    assert_refused(
        &t,
        r,
        "sims = 0",
        "solver.sims",
        "sims must be in 1..=10000000",
    );
    let (t, r) = with_tail("[solver]\nmemory_mib = 4\n");
    assert_refused(
        &t,
        r,
        "memory_mib = 4",
        "solver.memory_mib",
        "memory_mib must be in 16..=1048576 (MiB for the search trees), got 4",
    );
    let (t, r) = with_tail("[solver]\ntime_ms = 0\n");
    assert_refused(
        &t,
        r,
        "time_ms = 0",
        "solver.time_ms",
        "time_ms must be in 1..=600000",
    );
    let (t, r) = with_tail("[solver]\ngrid_resolution = 1e-9\n");
    assert_refused(
        &t,
        r,
        "grid_resolution",
        "solver.grid_resolution",
        "grid_resolution must be in [0.005, 1] m, got 0.000000001",
    );
}

#[test]
fn huge_particles_sims_and_time_are_refused_with_the_limit() {
    let (t, r) = with_tail("[solver]\nparticles = 1000000000\n");
    assert_refused(
        &t,
        r,
        "particles",
        "solver.particles",
        "particles must be in 1..=1000000",
    );
    let (t, r) = with_tail("[solver]\nsims = 1000000000000\n");
    assert_refused(&t, r, "sims =", "solver.sims", "1..=10000000");
    let (t, r) = with_tail("[solver]\ntime_ms = 1000000000000\n");
    assert_refused(&t, r, "time_ms", "solver.time_ms", "1..=600000");
}

#[test]
fn reward_and_solver_errors_point_at_the_key_line() {
    let (t, r) = with_tail("[reward]\nr_max = 10.0\ngamma = 2.0\n");
    assert_refused(
        &t,
        r,
        "gamma",
        "reward.gamma",
        "gamma must be in (0, 1], got 2",
    );
    let (t, r) = with_tail("[reward]\nr_min = nan\n");
    assert_refused(&t, r, "r_min", "reward.r_min", "finite");
    let (t, r) = with_tail("[solver]\nsims = 10\nexploration = -inf\n");
    assert_refused(&t, r, "exploration", "solver.exploration", "finite");
    let (t, r) = with_tail("[reward]\nn_odds = 9\n");
    assert_refused(&t, r, "n_odds", "reward.n_odds", "n_odds must be in 1..=8");
}

#[test]
fn missing_target_points_at_the_target_table() {
    let text = GOOD.replacen("target = true\n", "", 1);
    let e = Scene::from_toml_str(&text, "x.toml").expect_err("no target");
    assert_eq!(e.line(), line_of(&text, "[target]"), "{e}");
    assert!(
        e.to_string().contains("no object has `target = true`"),
        "{e}"
    );
}

#[test]
fn cut_multiline_array_names_its_key() {
    let multi = GOOD.replacen(
        "waypoints = [[2.0, 1.0, 1.57], [3.2, 2.0, 3.14]]",
        "waypoints = [\n  [2.0, 1.0, 1.57],\n  [3.2, 2.0, 3.14],\n]",
        1,
    );
    assert!(Scene::from_toml_str(&multi, "m.toml").is_ok());
    let cut = &multi[..multi.find("[3.2, 2.0,").expect("second waypoint") + 6];
    let e = Scene::from_toml_str(cut, "cut.toml").expect_err("cut");
    assert_eq!(e.field(), "robot.waypoints", "{e}");
    // An error inside the array (a wrong type) names the array's key too.
    let bad = multi.replacen("[3.2, 2.0, 3.14]", "[3.2, \"east\", 3.14]", 1);
    let e = Scene::from_toml_str(&bad, "bad.toml").expect_err("string in array");
    assert_eq!(e.field(), "robot.waypoints", "{e}");
    assert_eq!(e.line(), line_of(&bad, "east"), "{e}");
}

#[test]
fn oversized_scene_file_is_refused_with_the_limit() {
    let dir = std::env::temp_dir().join(format!("scene_errors_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let big = dir.join("big.toml");
    let mut text = GOOD.to_string();
    while text.len() <= 2 << 20 {
        text.push_str("# padding padding padding padding padding padding padding\n");
    }
    std::fs::write(&big, &text).expect("write");
    let e = Scene::from_path(&big).expect_err("2 MiB");
    assert!(matches!(e, SceneError::TooLarge { .. }), "{e}");
    assert!(e.to_string().contains("at most 1 MiB"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn endless_scene_file_is_refused() {
    if std::path::Path::new("/dev/zero").exists() {
        let e = Scene::from_path("/dev/zero").expect_err("endless");
        assert!(matches!(e, SceneError::TooLarge { .. }), "{e}");
    }
}

#[test]
fn room_side_is_bounded() {
    let e = expect_err("size = [4.0, 4.0]", "size = [50.0, 4.0]", "room.size");
    assert!(e.to_string().contains("at most 20 m a side"), "{e}");
}

#[test]
fn tiny_target_and_tiny_objects_are_refused() {
    let e = expect_err(
        "size = [0.08, 0.08, 0.1]",
        "size = [0.000001, 0.08, 0.1]",
        "objects[0].size",
    );
    assert!(e.to_string().contains("[0.01, 20] m"), "{e}");
    let at = GOOD.rfind("size = [0.08, 0.08, 0.1]").expect("target size");
    let bad = format!("{}size = [0.08, 0.08, 1e-6]\n", &GOOD[..at]);
    let e = Scene::from_toml_str(&bad, "t.toml").expect_err("tiny nominal target");
    assert_eq!(e.field(), "target.size", "{e}");
    assert_eq!(e.line(), line_of(&bad, "1e-6"), "{e}");
}

#[test]
fn absurd_waypoint_and_furniture_yaws_are_refused() {
    let e = expect_err(
        "waypoints = [[2.0, 1.0, 1.57]",
        "waypoints = [[2.0, 1.0, 1e30]",
        "robot.waypoints[0]",
    );
    assert!(e.to_string().contains("one turn"), "{e}");
    expect_err(
        "pose = [2.0, 2.0, 0.0]",
        "pose = [2.0, 2.0, 100.0]",
        "furniture[0].pose",
    );
    expect_err(
        "at = [0.1, 0.0]",
        "at = [0.1, 0.0]\nyaw = 7.0",
        "objects[0].yaw",
    );
}

#[test]
fn camera_pixels_are_bounded() {
    let cam = GOOD.replacen(
        "start = { waypoint = 1, lift = 2, head = 4 }",
        "start = { waypoint = 1, lift = 2, head = 4 }\ncamera = { width = 4096, height = 4096 }",
        1,
    );
    let e = Scene::from_toml_str(&cam, "c.toml").expect_err("16 Mpx");
    assert!(e.to_string().contains("at most 4194304 pixels"), "{e}");
    assert_eq!(e.line(), line_of(&cam, "camera ="), "{e}");
}

#[test]
fn waypoint_count_is_bounded() {
    let many: Vec<String> = (0..65).map(|_| "[2.0, 1.0, 1.57]".to_string()).collect();
    let text = GOOD.replacen(
        "waypoints = [[2.0, 1.0, 1.57], [3.2, 2.0, 3.14]]",
        &format!("waypoints = [{}, [3.2, 2.0, 3.14]]", many.join(", ")),
        1,
    );
    let e = Scene::from_toml_str(&text, "w.toml").expect_err("66 waypoints");
    assert!(e.to_string().contains("1 to 64 waypoints"), "{e}");
}

#[test]
fn unfair_target_is_refused_naming_the_unseen_cells() {
    // One waypoint, south of the table: the cup's far (+y) side is never seen.
    let text = GOOD.replacen(
        "waypoints = [[2.0, 1.0, 1.57], [3.2, 2.0, 3.14]]\nstart = { waypoint = 1, lift = 2, head = 4 }",
        "waypoints = [[2.0, 1.0, 1.57]]",
        1,
    );
    let e = Scene::from_toml_str(&text, "u.toml").expect_err("unfair");
    let msg = e.to_string();
    assert!(msg.contains("can never be declared"), "{msg}");
    assert!(
        msg.contains("octant 3 (+x+y-z) of its box is seen from no configuration"),
        "{msg}"
    );
    assert_eq!(e.field(), "objects[0]", "{msg}");
    assert_eq!(e.line(), line_of(&text, "target = true"), "{msg}");
}

#[test]
fn the_target_size_comes_from_the_class_unless_stated() {
    // stated: kept as the user wrote it, with the class's tolerance
    let s = Scene::from_toml_str(GOOD, "t.toml").unwrap();
    assert_eq!(s.target_size, nalgebra::Vector3::new(0.08, 0.08, 0.1));
    assert_eq!(
        s.target_tolerance,
        world::classes::class_size("cup").unwrap().tolerance
    );
    // left out: the catalogue's cup, which is not this instance's size
    let at = GOOD.rfind("size = [0.08, 0.08, 0.1]").expect("target size");
    let plain = format!("{}tolerance = 0.3\n", &GOOD[..at]);
    let s = Scene::from_toml_str(&plain, "t.toml").unwrap();
    assert_eq!(
        s.target_size,
        world::classes::class_size("cup").unwrap().nominal()
    );
    assert_ne!(s.target_size, s.target_object().obox.half * 2.0);
    assert_eq!(s.target_tolerance, 0.3);
    assert!((s.target_min_height() - s.target_size.z * 0.7).abs() < 1e-6);
    // a class the catalogue lacks needs a size, and the error says so
    let odd = GOOD.replace("class = \"cup\"", "class = \"teapot\"");
    let at = odd.rfind("size = [0.08, 0.08, 0.1]").unwrap();
    let e = Scene::from_toml_str(&odd[..at], "t.toml").expect_err("no size");
    assert_eq!(e.field(), "target.size", "{e}");
    assert!(
        e.to_string().contains("no catalogue size") && e.to_string().contains("mug"),
        "{e}"
    );
    // an absurd tolerance is refused on its line
    let bad = format!("{}tolerance = 2.5\n", &GOOD[..at_target(GOOD)]);
    let e = Scene::from_toml_str(&bad, "t.toml").expect_err("tolerance");
    assert_eq!(e.field(), "target.tolerance", "{e}");
    assert_eq!(e.line(), line_of(&bad, "2.5"), "{e}");
}

/// Where `[target]`'s `size` line starts.
fn at_target(text: &str) -> usize {
    text.rfind("size = [0.08, 0.08, 0.1]").expect("target size")
}

#[test]
fn target_images_resolve_beside_the_scene_file() {
    let at = at_target(GOOD);
    let text = format!("{}images = [\"refs/a.png\", \"b.png\"]\n", &GOOD[..at]);
    let s = Scene::from_toml_str(&text, "/data/scenes/kitchen.toml").unwrap();
    assert_eq!(
        s.target_image_paths(),
        vec![
            std::path::PathBuf::from("/data/scenes/refs/a.png"),
            std::path::PathBuf::from("/data/scenes/b.png")
        ]
    );
    let empty = format!("{}images = [\" \"]\n", &GOOD[..at]);
    let e = Scene::from_toml_str(&empty, "t.toml").expect_err("empty path");
    assert_eq!(e.field(), "target.images", "{e}");
}
