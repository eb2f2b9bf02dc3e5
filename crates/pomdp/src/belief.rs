//! The unweighted particle belief and its update after a real step.
//!
//! POMCP's belief at the new root is the particle set `B(hao)` that the
//! search stored in the child node. When that set is short (or empty: a rare
//! branch), the update fills it, in this order, never panicking:
//!
//! 1. rejection: propagate particles of the previous belief through `step`
//!    with the real action and keep those that observe the real observation
//!    (a bounded number of tries, the exact particle filter);
//! 2. the problem's `reinvigorate` hook (POMCP's local transformations);
//! 3. resampling (duplicating) the particles gathered so far;
//! 4. when nothing was gathered: the previous particles propagated through
//!    `step` ignoring the observation (the prediction), each replaced by a
//!    `reinvigorate` proposal made from that prediction where the problem
//!    offers one (so the known parts, e.g. the robot's cell, stay right);
//! 5. the prior `sample_initial`, only when there was no previous belief.
//!
//! [`BeliefUpdate`] reports how many particles each stage supplied.

use crate::model::Pomdp;
use crate::util::uniform_index;
use rand::Rng;

/// An unweighted particle belief.
#[derive(Clone, Debug, PartialEq)]
pub struct Belief<S> {
    /// The particles; every one is equally likely.
    pub particles: Vec<S>,
}

/// How many particles an update aims for, and how hard it tries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BeliefTarget {
    /// Particles of the updated belief.
    pub particles: usize,
    /// Bound on rejection-sampling tries (0 skips rejection).
    pub rejection_tries: usize,
}

/// Where the particles of an updated belief came from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BeliefUpdate {
    /// Taken from the tree node's `B(hao)`.
    pub kept: usize,
    /// Accepted by rejection from the previous belief.
    pub rejection: usize,
    /// Proposed by the problem's `reinvigorate` hook.
    pub reinvigorated: usize,
    /// Copies of particles already gathered.
    pub duplicated: usize,
    /// Predicted (propagated ignoring the observation), not reinvigorated.
    pub predicted: usize,
    /// Drawn from the prior because nothing else was left.
    pub prior: usize,
}

impl BeliefUpdate {
    /// Adds the counts of `other` (for episode totals).
    pub fn accumulate(&mut self, other: &BeliefUpdate) {
        self.kept += other.kept;
        self.rejection += other.rejection;
        self.reinvigorated += other.reinvigorated;
        self.duplicated += other.duplicated;
        self.predicted += other.predicted;
        self.prior += other.prior;
    }
}

impl<S: Clone> Belief<S> {
    /// `n` particles from the initial belief `b0`.
    pub fn from_prior<P, R>(problem: &P, n: usize, rng: &mut R) -> Self
    where
        P: Pomdp<State = S>,
        R: Rng + ?Sized,
    {
        let particles = (0..n.max(1)).map(|_| problem.sample_initial(rng)).collect();
        Self { particles }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// The belief after the real step `(a, o)`: the node's particles
    /// `survivors`, filled up to `target.particles` as the module
    /// documentation says.
    pub fn updated<P, R>(
        &self,
        problem: &P,
        survivors: &[S],
        a: P::Action,
        o: &P::Obs,
        target: BeliefTarget,
        rng: &mut R,
    ) -> (Self, BeliefUpdate)
    where
        P: Pomdp<State = S>,
        R: Rng + ?Sized,
    {
        let n = target.particles.max(1);
        let mut stats = BeliefUpdate::default();
        let mut next: Vec<S> = take_spread(survivors, n);
        stats.kept = next.len();
        if next.len() < n && !self.particles.is_empty() {
            let tries = (n, target.rejection_tries);
            stats.rejection =
                fill_by_rejection(problem, &self.particles, (a, o), tries, &mut next, rng);
        }
        while next.len() < n {
            match problem.reinvigorate(&next, a, o, rng) {
                Some(s) => {
                    next.push(s);
                    stats.reinvigorated += 1;
                }
                None => break,
            }
        }
        if next.is_empty() && !self.particles.is_empty() {
            self.fill_from_prediction(problem, a, o, n, &mut next, &mut stats, rng);
        }
        if next.is_empty() {
            next.extend((0..n).map(|_| problem.sample_initial(rng)));
            stats.prior = n;
        }
        while next.len() < n {
            let i = uniform_index(rng, next.len());
            next.push(next[i].clone());
            stats.duplicated += 1;
        }
        (Self { particles: next }, stats)
    }
}

impl<S: Clone> Belief<S> {
    /// Stage 4: the prediction of the previous belief, reinvigorated
    /// towards the observation where the problem can.
    #[allow(clippy::too_many_arguments)]
    fn fill_from_prediction<P, R>(
        &self,
        problem: &P,
        a: P::Action,
        o: &P::Obs,
        n: usize,
        next: &mut Vec<S>,
        stats: &mut BeliefUpdate,
        rng: &mut R,
    ) where
        P: Pomdp<State = S>,
        R: Rng + ?Sized,
    {
        let predicted: Vec<S> = (0..n)
            .map(|_| {
                let mut s = self.particles[uniform_index(rng, self.particles.len())].clone();
                let _ = problem.step(&mut s, a, rng);
                s
            })
            .collect();
        for p in &predicted {
            match problem.reinvigorate(&predicted, a, o, rng) {
                Some(s) => {
                    next.push(s);
                    stats.reinvigorated += 1;
                }
                None => {
                    next.push(p.clone());
                    stats.predicted += 1;
                }
            }
        }
    }
}

/// At most `n` of `xs`, evenly spread (the node's particles are in visit
/// order; a stride keeps early and late ones alike).
fn take_spread<S: Clone>(xs: &[S], n: usize) -> Vec<S> {
    if xs.len() <= n {
        return xs.to_vec();
    }
    (0..n).map(|i| xs[i * xs.len() / n].clone()).collect()
}

/// Stage 1: the exact particle filter by rejection, bounded by `tries`.
fn fill_by_rejection<P, R>(
    problem: &P,
    prev: &[P::State],
    (a, o): (P::Action, &P::Obs),
    (n, tries): (usize, usize),
    next: &mut Vec<P::State>,
    rng: &mut R,
) -> usize
where
    P: Pomdp,
    R: Rng + ?Sized,
{
    let mut accepted = 0;
    for _ in 0..tries {
        if next.len() >= n {
            break;
        }
        let mut s = prev[uniform_index(rng, prev.len())].clone();
        let step = problem.step(&mut s, a, rng);
        if step.obs == *o {
            next.push(s);
            accepted += 1;
        }
    }
    accepted
}
