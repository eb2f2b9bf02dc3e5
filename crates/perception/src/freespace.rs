//! Free-space evidence for known objects (line 8, the observation): a frame
//! that sees *through* a known object's box says that the object is not
//! there.
//!
//! The `Observation` reports objects, not their absence. A known object the
//! frame does not report may be out of view, occluded, or gone (taken away,
//! or a phantom of segmentation: a sliver of another object's face). Only the
//! last is evidence, and the depth image tells them apart: at each octant
//! centre of the box, a return well behind the centre means the ray passed
//! through the box; one in front means occlusion; one at the centre means
//! something is there.

use nalgebra::{Isometry3, Point3};
use world::{Intrinsics, OBox};

/// What a depth image says of the 8 octant centres of a box.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeenThrough {
    /// Octants (bit `ix + 2 iy + 4 iz`) whose centre the camera sees through.
    pub free: u8,
    /// Whether some octant centre lies on a surface the camera sees.
    pub surface: bool,
}

impl SeenThrough {
    /// The box is seen empty: at least `min_free` octants seen through and none on a surface.
    pub fn absent(&self, min_free: u32) -> bool {
        !self.surface && self.free.count_ones() >= min_free
    }
}

/// Classifies the octant centres of `b` against `depth` (row-major, along
/// the optical axis, 0 = no return) from the camera at `world_to_cam`. A
/// centre at depth `z` is free when the return behind its pixel is beyond
/// `z + max(noise_k z^2, min_tol)` and on a surface when within that of `z`;
/// centres outside the image or the depth range, or without a return, say
/// nothing (`noise_k`: 3 sigma of the depth noise per m^2).
pub fn seen_through(
    b: &OBox,
    depth: &[f32],
    k: &Intrinsics,
    world_to_cam: &Isometry3<f32>,
    noise_k: f32,
    min_tol: f32,
) -> SeenThrough {
    let mut out = SeenThrough::default();
    if depth.len() != k.width as usize * k.height as usize {
        return out;
    }
    for cell in 0..8u8 {
        let sign = |bit: u8| if cell & bit != 0 { 0.5 } else { -0.5 };
        let local = Point3::new(sign(1) * b.half.x, sign(2) * b.half.y, sign(4) * b.half.z);
        let Some((z, d)) = return_at(depth, k, world_to_cam, &b.to_world(&local)) else {
            continue;
        };
        let tol = (noise_k * z * z).max(min_tol);
        if d > z + tol {
            out.free |= 1 << cell;
        } else if d >= z - tol {
            out.surface = true;
        }
    }
    out
}

/// The cells of `b` the frame sees, by the planner's rule
/// ([`world::visibility::visible_cells_with`]: a facing quarter-face patch
/// with a sample in the frustum) with the depth image as the occlusion test:
/// a sample is seen unless the return at its pixel is nearer than it by more
/// than `max(noise_k z^2, min_tol)`. A sample without a return counts as
/// seen (nothing was in front of it).
///
/// Why not the points alone: the planner predicts a cell seen from a box
/// model, so a round object (hidden_2's can, hidden_3's cup), whose surface
/// leaves the corners of its box empty, sent few points near the back half
/// of its side faces, the planner's predicted cells went unreported, and it
/// repeated the views it expected to complete them.
pub fn depth_seen_cells(
    b: &OBox,
    view: &world::View,
    depth: &[f32],
    world_to_cam: &Isometry3<f32>,
    noise_k: f32,
    min_tol: f32,
) -> u8 {
    let k = &view.intrinsics;
    if depth.len() != k.width as usize * k.height as usize {
        return 0;
    }
    world::visibility::visible_cells_with(view, b, |w| {
        depth_sees(
            depth,
            k,
            world_to_cam,
            &Point3::new(w[0], w[1], w[2]),
            noise_k,
            min_tol,
        )
    })
}

/// Whether `depth` shows nothing in front of world point `p`: the return at
/// its pixel is not nearer than `p` by more than `max(noise_k z^2, min_tol)`.
/// Outside the image or depth range, or without a return, it says nothing
/// against (true): callers ask it of points a geometric model already
/// predicts seen.
pub fn depth_sees(
    depth: &[f32],
    k: &Intrinsics,
    world_to_cam: &Isometry3<f32>,
    p: &Point3<f32>,
    noise_k: f32,
    min_tol: f32,
) -> bool {
    return_at(depth, k, world_to_cam, p)
        .is_none_or(|(z, d)| d >= z - (noise_k * z * z).max(min_tol))
}

/// The depth `z` of world point `p` in the camera and the return `d` at its
/// pixel, or `None` outside the image or depth range, or without a return.
fn return_at(
    depth: &[f32],
    k: &Intrinsics,
    world_to_cam: &Isometry3<f32>,
    p: &Point3<f32>,
) -> Option<(f32, f32)> {
    let (w, h) = (k.width as usize, k.height as usize);
    let pc = world_to_cam * p;
    if pc.z < k.near || pc.z > k.far {
        return None;
    }
    let px = k.project(&pc)?;
    let (u, v) = (px.x.floor(), px.y.floor());
    if u < 0.0 || v < 0.0 || u >= w as f32 || v >= h as f32 {
        return None;
    }
    let d = depth[v as usize * w + u as usize];
    (d.is_finite() && d > 0.0).then_some((pc.z, d))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// Camera at the origin looking along +z (optical frame = world), a
    /// 10 cm box 2 m ahead, a wall at 3 m.
    fn setup() -> (Intrinsics, OBox, Vec<f32>) {
        let k = Intrinsics::from_hfov(64, 48, 60f32.to_radians(), 0.3, 4.5);
        let b = OBox::new(Point3::new(0.0, 0.0, 2.0), 0.0, Vector3::repeat(0.05));
        (k, b, vec![3.0; 64 * 48])
    }

    fn classify(k: &Intrinsics, b: &OBox, depth: &[f32]) -> SeenThrough {
        seen_through(b, depth, k, &Isometry3::identity(), 0.0045, 0.02)
    }

    /// The box's pixels: those whose ray meets its front face (z = 1.95).
    fn paint(k: &Intrinsics, depth: &mut [f32], z: f32, half: f32) {
        for v in 0..k.height as usize {
            for u in 0..k.width as usize {
                let p = k.unproject(u as f32 + 0.5, v as f32 + 0.5, 1.95);
                if p.x.abs() <= half && p.y.abs() <= half {
                    depth[v * k.width as usize + u] = z;
                }
            }
        }
    }

    #[test]
    fn an_empty_box_is_seen_through() {
        let (k, b, depth) = setup();
        let s = classify(&k, &b, &depth);
        assert_eq!(s.free, 0xFF);
        assert!(s.absent(4));
    }

    #[test]
    fn a_present_or_occluded_object_is_not_absent() {
        let (k, b, mut depth) = setup();
        paint(&k, &mut depth, 1.95, 0.05); // the object's front face
        let s = classify(&k, &b, &depth);
        assert!(!s.absent(1), "{s:?}");
        let (_, _, mut depth) = setup();
        paint(&k, &mut depth, 1.0, 0.2); // something in front of it
        let s = classify(&k, &b, &depth);
        assert_eq!(s.free, 0);
        assert!(!s.absent(1));
        // no returns say nothing
        let s = classify(&k, &b, &vec![0.0; depth.len()]);
        assert_eq!(s, SeenThrough::default());
    }
}
