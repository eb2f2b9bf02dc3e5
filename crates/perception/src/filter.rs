//! Algorithm 7, line 3: the point-cloud filter. Keeps points inside the room
//! rectangle and in the clearance volume above a support surface, then drops
//! points the prior map already explains (within `d` of a map point).

use nalgebra::{Point2, Point3, Vector2};

use crate::PointIndex;

/// A horizontal support rectangle (table top, shelf board, ...) and the
/// height above it in which objects are looked for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surface {
    /// Centre of the rectangle in the xy plane (m).
    pub center_xy: Point2<f32>,
    /// Rotation of the rectangle about z (rad).
    pub yaw: f32,
    /// Half extents along the rectangle's own x and y (m).
    pub half_xy: Vector2<f32>,
    /// Height of the surface (m).
    pub z: f32,
    /// Height above `z` up to which points belong to its workspace (m),
    /// e.g. the gap to the next shelf board.
    pub clearance: f32,
}

impl Surface {
    /// `p`'s xy in the rectangle's frame.
    #[inline]
    pub fn local_xy(&self, p: &Point3<f32>) -> Vector2<f32> {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p.x - self.center_xy.x, p.y - self.center_xy.y);
        Vector2::new(c * dx + s * dy, -s * dx + c * dy)
    }

    /// Whether `p`'s footprint lies on the rectangle grown by `margin`.
    #[inline]
    pub fn covers_xy(&self, p: &Point3<f32>, margin: f32) -> bool {
        let l = self.local_xy(p);
        l.x.abs() <= self.half_xy.x + margin && l.y.abs() <= self.half_xy.y + margin
    }

    /// Whether `p` is in this surface's workspace: on the footprint and
    /// strictly above the surface by `min_height`, at most `clearance` above it.
    #[inline]
    pub fn holds(&self, p: &Point3<f32>, min_height: f32) -> bool {
        let h = p.z - self.z;
        h > min_height && h <= self.clearance && self.covers_xy(p, 0.0)
    }
}

/// The region objects may occupy: a room rectangle and its support surfaces.
#[derive(Clone, Debug, PartialEq)]
pub struct Workspace {
    pub room_min: Point2<f32>,
    pub room_max: Point2<f32>,
    pub surfaces: Vec<Surface>,
    /// Points closer than this above a surface count as the surface itself.
    pub min_height: f32,
}

impl Workspace {
    /// Whether `p` lies inside the room and above one of the surfaces.
    #[inline]
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        let in_room = p.x >= self.room_min.x
            && p.x <= self.room_max.x
            && p.y >= self.room_min.y
            && p.y <= self.room_max.y;
        in_room && self.surfaces.iter().any(|s| s.holds(p, self.min_height))
    }

    /// The highest surface under `p` (on its footprint, grown by `margin`)
    /// whose top lies below `p.z + tol`.
    pub fn support_below(&self, p: &Point3<f32>, margin: f32, tol: f32) -> Option<&Surface> {
        self.surfaces
            .iter()
            .filter(|s| s.covers_xy(p, margin) && s.z <= p.z + tol)
            .max_by(|a, b| a.z.total_cmp(&b.z))
    }
}

/// Algorithm 7, line 3 (crop): indices of the finite points inside the workspace.
pub fn crop_to_workspace(points: &[Point3<f32>], ws: &Workspace, out: &mut Vec<usize>) {
    out.clear();
    for (i, p) in points.iter().enumerate() {
        if p.coords.iter().all(|c| c.is_finite()) && ws.contains(p) {
            out.push(i);
        }
    }
}

/// Algorithm 7, line 3 (map removal): keeps the indices in `idx` whose point
/// is farther than `d` from every map point.
pub fn remove_map_explained(
    points: &[Point3<f32>],
    idx: &mut Vec<usize>,
    map: &PointIndex,
    d: f32,
) {
    idx.retain(|&i| !map.any_within(&points[i], d));
}

/// Map removal against surfaces: keeps the indices in `idx` whose point is
/// farther than `radius` from every map point, or whose distance to the
/// tangent plane of its nearest map point (`normals`, zero = unknown, then
/// the point distance counts) is more than `d`. With a map sampled every
/// 2 cm a point on a mapped surface is up to 1.4 cm from the nearest sample,
/// so a point-distance rule with `d` = 2 cm leaves furniture and wall points
/// whenever localization is off by more than about 6 mm. `d` grows with the
/// squared distance from `camera` as `noise_k r^2` where that is larger
/// (depth noise; board tops 3 m away otherwise leave specks that join objects).
// Each argument is one of the stage's inputs (cloud, kept set, map, normals,
// camera, thresholds); a struct would only rename them at the one caller.
#[allow(clippy::too_many_arguments)]
pub fn remove_map_explained_planes(
    points: &[Point3<f32>],
    idx: &mut Vec<usize>,
    map: &PointIndex,
    map_points: &[Point3<f32>],
    normals: &[nalgebra::Vector3<f32>],
    d: f32,
    radius: f32,
    camera: &Point3<f32>,
    noise_k: f32,
) {
    idx.retain(|&i| {
        let p = &points[i];
        // depth noise grows as z^2: 3 sigma of a Kinect-class sensor at 3 m is 4 cm
        let ray = p - camera;
        let r2 = ray.norm_squared();
        let noise = noise_k * r2;
        let radius = radius.max(2.0 * d.max(noise));
        match map.nearest_within(p, radius) {
            None => true,
            Some((j, d2)) => {
                let n = normals[j];
                if n == nalgebra::Vector3::zeros() {
                    d2.sqrt() > d.max(noise)
                } else {
                    // the noise runs along the ray: off a plane it moves a point by
                    // its share along the normal, small for a board seen at a grazing
                    // angle (the whole noise as the bound cut the bottom off a cup seen
                    // past a board from across the room)
                    let along_normal = noise * (ray.dot(&n).abs() / r2.sqrt().max(1e-6));
                    (p - map_points[j]).dot(&n).abs() > d.max(along_normal)
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Surface {
        Surface {
            center_xy: Point2::new(1.0, 1.0),
            yaw: std::f32::consts::FRAC_PI_4,
            half_xy: Vector2::new(0.5, 0.2),
            z: 0.7,
            clearance: 0.4,
        }
    }

    #[test]
    fn crop_keeps_points_above_the_rotated_table_only() {
        let ws = Workspace {
            room_min: Point2::new(0.0, 0.0),
            room_max: Point2::new(3.0, 3.0),
            surfaces: vec![table()],
            min_height: 0.005,
        };
        let pts = vec![
            Point3::new(1.0, 1.0, 0.8),   // above the centre: kept
            Point3::new(1.3, 1.3, 0.8),   // along the long (rotated) axis: kept
            Point3::new(1.3, 0.7, 0.8),   // off the short axis: dropped
            Point3::new(1.0, 1.0, 0.701), // the table top itself: dropped
            Point3::new(1.0, 1.0, 1.2),   // above the clearance: dropped
            Point3::new(f32::NAN, 1.0, 0.8),
        ];
        let mut idx = Vec::new();
        crop_to_workspace(&pts, &ws, &mut idx);
        assert_eq!(idx, vec![0, 1]);
    }

    #[test]
    fn map_removal_drops_explained_points() {
        let map = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let index = PointIndex::new(&map).unwrap();
        let pts = vec![
            Point3::new(0.005, 0.0, 0.0),
            Point3::new(0.5, 0.0, 0.0),
            Point3::new(1.0, 0.009, 0.0),
        ];
        let mut idx = vec![0, 1, 2];
        remove_map_explained(&pts, &mut idx, &index, 0.01);
        assert_eq!(idx, vec![1]);
    }
}
