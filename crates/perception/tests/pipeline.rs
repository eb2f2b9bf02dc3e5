//! End to end: synthetic RGB-D frames of the demo scene through `Pipeline`.

use nalgebra::{Isometry3, Point3, Vector3};
use perception::icp::planar_motion;
use perception::synthetic::{SynthScene, look_at};
use perception::{Observation, Pipeline, PipelineConfig};
use world::Intrinsics;

fn intrinsics() -> Intrinsics {
    Intrinsics::from_hfov(320, 240, 60f32.to_radians(), 0.35, 4.5)
}

/// Camera of a robot at (x, y) with lift 0.19, looking at the table centre.
fn camera(x: f32, y: f32) -> Isometry3<f32> {
    look_at(Point3::new(x, y, 1.1 + 0.19), Point3::new(2.0, 2.0, 0.8))
}

/// The demo scene's pipeline (map at 2 cm, reference view of object 0).
fn pipeline(scene: &SynthScene) -> Pipeline {
    perception::timing::demo_pipeline(scene, PipelineConfig::default()).unwrap()
}

/// Frame from (x, y) with a believed pose off by `err` (world frame).
fn observe(
    p: &mut Pipeline,
    scene: &SynthScene,
    x: f32,
    y: f32,
    err: Isometry3<f32>,
) -> (Observation, Isometry3<f32>) {
    let truth = camera(x, y);
    let frame = scene.render(intrinsics(), &truth, err * truth);
    let bp = err * Point3::new(x, y, 0.0);
    let obs = p.process(&frame, (bp.x, bp.y, 1.57), 0.19).unwrap();
    (obs, truth)
}

/// Index of the true object whose centre is nearest the box (and the distance).
fn true_object(scene: &SynthScene, c: &Point3<f32>) -> (usize, f32) {
    scene
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| (i, (o.obox.center - c).norm()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
}

/// One scenario, so one function: the second frame is checked against the objects
/// and ids the pipeline kept from the first.
#[test]
fn two_frames_of_the_demo_scene() {
    let scene = SynthScene::demo();
    let mut p = pipeline(&scene);
    let err = planar_motion(
        Point3::new(2.0, 1.0, 0.0),
        1.5f32.to_radians(),
        Vector3::new(0.03, -0.02, 0.0),
    );
    let (obs, truth) = observe(&mut p, &scene, 2.0, 1.0, err);
    let t = p.timings();
    println!("timings {t:?}");
    println!("icp {:?}", p.debug().icp);
    for o in &obs.objects {
        println!("{:?} -> {:?}", o, true_object(&scene, &o.obox.center));
    }

    // line 1: the corrected camera pose is near the truth
    let d = obs.camera_pose * truth.inverse();
    assert!(
        d.translation.vector.norm() < 0.01 && d.rotation.angle().to_degrees() < 0.5,
        "{d:?}"
    );

    // lines 4-5, 8: every object is found once, boxes near the truth
    assert_eq!(obs.objects.len(), scene.objects.len());
    assert_eq!(obs.new_objects.len(), scene.objects.len());
    let mut matched = vec![false; scene.objects.len()];
    for o in &obs.objects {
        let (i, dist) = true_object(&scene, &o.obox.center);
        assert!(dist < 0.05, "object {i} box off by {dist}");
        assert!(!matched[i]);
        matched[i] = true;
        assert!(o.seen_cells != 0);
    }

    // line 6: the target (object 0) scores highest
    let score_of = |obs: &Observation, i: usize| {
        obs.objects
            .iter()
            .find(|o| true_object(&scene, &o.obox.center).0 == i)
            .map(|o| o.score)
            .unwrap()
    };
    for i in 1..scene.objects.len() {
        assert!(
            score_of(&obs, 0) > score_of(&obs, i),
            "target {} vs {i}: {}",
            score_of(&obs, 0),
            score_of(&obs, i)
        );
    }

    // line 7: the 0.3 m box cannot be grasped; the small ones can
    let r_of = |i: usize| {
        obs.objects
            .iter()
            .find(|o| true_object(&scene, &o.obox.center).0 == i)
            .map(|o| o.r_move)
            .unwrap()
    };
    assert_eq!(r_of(2), 0.0);
    assert!(r_of(1) > 0.0 || r_of(3) > 0.0);

    // a second frame from a nearby pose: the same ids, nothing new
    let ids: Vec<(usize, usize)> = obs
        .objects
        .iter()
        .map(|o| (true_object(&scene, &o.obox.center).0, o.id))
        .collect();
    let err2 = planar_motion(
        Point3::new(1.7, 1.05, 0.0),
        -1.0f32.to_radians(),
        Vector3::new(-0.02, 0.02, 0.0),
    );
    let (obs2, _) = observe(&mut p, &scene, 1.7, 1.05, err2);
    for o in &obs2.objects {
        println!("frame 2: {o:?}");
    }
    assert!(obs2.new_objects.is_empty(), "{:?}", obs2.new_objects);
    for o in &obs2.objects {
        let i = true_object(&scene, &o.obox.center).0;
        let id0 = ids.iter().find(|(t, _)| *t == i).unwrap().1;
        assert_eq!(o.id, id0);
    }
}

#[test]
fn bad_frames_are_errors_or_empty_never_panics() {
    let scene = SynthScene::demo();
    let mut p = pipeline(&scene);
    let truth = camera(2.0, 1.0);
    let mut frame = scene.render(intrinsics(), &truth, truth);
    // NaN and negative depths are no returns
    for (i, d) in frame.depth.iter_mut().enumerate() {
        if i % 3 == 0 {
            *d = f32::NAN;
        } else if i % 3 == 1 {
            *d = -1.0;
        }
    }
    let obs = p.process(&frame, (2.0, 1.0, 1.57), 0.19).unwrap();
    assert!(obs.objects.len() <= scene.objects.len());
    // no returns at all: an empty observation at the believed pose, corrected
    // by the last correction at the same believed base (here about none)
    frame.depth.iter_mut().for_each(|d| *d = 0.0);
    let obs = p.process(&frame, (2.0, 1.0, 1.57), 0.19).unwrap();
    assert!(obs.objects.is_empty());
    let d = obs.camera_pose.inverse() * frame.camera_pose;
    assert!(
        d.translation.vector.norm() < 0.01 && d.rotation.angle() < 0.01,
        "{d:?}"
    );
    // at another believed base there is no correction to reuse: the believed pose
    let obs = p.process(&frame, (2.5, 1.0, 1.57), 0.19).unwrap();
    assert_eq!(obs.camera_pose, frame.camera_pose);
    // buffers that do not match the intrinsics
    frame.depth.truncate(10);
    assert!(p.process(&frame, (2.0, 1.0, 1.57), 0.19).is_err());
}

#[test]
fn same_seed_same_observation() {
    let scene = SynthScene::demo();
    let truth = camera(2.0, 1.0);
    let frame = scene.render(intrinsics(), &truth, truth);
    let a = pipeline(&scene)
        .process(&frame, (2.0, 1.0, 1.57), 0.19)
        .unwrap();
    let b = pipeline(&scene)
        .process(&frame, (2.0, 1.0, 1.57), 0.19)
        .unwrap();
    assert_eq!(a, b);
    assert!(!a.objects.is_empty());
}

/// An object taken away between two frames from the same pose is reported
/// with the lowest score on the cells seen through, under its old id; one
/// still there is not.
#[test]
fn an_object_taken_away_is_reported_absent() {
    let scene = SynthScene::demo();
    let mut p = pipeline(&scene);
    let (obs, _) = observe(&mut p, &scene, 2.0, 1.0, Isometry3::identity());
    let gone = 1;
    let id = obs
        .objects
        .iter()
        .find(|o| true_object(&scene, &o.obox.center).0 == gone)
        .map(|o| o.id)
        .unwrap();
    let mut without = scene.clone();
    without.objects.remove(gone);
    let (obs2, _) = observe(&mut p, &without, 2.0, 1.0, Isometry3::identity());
    let r = obs2
        .objects
        .iter()
        .find(|o| o.id == id)
        .expect("absent report");
    let floor = PipelineConfig::default().detector.score_min;
    assert_eq!(r.score, floor);
    assert!(r.seen_cells.count_ones() >= 4, "{:08b}", r.seen_cells);
    assert!(obs2.new_objects.is_empty());
    // the others are reported once each, from their points
    for o in obs2.objects.iter().filter(|o| o.id != id) {
        assert_eq!(obs2.objects.iter().filter(|x| x.id == o.id).count(), 1);
        assert!(true_object(&scene, &o.obox.center).1 < 0.05);
    }
}
