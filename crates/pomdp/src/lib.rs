//! `pomdp`: an online POMDP solver core that knows nothing of robots.
//!
//! - [`model`]: the generative-model traits a problem implements
//!   ([`Pomdp`], and [`GrowingPomdp`] for state spaces that grow).
//! - [`tree`]: the search tree as an arena with interned observations.
//! - [`Planner`]: POMCP (Silver & Veness 2010) with UCB1, smart
//!   initialisation, re-rooting and root parallelisation, plus GPOMCP's tree
//!   reuse (Chen & Kurniawati 2023, appendix Algorithms 2-5) and the
//!   belief-difference UCB term.
//! - [`belief`]: the unweighted particle belief and its reinvigoration.
//! - [`toy`]: "lamps", a tiny [`GrowingPomdp`] that exercises the reuse
//!   machinery in tests and in `gpomcp bench --problem lamps --reuse-cost`.
//! - [`runner`]: an episode loop for classic problems; [`stats`]: Welford
//!   statistics and confidence intervals.
//!
//! Every random draw comes from an rng the caller passes in: the same seed,
//! config and thread count give bit-identical results.

pub mod belief;
pub mod config;
mod matching;
pub mod model;
pub mod planner;
pub mod runner;
mod search;
pub mod stats;
pub mod tree;
pub mod util;

pub mod toy;

pub use belief::{Belief, BeliefTarget, BeliefUpdate};
pub use config::{Budget, ConfigError, Knowledge, PlannerConfig};
pub use model::{GrowingPomdp, Pomdp, Step};
pub use planner::{ActionValue, GrowStats, PlanError, PlanOutcome, Planner, TreeSnapshot};
pub use runner::{EpisodeConfig, EpisodeError, EpisodeResult, run_episode, run_random_episode};
pub use search::ucb_score;
pub use stats::RunningStats;
