//! Scene checks that need visibility: what the start configuration sees of the
//! target, and whether every target cell can be seen from some configuration
//! (MODEL.md section 8's fairness rule).

use crate::robot::{Config, PoseError};
use crate::scene::Scene;
use crate::visibility::{ALL, Occluders, visible_cells};

/// What the robot can see of the target.
#[derive(Clone, Debug, PartialEq)]
pub struct Coverage {
    /// Cells seen from the start configuration, nothing removed.
    pub start: u8,
    /// Union over every configuration with nothing removed.
    pub without_removal: u8,
    /// Union over every configuration after removing every graspable non-target object.
    pub with_removal: u8,
    /// For each cell, a configuration that sees it (after removal where needed).
    pub witness: [Option<Config>; 8],
    /// Objects removed for `with_removal`: movable > 0 and graspable from some waypoint.
    pub removable: Vec<usize>,
}

/// Objects (other than the target) that some waypoint can grasp and that may be movable.
pub fn removable_objects(scene: &Scene) -> Vec<usize> {
    (0..scene.objects.len())
        .filter(|&i| i != scene.target && scene.objects[i].movable > 0.0)
        .filter(|&i| (0..scene.robot.waypoints.len()).any(|w| scene.can_grasp(i, w)))
        .collect()
}

/// Cells of object `i` seen from configuration `cfg` with the objects in `active` occluding.
pub fn cells_seen(scene: &Scene, occ: &Occluders, i: usize, cfg: &Config, active: u64) -> u8 {
    let boxes = scene.object_boxes();
    match scene.robot.view(cfg, &PoseError::ZERO) {
        Some(v) => visible_cells(&v, &boxes[i], occ, &boxes, active, i),
        None => 0,
    }
}

/// The target's [`Coverage`].
pub fn target_coverage(scene: &Scene) -> Coverage {
    let occ = Occluders::from_scene(scene);
    let t = scene.target;
    let removable = removable_objects(scene);
    let mut after = ALL;
    for &i in &removable {
        if i < 64 {
            after &= !(1u64 << i);
        }
    }
    let mut cov = Coverage {
        start: cells_seen(scene, &occ, t, &scene.robot.start, ALL),
        without_removal: 0,
        with_removal: 0,
        witness: [None; 8],
        removable,
    };
    for k in 0..scene.robot.config_count() {
        let cfg = scene.robot.config_from_index(k);
        cov.without_removal |= cells_seen(scene, &occ, t, &cfg, ALL);
        let m = cells_seen(scene, &occ, t, &cfg, after);
        for c in 0..8 {
            if m & (1 << c) != 0 && cov.witness[c].is_none() {
                cov.witness[c] = Some(cfg);
            }
        }
        cov.with_removal |= m;
    }
    cov
}
