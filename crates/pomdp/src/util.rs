//! Draws and seeds for problem implementations and their runners: a uniform
//! index, an allocation-free candidate set for rollout policies
//! ([`Preferred`]), and the seed derivation the solver itself uses, so that
//! a caller's generators are as independent as the solver's.
//!
//! (Inside the crate: GPOMCP's replay needs every tree step of a stored
//! simulation to be re-runnable on its own, so the rng of the step at depth
//! `d` of a simulation with seed `seed` is a fresh generator seeded from
//! `(seed, d)` alone.)

use rand::{Rng, RngExt};
use rand_pcg::Pcg64Mcg;

/// A uniform index in `0..n`, the draw a rollout policy makes most.
///
/// # Panics
///
/// If `n == 0` (there is nothing to choose from).
#[inline]
pub fn uniform_index<R: Rng + ?Sized>(rng: &mut R, n: usize) -> usize {
    rng.random_range(0..n)
}

/// A rollout policy's candidate set without allocation: push the preferred
/// actions (at most `N`), then draw uniformly among them, or among the legal
/// actions when none was pushed (POMCP's "smart" rollouts).
pub struct Preferred<A: Copy, const N: usize> {
    buf: [A; N],
    len: usize,
}

impl<A: Copy, const N: usize> Preferred<A, N> {
    /// An empty set; `fill` only initialises the buffer.
    #[inline]
    pub fn new(fill: A) -> Self {
        Self {
            buf: [fill; N],
            len: 0,
        }
    }

    /// Adds a preferred action (beyond `N` they are ignored).
    #[inline]
    pub fn push(&mut self, a: A) {
        if let Some(slot) = self.buf.get_mut(self.len) {
            *slot = a;
            self.len += 1;
        }
    }

    /// Uniform among the pushed actions, else among `legal` (non-empty).
    #[inline]
    pub fn draw_or<R: Rng + ?Sized>(&self, legal: &[A], rng: &mut R) -> A {
        if self.len == 0 {
            legal[uniform_index(rng, legal.len())]
        } else {
            self.buf[uniform_index(rng, self.len)]
        }
    }
}

/// SplitMix64's finaliser: a bijective, well-mixing map on `u64`, for
/// deriving fixed pseudo-random layouts (e.g. RockSample's 15x15 rocks).
#[inline]
pub const fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Mixes a seed with a tag (a depth, a thread index, a trial number) into a
/// new seed, so that one master seed gives independent streams.
#[inline]
pub fn mix_seed(seed: u64, tag: u64) -> u64 {
    splitmix64(seed ^ mixed_tag(tag))
}

/// [`mix_seed`]'s hash of its tag.
#[inline]
const fn mixed_tag(tag: u64) -> u64 {
    splitmix64(tag.wrapping_add(0x632B_E59B_D9B4_E019))
}

/// [`mixed_tag`] of every depth below 256: every tree step derives its rng
/// from its depth, and one hash of the two in that chain is a constant.
const DEPTH_TAGS: [u64; 256] = {
    let mut t = [0; 256];
    let mut d = 0;
    while d < t.len() {
        t[d] = mixed_tag(d as u64);
        d += 1;
    }
    t
};

/// A generator whose whole 128-bit state is derived from `seed` (the
/// solver's own choice, PCG64 MCG: fast and small).
#[inline]
pub fn rng_from_seed(seed: u64) -> Pcg64Mcg {
    let hi = splitmix64(seed);
    let lo = splitmix64(hi ^ 0xD1B5_4A32_D192_ED03);
    Pcg64Mcg::new((u128::from(hi) << 64) | u128::from(lo))
}

/// The rng of the tree step at absolute depth `depth` of the simulation with
/// seed `seed` (Algorithms 2-3: a stored step is replayed with exactly this
/// generator).
#[inline]
pub(crate) fn tree_step_rng(seed: u64, depth: u32) -> Pcg64Mcg {
    let tag = match DEPTH_TAGS.get(depth as usize) {
        Some(&t) => t,
        None => mixed_tag(u64::from(depth)),
    };
    rng_from_seed(splitmix64(seed ^ tag))
}

/// The rng that draws the hidden parts of added sub-states for the stored
/// simulation with seed `seed` (`GrowingPomdp::add_substates` during a grow);
/// `round` tells successive grows apart.
#[inline]
pub(crate) fn addition_rng(seed: u64, round: u32) -> Pcg64Mcg {
    rng_from_seed(mix_seed(seed ^ 0xA5A5_5A5A_F00D_CAFE, u64::from(round)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preferred_draws_among_the_pushed_else_the_legal() {
        let mut rng = tree_step_rng(3, 0);
        let legal = [1u8, 2, 3, 4];
        let none = Preferred::<u8, 2>::new(0);
        let seen: std::collections::BTreeSet<u8> =
            (0..200).map(|_| none.draw_or(&legal, &mut rng)).collect();
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), legal);
        let mut p = Preferred::<u8, 2>::new(0);
        for a in [7, 9, 11] {
            p.push(a); // the third does not fit and is ignored
        }
        let seen: std::collections::BTreeSet<u8> =
            (0..200).map(|_| p.draw_or(&legal, &mut rng)).collect();
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![7, 9]);
    }

    #[test]
    fn tree_step_rng_is_mix_seed_at_every_depth() {
        for depth in [0, 1, 89, 255, 256, 10_000] {
            assert_eq!(
                tree_step_rng(42, depth).next_u64(),
                rng_from_seed(mix_seed(42, u64::from(depth))).next_u64()
            );
        }
    }

    #[test]
    fn tree_step_rng_depends_on_seed_and_depth_only() {
        let a = tree_step_rng(7, 3).next_u64();
        let b = tree_step_rng(7, 3).next_u64();
        let c = tree_step_rng(7, 4).next_u64();
        let d = tree_step_rng(8, 3).next_u64();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn uniform_index_stays_in_range() {
        let mut rng = rng_from_seed(1);
        let mut seen = [0u32; 5];
        for _ in 0..5000 {
            seen[uniform_index(&mut rng, 5)] += 1;
        }
        for &n in &seen {
            assert!((800..1200).contains(&n), "{seen:?}");
        }
    }
}
