//! A thin wrapper over kiddo's immutable k-d tree on 3D points: nearest
//! neighbour and radius queries that neither allocate nor fail on an empty
//! cloud. Used by ICP (the prior map, built once), the map filter, clustering,
//! normal estimation and the grasp collision check.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

use crate::PerceptionError;

/// An index over a fixed set of points; item ids are indices into that set.
pub struct PointIndex {
    tree: Option<ImmutableKdTree<f32, 3>>,
    len: usize,
}

impl PointIndex {
    /// Builds the index. Non-finite points are refused: they would poison
    /// the tree's splits. An empty slice gives an empty index.
    pub fn new(points: &[Point3<f32>]) -> Result<Self, PerceptionError> {
        if points.is_empty() {
            return Ok(Self { tree: None, len: 0 });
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
        })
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
        let mut hit = false;
        self.for_each_within(p, radius, |_, _| hit = true);
        hit
    }

    /// The nearest point within `radius` (`(index, squared distance)`).
    /// Small radii use a radius query (cheap, see [`Self::any_within`]),
    /// large ones the exact nearest-neighbour search.
    #[inline]
    pub fn nearest_within(&self, p: &Point3<f32>, radius: f32) -> Option<(usize, f32)> {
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

    #[test]
    fn empty_and_nan_inputs() {
        let idx = PointIndex::new(&[]).unwrap();
        assert!(idx.nearest(&Point3::origin()).is_none());
        assert!(PointIndex::new(&[Point3::new(f32::NAN, 0.0, 0.0)]).is_err());
    }
}
