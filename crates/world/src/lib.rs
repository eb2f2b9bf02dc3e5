//! `world`: geometry and the simulated room (being built).

pub mod camera;
