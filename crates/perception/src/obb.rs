//! Algorithm 7, line 5: minimal oriented (yaw-only) bounding boxes of the
//! clusters, and the 2D/3D overlap measures data association needs.

use nalgebra::{Point2, Point3, Vector2, Vector3};
use world::OBox;

use crate::{PerceptionError, Workspace};

fn cross(o: &Point2<f32>, a: &Point2<f32>, b: &Point2<f32>) -> f32 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Andrew's monotone chain: the convex hull of `pts`, counter-clockwise,
/// without collinear points. Fewer than 3 distinct points give them back.
pub fn convex_hull(pts: &[Point2<f32>]) -> Vec<Point2<f32>> {
    let mut p: Vec<Point2<f32>> = pts
        .iter()
        .filter(|q| q.x.is_finite() && q.y.is_finite())
        .copied()
        .collect();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut h: Vec<Point2<f32>> = Vec::with_capacity(2 * p.len());
    for q in &p {
        while h.len() >= 2 && cross(&h[h.len() - 2], &h[h.len() - 1], q) <= 0.0 {
            h.pop();
        }
        h.push(*q);
    }
    let lower = h.len() + 1;
    for q in p.iter().rev().skip(1) {
        while h.len() >= lower && cross(&h[h.len() - 2], &h[h.len() - 1], q) <= 0.0 {
            h.pop();
        }
        h.push(*q);
    }
    h.pop();
    h
}

/// A rectangle in the plane: centre, yaw of its first axis, half extents.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub center: Point2<f32>,
    pub yaw: f32,
    pub half: Vector2<f32>,
}

/// Minimum-area enclosing rectangle of a convex CCW polygon. By the
/// Freeman-Shapira theorem (the basis of rotating calipers) one side of the
/// optimum is collinear with a hull edge, so every edge direction is tried
/// (O(h^2), hulls of object footprints have tens of vertices).
pub fn min_area_rect(hull: &[Point2<f32>]) -> Option<Rect> {
    match hull.len() {
        0 => return None,
        1 => {
            return Some(Rect {
                center: hull[0],
                yaw: 0.0,
                half: Vector2::zeros(),
            });
        }
        _ => {}
    }
    let mut best: Option<(f32, Rect)> = None;
    for i in 0..hull.len() {
        let e = hull[(i + 1) % hull.len()] - hull[i];
        if e.norm() < 1e-9 {
            continue;
        }
        let yaw = e.y.atan2(e.x);
        let (s, c) = yaw.sin_cos();
        let (mut lo, mut hi) = (
            Vector2::repeat(f32::INFINITY),
            Vector2::repeat(f32::NEG_INFINITY),
        );
        for p in hull {
            let l = Vector2::new(c * p.x + s * p.y, -s * p.x + c * p.y);
            lo = lo.inf(&l);
            hi = hi.sup(&l);
        }
        let area = (hi.x - lo.x) * (hi.y - lo.y);
        if best.is_none_or(|(a, _)| area < a) {
            let m = (lo + hi) / 2.0;
            let center = Point2::new(c * m.x - s * m.y, s * m.x + c * m.y);
            best = Some((
                area,
                Rect {
                    center,
                    yaw,
                    half: (hi - lo) / 2.0,
                },
            ));
        }
    }
    best.map(|(_, r)| canonical(r))
}

/// The same rectangle with yaw in (-pi/4, pi/4] (axes swapped as needed),
/// so that equal footprints get equal parameters.
fn canonical(mut r: Rect) -> Rect {
    use std::f32::consts::{FRAC_PI_2, FRAC_PI_4};
    r.yaw = wrap_pi(r.yaw);
    while r.yaw > FRAC_PI_4 {
        r.yaw -= FRAC_PI_2;
        r.half = Vector2::new(r.half.y, r.half.x);
    }
    while r.yaw <= -FRAC_PI_4 {
        r.yaw += FRAC_PI_2;
        r.half = Vector2::new(r.half.y, r.half.x);
    }
    r
}

/// Angle wrapped to (-pi, pi].
pub fn wrap_pi(a: f32) -> f32 {
    use std::f32::consts::PI;
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// OBB fitting parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ObbConfig {
    /// A cluster whose lowest point is within this of a surface below it sits on it.
    pub support_tolerance: f32,
    /// Footprint margin when looking for the supporting surface.
    pub support_margin: f32,
    /// Smallest half extent reported (a single-layer cluster still has a thickness).
    pub min_half: f32,
}

impl Default for ObbConfig {
    fn default() -> Self {
        Self {
            support_tolerance: 0.04,
            support_margin: 0.05,
            min_half: 0.005,
        }
    }
}

/// Algorithm 7, line 5: the minimal yaw-only box of the cluster `idx` of
/// `points`: minimum-area rectangle of the footprint hull, and the z extent,
/// its bottom clamped to the support surface when the cluster sits on one
/// (the camera never sees an object's underside).
pub fn fit_obox(
    points: &[Point3<f32>],
    idx: &[usize],
    ws: Option<&Workspace>,
    cfg: &ObbConfig,
) -> Result<OBox, PerceptionError> {
    if idx.is_empty() {
        return Err(PerceptionError::EmptyCloud("obb cluster"));
    }
    let foot: Vec<Point2<f32>> = idx
        .iter()
        .map(|&i| Point2::new(points[i].x, points[i].y))
        .collect();
    let (mut zlo, mut zhi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &i in idx {
        zlo = zlo.min(points[i].z);
        zhi = zhi.max(points[i].z);
    }
    let hull = convex_hull(&foot);
    let r = min_area_rect(&hull).ok_or(PerceptionError::EmptyCloud("obb hull"))?;
    if !(zlo.is_finite() && zhi.is_finite() && r.center.x.is_finite() && r.center.y.is_finite()) {
        return Err(PerceptionError::EmptyCloud("obb: non-finite cluster"));
    }
    let probe = Point3::new(r.center.x, r.center.y, zlo);
    if let Some(s) = ws.and_then(|w| w.support_below(&probe, cfg.support_margin, 0.0))
        && zlo - s.z <= cfg.support_tolerance
    {
        zlo = s.z;
    }
    let half = Vector3::new(r.half.x, r.half.y, (zhi - zlo) / 2.0).map(|h| h.max(cfg.min_half));
    Ok(OBox {
        center: Point3::new(r.center.x, r.center.y, (zlo + zhi) / 2.0),
        yaw: r.yaw,
        half,
    })
}

/// The box an object of full size `nominal` (x, y any order; z its height)
/// would fill, given the box `b` of its visible part seen from `camera`.
/// Each horizontal extent short of the nominal one (larger matched with
/// larger) grows away from the camera, into the side it cannot see; a height
/// short of the nominal one grows downwards (what hides a standing object's
/// lower part is in front of it, its top is what shows over an occluder), to
/// the support height `floor` at most. Extents at or above nominal are kept,
/// so a whole object's box is unchanged.
pub fn complete_to_size(
    b: &OBox,
    nominal: &Vector3<f32>,
    camera: &Point3<f32>,
    floor: Option<f32>,
) -> OBox {
    let (n_hi, n_lo) = (nominal.x.max(nominal.y), nominal.x.min(nominal.y));
    let want = if b.half.x >= b.half.y {
        [n_hi, n_lo]
    } else {
        [n_lo, n_hi]
    };
    let (s, c) = b.yaw.sin_cos();
    let axes = [Vector2::new(c, s), Vector2::new(-s, c)];
    let away = Vector2::new(b.center.x - camera.x, b.center.y - camera.y);
    let mut out = *b;
    for (a, u) in axes.iter().enumerate() {
        let grow = (want[a] / 2.0 - b.half[a]).max(0.0);
        let side = if u.dot(&away) < 0.0 { -1.0 } else { 1.0 };
        out.center.x += u.x * side * grow;
        out.center.y += u.y * side * grow;
        out.half[a] += grow;
    }
    let (lo, hi) = (b.center.z - b.half.z, b.center.z + b.half.z);
    let want_lo = floor.map_or(hi - nominal.z, |f| (hi - nominal.z).max(f));
    if want_lo < lo {
        out.center.z = (hi + want_lo) / 2.0;
        out.half.z = (hi - want_lo) / 2.0;
    }
    out
}

/// Corners of a yaw box's footprint, counter-clockwise.
pub fn footprint(b: &OBox) -> [Point2<f32>; 4] {
    let (s, c) = b.yaw.sin_cos();
    let (hx, hy) = (b.half.x, b.half.y);
    [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        .map(|(x, y)| Point2::new(b.center.x + c * x - s * y, b.center.y + s * x + c * y))
}

/// Area of a simple polygon (shoelace, positive for CCW).
pub fn polygon_area(p: &[Point2<f32>]) -> f32 {
    let n = p.len();
    (0..n)
        .map(|i| p[i].x * p[(i + 1) % n].y - p[(i + 1) % n].x * p[i].y)
        .sum::<f32>()
        / 2.0
}

/// Sutherland-Hodgman: `subject` clipped by the convex CCW polygon `clip`.
pub fn clip_convex(subject: &[Point2<f32>], clip: &[Point2<f32>]) -> Vec<Point2<f32>> {
    let mut out: Vec<Point2<f32>> = subject.to_vec();
    for i in 0..clip.len() {
        let (a, b) = (clip[i], clip[(i + 1) % clip.len()]);
        let input = std::mem::take(&mut out);
        if input.is_empty() {
            break;
        }
        for j in 0..input.len() {
            let (p, q) = (input[j], input[(j + 1) % input.len()]);
            let (dp, dq) = (cross(&a, &b, &p), cross(&a, &b, &q));
            if dp >= 0.0 {
                out.push(p);
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                let t = dp / (dp - dq);
                out.push(p + (q - p) * t);
            }
        }
    }
    out
}

/// The candidate `b` overlaps most (by [`box_iou`]) among those `keep`
/// admits, with that IoU; `None` when it overlaps none of them. Scoring
/// reports against true boxes uses it.
pub fn best_overlap(
    b: &OBox,
    candidates: &[OBox],
    keep: impl Fn(usize) -> bool,
) -> Option<(usize, f32)> {
    (0..candidates.len())
        .filter(|&i| keep(i))
        .map(|i| (i, box_iou(b, &candidates[i])))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|&(_, v)| v > 0.0)
}

/// 3D intersection-over-union of two yaw boxes (footprint polygon overlap
/// times z overlap).
pub fn box_iou(a: &OBox, b: &OBox) -> f32 {
    let z = ((a.center.z + a.half.z).min(b.center.z + b.half.z)
        - (a.center.z - a.half.z).max(b.center.z - b.half.z))
    .max(0.0);
    if z <= 0.0 {
        return 0.0;
    }
    let inter = polygon_area(&clip_convex(&footprint(a), &footprint(b))).max(0.0) * z;
    let u = a.volume() + b.volume() - inter;
    if u <= 0.0 {
        0.0
    } else {
        (inter / u).clamp(0.0, 1.0)
    }
}

/// The volume two boxes share, from their [`box_iou`] `iou`.
pub fn overlap_volume(a: &OBox, b: &OBox, iou: f32) -> f32 {
    iou * (a.volume() + b.volume()) / (1.0 + iou)
}

/// The share of `a`'s volume inside `b`.
pub fn inside_share(a: &OBox, b: &OBox) -> f32 {
    overlap_volume(a, b, box_iou(a, b)) / a.volume().max(1e-12)
}

/// The share of the smaller box's volume inside the other, from their
/// [`box_iou`] `iou`.
pub fn smaller_inside_share(a: &OBox, b: &OBox, iou: f32) -> f32 {
    overlap_volume(a, b, iou) / a.volume().min(b.volume()).max(1e-12)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{add_noise, sample_box_surface};
    use approx::assert_relative_eq;
    use rand::SeedableRng;
    use std::f32::consts::FRAC_PI_2;

    #[test]
    fn a_top_sliver_is_completed_behind_and_below() {
        // the top 3 cm of a cup's front half, seen from the -y side over an occluder
        let nominal = Vector3::new(0.08, 0.08, 0.1);
        let sliver = OBox::new(
            Point3::new(1.0, 2.02, 0.185),
            0.0,
            Vector3::new(0.08, 0.04, 0.03),
        );
        let cam = Point3::new(1.0, 1.0, 1.2);
        let c = complete_to_size(&sliver, &nominal, &cam, Some(0.1));
        assert_relative_eq!(c.size(), Vector3::new(0.08, 0.08, 0.1), epsilon = 1e-5);
        // grown away from the camera (+y) and down to the board
        assert_relative_eq!(c.center, Point3::new(1.0, 2.04, 0.15), epsilon = 1e-5);
        // a board higher than the nominal bottom stops the height
        let c = complete_to_size(&sliver, &nominal, &cam, Some(0.14));
        assert_relative_eq!(c.z_range().0, 0.14, epsilon = 1e-5);
        // from the other side the box grows the other way; a rotated box matches
        // its long side with the long nominal extent
        let c = complete_to_size(&sliver, &nominal, &Point3::new(1.0, 3.0, 1.2), None);
        assert_relative_eq!(c.center.y, 2.0, epsilon = 1e-5);
        let book = Vector3::new(0.2, 0.05, 0.25);
        let side = OBox::new(
            Point3::new(0.0, 0.0, 0.2),
            FRAC_PI_2,
            Vector3::new(0.02, 0.2, 0.25),
        );
        let c = complete_to_size(&side, &book, &Point3::new(0.0, -1.0, 1.0), None);
        assert_relative_eq!(c.size(), Vector3::new(0.05, 0.2, 0.25), epsilon = 1e-5);
        // the box's thin x axis is world +y here: it grows away from the camera at -y
        assert_relative_eq!(c.center, Point3::new(0.0, 0.015, 0.2), epsilon = 1e-5);
    }

    #[test]
    fn a_whole_object_is_not_completed() {
        let b = OBox::new(
            Point3::new(0.3, 0.2, 0.6),
            0.4,
            Vector3::new(0.1, 0.09, 0.12),
        );
        let c = complete_to_size(
            &b,
            &Vector3::new(0.08, 0.08, 0.1),
            &Point3::origin(),
            Some(0.5),
        );
        assert_eq!(c, b);
    }

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let mut pts = vec![
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 0.0),
            Point2::new(1.0, 1.0),
            Point2::new(0.0, 1.0),
        ];
        pts.push(Point2::new(0.5, 0.5));
        pts.push(Point2::new(0.5, 0.0));
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4);
        assert!((polygon_area(&h) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn obb_of_a_rotated_box_cloud() {
        let truth = OBox::new(
            Point3::new(1.2, -0.4, 0.9),
            0.5,
            Vector3::new(0.3, 0.12, 0.2),
        );
        let mut pts = sample_box_surface(&truth, 0.005);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        add_noise(&mut pts, 0.001, &mut rng);
        let idx: Vec<usize> = (0..pts.len()).collect();
        let b = fit_obox(&pts, &idx, None, &ObbConfig::default()).unwrap();
        assert!((b.center - truth.center).norm() < 0.005, "{:?}", b.center);
        assert!((b.yaw - 0.5).abs() < 0.02, "{}", b.yaw);
        assert!((b.half - truth.half).abs().max() < 0.005, "{:?}", b.half);
        // the same box at yaw 0.5 + pi/2 gives the same canonical parameters
        let rot = OBox {
            yaw: 0.5 + FRAC_PI_2,
            half: Vector3::new(0.06, 0.15, 0.1),
            ..truth
        };
        let pts2 = sample_box_surface(&rot, 0.005);
        let b2 = fit_obox(
            &pts2,
            &(0..pts2.len()).collect::<Vec<_>>(),
            None,
            &ObbConfig::default(),
        )
        .unwrap();
        assert!((b2.yaw - 0.5).abs() < 0.02 && (b2.half.x - 0.15).abs() < 0.005);
    }

    #[test]
    fn bottom_clamps_to_the_support_surface() {
        use crate::Surface;
        let truth = OBox::new(
            Point3::new(0.0, 0.0, 0.85),
            0.0,
            Vector3::new(0.1, 0.1, 0.2),
        );
        // only the upper 3/4 of the box is seen
        let pts: Vec<Point3<f32>> = sample_box_surface(&truth, 0.005)
            .into_iter()
            .filter(|p| p.z > 0.8)
            .collect();
        let ws = Workspace {
            room_min: Point2::new(-5.0, -5.0),
            room_max: Point2::new(5.0, 5.0),
            surfaces: vec![Surface {
                center_xy: Point2::origin(),
                yaw: 0.0,
                half_xy: Vector2::new(1.0, 1.0),
                z: 0.75,
                clearance: 0.5,
            }],
            min_height: 0.005,
        };
        let idx: Vec<usize> = (0..pts.len()).collect();
        let b = fit_obox(
            &pts,
            &idx,
            Some(&ws),
            &ObbConfig {
                support_tolerance: 0.06,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(
            (b.center.z - 0.85).abs() < 0.005 && (b.half.z - 0.1).abs() < 0.005,
            "{b:?}"
        );
        let b_free = fit_obox(&pts, &idx, None, &ObbConfig::default()).unwrap();
        assert!(b_free.half.z < 0.08);
        assert!(fit_obox(&pts, &[], None, &ObbConfig::default()).is_err());
    }

    #[test]
    fn iou_of_shifted_and_rotated_boxes() {
        let a = OBox::new(Point3::new(0.0, 0.0, 0.0), 0.0, Vector3::new(1.0, 1.0, 1.0));
        assert!((box_iou(&a, &a) - 1.0).abs() < 1e-5);
        let b = OBox {
            center: Point3::new(0.5, 0.0, 0.0),
            ..a
        };
        assert!((box_iou(&a, &b) - 1.0 / 3.0).abs() < 1e-4);
        let c = OBox {
            yaw: std::f32::consts::FRAC_PI_4,
            ..a
        };
        // square rotated 45 deg: overlap = 1 - 4 corner triangles = 2(sqrt2-1)
        let inter = 2.0 * (2f32.sqrt() - 1.0);
        assert!((box_iou(&a, &c) - inter / (2.0 - inter)).abs() < 1e-4);
        let far = OBox {
            center: Point3::new(3.0, 0.0, 0.0),
            ..a
        };
        assert_eq!(box_iou(&a, &far), 0.0);
    }
}
