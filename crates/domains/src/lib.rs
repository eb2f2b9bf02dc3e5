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

pub use rocksample::{CheckCounter, RockAction, RockObs, RockSample, RockState};
pub use tag::{Tag, TagAction, TagState};
pub use tiger::{Tiger, TigerAction, TigerObs, TigerState};

/// A generator that returns one fixed word: the models' tests use it to
/// place a draw exactly (at or beside a probability threshold).
#[cfg(test)]
pub(crate) struct Fixed(pub u64);

#[cfg(test)]
impl rand::TryRng for Fixed {
    type Error = core::convert::Infallible;
    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        Ok(self.0 as u32)
    }
    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        Ok(self.0)
    }
    fn try_fill_bytes(&mut self, d: &mut [u8]) -> Result<(), Self::Error> {
        d.fill(0);
        Ok(())
    }
}
