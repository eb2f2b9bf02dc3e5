//! A camera view precomputed for fast frustum tests: the planner caches one
//! per robot configuration and runs every visibility query against it.

use crate::camera::Intrinsics;
use nalgebra::{Isometry3, Point3};

/// Camera pose plus intrinsics, with the world -> camera rotation and the
/// frustum's half-angle tangents precomputed (plain `f32` arrays, no trig per query).
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// Camera -> world (optical frame).
    pub pose: Isometry3<f32>,
    pub intrinsics: Intrinsics,
    /// Camera centre in the world.
    pub origin: [f32; 3],
    /// Rows of the world -> camera rotation.
    rot: [[f32; 3]; 3],
    /// Tangents bounding the image: `x/z` in `[tan_left, tan_right]`, `y/z` in `[tan_top, tan_bottom]`.
    tan_x: [f32; 2],
    tan_y: [f32; 2],
    /// Unit normals (camera frame) of the four side planes, pointing out of the frustum.
    side_normals: [[f32; 3]; 4],
    pub near: f32,
    pub far: f32,
}

impl View {
    pub fn new(pose: Isometry3<f32>, intrinsics: &Intrinsics) -> Self {
        let r = pose.rotation.to_rotation_matrix();
        let m = r.matrix();
        // world -> camera is the transpose: row i = column i of camera -> world.
        let rot = [
            [m[(0, 0)], m[(1, 0)], m[(2, 0)]],
            [m[(0, 1)], m[(1, 1)], m[(2, 1)]],
            [m[(0, 2)], m[(1, 2)], m[(2, 2)]],
        ];
        let i = intrinsics;
        let tan_x = [-i.cx / i.fx, (i.width as f32 - i.cx) / i.fx];
        let tan_y = [-i.cy / i.fy, (i.height as f32 - i.cy) / i.fy];
        let norm = |v: [f32; 3]| {
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        };
        let side_normals = [
            norm([1.0, 0.0, -tan_x[1]]),
            norm([-1.0, 0.0, tan_x[0]]),
            norm([0.0, 1.0, -tan_y[1]]),
            norm([0.0, -1.0, tan_y[0]]),
        ];
        let t = pose.translation.vector;
        View {
            pose,
            intrinsics: *intrinsics,
            origin: [t.x, t.y, t.z],
            rot,
            tan_x,
            tan_y,
            side_normals,
            near: intrinsics.near,
            far: intrinsics.far,
        }
    }

    /// A world point in the optical camera frame.
    #[inline(always)]
    pub fn to_camera(&self, p: &[f32; 3]) -> [f32; 3] {
        let d = [
            p[0] - self.origin[0],
            p[1] - self.origin[1],
            p[2] - self.origin[2],
        ];
        let r = &self.rot;
        [
            r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        ]
    }

    /// Whether a world point projects inside the image with depth in `[near, far]`.
    #[inline(always)]
    pub fn in_frustum(&self, p: &[f32; 3]) -> bool {
        let c = self.to_camera(p);
        let z = c[2];
        z >= self.near
            && z <= self.far
            && c[0] >= self.tan_x[0] * z
            && c[0] <= self.tan_x[1] * z
            && c[1] >= self.tan_y[0] * z
            && c[1] <= self.tan_y[1] * z
    }

    /// [`Self::in_frustum`] for a nalgebra point.
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        self.in_frustum(&[p.x, p.y, p.z])
    }

    /// Conservative test: `false` only when the sphere lies entirely outside the frustum.
    #[inline(always)]
    pub fn sphere_may_intersect(&self, center: &[f32; 3], radius: f32) -> bool {
        let c = self.to_camera(center);
        if c[2] + radius < self.near || c[2] - radius > self.far {
            return false;
        }
        self.side_normals
            .iter()
            .all(|n| n[0] * c[0] + n[1] * c[1] + n[2] * c[2] <= radius)
    }

    /// About how many image pixels `b` covers when nothing occludes it: its
    /// silhouette area seen along the ray to its centre (exact for a parallel
    /// projection of a box) times the pixels per square metre at its range.
    /// A detector needs some number of points on an object, so this is the
    /// resolution limit the planner's visibility model can apply.
    pub fn apparent_pixels(&self, b: &crate::geometry::OBox) -> f32 {
        let c = [b.center.x, b.center.y, b.center.z];
        let d = [
            c[0] - self.origin[0],
            c[1] - self.origin[1],
            c[2] - self.origin[2],
        ];
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        if r2 <= 1e-12 {
            return f32::INFINITY;
        }
        let (s, co) = b.yaw.sin_cos();
        // the ray direction in the box frame (yaw only), unnormalised
        let u = [co * d[0] + s * d[1], -s * d[0] + co * d[1], d[2]];
        let h = &b.half;
        let area = 4.0 * (u[0].abs() * h.y * h.z + u[1].abs() * h.x * h.z + u[2].abs() * h.x * h.y);
        // area / |d| is the silhouette, / r2 again for the range
        self.intrinsics.fx * self.intrinsics.fy * area / (r2 * r2.sqrt())
    }

    /// The four far-plane corners in the world (for drawing the frustum).
    pub fn far_corners(&self) -> [Point3<f32>; 4] {
        let z = self.far;
        let pts = [
            (self.tan_x[0], self.tan_y[0]),
            (self.tan_x[1], self.tan_y[0]),
            (self.tan_x[1], self.tan_y[1]),
            (self.tan_x[0], self.tan_y[1]),
        ];
        pts.map(|(tx, ty)| self.pose * Point3::new(tx * z, ty * z, z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// A camera at (0, 0, 1) looking along world +x, image y down = world -z.
    fn view_along_x() -> View {
        let rot = UnitQuaternion::face_towards(&Vector3::x(), &-Vector3::z());
        // face_towards maps local z to the target dir and local y to `up`: y = -z world means "down".
        let pose = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), rot);
        View::new(
            pose,
            &Intrinsics::from_hfov(320, 240, 60f32.to_radians(), 0.35, 4.5),
        )
    }

    #[test]
    fn frustum_known_cases() {
        let v = view_along_x();
        assert!(v.contains(&Point3::new(2.0, 0.0, 1.0)));
        assert!(!v.contains(&Point3::new(-2.0, 0.0, 1.0)), "behind");
        assert!(!v.contains(&Point3::new(0.2, 0.0, 1.0)), "nearer than 0.35");
        assert!(!v.contains(&Point3::new(5.0, 0.0, 1.0)), "beyond 4.5");
        // 30 deg half hfov: at x = 2, |y| <= 1.1547.
        assert!(v.contains(&Point3::new(2.0, 1.1, 1.0)));
        assert!(!v.contains(&Point3::new(2.0, 1.2, 1.0)));
        // vertical half-fov: tan = 120 / 277.13 = 0.433 -> |dz| <= 0.866 at x = 2.
        assert!(v.contains(&Point3::new(2.0, 0.0, 1.8)));
        assert!(!v.contains(&Point3::new(2.0, 0.0, 1.9)));
        let c = v.to_camera(&[2.0, 0.5, 0.0]);
        assert!(
            (c[2] - 2.0).abs() < 1e-5 && c[0] < 0.0 && c[1] > 0.0,
            "{c:?}: left is -x, below is +y"
        );
    }

    #[test]
    fn apparent_pixels_of_a_facing_square() {
        let v = view_along_x();
        let f = v.intrinsics.fx;
        // a 0.1 x 0.2 (y x z) face 2 m ahead: (f / 2)^2 * 0.02 pixels, depth irrelevant
        let b = crate::geometry::OBox::new(
            Point3::new(2.0, 0.0, 1.0),
            0.0,
            Vector3::new(0.3, 0.1, 0.2),
        );
        let want = (f / 2.0).powi(2) * 0.02;
        assert!((v.apparent_pixels(&b) - want).abs() < 1e-3 * want);
        // twice as far: a quarter; yawed 90 deg: the 0.3 side faces the camera
        let far = crate::geometry::OBox {
            center: Point3::new(4.0, 0.0, 1.0),
            ..b
        };
        assert!((v.apparent_pixels(&far) - want / 4.0).abs() < 1e-3 * want);
        let turned = crate::geometry::OBox {
            yaw: std::f32::consts::FRAC_PI_2,
            ..b
        };
        assert!((v.apparent_pixels(&turned) - 3.0 * want).abs() < 1e-2 * want);
    }

    #[test]
    fn sphere_culling() {
        let v = view_along_x();
        assert!(v.sphere_may_intersect(&[2.0, 0.0, 1.0], 0.1));
        assert!(v.sphere_may_intersect(&[2.0, 1.3, 1.0], 0.2));
        assert!(!v.sphere_may_intersect(&[2.0, 2.0, 1.0], 0.2));
        assert!(!v.sphere_may_intersect(&[-1.0, 0.0, 1.0], 0.5));
    }
}
