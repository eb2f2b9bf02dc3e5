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
        Self { center, yaw, half: size * 0.5 }
    }

    /// Full size (2 x half extents).
    pub fn size(&self) -> Vector3<f32> {
        self.half * 2.0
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
