//! What the point-cloud perception and the planner start from must be what a
//! real robot is told (issue 13 item 1): the target's class with a nominal
//! size and tolerance, and reference photographs that have nothing to do with
//! where the target stands. These tests move, turn and resize the true target
//! and require every input that is not the simulator's to stay the same.

use search::guess_grid::GuessGrid;
use search::perceive::Perceiver;
use search::pointcloud::{PointCloudPerception, reference_views, target_class};
use search::robot_io::Robot;
use search::sim::{LocalizationNoise, SimRobot};
use world::{Scene, SurfaceGrid};

fn scene() -> Scene {
    Scene::builtin("hidden_1").expect("built-in")
}

/// `s` with its target moved 5 cm along x and turned by 0.7 rad.
fn moved_target(s: &Scene) -> Scene {
    let mut m = s.clone();
    let t = &mut m.objects[m.target].obox;
    t.center.x += 0.05;
    t.yaw += 0.7;
    m
}

/// `s` with its target instance 15 % larger (standing on the same surface).
fn larger_target(s: &Scene) -> Scene {
    let mut m = s.clone();
    let t = &mut m.objects[m.target].obox;
    let dz = t.half.z * 0.15;
    t.half *= 1.15;
    t.center.z += dz;
    m
}

#[test]
fn reference_views_do_not_follow_the_target_pose() {
    let s = scene();
    let a = reference_views(&s).unwrap();
    let b = reference_views(&moved_target(&s)).unwrap();
    assert_eq!(a.len(), search::pointcloud::REFERENCE_VIEWS);
    assert!(
        a == b,
        "a reference view changed when the target moved or turned"
    );
    // the views show the object: its matte covers a fair part of the image
    for v in &a {
        let m = v.mask.as_ref().unwrap();
        let share = m.iter().filter(|&&x| x).count() as f32 / m.len() as f32;
        assert!((0.01..0.5).contains(&share), "matte share {share}");
    }
}

#[test]
fn the_nominal_size_is_the_class_size_not_the_instance_size() {
    let s = scene();
    let big = larger_target(&s);
    assert_eq!(target_class(&s), target_class(&big));
    assert_eq!(s.target_size, big.target_size);
    let grid = |sc: &Scene| {
        GuessGrid::new(
            SurfaceGrid::new(sc, 0.02),
            &sc.surfaces,
            sc.target_min_height(),
            0.85,
            10.0,
        )
        .unwrap()
        .usable
    };
    assert_eq!(grid(&s), grid(&big));
}

#[test]
fn every_built_in_target_differs_from_its_nominal_size() {
    for name in Scene::builtin_names() {
        let s = Scene::load(name).unwrap();
        let inst = s.target_object().obox.half * 2.0;
        let nominal = s.target_size;
        let mut a = [inst.x, inst.y, inst.z];
        let mut n = [nominal.x, nominal.y, nominal.z];
        a.sort_by(f32::total_cmp);
        n.sort_by(f32::total_cmp);
        let diff = a
            .iter()
            .zip(&n)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max);
        assert!(
            diff > 1e-3,
            "{name}: nominal {n:?} equals the instance {a:?}"
        );
        // and within the stated tolerance of it, or the scene would lie
        let tol = s.target_tolerance;
        for (x, y) in a.iter().zip(&n) {
            assert!(
                (x / y - 1.0).abs() <= tol + 1e-4,
                "{name}: instance side {x} outside {y} +- {tol}"
            );
        }
    }
}

/// The strongest check: the same RGB-D frame, given to a pipeline set up
/// from the true scene and to one set up from a scene whose target stands
/// elsewhere and is turned, must give the same observation. (A larger
/// instance would rightly change the photographs, so size is checked on the
/// class and the grid above.)
#[test]
fn the_pipeline_sees_the_same_frame_the_same_way_whatever_the_truth() {
    let s = scene();
    let mut robot = SimRobot::new(s.clone(), LocalizationNoise::default(), true, 3);
    let frame = robot.sense().unwrap();
    let elsewhere = moved_target(&s);
    let mut a = PointCloudPerception::new(&s, 11).unwrap();
    let mut b = PointCloudPerception::new(&elsewhere, 11).unwrap();
    let oa = a.perceive(&frame).unwrap();
    let ob = b.perceive(&frame).unwrap();
    assert!(
        !oa.objects.is_empty(),
        "the first view of hidden_1 shows objects"
    );
    assert_eq!(oa, ob);
}

#[test]
fn target_images_load_as_references_and_a_missing_one_is_named() {
    let s = scene();
    let dir = std::env::temp_dir().join(format!("gpomcp-refs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // the studio views written as PNGs load back as the same references
    let studio = reference_views(&s).unwrap();
    let mut with_images = s.clone();
    with_images.origin = dir.join("scene.toml").display().to_string();
    for (k, v) in studio.iter().enumerate() {
        let name = format!("ref_{k}.png");
        v.save_png(&dir.join(&name)).unwrap();
        with_images.target_images.push(name);
    }
    assert!(reference_views(&with_images).unwrap() == studio);
    // a missing photograph is an error that names the file, through the chain
    with_images.target_images.push("missing.png".into());
    let e = reference_views(&with_images).unwrap_err();
    let msg = search::episode::error_chain(&e);
    assert!(msg.contains("missing.png"), "{msg}");
    std::fs::remove_dir_all(&dir).ok();
}
