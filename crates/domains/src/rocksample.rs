//! RockSample(n, k) (Smith & Simmons 2004), as `BENCHMARKS.md` defines it
//! and POMCP's code implements it.
//!
//! The state is `Copy` and small (22 bytes): robot cell, two rock bitmasks,
//! and per rock one byte of the two history counters that POMCP keeps in its
//! state for the preferred-actions knowledge (they are functions of the
//! action-observation history, so every particle of a node agrees on them).
//! Particles are most of what a tree stores, so the byte matters: the
//! counters took 32 bytes as two arrays.

use pomdp::util::{Preferred, uniform_index};
use pomdp::{Pomdp, Step};
use rand::{Rng, RngExt};

/// Most rocks a state can hold (bitmasks are `u16`).
pub const MAX_ROCKS: usize = 16;

/// The reward of exiting east, and of sampling a good rock.
pub const GOOD: f64 = 10.0;
/// The penalty of sampling a bad rock.
pub const BAD: f64 = -10.0;
/// The penalty of bumping into the border or sampling off a rock.
pub const PENALTY: f64 = -100.0;

/// An action. `Check(i)` checks rock `i`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RockAction {
    North,
    South,
    East,
    West,
    Sample,
    Check(u8),
}

/// An observation: `None` after every action but a check.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RockObs {
    None,
    Good,
    Bad,
}

/// One particle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RockState {
    /// Column, 0 at the west edge.
    pub x: u8,
    /// Row, growing northwards.
    pub y: u8,
    /// Bit `i`: rock `i` is good.
    pub good: u16,
    /// Bit `i`: rock `i` was sampled.
    pub collected: u16,
    /// Per rock: its check counters (history counters).
    pub counters: [CheckCounter; MAX_ROCKS],
}

impl RockState {
    /// Good minus bad check outcomes of rock `i` so far, saturating at
    /// [`CheckCounter::EVIDENCE_MIN`] and [`CheckCounter::EVIDENCE_MAX`].
    #[inline]
    pub fn evidence(&self, i: usize) -> i8 {
        self.counters[i].evidence()
    }

    /// Checks of rock `i` so far, saturating at [`CheckCounter::CHECKS_MAX`].
    #[inline]
    pub fn checks(&self, i: usize) -> u8 {
        self.counters[i].checks()
    }
}

/// One rock's two history counters in a byte: checks in the low 3 bits
/// (saturating at 7), net evidence in the high 5 (two's complement,
/// saturating at -16 and 15). The preferred policy asks only `checks < 5`
/// and `evidence` against -1, 0, 1 and 2, so it decides as with unbounded
/// counters until a rock's net evidence passes 15 either way (15 more good
/// than bad outcomes of one rock in one history).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct CheckCounter(u8);

impl CheckCounter {
    /// The most checks the counter tells apart.
    pub const CHECKS_MAX: u8 = 7;
    /// The least net evidence the counter holds.
    pub const EVIDENCE_MIN: i8 = -16;
    /// The most net evidence the counter holds.
    pub const EVIDENCE_MAX: i8 = 15;

    /// A counter at `checks` and `evidence`, each clamped to its range.
    pub fn new(checks: u8, evidence: i8) -> Self {
        let c = checks.min(Self::CHECKS_MAX);
        let e = evidence.clamp(Self::EVIDENCE_MIN, Self::EVIDENCE_MAX);
        Self(((e as u8) << 3) | c)
    }

    /// Checks so far.
    #[inline]
    pub fn checks(self) -> u8 {
        self.0 & 0b111
    }

    /// Good minus bad outcomes so far (the arithmetic shift restores the sign).
    #[inline]
    pub fn evidence(self) -> i8 {
        (self.0 as i8) >> 3
    }

    /// One more check, with a good or a bad outcome. On the byte itself
    /// (evidence moves in steps of 8), without branches: every legal
    /// rollout step of RockSample is most likely a check.
    #[inline]
    pub fn record(&mut self, good: bool) {
        let mut b = self.0;
        b += u8::from(self.checks() < Self::CHECKS_MAX);
        let step: i8 = if good { 1 } else { -1 };
        let next = self.evidence() + step;
        if (Self::EVIDENCE_MIN..=Self::EVIDENCE_MAX).contains(&next) {
            b = b.wrapping_add((step as u8).wrapping_mul(8));
        }
        self.0 = b;
    }
}

/// A RockSample instance.
#[derive(Clone, Debug)]
pub struct RockSample {
    n: u8,
    start: (u8, u8),
    rocks: Vec<(u8, u8)>,
    rock_at: Vec<i8>,
    /// `eta[cell * k + i]`: check accuracy of rock `i` from `cell`.
    eta: Vec<f64>,
}

/// The (7, 8) layout of `BENCHMARKS.md`: start and rocks as `(x, y)`.
pub const LAYOUT_7_8: ((u8, u8), [(u8, u8); 8]) = (
    (0, 3),
    [
        (2, 0),
        (0, 1),
        (3, 1),
        (6, 3),
        (2, 4),
        (3, 4),
        (5, 5),
        (1, 6),
    ],
);

/// The (11, 11) layout of `BENCHMARKS.md`.
pub const LAYOUT_11_11: ((u8, u8), [(u8, u8); 11]) = (
    (0, 5),
    [
        (0, 3),
        (0, 7),
        (1, 8),
        (2, 4),
        (3, 3),
        (3, 8),
        (4, 3),
        (5, 8),
        (6, 1),
        (9, 3),
        (9, 9),
    ],
);

/// Our published (15, 15) layout: start (0, 7); rocks drawn by
/// [`layout_15_15_from_seed`] with seed 15, written out literally.
pub const LAYOUT_15_15: ((u8, u8), [(u8, u8); 15]) = (
    (0, 7),
    [
        (11, 5),
        (9, 13),
        (9, 2),
        (0, 9),
        (4, 7),
        (7, 6),
        (3, 14),
        (13, 3),
        (14, 6),
        (10, 2),
        (12, 8),
        (14, 5),
        (7, 12),
        (6, 11),
        (2, 3),
    ],
);

/// How [`LAYOUT_15_15`] was generated: iterate SplitMix64 from `seed`;
/// each value `z` proposes `(z mod 15, (z >> 32) mod 15)`; duplicates and the
/// start cell are skipped until 15 rocks are placed.
pub fn layout_15_15_from_seed(seed: u64) -> Vec<(u8, u8)> {
    let mut z = seed;
    let mut rocks: Vec<(u8, u8)> = Vec::new();
    while rocks.len() < 15 {
        z = pomdp::util::splitmix64(z);
        let cell = ((z % 15) as u8, ((z >> 32) % 15) as u8);
        if cell != (0, 7) && !rocks.contains(&cell) {
            rocks.push(cell);
        }
    }
    rocks
}

/// Why an instance cannot be built.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RockSampleError {
    /// The grid must be 1..=255 cells wide.
    Size(usize),
    /// At most [`MAX_ROCKS`] rocks.
    TooManyRocks(usize),
    /// A rock or the start lies off the grid.
    OffGrid((u8, u8)),
    /// Two rocks share a cell.
    Duplicate((u8, u8)),
}

impl core::fmt::Display for RockSampleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Size(n) => write!(f, "grid size must be 1..=255, got {n}"),
            Self::TooManyRocks(k) => write!(f, "at most {MAX_ROCKS} rocks, got {k}"),
            Self::OffGrid(c) => write!(f, "cell {c:?} lies off the grid"),
            Self::Duplicate(c) => write!(f, "two rocks at {c:?}"),
        }
    }
}

impl std::error::Error for RockSampleError {}

/// The check accuracy `eta = (1 + 2^(-d / 20)) / 2` at Euclidean distance `d`.
pub fn check_accuracy(d: f64) -> f64 {
    0.5 * (1.0 + (-d / 20.0).exp2())
}

impl RockSample {
    /// An instance of size `n` with the given start and rocks.
    pub fn new(n: usize, start: (u8, u8), rocks: &[(u8, u8)]) -> Result<Self, RockSampleError> {
        if n == 0 || n > 255 {
            return Err(RockSampleError::Size(n));
        }
        if rocks.len() > MAX_ROCKS {
            return Err(RockSampleError::TooManyRocks(rocks.len()));
        }
        let on_grid = |c: (u8, u8)| usize::from(c.0) < n && usize::from(c.1) < n;
        if !on_grid(start) {
            return Err(RockSampleError::OffGrid(start));
        }
        let mut rock_at = vec![-1i8; n * n];
        for (i, &c) in rocks.iter().enumerate() {
            if !on_grid(c) {
                return Err(RockSampleError::OffGrid(c));
            }
            let cell = usize::from(c.1) * n + usize::from(c.0);
            if rock_at[cell] >= 0 {
                return Err(RockSampleError::Duplicate(c));
            }
            rock_at[cell] = i as i8;
        }
        let k = rocks.len();
        let mut eta = vec![0.0; n * n * k];
        for y in 0..n {
            for x in 0..n {
                for (i, &(rx, ry)) in rocks.iter().enumerate() {
                    let d = ((x as f64 - f64::from(rx)).powi(2)
                        + (y as f64 - f64::from(ry)).powi(2))
                    .sqrt();
                    eta[(y * n + x) * k + i] = check_accuracy(d);
                }
            }
        }
        Ok(Self {
            n: n as u8,
            start,
            rocks: rocks.to_vec(),
            rock_at,
            eta,
        })
    }

    /// RockSample(7, 8).
    pub fn new_7_8() -> Self {
        Self::new(7, LAYOUT_7_8.0, &LAYOUT_7_8.1).expect("published layout is valid")
    }

    /// RockSample(11, 11).
    pub fn new_11_11() -> Self {
        Self::new(11, LAYOUT_11_11.0, &LAYOUT_11_11.1).expect("published layout is valid")
    }

    /// RockSample(15, 15) with our published layout.
    pub fn new_15_15() -> Self {
        Self::new(15, LAYOUT_15_15.0, &LAYOUT_15_15.1).expect("published layout is valid")
    }

    /// Grid size n.
    pub fn size(&self) -> usize {
        usize::from(self.n)
    }

    /// Rock cells.
    pub fn rocks(&self) -> &[(u8, u8)] {
        &self.rocks
    }

    /// The rock on `(x, y)`, if any.
    pub fn rock_at(&self, x: u8, y: u8) -> Option<usize> {
        let r = self.rock_at[usize::from(y) * self.size() + usize::from(x)];
        (r >= 0).then_some(r as usize)
    }

    /// Check accuracy of rock `i` from `(x, y)`.
    pub fn eta(&self, x: u8, y: u8, i: usize) -> f64 {
        self.eta[(usize::from(y) * self.size() + usize::from(x)) * self.rocks.len() + i]
    }

    fn all_rocks(&self) -> u16 {
        ((1u32 << self.rocks.len()) - 1) as u16
    }

    /// POMCP's `GeneratePreferred` for RockSample, calling `f` per action:
    /// sample when on an uncollected rock whose checks were net good;
    /// head east when every remaining rock looks bad (net evidence < 0);
    /// otherwise move towards rocks that do not look bad (N, E, S, W only
    /// where such a rock lies that way) and check uncollected rocks checked
    /// fewer than 5 times whose net evidence is within (-2, 2).
    fn for_each_preferred(&self, s: &RockState, mut f: impl FnMut(RockAction)) {
        if let Some(r) = self.rock_at(s.x, s.y)
            && s.collected & (1 << r) == 0
            && s.evidence(r) > 0
        {
            f(RockAction::Sample);
            return;
        }
        let (mut all_bad, mut north, mut south, mut east, mut west) =
            (true, false, false, false, false);
        for (i, &(rx, ry)) in self.rocks.iter().enumerate() {
            if s.collected & (1 << i) == 0 && s.evidence(i) >= 0 {
                all_bad = false;
                north |= ry > s.y;
                south |= ry < s.y;
                east |= rx > s.x;
                west |= rx < s.x;
            }
        }
        if all_bad {
            f(RockAction::East);
            return;
        }
        if s.y + 1 < self.n && north {
            f(RockAction::North);
        }
        if east {
            f(RockAction::East);
        }
        if s.y > 0 && south {
            f(RockAction::South);
        }
        if s.x > 0 && west {
            f(RockAction::West);
        }
        for i in 0..self.rocks.len() {
            if s.collected & (1 << i) == 0 && s.checks(i) < 5 && s.evidence(i).abs() < 2 {
                f(RockAction::Check(i as u8));
            }
        }
    }

    /// The observation of checking rock `i` from `s`, drawn with `eta`.
    fn check<R: Rng + ?Sized>(&self, s: &RockState, i: usize, rng: &mut R) -> RockObs {
        let correct = rng.random::<f64>() < self.eta(s.x, s.y, i);
        let good = s.good & (1 << i) != 0;
        if good == correct {
            RockObs::Good
        } else {
            RockObs::Bad
        }
    }
}

impl Pomdp for RockSample {
    type State = RockState;
    type Action = RockAction;
    type Obs = RockObs;

    fn discount(&self) -> f64 {
        0.95
    }

    /// POMCP's `GenerateLegal`: no move into the border, east always (it
    /// exits), sample only on an uncollected rock, check uncollected rocks.
    fn actions(&self, s: &RockState, _depth: u32, out: &mut Vec<RockAction>) {
        if s.y + 1 < self.n {
            out.push(RockAction::North);
        }
        out.push(RockAction::East);
        if s.y > 0 {
            out.push(RockAction::South);
        }
        if s.x > 0 {
            out.push(RockAction::West);
        }
        if let Some(r) = self.rock_at(s.x, s.y)
            && s.collected & (1 << r) == 0
        {
            out.push(RockAction::Sample);
        }
        for i in 0..self.rocks.len() {
            if s.collected & (1 << i) == 0 {
                out.push(RockAction::Check(i as u8));
            }
        }
    }

    fn step<R: Rng + ?Sized>(
        &self,
        s: &mut RockState,
        a: RockAction,
        rng: &mut R,
    ) -> Step<RockObs> {
        let none = |reward, terminal| Step {
            obs: RockObs::None,
            reward,
            terminal,
        };
        match a {
            RockAction::North if s.y + 1 < self.n => {
                s.y += 1;
                none(0.0, false)
            }
            RockAction::South if s.y > 0 => {
                s.y -= 1;
                none(0.0, false)
            }
            RockAction::West if s.x > 0 => {
                s.x -= 1;
                none(0.0, false)
            }
            RockAction::East if s.x + 1 < self.n => {
                s.x += 1;
                none(0.0, false)
            }
            RockAction::East => none(GOOD, true),
            RockAction::North | RockAction::South | RockAction::West => none(PENALTY, false),
            RockAction::Sample => match self.rock_at(s.x, s.y) {
                Some(r) if s.collected & (1 << r) == 0 => {
                    let bit = 1u16 << r;
                    let reward = if s.good & bit != 0 { GOOD } else { BAD };
                    s.collected |= bit;
                    s.good &= !bit;
                    none(reward, false)
                }
                _ => none(PENALTY, false),
            },
            RockAction::Check(i) => {
                let i = usize::from(i);
                if i >= self.rocks.len() {
                    return none(PENALTY, false);
                }
                let obs = self.check(s, i, rng);
                s.counters[i].record(obs == RockObs::Good);
                Step {
                    obs,
                    reward: 0.0,
                    terminal: false,
                }
            }
        }
    }

    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> RockState {
        let good = (rng.random::<u32>() as u16) & self.all_rocks();
        RockState {
            x: self.start.0,
            y: self.start.1,
            good,
            collected: 0,
            counters: [CheckCounter::default(); MAX_ROCKS],
        }
    }

    fn preferred_actions(&self, s: &RockState, _depth: u32, out: &mut Vec<RockAction>) {
        self.for_each_preferred(s, |a| out.push(a));
    }

    /// Uniform among the preferred actions (POMCP's smart rollouts), or
    /// among the legal ones when none is preferred. No allocation: the
    /// preferred set fits a fixed array.
    fn rollout_action<R: Rng + ?Sized>(
        &self,
        s: &RockState,
        _depth: u32,
        legal: &[RockAction],
        rng: &mut R,
    ) -> RockAction {
        let mut p = Preferred::<_, { MAX_ROCKS + 5 }>::new(RockAction::East);
        self.for_each_preferred(s, |a| p.push(a));
        p.draw_or(legal, rng)
    }

    /// POMCP's local transformation: a random survivor with one random
    /// uncollected rock flipped; if the real action checked that rock, the
    /// flip is kept only when a fresh check of it agrees with the real
    /// observation (otherwise the survivor is returned unchanged).
    fn reinvigorate<R: Rng + ?Sized>(
        &self,
        survivors: &[RockState],
        a: RockAction,
        o: &RockObs,
        rng: &mut R,
    ) -> Option<RockState> {
        if survivors.is_empty() {
            return None;
        }
        let s = survivors[uniform_index(rng, survivors.len())];
        let open = self.all_rocks() & !s.collected;
        if open == 0 {
            return Some(s);
        }
        let pick = uniform_index(rng, open.count_ones() as usize);
        let rock = (0..self.rocks.len())
            .filter(|&i| open & (1 << i) != 0)
            .nth(pick)
            .unwrap_or(0);
        let mut t = s;
        t.good ^= 1 << rock;
        if a == RockAction::Check(rock as u8) && self.check(&t, rock, rng) != *o {
            return Some(s);
        }
        Some(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(rs: &RockSample, x: u8, y: u8, good: u16) -> RockState {
        let _ = rs;
        RockState {
            x,
            y,
            good,
            collected: 0,
            counters: [CheckCounter::default(); MAX_ROCKS],
        }
    }

    use crate::Fixed;

    #[test]
    fn check_counters_follow_unbounded_counters_within_their_range() {
        let mut rng = rand_pcg::Pcg64Mcg::new(9);
        for _ in 0..2_000 {
            let (mut c, mut checks, mut evidence) = (CheckCounter::default(), 0u32, 0i32);
            for _ in 0..40 {
                let good = rng.random::<bool>();
                c.record(good);
                checks += 1;
                evidence += if good { 1 } else { -1 };
                assert_eq!(u32::from(c.checks()), checks.min(7));
                let clamped = evidence.clamp(-16, 15);
                if clamped != evidence {
                    // Saturated: the counter holds the bound until outcomes
                    // bring it back, so only the bound itself is asserted.
                    assert!(c.evidence() == -16 || c.evidence() == 15);
                    break;
                }
                assert_eq!(i32::from(c.evidence()), evidence);
            }
        }
        assert_eq!(CheckCounter::new(200, -100).evidence(), -16);
        assert_eq!(CheckCounter::new(200, 100).checks(), 7);
        // The counters are what made the state small enough to matter.
        assert_eq!(std::mem::size_of::<RockState>(), 22);
    }

    #[test]
    fn check_accuracy_formula() {
        assert_eq!(check_accuracy(0.0), 1.0);
        assert!((check_accuracy(20.0) - 0.75).abs() < 1e-15);
        assert!((check_accuracy(40.0) - 0.625).abs() < 1e-15);
        let rs = RockSample::new_7_8();
        // From the start (0, 3) to rock 3 at (6, 3): d = 6.
        assert!((rs.eta(0, 3, 3) - 0.5 * (1.0 + 2f64.powf(-6.0 / 20.0))).abs() < 1e-15);
        // Rock 0 at (2, 0) from (0, 3): d = sqrt(13).
        assert!((rs.eta(0, 3, 0) - 0.5 * (1.0 + 2f64.powf(-(13f64).sqrt() / 20.0))).abs() < 1e-15);
    }

    #[test]
    fn moves_border_and_exit() {
        let rs = RockSample::new_7_8();
        let mut rng = Fixed(0);
        let mut s = state(&rs, 0, 3, 0);
        let st = rs.step(&mut s, RockAction::West, &mut rng);
        assert_eq!((st.reward, st.terminal, s.x, s.y), (PENALTY, false, 0, 3));
        let mut s = state(&rs, 3, 6, 0);
        let st = rs.step(&mut s, RockAction::North, &mut rng);
        assert_eq!((st.reward, s.y), (PENALTY, 6));
        let mut s = state(&rs, 3, 0, 0);
        assert_eq!(rs.step(&mut s, RockAction::South, &mut rng).reward, PENALTY);
        let st = rs.step(&mut s, RockAction::North, &mut rng);
        assert_eq!(
            (st.reward, st.terminal, st.obs, s.y),
            (0.0, false, RockObs::None, 1)
        );
        let mut s = state(&rs, 5, 2, 0);
        let st = rs.step(&mut s, RockAction::East, &mut rng);
        assert_eq!((st.reward, st.terminal, s.x), (0.0, false, 6));
        let st = rs.step(&mut s, RockAction::East, &mut rng);
        assert_eq!((st.reward, st.terminal), (GOOD, true));
    }

    #[test]
    fn sample_good_bad_and_off_rock() {
        let rs = RockSample::new_7_8();
        let mut rng = Fixed(0);
        // Rock 3 at (6, 3), good.
        let mut s = state(&rs, 6, 3, 1 << 3);
        let st = rs.step(&mut s, RockAction::Sample, &mut rng);
        assert_eq!(st.reward, GOOD);
        assert_eq!((s.collected, s.good), (1 << 3, 0));
        // Collected: sampling again is sampling off an uncollected rock.
        assert_eq!(
            rs.step(&mut s, RockAction::Sample, &mut rng).reward,
            PENALTY
        );
        // Rock 1 at (0, 1), bad.
        let mut s = state(&rs, 0, 1, 0);
        assert_eq!(rs.step(&mut s, RockAction::Sample, &mut rng).reward, BAD);
        let mut s = state(&rs, 1, 1, 0xFF);
        assert_eq!(
            rs.step(&mut s, RockAction::Sample, &mut rng).reward,
            PENALTY
        );
    }

    #[test]
    fn check_observes_with_eta() {
        let rs = RockSample::new_11_11();
        let mut rng = rand_pcg::Pcg64Mcg::new(42);
        // Rock 10 at (9, 9) from (0, 5): d = sqrt(97).
        let eta = rs.eta(0, 5, 10);
        let n = 40_000;
        let mut correct = 0;
        for _ in 0..n {
            let mut s = state(&rs, 0, 5, 1 << 10);
            let st = rs.step(&mut s, RockAction::Check(10), &mut rng);
            assert_eq!(st.reward, 0.0);
            assert_eq!((s.checks(10), s.evidence(10).abs()), (1, 1));
            correct += usize::from(st.obs == RockObs::Good);
        }
        let rate = correct as f64 / n as f64;
        assert!((rate - eta).abs() < 0.01, "rate {rate} eta {eta}");
        // On the rock, a check is always right.
        let mut s = state(&rs, 9, 9, 0);
        assert_eq!(
            rs.step(&mut s, RockAction::Check(10), &mut rng).obs,
            RockObs::Bad
        );
    }

    #[test]
    fn layouts_are_as_published() {
        let rs = RockSample::new_7_8();
        assert_eq!((rs.size(), rs.rocks().len(), rs.start), (7, 8, (0, 3)));
        assert_eq!(rs.rock_at(5, 5), Some(6));
        let rs = RockSample::new_11_11();
        assert_eq!((rs.size(), rs.rocks().len(), rs.start), (11, 11, (0, 5)));
        assert_eq!(rs.rock_at(9, 9), Some(10));
        assert_eq!(layout_15_15_from_seed(15), LAYOUT_15_15.1.to_vec());
        let rs = RockSample::new_15_15();
        assert_eq!((rs.size(), rs.rocks().len(), rs.start), (15, 15, (0, 7)));
        assert_eq!(
            RockSample::new(3, (0, 0), &[(1, 1), (1, 1)]).unwrap_err(),
            RockSampleError::Duplicate((1, 1))
        );
        assert_eq!(
            RockSample::new(3, (0, 0), &[(3, 1)]).unwrap_err(),
            RockSampleError::OffGrid((3, 1))
        );
    }

    #[test]
    fn legal_and_preferred_actions() {
        let rs = RockSample::new_7_8();
        let s = state(&rs, 0, 1, 0);
        let mut out = Vec::new();
        rs.actions(&s, 0, &mut out);
        use RockAction::*;
        assert_eq!(&out[..4], &[North, East, South, Sample]);
        assert_eq!(out.len(), 4 + 8);
        // On rock 1 with net good evidence: sample.
        let mut s2 = s;
        s2.counters[1] = CheckCounter::new(1, 1);
        out.clear();
        rs.preferred_actions(&s2, 0, &mut out);
        assert_eq!(out, vec![Sample]);
        // Every rock looks bad: go east.
        let mut s3 = s;
        s3.counters = [CheckCounter::new(1, -1); MAX_ROCKS];
        out.clear();
        rs.preferred_actions(&s3, 0, &mut out);
        assert_eq!(out, vec![East]);
        // Fresh start: moves towards rocks, checks of all rocks.
        out.clear();
        rs.preferred_actions(&state(&rs, 0, 3, 0), 0, &mut out);
        assert_eq!(&out[..3], &[North, East, South]);
        assert_eq!(out.len(), 3 + 8);
    }

    #[test]
    fn reinvigoration_flips_one_rock() {
        let rs = RockSample::new_7_8();
        let mut rng = rand_pcg::Pcg64Mcg::new(3);
        let s = state(&rs, 2, 2, 0b1010_1010);
        assert_eq!(
            rs.reinvigorate(&[], RockAction::North, &RockObs::None, &mut rng),
            None
        );
        for _ in 0..100 {
            let t = rs
                .reinvigorate(&[s], RockAction::North, &RockObs::None, &mut rng)
                .unwrap();
            assert_eq!((t.good ^ s.good).count_ones(), 1);
            assert_eq!((t.x, t.y), (2, 2));
        }
    }
}
