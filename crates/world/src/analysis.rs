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

/// The target cells (0..8, bit `ix + 2 iy + 4 iz`) that no configuration
/// sees even after removals: the fairness rule's failures.
pub fn unseen_cells(cov: &Coverage) -> Vec<usize> {
    (0..8)
        .filter(|&c| cov.with_removal & (1 << c) == 0)
        .collect()
}

/// A cell's octant in the object's box frame, e.g. `+x-y+z` for cell 5.
pub fn cell_name(c: usize) -> String {
    let sign = |bit: usize| if c & bit != 0 { '+' } else { '-' };
    format!("{}x{}y{}z", sign(1), sign(2), sign(4))
}

/// "octant 5 (+x-y+z)" or "octants 3 (+x+y-z), 7 (+x+y+z)", for messages.
pub fn describe_cells(cells: &[usize]) -> String {
    let list: Vec<String> = cells
        .iter()
        .map(|&c| format!("{c} ({})", cell_name(c)))
        .collect();
    let noun = if cells.len() == 1 {
        "octant"
    } else {
        "octants"
    };
    format!("{noun} {}", list.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_named_by_octant() {
        assert_eq!(cell_name(0), "-x-y-z");
        assert_eq!(cell_name(5), "+x-y+z");
        assert_eq!(describe_cells(&[7]), "octant 7 (+x+y+z)");
        assert_eq!(describe_cells(&[3, 7]), "octants 3 (+x+y-z), 7 (+x+y+z)");
    }
}
