//! `domains`: classic benchmark POMDPs written to their published
//! definitions (`docs/BENCHMARKS.md`), to validate the `pomdp` solver
//! against published numbers: [`Tiger`], [`RockSample`] (7,8), (11,11) and
//! our fixed (15,15) layout, and [`Tag`].
//!
//! Each implements [`pomdp::Pomdp`] with a small `Copy` state, POMCP's
//! preferred actions where POMCP had them, and particle reinvigoration.

pub mod rocksample;
pub mod tag;
pub mod tiger;

pub use rocksample::{RockAction, RockObs, RockSample, RockState};
pub use tag::{Tag, TagAction, TagState};
pub use tiger::{Tiger, TigerAction, TigerObs, TigerState};
