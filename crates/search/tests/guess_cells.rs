//! `--guess-cells whole` keeps the guess where the declaring rule could
//! hold. On every built-in scene it must drop a real share of the grid, yet
//! keep the cells where the true target stands (else the restriction would
//! rule out targets that the robot does find and declare).

use search::guess_grid::GuessGrid;
use search::{ObjectSearch, RolloutPolicy, SearchParams};
use world::Scene;

#[test]
fn whole_guess_cells_drop_part_of_every_grid_but_keep_the_true_target() {
    for name in Scene::builtin_names() {
        let scene = Scene::builtin(name).unwrap();
        let p = ObjectSearch::new(
            &scene,
            SearchParams::default(),
            RolloutPolicy::DeclareOrMove,
            true,
        )
        .unwrap();
        let mut g = GuessGrid::for_scene(&scene).unwrap();
        let t = scene.target_size;
        let size = [t.x, t.y, t.z];
        let before = g.usable.iter().filter(|u| **u).count();
        g.restrict(|b| p.sight.shows_whole(b), size);
        let after = g.usable.iter().filter(|u| **u).count();
        assert!(
            after > before / 10 && after < before * 95 / 100,
            "{name}: {after} of {before} cells kept"
        );
        // The target's own cell: the grid cell under its base centre.
        let target = &scene.objects[scene.target].obox;
        let base = target.center - nalgebra::Vector3::new(0.0, 0.0, target.half.z);
        let c = (0..g.len())
            .min_by(|&a, &b| {
                let d = |c: usize| (g.grid.cells[c].center - base).norm();
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        assert!(
            (g.grid.cells[c].center - base).norm() < 0.03,
            "{name}: no cell under the target"
        );
        assert!(g.usable[c], "{name}: the true target's cell was dropped");
    }
}
