//! Whole episodes in the simulated room with the oracle perception.

use search::episode::{EpisodeConfig, PlannerKind, run_episode};
use search::perceive::{OracleNoise, OraclePerception};
use search::sim::{LocalizationNoise, SimRobot};
use world::Scene;

fn episode(scene: &str, planner: PlannerKind, sims: u64, seed: u64) -> search::episode::EpisodeLog {
    let scene = Scene::builtin(scene).unwrap();
    let cfg = EpisodeConfig { planner, sims, particles: 500, seed, ..Default::default() }.with_scene_overrides(&scene);
    let mut robot = SimRobot::new(scene.clone(), LocalizationNoise::default(), false, seed ^ 1);
    let mut perc = OraclePerception::new(scene.clone(), OracleNoise::default(), seed ^ 2);
    run_episode(&scene, &cfg, &mut robot, &mut perc, &mut |v| {
        if std::env::var("EPISODE_VERBOSE").is_ok() {
            eprintln!("{:>2} {:<18} r={:>8} sims={} nodes={} seen={:?} belief={:?} v={:.0}", v.log.step, v.log.action, v.log.reward, v.log.sims, v.log.tree_nodes, v.log.seen.iter().map(|s| (s.id, (s.score * 100.0) as u32, s.seen_cells)).collect::<Vec<_>>(), v.log.belief.iter().map(|(n, p)| format!("{n}:{p:.2}")).collect::<Vec<_>>(), v.log.root_value);
        }
    })
    .unwrap()
}

#[test]
fn same_seed_same_episode() {
    let a = episode("hidden_1", PlannerKind::GpomcpM, 200, 7);
    let b = episode("hidden_1", PlannerKind::GpomcpM, 200, 7);
    assert_eq!(a.steps.iter().map(|s| &s.action).collect::<Vec<_>>(), b.steps.iter().map(|s| &s.action).collect::<Vec<_>>());
    assert_eq!(a.discounted_return, b.discounted_return);
}

#[test]
#[ignore]
fn one_verbose_episode() {
    let log = episode("hidden_1", PlannerKind::GpomcpM, 2000, 1);
    eprintln!("return {} steps {} success {} err {:?}", log.discounted_return, log.n_steps, log.success, log.error);
}
