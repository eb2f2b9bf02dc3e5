//! `world`: geometry and the simulated room (being built).

pub mod camera;
pub mod geometry;

pub use camera::{Intrinsics, RgbdFrame};
pub use geometry::OBox;
