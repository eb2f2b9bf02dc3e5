//! Synthetic clouds, textures and a small box ray-caster, so that every stage
//! (and the whole pipeline) can be tested and timed without world's renderer.
//! Everything here is deterministic given its seeds.

use nalgebra::{
    Isometry3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};
use rand::{Rng, RngExt};
use world::{Intrinsics, OBox, RgbdFrame};

use crate::{ReferenceView, RgbImage, Surface};

/// Points on a regular grid of spacing `spacing` over the six faces of `b`.
pub fn sample_box_surface(b: &OBox, spacing: f32) -> Vec<Point3<f32>> {
    let h = b.half;
    let mut out = Vec::new();
    let n = |e: f32| ((2.0 * e / spacing).round() as usize).max(1);
    let lin = |e: f32, k: usize, i: usize| -e + 2.0 * e * (i as f32 + 0.5) / k as f32;
    for axis in 0..3 {
        let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
        let (k1, k2) = (n(h[a1]), n(h[a2]));
        for sign in [-1.0f32, 1.0] {
            for i in 0..k1 {
                for j in 0..k2 {
                    let mut l = Vector3::zeros();
                    l[axis] = sign * h[axis];
                    l[a1] = lin(h[a1], k1, i);
                    l[a2] = lin(h[a2], k2, j);
                    out.push(b.to_world(&Point3::from(l)));
                }
            }
        }
    }
    out
}

/// Adds isotropic Gaussian-like noise (sum of uniforms) of std `sigma`.
pub fn add_noise<R: Rng + ?Sized>(points: &mut [Point3<f32>], sigma: f32, rng: &mut R) {
    let mut g =
        || (0..4).map(|_| rng.random_range(-1.0f32..1.0)).sum::<f32>() * (3.0f32 / 4.0).sqrt();
    for p in points.iter_mut() {
        *p += Vector3::new(g(), g(), g()) * sigma;
    }
}

/// A camera pose (optical frame: x right, y down, z forward) at `eye` looking at `target`.
pub fn look_at(eye: Point3<f32>, target: Point3<f32>) -> Isometry3<f32> {
    let z = (target - eye).normalize();
    let x0 = z.cross(&Vector3::z());
    let x = if x0.norm() < 1e-6 {
        Vector3::x()
    } else {
        x0.normalize()
    };
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

fn hash(seed: u64, x: i64, y: i64, c: u64) -> f32 {
    let mut h = seed ^ 0x9E37_79B9_7F4A_7C15;
    for v in [x as u64, y as u64, c] {
        h ^= v.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 31)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 29;
    }
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// A procedural texture: value noise (smooth random blobs, two octaves) in
/// three colour channels; `(x, y)` in texture cells. Distinct seeds give
/// unrelated textures; SIFT finds many blob features on it.
pub fn texture_color(seed: u64, x: f32, y: f32) -> [u8; 3] {
    let mut rgb = [0u8; 3];
    for (c, out) in rgb.iter_mut().enumerate() {
        let v = 0.7 * value_noise(seed, x, y, c as u64)
            + 0.3 * value_noise(seed ^ 0xABCD, 2.0 * x, 2.0 * y, c as u64);
        *out = (v * 255.0).clamp(0.0, 255.0) as u8;
    }
    rgb
}

fn value_noise(seed: u64, x: f32, y: f32, c: u64) -> f32 {
    let (xi, yi) = (x.floor(), y.floor());
    let (fx, fy) = (x - xi, y - yi);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let (xi, yi) = (xi as i64, yi as i64);
    let v00 = hash(seed, xi, yi, c);
    let v10 = hash(seed, xi + 1, yi, c);
    let v01 = hash(seed, xi, yi + 1, c);
    let v11 = hash(seed, xi + 1, yi + 1, c);
    let a = v00 + (v10 - v00) * sx;
    let b = v01 + (v11 - v01) * sx;
    a + (b - a) * sy
}

/// A reference view of texture `seed`: `w x h` pixels, `cells_per_px`
/// texture cells per pixel (scale), rotated by `angle` rad.
pub fn texture_image(seed: u64, w: u32, h: u32, cells_per_px: f32, angle: f32) -> RgbImage {
    let (s, c) = angle.sin_cos();
    let mut pixels = Vec::with_capacity((w * h) as usize);
    for v in 0..h {
        for u in 0..w {
            let (x, y) = (u as f32 - w as f32 / 2.0, v as f32 - h as f32 / 2.0);
            let (tx, ty) = (c * x - s * y, s * x + c * y);
            pixels.push(texture_color(
                seed,
                tx * cells_per_px + 50.0,
                ty * cells_per_px + 50.0,
            ));
        }
    }
    RgbImage {
        width: w,
        height: h,
        pixels,
    }
}

/// An object of a synthetic scene.
#[derive(Clone, Debug)]
pub struct SynthObject {
    pub obox: OBox,
    pub texture_seed: u64,
}

/// A box-world room: floor, walls, furniture (in the map) and objects (not).
#[derive(Clone, Debug)]
pub struct SynthScene {
    pub room_min: Point2<f32>,
    pub room_max: Point2<f32>,
    /// Furniture boxes (part of the prior map).
    pub furniture: Vec<OBox>,
    /// Support rectangles on the furniture.
    pub surfaces: Vec<Surface>,
    pub objects: Vec<SynthObject>,
    /// Texture cells per metre on object faces.
    pub texture_density: f32,
}

impl SynthScene {
    /// A 4 x 4 m room with a table (top at 0.75 m) carrying four objects:
    /// a 0.24 m textured box (seed 1, the usual target), two small boxes, and
    /// one too large to grasp (0.3 x 0.3 x 0.3 m), plus a shelf against a wall.
    pub fn demo() -> Self {
        let table_top = OBox::new(
            Point3::new(2.0, 2.0, 0.73),
            0.0,
            Vector3::new(1.6, 0.9, 0.04),
        );
        let mut furniture = vec![table_top];
        for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
            furniture.push(OBox::new(
                Point3::new(2.0 + sx * 0.75, 2.0 + sy * 0.4, 0.355),
                0.0,
                Vector3::new(0.05, 0.05, 0.71),
            ));
        }
        furniture.push(OBox::new(
            Point3::new(3.8, 1.0, 0.5),
            0.0,
            Vector3::new(0.3, 0.8, 1.0),
        ));
        let surfaces = vec![Surface {
            center_xy: Point2::new(2.0, 2.0),
            yaw: 0.0,
            half_xy: Vector2::new(0.8, 0.45),
            z: 0.75,
            clearance: 0.5,
        }];
        let obj = |x: f32, y: f32, yaw: f32, sx: f32, sy: f32, sz: f32, seed: u64| SynthObject {
            obox: OBox::new(
                Point3::new(x, y, 0.75 + sz / 2.0),
                yaw,
                Vector3::new(sx, sy, sz),
            ),
            texture_seed: seed,
        };
        let objects = vec![
            obj(1.7, 1.75, 0.3, 0.24, 0.06, 0.2, 1),
            obj(2.1, 1.8, -0.2, 0.07, 0.07, 0.12, 2),
            obj(2.45, 1.9, 0.0, 0.3, 0.3, 0.3, 3),
            obj(1.95, 2.2, 0.6, 0.08, 0.06, 0.15, 4),
        ];
        Self {
            room_min: Point2::new(0.0, 0.0),
            room_max: Point2::new(4.0, 4.0),
            furniture,
            surfaces,
            objects,
            texture_density: 40.0,
        }
    }

    /// Floor, walls (2.5 m) and furniture boxes: the static structure.
    pub fn structure(&self) -> Vec<OBox> {
        let (a, b) = (self.room_min, self.room_max);
        let (cx, cy) = ((a.x + b.x) / 2.0, (a.y + b.y) / 2.0);
        let (w, d) = (b.x - a.x, b.y - a.y);
        let mut v = vec![
            OBox::new(Point3::new(cx, cy, -0.05), 0.0, Vector3::new(w, d, 0.1)),
            OBox::new(
                Point3::new(a.x - 0.05, cy, 1.25),
                0.0,
                Vector3::new(0.1, d, 2.5),
            ),
            OBox::new(
                Point3::new(b.x + 0.05, cy, 1.25),
                0.0,
                Vector3::new(0.1, d, 2.5),
            ),
            OBox::new(
                Point3::new(cx, a.y - 0.05, 1.25),
                0.0,
                Vector3::new(w, 0.1, 2.5),
            ),
            OBox::new(
                Point3::new(cx, b.y + 0.05, 1.25),
                0.0,
                Vector3::new(w, 0.1, 2.5),
            ),
        ];
        v.extend(self.furniture.iter().copied());
        v
    }

    /// The prior map: surface samples of the structure at `spacing`.
    pub fn map_points(&self, spacing: f32) -> Vec<Point3<f32>> {
        self.structure()
            .iter()
            .flat_map(|b| sample_box_surface(b, spacing))
            .collect()
    }

    /// Ray-casts an RGB-D frame from the true camera pose; the frame carries
    /// `believed_pose` as its camera pose (the robot's estimate).
    pub fn render(
        &self,
        k: Intrinsics,
        true_pose: &Isometry3<f32>,
        believed_pose: Isometry3<f32>,
    ) -> RgbdFrame {
        let boxes = self.structure();
        let n_struct = boxes.len();
        let all: Vec<OBox> = boxes
            .into_iter()
            .chain(self.objects.iter().map(|o| o.obox))
            .collect();
        let (w, h) = (k.width as usize, k.height as usize);
        let mut color = vec![[0u8; 3]; w * h];
        let mut depth = vec![0.0f32; w * h];
        cast_pixels(&k, true_pose, &all, |pix, t, bi, lp, axis| {
            if t < k.near || t > k.far {
                return;
            }
            depth[pix] = t;
            color[pix] = if bi < n_struct {
                let g = 120 + (axis as u8) * 30 + (bi as u8 % 4) * 8;
                [g, g, g.saturating_sub(10)]
            } else {
                self.object_color(&self.objects[bi - n_struct], lp, axis)
            };
        });
        RgbdFrame {
            intrinsics: k,
            color,
            depth,
            camera_pose: believed_pose,
        }
    }
}

impl SynthScene {
    /// A reference image of object `i` as the caller would supply it: the
    /// object alone (grey background) seen from `eye`, cropped to its pixels
    /// plus `margin`.
    pub fn reference_view(
        &self,
        i: usize,
        eye: Point3<f32>,
        k: Intrinsics,
        margin: u32,
    ) -> Option<ReferenceView> {
        let obj = self.objects.get(i)?;
        let pose = look_at(eye, obj.obox.center);
        let (w, h) = (k.width as usize, k.height as usize);
        let mut img = vec![[128u8; 3]; w * h];
        let mut hit = vec![false; w * h];
        let (mut u0, mut v0, mut u1, mut v1) = (w, h, 0, 0);
        cast_pixels(
            &k,
            &pose,
            std::slice::from_ref(&obj.obox),
            |pix, _, _, lp, axis| {
                let (u, v) = (pix % w, pix / w);
                img[pix] = self.object_color(obj, lp, axis);
                hit[pix] = true;
                (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
            },
        );
        if u1 < u0 || v1 < v0 {
            return None;
        }
        let m = margin as usize;
        let (u0, v0, u1, v1) = (
            u0.saturating_sub(m),
            v0.saturating_sub(m),
            (u1 + 1 + m).min(w),
            (v1 + 1 + m).min(h),
        );
        let mut pixels = Vec::with_capacity((u1 - u0) * (v1 - v0));
        let mut mask = Vec::with_capacity(pixels.capacity());
        for v in v0..v1 {
            pixels.extend_from_slice(&img[v * w + u0..v * w + u1]);
            mask.extend_from_slice(&hit[v * w + u0..v * w + u1]);
        }
        Some(ReferenceView {
            image: RgbImage {
                width: (u1 - u0) as u32,
                height: (v1 - v0) as u32,
                pixels,
            },
            mask: Some(mask),
        })
    }

    /// The colour of an object's face at local point `lp` on face axis `axis`.
    fn object_color(&self, o: &SynthObject, lp: &Point3<f32>, axis: usize) -> [u8; 3] {
        let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
        let s = self.texture_density;
        texture_color(
            o.texture_seed,
            lp[a1] * s + 50.0 + axis as f32 * 13.0,
            lp[a2] * s + 50.0,
        )
    }
}

/// One ray per pixel from `pose` through `boxes`: `hit(pixel, t, box index,
/// local hit point, face axis)` for each pixel's nearest hit (`t` is the
/// optical-axis depth).
fn cast_pixels(
    k: &Intrinsics,
    pose: &Isometry3<f32>,
    boxes: &[OBox],
    mut hit: impl FnMut(usize, f32, usize, &Point3<f32>, usize),
) {
    let (w, h) = (k.width as usize, k.height as usize);
    let origin = Point3::from(pose.translation.vector);
    for v in 0..h {
        for u in 0..w {
            let dc = Vector3::new(
                (u as f32 + 0.5 - k.cx) / k.fx,
                (v as f32 + 0.5 - k.cy) / k.fy,
                1.0,
            );
            let dw = pose.rotation * dc;
            let mut best: Option<(f32, usize, Point3<f32>, usize)> = None;
            for (bi, b) in boxes.iter().enumerate() {
                if let Some((t, lp, axis)) = ray_box(b, &origin, &dw)
                    && best.is_none_or(|(bt, ..)| t < bt)
                {
                    best = Some((t, bi, lp, axis));
                }
            }
            if let Some((t, bi, lp, axis)) = best {
                hit(v * w + u, t, bi, &lp, axis);
            }
        }
    }
}

/// Slab test of a ray (origin `o`, direction `d`, any length) against a
/// yaw box: `(t, local hit point, hit face axis)` of the entry point.
fn ray_box(b: &OBox, o: &Point3<f32>, d: &Vector3<f32>) -> Option<(f32, Point3<f32>, usize)> {
    let lo = b.to_local(o);
    let (s, c) = b.yaw.sin_cos();
    let ld = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
    let (mut t0, mut t1, mut axis) = (f32::NEG_INFINITY, f32::INFINITY, 0);
    for a in 0..3 {
        if ld[a].abs() < 1e-12 {
            if lo[a].abs() > b.half[a] {
                return None;
            }
            continue;
        }
        let (mut ta, mut tb) = ((-b.half[a] - lo[a]) / ld[a], (b.half[a] - lo[a]) / ld[a]);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        if ta > t0 {
            t0 = ta;
            axis = a;
        }
        t1 = t1.min(tb);
    }
    (t0 <= t1 && t0 > 1e-4).then(|| (t0, lo + ld * t0, axis))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_samples_lie_on_the_surface() {
        let b = OBox::new(Point3::new(1.0, 2.0, 0.5), 0.4, Vector3::new(0.2, 0.1, 0.3));
        let pts = sample_box_surface(&b, 0.01);
        assert!(pts.len() > 1000);
        for p in &pts {
            let l = b.to_local(p);
            let on = (0..3).any(|a| (l[a].abs() - b.half[a]).abs() < 1e-4);
            let inside = (0..3).all(|a| l[a].abs() <= b.half[a] + 1e-4);
            assert!(on && inside, "{p:?} (local {l:?})");
        }
    }

    #[test]
    fn render_depth_matches_a_wall() {
        let scene = SynthScene::demo();
        let k = Intrinsics::from_hfov(64, 48, 1.0, 0.3, 6.0);
        let pose = look_at(Point3::new(2.0, 2.0, 1.0), Point3::new(-1.0, 2.0, 1.0));
        let f = scene.render(k, &pose, pose);
        // the centre pixel looks along -x at the wall x = 0: depth 2 m
        let d = f.depth[24 * 64 + 32];
        assert!((d - 2.0).abs() < 0.02, "{d}");
    }
}
