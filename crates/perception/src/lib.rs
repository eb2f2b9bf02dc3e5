//! `perception`: Algorithm 7 of the appendix on RGB-D frames (being built).

pub mod observation;

pub use observation::{ObjectReport, Observation};
