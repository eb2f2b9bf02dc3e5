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
///
/// `depth` is the frame's depth image or a filtered copy of it
/// ([`smooth_depth`]); it must have the frame's size.
pub fn frame_points(
    frame: &RgbdFrame,
    depth: &[f32],
    camera_pose: &Isometry3<f32>,
    stride: usize,
) -> Result<FrameCloud, PerceptionError> {
    let k = &frame.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if depth.len() != w * h || frame.color.len() != w * h {
        return Err(PerceptionError::MalformedFrame(format!(
            "{}x{} frame with {} depths and {} colours",
            w,
            h,
            depth.len(),
            frame.color.len()
        )));
    }
    let stride = stride.max(1);
    let mut out = FrameCloud::default();
    out.points.reserve(w * h / (stride * stride));
    out.colors.reserve(w * h / (stride * stride));
    for v in (0..h).step_by(stride) {
        for u in (0..w).step_by(stride) {
            let z = depth[v * w + u];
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

/// Edge-preserving smoothing of a depth image, in the spirit of KinectFusion's
/// bilateral pre-filter: each valid pixel gets the value at its centre of a
/// least-squares plane in inverse depth, `1/z = c + a du + b dv`, fitted to
/// the valid pixels of its `(2 radius + 1)^2` window whose depth is within
/// `max(tol_k z^2, min_tol)` of its own.
///
/// Why: the sensor's noise grows as `z^2` (sigma 1.8 cm at 3.5 m), and fused
/// far views made object clouds thicker than the object on each side:
/// boxes too deep to grasp (hidden_3's book; see docs/results.md, "Depth
/// smoothing and the grasp approach").
/// Neighbours across a depth edge (another surface) are left out, so edges
/// stay sharp. Inverse depth is linear in the pixel coordinates on any plane,
/// so the fit is exact for planes seen at any angle and with a one-sided
/// neighbourhood (next to an edge), where a plain mean of depths is biased
/// (it moved a noise-free synthetic frame's ICP fix by 1.2 cm). A pixel whose
/// neighbours do not span a plane (a line of pixels: a thin structure, or a
/// surface so steep that its neighbours fall outside the tolerance) keeps its
/// depth, as do invalid pixels (0, non-finite). `out` is reused between frames.
pub fn smooth_depth(
    depth: &[f32],
    width: usize,
    radius: usize,
    tol_k: f32,
    min_tol: f32,
    out: &mut Vec<f32>,
) {
    out.clear();
    out.extend_from_slice(depth);
    if radius == 0 || width == 0 {
        return;
    }
    let height = depth.len() / width;
    let pad = Padded::new(depth, width, height, radius);
    let full = ((2 * radius + 1) * (2 * radius + 1)) as f32;
    for v in 0..height {
        for u0 in (0..width).step_by(LANES) {
            let sums = pad.window_sums(u0, v, tol_k, min_tol);
            for (lane, s) in sums.iter().enumerate().take(width - u0) {
                let i = v * width + u0 + lane;
                if !valid_depth(depth[i]) {
                    continue;
                }
                if let Some(z) = s.fitted_depth(full) {
                    out[i] = z;
                }
            }
        }
    }
}

/// Pixels whose windows [`smooth_depth`] sums side by side: the lanes are
/// independent, so the adds vectorise while each lane keeps the window's
/// row-major order of adds.
const LANES: usize = 4;

fn valid_depth(z: f32) -> bool {
    z.is_finite() && z > 0.0
}

/// The depth frame and its inverse with `radius` invalid pixels (depth 0)
/// around it and `LANES` more on the right, so that every window reads in
/// bounds and a neighbour outside the frame fails the depth test like a hole.
struct Padded {
    depth: Vec<f32>,
    inverse: Vec<f32>,
    stride: usize,
    radius: usize,
}

impl Padded {
    fn new(depth: &[f32], width: usize, height: usize, radius: usize) -> Self {
        let stride = width + 2 * radius + LANES;
        let mut pd = vec![0.0f32; stride * (height + 2 * radius)];
        let mut pi = vec![0.0f32; pd.len()];
        for v in 0..height {
            let row = (v + radius) * stride + radius;
            for u in 0..width {
                let z = depth[v * width + u];
                if valid_depth(z) {
                    pd[row + u] = z;
                    pi[row + u] = 1.0 / z;
                }
            }
        }
        Self {
            depth: pd,
            inverse: pi,
            stride,
            radius,
        }
    }

    /// The fit's sums for the pixels `(u0 .. u0 + LANES, v)`. A neighbour that
    /// fails the depth test adds an exact zero, so the sums equal those of
    /// the kept neighbours alone; the offset sums are small integers (exact
    /// in f32, in any order) and the inverse-depth sums keep the row-major
    /// order. On x86_64 the lanes are one SSE2 register (LLVM left them
    /// scalar, branching per lane); the same IEEE adds and multiplies in the
    /// same order, so both paths give the same bits.
    #[inline]
    fn window_sums(&self, u0: usize, v: usize, tol_k: f32, min_tol: f32) -> [FitSums; LANES] {
        let centre = (v + self.radius) * self.stride + self.radius + u0;
        let z: [f32; LANES] = std::array::from_fn(|l| self.depth[centre + l]);
        let tol: [f32; LANES] = std::array::from_fn(|l| (tol_k * z[l] * z[l]).max(min_tol));
        // SAFETY: SSE2 is part of the x86_64 baseline, always present.
        #[cfg(target_arch = "x86_64")]
        let acc = unsafe { self.lane_sums_sse2(centre, z, tol) };
        #[cfg(not(target_arch = "x86_64"))]
        let acc = self.lane_sums(centre, z, tol);
        std::array::from_fn(|l| FitSums {
            n: acc[0][l],
            su: acc[1][l],
            sv: acc[2][l],
            suu: acc[3][l],
            svv: acc[4][l],
            suv: acc[5][l],
            r0: acc[6][l],
            ru: acc[7][l],
            rv: acc[8][l],
        })
    }

    /// The offsets of a window, row-major, with the neighbour's index delta.
    fn offsets(&self) -> impl Iterator<Item = (isize, f32, f32)> + use<> {
        let (r, stride) = (self.radius as i32, self.stride as isize);
        (-r..=r).flat_map(move |dv| {
            (-r..=r).map(move |du| (dv as isize * stride + du as isize, du as f32, dv as f32))
        })
    }

    /// The sums `[n, su, sv, suu, svv, suv, r0, ru, rv]` per lane, portably.
    #[cfg_attr(target_arch = "x86_64", allow(dead_code))]
    fn lane_sums(&self, centre: usize, z: [f32; LANES], tol: [f32; LANES]) -> [[f32; LANES]; 9] {
        let mut acc = [[0.0f32; LANES]; 9];
        for (delta, du, dv) in self.offsets() {
            let at = (centre as isize + delta) as usize;
            for l in 0..LANES {
                let (zn, w) = (self.depth[at + l], self.inverse[at + l]);
                // `zn > 0` and the tolerance imply a finite, valid depth
                let take = (zn > 0.0) & ((zn - z[l]).abs() <= tol[l]);
                let (t, w) = if take { (1.0f32, w) } else { (0.0, 0.0) };
                for (a, x) in acc.iter_mut().zip([
                    t,
                    t * du,
                    t * dv,
                    t * (du * du),
                    t * (dv * dv),
                    t * (du * dv),
                    w,
                    w * du,
                    w * dv,
                ]) {
                    a[l] += x;
                }
            }
        }
        acc
    }

    /// [`Self::lane_sums`] with the lanes in one SSE2 register.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "sse2")]
    fn lane_sums_sse2(
        &self,
        centre: usize,
        z: [f32; LANES],
        tol: [f32; LANES],
    ) -> [[f32; LANES]; 9] {
        use std::arch::x86_64::*;
        let load = |s: &[f32]| _mm_set_ps(s[3], s[2], s[1], s[0]);
        let (zc, tolc) = (load(&z), load(&tol));
        let (zero, one, sign) = (_mm_setzero_ps(), _mm_set1_ps(1.0), _mm_set1_ps(-0.0));
        let mut acc = [zero; 9];
        for (delta, du, dv) in self.offsets() {
            let at = (centre as isize + delta) as usize;
            let zn = load(&self.depth[at..at + LANES]);
            let w = load(&self.inverse[at..at + LANES]);
            let near = _mm_cmple_ps(_mm_andnot_ps(sign, _mm_sub_ps(zn, zc)), tolc);
            let take = _mm_and_ps(_mm_cmpgt_ps(zn, zero), near);
            let (t, w) = (_mm_and_ps(take, one), _mm_and_ps(take, w));
            let (du, dv) = (_mm_set1_ps(du), _mm_set1_ps(dv));
            let terms = [
                t,
                _mm_mul_ps(t, du),
                _mm_mul_ps(t, dv),
                _mm_mul_ps(t, _mm_mul_ps(du, du)),
                _mm_mul_ps(t, _mm_mul_ps(dv, dv)),
                _mm_mul_ps(t, _mm_mul_ps(du, dv)),
                w,
                _mm_mul_ps(w, du),
                _mm_mul_ps(w, dv),
            ];
            for (a, x) in acc.iter_mut().zip(terms) {
                *a = _mm_add_ps(*a, x);
            }
        }
        acc.map(|a| {
            [
                _mm_cvtss_f32(a),
                _mm_cvtss_f32(_mm_shuffle_ps::<0b01_01_01_01>(a, a)),
                _mm_cvtss_f32(_mm_shuffle_ps::<0b10_10_10_10>(a, a)),
                _mm_cvtss_f32(_mm_shuffle_ps::<0b11_11_11_11>(a, a)),
            ]
        })
    }
}

/// The normal equations of one pixel's plane fit, offsets relative to it.
struct FitSums {
    n: f32,
    su: f32,
    sv: f32,
    suu: f32,
    svv: f32,
    suv: f32,
    r0: f32,
    ru: f32,
    rv: f32,
}

impl FitSums {
    /// The fitted plane's depth at the pixel; `None` when the neighbours do
    /// not span a plane or the fit is not a depth.
    fn fitted_depth(&self, full: f32) -> Option<f32> {
        let FitSums {
            n,
            su,
            sv,
            suu,
            svv,
            suv,
            r0,
            ru,
            rv,
        } = *self;
        let inv = if n == full {
            // a whole window is symmetric: the fit's centre value is the mean
            r0 / n
        } else {
            // the neighbours' offsets span a plane when their covariance
            // is not degenerate (3 pixels in an L: determinant 0.037)
            let (mu, mv) = (su / n, sv / n);
            let cov_det = (suu / n - mu * mu) * (svv / n - mv * mv) - (suv / n - mu * mv).powi(2);
            if cov_det <= 0.01 {
                return None;
            }
            // Cramer's rule for the intercept of [n su sv; su suu suv; sv suv svv] x = r
            let det = n * (suu * svv - suv * suv) - su * (su * svv - suv * sv)
                + sv * (su * suv - suu * sv);
            let num = r0 * (suu * svv - suv * suv) - su * (ru * svv - suv * rv)
                + sv * (ru * suv - suu * rv);
            num / det
        };
        (inv > 0.0 && inv.is_finite()).then(|| 1.0 / inv)
    }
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

    /// Two fronto-parallel planes 10 cm apart with sigma 1.8 cm noise:
    /// smoothing cuts the noise at least threefold and keeps the step.
    #[test]
    fn smoothing_reduces_depth_noise_and_keeps_edges() {
        use rand::SeedableRng;
        let (w, h) = (60usize, 40usize);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let truth = |u: usize| if u < w / 2 { 3.4 } else { 3.5 };
        let mut depth = Vec::with_capacity(w * h);
        for _v in 0..h {
            for u in 0..w {
                let g = world::render::std_normal(&mut rng);
                depth.push(truth(u) + 0.018 * g);
            }
        }
        depth[5 * w + 5] = 0.0; // no return stays no return
        let mut out = Vec::new();
        smooth_depth(&depth, w, 2, 0.0045, 0.01, &mut out);
        assert_eq!(out[5 * w + 5], 0.0);
        let rms = |d: &[f32]| {
            let (mut s, mut n) = (0.0f32, 0);
            for v in 0..h {
                for u in 0..w {
                    if d[v * w + u] > 0.0 {
                        s += (d[v * w + u] - truth(u)).powi(2);
                        n += 1;
                    }
                }
            }
            (s / n as f32).sqrt()
        };
        let (before, after) = (rms(&depth), rms(&out));
        assert!(
            before > 0.016 && after < before / 3.0,
            "{before} -> {after}"
        );
        // the pixels next to the step keep their side's depth
        let mean_col = |u: usize| (0..h).map(|v| out[v * w + u]).sum::<f32>() / h as f32;
        assert!((mean_col(w / 2 - 1) - 3.4).abs() < 0.01);
        assert!((mean_col(w / 2) - 3.5).abs() < 0.01);
    }

    /// A noise-free slanted plane (inverse depth linear in the pixel) beside
    /// a nearer one: the fit returns the depths unchanged, next to the edge too.
    #[test]
    fn smoothing_keeps_slanted_planes_exact() {
        let (w, h) = (40usize, 30usize);
        let z = |u: usize, v: usize| {
            if u < 25 {
                1.0 / (0.25 + 0.004 * u as f32 + 0.006 * v as f32)
            } else {
                1.5
            }
        };
        let depth: Vec<f32> = (0..w * h).map(|i| z(i % w, i / w)).collect();
        let mut out = Vec::new();
        smooth_depth(&depth, w, 2, 0.0045, 0.01, &mut out);
        for (i, (a, b)) in depth.iter().zip(&out).enumerate() {
            assert!((a - b).abs() < 2e-4 * a, "pixel {i}: {a} -> {b}");
        }
    }

    /// The plain form of the fit (branch per neighbour, float sums of the
    /// offsets), as it stood before the branch-free loop.
    fn smooth_depth_plain(depth: &[f32], width: usize, radius: usize) -> Vec<f32> {
        let (tol_k, min_tol) = (0.0045f32, 0.01f32);
        let mut out = depth.to_vec();
        let height = depth.len() / width;
        let valid = |z: f32| z.is_finite() && z > 0.0;
        let full = ((2 * radius + 1) * (2 * radius + 1)) as f32;
        for v in 0..height {
            for u in 0..width {
                let z = depth[v * width + u];
                if !valid(z) {
                    continue;
                }
                let tol = (tol_k * z * z).max(min_tol);
                let mut a = [0.0f32; 9];
                for vv in v.saturating_sub(radius)..(v + radius + 1).min(height) {
                    for uu in u.saturating_sub(radius)..(u + radius + 1).min(width) {
                        let zn = depth[vv * width + uu];
                        if valid(zn) && (zn - z).abs() <= tol {
                            let (du, dv, w) =
                                (uu as f32 - u as f32, vv as f32 - v as f32, 1.0 / zn);
                            for (x, d) in a.iter_mut().zip([
                                1.0,
                                du,
                                dv,
                                du * du,
                                dv * dv,
                                du * dv,
                                w,
                                w * du,
                                w * dv,
                            ]) {
                                *x += d;
                            }
                        }
                    }
                }
                let [n, su, sv, suu, svv, suv, r0, ru, rv] = a;
                let inv = if n == full {
                    r0 / n
                } else {
                    let (mu, mv) = (su / n, sv / n);
                    let cov_det =
                        (suu / n - mu * mu) * (svv / n - mv * mv) - (suv / n - mu * mv).powi(2);
                    if cov_det <= 0.01 {
                        continue;
                    }
                    let det = n * (suu * svv - suv * suv) - su * (su * svv - suv * sv)
                        + sv * (su * suv - suu * sv);
                    let num = r0 * (suu * svv - suv * suv) - su * (ru * svv - suv * rv)
                        + sv * (ru * suv - suu * rv);
                    num / det
                };
                if inv > 0.0 && inv.is_finite() {
                    out[v * width + u] = 1.0 / inv;
                }
            }
        }
        out
    }

    /// The branch-free loop gives the plain fit's depths bit for bit on a
    /// frame with noise, steps, slivers, holes and non-finite pixels.
    #[test]
    fn smoothing_matches_the_plain_fit_bit_for_bit() {
        use rand::{RngExt, SeedableRng};
        let (w, h) = (64usize, 48usize);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(21);
        let depth: Vec<f32> = (0..w * h)
            .map(|i| {
                let (u, v) = (i % w, i / w);
                match rng.random_range(0..40) {
                    0 => 0.0,
                    1 => f32::NAN,
                    2 => f32::INFINITY,
                    3 => -1.0,
                    _ => {
                        let base = if (u / 7 + v / 5) % 3 == 0 { 1.2 } else { 2.9 };
                        base + 0.002 * u as f32 + 0.02 * rng.random::<f32>()
                    }
                }
            })
            .collect();
        let mut out = Vec::new();
        smooth_depth(&depth, w, 2, 0.0045, 0.01, &mut out);
        let plain = smooth_depth_plain(&depth, w, 2);
        let changed = plain
            .iter()
            .zip(&depth)
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count();
        assert!(changed > w * h / 2, "the fit moved only {changed} pixels");
        for (i, (a, b)) in out.iter().zip(&plain).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "pixel {i}: {a} against {b}");
        }
        // the portable lanes and the SSE2 ones agree bit for bit
        let pad = Padded::new(&depth, w, h, 2);
        for v in 0..h {
            for u0 in (0..w).step_by(LANES) {
                let centre = (v + 2) * pad.stride + 2 + u0;
                let z: [f32; LANES] = std::array::from_fn(|l| pad.depth[centre + l]);
                let tol = z.map(|z| (0.0045 * z * z).max(0.01));
                let portable = pad.lane_sums(centre, z, tol);
                #[cfg(target_arch = "x86_64")]
                {
                    let simd = unsafe { pad.lane_sums_sse2(centre, z, tol) };
                    assert_eq!(
                        portable.map(|a| a.map(f32::to_bits)),
                        simd.map(|a| a.map(f32::to_bits))
                    );
                }
                assert!(portable[0].iter().all(|&n| n <= 25.0));
            }
        }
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
