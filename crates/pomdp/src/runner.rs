//! A generic episode runner for classic POMDPs: plan, step a "true" state
//! with the problem, re-root, and update the belief through a
//! [`BeliefUpdater`] (by default [`ParticleFilter`]: the child node's
//! particles plus reinvigoration).
//!
//! One `seed` fixes an episode: the true state and its transitions use one
//! generator, the planner another, both derived from the seed.

use crate::belief::{BeliefUpdate, BeliefUpdater, ParticleFilter};
use crate::config::{Budget, ConfigError, PlannerConfig};
use crate::model::Pomdp;
use crate::planner::{PlanError, Planner};
use crate::util::{mix_seed, rng_from_seed, uniform_index};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Episode settings: what one real run may spend, and the default belief
/// filter's size.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeConfig {
    /// Planning budget per real step.
    pub budget: Budget,
    /// The episode stops after this many real steps if not terminal.
    pub max_steps: usize,
    /// Particles of the root belief ([`run_episode`]'s [`ParticleFilter`];
    /// [`run_episode_with`] takes its updater as given).
    pub belief_particles: usize,
    /// Bound on rejection-sampling tries when the node's particles are
    /// short (of the same default filter).
    pub rejection_tries: usize,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            budget: Budget::Sims(1000),
            max_steps: 90,
            belief_particles: 1000,
            rejection_tries: 4000,
        }
    }
}

/// What one episode earned and cost, for comparing against published
/// returns and for throughput.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeResult {
    /// `sum_t gamma^t r_t`.
    pub discounted_return: f64,
    /// `sum_t r_t`.
    pub undiscounted_return: f64,
    /// Real steps taken.
    pub steps: usize,
    /// Whether a terminal state was reached.
    pub terminal: bool,
    /// Fresh simulations over all steps.
    pub sims: u64,
    /// Time spent in `plan`.
    pub plan_time: Duration,
    /// Wall time of the whole episode.
    pub elapsed: Duration,
    /// Where the belief particles came from, summed over steps.
    pub belief: BeliefUpdate,
    /// The most bytes the planner's trees took after a plan
    /// ([`Planner::memory_bytes`], what `PlannerConfig::memory_bytes` bounds).
    pub peak_tree_bytes: usize,
}

impl EpisodeResult {
    /// Accounts one real step's reward at the running `discount` (then
    /// multiplied by `gamma`); returns whether the step ended the episode.
    fn record(&mut self, reward: f64, terminal: bool, discount: &mut f64, gamma: f64) -> bool {
        self.discounted_return += *discount * reward;
        self.undiscounted_return += reward;
        *discount *= gamma;
        self.steps += 1;
        self.terminal |= terminal;
        terminal
    }
}

/// Why an episode could not run; the planner's own error is kept as the
/// source.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EpisodeError {
    /// The planner refused the configuration.
    #[error("invalid planner config")]
    Config(#[from] ConfigError),
    /// Planning failed.
    #[error("planning failed")]
    Plan(#[from] PlanError),
}

/// Runs one POMCP episode on `problem` with `cfg` and the default
/// [`ParticleFilter`] of `ep.belief_particles` particles; `seed` fixes it.
pub fn run_episode<P: Pomdp>(
    problem: Arc<P>,
    cfg: &PlannerConfig,
    ep: &EpisodeConfig,
    seed: u64,
) -> Result<EpisodeResult, EpisodeError> {
    let mut filter = ParticleFilter {
        particles: ep.belief_particles,
        rejection_tries: ep.rejection_tries,
    };
    run_episode_with(problem, cfg, ep, &mut filter, seed)
}

/// Runs one POMCP episode whose belief `updater` keeps; `seed` fixes it
/// (the true state and its transitions, the planner and the updater each
/// draw from their own generator derived from it).
pub fn run_episode_with<P: Pomdp, U: BeliefUpdater<P>>(
    problem: Arc<P>,
    cfg: &PlannerConfig,
    ep: &EpisodeConfig,
    updater: &mut U,
    seed: u64,
) -> Result<EpisodeResult, EpisodeError> {
    let started = Instant::now();
    let mut world_rng = rng_from_seed(mix_seed(seed, 1));
    let mut plan_rng = rng_from_seed(mix_seed(seed, 2));
    let mut belief_rng = rng_from_seed(mix_seed(seed, 3));
    let mut planner = Planner::new(problem.clone(), cfg.clone())?;
    let mut state = problem.sample_initial(&mut world_rng);
    let mut belief = updater.initial(&*problem, &mut belief_rng);
    let gamma = problem.discount();
    let mut out = EpisodeResult::default();
    let mut discount = 1.0;
    while out.steps < ep.max_steps {
        let plan = planner.plan(&belief.particles, ep.budget, &mut plan_rng)?;
        out.sims += plan.sims;
        out.plan_time += plan.elapsed;
        out.peak_tree_bytes = out.peak_tree_bytes.max(plan.tree_bytes);
        let step = problem.step(&mut state, plan.action, &mut world_rng);
        if out.record(step.reward, step.terminal, &mut discount, gamma) {
            break;
        }
        let survivors = planner.advance(plan.action, &step.obs).unwrap_or(&[]);
        let (next, stats) = updater.update(
            &*problem,
            &belief,
            survivors,
            plan.action,
            &step.obs,
            &mut belief_rng,
        );
        out.belief.accumulate(&stats);
        belief = next;
    }
    out.elapsed = started.elapsed();
    Ok(out)
}

/// The uniform random policy over legal actions, as a baseline; `seed`
/// fixes it.
pub fn run_random_episode<P: Pomdp>(problem: &P, max_steps: usize, seed: u64) -> EpisodeResult {
    let started = Instant::now();
    let mut rng = rng_from_seed(mix_seed(seed, 1));
    let mut state = problem.sample_initial(&mut rng);
    let gamma = problem.discount();
    let mut out = EpisodeResult::default();
    let mut discount = 1.0;
    let mut legal = Vec::new();
    while out.steps < max_steps {
        legal.clear();
        problem.actions(&state, 0, &mut legal);
        if legal.is_empty() {
            break;
        }
        let a = legal[uniform_index(&mut rng, legal.len())];
        let step = problem.step(&mut state, a, &mut rng);
        if out.record(step.reward, step.terminal, &mut discount, gamma) {
            break;
        }
    }
    out.elapsed = started.elapsed();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::Belief;
    use crate::lamps::LampsProblem;
    use rand::Rng;

    /// The particle filter, counting how often the runner calls it.
    struct Counting {
        inner: ParticleFilter,
        initial: usize,
        updates: usize,
    }

    impl<P: Pomdp> BeliefUpdater<P> for Counting {
        fn initial<R: Rng + ?Sized>(&mut self, problem: &P, rng: &mut R) -> Belief<P::State> {
            self.initial += 1;
            BeliefUpdater::<P>::initial(&mut self.inner, problem, rng)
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
            self.updates += 1;
            self.inner.update(problem, belief, survivors, a, o, rng)
        }
    }

    fn lamps_episode() -> (PlannerConfig, EpisodeConfig) {
        let cfg = PlannerConfig {
            exploration: 20.0,
            max_depth: 20,
            ..Default::default()
        };
        let ep = EpisodeConfig {
            budget: Budget::Sims(200),
            max_steps: 12,
            belief_particles: 100,
            rejection_tries: 500,
        };
        (cfg, ep)
    }

    #[test]
    fn the_runner_keeps_its_belief_through_the_updater() {
        let (cfg, ep) = lamps_episode();
        let mut updates = 0;
        for seed in 0..4 {
            let plain = run_episode(Arc::new(LampsProblem), &cfg, &ep, seed).unwrap();
            let mut counting = Counting {
                inner: ParticleFilter {
                    particles: ep.belief_particles,
                    rejection_tries: ep.rejection_tries,
                },
                initial: 0,
                updates: 0,
            };
            let with =
                run_episode_with(Arc::new(LampsProblem), &cfg, &ep, &mut counting, seed).unwrap();
            let summary = |r: &EpisodeResult| (r.discounted_return, r.steps, r.sims, r.belief);
            assert_eq!(summary(&with), summary(&plain), "seed {seed}");
            assert_eq!(counting.initial, 1);
            // One update after every real step but a terminal one.
            assert_eq!(counting.updates, with.steps - usize::from(with.terminal));
            updates += counting.updates;
        }
        assert!(updates > 0, "no episode went past its first step");
    }

    #[test]
    fn episode_errors_keep_their_cause() {
        let (cfg, ep) = lamps_episode();
        let bad = PlannerConfig { threads: 0, ..cfg };
        let err = run_episode(Arc::new(LampsProblem), &bad, &ep, 1).unwrap_err();
        assert_eq!(err, EpisodeError::Config(ConfigError::Threads));
        let source = std::error::Error::source(&err).map(ToString::to_string);
        assert_eq!(source.as_deref(), Some("threads must be at least 1"));
    }
}
