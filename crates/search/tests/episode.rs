//! Whole episodes in the simulated room with the oracle perception.

use search::episode::{EpisodeConfig, PlannerKind, run_episode};
use search::perceive::{OracleNoise, OraclePerception};
use search::sim::{LocalizationNoise, SimRobot};
use world::Scene;

fn episode(scene: &str, planner: PlannerKind, sims: u64, seed: u64) -> search::episode::EpisodeLog {
    let scene = Scene::builtin(scene).unwrap();
    let cfg = EpisodeConfig {
        planner,
        sims,
        particles: 500,
        seed,
        ..Default::default()
    }
    .with_scene_overrides(&scene);
    let mut robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), false, seed ^ 1);
    let mut perc = OraclePerception::new(scene.clone(), OracleNoise::default(), seed ^ 2);
    run_episode(&scene, &cfg, &mut robot, &mut perc, &mut |_| {}).unwrap()
}

#[test]
fn same_seed_same_episode() {
    let a = episode("hidden_1", PlannerKind::GpomcpM, 200, 7);
    let b = episode("hidden_1", PlannerKind::GpomcpM, 200, 7);
    assert_eq!(
        a.steps.iter().map(|s| &s.action).collect::<Vec<_>>(),
        b.steps.iter().map(|s| &s.action).collect::<Vec<_>>()
    );
    assert_eq!(a.discounted_return, b.discounted_return);
}

#[test]
fn gpomcp_m_finds_the_target_of_hidden_1_in_most_trials() {
    use rayon::prelude::*;
    let logs: Vec<_> = (0..10)
        .into_par_iter()
        .map(|t| episode("hidden_1", PlannerKind::GpomcpM, 1000, 500 + t))
        .collect();
    let wins = logs.iter().filter(|l| l.success).count();
    assert!(
        wins >= 8,
        "gpomcp_m succeeded in {wins}/10: {:?}",
        logs.iter()
            .map(|l| (l.success, l.n_steps))
            .collect::<Vec<_>>()
    );
    assert!(logs.iter().all(|l| l.error.is_none()));
    for l in logs.iter().filter(|l| l.success) {
        assert!(l.discounted_return > 0.0 && l.n_steps <= 50);
    }
}

/// A robot that stops answering ends the episode with a clear error, and the
/// steps taken before stay in the log.
#[test]
fn a_robot_that_stops_answering_keeps_the_steps_taken() {
    use search::robot_io::{Command, Robot, RobotError, SensorFrame};
    struct Flaky(SimRobot, usize);
    impl Robot for Flaky {
        fn execute(&mut self, c: Command) -> Result<SensorFrame, RobotError> {
            if self.1 == 0 {
                return Err(RobotError::Timeout(2.0));
            }
            self.1 -= 1;
            self.0.execute(c)
        }
        fn sense(&mut self) -> Result<SensorFrame, RobotError> {
            self.0.sense()
        }
    }
    let scene = Scene::builtin("hidden_3").unwrap();
    let cfg = EpisodeConfig {
        sims: 100,
        particles: 200,
        ..Default::default()
    };
    let mut robot = Flaky(
        SimRobot::new(scene.clone(), LocalizationNoise::default(), false, 1),
        3,
    );
    let mut perc = OraclePerception::new(scene.clone(), OracleNoise::default(), 2);
    let log = run_episode(&scene, &cfg, &mut robot, &mut perc, &mut |_| {}).unwrap();
    assert!(
        log.steps.len() >= 3,
        "the steps before the failure are kept: {}",
        log.steps.len()
    );
    let err = log.error.expect("the timeout is recorded");
    assert!(err.contains("did not answer"), "{err}");
    assert!(!log.success);
}

/// The oracle refuses a robot without simulator truth instead of guessing.
#[test]
fn oracle_perception_needs_simulator_truth() {
    use search::perceive::Perceiver;
    let scene = Scene::builtin("hidden_1").unwrap();
    let mut robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), false, 1);
    use search::robot_io::Robot;
    let mut frame = robot.sense().unwrap();
    frame.truth = None;
    let mut perc = OraclePerception::new(scene, OracleNoise::default(), 2);
    let err = perc.perceive(&frame).unwrap_err().to_string();
    assert!(err.contains("ground truth"), "{err}");
}

/// The oracle, plus an "absent" report (lowest score, all cells) for every
/// object it reported before that is no longer in the room, as the point-cloud
/// perception's free-space check gives.
struct ReportsTheRemoved {
    inner: OraclePerception,
    scene: Scene,
    /// Perception id and box of each true object once reported.
    seen: Vec<Option<(usize, world::OBox)>>,
}

impl search::perceive::Perceiver for ReportsTheRemoved {
    fn perceive(
        &mut self,
        frame: &search::robot_io::SensorFrame,
    ) -> Result<perception::Observation, search::perceive::PerceiveError> {
        let mut obs = self.inner.perceive(frame)?;
        let truth = frame.truth.as_ref().unwrap();
        let scene = &self.scene;
        for o in &obs.objects {
            // the true object nearest the (noisy) reported box
            let i = (0..scene.objects.len())
                .min_by(|&a, &b| {
                    let d = |k: usize| (scene.objects[k].obox.center - o.obox.center).norm();
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            self.seen[i] = Some((o.id, o.obox));
        }
        for (i, s) in self.seen.iter().enumerate() {
            if let (Some((id, obox)), false) = (s, truth.present[i]) {
                obs.objects.push(perception::ObjectReport {
                    id: *id,
                    obox: *obox,
                    score: 0.05,
                    r_move: 1.0,
                    seen_cells: 0xFF,
                });
            }
        }
        Ok(obs)
    }

    fn name(&self) -> &'static str {
        "oracle+absent"
    }
}

/// MODEL.md section 4: observations cover the non-removed objects. A report
/// about an object the robot took away changes nothing in the known state.
#[test]
fn reports_on_removed_objects_are_ignored() {
    let scene = Scene::builtin("hidden_2").unwrap();
    let mut removals = 0;
    for seed in 1..=6u64 {
        let cfg = EpisodeConfig {
            planner: PlannerKind::GpomcpM,
            sims: 300,
            particles: 300,
            seed,
            ..Default::default()
        }
        .with_scene_overrides(&scene);
        let mut robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), false, seed);
        let mut perc = ReportsTheRemoved {
            inner: OraclePerception::new(scene.clone(), OracleNoise::default(), seed ^ 2),
            scene: scene.clone(),
            seen: vec![None; scene.objects.len()],
        };
        let mut at_removal: Vec<Option<([f32; 8], u32)>> = Vec::new();
        run_episode(&scene, &cfg, &mut robot, &mut perc, &mut |v| {
            at_removal.resize(v.known.objects.len(), None);
            for (i, k) in v.known.objects.iter().enumerate() {
                match at_removal[i] {
                    None if k.removed => at_removal[i] = Some((k.log_odds, k.reports)),
                    Some(before) => assert_eq!(
                        before,
                        (k.log_odds, k.reports),
                        "object {i} took reports after its removal"
                    ),
                    None => {}
                }
            }
        })
        .unwrap();
        removals += at_removal.iter().flatten().count();
    }
    assert!(
        removals > 0,
        "no episode removed an object: the test checked nothing"
    );
}

/// The oracle, except that every object it reported in the first frame is
/// never reported again: phantoms, as the point cloud's slivers are.
struct Phantoms {
    inner: OraclePerception,
    first: Option<Vec<usize>>,
}

impl search::perceive::Perceiver for Phantoms {
    fn perceive(
        &mut self,
        frame: &search::robot_io::SensorFrame,
    ) -> Result<perception::Observation, search::perceive::PerceiveError> {
        let mut obs = self.inner.perceive(frame)?;
        match &self.first {
            None => self.first = Some(obs.objects.iter().map(|o| o.id).collect()),
            Some(ids) => obs.objects.retain(|o| !ids.contains(&o.id)),
        }
        Ok(obs)
    }

    fn name(&self) -> &'static str {
        "oracle+phantoms"
    }
}

/// `SearchParams::miss_likelihood`: a known object counts one miss for each
/// real frame from a view that the sight model says shows at least
/// `MISS_CELLS` of its cells without reporting it, and no other.
#[test]
fn misses_count_the_frames_that_should_have_shown_an_object() {
    let scene = Scene::builtin("hidden_1").unwrap();
    let mut cfg = EpisodeConfig {
        sims: 200,
        particles: 300,
        seed: 4,
        ..Default::default()
    }
    .with_scene_overrides(&scene);
    cfg.params.max_steps = 12;
    cfg.params.delivered_views = true;
    cfg.params.miss_likelihood = 0.1;
    let problem = search::ObjectSearch::new(&scene, cfg.params, cfg.rollout, true).unwrap();
    let mut robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), false, 5);
    let mut perc = Phantoms {
        inner: OraclePerception::new(scene.clone(), OracleNoise::default(), 6),
        first: None,
    };
    let (mut expected, mut total) = (Vec::new(), 0);
    run_episode(&scene, &cfg, &mut robot, &mut perc, &mut |v| {
        let objects = &v.known.objects;
        let reported_now = reported_indices(v.observation, objects.len());
        expected.resize(objects.len(), 0u32);
        let boxes: Vec<world::OBox> = objects.iter().map(|k| k.obox).collect();
        let active = world::active_mask(objects.iter().map(|k| !k.removed));
        let cfg_i = problem.conf_index(v.known.conf);
        for (i, k) in objects.iter().enumerate() {
            let shown = problem.sight.cells(cfg_i, &k.obox, &boxes, active, i);
            let reported = reported_now.contains(&i);
            if !k.removed && !reported && shown.count_ones() >= search::delivered::MISS_CELLS {
                expected[i] += 1;
                total += 1;
            }
            assert_eq!(k.misses, expected[i], "step {}, object {i}", v.log.step);
        }
    })
    .unwrap();
    assert!(total > 0, "no frame missed a phantom it should have shown");
}

/// The known-object indices this frame reported (the ids are assigned in
/// discovery order, so perception id = index while nothing is dropped).
fn reported_indices(obs: &perception::Observation, n: usize) -> Vec<usize> {
    obs.objects
        .iter()
        .map(|o| o.id)
        .filter(|&id| id < n)
        .collect()
}
