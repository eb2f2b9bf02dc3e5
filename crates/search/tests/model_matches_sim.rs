//! The planner's model against the simulator, action by action (issue 12
//! item 1): for every kind of action, its effect, its legality and its
//! reward must be the same in `ObjectSearch` (what the tree believes) and in
//! `SimRobot` (what the world does). The scene is `graspable_target`, whose
//! target the arm can grasp, so removing and then declaring it is possible.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use search::belief::TrackedObject;
use search::problem::grasp_mask;
use search::robot_io::{Command, Robot};
use search::sim::{LocalizationNoise, SimRobot};
use search::{Action, ObjectSearch, RolloutPolicy, SearchParams, SearchState, Target};
use world::Scene;

fn scene() -> Scene {
    Scene::builtin("graspable_target").expect("built-in")
}

fn problem(scene: &Scene) -> ObjectSearch {
    ObjectSearch::new(scene, SearchParams::default(), RolloutPolicy::Random, true).unwrap()
}

fn no_noise() -> LocalizationNoise {
    LocalizationNoise {
        sigma_xy: 0.0,
        sigma_yaw: 0.0,
    }
}

/// The depth the model lists actions at: inside the tree, where every
/// declare (the guess's too) may be offered.
const IN_TREE: u32 = 1;

/// A particle that knows every scene object as the real loop does (through
/// `TrackedObject`, with the move-ability perception reports: 0 for an object
/// too big for the gripper, else certain), the true target its target, every
/// movable object movable, the target's rule already met.
fn particle(p: &ObjectSearch, scene: &Scene) -> SearchState {
    let mut s = p.prior;
    let mut rng = Pcg64Mcg::seed_from_u64(0);
    for o in &scene.objects {
        let k = TrackedObject {
            obox: o.obox,
            r_move: if scene.robot.fits_gripper(&o.obox) {
                1.0
            } else {
                0.0
            },
            log_odds: [0.0; 8],
            removed: false,
            movable: None,
            failed_grasps: 0,
            obstacle: false,
            grasp_from: grasp_mask(&scene.robot, &o.obox),
            mean_score: 0.5,
            last_score: 0.5,
            decisiveness: 0.5,
            evidence: 0.0,
            reports: 1,
            ceiling: u8::MAX,
            misses: 0,
        };
        p.add_object(&mut s, &k.as_new_object(), &mut rng);
    }
    s.n_old = s.n;
    s.target = Target::Object(scene.target as u8);
    s.objects[scene.target].log_odds = [3.0; 8];
    s
}

/// A waypoint from which the scene's target can be grasped.
fn grasp_waypoint(scene: &Scene) -> usize {
    (0..scene.robot.waypoints.len())
        .find(|&w| scene.can_grasp(scene.target, w))
        .expect("graspable_target: the target is graspable from some waypoint")
}

#[test]
fn moves_reach_the_same_configuration_in_both() {
    let scene = scene();
    let p = problem(&scene);
    let mut s = particle(&p, &scene);
    let mut sim = SimRobot::new(scene.clone(), no_noise(), false, 1);
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    for (a, c) in [
        (Action::MoveBase(2), Command::MoveBase(2)),
        (Action::MoveLift(1), Command::MoveLift(1)),
        (Action::MoveHead(4), Command::MoveHead(4)),
        (Action::MoveHead(4), Command::MoveHead(4)),
    ] {
        let st = pomdp::Pomdp::step(&p, &mut s, a, &mut rng);
        let f = sim.execute(c).unwrap();
        assert_eq!(f.conf, s.conf, "after {a}");
        assert_eq!(
            (st.reward, st.terminal),
            (p.params.r_min, false),
            "{a} costs R_min"
        );
    }
}

#[test]
fn a_removed_target_cannot_be_declared_in_the_model_or_the_world() {
    let scene = scene();
    let p = problem(&scene);
    let w = grasp_waypoint(&scene);
    let t = scene.target;
    let tbox = scene.objects[t].obox;
    // The world: grasp the target until it is put away, then declare it.
    let mut sim = SimRobot::new(scene.clone(), no_noise(), false, 2);
    sim.execute(Command::MoveBase(w)).unwrap();
    let removed =
        (0..20).any(|_| sim.execute(Command::Remove(tbox)).unwrap().removed == Some(true));
    assert!(removed, "the graspable target comes away within 20 tries");
    let f = sim.execute(Command::Declare(tbox)).unwrap();
    assert_eq!(
        f.truth.and_then(|t| t.declared_target),
        Some(false),
        "the world: a target put away is not there to declare"
    );
    // The model: the same two actions.
    let mut s = particle(&p, &scene);
    s.conf.waypoint = w as u8;
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let mut legal = Vec::new();
    pomdp::Pomdp::actions(&p, &s, IN_TREE, &mut legal);
    assert!(legal.contains(&Action::RemoveObject(t as u8)));
    assert!(legal.contains(&Action::DeclareObject(t as u8)));
    pomdp::Pomdp::step(&p, &mut s, Action::RemoveObject(t as u8), &mut rng);
    assert!(
        s.objects[t].removed,
        "the movable target comes away in the model too"
    );
    legal.clear();
    pomdp::Pomdp::actions(&p, &s, IN_TREE, &mut legal);
    assert!(
        !legal.contains(&Action::DeclareObject(t as u8)),
        "the model no longer offers the declare"
    );
    let st = pomdp::Pomdp::step(&p, &mut s, Action::DeclareObject(t as u8), &mut rng);
    assert_eq!(
        (st.reward, st.terminal),
        (p.params.r_min, false),
        "the model: declaring it pays nothing and ends nothing"
    );
}

#[test]
fn declares_pay_alike_in_the_model_and_the_world() {
    let scene = scene();
    let p = problem(&scene);
    let t = scene.target;
    let other = (0..scene.objects.len()).find(|&i| i != t).unwrap();
    let mut sim = SimRobot::new(scene.clone(), no_noise(), false, 3);
    let hit = |sim: &mut SimRobot, i: usize| {
        sim.execute(Command::Declare(scene.objects[i].obox))
            .unwrap()
            .truth
            .and_then(|t| t.declared_target)
    };
    assert_eq!(hit(&mut sim, t), Some(true));
    assert_eq!(hit(&mut sim, other), Some(false));
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let mut s = particle(&p, &scene);
    let st = pomdp::Pomdp::step(&p, &mut s.clone(), Action::DeclareObject(t as u8), &mut rng);
    assert_eq!((st.reward, st.terminal), (p.params.r_max, true));
    s.objects[other].log_odds = [3.0; 8];
    let st = pomdp::Pomdp::step(&p, &mut s, Action::DeclareObject(other as u8), &mut rng);
    assert_eq!((st.reward, st.terminal), (p.params.r_wrong, true));
}

#[test]
fn objects_the_arm_cannot_take_are_not_offered_and_do_not_come_away() {
    let scene = scene();
    let p = problem(&scene);
    let s = particle(&p, &scene);
    // Some object is out of reach or too big from every waypoint.
    let (i, o) = scene
        .objects
        .iter()
        .enumerate()
        .find(|(i, _)| (0..scene.robot.waypoints.len()).all(|w| !scene.can_grasp(*i, w)))
        .expect("graspable_target has an object the arm cannot take");
    for w in 0..scene.robot.waypoints.len() {
        let mut t = s;
        t.conf.waypoint = w as u8;
        let mut legal = Vec::new();
        pomdp::Pomdp::actions(&p, &t, IN_TREE, &mut legal);
        assert!(
            !legal.contains(&Action::RemoveObject(i as u8)),
            "{} from {w}",
            o.name
        );
        let mut sim = SimRobot::new(scene.clone(), no_noise(), false, 4);
        sim.execute(Command::MoveBase(w)).unwrap();
        let f = sim.execute(Command::Remove(o.obox)).unwrap();
        assert_eq!(
            f.removed,
            Some(false),
            "the world refuses {} from {w}",
            o.name
        );
    }
}
