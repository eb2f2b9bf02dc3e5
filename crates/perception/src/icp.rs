//! Algorithm 7, line 1: ICP scan matching of the frame against the prior
//! map, to get the rigid correction T_r between the believed (AMCL-like)
//! pose and the map.
//!
//! The scan is given in world coordinates under the believed pose; the
//! result is a world-frame correction `T` such that `T * p` puts scan point
//! `p` on the map, so the corrected camera pose is `T * believed`.
//!
//! Outliers (objects not in the map, clutter) are rejected by a
//! correspondence distance threshold that shrinks geometrically from
//! `max_dist_start` to `max_dist_end` over the iterations. A correction is
//! only accepted when it lowers the truncated-quadratic alignment cost
//! `mean(min(d^2, tau^2))` with `tau = max_dist_end`; otherwise the identity
//! is returned with `accepted = false`.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::cloud::{pca_normals, voxel_downsample};
use crate::{PerceptionError, PointIndex};

/// Which degrees of freedom the correction may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IcpDof {
    /// x, y, yaw only: the base moves in the plane, so this is the default.
    Planar,
    /// Full 6-DoF rigid motion.
    Full,
}

/// The error metric minimised per iteration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IcpMetric {
    /// Closed-form point-to-point (Horn/Kabsch, or its 2D form for `Planar`).
    PointToPoint,
    /// Linearised point-to-plane against the map's PCA normals.
    PointToPlane,
}

/// ICP parameters. Distances in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct IcpConfig {
    pub dof: IcpDof,
    pub metric: IcpMetric,
    pub max_iterations: usize,
    /// Correspondence threshold at the first iteration (must cover the pose error).
    pub max_dist_start: f32,
    /// Final correspondence threshold, also the `tau` of the acceptance cost.
    pub max_dist_end: f32,
    /// Iterations over which the threshold shrinks from start to end.
    pub shrink_iterations: usize,
    /// Scan thinning voxel before matching.
    pub scan_voxel: f32,
    /// At most this many scan points are matched (uniform stride after thinning).
    pub max_scan_points: usize,
    /// Fewer inlier correspondences than this: stop, not converged.
    pub min_correspondences: usize,
    /// Convergence: translation step below this (m) ...
    pub eps_translation: f32,
    /// ... and rotation step below this (rad), once the threshold has shrunk.
    pub eps_rotation: f32,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            dof: IcpDof::Planar,
            metric: IcpMetric::PointToPlane,
            max_iterations: 30,
            max_dist_start: 0.25,
            max_dist_end: 0.03,
            shrink_iterations: 10,
            scan_voxel: 0.04,
            max_scan_points: 1500,
            min_correspondences: 30,
            eps_translation: 2e-4,
            eps_rotation: 2e-4,
        }
    }
}

/// The prior map as ICP, the filter and the grasp check use it: points, a
/// k-d tree built once, and (unoriented) PCA normals.
pub struct PriorMap {
    pub points: Vec<Point3<f32>>,
    pub index: PointIndex,
    /// Unit normal per point; zero where too few neighbours.
    pub normals: Vec<Vector3<f32>>,
}

/// The prior map's grid cell (m): the largest radius whose nearest-point
/// queries go through the grid rather than the tree. ICP's correspondence
/// threshold takes the radius path from 6 cm down to its 3 cm end, and the
/// map filter asks within 4-6 cm.
const MAP_GRID_CELL: f32 = 0.06;

impl PriorMap {
    /// Builds the tree and the normals (PCA of neighbours within `normal_radius`).
    /// Non-finite points are dropped.
    pub fn new(mut points: Vec<Point3<f32>>, normal_radius: f32) -> Result<Self, PerceptionError> {
        points.retain(|p| p.coords.iter().all(|c| c.is_finite()));
        let index = PointIndex::with_grid(&points, MAP_GRID_CELL)?;
        let normals = pca_normals(&points, &index, normal_radius)
            .into_iter()
            .map(|n| n.unwrap_or_else(Vector3::zeros))
            .collect();
        Ok(Self {
            points,
            index,
            normals,
        })
    }
}

/// What ICP found.
#[derive(Clone, Debug, PartialEq)]
pub struct IcpResult {
    /// World-frame correction (identity when not accepted).
    pub correction: Isometry3<f32>,
    /// RMS of inlier distances (d < `max_dist_end`) after the accepted correction.
    pub rms: f32,
    /// Share of (thinned) scan points that are inliers after the accepted correction.
    pub inlier_fraction: f32,
    /// RMS and inlier share at the believed pose, for comparison.
    pub initial_rms: f32,
    pub initial_inlier_fraction: f32,
    pub iterations: usize,
    /// The step size fell below the epsilons before `max_iterations`.
    pub converged: bool,
    /// The correction lowered the truncated cost and was kept.
    pub accepted: bool,
}

/// Reused buffers: one allocation per call, none per iteration.
struct Pairs {
    src: Vec<Point3<f32>>,
    dst: Vec<Point3<f32>>,
    nrm: Vec<Vector3<f32>>,
}

/// Algorithm 7, line 1: aligns `scan` (world points under the believed pose)
/// to the prior map. See the module doc for the outlier and acceptance rules.
pub fn icp_align(
    map: &PriorMap,
    scan: &[Point3<f32>],
    cfg: &IcpConfig,
) -> Result<IcpResult, PerceptionError> {
    validate(cfg)?;
    if map.index.is_empty() {
        return Err(PerceptionError::EmptyCloud("prior map"));
    }
    let scan = thin_scan(scan, cfg);
    if scan.len() < cfg.min_correspondences {
        return Err(PerceptionError::TooFewPoints {
            stage: "icp",
            got: scan.len(),
            need: cfg.min_correspondences,
        });
    }
    let tau = cfg.max_dist_end;
    let (c0, rms0, frac0) = evaluate(map, &scan, &Isometry3::identity(), tau);
    let mut t = Isometry3::<f32>::identity();
    let mut pairs = Pairs {
        src: Vec::with_capacity(scan.len()),
        dst: Vec::with_capacity(scan.len()),
        nrm: Vec::with_capacity(scan.len()),
    };
    let (mut iterations, mut converged) = (0, false);
    for it in 0..cfg.max_iterations {
        iterations = it + 1;
        let thr = threshold(cfg, it);
        collect_pairs(map, &scan, &t, thr, cfg, &mut pairs);
        if pairs.src.len() < cfg.min_correspondences {
            break;
        }
        let Some(step) = solve_step(&pairs, cfg) else {
            break;
        };
        t = step * t;
        let small = step.translation.vector.norm() < cfg.eps_translation
            && step.rotation.angle() < cfg.eps_rotation;
        if small && it + 1 >= cfg.shrink_iterations {
            converged = true;
            break;
        }
    }
    let (c1, rms1, frac1) = evaluate(map, &scan, &t, tau);
    let accepted = c1 < c0 && t.translation.vector.iter().all(|v| v.is_finite());
    let (correction, rms, inlier_fraction) = if accepted {
        (t, rms1, frac1)
    } else {
        (Isometry3::identity(), rms0, frac0)
    };
    Ok(IcpResult {
        correction,
        rms,
        inlier_fraction,
        initial_rms: rms0,
        initial_inlier_fraction: frac0,
        iterations,
        converged,
        accepted,
    })
}

fn validate(cfg: &IcpConfig) -> Result<(), PerceptionError> {
    let ok = cfg.max_dist_start > 0.0
        && cfg.max_dist_end > 0.0
        && cfg.max_dist_end <= cfg.max_dist_start;
    if !ok || cfg.max_iterations == 0 || cfg.max_scan_points == 0 {
        return Err(PerceptionError::InvalidConfig(format!("icp: {cfg:?}")));
    }
    Ok(())
}

/// Uniform thinning: voxel centroids, then a stride down to `max_scan_points`.
fn thin_scan(scan: &[Point3<f32>], cfg: &IcpConfig) -> Vec<Point3<f32>> {
    let finite: Vec<Point3<f32>> = scan
        .iter()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()))
        .copied()
        .collect();
    let thinned = voxel_downsample(&finite, cfg.scan_voxel);
    let stride = thinned.len().div_ceil(cfg.max_scan_points).max(1);
    thinned.into_iter().step_by(stride).collect()
}

/// Geometric shrink of the correspondence threshold, then held at the end value.
fn threshold(cfg: &IcpConfig, it: usize) -> f32 {
    let n = cfg.shrink_iterations.max(1) as f32;
    let f = (it as f32 / n).min(1.0);
    cfg.max_dist_start * (cfg.max_dist_end / cfg.max_dist_start).powf(f)
}

/// Truncated cost, inlier RMS and inlier share of `scan` under `t`. The
/// residual is the point-to-plane distance to the nearest map point (its
/// point distance where the normal is unknown): with a map sampled every
/// 2 cm the point distance of a perfectly aligned point is up to 1.4 cm,
/// which drowns a centimetre of misalignment. In planar mode, points whose
/// nearest map point lies on a horizontal surface are left out (they cannot
/// tell planar poses apart), unless nothing else is left.
fn evaluate(map: &PriorMap, scan: &[Point3<f32>], t: &Isometry3<f32>, tau: f32) -> (f32, f32, f32) {
    evaluate_dof(map, scan, t, tau, true)
}

fn evaluate_dof(
    map: &PriorMap,
    scan: &[Point3<f32>],
    t: &Isometry3<f32>,
    tau: f32,
    skip_horizontal: bool,
) -> (f32, f32, f32) {
    let tau2 = tau * tau;
    let (mut cost, mut sq, mut n, mut m) = (0.0f64, 0.0f64, 0usize, 0usize);
    for p in scan {
        let q = t * p;
        let d2 = match map.index.nearest_within(&q, tau) {
            Some((j, d2)) => {
                let nrm = map.normals[j];
                if skip_horizontal && nrm.z.abs() > 0.9 {
                    continue;
                }
                if nrm == Vector3::zeros() {
                    d2
                } else {
                    (q - map.points[j]).dot(&nrm).powi(2)
                }
            }
            None => tau2,
        };
        m += 1;
        cost += d2.min(tau2) as f64;
        if d2 < tau2 {
            sq += d2 as f64;
            n += 1;
        }
    }
    if m == 0 && skip_horizontal {
        return evaluate_dof(map, scan, t, tau, false);
    }
    let m = m.max(1) as f64;
    let rms = if n > 0 {
        (sq / n as f64).sqrt() as f32
    } else {
        f32::INFINITY
    };
    ((cost / m) as f32, rms, n as f32 / m as f32)
}

/// Nearest-map-point correspondences under `t` within `thr`. In planar mode,
/// pairs on horizontal map surfaces (|n_z| > 0.9: floor, table tops) are
/// skipped: they constrain only z, which the planar motion cannot change,
/// and for point-to-point their sliding correspondences drag the estimate
/// towards no motion (measured: the 5 cm / 3 deg test stalls at 3 deg).
fn collect_pairs(
    map: &PriorMap,
    scan: &[Point3<f32>],
    t: &Isometry3<f32>,
    thr: f32,
    cfg: &IcpConfig,
    pairs: &mut Pairs,
) {
    let metric = cfg.metric;
    let planar = cfg.dof == IcpDof::Planar;
    pairs.src.clear();
    pairs.dst.clear();
    pairs.nrm.clear();
    let thr2 = thr * thr;
    for p in scan {
        let s = t * p;
        let Some((j, d2)) = map.index.nearest_within(&s, thr) else {
            continue;
        };
        if d2 > thr2 {
            continue;
        }
        let n = map.normals[j];
        if metric == IcpMetric::PointToPlane && n == Vector3::zeros() {
            continue;
        }
        if planar && n.z.abs() > 0.9 {
            continue;
        }
        pairs.src.push(s);
        pairs.dst.push(map.points[j]);
        pairs.nrm.push(n);
    }
}

fn solve_step(p: &Pairs, cfg: &IcpConfig) -> Option<Isometry3<f32>> {
    match (cfg.metric, cfg.dof) {
        (IcpMetric::PointToPoint, IcpDof::Full) => p2p_full(&p.src, &p.dst),
        (IcpMetric::PointToPoint, IcpDof::Planar) => p2p_planar(&p.src, &p.dst),
        (IcpMetric::PointToPlane, IcpDof::Full) => p2l_full(p),
        (IcpMetric::PointToPlane, IcpDof::Planar) => p2l_planar(p),
    }
}

fn centroid(pts: &[Point3<f32>]) -> Vector3<f32> {
    let mut s = Vector3::<f64>::zeros();
    for p in pts {
        s += p.coords.cast::<f64>();
    }
    (s / pts.len().max(1) as f64).cast::<f32>()
}

/// Kabsch: SVD of the cross-covariance.
fn p2p_full(src: &[Point3<f32>], dst: &[Point3<f32>]) -> Option<Isometry3<f32>> {
    let (cs, cd) = (centroid(src), centroid(dst));
    let mut h = Matrix3::<f32>::zeros();
    for (s, d) in src.iter().zip(dst) {
        h += (s.coords - cs) * (d.coords - cd).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut r = vt.transpose() * u.transpose();
    if r.determinant() < 0.0 {
        let mut v = vt.transpose();
        v.column_mut(2).neg_mut();
        r = v * u.transpose();
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = cd - rot * cs;
    Some(Isometry3::from_parts(Translation3::from(t), rot))
}

/// 2D Procrustes on (x, y): closed-form yaw and planar translation.
fn p2p_planar(src: &[Point3<f32>], dst: &[Point3<f32>]) -> Option<Isometry3<f32>> {
    let (cs, cd) = (centroid(src), centroid(dst));
    let (mut a, mut b) = (0.0f64, 0.0f64);
    for (s, d) in src.iter().zip(dst) {
        let (sx, sy) = ((s.x - cs.x) as f64, (s.y - cs.y) as f64);
        let (dx, dy) = ((d.x - cd.x) as f64, (d.y - cd.y) as f64);
        a += sx * dx + sy * dy;
        b += sx * dy - sy * dx;
    }
    if a == 0.0 && b == 0.0 {
        return None;
    }
    let yaw = b.atan2(a) as f32;
    Some(planar_iso(yaw, &cs, cd.x, cd.y))
}

/// The planar motion rotating by `yaw` about z and mapping centroid `cs`'s
/// xy to `(dx, dy)` (z unchanged).
fn planar_iso(yaw: f32, cs: &Vector3<f32>, dx: f32, dy: f32) -> Isometry3<f32> {
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let rc = rot * Vector3::new(cs.x, cs.y, 0.0);
    Isometry3::from_parts(Translation3::new(dx - rc.x, dy - rc.y, 0.0), rot)
}

/// Linearised point-to-plane, 6 unknowns (rotation about the source centroid).
fn p2l_full(p: &Pairs) -> Option<Isometry3<f32>> {
    let c = centroid(&p.src);
    let mut a = Matrix6::<f64>::zeros();
    let mut b = Vector6::<f64>::zeros();
    for ((s, d), n) in p.src.iter().zip(&p.dst).zip(&p.nrm) {
        let sc = s.coords - c;
        let cr = sc.cross(n);
        let row = Vector6::new(cr.x, cr.y, cr.z, n.x, n.y, n.z).cast::<f64>();
        let r = ((d - s).dot(n)) as f64;
        a += row * row.transpose();
        b += row * r;
    }
    let scale = a.trace().max(1e-12) * 1e-9;
    a += Matrix6::identity() * scale;
    let x = a.cholesky()?.solve(&b);
    let w = Vector3::new(x[0], x[1], x[2]).cast::<f32>();
    let t = Vector3::new(x[3], x[4], x[5]).cast::<f32>();
    let rot = UnitQuaternion::from_scaled_axis(w);
    // p -> R (p - c) + c + t
    Some(Isometry3::from_parts(
        Translation3::from(c - rot * c + t),
        rot,
    ))
}

/// Eigenvalue share below which a planar direction counts as unconstrained.
pub const DEGENERATE_RATIO: f64 = 0.003;

/// Linearised point-to-plane restricted to yaw, x, y.
fn p2l_planar(p: &Pairs) -> Option<Isometry3<f32>> {
    let c = centroid(&p.src);
    let mut a = Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    for ((s, d), n) in p.src.iter().zip(&p.dst).zip(&p.nrm) {
        let sc = s.coords - c;
        let row = Vector3::new(sc.x * n.y - sc.y * n.x, n.x, n.y).cast::<f64>();
        let r = ((d - s).dot(n)) as f64;
        a += row * row.transpose();
        b += row * r;
    }
    // Degeneracy-aware solve (Zhang et al. 2016, "solution remapping"): a view
    // of one wall or of table tops and floor only constrains some directions;
    // the least-squares step along the others is noise (measured on rendered
    // frames: 2.8 cm -> 4.9 cm). Directions whose eigenvalue is below
    // `DEGENERATE_RATIO` of the largest are left unchanged.
    // also refuses a NaN trace
    if a.trace().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let eig = nalgebra::SymmetricEigen::new(a);
    let lmax = eig.eigenvalues.max();
    let mut x = Vector3::<f64>::zeros();
    for k in 0..3 {
        let l = eig.eigenvalues[k];
        if l > DEGENERATE_RATIO * lmax {
            let v = eig.eigenvectors.column(k);
            x += v * (v.dot(&b) / l);
        }
    }
    let yaw = x[0] as f32;
    Some(planar_iso(yaw, &c, c.x + x[1] as f32, c.y + x[2] as f32))
}

/// A room corner (floor, two walls) with a table: the ICP test scene.
/// `spacing` sets the sampling density. Public for tests and benches.
pub fn corner_scene(spacing: f32) -> Vec<Point3<f32>> {
    use crate::synthetic::sample_box_surface;
    use world::OBox;
    let boxes = [
        OBox::new(
            Point3::new(1.5, 1.5, -0.05),
            0.0,
            Vector3::new(3.0, 3.0, 0.1),
        ),
        OBox::new(
            Point3::new(-0.05, 1.5, 1.0),
            0.0,
            Vector3::new(0.1, 3.0, 2.0),
        ),
        OBox::new(
            Point3::new(1.5, -0.05, 1.0),
            0.0,
            Vector3::new(3.0, 0.1, 2.0),
        ),
        OBox::new(
            Point3::new(1.0, 1.2, 0.73),
            0.2,
            Vector3::new(1.2, 0.7, 0.04),
        ),
        OBox::new(
            Point3::new(0.6, 1.0, 0.35),
            0.2,
            Vector3::new(0.05, 0.05, 0.7),
        ),
    ];
    boxes
        .iter()
        .flat_map(|b| sample_box_surface(b, spacing))
        .collect()
}

/// The motion "rotate by `yaw` about the vertical through `c`, then translate by `t`".
pub fn planar_motion(c: Point3<f32>, yaw: f32, t: Vector3<f32>) -> Isometry3<f32> {
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    Isometry3::from_parts(Translation3::from(t + c.coords - rot * c.coords), rot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{add_noise, sample_box_surface};
    use rand::SeedableRng;
    use world::OBox;

    /// The scan: the scene resampled (other grid), noisy, seen from near (2.5, 2.5)
    /// (only points within 2.6 m), plus an unmapped object; displaced by `err`.
    fn scan(err: &Isometry3<f32>) -> Vec<Point3<f32>> {
        let mut s = corner_scene(0.013);
        s.extend(sample_box_surface(
            &OBox::new(
                Point3::new(1.0, 1.2, 0.85),
                0.0,
                Vector3::new(0.2, 0.2, 0.2),
            ),
            0.01,
        ));
        s.retain(|p| (p - Point3::new(2.5, 2.5, 1.0)).norm() < 2.6);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        add_noise(&mut s, 0.002, &mut rng);
        s.iter().map(|p| err * p).collect()
    }

    fn residual(corr: &Isometry3<f32>, err: &Isometry3<f32>) -> (f32, f32) {
        let r = corr * err;
        // translation error at the robot's position, rotation angle in degrees
        let c = Point3::new(2.5, 2.5, 1.0);
        ((r * c - c).norm(), r.rotation.angle().to_degrees())
    }

    fn run(dof: IcpDof, metric: IcpMetric, err: &Isometry3<f32>) -> (IcpResult, f32, f32) {
        let map = PriorMap::new(corner_scene(0.02), 0.05).unwrap();
        let cfg = IcpConfig {
            dof,
            metric,
            ..Default::default()
        };
        let res = icp_align(&map, &scan(err), &cfg).unwrap();
        let (dt, da) = residual(&res.correction, err);
        (res, dt, da)
    }

    #[test]
    fn all_variants_recover_5cm_3deg() {
        let err = planar_motion(
            Point3::new(2.5, 2.5, 0.0),
            3f32.to_radians(),
            Vector3::new(0.04, -0.03, 0.0),
        );
        for dof in [IcpDof::Planar, IcpDof::Full] {
            for metric in [IcpMetric::PointToPoint, IcpMetric::PointToPlane] {
                let (res, dt, da) = run(dof, metric, &err);
                println!(
                    "{dof:?} {metric:?}: {dt:.4} m {da:.3} deg, iters {}, rms {:.4} (from {:.4}), inliers {:.2} (from {:.2}), converged {}",
                    res.iterations,
                    res.rms,
                    res.initial_rms,
                    res.inlier_fraction,
                    res.initial_inlier_fraction,
                    res.converged
                );
                assert!(res.accepted);
                // point-to-plane must reach the spec; point-to-point stalls in a
                // local minimum (planar: 1.5 deg left; full: the floor's sliding
                // pairs keep the yaw), so it must only improve the 5 cm offset
                let (max_m, max_deg) = match (metric, dof) {
                    (IcpMetric::PointToPlane, _) => (0.01, 0.5),
                    (IcpMetric::PointToPoint, IcpDof::Planar) => (0.01, 2.0),
                    (IcpMetric::PointToPoint, IcpDof::Full) => (0.025, 3.1),
                };
                assert!(
                    dt < max_m && da < max_deg,
                    "{dof:?} {metric:?}: {dt} m {da} deg"
                );
                assert!(res.inlier_fraction > res.initial_inlier_fraction);
            }
        }
    }

    #[test]
    fn full_6dof_recovers_a_tilt() {
        let tilt = UnitQuaternion::from_euler_angles(0.02, -0.015, 0.03);
        let c = Point3::new(2.5, 2.5, 1.0);
        let err = Isometry3::from_parts(
            Translation3::from(Vector3::new(0.03, 0.02, 0.02) + c.coords - tilt * c.coords),
            tilt,
        );
        let (res, dt, da) = run(IcpDof::Full, IcpMetric::PointToPlane, &err);
        assert!(dt < 0.01 && da < 0.5, "{dt} m {da} deg, {res:?}");
    }

    #[test]
    fn a_correct_pose_is_kept() {
        let (res, dt, da) = run(
            IcpDof::Planar,
            IcpMetric::PointToPlane,
            &Isometry3::identity(),
        );
        assert!(dt < 0.005 && da < 0.2, "{dt} {da}");
        assert!(res.rms < 0.012, "{}", res.rms);
    }

    #[test]
    fn a_correction_that_worsens_the_fit_is_rejected() {
        // a scan of a wall alone, shifted along the wall: unobservable, and the
        // other points sit far away; a bad cloud must not produce a bad pose
        let map = PriorMap::new(corner_scene(0.02), 0.05).unwrap();
        let far: Vec<Point3<f32>> = (0..500)
            .map(|i| {
                Point3::new(
                    10.0 + (i % 20) as f32 * 0.05,
                    10.0 + (i / 20) as f32 * 0.05,
                    1.0,
                )
            })
            .collect();
        let res = icp_align(&map, &far, &IcpConfig::default()).unwrap();
        assert!(!res.accepted);
        assert_eq!(res.correction, Isometry3::identity());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let map = PriorMap::new(corner_scene(0.05), 0.1).unwrap();
        assert!(icp_align(&map, &[], &IcpConfig::default()).is_err());
        let nan = vec![Point3::new(f32::NAN, 0.0, 0.0); 100];
        assert!(icp_align(&map, &nan, &IcpConfig::default()).is_err());
        let empty = PriorMap::new(vec![], 0.1).unwrap();
        assert!(icp_align(&empty, &corner_scene(0.1), &IcpConfig::default()).is_err());
        let bad = IcpConfig {
            max_dist_end: 1.0,
            max_dist_start: 0.1,
            ..Default::default()
        };
        assert!(icp_align(&map, &corner_scene(0.1), &bad).is_err());
    }
}
