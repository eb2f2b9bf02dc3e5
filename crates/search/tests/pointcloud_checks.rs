//! Point-cloud perception (Algorithm 7) on single rendered frames of
//! hidden_1, scored against the scene's ground truth: ICP recovers a known
//! base error, boxes match the visible objects, the target outscores the
//! distractors. (The tour tables and the other evaluations of docs/results.md
//! section 4 are `gpomcp eval ...`.)

use std::sync::OnceLock;

use nalgebra::Isometry3;
use search::perceive::Perceiver;
use search::pointcloud::PointCloudPerception;
use search::robot_io::Robot;
use search::sim::{LocalizationNoise, SimRobot};
use world::view::View;
use world::visibility::{Occluders, visible_cells};
use world::{OBox, Scene};

/// Pose error (cm, deg) of `est` against `truth`.
fn pose_error(est: &Isometry3<f32>, truth: &Isometry3<f32>) -> (f32, f32) {
    let d = est.inverse() * truth;
    let (r, p, y) = d.rotation.euler_angles();
    let t = est.translation.vector - truth.translation.vector;
    let ang = (r * r + p * p + y * y).sqrt();
    (t.norm() * 100.0, ang.to_degrees())
}

fn iou(a: &OBox, b: &OBox) -> f32 {
    perception::obb::box_iou(a, b)
}

/// Share of the smaller box inside the larger one.
fn containment(a: &OBox, b: &OBox) -> f32 {
    let v = |x: &OBox| 8.0 * x.half.x * x.half.y * x.half.z;
    let i = iou(a, b);
    i * (v(a) + v(b)) / (1.0 + i) / v(a).min(v(b)).max(1e-12)
}

/// One frame's comparison with the truth.
#[derive(Clone, Debug)]
struct FrameEval {
    icp_before: (f32, f32),
    icp_after: (f32, f32),
    /// True objects the camera sees (visible cells != 0), by scene index.
    visible: Vec<usize>,
    /// Per report: (best true object, IoU, score).
    reports: Vec<(Option<usize>, f32, f32)>,
    boxes: Vec<OBox>,
}

/// One frame of hidden_1 at (waypoint, head, lift) with a known base error of
/// 3 cm (at 37 deg) and 1.5 deg, through a fresh pipeline (seed 5).
fn hidden_1_at(scene: &Scene, (waypoint, head, lift): ViewIdx) -> FrameEval {
    let mut robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), true, 5);
    robot.conf.waypoint = waypoint;
    robot.conf.head = head;
    robot.conf.lift = lift;
    robot.error = world::robot::PoseError {
        dx: 0.024,
        dy: 0.018,
        dyaw: 1.5f32.to_radians(),
    };
    let cfg = perception::PipelineConfig {
        seed: 5,
        ..Default::default()
    };
    let mut perc = PointCloudPerception::with_config(scene, cfg).unwrap();
    let f = robot.sense().unwrap();
    let obs = perc.perceive(&f).unwrap();
    let truth = f.truth.as_ref().unwrap();
    let view = View::new(truth.camera_pose, &scene.robot.intrinsics());
    let boxes: Vec<OBox> = scene.objects.iter().map(|o| o.obox).collect();
    let occ = Occluders::from_scene(scene);
    let active = world::active_mask(truth.present.iter().copied());
    let visible = (0..boxes.len())
        .filter(|&i| {
            truth.present[i] && visible_cells(&view, &boxes[i], &occ, &boxes, active, i) != 0
        })
        .collect();
    let reports = obs
        .objects
        .iter()
        .map(
            |r| match perception::obb::best_overlap(&r.obox, &boxes, |i| truth.present[i]) {
                Some((i, v)) => (Some(i), v, r.score),
                None => (None, 0.0, r.score),
            },
        )
        .collect();
    FrameEval {
        icp_before: pose_error(&f.believed_camera, &truth.camera_pose),
        icp_after: pose_error(&obs.camera_pose, &truth.camera_pose),
        visible,
        reports,
        boxes: obs.objects.iter().map(|r| r.obox).collect(),
    }
}

/// The three fixed views (waypoint, head, lift) of the box and score checks:
/// east of table_a, north-west of it, at shelf_a with the lift up (at lift 0
/// the image's top edge cuts box_1 and its box has IoU 0.27).
const CHECK_VIEWS: [ViewIdx; 3] = [(2, 4, 0), (5, 4, 0), (0, 4, 2)];

/// The views of the ICP check: at (0, 4, 2) the frame holds the shelf's
/// inside and the north wall only, x along the wall is barely constrained and
/// ICP ends 4 cm off (docs/results.md, section 4); the lift-0 view there sees
/// the floor edge and the cabinet too.
const ICP_VIEWS: [ViewIdx; 3] = [(2, 4, 0), (5, 4, 0), (0, 4, 0)];

/// A configuration (waypoint, head, lift).
type ViewIdx = (usize, usize, usize);

/// hidden_1 and the frame of each view the checks use.
type Frames = (Scene, Vec<(ViewIdx, FrameEval)>);

/// The frames, computed once for all tests.
fn frames() -> &'static Frames {
    static F: OnceLock<Frames> = OnceLock::new();
    F.get_or_init(|| {
        let scene = Scene::builtin("hidden_1").unwrap();
        let mut views: Vec<ViewIdx> = CHECK_VIEWS.to_vec();
        views.extend(ICP_VIEWS.iter().filter(|v| !CHECK_VIEWS.contains(v)));
        let frames = std::thread::scope(|s| {
            let handles: Vec<_> = views
                .iter()
                .map(|&v| {
                    let scene = &scene;
                    s.spawn(move || (v, hidden_1_at(scene, v)))
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        (scene, frames)
    })
}

fn frame(v: ViewIdx) -> &'static FrameEval {
    &frames().1.iter().find(|(w, _)| *w == v).unwrap().1
}

#[test]
fn hidden_1_icp_recovers_3cm_1_5deg() {
    for v in ICP_VIEWS {
        let (w, hd, _) = v;
        let e = frame(v);
        assert!(e.icp_before.0 > 2.0, "{e:?}");
        assert!(
            e.icp_after.0 < 1.0 && e.icp_after.1 < 0.5,
            "view ({w}, {hd}): {:?}",
            e.icp_after
        );
    }
}

#[test]
fn hidden_1_boxes_match_the_visible_objects() {
    let scene = &frames().0;
    for v in CHECK_VIEWS {
        let (w, hd, _) = v;
        let e = frame(v);
        for &i in &e.visible {
            // IoU > 0.3, or (one face of a deep object seen from one side) a
            // slab lying inside the true box
            let t = &scene.objects[i].obox;
            let ok = e
                .boxes
                .iter()
                .any(|b| iou(b, t) > 0.3 || (containment(b, t) > 0.6 && iou(b, t) > 0.0));
            assert!(
                ok,
                "view ({w}, {hd}): {} not matched",
                scene.objects[i].name
            );
        }
        let spurious = e.reports.iter().filter(|r| r.1 < 0.1).count();
        assert!(
            spurious <= 2,
            "view ({w}, {hd}): {spurious} spurious reports"
        );
        assert!(e.reports.len() <= e.visible.len() + 2);
    }
}

#[test]
fn hidden_1_target_outscores_distractors() {
    let t = frames().0.target;
    let mut seen_target = false;
    for v in CHECK_VIEWS {
        let (w, hd, _) = v;
        let e = frame(v);
        let tgt: Vec<f32> = e
            .reports
            .iter()
            .filter(|r| r.0 == Some(t) && r.1 > 0.3)
            .map(|r| r.2)
            .collect();
        let others: Vec<f32> = e
            .reports
            .iter()
            .filter(|r| r.0 != Some(t))
            .map(|r| r.2)
            .collect();
        for s in &tgt {
            seen_target = true;
            assert!(*s > 0.5, "view ({w}, {hd}): target score {s}");
            for o in &others {
                assert!(s > o, "view ({w}, {hd}): target {s} vs distractor {o}");
            }
        }
        for o in &others {
            assert!(*o < 0.5, "view ({w}, {hd}): distractor score {o}");
        }
    }
    assert!(seen_target);
}
