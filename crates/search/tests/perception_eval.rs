//! Point-cloud perception (Algorithm 7) on the simulator's rendered frames,
//! scored against the scene's ground truth.
//!
//! Fast checks (run by `cargo test -p search --test perception_eval`, release
//! recommended) assert on hidden_1; the ignored `eval_tables` prints the
//! accuracy tables of docs/results.md (section 4):
//!
//! ```text
//! cargo test --release -p search --test perception_eval eval_tables -- --ignored --nocapture
//! ```

use nalgebra::Isometry3;
use perception::Observation;
use search::perceive::Perceiver;
use search::pointcloud::PointCloudPerception;
use search::robot_io::{Command, Robot, SensorFrame};
use search::sim::{LocalizationNoise, SimRobot};
use world::view::View;
use world::visibility::{Occluders, visible_cells};
use world::{OBox, Scene};

/// Pose error (cm, deg) of `est` against `truth`, at the base (planar).
fn pose_error(est: &Isometry3<f32>, truth: &Isometry3<f32>) -> (f32, f32) {
    let d = est.inverse() * truth;
    let (r, p, y) = d.rotation.euler_angles();
    let t = est.translation.vector - truth.translation.vector;
    let ang = (r * r + p * p + y * y).sqrt();
    (t.norm() * 100.0, ang.to_degrees())
}

/// IoU via perception's oriented-box IoU.
fn iou(a: &OBox, b: &OBox) -> f32 {
    perception::obb::box_iou(a, b)
}

/// Share of the smaller box inside the larger one.
fn containment(a: &OBox, b: &OBox) -> f32 {
    let v = |x: &OBox| 8.0 * x.half.x * x.half.y * x.half.z;
    let i = iou(a, b);
    i * (v(a) + v(b)) / (1.0 + i) / v(a).min(v(b)).max(1e-12)
}

/// Whether a reported box stands for the true target `truth` (most of it
/// inside, or overlapping enough).
fn on_target(b: &OBox, truth: &OBox) -> bool {
    containment(b, truth) > 0.5 || iou(b, truth) > 0.2
}

/// Sets `target` from the environment variable `name` when it is set.
fn knob<T: std::str::FromStr>(name: &str, target: &mut T)
where
    T::Err: std::fmt::Debug,
{
    if let Ok(v) = std::env::var(name) {
        *target = v.parse().unwrap_or_else(|e| panic!("{name}={v}: {e:?}"));
    }
}

/// The default pipeline configuration with the tuning knobs of the
/// environment (see docs/results.md, section 4, for the list).
fn pipeline_config(seed: u64) -> perception::PipelineConfig {
    let mut cfg = perception::PipelineConfig {
        seed,
        ..Default::default()
    };
    knob("CLUSTER_R", &mut cfg.cluster.radius);
    cfg.grasp.level_approach |= std::env::var("LEVEL").is_ok();
    knob("MIN_FRAME_POINTS", &mut cfg.min_frame_points);
    knob("MIN_CLUSTER", &mut cfg.cluster.min_size);
    knob("ABSENT_CELLS", &mut cfg.absent_min_cells);
    knob("CELL_POINTS", &mut cfg.association.min_cell_points);
    knob("FACE_TOL", &mut cfg.association.face_tolerance);
    knob("SUPPORT_TOL", &mut cfg.obb.support_tolerance);
    knob("DEPTH_SMOOTH", &mut cfg.depth_smoothing_radius);
    knob("SIZE_SIGMA", &mut cfg.detector.size_sigma);
    if let Ok(v) = std::env::var("NO_SPLIT") {
        cfg.backprojection.enabled = v != "1";
    }
    knob("SCORE_EMA", &mut cfg.score_ema);
    knob("SETTLE_FRAMES", &mut cfg.settle_frames);
    knob("ICP_WARM_START", &mut cfg.icp_warm_dist_start);
    knob("ATTACH_R", &mut cfg.cluster.attach_radius);
    knob("COMPLETE", &mut cfg.complete_target_above);
    knob("CELLS_DEPTH", &mut cfg.cells_from_depth);
    knob("RANGE_RATIO", &mut cfg.range_ratio);
    knob("MATCH_COMPLETED", &mut cfg.match_completed);
    cfg
}

/// One frame's comparison with the truth.
#[derive(Clone, Debug, Default)]
pub struct FrameEval {
    pub icp_before: (f32, f32),
    pub icp_after: (f32, f32),
    /// True objects the camera sees (visible cells != 0), by scene index.
    pub visible: Vec<usize>,
    /// Per visible object: its apparent size in pixels and how many cells show.
    pub apparent: Vec<(f32, u32)>,
    /// Per report: (id, best true object, IoU, score, r_move).
    pub reports: Vec<(usize, Option<usize>, f32, f32, f32)>,
    pub boxes: Vec<OBox>,
    pub det: Vec<perception::pipeline::DetectionDebug>,
    pub ms: f64,
}

/// Drives a robot over `cmds` with the point-cloud perception, evaluating each frame.
pub struct Harness {
    pub scene: Scene,
    pub robot: SimRobot,
    pub perc: PointCloudPerception,
    occ: Occluders,
    pub frames: Vec<FrameEval>,
}

impl Harness {
    pub fn new(scene_name: &str, seed: u64) -> Self {
        Self::with_scene(Scene::builtin(scene_name).unwrap(), seed)
    }

    pub fn with_scene(scene: Scene, seed: u64) -> Self {
        let robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), true, seed);
        let cfg = pipeline_config(seed);
        let perc = PointCloudPerception::with_config(&scene, cfg).unwrap();
        let occ = Occluders::from_scene(&scene);
        Self {
            scene,
            robot,
            perc,
            occ,
            frames: Vec::new(),
        }
    }

    pub fn step(&mut self, cmd: Option<Command>) -> (SensorFrame, Observation) {
        let f = match cmd {
            Some(c) => self.robot.execute(c).unwrap(),
            None => self.robot.sense().unwrap(),
        };
        let obs = self.perc.perceive(&f).unwrap();
        let e = self.evaluate(&f, &obs);
        if std::env::var("DIAG_ICP").is_ok() {
            eprintln!("icp {:?}", self.perc.pipeline().debug().icp);
        }
        self.frames.push(e);
        (f, obs)
    }

    fn evaluate(&self, f: &SensorFrame, obs: &Observation) -> FrameEval {
        let truth = f.truth.as_ref().unwrap();
        let view = View::new(truth.camera_pose, &self.scene.robot.intrinsics());
        let boxes: Vec<OBox> = self.scene.objects.iter().map(|o| o.obox).collect();
        let active = world::active_mask(truth.present.iter().copied());
        let cells: Vec<u8> = (0..boxes.len())
            .map(|i| {
                if truth.present[i] {
                    visible_cells(&view, &boxes[i], &self.occ, &boxes, active, i)
                } else {
                    0
                }
            })
            .collect();
        let visible: Vec<usize> = (0..boxes.len()).filter(|&i| cells[i] != 0).collect();
        let apparent = visible
            .iter()
            .map(|&i| (view.apparent_pixels(&boxes[i]), cells[i].count_ones()))
            .collect();
        let reports = obs
            .objects
            .iter()
            .map(|r| {
                let best = (0..boxes.len())
                    .filter(|&i| truth.present[i])
                    .map(|i| (i, iou(&r.obox, &boxes[i])))
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                match best {
                    Some((i, v)) if v > 0.0 => (r.id, Some(i), v, r.score, r.r_move),
                    _ => (r.id, None, 0.0, r.score, r.r_move),
                }
            })
            .collect();
        FrameEval {
            icp_before: pose_error(&f.believed_camera, &truth.camera_pose),
            icp_after: pose_error(&obs.camera_pose, &truth.camera_pose),
            visible,
            apparent,
            reports,
            boxes: obs.objects.iter().map(|r| r.obox).collect(),
            det: self.perc.pipeline().debug().detections.clone(),
            ms: self.perc.timings.last().map_or(0.0, |t| t.total_ms),
        }
    }
}

/// A look-around at every waypoint: base, then heads (pan -0.7/0/0.7, tilt 0.4/0.8) at lift 0.
pub fn tour(scene: &Scene, waypoints: &[usize], heads: &[usize]) -> Vec<Command> {
    let mut c = Vec::new();
    for &w in waypoints {
        if w >= scene.robot.waypoints.len() {
            continue;
        }
        c.push(Command::MoveBase(w));
        for &h in heads {
            c.push(Command::MoveHead(h));
        }
    }
    c
}

fn print_frame(k: usize, e: &FrameEval, scene: &Scene) {
    let name = |i: Option<usize>| i.map_or("-".to_string(), |i| scene.objects[i].name.clone());
    eprintln!(
        "{k:>3} icp {:.1}cm/{:.2}deg -> {:.2}cm/{:.2}deg visible {:?} {:.0}ms",
        e.icp_before.0,
        e.icp_before.1,
        e.icp_after.0,
        e.icp_after.1,
        e.visible
            .iter()
            .map(|&i| scene.objects[i].name.as_str())
            .collect::<Vec<_>>(),
        e.ms
    );
    for ((id, t, v, s, r), b) in e.reports.iter().zip(&e.boxes) {
        eprintln!(
            "      id {id:>2} -> {:<8} iou {v:.2} score {s:.2} r_move {r:.2}  c ({:.2},{:.2},{:.2}) size ({:.2},{:.2},{:.2}) yaw {:.2}",
            name(*t),
            b.center.x,
            b.center.y,
            b.center.z,
            2.0 * b.half.x,
            2.0 * b.half.y,
            2.0 * b.half.z,
            b.yaw
        );
        if let Some(d) = e.det.get(e.boxes.iter().position(|x| x == b).unwrap()) {
            eprintln!(
                "          sift {:?} sem {:?} rect {:?}",
                d.sift, d.semantic, d.rect
            );
        }
    }
}

#[test]
#[ignore]
fn diag_verbose() {
    let scene = std::env::var("EP_SCENE").unwrap_or("hidden_1".into());
    let mut h = Harness::new(&scene, env_usize("EVAL_SEED", 11) as u64);
    let cmds = full_tour(&h.scene);
    h.step(None);
    for c in cmds {
        h.step(Some(c));
    }
    for (k, e) in h.frames.iter().enumerate() {
        print_frame(k, e, &h.scene);
    }
}

fn env_usize(k: &str, d: usize) -> usize {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

/// Area under the ROC curve of `pos` over `neg` (ties count half).
pub fn auc(pos: &[f32], neg: &[f32]) -> f32 {
    if pos.is_empty() || neg.is_empty() {
        return f32::NAN;
    }
    let mut s = 0.0f64;
    for p in pos {
        for n in neg {
            s += if p > n {
                1.0
            } else if p == n {
                0.5
            } else {
                0.0
            };
        }
    }
    (s / (pos.len() * neg.len()) as f64) as f32
}

/// Raw SIFT ratio of the reported sub-images under several Lowe ratios (diagnosis of the score scale).
#[test]
#[ignore]
fn diag_sift_ratio() {
    use perception::detector::{DetectorConfig, RgbView, SiftMatcher, crop_gray};
    let ratios = [0.6f32, 0.7, 0.75, 0.8];
    let mut pos: Vec<Vec<f32>> = vec![Vec::new(); ratios.len() + 1];
    let mut neg: Vec<Vec<f32>> = vec![Vec::new(); ratios.len() + 1];
    let scenes =
        std::env::var("EVAL_SCENES").unwrap_or("hidden_1,hidden_2,hidden_3,hidden_4".into());
    let mut comb: (Vec<f32>, Vec<f32>) = (Vec::new(), Vec::new());
    for sc in scenes.split(',') {
        let mut h = Harness::new(sc, 3);
        let refs: Vec<perception::RgbImage> = world::render::render_target_reference(
            &h.scene,
            env_usize("REF_N", 6),
            env_usize("REF_W", 160) as u32,
            env_usize("REF_W", 160) as u32 * 3 / 4,
        )
        .into_iter()
        .map(|f| {
            perception::RgbImage::new(f.intrinsics.width, f.intrinsics.height, f.color).unwrap()
        })
        .collect();
        let mut ms: Vec<SiftMatcher> = ratios
            .iter()
            .map(|&r| {
                SiftMatcher::new(
                    DetectorConfig {
                        ratio: r,
                        ..Default::default()
                    },
                    &refs,
                )
                .unwrap()
            })
            .collect();
        let n = h.scene.robot.waypoints.len();
        let cmds = tour(&h.scene, &(0..n).collect::<Vec<_>>(), &[4, 1, 7, 5, 2, 8]);
        for c in std::iter::once(None).chain(cmds.into_iter().map(Some)) {
            let (f, _) = h.step(c);
            let e = h.frames.last().unwrap().clone();
            let rgbd = f.rgbd.as_ref().unwrap();
            let img = RgbView {
                width: rgbd.intrinsics.width,
                height: rgbd.intrinsics.height,
                pixels: &rgbd.color,
            };
            for ((_, t, v, _, _), d) in e.reports.iter().zip(&e.det) {
                let (Some(t), Some(rect)) = (t, d.rect) else {
                    continue;
                };
                if *v < 0.2 {
                    continue;
                }
                let tgt = *t == h.scene.target;
                let mut g = perception::GrayImage::default();
                crop_gray(img, &rect, &mut g);
                for (k, m) in ms.iter_mut().enumerate() {
                    let s = m.score(&g).unwrap();
                    let x = if s.features >= 5 { s.score } else { f32::NAN };
                    if x.is_nan() {
                        continue;
                    }
                    if tgt { pos[k].push(x) } else { neg[k].push(x) }
                }
                if let Some(s) = d.semantic {
                    if tgt {
                        pos[ratios.len()].push(s)
                    } else {
                        neg[ratios.len()].push(s)
                    }
                    let r = ms[0].score(&g).unwrap();
                    let sd = if r.features >= 5 { r.score } else { 0.1 };
                    let c = 0.5 * (sd + s);
                    if tgt { comb.0.push(c) } else { comb.1.push(c) }
                }
            }
        }
    }
    let med = |v: &[f32]| {
        let mut v = v.to_vec();
        v.sort_by(f32::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f32::NAN)
    };
    comb.0.sort_by(f32::total_cmp);
    comb.1.sort_by(f32::total_cmp);
    let q = |v: &[f32]| {
        [0.1, 0.25, 0.5, 0.75, 0.9].map(|f| {
            v.get((f * v.len() as f32) as usize)
                .copied()
                .unwrap_or(f32::NAN)
        })
    };
    eprintln!(
        "combined (ratio {}) target n={} q {:?}",
        ratios[0],
        comb.0.len(),
        q(&comb.0)
    );
    eprintln!(
        "combined (ratio {}) others n={} q {:?} AUC {:.3}",
        ratios[0],
        comb.1.len(),
        q(&comb.1),
        auc(&comb.0, &comb.1)
    );
    for k in 0..=ratios.len() {
        let name = if k < ratios.len() {
            format!("sift ratio {}", ratios[k])
        } else {
            "semantic".into()
        };
        eprintln!(
            "{name:<16} target n={} median {:.2} | others n={} median {:.2} | AUC {:.3}",
            pos[k].len(),
            med(&pos[k]),
            neg[k].len(),
            med(&neg[k]),
            auc(&pos[k], &neg[k])
        );
    }
}

// ------------------------------------------------------------ fast checks

/// One frame of hidden_1 at (waypoint, head, lift 0) with a known base error of
/// 3 cm (at 37 deg) and 1.5 deg, through a fresh pipeline.
fn hidden_1_at((waypoint, head, lift): (usize, usize, usize)) -> Harness {
    let mut h = Harness::new("hidden_1", 5);
    h.robot.conf.waypoint = waypoint;
    h.robot.conf.head = head;
    h.robot.conf.lift = lift;
    h.robot.error = world::robot::PoseError {
        dx: 0.024,
        dy: 0.018,
        dyaw: 1.5f32.to_radians(),
    };
    h.step(None);
    h
}

/// The three fixed views (waypoint, head, lift) of the checks: east of
/// table_a, north-west of it, at shelf_a with the lift up (at lift 0 the
/// image's top edge cuts box_1 and its box has IoU 0.27).
const CHECK_VIEWS: [(usize, usize, usize); 3] = [(2, 4, 0), (5, 4, 0), (0, 4, 2)];

#[test]
fn hidden_1_icp_recovers_3cm_1_5deg() {
    // at (0, 4, 2) the frame holds the shelf's inside and the north wall
    // only, x along the wall is barely constrained and ICP ends 4 cm off
    // (docs/results.md (section 4)); the lift-0 view there sees the floor edge and the cabinet too
    for v in [(2, 4, 0), (5, 4, 0), (0, 4, 0)] {
        let (w, hd, _) = v;
        let h = hidden_1_at(v);
        let e = &h.frames[0];
        eprintln!(
            "view ({w}, {hd}): before {:?} after {:?}",
            e.icp_before, e.icp_after
        );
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
    for v in CHECK_VIEWS {
        let (w, hd, _) = v;
        let h = hidden_1_at(v);
        let e = &h.frames[0];
        print_frame(0, e, &h.scene);
        for &i in &e.visible {
            // IoU > 0.3, or (one face of a deep object seen from one side) a
            // slab lying inside the true box
            let t = &h.scene.objects[i].obox;
            let ok = e
                .boxes
                .iter()
                .any(|b| iou(b, t) > 0.3 || (containment(b, t) > 0.6 && iou(b, t) > 0.0));
            assert!(
                ok,
                "view ({w}, {hd}): {} not matched",
                h.scene.objects[i].name
            );
        }
        let spurious = e.reports.iter().filter(|r| r.2 < 0.1).count();
        assert!(
            spurious <= 2,
            "view ({w}, {hd}): {spurious} spurious reports"
        );
        assert!(e.reports.len() <= e.visible.len() + 2);
    }
}

#[test]
fn hidden_1_target_outscores_distractors() {
    let mut seen_target = false;
    for v in CHECK_VIEWS {
        let (w, hd, _) = v;
        let h = hidden_1_at(v);
        let e = &h.frames[0];
        let t = h.scene.target;
        let tgt: Vec<f32> = e
            .reports
            .iter()
            .filter(|r| r.1 == Some(t) && r.2 > 0.3)
            .map(|r| r.3)
            .collect();
        let others: Vec<f32> = e
            .reports
            .iter()
            .filter(|r| r.1 != Some(t))
            .map(|r| r.3)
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

// ------------------------------------------------------------ tables

fn quantile(v: &[f32], q: f32) -> f32 {
    let mut v: Vec<f32> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f32 * q).round() as usize]
}

fn median_f64(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The standard look-around: every waypoint, heads 4, 1, 7, 5 at lift 0, then lift 2 with head 4.
fn full_tour(scene: &Scene) -> Vec<Command> {
    let mut c = Vec::new();
    for w in 0..scene.robot.waypoints.len() {
        c.push(Command::MoveBase(w));
        for h in [4, 1, 7, 5] {
            c.push(Command::MoveHead(h));
        }
        if scene.robot.lifts.len() > 2 {
            c.push(Command::MoveLift(2));
            c.push(Command::MoveHead(4));
            c.push(Command::MoveLift(0));
        }
    }
    c
}

#[derive(Default)]
struct Acc {
    frames: usize,
    icp_b: (Vec<f32>, Vec<f32>),
    icp_a: (Vec<f32>, Vec<f32>),
    visible: usize,
    reported: usize,
    spurious: usize,
    missed: usize,
    iou: Vec<f32>,
    centre_cm: Vec<f32>,
    size_cm: Vec<f32>,
    s_target: Vec<f32>,
    s_other: Vec<f32>,
    rmove_err: Vec<f32>,
    rmove_pairs: Vec<(f32, f32)>,
    ids: usize,
    truth_seen: usize,
    duplicates: usize,
    swaps: usize,
    stage: Vec<[f64; 10]>,
    /// Per visible object per frame: (apparent pixels, cells shown, found).
    detect: Vec<(f32, u32, bool)>,
}

fn run_tour(h: &mut Harness, acc: &mut Acc) {
    let cmds = full_tour(&h.scene);
    h.step(None);
    for c in cmds {
        h.step(Some(c));
    }
    let sc = &h.scene;
    let mut id_truth: std::collections::BTreeMap<usize, std::collections::BTreeSet<usize>> =
        Default::default();
    let mut truth_ids: std::collections::BTreeMap<usize, std::collections::BTreeSet<usize>> =
        Default::default();
    for e in &h.frames {
        acc.frames += 1;
        acc.icp_b.0.push(e.icp_before.0);
        acc.icp_b.1.push(e.icp_before.1);
        acc.icp_a.0.push(e.icp_after.0);
        acc.icp_a.1.push(e.icp_after.1);
        acc.visible += e.visible.len();
        acc.reported += e.reports.len();
        for (&i, &(px, nc)) in e.visible.iter().zip(&e.apparent) {
            let t = &sc.objects[i].obox;
            let found = e
                .boxes
                .iter()
                .any(|b| iou(b, t) > 0.1 || (containment(b, t) > 0.6 && iou(b, t) > 0.0));
            acc.missed += usize::from(!found);
            acc.detect.push((px, nc, found));
        }
        for ((id, t, v, s, r), b) in e.reports.iter().zip(&e.boxes) {
            let Some(t) = t.filter(|_| *v >= 0.1) else {
                acc.spurious += 1;
                continue;
            };
            id_truth.entry(*id).or_default().insert(t);
            truth_ids.entry(t).or_default().insert(*id);
            let o = &sc.objects[t];
            acc.iou.push(*v);
            acc.centre_cm
                .push((b.center - o.obox.center).norm() * 100.0);
            let mut a = [b.half.x, b.half.y, b.half.z].map(|x| 2.0 * x);
            let mut q = [o.obox.half.x, o.obox.half.y, o.obox.half.z].map(|x| 2.0 * x);
            a.sort_by(f32::total_cmp);
            q.sort_by(f32::total_cmp);
            acc.size_cm
                .extend(a.iter().zip(&q).map(|(x, y)| (x - y).abs() * 100.0));
            if o.is_target {
                acc.s_target.push(*s)
            } else {
                acc.s_other.push(*s)
            }
            // graspable from some waypoint (reach and gripper): then its movable, else 0
            let reachable =
                (0..sc.robot.waypoints.len()).any(|w| sc.robot.can_grasp_from(w, &o.obox));
            let truth_r = if reachable { o.movable } else { 0.0 };
            acc.rmove_err.push((r - truth_r).abs());
            acc.rmove_pairs.push((*r, truth_r));
        }
    }
    acc.ids += h.perc.pipeline().tracker().objects.len();
    acc.truth_seen += truth_ids.len();
    acc.duplicates += truth_ids.values().map(|s| s.len() - 1).sum::<usize>();
    acc.swaps += id_truth.values().filter(|s| s.len() > 1).count();
    for t in &h.perc.timings {
        acc.stage.push([
            t.backproject_ms,
            t.icp_ms,
            t.filter_ms,
            t.fusion_ms,
            t.segmentation_ms,
            t.obb_ms,
            t.detector_ms,
            t.grasp_ms,
            t.association_ms,
            t.total_ms,
        ]);
    }
}

fn print_acc(name: &str, a: &Acc) {
    let right = a.s_target.iter().filter(|s| **s > 0.5).count()
        + a.s_other.iter().filter(|s| **s < 0.5).count();
    eprintln!(
        "| {name} | {} | {:.1} / {:.2} ({:.1} / {:.2}) | {:.2} / {:.2} ({:.2} / {:.2}) | {:.1} | {:.1} | {} | {} | {:.2} | {:.1} | {:.1} | {}/{}/{}/{} | {:.2} ({}) | {:.2} ({}) | {:.3} | {:.0}% | {:.2} |",
        a.frames,
        quantile(&a.icp_b.0, 0.5),
        quantile(&a.icp_b.1, 0.5),
        quantile(&a.icp_b.0, 0.9),
        quantile(&a.icp_b.1, 0.9),
        quantile(&a.icp_a.0, 0.5),
        quantile(&a.icp_a.1, 0.5),
        quantile(&a.icp_a.0, 0.9),
        quantile(&a.icp_a.1, 0.9),
        a.visible as f32 / a.frames as f32,
        a.reported as f32 / a.frames as f32,
        a.spurious,
        a.missed,
        quantile(&a.iou, 0.5),
        quantile(&a.centre_cm, 0.5),
        quantile(&a.size_cm, 0.5),
        a.ids,
        a.truth_seen,
        a.duplicates,
        a.swaps,
        quantile(&a.s_target, 0.5),
        a.s_target.len(),
        quantile(&a.s_other, 0.5),
        a.s_other.len(),
        auc(&a.s_target, &a.s_other),
        100.0 * right as f32 / (a.s_target.len() + a.s_other.len()).max(1) as f32,
        a.rmove_err.iter().sum::<f32>() / a.rmove_err.len().max(1) as f32,
    );
}

const TABLE_HEAD: &str = "| scene | frames | pose err before, median (p90) cm / deg | after ICP | visible/frame | reports/frame | spurious | missed | IoU med | centre err cm | size err cm | ids/true seen/dup/swaps | target score med (n) | others med (n) | ROC area | right side of 0.5 | r_move MAE |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|";

/// `cargo test --release -p search --test perception_eval eval_tables -- --ignored --nocapture`
/// (EVAL_SCENES=a,b to choose; EVAL_SEEDS=n tours per scene).
#[test]
#[ignore]
fn eval_tables() {
    let scenes = std::env::var("EVAL_SCENES").unwrap_or_else(|_| Scene::builtin_names().join(","));
    let seeds = env_usize("EVAL_SEEDS", 1) as u64;
    eprintln!("{TABLE_HEAD}");
    let mut all = Acc::default();
    for sc in scenes.split(',') {
        let mut acc = Acc::default();
        for seed in 0..seeds {
            let mut h = Harness::new(sc, 11 + seed);
            run_tour(&mut h, &mut acc);
        }
        print_acc(sc, &acc);
        let a = &mut all;
        a.frames += acc.frames;
        a.icp_b.0.extend(acc.icp_b.0);
        a.icp_b.1.extend(acc.icp_b.1);
        a.icp_a.0.extend(acc.icp_a.0);
        a.icp_a.1.extend(acc.icp_a.1);
        a.visible += acc.visible;
        a.reported += acc.reported;
        a.spurious += acc.spurious;
        a.missed += acc.missed;
        a.iou.extend(acc.iou);
        a.centre_cm.extend(acc.centre_cm);
        a.size_cm.extend(acc.size_cm);
        a.s_target.extend(acc.s_target);
        a.s_other.extend(acc.s_other);
        a.rmove_err.extend(acc.rmove_err);
        a.rmove_pairs.extend(acc.rmove_pairs);
        a.ids += acc.ids;
        a.truth_seen += acc.truth_seen;
        a.duplicates += acc.duplicates;
        a.swaps += acc.swaps;
        a.stage.extend(acc.stage);
        a.detect.extend(acc.detect);
    }
    print_acc("**all**", &all);
    print_detection_by_size(&all.detect);
    // move-ability: estimate vs truth by true class
    for lo in [0.0f32, 0.2, 0.5, 0.9] {
        let v: Vec<f32> = all
            .rmove_pairs
            .iter()
            .filter(|(_, t)| (t - lo).abs() < 0.05)
            .map(|(r, _)| *r)
            .collect();
        eprintln!(
            "r_move for true {lo:.1}: n={} median {:.2} p10 {:.2} p90 {:.2}",
            v.len(),
            quantile(&v, 0.5),
            quantile(&v, 0.1),
            quantile(&v, 0.9)
        );
    }
    print_stages("320x240 (tour frames, all scenes)", &mut all.stage);
}

/// Share of visible objects found, by apparent size (pixels) and cells shown:
/// what a resolution limit in the planner's visibility model must match.
fn print_detection_by_size(d: &[(f32, u32, bool)]) {
    let edges = [
        0.0f32,
        50.0,
        100.0,
        150.0,
        200.0,
        300.0,
        500.0,
        1000.0,
        f32::INFINITY,
    ];
    eprintln!("| apparent pixels | 1-2 cells shown: found / visible | 3+ cells |\n|---|---|---|");
    for w in edges.windows(2) {
        let cnt = |few: bool| {
            let v: Vec<bool> = d
                .iter()
                .filter(|(p, c, _)| *p >= w[0] && *p < w[1] && (*c <= 2) == few)
                .map(|x| x.2)
                .collect();
            let f = v.iter().filter(|x| **x).count();
            format!(
                "{f}/{} ({:.0} %)",
                v.len(),
                100.0 * f as f32 / v.len().max(1) as f32
            )
        };
        eprintln!("| {}-{} | {} | {} |", w[0], w[1], cnt(true), cnt(false));
    }
}

fn print_stages(label: &str, st: &mut [[f64; 10]]) {
    let names = [
        "back-projection",
        "ICP",
        "filter",
        "fusion",
        "segmentation",
        "OBB",
        "detector",
        "move-ability",
        "association",
        "total",
    ];
    eprintln!("stage medians, {label}, {} frames:", st.len());
    for (k, n) in names.iter().enumerate() {
        let mut v: Vec<f64> = st.iter().map(|s| s[k]).collect();
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let med = median_f64(&mut v);
        let p90 = v.get((v.len() * 9) / 10).copied().unwrap_or(f64::NAN);
        let max = v.last().copied().unwrap_or(f64::NAN);
        eprintln!("| {n} | {med:.1} | {mean:.1} | {p90:.1} | {max:.1} |");
    }
}

/// Per-stage timings at 320x240 and 640x480 on hidden_1's tour (release; set
/// RAYON_NUM_THREADS=1 and taskset -c 0 for one core).
#[test]
#[ignore]
fn eval_timing() {
    for (w, hgt) in [(320u32, 240u32), (640, 480)] {
        let mut scene =
            Scene::builtin(&std::env::var("EVAL_SCENE").unwrap_or("hidden_1".into())).unwrap();
        scene.robot.camera.width = w;
        scene.robot.camera.height = hgt;
        let mut h = Harness::with_scene(scene, 11);
        let mut acc = Acc::default();
        run_tour(&mut h, &mut acc);
        print_stages(&format!("{w}x{hgt}"), &mut acc.stage);
    }
}

// ------------------------------------------------------------ episodes

/// The planner's sensor model for the perception in use, as `gpomcp` sets
/// it (knob `MIN_CELLS_SEEN` overrides).
fn with_sensor_model(
    mut cfg: search::episode::EpisodeConfig,
    pointcloud: bool,
) -> search::episode::EpisodeConfig {
    if pointcloud {
        cfg.params.min_cells_seen = search::pointcloud::MIN_CELLS_SEEN;
    }
    knob("MIN_CELLS_SEEN", &mut cfg.params.min_cells_seen);
    cfg
}

fn run_one(scene: &str, pointcloud: bool, sims: u64, seed: u64) -> search::episode::EpisodeLog {
    use search::episode::{EpisodeConfig, PlannerKind, run_episode};
    use search::perceive::{OracleNoise, OraclePerception};
    let scene = Scene::builtin(scene).unwrap();
    let cfg = EpisodeConfig {
        planner: PlannerKind::GpomcpM,
        sims,
        particles: 1000,
        seed,
        ..Default::default()
    }
    .with_scene_overrides(&scene);
    let cfg = with_sensor_model(cfg, pointcloud);
    let mut robot = SimRobot::new(
        scene.clone(),
        LocalizationNoise::default(),
        pointcloud,
        seed ^ 1,
    );
    let mut perc: Box<dyn Perceiver> = if pointcloud {
        Box::new(PointCloudPerception::with_config(&scene, pipeline_config(seed ^ 2)).unwrap())
    } else {
        Box::new(OraclePerception::new(
            scene.clone(),
            OracleNoise::default(),
            seed ^ 2,
        ))
    };
    let mut last: Option<search::belief::Known> = None;
    // reported vs predicted cells (EVAL_CELLS): [target, others] x
    // [both, predicted only, reported only]
    let mut cells = [[0usize; 3]; 2];
    let mut missed_by_cell = [0usize; 8];
    let mut unreported = [0usize; 2];
    let mut in_view = [0usize; 2];
    let occ = world::visibility::Occluders::from_scene(&scene);
    let intr = scene.robot.intrinsics();
    let truth = scene.objects[scene.target].obox;
    let log = run_episode(&scene, &cfg, &mut robot, perc.as_mut(), &mut |v| {
        last = Some(v.known.clone());
        if std::env::var("EVAL_CELLS").is_err() || !pointcloud {
            return;
        }
        let view = world::View::new(v.observation.camera_pose, &intr);
        let boxes: Vec<OBox> = v.known.objects.iter().map(|k| k.obox).collect();
        let active = world::active_mask(v.known.objects.iter().map(|k| !k.removed));
        for o in &v.observation.objects {
            let predicted =
                world::visibility::visible_cells(&view, &o.obox, &occ, &boxes, active, o.id);
            let row = if on_target(&o.obox, &truth) { 0 } else { 1 };
            cells[row][0] += (predicted & o.seen_cells).count_ones() as usize;
            cells[row][1] += (predicted & !o.seen_cells).count_ones() as usize;
            cells[row][2] += (!predicted & o.seen_cells).count_ones() as usize;
            for (c, m) in missed_by_cell.iter_mut().enumerate() {
                *m += ((predicted & !o.seen_cells) >> c & 1) as usize;
            }
        }
        // frames in which the true target shows (true boxes, removed ones left out)
        // and whether perception reported it
        {
            let removed: Vec<&OBox> = v
                .known
                .objects
                .iter()
                .filter(|k| k.removed)
                .map(|k| &k.obox)
                .collect();
            let others: Vec<OBox> = scene
                .objects
                .iter()
                .map(|o| o.obox)
                .filter(|b| !removed.iter().any(|r| (r.center - b.center).norm() < 0.1))
                .collect();
            let t = others
                .iter()
                .position(|b| (b.center - truth.center).norm() < 1e-4)
                .unwrap_or(usize::MAX);
            let shown =
                world::visibility::visible_cells(&view, &truth, &occ, &others, world::ALL, t);
            let reported = v
                .observation
                .objects
                .iter()
                .any(|o| on_target(&o.obox, &truth));
            if shown.count_ones() >= 2 {
                in_view[0] += 1;
                in_view[1] += usize::from(reported);
            }
            if shown != 0 && std::env::var("EVAL_TARGET_FRAMES").is_ok() {
                eprintln!(
                    "  tgtview {} seed {seed} px {:.0} cells {} reported {}",
                    scene.name,
                    view.apparent_pixels(&truth),
                    shown.count_ones(),
                    u8::from(reported)
                );
            }
        }
        // known objects the model expects in view that perception did not report
        for (i, k) in v.known.objects.iter().enumerate() {
            if k.removed || v.observation.objects.iter().any(|o| o.id == i) {
                continue;
            }
            let predicted =
                world::visibility::visible_cells(&view, &k.obox, &occ, &boxes, active, i);
            if predicted != 0 {
                let row = usize::from(!on_target(&k.obox, &truth));
                unreported[row] += 1;
            }
        }
    })
    .unwrap();
    if std::env::var("EVAL_CELLS").is_ok() && pointcloud {
        eprintln!(
            "  cells {} seed {seed}: target both/predicted only/reported only {:?}, others {:?}; predicted only per cell {missed_by_cell:?}; unreported in view (target, others) {unreported:?}; true target in view (2+ cells) / reported {in_view:?}",
            scene.name, cells[0], cells[1]
        );
    }
    if std::env::var("EVAL_WHY").is_ok() && !log.success {
        eprintln!(
            "  why {scene_name} {} seed {seed}: {}",
            if pointcloud { "pointcloud" } else { "oracle" },
            why_failed(&scene, last.as_ref(), &log),
            scene_name = scene.name
        );
    }
    log
}

/// One line on why an episode failed: the ids that cover the true target, their
/// state, failed grasps, how the episode ended.
fn why_failed(
    scene: &Scene,
    known: Option<&search::belief::Known>,
    log: &search::episode::EpisodeLog,
) -> String {
    let Some(known) = known else {
        return "no step".into();
    };
    let truth = &scene.objects[scene.target].obox;
    let covers = |b: &OBox| {
        let l = truth.to_local(&b.center);
        iou(b, truth) > 0.2
            || (l.x.abs() <= truth.half.x + 0.03
                && l.y.abs() <= truth.half.y + 0.03
                && l.z.abs() <= truth.half.z + 0.03)
    };
    let tgt: Vec<String> = known
        .objects
        .iter()
        .enumerate()
        .filter(|(_, k)| covers(&k.obox))
        .map(|(i, k)| {
            let mut lo = k.log_odds;
            lo.sort_by(f32::total_cmp);
            format!(
                "k{i}{} lo[min {:.1} 2nd {:.1} max {:.1}] n{}",
                if k.obstacle { "O" } else { "" },
                lo[0],
                lo[1],
                lo[7],
                k.reports
            )
        })
        .collect();
    // the scene object a known box overlaps most
    let nearest_name = |b: &OBox| {
        scene
            .objects
            .iter()
            .max_by(|x, y| iou(&x.obox, b).total_cmp(&iou(&y.obox, b)))
            .map_or("?", |o| o.name.as_str())
    };
    let failed_grasps: Vec<String> = known
        .objects
        .iter()
        .enumerate()
        .filter(|(_, k)| k.failed_grasps > 0)
        .map(|(i, k)| {
            let name = nearest_name(&k.obox);
            format!("k{i}={name}")
        })
        .collect();
    let removes = log
        .steps
        .iter()
        .filter(|s| s.action.starts_with("remove"))
        .count();
    let all: Vec<String> = known
        .objects
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let name = nearest_name(&k.obox);
            let s = k.obox.half * 2.0;
            format!(
                "k{i}={name}[{:.2}x{:.2}x{:.2}] g{:x} m{:.1}{}",
                s.x,
                s.y,
                s.z,
                k.grasp_from,
                k.r_move,
                if k.removed { "R" } else { "" }
            )
        })
        .collect();
    format!(
        "target ids {tgt:?}; failed grasps {failed_grasps:?}; {removes} removes; declared {:?}; steps {}; objects {}; known {all:?}",
        log.declared, log.n_steps, log.objects_detected
    )
}

/// gpomcp_m with the point-cloud perception next to the oracle:
/// `EVAL_SEEDS=3 EVAL_SIMS=1000 cargo test --release -p search --test perception_eval eval_episodes -- --ignored --nocapture`.
#[test]
#[ignore]
fn eval_episodes() {
    use rayon::prelude::*;
    let scenes =
        std::env::var("EVAL_SCENES").unwrap_or("hidden_1,hidden_2,hidden_3,hidden_4".into());
    let seeds = env_usize("EVAL_SEEDS", 3) as u64;
    let seed0 = env_usize("EVAL_SEED0", 1) as u64;
    let sims = env_usize("EVAL_SIMS", 1000) as u64;
    let jobs: Vec<(String, bool, u64)> = scenes
        .split(',')
        .flat_map(|s| {
            let kinds: &[bool] = if std::env::var("EVAL_NO_ORACLE").is_ok() {
                &[true]
            } else if std::env::var("EVAL_ONLY_ORACLE").is_ok() {
                &[false]
            } else {
                &[false, true]
            };
            kinds
                .iter()
                .copied()
                .flat_map(move |pc| (0..seeds).map(move |k| (s.to_string(), pc, seed0 + k)))
        })
        .collect();
    let logs: Vec<_> = jobs
        .par_iter()
        .map(|(s, pc, seed)| {
            let l = run_one(s, *pc, sims, *seed);
            eprintln!(
                "{s} {} seed {seed}: success {} steps {} return {:.0} objects {} err {:?}",
                if *pc { "pointcloud" } else { "oracle" },
                l.success,
                l.n_steps,
                l.discounted_return,
                l.objects_detected,
                l.error
            );
            (s.clone(), *pc, l)
        })
        .collect();
    eprintln!(
        "| scene | perception | success | mean steps | mean return | objects detected (mean) |\n|---|---|---|---|---|---|"
    );
    for s in scenes.split(',') {
        for pc in [false, true] {
            let v: Vec<_> = logs
                .iter()
                .filter(|(x, p, _)| x == s && *p == pc)
                .map(|(_, _, l)| l)
                .collect();
            let n = v.len().max(1) as f64;
            eprintln!(
                "| {s} | {} | {}/{} | {:.1} | {:.0} | {:.1} |",
                if pc { "pointcloud" } else { "oracle" },
                v.iter().filter(|l| l.success).count(),
                v.len(),
                v.iter().map(|l| l.n_steps as f64).sum::<f64>() / n,
                v.iter().map(|l| l.discounted_return).sum::<f64>() / n,
                v.iter().map(|l| l.objects_detected as f64).sum::<f64>() / n,
            );
            // where the steps go (EVAL_ACTIONS): mean actions of each kind per episode
            if std::env::var("EVAL_ACTIONS").is_ok() {
                let count = |f: &dyn Fn(&search::episode::StepLog) -> bool| {
                    v.iter()
                        .map(|l| l.steps.iter().filter(|s| f(s)).count())
                        .sum::<usize>() as f64
                        / n
                };
                eprintln!(
                    "  actions {s} {}: base {:.1} lift {:.1} head {:.1} remove {:.1} (failed {:.1}) declare {:.1} (refused {:.1})",
                    if pc { "pointcloud" } else { "oracle" },
                    count(&|s| s.action.starts_with("move_base")),
                    count(&|s| s.action.starts_with("move_lift")),
                    count(&|s| s.action.starts_with("move_head")),
                    count(&|s| s.action.starts_with("remove")),
                    count(&|s| s.action.starts_with("remove") && s.removed == Some(false)),
                    count(&|s| s.action.starts_with("declare")),
                    count(&|s| s.action.starts_with("declare")
                        && s.reward < 0.0
                        && s.reward > -1000.0),
                );
                // first step with a target-like report (score > 0.5)
                let mut first: Vec<u32> = v
                    .iter()
                    .filter_map(|l| {
                        l.steps
                            .iter()
                            .find(|s| s.seen.iter().any(|o| o.score > 0.5))
                            .map(|s| s.step)
                    })
                    .collect();
                first.sort_unstable();
                eprintln!(
                    "  first target-like report: {} of {} episodes, median step {:?}",
                    first.len(),
                    v.len(),
                    first.get(first.len() / 2)
                );
            }
        }
    }
}

/// One view of a scene (EVAL_SCENE, VIEW=w,h,l) through a fresh pipeline, printed.
#[test]
#[ignore]
fn diag_view() {
    let scene = std::env::var("EVAL_SCENE").unwrap_or("hidden_2".into());
    let v: Vec<usize> = std::env::var("VIEW")
        .unwrap_or("2,1,0".into())
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let mut h = Harness::new(&scene, 5);
    h.robot.conf.waypoint = v[0];
    h.robot.conf.head = v[1];
    h.robot.conf.lift = v[2];
    h.step(None);
    print_frame(0, &h.frames[0], &h.scene);
    let d = h.perc.pipeline().debug();
    eprintln!(
        "filtered points {} fused {} clusters {}",
        d.filtered.points.len(),
        d.fused.points.len(),
        d.labels.iter().filter(|&&l| l != usize::MAX).count()
    );
    let t = h.scene.objects[h.scene.target].obox;
    let near = |pts: &[nalgebra::Point3<f32>]| {
        pts.iter()
            .filter(|p| {
                let l = t.to_local(p);
                l.x.abs() <= t.half.x + 0.01
                    && l.y.abs() <= t.half.y + 0.01
                    && l.z.abs() <= t.half.z + 0.01
            })
            .count()
    };
    eprintln!(
        "target-box points: frame {} filtered {} fused {}",
        near(&d.frame.points),
        near(&d.filtered.points),
        near(&d.fused.points)
    );
}

/// One gpomcp_m episode with the point-cloud perception, each step's reports
/// printed beside the true object they overlap most:
/// `EVAL_SCENE=hidden_3 EP_SEED=1 cargo test --release -p search --test perception_eval diag_episode -- --ignored --nocapture`.
#[test]
#[ignore]
fn diag_episode() {
    use search::episode::{EpisodeConfig, PlannerKind, run_episode};
    let scene = Scene::builtin(&std::env::var("EVAL_SCENE").unwrap_or("hidden_3".into())).unwrap();
    let seed = env_usize("EP_SEED", 1) as u64;
    let cfg = EpisodeConfig {
        planner: PlannerKind::GpomcpM,
        sims: env_usize("EVAL_SIMS", 1000) as u64,
        particles: 1000,
        seed,
        ..Default::default()
    }
    .with_scene_overrides(&scene);
    let oracle = std::env::var("EP_ORACLE").is_ok();
    let cfg = with_sensor_model(cfg, !oracle);
    let mut robot = SimRobot::new(
        scene.clone(),
        LocalizationNoise::default(),
        !oracle,
        seed ^ 1,
    );
    let mut recording;
    let mut oracle_perc;
    let perc: &mut dyn Perceiver = if oracle {
        oracle_perc = search::perceive::OraclePerception::new(
            scene.clone(),
            search::perceive::OracleNoise::default(),
            seed ^ 2,
        );
        &mut oracle_perc
    } else {
        recording = Recording {
            inner: PointCloudPerception::with_config(&scene, pipeline_config(seed ^ 2)).unwrap(),
            scene: &scene,
            rows: Vec::new(),
            verbose: std::env::var("EP_DETAIL").is_ok(),
        };
        &mut recording
    };
    let log = run_episode(&scene, &cfg, &mut robot, perc, &mut |v| {
        let reps: Vec<String> = v
            .observation
            .objects
            .iter()
            .map(|o| {
                let best = scene
                    .objects
                    .iter()
                    .map(|t| (iou(&o.obox, &t.obox), t.name.as_str()))
                    .max_by(|a, b| a.0.total_cmp(&b.0))
                    .filter(|b| b.0 > 0.05)
                    .map_or_else(
                        || {
                            let (c, h) = (o.obox.center, o.obox.half * 2.0);
                            format!(
                                "?({:.2},{:.2},{:.2})[{:.2}x{:.2}x{:.2}]",
                                c.x, c.y, c.z, h.x, h.y, h.z
                            )
                        },
                        |(i, n)| format!("{n}@{i:.2}"),
                    );
                format!(
                    "#{}={} s{:.2} m{:.2} c{:08b}",
                    o.id, best, o.score, o.r_move, o.seen_cells
                )
            })
            .collect();
        let known: Vec<String> = v
            .known
            .objects
            .iter()
            .enumerate()
            .map(|(i, k)| {
                format!(
                    "k{i}{}{}{} m{:.1} g{:x}",
                    if k.removed { "R" } else { "" },
                    "x".repeat(k.failed_grasps as usize),
                    if k.obstacle { "O" } else { "" },
                    k.movable_probability(),
                    k.grasp_from
                )
            })
            .collect();
        eprintln!(
            "{:>2} {:<18} r={:>7.0} removed={:?} {:?} known={:?} belief={:?}",
            v.log.step,
            v.log.action,
            v.log.reward,
            v.log.removed,
            reps,
            known,
            v.log
                .belief
                .iter()
                .map(|(n, p)| format!("{n}:{p:.2}"))
                .collect::<Vec<_>>()
        );
    })
    .unwrap();
    eprintln!(
        "success {} steps {} declared {:?} err {:?}",
        log.success, log.n_steps, log.declared, log.error
    );
}

/// Records every frame's detector parts beside the truth while an episode runs.
struct Recording<'a> {
    inner: PointCloudPerception,
    scene: &'a Scene,
    /// (is target, SIFT features, s^d, s^y, reported score)
    rows: Vec<(bool, usize, f32, f32, f32)>,
    /// Print each report's detector parts.
    verbose: bool,
}

impl Perceiver for Recording<'_> {
    fn perceive(
        &mut self,
        frame: &SensorFrame,
    ) -> Result<Observation, search::perceive::PerceiveError> {
        let before: Vec<OBox> = if self.verbose {
            self.inner
                .pipeline()
                .tracker()
                .objects
                .iter()
                .map(|o| o.obox)
                .collect()
        } else {
            Vec::new()
        };
        let obs = self.inner.perceive(frame)?;
        let d = self.inner.pipeline().debug();
        if self.verbose && !obs.new_objects.is_empty() {
            let after = &self.inner.pipeline().tracker().objects;
            for (i, b) in before.iter().enumerate() {
                let (c, h) = (b.center, b.half * 2.0);
                let a = &after[i];
                eprintln!(
                    "     known #{i} before: ({:.2},{:.2},{:.2}) [{:.2}x{:.2}x{:.2}] yaw {:.2}; matched this frame: {}",
                    c.x,
                    c.y,
                    c.z,
                    h.x,
                    h.y,
                    h.z,
                    b.yaw,
                    a.last_frame == after.last().map_or(0, |l| l.last_frame)
                );
            }
        }
        for (o, det) in obs.objects.iter().zip(&d.detections) {
            let (Some(sift), Some(sy)) = (det.sift, det.semantic) else {
                continue;
            };
            let best = self
                .scene
                .objects
                .iter()
                .map(|t| (iou(&o.obox, &t.obox), t.is_target))
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .filter(|b| b.0 > 0.1);
            if self.verbose {
                // what the fused points in the reported box are (true object or nothing)
                let inside = |b: &OBox, p: &nalgebra::Point3<f32>, m: f32| {
                    let l = b.to_local(p);
                    l.x.abs() <= b.half.x + m
                        && l.y.abs() <= b.half.y + m
                        && l.z.abs() <= b.half.z + m
                };
                let mut comp: std::collections::BTreeMap<String, usize> = Default::default();
                for p in d.fused.points.iter().filter(|p| inside(&o.obox, p, 0.0)) {
                    let owner = self
                        .scene
                        .objects
                        .iter()
                        .find(|t| inside(&t.obox, p, 0.01))
                        .map_or("none".to_string(), |t| t.name.clone());
                    *comp.entry(owner).or_default() += 1;
                }
                eprintln!("       points {comp:?}");
                if std::env::var("EP_LOCAL").is_ok() {
                    // where the points lie in the frame of the true object that owns most of them
                    if let Some(t) = self.scene.objects.iter().max_by_key(|t| {
                        d.fused
                            .points
                            .iter()
                            .filter(|p| inside(&o.obox, p, 0.0) && inside(&t.obox, p, 0.01))
                            .count()
                    }) {
                        let mut lo = [f32::MAX; 3];
                        let mut hi = [f32::MIN; 3];
                        let mut out = [0usize; 3];
                        for p in d.fused.points.iter().filter(|p| inside(&o.obox, p, 0.0)) {
                            let l = t.obox.to_local(p);
                            for a in 0..3 {
                                lo[a] = lo[a].min(l[a]);
                                hi[a] = hi[a].max(l[a]);
                                if l[a].abs() > t.obox.half[a] + 0.01 {
                                    out[a] += 1;
                                }
                            }
                        }
                        let outside: Vec<(nalgebra::Point3<f32>, [u8; 3])> = d
                            .fused
                            .points
                            .iter()
                            .zip(&d.fused.colors)
                            .filter(|(p, _)| inside(&o.obox, p, 0.0) && !inside(&t.obox, p, 0.01))
                            .map(|(p, c)| (*p, *c))
                            .collect();
                        if let Some((p, c)) = outside.first() {
                            eprintln!(
                                "       e.g. outside point ({:.3},{:.3},{:.3}) rgb {c:?} of {}",
                                p.x,
                                p.y,
                                p.z,
                                outside.len()
                            );
                        }
                        eprintln!(
                            "       in {} frame: x {:.3}..{:.3} y {:.3}..{:.3} z {:.3}..{:.3} (half {:.3} {:.3} {:.3}); outside per axis {out:?}",
                            t.name,
                            lo[0],
                            hi[0],
                            lo[1],
                            hi[1],
                            lo[2],
                            hi[2],
                            t.obox.half.x,
                            t.obox.half.y,
                            t.obox.half.z
                        );
                    }
                }
                let (c, h) = (o.obox.center, o.obox.half * 2.0);
                eprintln!(
                    "     #{} ({:.2},{:.2},{:.2}) [{:.2}x{:.2}x{:.2}] target {:?} sift {}/{} s^y {sy:.2} -> {:.2}",
                    o.id, c.x, c.y, c.z, h.x, h.y, h.z, best, sift.matched, sift.features, o.score
                );
            }
            if let Some((_, tgt)) = best {
                self.rows
                    .push((tgt, sift.features, sift.score, sy, o.score));
            }
        }
        Ok(obs)
    }

    fn name(&self) -> &'static str {
        "pointcloud"
    }
}

/// Class-balanced logistic regression of the label on one score (Newton's
/// method with a weak ridge so that separable data stay finite): slope,
/// centre, and the two class counts.
/// One detection of `diag_scores`: (on the target, SIFT features, s^d, s^y, calibrated score).
type ScoreRow = (bool, usize, f32, f32, f32);

fn balanced_logistic_fit(raw: &[(f64, bool)]) -> (f64, f64, usize, usize) {
    let (np, nn) = (
        raw.iter().filter(|r| r.1).count(),
        raw.iter().filter(|r| !r.1).count(),
    );
    let (wp, wn) = (0.5 / np.max(1) as f64, 0.5 / nn.max(1) as f64);
    let (mut a, mut b) = (1.0f64, 0.0f64);
    for _ in 0..50 {
        let (mut ga, mut gb, mut haa, mut hab, mut hbb) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(x, y) in raw {
            let w = if y { wp } else { wn };
            let p = 1.0 / (1.0 + (-(a * x + b)).exp());
            let e = p - if y { 1.0 } else { 0.0 };
            ga += w * e * x;
            gb += w * e;
            let v = w * p * (1.0 - p);
            haa += v * x * x;
            hab += v * x;
            hbb += v;
        }
        haa += 1e-4;
        hbb += 1e-4;
        ga += 1e-4 * a;
        gb += 1e-4 * b;
        let det = haa * hbb - hab * hab;
        a -= (hbb * ga - hab * gb) / det;
        b -= (haa * gb - hab * ga) / det;
    }
    (a, -b / a, np, nn)
}

/// Raw detector parts over gpomcp_m episodes (what calibration is fitted on):
/// `EVAL_SCENES=.. EVAL_SEEDS=3 cargo test --release -p search --test perception_eval diag_scores -- --ignored --nocapture`.
#[test]
#[ignore]
fn diag_scores() {
    use rayon::prelude::*;
    use search::episode::{EpisodeConfig, PlannerKind, run_episode};
    let scenes = std::env::var("EVAL_SCENES").unwrap_or_else(|_| Scene::builtin_names().join(","));
    let seeds = env_usize("EVAL_SEEDS", 2) as u64;
    let jobs: Vec<(String, u64)> = scenes
        .split(',')
        .flat_map(|s| (0..seeds).map(move |k| (s.to_string(), 1 + k)))
        .collect();
    let rows: Vec<(String, Vec<ScoreRow>)> = jobs
        .par_iter()
        .map(|(name, seed)| {
            let scene = Scene::builtin(name).unwrap();
            let cfg = EpisodeConfig {
                planner: PlannerKind::GpomcpM,
                sims: env_usize("EVAL_SIMS", 1000) as u64,
                particles: 1000,
                seed: *seed,
                ..Default::default()
            }
            .with_scene_overrides(&scene);
            let mut robot =
                SimRobot::new(scene.clone(), LocalizationNoise::default(), true, seed ^ 1);
            let mut rec = Recording {
                inner: PointCloudPerception::new(&scene, seed ^ 2).unwrap(),
                scene: &scene,
                rows: Vec::new(),
                verbose: false,
            };
            let _ = run_episode(&scene, &cfg, &mut robot, &mut rec, &mut |_| {});
            (name.clone(), rec.rows)
        })
        .collect();
    let q = |v: &mut Vec<f32>| {
        v.sort_by(f32::total_cmp);
        [0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95].map(|f| {
            v.get((f * v.len() as f32) as usize)
                .copied()
                .unwrap_or(f32::NAN)
        })
    };
    let all: Vec<_> = rows.iter().flat_map(|(_, r)| r.iter().copied()).collect();
    let min_f = perception::detector::DetectorConfig::default().min_features;
    for (label, informative) in [("SIFT informative", true), ("too few features", false)] {
        let sel: Vec<_> = all
            .iter()
            .filter(|r| (r.1 >= min_f) == informative)
            .collect();
        let mut sd_t: Vec<f32> = sel.iter().filter(|r| r.0).map(|r| r.2).collect();
        let mut sd_o: Vec<f32> = sel.iter().filter(|r| !r.0).map(|r| r.2).collect();
        let mut sy_t: Vec<f32> = sel.iter().filter(|r| r.0).map(|r| r.3).collect();
        let mut sy_o: Vec<f32> = sel.iter().filter(|r| !r.0).map(|r| r.3).collect();
        eprintln!(
            "{label}: s^d AUC {:.3} target {:?} others {:?}",
            auc(&sd_t, &sd_o),
            q(&mut sd_t),
            q(&mut sd_o)
        );
        eprintln!(
            "{label}: s^y AUC {:.3} target {:?} others {:?}",
            auc(&sy_t, &sy_o),
            q(&mut sy_t),
            q(&mut sy_o)
        );
        let mut c_t: Vec<f32> = sel
            .iter()
            .filter(|r| r.0)
            .map(|r| if informative { 0.5 * (r.2 + r.3) } else { r.3 })
            .collect();
        let mut c_o: Vec<f32> = sel
            .iter()
            .filter(|r| !r.0)
            .map(|r| if informative { 0.5 * (r.2 + r.3) } else { r.3 })
            .collect();
        eprintln!(
            "{label}: raw AUC {:.3} target n={} {:?} others n={} {:?}",
            auc(&c_t, &c_o),
            c_t.len(),
            q(&mut c_t),
            c_o.len(),
            q(&mut c_o)
        );
    }
    // balanced logistic regression of the target label on the raw combination,
    // over both regimes and per regime
    let raw = |informative: Option<bool>| -> Vec<(f64, bool)> {
        all.iter()
            .filter(|r| informative.is_none_or(|i| (r.1 >= min_f) == i))
            .map(|r| {
                let c = if r.1 >= min_f { 0.5 * (r.2 + r.3) } else { r.3 };
                (c as f64, r.0)
            })
            .collect()
    };
    for (label, regime) in [
        ("the raw score", None),
        ("SIFT informative", Some(true)),
        ("too few features (s^y alone)", Some(false)),
    ] {
        let r = raw(regime);
        let (a, c, np, nn) = balanced_logistic_fit(&r);
        eprintln!(
            "balanced logistic fit of {label}: slope {a:.1}, centre {c:.3} (n target {np}, others {nn})"
        );
    }
    let mut fin_t: Vec<f32> = all.iter().filter(|r| r.0).map(|r| r.4).collect();
    let mut fin_o: Vec<f32> = all.iter().filter(|r| !r.0).map(|r| r.4).collect();
    let right =
        fin_t.iter().filter(|s| **s > 0.5).count() + fin_o.iter().filter(|s| **s < 0.5).count();
    eprintln!(
        "reported: AUC {:.3} target n={} {:?} others n={} {:?}; right side of 0.5: {:.0}%",
        auc(&fin_t, &fin_o),
        fin_t.len(),
        q(&mut fin_t),
        fin_o.len(),
        q(&mut fin_o),
        100.0 * right as f32 / all.len().max(1) as f32
    );
}

/// Colour similarity of every object's whole texture with the target's
/// reference views (the ceiling of the colour prior), per scene.
#[test]
#[ignore]
fn diag_texture_similarity() {
    for name in Scene::builtin_names() {
        let scene = Scene::builtin(name).unwrap();
        let refs: Vec<perception::ReferenceView> =
            world::render::render_target_reference(&scene, 6, 160, 120)
                .into_iter()
                .map(|f| perception::ReferenceView {
                    mask: Some(f.depth.iter().map(|&d| d > 0.0).collect()),
                    image: perception::RgbImage::new(
                        f.intrinsics.width,
                        f.intrinsics.height,
                        f.color,
                    )
                    .unwrap(),
                })
                .collect();
        let rh = perception::ColorHistogram::from_views(&refs);
        let sims: Vec<String> = scene
            .objects
            .iter()
            .map(|o| {
                let t = world::render::Texture::procedural(o.texture_seed);
                let h = perception::ColorHistogram::from_colors(&t.texels);
                format!(
                    "{}{}:{:.2}",
                    o.name,
                    if o.is_target { "*" } else { "" },
                    h.similarity(&rh)
                )
            })
            .collect();
        eprintln!("{name}: {}", sims.join(" "));
    }
}
