//! Whole episodes in the simulated room with the oracle perception.

use search::episode::{EpisodeConfig, PlannerKind, run_episode};
use search::perceive::{OracleNoise, OraclePerception};
use search::sim::{LocalizationNoise, SimRobot};
use world::Scene;

fn episode(scene: &str, planner: PlannerKind, sims: u64, seed: u64) -> search::episode::EpisodeLog {
    let scene = Scene::builtin(scene).unwrap();
    let time_ms = std::env::var("SWEEP_TIME_MS")
        .ok()
        .and_then(|v| v.parse().ok());
    let cfg = EpisodeConfig {
        planner,
        sims,
        time_ms,
        particles: 500,
        seed,
        ..Default::default()
    }
    .with_scene_overrides(&scene);
    let pointcloud = std::env::var("EP_PERC").is_ok_and(|v| v == "pointcloud");
    let mut robot = SimRobot::new(
        scene.clone(),
        LocalizationNoise::default(),
        pointcloud,
        seed ^ 1,
    );
    let mut perc: Box<dyn search::perceive::Perceiver> = if pointcloud {
        Box::new(search::pointcloud::PointCloudPerception::new(&scene, seed ^ 2).unwrap())
    } else {
        Box::new(OraclePerception::new(
            scene.clone(),
            OracleNoise::default(),
            seed ^ 2,
        ))
    };
    run_episode(&scene, &cfg, &mut robot, perc.as_mut(), &mut |v| {
        if std::env::var("EPISODE_VERBOSE").is_ok() {
            eprintln!(
                "{:>2} {:<18} r={:>8} grow={:?} rep={} sims={} nodes={} seen={:?} belief={:?} v={:.0}",
                v.log.step,
                v.log.action,
                v.log.reward,
                v.log.grow_replayed,
                v.log.replayed,
                v.log.sims,
                v.log.tree_nodes,
                v.log
                    .seen
                    .iter()
                    .map(|s| (s.id, (s.score * 100.0) as u32, s.seen_cells))
                    .collect::<Vec<_>>(),
                v.log
                    .belief
                    .iter()
                    .map(|(n, p)| format!("{n}:{p:.2}"))
                    .collect::<Vec<_>>(),
                v.log.root_value
            );
        }
    })
    .unwrap()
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
#[ignore]
fn one_verbose_episode() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or(d.into());
    let log = episode(
        &env("EP_SCENE", "hidden_1"),
        PlannerKind::from_name(&env("EP_PLANNER", "gpomcp_m")).unwrap(),
        env("EP_SIMS", "2000").parse().unwrap(),
        env("EP_SEED", "1").parse().unwrap(),
    );
    eprintln!(
        "return {} steps {} success {} err {:?}",
        log.discounted_return, log.n_steps, log.success, log.error
    );
}

/// A quick sweep for tuning: `SWEEP_SIMS=1000 SWEEP_TRIALS=5 cargo test --release -p search --test episode sweep -- --ignored --nocapture`.
#[test]
#[ignore]
fn sweep() {
    use rayon::prelude::*;
    let sims: u64 = std::env::var("SWEEP_SIMS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1000);
    let trials: u64 = std::env::var("SWEEP_TRIALS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let scenes =
        std::env::var("SWEEP_SCENES").unwrap_or("hidden_1,hidden_2,hidden_3,hidden_4".into());
    let planners = std::env::var("SWEEP_PLANNERS").unwrap_or("gpomcp_m,pomcp_f,pomcp".into());
    for scene in scenes.split(',') {
        for pl in planners.split(',') {
            let k = PlannerKind::from_name(pl).unwrap();
            let logs: Vec<_> = (0..trials)
                .into_par_iter()
                .map(|t| episode(scene, k, sims, 1000 + t))
                .collect();
            let succ = logs.iter().filter(|l| l.success).count();
            let ret: f64 = logs.iter().map(|l| l.discounted_return).sum::<f64>() / trials as f64;
            let steps: f64 = logs.iter().map(|l| l.n_steps as f64).sum::<f64>() / trials as f64;
            let ms: f64 = logs
                .iter()
                .flat_map(|l| l.steps.iter().map(|s| s.planning_ms))
                .sum::<f64>()
                / logs.iter().map(|l| l.steps.len()).sum::<usize>().max(1) as f64;
            if std::env::var("SWEEP_DETAIL").is_ok() {
                for l in &logs {
                    eprintln!(
                        "    seed {} success {} steps {} return {:.0} declared {:?} objects {} last {:?}",
                        l.seed,
                        l.success,
                        l.n_steps,
                        l.discounted_return,
                        l.declared,
                        l.objects_detected,
                        l.steps
                            .iter()
                            .rev()
                            .take(4)
                            .map(|s| s.action.clone())
                            .collect::<Vec<_>>()
                    );
                }
            }
            eprintln!(
                "{scene:<10} {pl:<9} success {succ}/{trials} return {ret:>9.0} steps {steps:>5.1} plan {ms:>6.1} ms/step"
            );
        }
    }
}

/// gpomcp_m finds the target of hidden_1 in most trials: with 1000
/// simulations per step it did in 6 of 6 tuning runs, so demanding 8 of 10
/// leaves a margin for unlucky seeds while still failing a broken planner
/// (a random policy declares nothing: its success rate is 0).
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
    use search::robot::{Command, Robot, RobotError, SensorFrame};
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
    use search::robot::Robot;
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
        frame: &search::robot::SensorFrame,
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
