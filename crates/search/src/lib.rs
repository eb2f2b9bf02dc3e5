//! `search`: object search with GPOMCP.
//!
//! The object-search POMDP of MODEL.md (state, actions, transition,
//! observation, reward) as a generative model for `crates/pomdp`; the guessed
//! target object's grid world (appendix A); the belief filter; the `Robot`
//! trait with the simulated robot; the oracle perception; and the episode
//! loop of Algorithm 1 with the four planners compared in the paper.

pub mod belief;
pub mod delivered;
pub mod episode;
pub mod guess_grid;
pub mod params;
pub mod perceive;
pub mod planner_bench;
pub mod pointcloud;
pub mod problem;
pub mod robot_io;
pub mod seek;
pub mod sim;
pub mod state;

pub use params::SearchParams;
pub use problem::{Discovery, NewObject, ObjectSearch, RolloutPolicy, Sight};
pub use state::{Action, ObsKey, Outcome, RobotConf, SearchState, Target};
