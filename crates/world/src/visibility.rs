//! Which parts of the world a camera view sees: the 8 octant cells of an
//! object box (MODEL.md section 2) and the cells of the support-surface grid
//! (section 5). This is the inner loop of every planner simulation, so it
//! allocates nothing: occluder candidates live in a fixed stack array, culled
//! per query by a cone around the queried box or surface.

use crate::geometry::{OBox, RayBox};
use crate::scene::Scene;
use crate::view::View;

/// `active` mask meaning "every other box occludes".
pub const ALL: u64 = u64::MAX;
/// Outward offset (m) of patch sample points, so that a box never blocks its own samples.
pub const PATCH_EPS: f32 = 0.002;
/// Offsets of the 5 samples per quarter-face patch, in units of the patch half size.
pub const PATCH_SAMPLES: [[f32; 2]; 5] = [
    [0.0, 0.0],
    [-0.7, -0.7],
    [0.7, -0.7],
    [-0.7, 0.7],
    [0.7, 0.7],
];
/// Capacity of the per-query candidate list; beyond it a query falls back to testing every box.
const CAP: usize = 48;

/// The static occluders (furniture boxes) in ray-casting form.
#[derive(Clone, Debug, Default)]
pub struct Occluders {
    pub boxes: Vec<RayBox>,
}

impl Occluders {
    pub fn new(boxes: &[OBox]) -> Self {
        Occluders {
            boxes: boxes.iter().map(RayBox::from_obox).collect(),
        }
    }

    /// Every furniture box of the scene.
    pub fn from_scene(scene: &Scene) -> Self {
        Occluders::new(&scene.furniture_boxes())
    }
}

/// The `active` mask of the objects whose flag is set (bit `i` for object
/// `i`; objects from 64 on always take part, see [`is_active`]).
pub fn active_mask(flags: impl IntoIterator<Item = bool>) -> u64 {
    flags
        .into_iter()
        .take(64)
        .enumerate()
        .fold(0, |m, (i, f)| if f { m | (1u64 << i) } else { m })
}

/// Whether `others[i]` takes part as an occluder: bit `i` of `active` (indices >= 64 always do).
#[inline(always)]
fn is_active(active: u64, i: usize) -> bool {
    i >= 64 || active & (1u64 << i) != 0
}

/// A cone from the camera enclosing a sphere; culls occluders that cannot touch
/// any ray from the camera into that sphere.
struct Cone {
    o: [f32; 3],
    u: [f32; 3],
    reach: f32,
    tan_a: f32,
    sec_a: f32,
    everything: bool,
}

impl Cone {
    fn new(o: [f32; 3], c: [f32; 3], r: f32) -> Cone {
        let v = [c[0] - o[0], c[1] - o[1], c[2] - o[2]];
        let d = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if d <= r * 1.001 + 1e-6 {
            return Cone {
                o,
                u: [0.0; 3],
                reach: 0.0,
                tan_a: 0.0,
                sec_a: 0.0,
                everything: true,
            };
        }
        let s = r / d;
        let cos_a = (1.0 - s * s).sqrt();
        Cone {
            o,
            u: [v[0] / d, v[1] / d, v[2] / d],
            reach: d + r,
            tan_a: s / cos_a,
            sec_a: 1.0 / cos_a,
            everything: false,
        }
    }

    #[inline(always)]
    fn may_hit(&self, q: &[f32; 3], rq: f32) -> bool {
        if self.everything {
            return true;
        }
        let v = [q[0] - self.o[0], q[1] - self.o[1], q[2] - self.o[2]];
        let s = v[0] * self.u[0] + v[1] * self.u[1] + v[2] * self.u[2];
        if s < -rq || s - rq > self.reach {
            return false;
        }
        let h2 = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2] - s * s).max(0.0);
        let allowed = s.max(0.0) * self.tan_a + rq * self.sec_a;
        h2 <= allowed * allowed
    }
}

/// Occluders that may block rays into one query region.
struct Candidates {
    b: [RayBox; CAP],
    n: usize,
    overflow: bool,
}

impl Candidates {
    fn gather(
        cone: &Cone,
        occ: &Occluders,
        others: &[OBox],
        active: u64,
        skip: usize,
    ) -> Candidates {
        let mut c = Candidates {
            b: [RayBox::default(); CAP],
            n: 0,
            overflow: false,
        };
        for b in &occ.boxes {
            if cone.may_hit(&b.c, b.radius) {
                c.push(*b);
            }
        }
        for (i, b) in others.iter().enumerate() {
            if i == skip || !is_active(active, i) {
                continue;
            }
            let q = [b.center.x, b.center.y, b.center.z];
            if cone.may_hit(&q, b.half.norm()) {
                c.push(RayBox::from_obox(b));
            }
        }
        c
    }

    #[inline(always)]
    fn push(&mut self, b: RayBox) {
        if self.n < CAP {
            self.b[self.n] = b;
            self.n += 1;
        } else {
            self.overflow = true;
        }
    }

    /// Whether the segment `o -> o + d` is blocked. On overflow every box is tested.
    #[inline(always)]
    fn blocked(
        &self,
        o: &[f32; 3],
        d: &[f32; 3],
        occ: &Occluders,
        others: &[OBox],
        active: u64,
        skip: usize,
    ) -> bool {
        if self.overflow {
            return blocked_by_all(o, d, occ, others, active, skip);
        }
        self.b[..self.n].iter().any(|b| b.segment_blocked(o, d))
    }
}

/// The slow path: every static box and every active other box.
fn blocked_by_all(
    o: &[f32; 3],
    d: &[f32; 3],
    occ: &Occluders,
    others: &[OBox],
    active: u64,
    skip: usize,
) -> bool {
    occ.boxes.iter().any(|b| b.segment_blocked(o, d))
        || others.iter().enumerate().any(|(i, b)| {
            i != skip && is_active(active, i) && RayBox::from_obox(b).segment_blocked(o, d)
        })
}

/// The quarter-face patches of a box that face the camera: `(octant, axis, sign, patch centre (box frame))`.
/// Calls `f` for each and stops early when `f` returns `true`.
#[inline(always)]
fn for_each_facing_patch(
    tb: &RayBox,
    cam_local: &[f32; 3],
    mut f: impl FnMut(u8, usize, [f32; 3]) -> bool,
) {
    for a in 0..3 {
        let sign = if cam_local[a] > tb.h[a] {
            1.0
        } else if cam_local[a] < -tb.h[a] {
            -1.0
        } else {
            continue;
        };
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        for q in 0..4u8 {
            let (qb, qc) = (q & 1, q >> 1);
            let mut oct = 0u8;
            if sign > 0.0 {
                oct |= 1 << a;
            }
            oct |= qb << b;
            oct |= qc << c;
            let mut p = [0.0f32; 3];
            p[a] = sign * (tb.h[a] + PATCH_EPS);
            p[b] = if qb == 1 { 0.5 } else { -0.5 } * tb.h[b];
            p[c] = if qc == 1 { 0.5 } else { -0.5 } * tb.h[c];
            if f(oct, a, p) {
                return;
            }
        }
    }
}

/// The world point of sample `s` (in units of the patch half size) on the
/// patch centred at `centre` (box frame) of the face normal to axis `a`.
#[inline(always)]
fn patch_sample(tb: &RayBox, centre: [f32; 3], a: usize, s: &[f32; 2]) -> [f32; 3] {
    let (b, c) = ((a + 1) % 3, (a + 2) % 3);
    let mut p = centre;
    p[b] += s[0] * 0.5 * tb.h[b];
    p[c] += s[1] * 0.5 * tb.h[c];
    local_to_world(tb, &p)
}

/// A box-frame offset to a world point.
#[inline(always)]
fn local_to_world(tb: &RayBox, p: &[f32; 3]) -> [f32; 3] {
    let w = tb.dir_to_world(p);
    [tb.c[0] + w[0], tb.c[1] + w[1], tb.c[2] + w[2]]
}

/// Which of the target's 8 octant cells the view sees (bit `ix + 2 iy + 4 iz`).
///
/// A cell is seen when one of its quarter-face patches faces the camera and
/// one of [`PATCH_SAMPLES`] on it is in the frustum and depth range with the
/// segment from the camera unblocked by the static occluders and the `others`
/// whose bit is set in `active` (`skip` = the target's own index there, or `usize::MAX`).
pub fn visible_cells(
    view: &View,
    target: &OBox,
    occ: &Occluders,
    others: &[OBox],
    active: u64,
    skip: usize,
) -> u8 {
    let tb = RayBox::from_obox(target);
    if !view.sphere_may_intersect(&tb.c, tb.radius + PATCH_EPS) {
        return 0;
    }
    let o = view.origin;
    let cam_local = tb.to_local(&o);
    let cone = Cone::new(o, tb.c, tb.radius + 2.0 * PATCH_EPS);
    let cands = Candidates::gather(&cone, occ, others, active, skip);
    let mut mask = 0u8;
    for_each_facing_patch(&tb, &cam_local, |oct, a, centre| {
        if mask & (1 << oct) != 0 {
            return false;
        }
        for s in PATCH_SAMPLES {
            let w = patch_sample(&tb, centre, a, &s);
            if !view.in_frustum(&w) {
                continue;
            }
            let d = [w[0] - o[0], w[1] - o[1], w[2] - o[2]];
            if !cands.blocked(&o, &d, occ, others, active, skip) {
                mask |= 1 << oct;
                break;
            }
        }
        mask == 0xFF
    });
    mask
}

/// [`visible_cells`]' rule with the occlusion test left to `unblocked`
/// (a sample's world point, in the frustum -> whether the camera sees it):
/// a real depth image can answer it where no model of the occluders exists.
/// Same patches and samples as the planner's model, so the two agree on
/// which cells a view can show.
pub fn visible_cells_with(
    view: &View,
    target: &OBox,
    unblocked: impl FnMut(&[f32; 3]) -> bool,
) -> u8 {
    cells_where(view, target, &PATCH_SAMPLES, unblocked)
}

/// The cells with a facing patch one of whose `samples` (in units of the
/// patch half size) is in the frustum and `unblocked`; no culling.
fn cells_where(
    view: &View,
    target: &OBox,
    samples: &[[f32; 2]],
    mut unblocked: impl FnMut(&[f32; 3]) -> bool,
) -> u8 {
    let tb = RayBox::from_obox(target);
    let mut mask = 0u8;
    for_each_facing_patch(&tb, &tb.to_local(&view.origin), |oct, a, centre| {
        if mask & (1 << oct) == 0
            && samples.iter().any(|s| {
                let w = patch_sample(&tb, centre, a, s);
                view.in_frustum(&w) && unblocked(&w)
            })
        {
            mask |= 1 << oct;
        }
        mask == 0xFF
    });
    mask
}

/// Slow reference for tests: an `n x n` grid of samples over `[-0.7, 0.7]^2` of
/// every facing patch, every ray tested against every box. With `n = 15` its
/// samples include [`PATCH_SAMPLES`], so [`visible_cells`] is always a subset.
pub fn visible_cells_reference(
    view: &View,
    target: &OBox,
    occ: &Occluders,
    others: &[OBox],
    active: u64,
    skip: usize,
    n: usize,
) -> u8 {
    let n = n.max(1);
    let f = |k: usize| {
        if n == 1 {
            0.0
        } else {
            -0.7 + 1.4 * k as f32 / (n - 1) as f32
        }
    };
    let samples: Vec<[f32; 2]> = (0..n)
        .flat_map(|i| (0..n).map(move |j| [f(i), f(j)]))
        .collect();
    cells_by_samples(view, target, occ, others, active, skip, &samples)
}

/// [`visible_cells_reference`] restricted to the exact [`PATCH_SAMPLES`]: must equal [`visible_cells`].
pub fn visible_cells_exact(
    view: &View,
    target: &OBox,
    occ: &Occluders,
    others: &[OBox],
    active: u64,
    skip: usize,
) -> u8 {
    cells_by_samples(view, target, occ, others, active, skip, &PATCH_SAMPLES)
}

/// The brute-force cell mask behind both references: every given sample
/// offset (in units of the patch half size) on every facing patch, every ray
/// tested against every box, no culling.
fn cells_by_samples(
    view: &View,
    target: &OBox,
    occ: &Occluders,
    others: &[OBox],
    active: u64,
    skip: usize,
    samples: &[[f32; 2]],
) -> u8 {
    let o = view.origin;
    cells_where(view, target, samples, |w| {
        let d = [w[0] - o[0], w[1] - o[1], w[2] - o[2]];
        !blocked_by_all(&o, &d, occ, others, active, skip)
    })
}

/// Cells of every box in `boxes` at once (`out[i]` for `boxes[i]`, each box
/// skipping itself and occluded by the active others): the per-step observation.
pub fn visible_cells_all(
    view: &View,
    boxes: &[OBox],
    occ: &Occluders,
    active: u64,
    out: &mut [u8],
) {
    for (i, (b, m)) in boxes.iter().zip(out.iter_mut()).enumerate() {
        *m = if is_active(active, i) {
            visible_cells(view, b, occ, boxes, active, i)
        } else {
            0
        };
    }
}

pub(crate) use private::*;
mod private {
    use super::*;

    /// Candidate gathering for a region (used by the grid module). `occ`
    /// is the static occluders to test (empty where a static mask already did).
    pub(crate) struct RegionQuery {
        cone_cands: Candidates,
    }

    impl RegionQuery {
        pub(crate) fn new(
            o: [f32; 3],
            c: [f32; 3],
            r: f32,
            occ: &Occluders,
            others: &[OBox],
            active: u64,
        ) -> Self {
            let cone = Cone::new(o, c, r);
            RegionQuery {
                cone_cands: Candidates::gather(&cone, occ, others, active, usize::MAX),
            }
        }

        /// Whether the segment is blocked; `occ`, `others` and `active` as given to [`Self::new`].
        #[inline(always)]
        pub(crate) fn blocked(
            &self,
            o: &[f32; 3],
            d: &[f32; 3],
            occ: &Occluders,
            others: &[OBox],
            active: u64,
        ) -> bool {
            self.cone_cands
                .blocked(o, d, occ, others, active, usize::MAX)
        }
    }

    pub(crate) fn blocked_all(
        o: &[f32; 3],
        d: &[f32; 3],
        occ: &Occluders,
        others: &[OBox],
        active: u64,
    ) -> bool {
        blocked_by_all(o, d, occ, others, active, usize::MAX)
    }
}
