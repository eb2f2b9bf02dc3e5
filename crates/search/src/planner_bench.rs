//! Measurements behind `gpomcp bench --problem search-*`: planner throughput on
//! the object-search scenes and the cost of GPOMCP tree reuse.

use std::sync::Arc;
use std::time::Instant;

use pomdp::{Budget, Knowledge, Planner, PlannerConfig};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::Serialize;
use world::{Scene, SurfaceGrid};

use crate::belief::{Known, SearchBelief};
use crate::guess_grid::GuessGrid;
use crate::params::SearchParams;
use crate::problem::{Discovery, NewObject, ObjectSearch, RolloutPolicy};

/// One reuse-cost measurement.
#[derive(Clone, Debug, Serialize)]
pub struct ReuseCost {
    pub scene: String,
    /// Simulations in the tree before growth (and replayed by it).
    pub sims: u64,
    /// Objects added by the growth.
    pub added: usize,
    /// Time of the fresh simulations that built the tree (ms).
    pub fresh_ms: f64,
    /// Time of the rebuild by replay (ms).
    pub rebuild_ms: f64,
    /// `rebuild_ms / fresh_ms`.
    pub ratio: f64,
    pub nodes_before: usize,
    pub nodes_after: usize,
    /// Share of replayed steps whose two-way replay observed differently.
    pub differs_share: f64,
}

fn planner_on(
    scene: &Scene,
    reuse: bool,
) -> (
    Arc<ObjectSearch>,
    Planner<ObjectSearch>,
    Vec<crate::SearchState>,
) {
    let p = Arc::new(
        ObjectSearch::new(
            scene,
            SearchParams::default(),
            RolloutPolicy::DeclareOrMove,
            true,
        )
        .expect("built-in scenes are valid"),
    );
    let cfg = PlannerConfig {
        exploration: 50_000.0,
        reuse,
        knowledge: Knowledge::Preferred,
        prior_count: 0,
        prior_value: 0.0,
        max_depth: 50,
        ..Default::default()
    };
    let planner = Planner::new(p.clone(), cfg).expect("valid planner config");
    let t = scene.target_size;
    let ts = [t.x, t.y, t.z];
    let grid = GuessGrid::new(
        SurfaceGrid::new(scene, 0.02),
        &scene.surfaces,
        scene.target_min_height(),
        0.85,
        10.0,
    )
    .expect("scene has surfaces");
    let b = SearchBelief::initial(
        &p,
        &Known::default(),
        &grid,
        ts,
        1000,
        &mut Pcg64Mcg::seed_from_u64(1),
    );
    (p, planner, b.particles)
}

/// Builds a tree of `sims` fresh simulations with nothing detected, then
/// grows it with the scene's first `added` objects, timing both.
pub fn reuse_cost(scene: &Scene, sims: u64, added: usize, seed: u64) -> ReuseCost {
    let (_, mut planner, belief) = planner_on(scene, true);
    let t0 = Instant::now();
    let _ = planner.plan(
        &belief,
        Budget::Sims(sims),
        &mut Pcg64Mcg::seed_from_u64(seed),
    );
    let fresh_ms = t0.elapsed().as_secs_f64() * 1e3;
    let nodes_before = planner.tree_nodes();
    let objects = scene
        .objects
        .iter()
        .take(added)
        .map(|o| {
            let grasp_from = crate::problem::grasp_mask(&scene.robot, &o.obox);
            NewObject {
                obox: o.obox,
                r_move: o.movable,
                target_weight: 0.5,
                grasp_from,
                log_odds: [0.0; 8],
                p_detect: 0.0,
                ceiling: u8::MAX,
            }
        })
        .collect();
    let g = planner.grow(&Discovery { objects });
    let rebuild_ms = g.elapsed.as_secs_f64() * 1e3;
    ReuseCost {
        scene: scene.name.clone(),
        sims,
        added,
        fresh_ms,
        rebuild_ms,
        ratio: rebuild_ms / fresh_ms.max(1e-9),
        nodes_before,
        nodes_after: planner.tree_nodes(),
        differs_share: g.differs_share,
    }
}

/// Simulations per second of one planning call of `sims` from the start
/// belief, with or without the history storage that tree reuse needs.
pub fn sims_per_second(scene: &Scene, sims: u64, reuse: bool, seed: u64) -> f64 {
    let (_, mut planner, belief) = planner_on(scene, reuse);
    let t0 = Instant::now();
    let out = planner.plan(
        &belief,
        Budget::Sims(sims),
        &mut Pcg64Mcg::seed_from_u64(seed),
    );
    let dt = t0.elapsed().as_secs_f64();
    out.map_or(0.0, |o| o.sims as f64 / dt.max(1e-9))
}

/// Fresh simulations that one planner kind runs under a time budget, from
/// the start belief and right after a growth, median over `repeats` plans
/// (issue 12's fair-budget check: replays and grow time are paid out of the
/// same budget, so the grown plan of a reusing planner runs fewer fresh
/// simulations than the first).
#[derive(Clone, Debug, Serialize)]
pub struct TimeBudgetRow {
    pub scene: String,
    pub planner: String,
    pub time_ms: u64,
    /// Median fresh simulations of the first plan.
    pub initial_sims: u64,
    /// Median fresh simulations of the plan after growing by `added` objects.
    pub grown_sims: u64,
    /// Median histories replayed by the growth (0 without reuse).
    pub grown_replayed: u64,
    pub added: usize,
    pub repeats: usize,
}

/// Measures a [`TimeBudgetRow`] with the episode defaults of `kind`.
pub fn time_budget_sims(
    scene: &Scene,
    kind: crate::episode::PlannerKind,
    time_ms: u64,
    added: usize,
    repeats: usize,
) -> TimeBudgetRow {
    let cfg = crate::episode::EpisodeConfig {
        planner: kind,
        ..Default::default()
    };
    let p = Arc::new(
        ObjectSearch::new(scene, cfg.params, cfg.rollout, kind.uses_guess())
            .expect("built-in scenes are valid"),
    );
    let (_, _, belief) = planner_on(scene, false);
    let budget = Budget::Time(std::time::Duration::from_millis(time_ms));
    let discovery = Discovery {
        objects: scene
            .objects
            .iter()
            .take(added)
            .map(|o| NewObject {
                obox: o.obox,
                r_move: o.movable,
                target_weight: 0.3,
                grasp_from: crate::problem::grasp_mask(&scene.robot, &o.obox),
                log_odds: [0.0; 8],
                p_detect: 0.0,
                ceiling: u8::MAX,
            })
            .collect(),
    };
    let (mut first, mut grown, mut replayed) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..repeats {
        let mut rng = Pcg64Mcg::seed_from_u64(r as u64);
        let mut planner = Planner::new(p.clone(), cfg.planner_config()).expect("valid config");
        let Ok(out) = planner.plan(&belief, budget, &mut rng) else {
            continue;
        };
        first.push(out.sims);
        let g = planner.grow(&discovery);
        let mut b: Vec<_> = belief.clone();
        for s in &mut b {
            for o in &discovery.objects {
                p.add_object(s, o, &mut rng);
            }
            s.n_old = s.n;
        }
        let root = planner.root_particles();
        let b = if root.is_empty() { b } else { root };
        if let Ok(out) = planner.plan(&b, budget, &mut rng) {
            grown.push(out.sims);
            replayed.push(g.histories_replayed);
        }
    }
    let median = |v: &mut Vec<u64>| {
        v.sort_unstable();
        v.get(v.len() / 2).copied().unwrap_or(0)
    };
    TimeBudgetRow {
        scene: scene.name.clone(),
        planner: kind.name().to_string(),
        time_ms,
        initial_sims: median(&mut first),
        grown_sims: median(&mut grown),
        grown_replayed: median(&mut replayed),
        added,
        repeats,
    }
}
