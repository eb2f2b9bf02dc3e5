//! `pomdp`: an online POMDP solver core that knows nothing of robots.
//!
//! (crate-level docs to be completed by the solver-core work)

pub mod model;
pub mod util;

pub use model::{GrowingPomdp, Pomdp, Step};
