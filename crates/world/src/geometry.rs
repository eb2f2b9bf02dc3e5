//! Oriented boxes (yaw-only rotation about z), the one shape the world is made of.

use nalgebra::{Point3, Vector3};

/// A box rotated about the vertical axis: centre, yaw (rad), half extents (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OBox {
    pub center: Point3<f32>,
    pub yaw: f32,
    pub half: Vector3<f32>,
}

impl OBox {
    /// A box from its centre, yaw and full size.
    pub fn new(center: Point3<f32>, yaw: f32, size: Vector3<f32>) -> Self {
        Self {
            center,
            yaw,
            half: size * 0.5,
        }
    }

    /// Full size (2 x half extents).
    pub fn size(&self) -> Vector3<f32> {
        self.half * 2.0
    }

    /// Volume (m^3).
    pub fn volume(&self) -> f32 {
        8.0 * self.half.x * self.half.y * self.half.z
    }

    /// A world point expressed in the box frame (origin at the centre, axes along the box).
    pub fn to_local(&self, p: &Point3<f32>) -> Point3<f32> {
        let (s, c) = self.yaw.sin_cos();
        let d = p - self.center;
        Point3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z)
    }

    /// A box-frame point expressed in the world frame.
    pub fn to_world(&self, p: &Point3<f32>) -> Point3<f32> {
        let (s, c) = self.yaw.sin_cos();
        self.center + Vector3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z)
    }

    /// Whether a world point lies inside (or on) the box.
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        let l = self.to_local(p);
        l.x.abs() <= self.half.x && l.y.abs() <= self.half.y && l.z.abs() <= self.half.z
    }
}

impl OBox {
    /// Radius of the sphere around the centre that encloses the box (culling bound).
    pub fn bounding_radius(&self) -> f32 {
        self.half.norm()
    }

    /// The eight corners in world coordinates.
    pub fn corners(&self) -> [Point3<f32>; 8] {
        let h = self.half;
        let mut out = [self.center; 8];
        for (i, c) in out.iter_mut().enumerate() {
            let sx = if i & 1 != 0 { 1.0 } else { -1.0 };
            let sy = if i & 2 != 0 { 1.0 } else { -1.0 };
            let sz = if i & 4 != 0 { 1.0 } else { -1.0 };
            *c = self.to_world(&Point3::new(sx * h.x, sy * h.y, sz * h.z));
        }
        out
    }

    /// The four footprint corners (x, y), counter-clockwise.
    pub fn footprint(&self) -> [[f32; 2]; 4] {
        let h = self.half;
        let (s, c) = self.yaw.sin_cos();
        let pts = [(-h.x, -h.y), (h.x, -h.y), (h.x, h.y), (-h.x, h.y)];
        pts.map(|(x, y)| [self.center.x + c * x - s * y, self.center.y + s * x + c * y])
    }

    /// Bottom and top heights.
    pub fn z_range(&self) -> (f32, f32) {
        (self.center.z - self.half.z, self.center.z + self.half.z)
    }

    /// Whether the interiors of two boxes overlap by more than `tol` (m) along every
    /// separating axis: touching boxes (an object resting on a board) do not count.
    pub fn overlaps(&self, other: &OBox, tol: f32) -> bool {
        let (a0, a1) = self.z_range();
        let (b0, b1) = other.z_range();
        if a1.min(b1) - a0.max(b0) <= tol {
            return false;
        }
        let fa = self.footprint();
        let fb = other.footprint();
        for yaw in [self.yaw, other.yaw] {
            let (s, c) = yaw.sin_cos();
            for axis in [[c, s], [-s, c]] {
                let proj = |f: &[[f32; 2]; 4]| {
                    f.iter()
                        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
                            let d = p[0] * axis[0] + p[1] * axis[1];
                            (lo.min(d), hi.max(d))
                        })
                };
                let (l0, h0) = proj(&fa);
                let (l1, h1) = proj(&fb);
                if h0.min(h1) - l0.max(l1) <= tol {
                    return false;
                }
            }
        }
        true
    }

    /// Entry distance of the ray `origin + t * dir` into the box, for `t` in
    /// `[0, t_max]`; `Some(0.0)` when the origin is inside. `dir` need not be unit.
    pub fn ray_entry(&self, origin: &Point3<f32>, dir: &Vector3<f32>, t_max: f32) -> Option<f32> {
        RayBox::from_obox(self)
            .ray_hit(
                &[origin.x, origin.y, origin.z],
                &[dir.x, dir.y, dir.z],
                t_max,
            )
            .map(|h| h.t)
    }
}

/// A ray `origin + t * dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Point3<f32>,
    pub dir: Vector3<f32>,
}

impl Ray {
    /// The point at parameter `t`.
    pub fn at(&self, t: f32) -> Point3<f32> {
        self.origin + self.dir * t
    }
}

/// Where a ray entered a box: parameter `t` and the entered face
/// (`axis * 2 + 1` for the + face, `axis * 2` for the - face, axis 0..3 in the box frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxHit {
    pub t: f32,
    pub face: u8,
}

/// An [`OBox`] with its yaw's sine and cosine precomputed: the form the ray
/// casting inner loops use, so that no trigonometry runs per ray.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RayBox {
    pub c: [f32; 3],
    pub cos: f32,
    pub sin: f32,
    pub h: [f32; 3],
    /// Bounding-sphere radius.
    pub radius: f32,
}

impl RayBox {
    pub fn from_obox(b: &OBox) -> Self {
        let (sin, cos) = b.yaw.sin_cos();
        Self {
            c: [b.center.x, b.center.y, b.center.z],
            cos,
            sin,
            h: [b.half.x, b.half.y, b.half.z],
            radius: b.half.norm(),
        }
    }

    /// World vector into the box frame (rotation only).
    #[inline(always)]
    fn rot_in(&self, v: &[f32; 3]) -> [f32; 3] {
        [
            self.cos * v[0] + self.sin * v[1],
            -self.sin * v[0] + self.cos * v[1],
            v[2],
        ]
    }

    /// Slab interval `(t_near, t_far, entry face)` of the infinite line, or `None` when it misses.
    #[inline(always)]
    fn slab(&self, o: &[f32; 3], d: &[f32; 3]) -> Option<(f32, f32, u8)> {
        let rel = [o[0] - self.c[0], o[1] - self.c[1], o[2] - self.c[2]];
        let lo = self.rot_in(&rel);
        let ld = self.rot_in(d);
        let mut t0 = f32::NEG_INFINITY;
        let mut t1 = f32::INFINITY;
        let mut face = 0u8;
        for a in 0..3 {
            if ld[a].abs() < 1e-12 {
                if lo[a].abs() > self.h[a] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / ld[a];
            let ta = (-self.h[a] - lo[a]) * inv;
            let tb = (self.h[a] - lo[a]) * inv;
            let (tn, tf, f) = if ta < tb {
                (ta, tb, a as u8 * 2)
            } else {
                (tb, ta, a as u8 * 2 + 1)
            };
            if tn > t0 {
                t0 = tn;
                face = f;
            }
            t1 = t1.min(tf);
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1, face))
    }

    /// Whether the open segment `o + t d`, `t` in `(0, 1)`, passes through the box.
    #[inline(always)]
    pub fn segment_blocked(&self, o: &[f32; 3], d: &[f32; 3]) -> bool {
        match self.slab(o, d) {
            Some((t0, t1, _)) => t1 > 0.0 && t0 < 1.0,
            None => false,
        }
    }

    /// First hit of the ray for `t` in `[0, t_max]` (`t = 0` when starting inside).
    #[inline(always)]
    pub fn ray_hit(&self, o: &[f32; 3], d: &[f32; 3], t_max: f32) -> Option<BoxHit> {
        let (t0, t1, face) = self.slab(o, d)?;
        if t1 < 0.0 || t0 > t_max {
            return None;
        }
        Some(BoxHit {
            t: t0.max(0.0),
            face,
        })
    }

    /// A world point in the box frame.
    #[inline(always)]
    pub fn to_local(&self, p: &[f32; 3]) -> [f32; 3] {
        self.rot_in(&[p[0] - self.c[0], p[1] - self.c[1], p[2] - self.c[2]])
    }

    /// A box-frame direction in world coordinates.
    #[inline(always)]
    pub fn dir_to_world(&self, v: &[f32; 3]) -> [f32; 3] {
        [
            self.cos * v[0] - self.sin * v[1],
            self.sin * v[0] + self.cos * v[1],
            v[2],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box() -> OBox {
        OBox::new(Point3::new(2.0, 0.0, 0.0), 0.0, Vector3::new(1.0, 1.0, 1.0))
    }

    #[test]
    fn ray_entry_distance_on_axis() {
        let b = unit_box();
        let t = b.ray_entry(&Point3::origin(), &Vector3::x(), 10.0);
        assert!((t.unwrap() - 1.5).abs() < 1e-6);
        assert!(
            b.ray_entry(&Point3::origin(), &-Vector3::x(), 10.0)
                .is_none()
        );
        assert!(b.ray_entry(&Point3::origin(), &Vector3::x(), 1.4).is_none());
        assert!(
            b.ray_entry(&Point3::new(0.0, 0.6, 0.0), &Vector3::x(), 10.0)
                .is_none()
        );
    }

    #[test]
    fn ray_entry_rotated_box() {
        // A unit cube rotated 45 deg: its corner points at the origin, sqrt(0.5) from the centre.
        let b = OBox::new(
            Point3::new(2.0, 0.0, 0.0),
            std::f32::consts::FRAC_PI_4,
            Vector3::new(1.0, 1.0, 1.0),
        );
        let t = b.ray_entry(&Point3::origin(), &Vector3::x(), 10.0).unwrap();
        assert!((t - (2.0 - 0.5f32.sqrt())).abs() < 1e-5, "t = {t}");
    }

    #[test]
    fn ray_inside_is_zero_and_face_is_reported() {
        let b = unit_box();
        assert_eq!(
            b.ray_entry(&Point3::new(2.0, 0.0, 0.0), &Vector3::z(), 1.0),
            Some(0.0)
        );
        let rb = RayBox::from_obox(&b);
        let h = rb
            .ray_hit(&[2.0, 0.0, 5.0], &[0.0, 0.0, -1.0], 10.0)
            .unwrap();
        assert_eq!(h.face, 5); // +z face
        assert!((h.t - 4.5).abs() < 1e-6);
    }

    #[test]
    fn segment_blocking() {
        let rb = RayBox::from_obox(&unit_box());
        assert!(rb.segment_blocked(&[0.0, 0.0, 0.0], &[4.0, 0.0, 0.0]));
        assert!(!rb.segment_blocked(&[0.0, 0.0, 0.0], &[1.4, 0.0, 0.0]));
        assert!(!rb.segment_blocked(&[0.0, 0.0, 0.0], &[0.0, 4.0, 0.0]));
    }

    #[test]
    fn overlap_ignores_touching() {
        let a = OBox::new(Point3::new(0.0, 0.0, 0.5), 0.0, Vector3::new(1.0, 1.0, 1.0));
        let on_top = OBox::new(
            Point3::new(0.0, 0.0, 1.05),
            0.3,
            Vector3::new(0.1, 0.1, 0.1),
        );
        let inside = OBox::new(Point3::new(0.4, 0.0, 0.9), 0.3, Vector3::new(0.1, 0.1, 0.1));
        let beside = OBox::new(Point3::new(0.6, 0.0, 0.5), 0.0, Vector3::new(0.2, 0.2, 0.2));
        assert!(!a.overlaps(&on_top, 1e-3));
        assert!(a.overlaps(&inside, 1e-3));
        assert!(!a.overlaps(&beside, 1e-3));
        // Rotated 45 deg, a square's corner pokes out further than its half width.
        let rot = OBox::new(
            Point3::new(0.62, 0.0, 0.5),
            std::f32::consts::FRAC_PI_4,
            Vector3::new(0.2, 0.2, 0.2),
        );
        assert!(a.overlaps(&rot, 1e-3));
    }
}
