//! RGB-D rendering by ray casting, using the same [`RayBox`] slab test as the
//! visibility queries: what the simulated robot's head camera delivers to perception.
//!
//! Depth is along the optical axis (`0.0` = no return: outside `[near, far]`).
//! Objects carry procedural textures seeded by their `texture_seed`, rich in
//! corners (blobs, stripes, checker, glyph-like marks) so that SIFT-like
//! matching can tell them apart; furniture, floor and walls are plain or
//! mildly textured; a directional light shades faces.

use crate::camera::{Intrinsics, RgbdFrame};
use crate::geometry::{OBox, RayBox};
use crate::scene::Scene;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// Side of an object texture (texels); each face uses one quadrant.
pub const TEXTURE_SIZE: usize = 128;
/// Ambient share of the shading.
const AMBIENT: f32 = 0.4;

/// Sensor noise; [`NoiseModel::default`] is noiseless (for tests).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseModel {
    /// Depth noise sigma = `depth_k * z^2` (m); ~0.0012-0.003 for a Kinect-class sensor.
    pub depth_k: f32,
    /// Colour noise sigma per channel (0-255 scale).
    pub color_sigma: f32,
}

impl NoiseModel {
    /// A plausible RGB-D sensor.
    pub fn realistic() -> Self {
        NoiseModel {
            depth_k: 0.0015,
            color_sigma: 4.0,
        }
    }
}

/// A procedural RGB texture.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub size: usize,
    pub texels: Vec<[u8; 3]>,
}

fn hsv(h: f32, s: f32, v: f32) -> [u8; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let c = v * s;
    let x = c * (1.0 - (h6 % 2.0 - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [
        ((r + m) * 255.0) as u8,
        ((g + m) * 255.0) as u8,
        ((b + m) * 255.0) as u8,
    ]
}

/// A random saturated colour of the procedural textures.
fn rand_color(rng: &mut Pcg64) -> [u8; 3] {
    hsv(
        rng.random(),
        rng.random_range(0.5..1.0),
        rng.random_range(0.3..1.0),
    )
}

/// Stripes across one band of 20 rows of the `n` x `n` texels `t`.
fn paint_stripes(t: &mut [[u8; 3]], n: usize, rng: &mut Pcg64) {
    let (y0, period, c) = (
        rng.random_range(0..n),
        rng.random_range(4..10usize),
        rand_color(rng),
    );
    for y in y0..(y0 + 20).min(n) {
        for x in 0..n {
            if (x / period) % 2 == 0 {
                t[y * n + x] = c;
            }
        }
    }
}

/// Eight rectangles and discs.
fn paint_shapes(t: &mut [[u8; 3]], n: usize, rng: &mut Pcg64) {
    for _ in 0..8 {
        let c = rand_color(rng);
        let (x0, y0) = (rng.random_range(0..n), rng.random_range(0..n));
        let (w, h) = (rng.random_range(6..30usize), rng.random_range(6..30usize));
        let disc = rng.random::<bool>();
        for y in y0..(y0 + h).min(n) {
            for x in x0..(x0 + w).min(n) {
                let (dx, dy) = (
                    x as f32 - (x0 as f32 + w as f32 / 2.0),
                    y as f32 - (y0 as f32 + h as f32 / 2.0),
                );
                if !disc || (dx / (w as f32 / 2.0)).powi(2) + (dy / (h as f32 / 2.0)).powi(2) <= 1.0
                {
                    t[y * n + x] = c;
                }
            }
        }
    }
}

/// A 24 x 24 checker patch of a random colour and near-black.
fn paint_checker(t: &mut [[u8; 3]], n: usize, rng: &mut Pcg64) {
    let (cx, cy, cs) = (
        rng.random_range(0..n - 24),
        rng.random_range(0..n - 24),
        rng.random_range(3..7usize),
    );
    let (ca, cb) = (rand_color(rng), [20, 20, 20]);
    for y in cy..cy + 24 {
        for x in cx..cx + 24 {
            t[y * n + x] = if ((x - cx) / cs + (y - cy) / cs) % 2 == 0 {
                ca
            } else {
                cb
            };
        }
    }
}

/// Text-like marks: three rows of small dark glyph blocks with gaps.
fn paint_glyphs(t: &mut [[u8; 3]], n: usize, rng: &mut Pcg64) {
    let ink = hsv(rng.random(), 0.6, 0.15);
    for _ in 0..3 {
        let gy = rng.random_range(0..n - 8);
        let mut gx = rng.random_range(0..16usize);
        while gx + 5 < n {
            let gw = rng.random_range(2..5usize);
            let pattern: u32 = rng.random();
            for y in 0..7 {
                for x in 0..gw {
                    if pattern >> ((y * 4 + x) % 32) & 1 == 1 {
                        t[(gy + y) * n + gx + x] = ink;
                    }
                }
            }
            gx += gw + rng.random_range(1..4usize);
        }
    }
}

impl Texture {
    /// A feature-rich texture determined by `seed` alone: a pale base colour,
    /// then stripes, shapes, a checker patch and text-like marks, in that order
    /// (each draws from the same random stream).
    pub fn procedural(seed: u64) -> Texture {
        let n = TEXTURE_SIZE;
        let mut rng = Pcg64::seed_from_u64(splitmix64(seed));
        let base_h: f32 = rng.random();
        let mut t = vec![hsv(base_h, 0.35, 0.85); n * n];
        paint_stripes(&mut t, n, &mut rng);
        paint_shapes(&mut t, n, &mut rng);
        paint_checker(&mut t, n, &mut rng);
        paint_glyphs(&mut t, n, &mut rng);
        Texture { size: n, texels: t }
    }

    /// Nearest texel at (u, v) in `[0, 1]^2` of quadrant `q` (0..4).
    #[inline(always)]
    fn sample(&self, u: f32, v: f32, q: u8) -> [u8; 3] {
        let half = self.size / 2;
        let x = ((u.clamp(0.0, 0.9999) * half as f32) as usize) + half * (q as usize & 1);
        let y = ((v.clamp(0.0, 0.9999) * half as f32) as usize) + half * ((q as usize >> 1) & 1);
        self.texels[y * self.size + x]
    }
}

/// How a box is coloured.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Material {
    /// Plain colour with a mild wood grain along local x.
    Wood([u8; 3]),
    /// 0.5 m floor tiles.
    Floor,
    Wall,
    /// Procedural texture index.
    Textured(usize),
}

/// A scene prepared for rendering: boxes in ray form, materials, object textures.
#[derive(Clone, Debug)]
pub struct Renderer {
    boxes: Vec<RayBox>,
    materials: Vec<Material>,
    /// Object index of each box, for `present` masking.
    object: Vec<Option<usize>>,
    textures: Vec<Texture>,
    /// Colour where no box is hit.
    pub background: [u8; 3],
}

const FURNITURE_COLORS: [[u8; 3]; 4] = [
    [150, 110, 70],
    [120, 85, 55],
    [175, 140, 100],
    [110, 110, 120],
];

impl Renderer {
    /// Room (floor, four walls, ceiling), furniture and all objects.
    pub fn new(scene: &Scene) -> Renderer {
        let mut r = Renderer::empty();
        let room = &scene.room;
        let (w, d, h) = (
            room.max.x - room.min.x,
            room.max.y - room.min.y,
            room.height,
        );
        let (cx, cy) = (
            (room.min.x + room.max.x) / 2.0,
            (room.min.y + room.max.y) / 2.0,
        );
        let t = 0.1;
        r.push(
            OBox::new(
                Point3::new(cx, cy, -t / 2.0),
                0.0,
                Vector3::new(w + 2.0 * t, d + 2.0 * t, t),
            ),
            Material::Floor,
            None,
        );
        r.push(
            OBox::new(
                Point3::new(cx, cy, h + t / 2.0),
                0.0,
                Vector3::new(w + 2.0 * t, d + 2.0 * t, t),
            ),
            Material::Wall,
            None,
        );
        for (x, y, sx, sy) in [
            (room.min.x - t / 2.0, cy, t, d),
            (room.max.x + t / 2.0, cy, t, d),
            (cx, room.min.y - t / 2.0, w, t),
            (cx, room.max.y + t / 2.0, w, t),
        ] {
            r.push(
                OBox::new(Point3::new(x, y, h / 2.0), 0.0, Vector3::new(sx, sy, h)),
                Material::Wall,
                None,
            );
        }
        for (i, f) in scene.furniture.iter().enumerate() {
            for b in &f.boxes {
                r.push(
                    *b,
                    Material::Wood(FURNITURE_COLORS[i % FURNITURE_COLORS.len()]),
                    None,
                );
            }
        }
        r.add_objects(scene, &(0..scene.objects.len()).collect::<Vec<_>>());
        r
    }

    /// Only the listed objects, on a plain background (reference images for feature matching).
    pub fn objects_only(scene: &Scene, objects: &[usize]) -> Renderer {
        let mut r = Renderer::empty();
        r.add_objects(scene, objects);
        r
    }

    fn empty() -> Renderer {
        Renderer {
            boxes: Vec::new(),
            materials: Vec::new(),
            object: Vec::new(),
            textures: Vec::new(),
            background: [128, 128, 128],
        }
    }

    fn add_objects(&mut self, scene: &Scene, objects: &[usize]) {
        for &i in objects {
            let Some(o) = scene.objects.get(i) else {
                continue;
            };
            self.textures.push(Texture::procedural(o.texture_seed));
            self.push(o.obox, Material::Textured(self.textures.len() - 1), Some(i));
        }
    }

    fn push(&mut self, b: OBox, m: Material, object: Option<usize>) {
        self.boxes.push(RayBox::from_obox(&b));
        self.materials.push(m);
        self.object.push(object);
    }

    /// Renders into `frame` (resized as needed). `present[i] == false` hides object `i`
    /// (removed); objects past the end of `present` are shown. The frame's
    /// `camera_pose` is set to `reported_pose` (what the robot believes), the image
    /// is rendered from `true_pose`.
    #[allow(clippy::too_many_arguments)]
    pub fn render_into<R: Rng + ?Sized>(
        &self,
        present: &[bool],
        true_pose: &Isometry3<f32>,
        reported_pose: &Isometry3<f32>,
        intr: &Intrinsics,
        noise: &NoiseModel,
        rng: &mut R,
        frame: &mut RgbdFrame,
    ) {
        let (w, h) = (intr.width as usize, intr.height as usize);
        frame.intrinsics = *intr;
        frame.camera_pose = *reported_pose;
        frame.color.clear();
        frame.color.resize(w * h, self.background);
        frame.depth.clear();
        frame.depth.resize(w * h, 0.0);
        let view = crate::view::View::new(*true_pose, intr);
        // Boxes that can appear at all.
        let live: Vec<usize> = (0..self.boxes.len())
            .filter(|&k| self.object[k].is_none_or(|i| present.get(i).copied().unwrap_or(true)))
            .filter(|&k| view.sphere_may_intersect(&self.boxes[k].c, self.boxes[k].radius))
            .collect();
        let rot = true_pose.rotation.to_rotation_matrix();
        let o = true_pose.translation.vector;
        let o = [o.x, o.y, o.z];
        let light = Vector3::new(0.35, 0.25, 1.0).normalize();
        for v in 0..h {
            for u in 0..w {
                let dc = intr.unproject(u as f32 + 0.5, v as f32 + 0.5, 1.0);
                let dw = rot * dc.coords;
                let d = [dw.x, dw.y, dw.z];
                let mut best: Option<(f32, usize, u8)> = None;
                for &k in &live {
                    let tmax = best.map_or(f32::INFINITY, |b| b.0);
                    if let Some(hit) = self.boxes[k].ray_hit(&o, &d, tmax)
                        && hit.t > 1e-4
                        && best.is_none_or(|b| hit.t < b.0)
                    {
                        best = Some((hit.t, k, hit.face));
                    }
                }
                let Some((t, k, face)) = best else { continue };
                // t is the optical-axis depth, since dc has z = 1.
                let pix = v * w + u;
                if t >= intr.near && t <= intr.far {
                    let mut z = t;
                    if noise.depth_k > 0.0 {
                        z += std_normal(rng) * noise.depth_k * z * z;
                    }
                    frame.depth[pix] = z.max(0.0);
                }
                let p = [o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t];
                let mut c = self.shade(k, face, &p, &light);
                if noise.color_sigma > 0.0 {
                    for ch in c.iter_mut() {
                        *ch = (*ch as f32 + std_normal(rng) * noise.color_sigma).clamp(0.0, 255.0)
                            as u8;
                    }
                }
                frame.color[pix] = c;
            }
        }
    }

    /// Albedo at a hit times Lambert shading.
    fn shade(&self, k: usize, face: u8, p: &[f32; 3], light: &Vector3<f32>) -> [u8; 3] {
        let b = &self.boxes[k];
        let a = (face / 2) as usize;
        let sign = if face % 2 == 1 { 1.0 } else { -1.0 };
        let mut nl = [0.0f32; 3];
        nl[a] = sign;
        let n = b.dir_to_world(&nl);
        let lambert = (n[0] * light.x + n[1] * light.y + n[2] * light.z).max(0.0);
        let s = AMBIENT + (1.0 - AMBIENT) * lambert;
        let local = b.to_local(p);
        let albedo = match self.materials[k] {
            Material::Wood(c) => {
                let grain = 0.92 + 0.08 * (local[0] * 40.0 + (local[1] * 7.0).sin() * 2.0).sin();
                c.map(|x| (x as f32 * grain) as u8)
            }
            Material::Floor => {
                let tile =
                    ((p[0] / 0.5).floor() as i32 + (p[1] / 0.5).floor() as i32).rem_euclid(2);
                if tile == 0 {
                    [190, 180, 165]
                } else {
                    [170, 160, 145]
                }
            }
            Material::Wall => [225, 222, 215],
            Material::Textured(ti) => {
                let (bx, cx) = ((a + 1) % 3, (a + 2) % 3);
                let u = (local[bx] / b.h[bx] + 1.0) * 0.5;
                let v = 1.0 - (local[cx] / b.h[cx] + 1.0) * 0.5;
                self.textures[ti].sample(u, v, face % 4)
            }
        };
        albedo.map(|x| (x as f32 * s).min(255.0) as u8)
    }
}

/// Scrambles a seed so that neighbouring seeds give unrelated textures.
fn splitmix64(seed: u64) -> u64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal draw (Box-Muller) from the caller's rng; the one normal
/// sampler of the workspace (sensor noise, localization noise, the oracle's noise).
pub fn std_normal<R: Rng + ?Sized>(rng: &mut R) -> f32 {
    let u1: f32 = rng.random::<f32>().max(1e-7);
    let u2: f32 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// Renders the scene with the objects in `present` from `camera_pose` (which
/// the frame also reports).
pub fn render<R: Rng + ?Sized>(
    scene: &Scene,
    present: &[bool],
    camera_pose: &Isometry3<f32>,
    intr: &Intrinsics,
    noise: &NoiseModel,
    rng: &mut R,
) -> RgbdFrame {
    let mut f = empty_frame(intr, camera_pose);
    Renderer::new(scene).render_into(present, camera_pose, camera_pose, intr, noise, rng, &mut f);
    f
}

/// A frame with a known pose error, for ICP tests: the robot believes
/// `believed`, the image is rendered from `believed * error`.
pub fn render_with_pose_error<R: Rng + ?Sized>(
    scene: &Scene,
    present: &[bool],
    believed: &Isometry3<f32>,
    error: &Isometry3<f32>,
    intr: &Intrinsics,
    noise: &NoiseModel,
    rng: &mut R,
) -> RgbdFrame {
    let mut f = empty_frame(intr, believed);
    Renderer::new(scene).render_into(
        present,
        &(believed * error),
        believed,
        intr,
        noise,
        rng,
        &mut f,
    );
    f
}

fn empty_frame(intr: &Intrinsics, pose: &Isometry3<f32>) -> RgbdFrame {
    RgbdFrame {
        intrinsics: *intr,
        color: Vec::new(),
        depth: Vec::new(),
        camera_pose: *pose,
    }
}

/// Back-projects every pixel with a return to a world point (through the frame's `camera_pose`).
pub fn frame_to_cloud(frame: &RgbdFrame) -> Vec<Point3<f32>> {
    let i = &frame.intrinsics;
    let w = i.width as usize;
    let mut out = Vec::with_capacity(frame.depth.len() / 2);
    for (k, &z) in frame.depth.iter().enumerate() {
        if z > 0.0 && z.is_finite() {
            let (u, v) = ((k % w) as f32 + 0.5, (k / w) as f32 + 0.5);
            out.push(frame.camera_pose * i.unproject(u, v, z));
        }
    }
    out
}

/// What a photograph of an object can show: its shape and its texture, not
/// where or how it stands in a room.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Appearance {
    /// Full extents in the object's own frame (m).
    pub size: Vector3<f32>,
    pub texture_seed: u64,
}

impl Appearance {
    /// How `o` looks (its pose dropped).
    pub fn of(o: &crate::SceneObject) -> Self {
        Self {
            size: o.obox.half * 2.0,
            texture_seed: o.texture_seed,
        }
    }
}

/// Where the studio's first camera stands, measured from the object's +x
/// face: off-axis, as a person photographing an object would stand, so that
/// no reference view is square to a face by construction.
pub const STUDIO_FIRST_VIEW: f32 = 0.35;

/// Reference images of an object photographed alone on a turntable in a
/// studio (plain grey background): `n_views` cameras evenly around it, 0.6 m
/// away and 0.3 m above its centre, looking at it. The studio knows only the
/// object's [`Appearance`]: a reference set never depends on where the
/// object stands in a scene or how it is turned.
pub fn render_reference_views(
    appearance: &Appearance,
    n_views: usize,
    width: u32,
    height: u32,
) -> Vec<RgbdFrame> {
    let center = Point3::new(0.0, 0.0, appearance.size.z / 2.0);
    let mut r = Renderer::empty();
    r.textures
        .push(Texture::procedural(appearance.texture_seed));
    r.push(
        OBox::new(center, 0.0, appearance.size),
        Material::Textured(0),
        Some(0),
    );
    let intr = Intrinsics::from_hfov(width, height, 40f32.to_radians(), 0.05, 5.0);
    let mut rng = Pcg64::seed_from_u64(0);
    (0..n_views)
        .map(|k| {
            let ang = STUDIO_FIRST_VIEW + k as f32 * std::f32::consts::TAU / n_views.max(1) as f32;
            let eye = center + Vector3::new(0.6 * ang.cos(), 0.6 * ang.sin(), 0.3);
            let pose = look_at(&eye, &center);
            let mut f = empty_frame(&intr, &pose);
            r.render_into(
                &[],
                &pose,
                &pose,
                &intr,
                &NoiseModel::default(),
                &mut rng,
                &mut f,
            );
            f
        })
        .collect()
}

/// The scene target's studio reference views ([`render_reference_views`] of
/// its [`Appearance`]): what a user photographing the target object would hand over.
pub fn render_target_reference(
    scene: &Scene,
    n_views: usize,
    width: u32,
    height: u32,
) -> Vec<RgbdFrame> {
    render_reference_views(
        &Appearance::of(scene.target_object()),
        n_views,
        width,
        height,
    )
}

/// An optical camera pose at `eye` looking at `target` with image-down towards world -z.
pub fn look_at(eye: &Point3<f32>, target: &Point3<f32>) -> Isometry3<f32> {
    let dir = target - eye;
    let up = if dir.cross(&Vector3::z()).norm() < 1e-6 {
        Vector3::y()
    } else {
        -Vector3::z()
    };
    Isometry3::from_parts(
        nalgebra::Translation3::from(eye.coords),
        nalgebra::UnitQuaternion::face_towards(&dir, &up),
    )
}

/// The prior map as points on the furniture surfaces, the floor and the walls,
/// about `spacing` m apart (clamped to at least 1 cm).
pub fn prior_map_cloud(scene: &Scene, spacing: f32) -> Vec<Point3<f32>> {
    let s = if spacing.is_finite() {
        spacing.max(0.01)
    } else {
        0.05
    };
    let mut out = Vec::new();
    for b in scene.furniture_boxes() {
        sample_box_surface(&b, s, &mut out);
    }
    let r = &scene.room;
    let (nx, ny, nz) = (
        ((r.max.x - r.min.x) / s) as usize,
        ((r.max.y - r.min.y) / s) as usize,
        (r.height / s) as usize,
    );
    for i in 0..=nx {
        for j in 0..=ny {
            out.push(Point3::new(
                r.min.x + i as f32 * s,
                r.min.y + j as f32 * s,
                0.0,
            ));
        }
    }
    for k in 0..=nz {
        let z = k as f32 * s;
        for i in 0..=nx {
            let x = r.min.x + i as f32 * s;
            out.push(Point3::new(x, r.min.y, z));
            out.push(Point3::new(x, r.max.y, z));
        }
        for j in 0..=ny {
            let y = r.min.y + j as f32 * s;
            out.push(Point3::new(r.min.x, y, z));
            out.push(Point3::new(r.max.x, y, z));
        }
    }
    out
}

fn sample_box_surface(b: &OBox, s: f32, out: &mut Vec<Point3<f32>>) {
    let h = b.half;
    for a in 0..3 {
        let (bi, ci) = ((a + 1) % 3, (a + 2) % 3);
        let nb = ((2.0 * h[bi] / s).ceil() as usize).max(1);
        let nc = ((2.0 * h[ci] / s).ceil() as usize).max(1);
        for sign in [-1.0f32, 1.0] {
            for i in 0..=nb {
                for j in 0..=nc {
                    let mut p = Vector3::zeros();
                    p[a] = sign * h[a];
                    p[bi] = -h[bi] + 2.0 * h[bi] * i as f32 / nb as f32;
                    p[ci] = -h[ci] + 2.0 * h[ci] * j as f32 / nc as f32;
                    out.push(b.to_world(&Point3::from(p)));
                }
            }
        }
    }
}
