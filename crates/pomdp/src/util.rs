//! Small helpers shared by the solver.

use rand::{Rng, RngExt};

/// A uniform index in `0..n` (`n > 0`).
#[inline]
pub fn uniform_index<R: Rng + ?Sized>(rng: &mut R, n: usize) -> usize {
    rng.random_range(0..n)
}
