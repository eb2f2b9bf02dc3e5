//! The guessed-target grid (MODEL.md section 5): a regular grid over every
//! support surface, and which of its cells a view sees.
//!
//! A cell is seen when the point [`CELL_LIFT`] above its centre is in the
//! frustum and depth range and the segment from the camera to it is not
//! blocked by furniture or an active object box; a cell under an object is
//! inside that box, so the box blocks it.

use crate::geometry::OBox;
use crate::scene::Scene;
use crate::view::View;
use crate::visibility::{Occluders, RegionQuery, blocked_all};
use nalgebra::{Point3, Vector2};

/// Height above the surface (m) of the point a grid-cell ray aims at.
pub const CELL_LIFT: f32 = 0.01;
/// Smallest allowed grid resolution (m), so a bad value cannot explode memory.
pub const MIN_RESOLUTION: f32 = 0.005;

/// One grid cell: its centre (at the surface height) and the surface it lies on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridCell {
    pub center: Point3<f32>,
    pub surface: u32,
}

/// Cells over all support surfaces, surface by surface.
#[derive(Clone, Debug)]
pub struct SurfaceGrid {
    pub resolution: f32,
    pub cells: Vec<GridCell>,
    /// Cells of surface `s` are `ranges[s].0 .. ranges[s].1`.
    pub ranges: Vec<(u32, u32)>,
    /// Aim point (centre lifted by [`CELL_LIFT`]) of each cell, for the ray loops.
    aims: Vec<[f32; 3]>,
    /// Bounding sphere (centre, radius) of each surface's aim points.
    bounds: Vec<([f32; 3], f32)>,
}

impl SurfaceGrid {
    /// A grid of `resolution` m (clamped to at least [`MIN_RESOLUTION`]; NaN gives the
    /// default 0.02) over every support surface of the scene, cells aligned with the surface.
    pub fn new(scene: &Scene, resolution: f32) -> Self {
        let res = if resolution.is_finite() {
            resolution.max(MIN_RESOLUTION)
        } else {
            0.02
        };
        let mut g = SurfaceGrid {
            resolution: res,
            cells: Vec::new(),
            ranges: Vec::new(),
            aims: Vec::new(),
            bounds: Vec::new(),
        };
        for (si, s) in scene.surfaces.iter().enumerate() {
            let start = g.cells.len() as u32;
            let nx = ((2.0 * s.half_xy.x / res).floor() as usize).max(1);
            let ny = ((2.0 * s.half_xy.y / res).floor() as usize).max(1);
            for iy in 0..ny {
                for ix in 0..nx {
                    let lx = (ix as f32 + 0.5 - nx as f32 / 2.0) * res;
                    let ly = (iy as f32 + 0.5 - ny as f32 / 2.0) * res;
                    let xy = s.to_world(Vector2::new(lx, ly));
                    g.cells.push(GridCell {
                        center: Point3::new(xy.x, xy.y, s.z),
                        surface: si as u32,
                    });
                    g.aims.push([xy.x, xy.y, s.z + CELL_LIFT]);
                }
            }
            let r = (nx as f32 * res).hypot(ny as f32 * res) / 2.0 + res;
            g.bounds
                .push(([s.center_xy.x, s.center_xy.y, s.z + CELL_LIFT], r));
            g.ranges.push((start, g.cells.len() as u32));
        }
        g
    }

    pub fn len(&self) -> usize {
        self.cells.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// The point a cell's ray aims at.
    pub fn aim(&self, cell: usize) -> Option<[f32; 3]> {
        self.aims.get(cell).copied()
    }

    /// Indices of the cells under a box's footprint that lie on surfaces within 1 cm of its bottom.
    pub fn cells_under(&self, b: &OBox, out: &mut Vec<u32>) {
        out.clear();
        let bottom = b.center.z - b.half.z;
        for (i, c) in self.cells.iter().enumerate() {
            if (c.center.z - bottom).abs() <= 0.01 {
                let l = b.to_local(&Point3::new(c.center.x, c.center.y, b.center.z));
                if l.x.abs() <= b.half.x && l.y.abs() <= b.half.y {
                    out.push(i as u32);
                }
            }
        }
    }
}

/// Whether one cell is seen, testing every static and active box (no culling; for
/// a few scattered cells). Out-of-range indices are not seen.
pub fn grid_cell_visible(
    view: &View,
    grid: &SurfaceGrid,
    cell: usize,
    occ: &Occluders,
    others: &[OBox],
    active: u64,
) -> bool {
    let Some(p) = grid.aims.get(cell) else {
        return false;
    };
    if !view.in_frustum(p) {
        return false;
    }
    let o = view.origin;
    let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
    !blocked_all(&o, &d, occ, others, active)
}

/// All seen cells, appended in index order to `out` (cleared first). Surfaces
/// outside the frustum are skipped whole; occluders are culled per surface.
pub fn visible_grid_cells(
    view: &View,
    grid: &SurfaceGrid,
    occ: &Occluders,
    others: &[OBox],
    active: u64,
    out: &mut Vec<u32>,
) {
    out.clear();
    let o = view.origin;
    for (s, &(a, b)) in grid.ranges.iter().enumerate() {
        let (c, r) = grid.bounds[s];
        if !view.sphere_may_intersect(&c, r) {
            continue;
        }
        let q = RegionQuery::new(o, c, r, occ, others, active);
        for i in a..b {
            let p = &grid.aims[i as usize];
            if view.in_frustum(p) {
                let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
                if !q.blocked(&o, &d, occ, others, active) {
                    out.push(i);
                }
            }
        }
    }
}

/// The cells a view sees with only furniture occluding, as a bitset (bit `i % 64`
/// of word `i / 64`): precompute once per cached view, then test objects only
/// with [`grid_cell_visible_masked`] / [`visible_grid_cells_masked`].
pub fn static_grid_mask(view: &View, grid: &SurfaceGrid, occ: &Occluders) -> Vec<u64> {
    let mut mask = vec![0u64; grid.len().div_ceil(64)];
    let mut cells = Vec::new();
    visible_grid_cells(view, grid, occ, &[], 0, &mut cells);
    for i in cells {
        mask[i as usize / 64] |= 1 << (i % 64);
    }
    mask
}

#[inline(always)]
fn mask_bit(mask: &[u64], i: usize) -> bool {
    mask.get(i / 64).is_some_and(|w| w & (1 << (i % 64)) != 0)
}

/// One cell against a precomputed [`static_grid_mask`]: only the active objects are ray tested.
pub fn grid_cell_visible_masked(
    view: &View,
    grid: &SurfaceGrid,
    static_mask: &[u64],
    cell: usize,
    others: &[OBox],
    active: u64,
) -> bool {
    if !mask_bit(static_mask, cell) {
        return false;
    }
    let Some(p) = grid.aims.get(cell) else {
        return false;
    };
    let o = view.origin;
    let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
    !blocked_all(&o, &d, &Occluders::default(), others, active)
}

/// The subset `cells` that is seen, given a [`static_grid_mask`]; appended to `out` (cleared first).
/// Objects outside the frustum are dropped once for the whole subset.
pub fn visible_grid_subset_masked(
    view: &View,
    grid: &SurfaceGrid,
    static_mask: &[u64],
    cells: &[u32],
    others: &[OBox],
    active: u64,
    out: &mut Vec<u32>,
) {
    out.clear();
    let mut act = active;
    for (i, b) in others.iter().enumerate().take(64) {
        if !view.sphere_may_intersect(&[b.center.x, b.center.y, b.center.z], b.half.norm()) {
            act &= !(1u64 << i);
        }
    }
    let empty = Occluders::default();
    let o = view.origin;
    for &c in cells {
        if !mask_bit(static_mask, c as usize) {
            continue;
        }
        let Some(p) = grid.aims.get(c as usize) else {
            continue;
        };
        let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        if !blocked_all(&o, &d, &empty, others, act) {
            out.push(c);
        }
    }
}

/// All seen cells given a [`static_grid_mask`], objects culled per surface.
pub fn visible_grid_cells_masked(
    view: &View,
    grid: &SurfaceGrid,
    static_mask: &[u64],
    others: &[OBox],
    active: u64,
    out: &mut Vec<u32>,
) {
    out.clear();
    let o = view.origin;
    let empty = Occluders::default();
    for (s, &(a, b)) in grid.ranges.iter().enumerate() {
        let (c, r) = grid.bounds[s];
        if !view.sphere_may_intersect(&c, r) {
            continue;
        }
        let q = RegionQuery::new(o, c, r, &empty, others, active);
        for i in a..b {
            if !mask_bit(static_mask, i as usize) {
                continue;
            }
            let p = &grid.aims[i as usize];
            let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
            if !q.blocked(&o, &d, &empty, others, active) {
                out.push(i);
            }
        }
    }
}
