//! Point-cloud helpers shared by the stages: back-projection of an RGB-D
//! frame, voxel down-sampling, PCA normals.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Vector3};
use world::RgbdFrame;

use crate::{PerceptionError, PointIndex};

/// A frame's valid returns in the world frame (under some camera pose).
#[derive(Clone, Debug, Default)]
pub struct FrameCloud {
    /// World points.
    pub points: Vec<Point3<f32>>,
    /// Their colours.
    pub colors: Vec<[u8; 3]>,
}

/// Back-projects every pixel with a valid depth (finite, inside the sensor's
/// `[near, far]`; `0` is no return) through `camera_pose` into the world, taking
/// every `stride`-th pixel in both directions. Why: the input to Algorithm 7's
/// line 1 (ICP) and line 2 (fusion).
pub fn frame_points(
    frame: &RgbdFrame,
    camera_pose: &Isometry3<f32>,
    stride: usize,
) -> Result<FrameCloud, PerceptionError> {
    let k = &frame.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if frame.depth.len() != w * h || frame.color.len() != w * h {
        return Err(PerceptionError::MalformedFrame(format!(
            "{}x{} frame with {} depths and {} colours",
            w,
            h,
            frame.depth.len(),
            frame.color.len()
        )));
    }
    let stride = stride.max(1);
    let mut out = FrameCloud::default();
    out.points.reserve(w * h / (stride * stride));
    out.colors.reserve(w * h / (stride * stride));
    for v in (0..h).step_by(stride) {
        for u in (0..w).step_by(stride) {
            let z = frame.depth[v * w + u];
            if !z.is_finite() || z < k.near || z > k.far || z <= 0.0 {
                continue;
            }
            let pc = k.unproject(u as f32 + 0.5, v as f32 + 0.5, z);
            out.points.push(camera_pose * pc);
            out.colors.push(frame.color[v * w + u]);
        }
    }
    Ok(out)
}

/// Integer voxel coordinates of `p` for voxel size `voxel`.
#[inline]
pub fn voxel_key(p: &Point3<f32>, voxel: f32) -> (i32, i32, i32) {
    (
        (p.x / voxel).floor() as i32,
        (p.y / voxel).floor() as i32,
        (p.z / voxel).floor() as i32,
    )
}

/// One centroid per occupied voxel (order of first occupation, so the result
/// is deterministic). Why: ICP's scan is thinned to a uniform density so that
/// near surfaces do not dominate the fit.
pub fn voxel_downsample(points: &[Point3<f32>], voxel: f32) -> Vec<Point3<f32>> {
    if voxel <= 0.0 {
        return points.to_vec();
    }
    let mut slot: HashMap<(i32, i32, i32), usize> = HashMap::with_capacity(points.len() / 4);
    let mut sums: Vec<(Vector3<f32>, u32)> = Vec::new();
    for p in points {
        let i = *slot.entry(voxel_key(p, voxel)).or_insert_with(|| {
            sums.push((Vector3::zeros(), 0));
            sums.len() - 1
        });
        sums[i].0 += p.coords;
        sums[i].1 += 1;
    }
    sums.into_iter()
        .map(|(s, n)| Point3::from(s / n as f32))
        .collect()
}

/// Mean and covariance of the points `idx` of `points`.
pub fn mean_cov(
    points: &[Point3<f32>],
    idx: impl Iterator<Item = usize> + Clone,
) -> Option<(Point3<f32>, Matrix3<f32>)> {
    let mut n = 0usize;
    let mut s = Vector3::zeros();
    for i in idx.clone() {
        s += points[i].coords;
        n += 1;
    }
    if n == 0 {
        return None;
    }
    let m = s / n as f32;
    let mut c = Matrix3::zeros();
    for i in idx {
        let d = points[i].coords - m;
        c += d * d.transpose();
    }
    Some((Point3::from(m), c / n as f32))
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix and
/// the "surface variation" lambda_min / trace (0 = perfectly planar).
pub fn smallest_eigvec(c: &Matrix3<f32>) -> (Vector3<f32>, f32) {
    let e = SymmetricEigen::new(*c);
    let (mut k, mut lo) = (0, f32::INFINITY);
    for i in 0..3 {
        if e.eigenvalues[i] < lo {
            lo = e.eigenvalues[i];
            k = i;
        }
    }
    let tr = e.eigenvalues.sum().max(1e-12);
    let n = e.eigenvectors.column(k).into_owned();
    let norm = n.norm();
    if !norm.is_finite() || norm < 1e-9 {
        return (Vector3::z(), 1.0);
    }
    (n / norm, (lo / tr).max(0.0))
}

/// PCA normals: for each point, the smallest-eigenvalue direction of its
/// neighbours within `radius` (at least 3 of them, else `None`). Why: the
/// point-to-plane ICP metric (Algorithm 7, line 1) and the antipodal grasp
/// test (line 7) both need surface normals; they are unoriented here.
pub fn pca_normals(
    points: &[Point3<f32>],
    index: &PointIndex,
    radius: f32,
) -> Vec<Option<Vector3<f32>>> {
    let mut nb: Vec<usize> = Vec::with_capacity(64);
    points
        .iter()
        .map(|p| {
            nb.clear();
            index.for_each_within(p, radius, |i, _| nb.push(i));
            if nb.len() < 3 {
                return None;
            }
            let (_, c) = mean_cov(points, nb.iter().copied())?;
            Some(smallest_eigvec(&c).0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_of_a_plane_are_vertical() {
        let pts: Vec<Point3<f32>> = (0..400)
            .map(|i| Point3::new((i % 20) as f32 * 0.01, (i / 20) as f32 * 0.01, 0.3))
            .collect();
        let idx = PointIndex::new(&pts).unwrap();
        let ns = pca_normals(&pts, &idx, 0.025);
        for n in ns.iter().flatten() {
            assert!(n.z.abs() > 0.999, "{n:?}");
        }
        assert!(ns.iter().filter(|n| n.is_some()).count() == 400);
    }

    #[test]
    fn downsample_merges_a_voxel() {
        let pts = vec![
            Point3::new(0.001, 0.001, 0.001),
            Point3::new(0.003, 0.003, 0.003),
            Point3::new(0.5, 0.0, 0.0),
        ];
        let d = voxel_downsample(&pts, 0.01);
        assert_eq!(d.len(), 2);
        assert!((d[0].x - 0.002).abs() < 1e-6);
    }
}
