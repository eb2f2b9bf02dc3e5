//! Pinhole camera intrinsics and the RGB-D frame: the types perception consumes.
//!
//! Camera frames are *optical*: x right, y down, z forward (along the view
//! direction). A camera pose is the isometry camera -> world.

use nalgebra::{Isometry3, Point2, Point3};

/// Pinhole intrinsics plus the sensor's valid depth range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    /// Closest valid depth (m); nearer returns read as no return.
    pub near: f32,
    /// Farthest valid depth (m).
    pub far: f32,
}

impl Intrinsics {
    /// Square-pixel intrinsics from a horizontal field of view (radians).
    pub fn from_hfov(width: u32, height: u32, hfov: f32, near: f32, far: f32) -> Self {
        let fx = (width as f32 / 2.0) / (hfov / 2.0).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: width as f32 / 2.0,
            cy: height as f32 / 2.0,
            near,
            far,
        }
    }

    /// Projects a point in the optical frame to pixel coordinates, `None` behind the camera.
    pub fn project(&self, p: &Point3<f32>) -> Option<Point2<f32>> {
        (p.z > 1e-6)
            .then(|| Point2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Back-projects pixel (u, v) (pixel centres at +0.5) at depth `z` (along the optical axis).
    pub fn unproject(&self, u: f32, v: f32, z: f32) -> Point3<f32> {
        Point3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z)
    }
}

/// One RGB-D frame as a robot (simulated or real) delivers it.
#[derive(Clone, Debug)]
pub struct RgbdFrame {
    pub intrinsics: Intrinsics,
    /// Row-major RGB, `width * height` entries.
    pub color: Vec<[u8; 3]>,
    /// Row-major depth along the optical axis in metres; `0.0` means no return.
    pub depth: Vec<f32>,
    /// The camera pose the robot *believes* (odometry/AMCL estimate, camera -> world).
    pub camera_pose: Isometry3<f32>,
}
