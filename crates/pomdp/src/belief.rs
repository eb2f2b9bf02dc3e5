//! The unweighted particle belief and its update after a real step.
//!
//! The update sits behind [`BeliefUpdater`] (POMDPs.jl's `Updater`), so a
//! problem with a better filter (an exact Bayes update, a weighted filter)
//! plugs it into [`crate::run_episode_with`]; [`ParticleFilter`], the
//! default, is POMCP's.
//!
//! POMCP's belief at the new root is the particle set `B(hao)` that the
//! search stored in the child node. When that set is short (or empty: a rare
//! branch), [`ParticleFilter`] fills it, in this order, never panicking:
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

/// An unweighted particle belief: the planner searches from its particles,
/// so any updater must end in this form.
#[derive(Clone, Debug, PartialEq)]
pub struct Belief<S> {
    /// The particles; every one is equally likely.
    pub particles: Vec<S>,
}

/// Where the particles of an updated belief came from, so that a run can
/// tell a healthy filter from one that keeps falling back to the prior.
/// An updater other than [`ParticleFilter`] fills the counts that apply to
/// it and leaves the others 0.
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
    /// `n` particles (at least one) from the initial belief `b0`.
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

    /// Whether there are no particles (the planner refuses such a belief).
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }
}

/// A belief filter: how a run turns its belief and the real step `(a, o)`
/// into the next belief (POMDPs.jl's `Updater`). The episode runner goes
/// through this trait, so a user can replace the particle filter without
/// touching the loop. Every random draw must come from `rng`.
pub trait BeliefUpdater<P: Pomdp> {
    /// The belief before the first real step.
    fn initial<R: Rng + ?Sized>(&mut self, problem: &P, rng: &mut R) -> Belief<P::State>;

    /// The belief after the real action `a` and observation `o`, from
    /// `belief`. `survivors` are the particles `B(hao)` the planner's tree
    /// holds for that branch (empty when it has none): samples of the
    /// posterior the search got for free, which an updater may use or
    /// ignore. The result must not be empty.
    fn update<R: Rng + ?Sized>(
        &mut self,
        problem: &P,
        belief: &Belief<P::State>,
        survivors: &[P::State],
        a: P::Action,
        o: &P::Obs,
        rng: &mut R,
    ) -> (Belief<P::State>, BeliefUpdate);
}

/// POMCP's particle filter, the default updater: the tree's `B(hao)`, filled
/// up by rejection, reinvigoration, duplication and prediction as the
/// module documentation says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParticleFilter {
    /// Particles of every belief it makes (at least one is always made).
    pub particles: usize,
    /// Bound on rejection-sampling tries per update (0 skips rejection):
    /// rejection is exact but may need many tries for an unlikely
    /// observation, so it is capped.
    pub rejection_tries: usize,
}

impl<P: Pomdp> BeliefUpdater<P> for ParticleFilter {
    fn initial<R: Rng + ?Sized>(&mut self, problem: &P, rng: &mut R) -> Belief<P::State> {
        Belief::from_prior(problem, self.particles, rng)
    }

    fn update<R: Rng + ?Sized>(
        &mut self,
        problem: &P,
        belief: &Belief<P::State>,
        survivors: &[P::State],
        a: P::Action,
        o: &P::Obs,
        rng: &mut R,
    ) -> (Belief<P::State>, BeliefUpdate) {
        let prev = &belief.particles;
        let n = self.particles.max(1);
        let mut stats = BeliefUpdate::default();
        let mut next: Vec<P::State> = take_spread(survivors, n);
        stats.kept = next.len();
        if next.len() < n && !prev.is_empty() {
            let tries = (n, self.rejection_tries);
            stats.rejection = fill_by_rejection(problem, prev, (a, o), tries, &mut next, rng);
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
        if next.is_empty() && !prev.is_empty() {
            fill_from_prediction(problem, prev, (a, o), n, &mut next, &mut stats, rng);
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
        (Belief { particles: next }, stats)
    }
}

/// Stage 4: the prediction of the previous belief `prev`, reinvigorated
/// towards the observation where the problem can.
fn fill_from_prediction<P, R>(
    problem: &P,
    prev: &[P::State],
    (a, o): (P::Action, &P::Obs),
    n: usize,
    next: &mut Vec<P::State>,
    stats: &mut BeliefUpdate,
    rng: &mut R,
) where
    P: Pomdp,
    R: Rng + ?Sized,
{
    let predicted: Vec<P::State> = (0..n)
        .map(|_| {
            let mut s = prev[uniform_index(rng, prev.len())].clone();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lamps::{LampAction, LampsProblem};
    use crate::util::rng_from_seed;

    fn prior(n: usize, seed: u64) -> Belief<crate::lamps::Lamps> {
        Belief::from_prior(&LampsProblem, n, &mut rng_from_seed(seed))
    }

    /// One update of `filter` after `Look(0)` observing `o`.
    fn look(
        filter: (usize, usize),
        prev: &Belief<crate::lamps::Lamps>,
        survivors: &[crate::lamps::Lamps],
        o: u8,
        rng: &mut rand_pcg::Pcg64Mcg,
    ) -> (Belief<crate::lamps::Lamps>, BeliefUpdate) {
        let mut f = ParticleFilter {
            particles: filter.0,
            rejection_tries: filter.1,
        };
        f.update(&LampsProblem, prev, survivors, LampAction::Look(0), &o, rng)
    }

    #[test]
    fn the_filter_falls_back_to_duplicates_then_prior() {
        let mut rng = rng_from_seed(3);
        let empty = Belief {
            particles: Vec::new(),
        };
        let (b, st) = look((10, 100), &empty, &[], 0, &mut rng);
        assert_eq!((b.len(), st.prior, st.kept), (10, 10, 0));
        let few = prior(3, 4).particles;
        let (b, st) = look((10, 0), &empty, &few, 0, &mut rng);
        assert_eq!((b.len(), st.kept, st.duplicated, st.prior), (10, 3, 7, 0));
        // Rejection impossible (0 tries) and no hook: the prediction.
        let (b, st) = look((10, 0), &prior(50, 6), &[], 0, &mut rng);
        assert_eq!((b.len(), st.predicted, st.prior), (10, 10, 0));
        assert!(b.particles.iter().all(|s| s.n == 2));
        // Rejection from a previous belief fills with consistent particles.
        let (b, st) = look((20, 5000), &prior(200, 5), &[], 0b01, &mut rng);
        assert_eq!((b.len(), st.rejection), (20, 20));
    }

    #[test]
    fn the_filter_keeps_an_even_spread_of_the_survivors() {
        let survivors: Vec<_> = (0..8u8)
            .map(|on| crate::lamps::Lamps {
                n: 3,
                on,
                blocker: 0,
                added: 0,
            })
            .collect();
        let (b, st) = look((4, 0), &prior(5, 1), &survivors, 0, &mut rng_from_seed(2));
        assert_eq!(st.kept, 4);
        let kept: Vec<u8> = b.particles.iter().map(|s| s.on).collect();
        assert_eq!(kept, [0, 2, 4, 6]);
    }

    #[test]
    fn the_initial_belief_has_the_filters_size_and_never_none() {
        let mut rng = rng_from_seed(1);
        for (n, expected) in [(7, 7), (0, 1)] {
            let mut f = ParticleFilter {
                particles: n,
                rejection_tries: 0,
            };
            assert_eq!(f.initial(&LampsProblem, &mut rng).len(), expected);
        }
    }
}
