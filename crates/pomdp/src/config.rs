//! Planner configuration: POMCP's constants, GPOMCP's switches and the budget.

use std::time::Duration;

/// Memory a search tree may take by default (bytes): 2 GiB.
pub const DEFAULT_TREE_BYTES: usize = 2 << 30;
/// The smallest memory budget a tree accepts (a root and a few actions).
pub const MIN_TREE_BYTES: usize = 1024;

/// Each tree's [`PlannerConfig::memory_bytes`] when `mib` MiB are shared by
/// `threads` root-parallel trees (at least [`MIN_TREE_BYTES`]).
pub fn tree_bytes(mib: u64, threads: usize) -> usize {
    let bytes = usize::try_from(mib)
        .unwrap_or(usize::MAX)
        .saturating_mul(1 << 20);
    (bytes / threads.max(1)).max(MIN_TREE_BYTES)
}

/// How much the planner may spend on one decision.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Budget {
    /// A fixed number of fresh simulations (split over the trees when
    /// root-parallel), reproducible bit for bit.
    Sims(u64),
    /// A fixed wall time; the simulation count then depends on the machine.
    Time(Duration),
}

/// The knowledge level of POMCP (Silver & Veness 2010, section 6).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Knowledge {
    /// Legal actions only: new action nodes start at `N = 0, V = 0` and
    /// rollouts draw uniformly among the legal actions.
    Legal,
    /// Smart initialisation: preferred actions of new action nodes start at
    /// `N = prior_count, V = prior_value`, and rollouts use the problem's
    /// `rollout_action` (which may prefer the same actions).
    Preferred,
}

/// A planner configuration. `Default` gives POMCP's published constants
/// where they exist.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default))]
pub struct PlannerConfig {
    /// UCB1 exploration constant `c` (POMCP uses the reward range).
    pub exploration: f64,
    /// Weight `C_b` of the belief-difference term (Algorithm 4). 0 gives
    /// `gpomcp_b` (plain UCB1), > 0 gives `gpomcp_m`.
    pub belief_difference: f64,
    /// `C_max`: no tree step or rollout step beyond this depth (POMCP: 90).
    pub max_depth: u32,
    /// `C_r`: a rollout stops once `gamma^depth < C_r` (Algorithm 6).
    pub rollout_cutoff: f64,
    /// Particles kept per observation node, `|B(h)|` (bounded so memory
    /// stays linear in simulations times a small constant).
    pub node_particles: usize,
    /// Independent search trees (root parallelisation). 1 runs on the
    /// caller's thread with no rayon involvement.
    pub threads: usize,
    /// GPOMCP tree reuse: store simulation histories and replay them in
    /// `grow`. Off, `grow` discards the tree (the `pomcp`/`pomcp_f` rows).
    pub reuse: bool,
    /// Knowledge level of tree initialisation and rollouts.
    pub knowledge: Knowledge,
    /// POMCP's SmartTreeCount: prior visits of a preferred action.
    pub prior_count: u32,
    /// POMCP's SmartTreeValue: prior value of a preferred action.
    pub prior_value: f64,
    /// Whether histories replayed by `grow` count toward the next `plan`'s
    /// budget (`Sims`: fewer fresh simulations; `Time`: the grow time is
    /// subtracted). Default on, so that planners that reuse their tree and
    /// planners that rebuild it spend the same budget per decision.
    pub count_replayed: bool,
    /// Most stored histories a `grow` replays per tree (the newest: the
    /// latest plan's, grown from the most refined tree); older ones are
    /// dropped. With fair budgets a grow after several reused steps can
    /// replay more histories than one plan's budget and leave it no fresh
    /// simulation for the actions the new objects brought. `None` (the
    /// default) replays them all, as Algorithm 2 does.
    pub replay_limit: Option<u64>,
    /// Memory budget of one search tree, in bytes, whatever the time or
    /// simulation budget: its nodes, its particle sets `B(h)` (those in
    /// use; at most half the budget), its observation table and the
    /// histories stored for tree reuse (at most a quarter; once full,
    /// simulations are no longer stored for replay). Re-roots and rebuilds
    /// work in place, so nothing is held twice. A budget of 1e12
    /// simulations or an hour-long time budget must not grow the tree until
    /// memory runs out. When the tree is full, simulations go on but create
    /// no node: each descends the existing tree by UCB and, where it would
    /// leave it, rolls out from that frontier and backs the return up the
    /// path, so the values of the existing nodes keep improving.
    /// Root-parallel planners hold `threads` trees, each with this budget.
    /// Default [`DEFAULT_TREE_BYTES`] (2 GiB).
    pub memory_bytes: usize,
    /// Lazy expansion: a new observation node gets its action nodes at its
    /// second visit, not its first. Most nodes of a large tree are leaves
    /// visited once (expanded, rolled out, never reached again), and their
    /// action nodes are most of the tree's memory. The search is the same:
    /// the first visit only rolls out either way, and the second expands
    /// then descends; only the state that lists the actions and their
    /// priors differs (the second visit's particle instead of the first's),
    /// so problems without preferred-action priors plan bit for bit as
    /// without it. Default on; docs/results.md, "Memory per simulation".
    pub lazy_expansion: bool,
    /// Deepest observation nodes (counted from the root of the plan that
    /// adds them) whose particle sets `B(h)` are kept. The belief update
    /// after a real step reads only the depth-1 node it reached (the next
    /// root); particles deeper down are read only if the tree is re-rooted
    /// that far while they are still there. `u32::MAX` keeps them
    /// everywhere, as POMCP does; docs/results.md, "Memory per simulation",
    /// has what each setting costs.
    pub particle_depth: u32,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            exploration: 1.0,
            belief_difference: 0.0,
            max_depth: 90,
            rollout_cutoff: 0.01,
            node_particles: 1000,
            threads: 1,
            reuse: false,
            knowledge: Knowledge::Legal,
            prior_count: 10,
            prior_value: 1.0,
            count_replayed: true,
            replay_limit: None,
            memory_bytes: DEFAULT_TREE_BYTES,
            lazy_expansion: true,
            particle_depth: u32::MAX,
        }
    }
}

/// A configuration the planner refuses, naming the field and the value, so
/// that a bad flag or config file is reported instead of searched with.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// `exploration` must be finite and >= 0.
    #[error("exploration constant must be finite and >= 0, got {0}")]
    Exploration(f64),
    /// `belief_difference` must be finite and >= 0.
    #[error("belief-difference weight C_b must be finite and >= 0, got {0}")]
    BeliefDifference(f64),
    /// `rollout_cutoff` must be in [0, 1).
    #[error("rollout cutoff C_r must be in [0, 1), got {0}")]
    RolloutCutoff(f64),
    /// `threads` must be at least 1.
    #[error("threads must be at least 1")]
    Threads,
    /// `max_depth` must be at least 1.
    #[error("max depth must be at least 1")]
    MaxDepth,
    /// `prior_value` must be finite.
    #[error("prior value must be finite, got {0}")]
    PriorValue(f64),
    /// `memory_bytes` must be at least [`MIN_TREE_BYTES`].
    #[error("the tree's memory budget must be at least {MIN_TREE_BYTES} bytes, got {0}")]
    Memory(usize),
}

impl PlannerConfig {
    /// Checks every field; the planner only runs validated configs.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.exploration.is_finite() && self.exploration >= 0.0) {
            return Err(ConfigError::Exploration(self.exploration));
        }
        if !(self.belief_difference.is_finite() && self.belief_difference >= 0.0) {
            return Err(ConfigError::BeliefDifference(self.belief_difference));
        }
        if !(0.0..1.0).contains(&self.rollout_cutoff) {
            return Err(ConfigError::RolloutCutoff(self.rollout_cutoff));
        }
        if self.threads == 0 {
            return Err(ConfigError::Threads);
        }
        if self.max_depth == 0 {
            return Err(ConfigError::MaxDepth);
        }
        if !self.prior_value.is_finite() {
            return Err(ConfigError::PriorValue(self.prior_value));
        }
        if self.memory_bytes < MIN_TREE_BYTES {
            return Err(ConfigError::Memory(self.memory_bytes));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_bad_values_are_refused() {
        assert_eq!(PlannerConfig::default().validate(), Ok(()));
        let bad = PlannerConfig {
            threads: 0,
            ..Default::default()
        };
        assert_eq!(bad.validate(), Err(ConfigError::Threads));
        let bad = PlannerConfig {
            exploration: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(bad.validate(), Err(ConfigError::Exploration(_))));
        let bad = PlannerConfig {
            rollout_cutoff: 1.0,
            ..Default::default()
        };
        assert_eq!(bad.validate(), Err(ConfigError::RolloutCutoff(1.0)));
    }

    #[test]
    fn a_budget_below_the_minimum_is_refused() {
        let cfg = PlannerConfig {
            memory_bytes: MIN_TREE_BYTES - 1,
            ..Default::default()
        };
        assert_eq!(cfg.validate(), Err(ConfigError::Memory(MIN_TREE_BYTES - 1)));
    }
}
