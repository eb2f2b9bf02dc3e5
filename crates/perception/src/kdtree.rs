//! A thin wrapper over kiddo's immutable k-d tree on 3D points: nearest
//! neighbour and radius queries that neither allocate nor fail on an empty
//! cloud. Used by ICP (the prior map, built once), the map filter, clustering,
//! normal estimation and the grasp collision check. An index over a fixed
//! map can also carry a uniform grid ([`PointIndex::with_grid`]) that answers
//! the small-radius nearest queries of ICP and the map filter, the bulk of
//! their cost, without the tree's descent.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

use crate::PerceptionError;

/// An index over a fixed set of points; item ids are indices into that set.
pub struct PointIndex {
    tree: Option<ImmutableKdTree<f32, 3>>,
    len: usize,
    grid: Option<CellGrid>,
}

impl PointIndex {
    /// Builds the index. Non-finite points are refused: they would poison
    /// the tree's splits. An empty slice gives an empty index.
    pub fn new(points: &[Point3<f32>]) -> Result<Self, PerceptionError> {
        if points.is_empty() {
            return Ok(Self {
                tree: None,
                len: 0,
                grid: None,
            });
        }
        if points
            .iter()
            .any(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(PerceptionError::KdTree("non-finite point".into()));
        }
        if points.len() > u32::MAX as usize {
            return Err(PerceptionError::KdTree("too many points".into()));
        }
        let raw: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&raw)
            .map_err(|e| PerceptionError::KdTree(format!("{e:?}")))?;
        Ok(Self {
            tree: Some(tree),
            len: points.len(),
            grid: None,
        })
    }

    /// The index plus a grid of `cell`-sized cubes that answers
    /// [`Self::nearest_within`] for radii up to `cell` (the grid is left out
    /// when the points' bounding box would need more than 2^24 cells). For a
    /// set built once and queried often: the prior map.
    pub fn with_grid(points: &[Point3<f32>], cell: f32) -> Result<Self, PerceptionError> {
        let mut index = Self::new(points)?;
        if cell > 0.0 && cell.is_finite() {
            index.grid = CellGrid::new(points, cell);
        }
        Ok(index)
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the index holds no points.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The nearest indexed point: `(index, squared distance)`, `None` when empty.
    #[inline]
    pub fn nearest(&self, p: &Point3<f32>) -> Option<(usize, f32)> {
        let tree = self.tree.as_ref()?;
        let r = tree
            .query(&[p.x, p.y, p.z])
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute();
        Some((r.item as usize, r.distance))
    }

    /// Calls `visit(index, squared distance)` for every point within `radius`
    /// of `p` (unordered, no allocation).
    #[inline]
    pub fn for_each_within(&self, p: &Point3<f32>, radius: f32, mut visit: impl FnMut(usize, f32)) {
        if let Some(tree) = self.tree.as_ref() {
            tree.query(&[p.x, p.y, p.z])
                .within::<SquaredEuclidean<f32>>(radius * radius)
                .unsorted()
                .visit(|r| visit(r.item as usize, r.distance));
        }
    }

    /// Number of points within `radius` of `p`, stopping early past `cap`.
    pub fn count_within(&self, p: &Point3<f32>, radius: f32, cap: usize) -> usize {
        let mut n = 0;
        self.for_each_within(p, radius, |_, _| n += 1);
        n.min(cap)
    }

    /// Whether any point lies within `radius` of `p`. A radius query, not
    /// a nearest-neighbour one: for points far from the cloud the bounded
    /// ball prunes at once, far cheaper than a nearest-neighbour search.
    #[inline]
    pub fn any_within(&self, p: &Point3<f32>, radius: f32) -> bool {
        if let Some(g) = self.grid.as_ref().filter(|g| radius <= g.cell) {
            return g.nearest_within(p, radius).is_some();
        }
        let mut hit = false;
        self.for_each_within(p, radius, |_, _| hit = true);
        hit
    }

    /// The nearest point within `radius` (`(index, squared distance)`).
    /// Small radii use the grid when there is one, else a radius query
    /// (cheap, see [`Self::any_within`]); large ones the exact
    /// nearest-neighbour search. Among points at exactly the same distance
    /// the one returned depends on the path.
    #[inline]
    pub fn nearest_within(&self, p: &Point3<f32>, radius: f32) -> Option<(usize, f32)> {
        if let Some(g) = self.grid.as_ref().filter(|g| radius <= g.cell) {
            return g.nearest_within(p, radius);
        }
        if radius > 0.06 {
            return self.nearest(p).filter(|&(_, d2)| d2 <= radius * radius);
        }
        let mut best: Option<(usize, f32)> = None;
        self.for_each_within(p, radius, |i, d2| {
            if best.is_none_or(|(_, b)| d2 < b) {
                best = Some((i, d2));
            }
        });
        best
    }
}

/// Points bucketed by a uniform grid of cubes over their bounding box, in
/// cell order, so that the cells of one x-run are one contiguous slice.
struct CellGrid {
    origin: [f32; 3],
    cell: f32,
    dims: [usize; 3],
    /// `starts[c] .. starts[c + 1]`: cell `c`'s points in `pts` and `ids`.
    starts: Vec<u32>,
    pts: Vec<[f32; 3]>,
    ids: Vec<u32>,
}

impl CellGrid {
    const MAX_CELLS: usize = 1 << 24;

    fn new(points: &[Point3<f32>], cell: f32) -> Option<Self> {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in points {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let dims: [usize; 3] = std::array::from_fn(|k| ((hi[k] - lo[k]) / cell) as usize + 1);
        let n_cells = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d))?;
        if n_cells > Self::MAX_CELLS {
            return None;
        }
        let mut grid = Self {
            origin: lo,
            cell,
            dims,
            starts: vec![0; n_cells + 1],
            pts: Vec::with_capacity(points.len()),
            ids: Vec::with_capacity(points.len()),
        };
        let cells: Vec<usize> = points
            .iter()
            .map(|p| {
                let [x, y, z] = std::array::from_fn(|k| grid.coord(p[k], k));
                grid.flat(x, y, z)
            })
            .collect();
        for &c in &cells {
            grid.starts[c + 1] += 1;
        }
        for c in 0..n_cells {
            grid.starts[c + 1] += grid.starts[c];
        }
        // a stable counting sort: within a cell, the input order
        let mut next: Vec<u32> = grid.starts[..n_cells].to_vec();
        grid.pts.resize(points.len(), [0.0; 3]);
        grid.ids.resize(points.len(), 0);
        for (i, (&c, p)) in cells.iter().zip(points).enumerate() {
            let at = next[c] as usize;
            next[c] += 1;
            grid.pts[at] = [p.x, p.y, p.z];
            grid.ids[at] = i as u32;
        }
        Some(grid)
    }

    /// The cell coordinate of `v` along axis `k`, clamped into the grid.
    #[inline]
    fn coord(&self, v: f32, k: usize) -> usize {
        (((v - self.origin[k]) / self.cell).max(0.0) as usize).min(self.dims[k] - 1)
    }

    #[inline]
    fn flat(&self, x: usize, y: usize, z: usize) -> usize {
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    /// The nearest point within `radius` (at most the cell size): the cells
    /// that the ball's bounding box touches, one slice per (y, z) row. The
    /// squared distance is summed as the tree sums it (x, then y, then z).
    #[inline]
    fn nearest_within(&self, p: &Point3<f32>, radius: f32) -> Option<(usize, f32)> {
        let r2 = radius * radius;
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for k in 0..3 {
            let max = self.origin[k] + self.cell * self.dims[k] as f32;
            if p[k] + radius < self.origin[k] || p[k] - radius > max {
                return None;
            }
            lo[k] = self.coord(p[k] - radius, k);
            hi[k] = self.coord(p[k] + radius, k);
        }
        let mut best: Option<(usize, f32)> = None;
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                let a = self.starts[self.flat(lo[0], y, z)] as usize;
                let b = self.starts[self.flat(hi[0], y, z) + 1] as usize;
                for (q, &id) in self.pts[a..b].iter().zip(&self.ids[a..b]) {
                    let (dx, dy, dz) = (p.x - q[0], p.y - q[1], p.z - q[2]);
                    let d2 = dx * dx + dy * dy + dz * dz;
                    if d2 <= r2 && best.is_none_or(|(_, b)| d2 < b) {
                        best = Some((id as usize, d2));
                    }
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_and_radius_on_a_line() {
        let pts: Vec<Point3<f32>> = (0..100)
            .map(|i| Point3::new(i as f32 * 0.01, 0.0, 0.0))
            .collect();
        let idx = PointIndex::new(&pts).unwrap();
        let (i, d2) = idx.nearest(&Point3::new(0.503, 0.0, 0.0)).unwrap();
        assert_eq!(i, 50);
        assert!((d2 - 0.003f32.powi(2)).abs() < 1e-7);
        let mut hits = Vec::new();
        idx.for_each_within(&Point3::new(0.5, 0.0, 0.0), 0.0251, |i, _| hits.push(i));
        hits.sort();
        assert_eq!(hits, vec![48, 49, 50, 51, 52]);
        assert_eq!(
            idx.nearest_within(&Point3::new(0.503, 0.01, 0.0), 0.05)
                .map(|r| r.0),
            Some(50)
        );
        assert_eq!(
            idx.nearest_within(&Point3::new(0.503, 0.2, 0.0), 0.05),
            None
        );
        assert!(idx.any_within(&Point3::new(0.503, 0.0, 0.0), 0.004));
        assert!(!idx.any_within(&Point3::new(0.503, 0.0, 0.0), 0.002));
    }

    /// The grid answers what the tree answers: the same nearest point and
    /// squared distance (bit for bit) within every radius up to its cell, on
    /// a jittered lattice like the prior map's, queried inside and outside.
    #[test]
    fn the_grid_finds_the_trees_nearest() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(4);
        let pts: Vec<Point3<f32>> = (0..6000)
            .map(|i| {
                let (x, y) = ((i % 60) as f32 * 0.02, (i / 60 % 50) as f32 * 0.02);
                let z = if i < 3000 {
                    0.75
                } else {
                    0.3 + 0.02 * (i % 7) as f32
                };
                Point3::new(x + 0.004 * rng.random::<f32>(), y, z)
            })
            .collect();
        let tree = PointIndex::new(&pts).unwrap();
        let grid = PointIndex::with_grid(&pts, 0.06).unwrap();
        assert!(grid.grid.is_some());
        let mut found = 0;
        for _ in 0..5000 {
            let q = Point3::new(
                rng.random_range(-0.2..1.4f32),
                rng.random_range(-0.2..1.2f32),
                rng.random_range(0.2..0.9f32),
            );
            for r in [0.01f32, 0.03, 0.045, 0.06] {
                let (a, b) = (tree.nearest_within(&q, r), grid.nearest_within(&q, r));
                assert_eq!(
                    a.map(|x| (x.0, x.1.to_bits())),
                    b.map(|x| (x.0, x.1.to_bits())),
                    "{q:?} {r}"
                );
                assert_eq!(tree.any_within(&q, r), grid.any_within(&q, r));
                found += usize::from(a.is_some());
            }
        }
        assert!(found > 2000, "only {found} queries found a point");
        // beyond its cell the grid hands over to the tree
        let q = Point3::new(0.5, 0.5, 0.6);
        assert_eq!(grid.nearest_within(&q, 0.2), tree.nearest_within(&q, 0.2));
    }

    #[test]
    fn empty_and_nan_inputs() {
        let idx = PointIndex::new(&[]).unwrap();
        assert!(idx.nearest(&Point3::origin()).is_none());
        assert!(PointIndex::new(&[Point3::new(f32::NAN, 0.0, 0.0)]).is_err());
    }
}
