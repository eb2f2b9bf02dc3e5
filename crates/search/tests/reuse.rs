//! GPOMCP tree reuse on the object-search problem itself.

use std::sync::Arc;

use pomdp::{Budget, Knowledge, Planner, PlannerConfig};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use search::SearchParams;
use search::belief::{Known, SearchBelief};
use search::guess_grid::GuessGrid;
use search::problem::{Discovery, NewObject, ObjectSearch, RolloutPolicy};
use world::{Scene, SurfaceGrid};

fn setup(
    reuse: bool,
    c_b: f64,
) -> (
    Scene,
    Arc<ObjectSearch>,
    Planner<ObjectSearch>,
    Vec<search::SearchState>,
) {
    let scene = Scene::builtin("objects_6").unwrap();
    let p = Arc::new(
        ObjectSearch::new(
            &scene,
            SearchParams::default(),
            RolloutPolicy::DeclareOrMove,
            true,
        )
        .unwrap(),
    );
    let cfg = PlannerConfig {
        exploration: 50_000.0,
        belief_difference: c_b,
        reuse,
        knowledge: Knowledge::Preferred,
        prior_count: 0,
        prior_value: 0.0,
        max_depth: 50,
        node_particles: 300,
        ..Default::default()
    };
    let planner = Planner::new(p.clone(), cfg).unwrap();
    let t = scene.target_size;
    let ts = [t.x, t.y, t.z];
    let grid = GuessGrid::new(
        SurfaceGrid::new(&scene, 0.02),
        &scene.surfaces,
        scene.target_min_height(),
        0.85,
        10.0,
    )
    .unwrap();
    let b = SearchBelief::initial(
        &p,
        &Known::default(),
        &grid,
        ts,
        300,
        &mut Pcg64Mcg::seed_from_u64(1),
    );
    (scene, p, planner, b.particles)
}

fn discovery(scene: &Scene, n: usize) -> Discovery {
    let objects = scene
        .objects
        .iter()
        .take(n)
        .map(|o| NewObject {
            obox: o.obox,
            r_move: 0.5,
            target_weight: 0.3,
            grasp_from: 0,
            log_odds: [0.0; 8],
            p_detect: 0.0,
            ceiling: u8::MAX,
        })
        .collect();
    Discovery { objects }
}

#[test]
fn replaying_histories_without_additions_reproduces_the_tree() {
    let (_, _, mut planner, belief) = setup(true, 0.0);
    planner
        .plan(&belief, Budget::Sims(400), &mut Pcg64Mcg::seed_from_u64(2))
        .unwrap();
    let before = planner.snapshot(0).expect("tree 0");
    let stats = planner.replay(None);
    assert_eq!(stats.histories_replayed, 400);
    assert_eq!(
        planner.snapshot(0).expect("tree 0"),
        before,
        "same nodes, counts and values"
    );
    assert_eq!(stats.differs_share, 0.0);
}

#[test]
fn growth_keeps_the_statistics_and_splits_observation_nodes() {
    let (scene, _, mut planner, belief) = setup(true, 50_000.0);
    planner
        .plan(&belief, Budget::Sims(600), &mut Pcg64Mcg::seed_from_u64(3))
        .unwrap();
    let nodes_before = planner.tree_nodes();
    let stats = planner.grow(&discovery(&scene, 4));
    assert_eq!(
        stats.histories_replayed, 600,
        "every stored simulation is replayed"
    );
    assert!(
        planner.tree_nodes() >= nodes_before,
        "observation nodes split, never merge: {} < {nodes_before}",
        planner.tree_nodes()
    );
    assert!(
        stats.differs_share > 0.0,
        "objects standing in the room occlude the guess from some views"
    );
    let (max_differs, _) = planner.max_belief_difference(0).expect("tree 0");
    assert!(max_differs > 0);
}

#[test]
fn without_reuse_growth_starts_from_scratch() {
    let (scene, _, mut planner, belief) = setup(false, 0.0);
    planner
        .plan(&belief, Budget::Sims(300), &mut Pcg64Mcg::seed_from_u64(4))
        .unwrap();
    assert!(planner.tree_nodes() > 1);
    let stats = planner.grow(&discovery(&scene, 2));
    assert_eq!(stats.histories_replayed, 0);
    assert!(
        planner.tree_nodes() <= 1,
        "pomcp and pomcp_f rebuild from nothing"
    );
}

/// Prints the reuse cost per scene: `cargo test --release -p search --test reuse reuse_cost -- --ignored --nocapture`.
#[test]
#[ignore]
fn reuse_cost_table() {
    for name in [
        "hidden_1",
        "hidden_2",
        "hidden_3",
        "hidden_4",
        "objects_2",
        "objects_6",
        "objects_10",
    ] {
        let scene = Scene::builtin(name).unwrap();
        for (sims, added) in [(2000, 2), (2000, scene.objects.len().min(6))] {
            let mut rows: Vec<_> = (0..5)
                .map(|k| search::planner_bench::reuse_cost(&scene, sims, added, k))
                .collect();
            rows.sort_by(|a, b| a.ratio.total_cmp(&b.ratio));
            let r = &rows[2];
            let sps = search::planner_bench::sims_per_second(&scene, 2000, false, 9);
            let sps_reuse = search::planner_bench::sims_per_second(&scene, 2000, true, 9);
            eprintln!(
                "| {name} | {sims} | {added} | {:.1} | {:.1} | {:.2} | {} -> {} | {:.3} | {:.0} | {:.0} |",
                r.fresh_ms,
                r.rebuild_ms,
                r.ratio,
                r.nodes_before,
                r.nodes_after,
                r.differs_share,
                sps,
                sps_reuse
            );
        }
    }
}
