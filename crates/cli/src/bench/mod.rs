//! `gpomcp bench`: the solver on classic POMDPs (return, simulations per
//! second, peak memory), to validate it against published figures.
//!
//! Episodes can run in parallel (`--jobs`) for throughput sweeps; each
//! episode's seed is derived from `--seed` and its index, so results do not
//! depend on `--jobs`. `--threads` is the planner's own (root-parallel)
//! thread count.

use anyhow::{Context, bail};
use domains::{RockSample, Tag, Tiger};
use indicatif::{ProgressBar, ProgressStyle};
use pomdp::util::mix_seed;
use pomdp::{
    Belief, Budget, EpisodeConfig, Knowledge, Planner, PlannerConfig, Pomdp, RunningStats,
    run_episode,
};
use rayon::prelude::*;
use serde::Serialize;
use std::io::IsTerminal;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod floor;

/// Arguments of `gpomcp bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// tiger | rocksample-7-8 | rocksample-11-11 | rocksample-15-15 | tag |
    /// search-SCENE (the object-search planners under a time budget, e.g.
    /// search-hidden_3: fresh simulations from the start belief and after a
    /// growth, `--episodes` repeats, `--time-ms` per plan, default 100)
    #[arg(long, default_value = "rocksample-7-8")]
    problem: String,
    /// legal (uniform rollouts, no priors) | preferred (smart init + rollouts)
    #[arg(long, default_value = "legal")]
    knowledge: String,
    /// Simulations per real step.
    #[arg(long, conflicts_with = "time_ms")]
    sims: Option<u64>,
    /// Planning time per real step, milliseconds.
    #[arg(long)]
    time_ms: Option<u64>,
    /// Episodes per point.
    #[arg(long, default_value_t = 100)]
    episodes: u64,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Search threads per planner (root-parallel trees).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Episodes run in parallel (results do not depend on it).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// UCB exploration constant (default: the problem's reward range).
    #[arg(long)]
    c: Option<f64>,
    /// Maximum tree and rollout depth C_max.
    #[arg(long, default_value_t = 90)]
    max_depth: u32,
    /// Smart initialisation: prior visits of preferred actions.
    #[arg(long, default_value_t = 10)]
    prior_count: u32,
    /// Smart initialisation: prior value of preferred actions (default: the
    /// problem's, see docs/results.md, "Settings" in section 1).
    #[arg(long)]
    prior_value: Option<f64>,
    /// Particles of the root belief.
    #[arg(long, default_value_t = 1000)]
    particles: usize,
    /// Maximum real steps per episode (default 90; Tiger 20).
    #[arg(long)]
    steps: Option<usize>,
    /// Sweep simulations per step over 2^a .. 2^b, e.g. `8..16`.
    #[arg(long)]
    sweep: Option<String>,
    /// Measure raw simulations per second from the initial belief instead of
    /// playing episodes (`--episodes` plans of `--sims` each, fresh trees).
    #[arg(long)]
    throughput: bool,
    /// With `--problem lamps`: time `grow` (replaying every stored history
    /// with one added lamp) against the fresh simulations that stored them.
    #[arg(long)]
    reuse_cost: bool,
    /// Measure the model's own cost per generative step in a tight loop (the
    /// floor) against the planner's CPU cost per simulated step
    /// (`--episodes` plans of `--sims` from the initial belief, one thread).
    #[arg(long)]
    floor: bool,
    /// Generative steps of the `--floor` loop.
    #[arg(long, default_value_t = 20_000_000)]
    floor_steps: u64,
    /// Keep particle sets only down to this tree depth (default: everywhere).
    #[arg(long)]
    particle_depth: Option<u32>,
    /// Expand a node at its first visit, as POMCP does (default: lazily, at
    /// its second).
    #[arg(long)]
    eager_expansion: bool,
    /// Memory budget of the search trees in MiB, shared by the threads'
    /// trees (default 2048): nodes, particle sets and stored histories.
    #[arg(long)]
    memory_mib: Option<u64>,
    /// Print JSON lines instead of text.
    #[arg(long)]
    json: bool,
}

/// One measured point.
#[derive(Serialize, Debug)]
struct Point {
    problem: String,
    knowledge: String,
    budget: String,
    sims_per_step: Option<u64>,
    episodes: u64,
    threads: usize,
    c: f64,
    mean_discounted: f64,
    ci95_discounted: f64,
    median_discounted: f64,
    mean_undiscounted: f64,
    mean_steps: f64,
    sims_per_sec: f64,
    prior_fallbacks: usize,
    wall_s: f64,
    peak_mib: f64,
    /// The most the planner's trees took after a plan, as their memory
    /// budget counts them (MiB).
    tree_mib: f64,
}

/// Refuses flags outside the bounds that `run` and scene files obey
/// ([`world::limits`]), naming the flag: without this, `--sims 0` reached
/// the planner and came back as "the root belief has no legal action", and
/// `--particles 1e9` aborted on allocation.
fn check_flags(args: &BenchArgs) -> anyhow::Result<()> {
    use world::limits;
    fn flag(f: &str) -> impl Fn(limits::LimitError) -> anyhow::Error + '_ {
        move |e| anyhow::anyhow!("--{f}: {e}")
    }
    if let Some(n) = args.sims {
        limits::sims(n).map_err(flag("sims"))?;
    }
    if let Some(t) = args.time_ms {
        limits::time_ms(t).map_err(flag("time-ms"))?;
    }
    limits::particles(args.particles as u64).map_err(flag("particles"))?;
    limits::threads("threads", args.threads as u64).map_err(flag("threads"))?;
    limits::threads("jobs", args.jobs as u64).map_err(flag("jobs"))?;
    if let Some(n) = args.steps {
        limits::max_steps(n as u64).map_err(flag("steps"))?;
    }
    if let Some(m) = args.memory_mib {
        limits::memory_mib(m).map_err(flag("memory-mib"))?;
    }
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    Ok(())
}

/// `gpomcp bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let knowledge = match args.knowledge.as_str() {
        "legal" => Knowledge::Legal,
        "preferred" => Knowledge::Preferred,
        k => bail!("unknown knowledge level {k:?} (legal | preferred)"),
    };
    check_flags(&args)?;
    if args.reuse_cost || args.problem == "lamps" {
        if !(args.reuse_cost && args.problem == "lamps") {
            bail!("--reuse-cost goes with --problem lamps (the growing toy problem)");
        }
        return reuse_cost(&args);
    }
    if let Some(scene) = args.problem.strip_prefix("search-") {
        return search_time_budget(&args, scene);
    }
    match args.problem.as_str() {
        "tiger" => bench(Arc::new(Tiger), &args, knowledge, (110.0, 0.0), 20),
        "rocksample-7-8" => bench(
            Arc::new(RockSample::new_7_8()),
            &args,
            knowledge,
            (20.0, 20.0),
            90,
        ),
        "rocksample-11-11" => bench(
            Arc::new(RockSample::new_11_11()),
            &args,
            knowledge,
            (20.0, 20.0),
            90,
        ),
        "rocksample-15-15" => bench(
            Arc::new(RockSample::new_15_15()),
            &args,
            knowledge,
            (20.0, 20.0),
            90,
        ),
        "tag" => bench(Arc::new(Tag::new()), &args, knowledge, (20.0, 0.0), 90),
        p => bail!(
            "unknown problem {p:?} (tiger | rocksample-7-8 | rocksample-11-11 | rocksample-15-15 | tag)"
        ),
    }
}

/// Largest `--sweep` exponent: 2^23 = 8,388,608 <= [`world::limits::MAX_SIMS`].
const MAX_SWEEP_EXP: u32 = 23;
const _: () = assert!(1u64 << MAX_SWEEP_EXP <= world::limits::MAX_SIMS);

/// Parses `a..b` into the budgets 2^a ..= 2^b.
fn parse_sweep(s: &str) -> anyhow::Result<Vec<u64>> {
    let (a, b) = s
        .split_once("..")
        .with_context(|| format!("--sweep wants `a..b`, got {s:?}"))?;
    let a: u32 = a
        .trim()
        .parse()
        .with_context(|| format!("bad sweep start {a:?}"))?;
    let b: u32 = b
        .trim()
        .parse()
        .with_context(|| format!("bad sweep end {b:?}"))?;
    // 2^23 is the largest power of two within world::limits::MAX_SIMS.
    if a > b || b > MAX_SWEEP_EXP {
        bail!(
            "--sweep wants 0 <= a <= b <= {MAX_SWEEP_EXP} (2^{MAX_SWEEP_EXP} simulations, within the limit of {}), got {a}..{b}",
            world::limits::MAX_SIMS
        );
    }
    Ok((a..=b).map(|k| 1u64 << k).collect())
}

fn bench<P: Pomdp + Send + 'static>(
    problem: Arc<P>,
    args: &BenchArgs,
    knowledge: Knowledge,
    (default_c, default_prior): (f64, f64),
    default_steps: usize,
) -> anyhow::Result<()> {
    let cfg = PlannerConfig {
        exploration: args.c.unwrap_or(default_c),
        max_depth: args.max_depth,
        threads: args.threads,
        knowledge,
        particle_depth: args.particle_depth.unwrap_or(u32::MAX),
        lazy_expansion: !args.eager_expansion,
        prior_count: args.prior_count,
        prior_value: args.prior_value.unwrap_or(default_prior),
        memory_bytes: args.memory_mib.map_or(pomdp::DEFAULT_TREE_BYTES, |m| {
            pomdp::tree_bytes(m, args.threads)
        }),
        ..Default::default()
    };
    cfg.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let budgets: Vec<Budget> = match (&args.sweep, args.sims, args.time_ms) {
        (Some(s), _, _) => parse_sweep(s)?.into_iter().map(Budget::Sims).collect(),
        (None, _, Some(t)) => vec![Budget::Time(Duration::from_millis(t))],
        (None, n, None) => vec![Budget::Sims(n.unwrap_or(1024))],
    };
    if args.sweep.is_some() && !args.json {
        println!(
            "| sims/step | episodes | mean discounted return | 95 % CI | median | mean steps | sims/s | peak MiB |"
        );
        println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    }
    if args.floor {
        return floor(&problem, &cfg, args, budgets[0]);
    }
    for budget in budgets {
        let point = if args.throughput {
            throughput(&problem, &cfg, args, budget)?
        } else {
            let ep = EpisodeConfig {
                budget,
                max_steps: args.steps.unwrap_or(default_steps),
                belief_particles: args.particles,
                ..Default::default()
            };
            episodes(&problem, &cfg, &ep, args)?
        };
        report(&point, args);
    }
    Ok(())
}

/// Rounds of floor and plans that `--floor` alternates.
const FLOOR_ROUNDS: u64 = 10;

/// `--floor`: the model's cost per step, the planner's per simulated step, and their ratio.
fn floor<P: Pomdp + Send + 'static>(
    problem: &Arc<P>,
    cfg: &PlannerConfig,
    args: &BenchArgs,
    budget: Budget,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        cfg.threads == 1,
        "--floor compares one thread's CPU time: use --threads 1"
    );
    let mut rng = pomdp::util::rng_from_seed(args.seed);
    let belief = Belief::from_prior(&**problem, args.particles, &mut rng);
    let cost = floor::floor_cost(
        problem,
        cfg,
        &belief.particles,
        budget,
        args.episodes,
        args.floor_steps,
        FLOOR_ROUNDS,
        mix_seed(args.seed, 1),
    )?;
    let (floor_ns, ns_per_sim, steps_per_sim) =
        (cost.floor_ns, cost.ns_per_sim, cost.steps_per_sim);
    let (planner_ns, ratio) = (cost.planner_ns_per_step(), cost.ratio());
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "problem": args.problem, "knowledge": args.knowledge, "budget": format!("{budget:?}"),
                "plans": args.episodes, "floor_ns_per_step": floor_ns, "planner_ns_per_sim": ns_per_sim,
                "steps_per_sim": steps_per_sim, "planner_ns_per_step": planner_ns, "ratio": ratio,
            })
        );
    } else {
        println!(
            "{} [{}] floor {floor_ns:.1} ns per generative step; planner {ns_per_sim:.0} ns per simulation, {steps_per_sim:.1} steps per simulation = {planner_ns:.1} ns per simulated step ({} plans of {budget:?}); ratio {ratio:.2}",
            args.problem, args.knowledge, args.episodes
        );
    }
    Ok(())
}

fn progress(n: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(n);
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} episodes {elapsed_precise} (eta {eta})")
    {
        bar.set_style(style);
    }
    bar
}

fn episodes<P: Pomdp + Send + 'static>(
    problem: &Arc<P>,
    cfg: &PlannerConfig,
    ep: &EpisodeConfig,
    args: &BenchArgs,
) -> anyhow::Result<Point> {
    let started = Instant::now();
    let bar = progress(args.episodes);
    let run_one = |i: u64| {
        let r = run_episode(problem.clone(), cfg, ep, mix_seed(args.seed, i));
        bar.inc(1);
        r
    };
    let results: Vec<_> = if args.jobs <= 1 {
        (0..args.episodes).map(run_one).collect()
    } else {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(args.jobs)
            .build()
            .context("building the episode thread pool")?;
        pool.install(|| (0..args.episodes).into_par_iter().map(run_one).collect())
    };
    bar.finish_and_clear();
    let mut disc = RunningStats::new();
    let mut undisc = RunningStats::new();
    let mut steps = RunningStats::new();
    let mut all = Vec::new();
    let (mut sims, mut plan_time, mut prior) = (0u64, Duration::ZERO, 0usize);
    let mut tree_bytes = 0usize;
    for r in results {
        let r = r?;
        tree_bytes = tree_bytes.max(r.peak_tree_bytes);
        disc.push(r.discounted_return);
        undisc.push(r.undiscounted_return);
        steps.push(r.steps as f64);
        all.push(r.discounted_return);
        sims += r.sims;
        plan_time += r.plan_time;
        prior += r.belief.prior;
    }
    Ok(Point {
        problem: args.problem.clone(),
        knowledge: args.knowledge.clone(),
        budget: format!("{:?}", ep.budget),
        sims_per_step: match ep.budget {
            Budget::Sims(n) => Some(n),
            Budget::Time(_) => None,
        },
        episodes: args.episodes,
        threads: cfg.threads,
        c: cfg.exploration,
        mean_discounted: disc.mean(),
        ci95_discounted: disc.ci95(),
        median_discounted: pomdp::stats::median(&all),
        mean_undiscounted: undisc.mean(),
        mean_steps: steps.mean(),
        // Per planner: simulations over time spent planning (with --jobs > 1
        // this is per job, i.e. per `threads` cores).
        sims_per_sec: sims as f64 / plan_time.as_secs_f64().max(1e-9),
        prior_fallbacks: prior,
        wall_s: started.elapsed().as_secs_f64(),
        peak_mib: peak_mib(),
        tree_mib: mib(tree_bytes),
    })
}

fn mib(bytes: usize) -> f64 {
    bytes as f64 / f64::from(1 << 20)
}

/// Raw planning speed: `episodes` plans of `budget` from the initial belief,
/// each on a fresh tree.
fn throughput<P: Pomdp + Send + 'static>(
    problem: &Arc<P>,
    cfg: &PlannerConfig,
    args: &BenchArgs,
    budget: Budget,
) -> anyhow::Result<Point> {
    let started = Instant::now();
    let mut rng = pomdp::util::rng_from_seed(args.seed);
    let belief = Belief::from_prior(&**problem, args.particles, &mut rng);
    let mut planner =
        Planner::new(problem.clone(), cfg.clone()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (mut sims, mut time, mut tree_bytes) = (0u64, Duration::ZERO, 0usize);
    let bar = progress(args.episodes);
    for _ in 0..args.episodes {
        planner.reset();
        let out = planner
            .plan(&belief.particles, budget, &mut rng)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        tree_bytes = tree_bytes.max(out.tree_bytes);
        sims += out.sims;
        time += out.elapsed;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(Point {
        problem: args.problem.clone(),
        knowledge: args.knowledge.clone(),
        budget: format!("{budget:?} (throughput)"),
        sims_per_step: match budget {
            Budget::Sims(n) => Some(n),
            Budget::Time(_) => None,
        },
        episodes: args.episodes,
        threads: cfg.threads,
        c: cfg.exploration,
        mean_discounted: f64::NAN,
        ci95_discounted: f64::NAN,
        median_discounted: f64::NAN,
        mean_undiscounted: f64::NAN,
        mean_steps: f64::NAN,
        sims_per_sec: sims as f64 / time.as_secs_f64().max(1e-9),
        prior_fallbacks: 0,
        wall_s: started.elapsed().as_secs_f64(),
        peak_mib: peak_mib(),
        tree_mib: mib(tree_bytes),
    })
}

fn report(p: &Point, args: &BenchArgs) {
    if args.json {
        match serde_json::to_string(p) {
            Ok(s) => println!("{s}"),
            Err(e) => eprintln!("error: cannot serialise the result: {e}"),
        }
    } else if args.sweep.is_some() {
        println!(
            "| {} | {} | {:.2} | ± {:.2} | {:.2} | {:.1} | {:.0} | {:.1} |",
            p.sims_per_step.unwrap_or(0),
            p.episodes,
            p.mean_discounted,
            p.ci95_discounted,
            p.median_discounted,
            p.mean_steps,
            p.sims_per_sec,
            p.peak_mib
        );
    } else if args.throughput {
        println!(
            "{} [{}] {}: {:.0} simulations/s ({} threads), peak memory {:.1} MiB (trees {:.1} MiB)",
            p.problem, p.knowledge, p.budget, p.sims_per_sec, p.threads, p.peak_mib, p.tree_mib
        );
    } else {
        println!(
            "{} [{}] {} x {} episodes (c = {}, {} threads): discounted return {:.2} ± {:.2} (95 % CI), median {:.2}, undiscounted {:.2}, mean steps {:.1}, {:.0} simulations/s, peak memory {:.1} MiB (trees {:.1} MiB), {:.1} s",
            p.problem,
            p.knowledge,
            p.budget,
            p.episodes,
            p.c,
            p.threads,
            p.mean_discounted,
            p.ci95_discounted,
            p.median_discounted,
            p.mean_undiscounted,
            p.mean_steps,
            p.sims_per_sec,
            p.peak_mib,
            p.tree_mib,
            p.wall_s
        );
    }
}

/// Reuse cost on the growing toy problem: `--episodes` rounds of `--sims`
/// fresh simulations (reuse on), then a `grow` that replays them all.
fn reuse_cost(args: &BenchArgs) -> anyhow::Result<()> {
    use pomdp::lamps::{AddLamps, LampsProblem};
    let sims = args.sims.unwrap_or(16384);
    let cfg = PlannerConfig {
        exploration: args.c.unwrap_or(20.0),
        max_depth: args.max_depth,
        threads: args.threads,
        reuse: true,
        ..Default::default()
    };
    let problem = Arc::new(LampsProblem);
    let mut rng = pomdp::util::rng_from_seed(args.seed);
    let belief = Belief::from_prior(&*problem, args.particles, &mut rng);
    let mut planner = Planner::new(problem, cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (mut fresh, mut grow, mut replayed, mut share) =
        (Duration::ZERO, Duration::ZERO, 0u64, 0.0);
    for _ in 0..args.episodes {
        planner.reset();
        let out = planner
            .plan(&belief.particles, Budget::Sims(sims), &mut rng)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        fresh += out.elapsed;
        let g = planner.grow(&AddLamps {
            count: 1,
            blockers: None,
        });
        grow += g.elapsed;
        replayed += g.histories_replayed;
        share += g.differs_share;
    }
    let n = args.episodes as f64;
    let line = serde_json::json!({
        "problem": "lamps",
        "sims_per_round": sims,
        "rounds": args.episodes,
        "threads": args.threads,
        "fresh_ms_per_round": fresh.as_secs_f64() * 1e3 / n,
        "grow_ms_per_round": grow.as_secs_f64() * 1e3 / n,
        "grow_over_fresh": grow.as_secs_f64() / fresh.as_secs_f64().max(1e-12),
        "histories_replayed_per_round": replayed as f64 / n,
        "differs_share": share / n,
        "peak_mib": peak_mib(),
    });
    if args.json {
        println!("{line}");
    } else {
        println!(
            "lamps: {sims} fresh simulations {:.2} ms, grow (replaying {:.0} histories) {:.2} ms: {:.2}x; differs share {:.3}",
            fresh.as_secs_f64() * 1e3 / n,
            replayed as f64 / n,
            grow.as_secs_f64() * 1e3 / n,
            grow.as_secs_f64() / fresh.as_secs_f64().max(1e-12),
            share / n
        );
    }
    Ok(())
}

/// Peak resident memory (VmHWM of /proc/self/status), MiB; NaN elsewhere.
fn peak_mib() -> f64 {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return f64::NAN;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// `gpomcp bench --problem search-SCENE`: fresh simulations per plan of
/// `pomcp_f`, `gpomcp_b` and `gpomcp_m` under the same time budget, from the
/// start belief and right after a growth by the scene's first two objects
/// (replays and grow time are paid from the budget), medians over repeats.
fn search_time_budget(args: &BenchArgs, name: &str) -> anyhow::Result<()> {
    use search::episode::PlannerKind;
    let scene = crate::settings::load_scene(name)?;
    let time_ms = args.time_ms.unwrap_or(100);
    let repeats = args.episodes as usize;
    let kinds = [
        PlannerKind::PomcpF,
        PlannerKind::GpomcpB,
        PlannerKind::GpomcpM,
    ];
    // Repeats interleave the planners, so that a change of the machine's
    // load during the run hits them alike, and rotate which goes first (the
    // first plan of a round pays the allocator's first touch of the memory);
    // one discarded round warms up.
    let mut runs: Vec<Vec<search::planner_bench::TimeBudgetRow>> = vec![Vec::new(); kinds.len()];
    for r in 0..=repeats {
        for j in 0..kinds.len() {
            let k = (r + j) % kinds.len();
            let row = search::planner_bench::time_budget_sims(&scene, kinds[k], time_ms, 2, 1);
            if r > 0 {
                runs[k].push(row);
            }
        }
    }
    let median = |mut v: Vec<u64>| {
        v.sort_unstable();
        v.get(v.len() / 2).copied().unwrap_or(0)
    };
    let rows: Vec<search::planner_bench::TimeBudgetRow> = runs
        .into_iter()
        .map(|rs| search::planner_bench::TimeBudgetRow {
            initial_sims: median(rs.iter().map(|r| r.initial_sims).collect()),
            grown_sims: median(rs.iter().map(|r| r.grown_sims).collect()),
            grown_replayed: median(rs.iter().map(|r| r.grown_replayed).collect()),
            repeats,
            ..rs[0].clone()
        })
        .collect();
    if args.json {
        for r in &rows {
            println!("{}", serde_json::to_string(r)?);
        }
        return Ok(());
    }
    let base = rows[0].initial_sims.max(1) as f64;
    let base_grown = rows[0].grown_sims.max(1) as f64;
    println!(
        "{} at {time_ms} ms per plan, medians of {repeats} repeats:",
        scene.name
    );
    println!(
        "| planner | start belief: sims | vs pomcp_f | after growth: fresh sims (+ replayed) | vs pomcp_f |"
    );
    println!("|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {:.2}x | {} (+ {}) | {:.2}x |",
            r.planner,
            r.initial_sims,
            r.initial_sims as f64 / base,
            r.grown_sims,
            r.grown_replayed,
            r.grown_sims as f64 / base_grown,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        bench: BenchArgs,
    }

    fn flags(extra: &[&str]) -> anyhow::Result<()> {
        let args = Cli::try_parse_from(std::iter::once("bench").chain(extra.iter().copied()))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        check_flags(&args.bench)
    }

    #[test]
    fn sizes_are_refused_naming_the_flag() {
        let e = flags(&["--sims", "0"]).expect_err("0 sims").to_string();
        assert_eq!(
            e,
            "--sims: sims must be in 1..=10000000 (simulations per planning step), got 0"
        );
        let e = flags(&["--particles", "100000000"])
            .expect_err("1e8")
            .to_string();
        assert!(
            e.starts_with("--particles: particles must be in 1..=1000000"),
            "{e}"
        );
        assert!(flags(&["--time-ms", "0"]).is_err());
        assert!(flags(&["--time-ms", "1000000000000"]).is_err());
        assert!(flags(&["--jobs", "1000000"]).is_err());
        assert!(flags(&["--threads", "0"]).is_err());
        assert!(flags(&["--steps", "4294967297"]).is_err());
        assert!(flags(&["--sims", "1024", "--particles", "1000"]).is_ok());
        assert!(flags(&[]).is_ok());
    }

    #[test]
    fn sweeps_stay_within_the_simulation_limit() {
        assert_eq!(parse_sweep("8..10").expect("ok"), vec![256, 512, 1024]);
        let e = parse_sweep("8..30").expect_err("2^30").to_string();
        assert!(e.contains("<= 23"), "{e}");
    }
}
