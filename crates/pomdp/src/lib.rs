//! `pomdp`: an online POMDP solver core that knows nothing of robots.
//!
//! A problem implements [`Pomdp`] (a generative model: legal actions and a
//! step that draws from the rng it is given), and [`GrowingPomdp`] when its
//! state space grows during a run. [`Planner`] searches it: POMCP (Silver &
//! Veness 2010) with UCB1, smart initialisation ([`Knowledge`]), re-rooting
//! and root parallelisation, plus GPOMCP's tree reuse (Chen & Kurniawati
//! 2023, appendix Algorithms 2-5) and the belief-difference UCB term.
//! A [`BeliefUpdater`] (by default POMCP's [`ParticleFilter`]) turns the
//! belief and the real step into the next belief; [`run_episode`] and
//! [`run_episode_with`] run the whole loop. [`lamps`] is a tiny growing
//! problem (tests, `gpomcp bench --problem lamps --reuse-cost`), [`stats`]
//! reports returns, [`util`] holds the draws and seeds a problem needs.
//!
//! Every random draw comes from an rng the caller passes in: the same seed,
//! config and thread count give bit-identical results.
//!
//! # Example: Tiger
//!
//! ```
//! use pomdp::{BeliefUpdater, Budget, ParticleFilter, Planner, PlannerConfig, Pomdp, Step};
//! use rand::{Rng, RngExt};
//!
//! #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
//! enum A { Listen, OpenLeft, OpenRight }
//! struct Tiger; // state: the tiger is on the left; observation: it was heard on the left
//! impl Pomdp for Tiger {
//!     type State = bool;
//!     type Action = A;
//!     type Obs = bool;
//!     fn discount(&self) -> f64 { 0.95 }
//!     fn actions(&self, _: &bool, _depth: u32, out: &mut Vec<A>) {
//!         out.extend([A::Listen, A::OpenLeft, A::OpenRight]);
//!     }
//!     fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> bool { rng.random_bool(0.5) }
//!     fn step<R: Rng + ?Sized>(&self, left: &mut bool, a: A, rng: &mut R) -> Step<bool> {
//!         if a == A::Listen { // right with probability 0.85
//!             return Step { obs: *left == rng.random_bool(0.85), reward: -1.0, terminal: false };
//!         }
//!         let eaten = (a == A::OpenLeft) == *left;
//!         *left = rng.random_bool(0.5); // the problem resets
//!         Step { obs: rng.random_bool(0.5), reward: if eaten { -100.0 } else { 10.0 }, terminal: false }
//!     }
//! }
//!
//! let mut planner = Planner::new(std::sync::Arc::new(Tiger), PlannerConfig { exploration: 110.0, ..Default::default() })?;
//! let mut filter = ParticleFilter { particles: 1000, rejection_tries: 4000 };
//! let mut rng = pomdp::util::rng_from_seed(7);
//! let mut belief = filter.initial(&Tiger, &mut rng);
//! for _ in 0..2 { // plan, then listen and hear the tiger on the left
//!     planner.plan(&belief.particles, Budget::Sims(2000), &mut rng)?;
//!     let survivors = planner.advance(A::Listen, &true).unwrap_or(&[]).to_vec();
//!     belief = filter.update(&Tiger, &belief, &survivors, A::Listen, &true, &mut rng).0;
//! }
//! let left = belief.particles.iter().filter(|&&l| l).count() as f64 / belief.len() as f64;
//! assert!(left > 0.9, "two left hearings: P(left) = {left}");
//! let decision = planner.plan(&belief.particles, Budget::Sims(2000), &mut rng)?;
//! assert_ne!(decision.action, A::OpenLeft, "never open the door the tiger was heard behind");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

mod belief;
mod config;
pub mod lamps;
mod mcts;
mod model;
mod particles;
mod planner;
mod runner;
pub mod stats;
mod tree;
pub mod util;

pub use belief::{Belief, BeliefUpdate, BeliefUpdater, ParticleFilter};
pub use config::{
    Budget, ConfigError, DEFAULT_TREE_BYTES, Knowledge, MIN_TREE_BYTES, PlannerConfig, tree_bytes,
};
pub use model::{DENSE_OBS, GrowingPomdp, Pomdp, Step};
pub use planner::{
    ActionValue, GrowStats, PlanError, PlanOutcome, Planner, SnapshotNode, TreeSnapshot,
};
pub use runner::{
    EpisodeConfig, EpisodeError, EpisodeResult, run_episode, run_episode_with, run_random_episode,
};
pub use stats::RunningStats;
