//! `gpomcp bench --floor`: what the tree costs on top of the model (issue 17
//! item 4). The floor is the generative model's own cost per step in a tight
//! loop: from a particle of the initial belief, list the legal actions, pick
//! one as the rollouts do (uniformly with legal knowledge, the problem's
//! rollout policy with preferred), step, and start again from a particle at
//! a terminal state or at the depth limit: a rollout with no tree around it. The planner's cost per simulated step is its CPU time per
//! simulation over the generative steps one simulation takes (tree and
//! rollout, counted by [`Counting`] in a separate, identical plan).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use pomdp::util::uniform_index;
use pomdp::{Budget, Knowledge, Planner, PlannerConfig, Pomdp, Step};
use rand::Rng;

/// A problem that counts its generative steps and otherwise is `inner`.
pub struct Counting<P> {
    inner: Arc<P>,
    steps: AtomicU64,
}

impl<P> Counting<P> {
    pub fn new(inner: Arc<P>) -> Self {
        Self {
            inner,
            steps: AtomicU64::new(0),
        }
    }

    /// Generative steps so far.
    pub fn steps(&self) -> u64 {
        self.steps.load(Ordering::Relaxed)
    }
}

impl<P: Pomdp + Send> Pomdp for Counting<P> {
    type State = P::State;
    type Action = P::Action;
    type Obs = P::Obs;

    fn discount(&self) -> f64 {
        self.inner.discount()
    }

    fn actions(&self, s: &Self::State, depth: u32, out: &mut Vec<Self::Action>) {
        self.inner.actions(s, depth, out)
    }

    fn step<R: Rng + ?Sized>(
        &self,
        s: &mut Self::State,
        a: Self::Action,
        rng: &mut R,
    ) -> Step<Self::Obs> {
        self.steps.fetch_add(1, Ordering::Relaxed);
        self.inner.step(s, a, rng)
    }

    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> Self::State {
        self.inner.sample_initial(rng)
    }

    fn preferred_actions(&self, s: &Self::State, depth: u32, out: &mut Vec<Self::Action>) {
        self.inner.preferred_actions(s, depth, out)
    }

    fn rollout_action<R: Rng + ?Sized>(
        &self,
        s: &Self::State,
        depth: u32,
        legal: &[Self::Action],
        rng: &mut R,
    ) -> Self::Action {
        self.inner.rollout_action(s, depth, legal, rng)
    }

    fn reinvigorate<R: Rng + ?Sized>(
        &self,
        survivors: &[Self::State],
        a: Self::Action,
        o: &Self::Obs,
        rng: &mut R,
    ) -> Option<Self::State> {
        self.inner.reinvigorate(survivors, a, o, rng)
    }

    fn terminal_reward(&self, s: &Self::State, a: Self::Action) -> Option<f64> {
        self.inner.terminal_reward(s, a)
    }

    fn obs_index(&self, o: &Self::Obs) -> Option<usize> {
        self.inner.obs_index(o)
    }
}

/// The floor: nanoseconds of CPU per generative step over `steps` steps of
/// rollout-like play from the `particles`, restarting at a terminal state or
/// at `max_depth`. Also returns the steps taken (for the caller's check).
pub fn floor_ns_per_step<P: Pomdp, R: Rng>(
    problem: &P,
    particles: &[P::State],
    steps: u64,
    max_depth: u32,
    knowledge: Knowledge,
    rng: &mut R,
) -> f64 {
    let mut legal = Vec::with_capacity(64);
    let mut next = 0usize;
    let mut s = particles[0].clone();
    let mut depth = 0u32;
    let mut checksum = 0.0f64;
    let t0 = CpuClock::now();
    for _ in 0..steps {
        legal.clear();
        problem.actions(&s, depth, &mut legal);
        // The rollout's choice, as `mcts` makes it for each knowledge level.
        let a = match knowledge {
            Knowledge::Legal => legal[uniform_index(rng, legal.len())],
            Knowledge::Preferred => problem.rollout_action(&s, depth, &legal, rng),
        };
        let out = problem.step(&mut s, a, rng);
        checksum += out.reward;
        depth += 1;
        if out.terminal || depth >= max_depth {
            next = (next + 1) % particles.len();
            s = particles[next].clone();
            depth = 0;
        }
    }
    let ns = t0.elapsed_ns();
    std::hint::black_box(checksum);
    ns / steps as f64
}

/// The floor and the planner's cost, measured in alternation.
#[derive(Clone, Copy, Debug)]
pub struct FloorCost {
    /// The floor: CPU nanoseconds per generative step.
    pub floor_ns: f64,
    /// The planner: CPU nanoseconds per simulation.
    pub ns_per_sim: f64,
    /// Generative steps per planner simulation.
    pub steps_per_sim: f64,
}

impl FloorCost {
    /// The planner's CPU nanoseconds per simulated step.
    pub fn planner_ns_per_step(&self) -> f64 {
        self.ns_per_sim / self.steps_per_sim.max(1e-9)
    }

    /// How many floors one simulated step of the planner costs.
    pub fn ratio(&self) -> f64 {
        self.planner_ns_per_step() / self.floor_ns
    }
}

/// What the tree costs on top of the model: `floor_steps` steps of the
/// floor loop and `plans` fresh plans of `budget` from `particles`, cut into
/// `rounds` that alternate (a slice of the floor, then a slice of the plans),
/// so that both sample the same stretch of time: this machine's clock moves
/// by a third between runs, and a floor timed before the planner read
/// ratios from 2.06 to 2.55 for one binary. Generative steps per simulation
/// come from one more plan through [`Counting`].
#[allow(clippy::too_many_arguments)]
pub fn floor_cost<P: Pomdp + Send + 'static>(
    problem: &Arc<P>,
    cfg: &PlannerConfig,
    particles: &[P::State],
    budget: Budget,
    plans: u64,
    floor_steps: u64,
    rounds: u64,
    seed: u64,
) -> anyhow::Result<FloorCost> {
    let rounds = rounds.clamp(1, plans.max(1));
    let mut floor_rng = pomdp::util::rng_from_seed(seed);
    let mut planner = Planner::new(problem.clone(), cfg.clone())?;
    let mut rng = pomdp::util::rng_from_seed(pomdp::util::mix_seed(seed, 1));
    let (mut floor_ns, mut steps, mut plan_ns, mut sims) = (0.0, 0u64, 0.0, 0u64);
    for r in 0..rounds {
        let chunk = floor_steps / rounds + u64::from(r < floor_steps % rounds);
        floor_ns += chunk as f64
            * floor_ns_per_step(
                &**problem,
                particles,
                chunk.max(1),
                cfg.max_depth,
                cfg.knowledge,
                &mut floor_rng,
            );
        steps += chunk.max(1);
        let t0 = CpuClock::now();
        for _ in 0..plans / rounds + u64::from(r < plans % rounds) {
            planner.reset();
            sims += planner.plan(particles, budget, &mut rng)?.sims;
        }
        plan_ns += t0.elapsed_ns();
    }
    let counting = Arc::new(Counting::new(problem.clone()));
    let mut planner = Planner::new(counting.clone(), cfg.clone())?;
    let mut rng = pomdp::util::rng_from_seed(pomdp::util::mix_seed(seed, 1));
    let counted = planner.plan(particles, budget, &mut rng)?.sims;
    Ok(FloorCost {
        floor_ns: floor_ns / steps as f64,
        ns_per_sim: plan_ns / sims.max(1) as f64,
        steps_per_sim: counting.steps() as f64 / counted.max(1) as f64,
    })
}

/// This thread's CPU time (Linux `/proc/thread-self/schedstat`, nanoseconds),
/// or the wall clock where that file is missing: the floor and the planner
/// must be timed the same way, and CPU time does not count the time another
/// process held the core.
struct CpuClock {
    wall: std::time::Instant,
    cpu_ns: Option<u64>,
}

impl CpuClock {
    fn now() -> Self {
        Self {
            wall: std::time::Instant::now(),
            cpu_ns: thread_cpu_ns(),
        }
    }

    fn elapsed_ns(&self) -> f64 {
        match (self.cpu_ns, thread_cpu_ns()) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64,
            _ => self.wall.elapsed().as_nanos() as f64,
        }
    }
}

fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use domains::RockSample;

    #[test]
    fn counting_counts_every_step_and_changes_nothing() {
        let rs = Arc::new(RockSample::new_7_8());
        let cfg = PlannerConfig {
            exploration: 20.0,
            ..Default::default()
        };
        let mut rng = pomdp::util::rng_from_seed(3);
        let belief = pomdp::Belief::from_prior(&*rs, 50, &mut rng);
        let mut plain = Planner::new(rs.clone(), cfg.clone()).unwrap();
        let a = plain
            .plan(
                &belief.particles,
                Budget::Sims(200),
                &mut pomdp::util::rng_from_seed(9),
            )
            .unwrap();
        let counting = Arc::new(Counting::new(rs.clone()));
        let mut counted = Planner::new(counting.clone(), cfg).unwrap();
        let b = counted
            .plan(
                &belief.particles,
                Budget::Sims(200),
                &mut pomdp::util::rng_from_seed(9),
            )
            .unwrap();
        assert_eq!(a.action, b.action);
        assert_eq!(a.tree_nodes, b.tree_nodes);
        // Every simulation takes at least one step, and none more than the depth limit.
        assert!(
            counting.steps() >= 200 && counting.steps() <= 200 * 90,
            "{}",
            counting.steps()
        );
    }
}
