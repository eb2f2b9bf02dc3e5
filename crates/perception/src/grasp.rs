//! Algorithm 7, line 7 and appendix D: move-ability `r_move` from grasp
//! candidates.
//!
//! The paper samples grasps with GPD, keeps k representatives by k-means,
//! and asks MoveIt whether each is reachable from the previously visited
//! base poses. Here, without GPD or MoveIt:
//! 1. candidates are antipodal point pairs of the cluster: outward PCA
//!    normals roughly opposite and aligned with the closing line, width at
//!    most the gripper opening. Only a few faces of an object are seen from
//!    one viewpoint, so the cluster is first completed by mirroring it across
//!    its box's vertical mid-planes (the usual symmetry assumption of shape
//!    completion for grasping);
//! 2. k-means (k-means++ seeding from the caller's rng) picks `k`
//!    representatives (the candidate nearest each centroid);
//! 3. a representative is feasible when, from some visited base pose and
//!    lift, its centre is within `reach` of the shoulder point and one of two
//!    approach directions perpendicular to the closing axis (from the
//!    shoulder's side, or from above) is free: a swept cylinder (spheres of
//!    `approach_radius` every `approach_radius` along `approach_length` behind
//!    the grasp) holds at most `max_obstacle_points` map or other-object points.
//!
//! `r_move` = feasible share of the representatives; 0 when no antipodal
//! pair exists (both horizontal extents exceed the opening: too large).

use nalgebra::{Point3, Vector3};
use rand::{Rng, RngExt};
use world::OBox;

use crate::cloud::pca_normals;
use crate::{PerceptionError, PointIndex};

/// Arm reach (MODEL.md section 1: Fetch-like defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachModel {
    /// Shoulder height above the floor at lift 0 (m).
    pub shoulder_height: f32,
    /// Reach radius from the shoulder (m).
    pub reach: f32,
    /// Maximum gripper opening (m).
    pub gripper_opening: f32,
}

impl Default for ReachModel {
    fn default() -> Self {
        Self {
            shoulder_height: 0.73,
            reach: 0.95,
            gripper_opening: 0.10,
        }
    }
}

/// A visited base configuration: planar pose and torso lift.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BasePose {
    pub x: f32,
    pub y: f32,
    pub yaw: f32,
    pub lift: f32,
}

impl BasePose {
    /// The shoulder point (above the base centre; yaw does not move it).
    pub fn shoulder(&self, r: &ReachModel) -> Point3<f32> {
        Point3::new(self.x, self.y, r.shoulder_height + self.lift)
    }
}

/// Grasp-sampling parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspConfig {
    /// Seed points drawn per cluster.
    pub samples: usize,
    /// Normals count as opposite when `n_i . n_j < -antipodal_cos`.
    pub antipodal_cos: f32,
    /// The closing line must be within this cosine of both normals.
    pub cone_cos: f32,
    /// Neighbour radius of the PCA normals (m).
    pub normal_radius: f32,
    /// Representatives kept by k-means.
    pub k: usize,
    pub kmeans_iterations: usize,
    pub approach_length: f32,
    pub approach_radius: f32,
    pub max_obstacle_points: usize,
    /// Mirror-complete the cluster across its box's vertical mid-planes.
    pub mirror_completion: bool,
    /// Slack on the gripper opening for the estimated width (m): box and
    /// surface estimates are noisy by about a centimetre, and an object exactly
    /// as wide as the opening (hidden_2's 0.10 m box_front, 0.10 m gripper) got
    /// no antipodal pair at all and r_move 0.
    pub opening_tolerance: f32,
    /// Also try a level approach across the closing axis (off: more accurate
    /// r_move but no better episodes; see docs/results.md, "Depth smoothing
    /// and the grasp approach").
    pub level_approach: bool,
}

impl Default for GraspConfig {
    fn default() -> Self {
        Self {
            samples: 200,
            antipodal_cos: 0.9,
            cone_cos: 0.9,
            normal_radius: 0.02,
            k: 5,
            kmeans_iterations: 15,
            approach_length: 0.2,
            approach_radius: 0.03,
            max_obstacle_points: 3,
            mirror_completion: true,
            opening_tolerance: 0.015,
            level_approach: false,
        }
    }
}

/// A two-finger grasp: centre, unit closing axis, width.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp {
    pub center: Point3<f32>,
    pub axis: Vector3<f32>,
    pub width: f32,
}

/// What the collision check may hit: the map, and the fused object cloud
/// with a cluster label per point (`usize::MAX`: unclustered).
pub struct Obstacles<'a> {
    pub map: &'a PointIndex,
    pub objects: &'a PointIndex,
    pub labels: &'a [usize],
}

/// The move-ability estimate of one object.
#[derive(Clone, Debug, PartialEq)]
pub struct MoveAbility {
    pub r_move: f32,
    /// Antipodal candidates found.
    pub candidates: usize,
    pub representatives: Vec<Grasp>,
    pub feasible: Vec<bool>,
}

impl MoveAbility {
    fn none(candidates: usize) -> Self {
        Self {
            r_move: 0.0,
            candidates,
            representatives: Vec::new(),
            feasible: Vec::new(),
        }
    }
}

/// Algorithm 7, line 7: `r_move` of the cluster `points` (label `own` in
/// `obstacles.labels`) with box `obox`, from the visited base poses.
#[allow(clippy::too_many_arguments)]
pub fn estimate_move_ability<R: Rng + ?Sized>(
    points: &[Point3<f32>],
    obox: &OBox,
    own: usize,
    obstacles: &Obstacles<'_>,
    poses: &[BasePose],
    reach: &ReachModel,
    cfg: &GraspConfig,
    rng: &mut R,
) -> Result<MoveAbility, PerceptionError> {
    if points.len() < 3 {
        return Err(PerceptionError::TooFewPoints {
            stage: "grasp",
            got: points.len(),
            need: 3,
        });
    }
    if cfg.k == 0 {
        return Err(PerceptionError::InvalidConfig("grasp: k = 0".into()));
    }
    let size = obox.size();
    let opening = reach.gripper_opening + cfg.opening_tolerance;
    if size.x.min(size.y) > opening {
        return Ok(MoveAbility::none(0));
    }
    let cloud = if cfg.mirror_completion {
        mirror_complete(points, obox)
    } else {
        points.to_vec()
    };
    let grasps = sample_antipodal(&cloud, obox, opening, cfg, rng)?;
    if grasps.is_empty() {
        return Ok(MoveAbility::none(0));
    }
    let reps = kmeans_representatives(&grasps, cfg.k, cfg.kmeans_iterations, rng);
    let feasible: Vec<bool> = reps
        .iter()
        .map(|g| {
            poses
                .iter()
                .any(|p| grasp_feasible(g, &obox.center, p, own, obstacles, reach, cfg))
        })
        .collect();
    let r_move = feasible.iter().filter(|&&f| f).count() as f32 / reps.len() as f32;
    Ok(MoveAbility {
        r_move,
        candidates: grasps.len(),
        representatives: reps,
        feasible,
    })
}

/// The cluster plus its mirror images across the box's two vertical mid-planes.
fn mirror_complete(points: &[Point3<f32>], b: &OBox) -> Vec<Point3<f32>> {
    let mut out = Vec::with_capacity(points.len() * 3);
    out.extend_from_slice(points);
    for p in points {
        let l = b.to_local(p);
        out.push(b.to_world(&Point3::new(-l.x, l.y, l.z)));
        out.push(b.to_world(&Point3::new(l.x, -l.y, l.z)));
    }
    out
}

/// Antipodal pairs: seeds drawn from `rng`; for each, the partner within the
/// opening that best satisfies the normal and cone conditions.
fn sample_antipodal<R: Rng + ?Sized>(
    cloud: &[Point3<f32>],
    obox: &OBox,
    opening: f32,
    cfg: &GraspConfig,
    rng: &mut R,
) -> Result<Vec<Grasp>, PerceptionError> {
    let index = PointIndex::new(cloud)?;
    let normals = pca_normals(cloud, &index, cfg.normal_radius);
    let c = obox.center;
    let outward = |i: usize| normals[i].map(|n| if n.dot(&(cloud[i] - c)) < 0.0 { -n } else { n });
    let mut out = Vec::with_capacity(cfg.samples);
    for _ in 0..cfg.samples {
        let i = rng.random_range(0..cloud.len());
        let Some(ni) = outward(i) else { continue };
        let mut best: Option<(f32, usize)> = None;
        index.for_each_within(&cloud[i], opening, |j, d2| {
            if d2 < 1e-6 {
                return;
            }
            let Some(nj) = outward(j) else { return };
            let d = (cloud[j] - cloud[i]) / d2.sqrt();
            let (a, b, o) = (-ni.dot(&d), nj.dot(&d), ni.dot(&nj));
            if o < -cfg.antipodal_cos && a > cfg.cone_cos && b > cfg.cone_cos {
                let q = a + b;
                if best.is_none_or(|(bq, _)| q > bq) {
                    best = Some((q, j));
                }
            }
        });
        if let Some((_, j)) = best {
            let d = cloud[j] - cloud[i];
            let w = d.norm();
            let mut axis = d / w;
            if axis.x < 0.0 || (axis.x == 0.0 && axis.y < 0.0) {
                axis = -axis; // a grasp and its finger swap are one grasp
            }
            out.push(Grasp {
                center: nalgebra::center(&cloud[i], &cloud[j]),
                axis,
                width: w,
            });
        }
    }
    Ok(out)
}

fn feature(g: &Grasp) -> [f32; 6] {
    let a = g.axis * 0.05; // 5 cm per radian-ish: centre and orientation on one scale
    [g.center.x, g.center.y, g.center.z, a.x, a.y, a.z]
}

fn dist2(a: &[f32; 6], b: &[f32; 6]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// k-means++ seeding (from `rng`) and Lloyd iterations on (centre, axis)
/// features; returns the candidate nearest each final centroid.
pub fn kmeans_representatives<R: Rng + ?Sized>(
    grasps: &[Grasp],
    k: usize,
    iters: usize,
    rng: &mut R,
) -> Vec<Grasp> {
    let f: Vec<[f32; 6]> = grasps.iter().map(feature).collect();
    let k = k.min(f.len());
    if k == 0 {
        return Vec::new();
    }
    let mut cent: Vec<[f32; 6]> = vec![f[rng.random_range(0..f.len())]];
    let mut d: Vec<f32> = f.iter().map(|x| dist2(x, &cent[0])).collect();
    while cent.len() < k {
        let total: f32 = d.iter().sum();
        let pick = if total <= 0.0 {
            rng.random_range(0..f.len())
        } else {
            let mut t = rng.random_range(0.0..total);
            d.iter()
                .position(|&w| {
                    t -= w;
                    t <= 0.0
                })
                .unwrap_or(f.len() - 1)
        };
        cent.push(f[pick]);
        for (di, x) in d.iter_mut().zip(&f) {
            *di = di.min(dist2(x, &f[pick]));
        }
    }
    let mut assign = vec![0usize; f.len()];
    for _ in 0..iters {
        for (a, x) in assign.iter_mut().zip(&f) {
            *a = (0..k)
                .min_by(|&i, &j| dist2(x, &cent[i]).total_cmp(&dist2(x, &cent[j])))
                .unwrap_or(0);
        }
        let mut sum = vec![[0.0f32; 6]; k];
        let mut cnt = vec![0usize; k];
        for (a, x) in assign.iter().zip(&f) {
            cnt[*a] += 1;
            for t in 0..6 {
                sum[*a][t] += x[t];
            }
        }
        for c in 0..k {
            if cnt[c] > 0 {
                cent[c] = sum[c].map(|s| s / cnt[c] as f32);
            }
        }
    }
    cent.iter()
        .map(|c| {
            let i = (0..f.len())
                .min_by(|&i, &j| dist2(&f[i], c).total_cmp(&dist2(&f[j], c)))
                .unwrap_or(0);
            grasps[i]
        })
        .collect()
}

/// Reach and a free approach from base configuration `pose`. Reach is that
/// of the object's box centre `target`, as the robot model's `can_grasp`
/// (and so the planner's reach mask and the simulator) judge it: testing
/// each grasp's own centre made an object at the edge of the reach sphere
/// look partly immovable to a planner that had already checked its reach
/// (see docs/results.md, "Tour accuracy").
fn grasp_feasible(
    g: &Grasp,
    target: &Point3<f32>,
    pose: &BasePose,
    own: usize,
    obs: &Obstacles<'_>,
    reach: &ReachModel,
    cfg: &GraspConfig,
) -> bool {
    let s = pose.shoulder(reach);
    if (target - s).norm() > reach.reach {
        return false;
    }
    let perp = |v: Vector3<f32>| {
        let p = v - g.axis * v.dot(&g.axis);
        (p.norm() > 1e-3).then(|| p.normalize())
    };
    let to_object = g.center - s;
    let side = perp(to_object);
    let top = perp(-Vector3::z());
    // level, across the closing axis, from the robot's side of the object
    let level = cfg.level_approach.then(|| {
        let h = g.axis.cross(&Vector3::z());
        (h.norm() > 1e-3).then(|| {
            let h = h.normalize();
            if h.dot(&to_object) < 0.0 { -h } else { h }
        })
    });
    [side, top, level.flatten()]
        .into_iter()
        .flatten()
        .any(|dir| approach_free(g, &dir, own, obs, cfg))
}

/// The swept-cylinder test: obstacle points within `approach_radius` of the
/// line behind the grasp centre (direction `-dir`), along `approach_length`.
fn approach_free(
    g: &Grasp,
    dir: &Vector3<f32>,
    own: usize,
    obs: &Obstacles<'_>,
    cfg: &GraspConfig,
) -> bool {
    let r = cfg.approach_radius.max(1e-3);
    let steps = (cfg.approach_length / r).ceil() as usize;
    let mut hits = 0usize;
    for k in 1..=steps {
        let p = g.center - dir * (k as f32 * r);
        hits += obs.map.count_within(&p, r, usize::MAX);
        obs.objects.for_each_within(&p, r, |j, _| {
            if obs.labels.get(j).copied().unwrap_or(usize::MAX) != own {
                hits += 1;
            }
        });
        if hits > cfg.max_obstacle_points {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::sample_box_surface;
    use rand::SeedableRng;

    fn run(
        obox: &OBox,
        obstacles_pts: &[Point3<f32>],
        poses: &[BasePose],
        faces: Option<f32>,
    ) -> MoveAbility {
        let mut pts = sample_box_surface(obox, 0.008);
        if let Some(max_x) = faces {
            pts.retain(|p| obox.to_local(p).x <= max_x); // hide the +x face
        }
        let map = PointIndex::new(obstacles_pts).unwrap();
        let objects = PointIndex::new(&[]).unwrap();
        let obs = Obstacles {
            map: &map,
            objects: &objects,
            labels: &[],
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        estimate_move_ability(
            &pts,
            obox,
            0,
            &obs,
            poses,
            &ReachModel::default(),
            &GraspConfig::default(),
            &mut rng,
        )
        .unwrap()
    }

    fn on_table(x: f32, y: f32, size: Vector3<f32>) -> OBox {
        OBox::new(Point3::new(x, y, 0.75 + size.z / 2.0), 0.2, size)
    }

    fn table_points() -> Vec<Point3<f32>> {
        sample_box_surface(
            &OBox::new(
                Point3::new(1.0, 0.0, 0.73),
                0.0,
                Vector3::new(1.0, 1.0, 0.04),
            ),
            0.02,
        )
    }

    #[test]
    fn small_reachable_box_is_movable_and_a_large_one_is_not() {
        let near = [BasePose {
            x: 0.3,
            y: 0.0,
            yaw: 0.0,
            lift: 0.0,
        }];
        let small = run(
            &on_table(0.9, 0.0, Vector3::new(0.06, 0.08, 0.12)),
            &table_points(),
            &near,
            None,
        );
        assert!(small.candidates > 20, "{small:?}");
        assert!(small.r_move > 0.5, "{small:?}");
        assert_eq!(small.representatives.len(), 5);
        for g in &small.representatives {
            assert!(g.width <= 0.1 + 1e-3);
        }
        let large = run(
            &on_table(0.9, 0.0, Vector3::new(0.3, 0.3, 0.3)),
            &table_points(),
            &near,
            None,
        );
        assert_eq!(large.r_move, 0.0);
        // only one face pair small enough: still graspable across it
        let slab = run(
            &on_table(0.9, 0.0, Vector3::new(0.3, 0.06, 0.12)),
            &table_points(),
            &near,
            None,
        );
        assert!(slab.r_move > 0.0, "{slab:?}");
    }

    #[test]
    fn out_of_reach_and_blocked_objects_are_not_movable() {
        let obox = on_table(0.9, 0.0, Vector3::new(0.06, 0.08, 0.12));
        let far = [BasePose {
            x: -1.5,
            y: 0.0,
            yaw: 0.0,
            lift: 0.0,
        }];
        assert_eq!(run(&obox, &table_points(), &far, None).r_move, 0.0);
        // a cage of map points all around and above the object blocks every approach
        let cage_box = OBox {
            half: obox.half + Vector3::repeat(0.04),
            ..obox
        };
        let mut cage = sample_box_surface(&cage_box, 0.01);
        cage.extend(table_points());
        let near = [BasePose {
            x: 0.3,
            y: 0.0,
            yaw: 0.0,
            lift: 0.0,
        }];
        assert_eq!(run(&obox, &cage, &near, None).r_move, 0.0);
    }

    #[test]
    fn a_partly_seen_object_is_completed_by_symmetry() {
        let near = [BasePose {
            x: 0.3,
            y: 0.0,
            yaw: 0.0,
            lift: 0.0,
        }];
        let obox = on_table(0.9, 0.0, Vector3::new(0.06, 0.08, 0.12));
        let m = run(&obox, &table_points(), &near, Some(0.02));
        assert!(m.r_move > 0.0 && m.candidates > 20, "{m:?}");
    }
}
