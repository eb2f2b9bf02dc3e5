//! Furniture from the prior map: each piece is a union of oriented boxes plus
//! the support surfaces (tops and boards) that objects can stand on.
//!
//! Furniture frame: origin at the centre of the footprint on the floor, x along
//! the width, y along the depth, z up. Shelves open towards local -y (their
//! back panel is at +y), so a shelf at yaw 0 standing at the north wall faces south.

use crate::geometry::OBox;
use nalgebra::{Point2, Point3, Vector2, Vector3};

/// Thickness of table tops (m).
pub const TABLE_TOP: f32 = 0.04;
/// Side of a square table leg (m).
pub const TABLE_LEG: f32 = 0.05;
/// Thickness of shelf boards, side and back panels (m).
pub const SHELF_PANEL: f32 = 0.02;
/// Free height assumed above an open top (cabinet, table, bed, top board) (m).
pub const OPEN_CLEARANCE: f32 = 1.0;

/// What a piece of furniture is; decides how its boxes and surfaces are laid out.
#[derive(Clone, Debug, PartialEq)]
pub enum FurnitureKind {
    /// A top slab on four legs.
    Table,
    /// Boards whose top faces are at the given heights (m above the floor),
    /// between two side panels and in front of a back panel.
    Shelf { boards: Vec<f32> },
    /// A closed box; its top is the one surface.
    Cabinet,
    /// A solid block (frame plus mattress); its top is the surface.
    Bed,
}

impl FurnitureKind {
    /// The kind's name as scene files spell it.
    pub fn name(&self) -> &'static str {
        match self {
            FurnitureKind::Table => "table",
            FurnitureKind::Shelf { .. } => "shelf",
            FurnitureKind::Cabinet => "cabinet",
            FurnitureKind::Bed => "bed",
        }
    }
}

/// A horizontal rectangle objects can stand on.
#[derive(Clone, Debug, PartialEq)]
pub struct SupportSurface {
    /// `"furniture"` for a single top, `"furniture/k"` for shelf board k (from the floor up).
    pub name: String,
    /// Index of the furniture piece in the scene.
    pub furniture: usize,
    pub center_xy: Point2<f32>,
    pub yaw: f32,
    pub half_xy: Vector2<f32>,
    /// Height of the top face (m).
    pub z: f32,
    /// Free height above the surface (to the next board, or [`OPEN_CLEARANCE`]).
    pub clearance: f32,
}

impl SupportSurface {
    /// A world (x, y) in the surface frame.
    pub fn to_local(&self, x: f32, y: f32) -> Vector2<f32> {
        let (s, c) = self.yaw.sin_cos();
        let dx = x - self.center_xy.x;
        let dy = y - self.center_xy.y;
        Vector2::new(c * dx + s * dy, -s * dx + c * dy)
    }

    /// A surface-frame offset as a world (x, y).
    pub fn to_world(&self, local: Vector2<f32>) -> Point2<f32> {
        let (s, c) = self.yaw.sin_cos();
        Point2::new(
            self.center_xy.x + c * local.x - s * local.y,
            self.center_xy.y + s * local.x + c * local.y,
        )
    }

    /// Whether the footprint of `b` lies on the surface, within `tol` (m) of its edges.
    pub fn holds_footprint(&self, b: &OBox, tol: f32) -> bool {
        b.footprint().iter().all(|p| {
            let l = self.to_local(p[0], p[1]);
            l.x.abs() <= self.half_xy.x + tol && l.y.abs() <= self.half_xy.y + tol
        })
    }

    /// Area (m^2).
    pub fn area(&self) -> f32 {
        4.0 * self.half_xy.x * self.half_xy.y
    }
}

/// A piece of furniture: its pose, its boxes (world frame) and its support surfaces.
#[derive(Clone, Debug, PartialEq)]
pub struct Furniture {
    pub name: String,
    pub kind: FurnitureKind,
    /// Footprint centre (x, y) and yaw.
    pub pose: [f32; 3],
    /// Width (local x), depth (local y), height.
    pub size: Vector3<f32>,
    pub boxes: Vec<OBox>,
    pub surfaces: Vec<SupportSurface>,
}

impl Furniture {
    /// Lays out the boxes and surfaces of a piece. `index` is its position in the
    /// scene (recorded in its surfaces). Sizes are taken as given; the scene
    /// validator checks them first.
    pub fn new(
        name: &str,
        kind: FurnitureKind,
        pose: [f32; 3],
        size: Vector3<f32>,
        index: usize,
    ) -> Self {
        let mut f = Furniture {
            name: name.to_string(),
            kind,
            pose,
            size,
            boxes: Vec::new(),
            surfaces: Vec::new(),
        };
        let (w, d, h) = (size.x, size.y, size.z);
        match f.kind.clone() {
            FurnitureKind::Table => {
                f.push_box([0.0, 0.0, h - TABLE_TOP / 2.0], [w, d, TABLE_TOP]);
                let lx = w / 2.0 - TABLE_LEG / 2.0;
                let ly = d / 2.0 - TABLE_LEG / 2.0;
                let lh = (h - TABLE_TOP).max(0.0);
                for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    f.push_box([sx * lx, sy * ly, lh / 2.0], [TABLE_LEG, TABLE_LEG, lh]);
                }
                f.push_surface(
                    name.to_string(),
                    [0.0, 0.0],
                    [w, d],
                    h,
                    OPEN_CLEARANCE,
                    index,
                );
            }
            FurnitureKind::Shelf { boards } => {
                let p = SHELF_PANEL;
                for sx in [-1.0, 1.0] {
                    f.push_box([sx * (w / 2.0 - p / 2.0), 0.0, h / 2.0], [p, d, h]);
                }
                f.push_box([0.0, d / 2.0 - p / 2.0, h / 2.0], [w - 2.0 * p, p, h]);
                let (iw, id) = (w - 2.0 * p, d - p);
                for (k, &top) in boards.iter().enumerate() {
                    let bottom = (top - p).max(0.0);
                    f.push_box(
                        [0.0, -p / 2.0, (top + bottom) / 2.0],
                        [iw, id, top - bottom],
                    );
                    let clearance = match boards.get(k + 1) {
                        Some(next) => next - p - top,
                        None => OPEN_CLEARANCE,
                    };
                    f.push_surface(
                        format!("{name}/{k}"),
                        [0.0, -p / 2.0],
                        [iw, id],
                        top,
                        clearance,
                        index,
                    );
                }
            }
            FurnitureKind::Cabinet | FurnitureKind::Bed => {
                f.push_box([0.0, 0.0, h / 2.0], [w, d, h]);
                f.push_surface(
                    name.to_string(),
                    [0.0, 0.0],
                    [w, d],
                    h,
                    OPEN_CLEARANCE,
                    index,
                );
            }
        }
        f
    }

    fn local_to_world(&self, x: f32, y: f32) -> (f32, f32) {
        let (s, c) = self.pose[2].sin_cos();
        (self.pose[0] + c * x - s * y, self.pose[1] + s * x + c * y)
    }

    fn push_box(&mut self, center: [f32; 3], size: [f32; 3]) {
        let (x, y) = self.local_to_world(center[0], center[1]);
        self.boxes.push(OBox::new(
            Point3::new(x, y, center[2]),
            self.pose[2],
            Vector3::from(size),
        ));
    }

    fn push_surface(
        &mut self,
        name: String,
        c: [f32; 2],
        size: [f32; 2],
        z: f32,
        clearance: f32,
        index: usize,
    ) {
        let (x, y) = self.local_to_world(c[0], c[1]);
        self.surfaces.push(SupportSurface {
            name,
            furniture: index,
            center_xy: Point2::new(x, y),
            yaw: self.pose[2],
            half_xy: Vector2::new(size[0] / 2.0, size[1] / 2.0),
            z,
            clearance,
        });
    }

    /// The whole piece's footprint as one box (for waypoint and room checks).
    pub fn hull(&self) -> OBox {
        OBox::new(
            Point3::new(self.pose[0], self.pose[1], self.size.z / 2.0),
            self.pose[2],
            self.size,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shelf_layout() {
        let s = Furniture::new(
            "s",
            FurnitureKind::Shelf {
                boards: vec![0.1, 0.5, 0.9],
            },
            [1.0, 2.0, 0.0],
            Vector3::new(0.8, 0.4, 1.2),
            3,
        );
        assert_eq!(s.boxes.len(), 3 + 3);
        assert_eq!(s.surfaces.len(), 3);
        assert_eq!(s.surfaces[1].name, "s/1");
        assert_eq!(s.surfaces[1].furniture, 3);
        assert!((s.surfaces[0].clearance - (0.5 - 0.02 - 0.1)).abs() < 1e-6);
        assert!((s.surfaces[1].half_xy.x - 0.38).abs() < 1e-6);
        // Board 0 top face at 0.1.
        let b = s.boxes[3];
        assert!((b.center.z + b.half.z - 0.1).abs() < 1e-6);
    }

    #[test]
    fn table_rotated_surface() {
        let t = Furniture::new(
            "t",
            FurnitureKind::Table,
            [0.0, 0.0, std::f32::consts::FRAC_PI_2],
            Vector3::new(1.2, 0.8, 0.75),
            0,
        );
        assert_eq!(t.boxes.len(), 5);
        let s = &t.surfaces[0];
        assert!((s.z - 0.75).abs() < 1e-6);
        // Rotated 90 deg: the width runs along world y.
        let b = OBox::new(
            Point3::new(0.0, 0.55, 0.8),
            0.0,
            Vector3::new(0.05, 0.05, 0.1),
        );
        assert!(s.holds_footprint(&b, 0.0));
        let off = OBox::new(
            Point3::new(0.55, 0.0, 0.8),
            0.0,
            Vector3::new(0.05, 0.05, 0.1),
        );
        assert!(!s.holds_footprint(&off, 0.0));
    }
}
