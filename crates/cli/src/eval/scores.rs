//! `gpomcp eval scores`: the detector's raw parts over gpomcp_m episodes
//! with the point cloud (what the score calibration is fitted on;
//! docs/results.md, "Scores and their calibration"): quantiles and ROC areas
//! of SIFT's `s^d`, the semantic `s^y` and their combination per regime, the
//! class-balanced logistic fits, and the reported (calibrated) scores.

use serde_json::json;
use world::Scene;

use super::episode::{Recording, ScoreRow};
use super::harness::{Seeds, auc, episode, episode_config, episode_robot, num};
use super::output::OutArgs;
use super::{PipelineArgs, PipelineOverrides, Report};

#[derive(clap::Args)]
pub struct ScoresArgs {
    /// Scenes (names, groups `hidden`, `objects`, `sweep`, `kinds`, or TOML paths; default every built-in scene).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Vec<String>,
    /// Episodes per scene, seeds 1, 2, ...
    #[arg(long, default_value_t = 2)]
    pub seeds: u64,
    /// Simulations per step.
    #[arg(long, default_value_t = 1000)]
    pub sims: u64,
    /// Episodes run at once (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub out: OutArgs,
}

/// Class-balanced logistic regression of the label on one score (Newton's
/// method with a weak ridge so that separable data stay finite): slope,
/// centre, and the two class counts.
pub fn balanced_logistic_fit(raw: &[(f64, bool)]) -> (f64, f64, usize, usize) {
    let (np, nn) = (
        raw.iter().filter(|r| r.1).count(),
        raw.iter().filter(|r| !r.1).count(),
    );
    let (wp, wn) = (0.5 / np.max(1) as f64, 0.5 / nn.max(1) as f64);
    let (mut a, mut b) = (1.0f64, 0.0f64);
    for _ in 0..50 {
        let (mut ga, mut gb, mut haa, mut hab, mut hbb) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(x, y) in raw {
            let w = if y { wp } else { wn };
            let p = 1.0 / (1.0 + (-(a * x + b)).exp());
            let e = p - if y { 1.0 } else { 0.0 };
            ga += w * e * x;
            gb += w * e;
            let v = w * p * (1.0 - p);
            haa += v * x * x;
            hab += v * x;
            hbb += v;
        }
        haa += 1e-4;
        hbb += 1e-4;
        ga += 1e-4 * a;
        gb += 1e-4 * b;
        let det = haa * hbb - hab * hab;
        a -= (hbb * ga - hab * gb) / det;
        b -= (haa * gb - hab * ga) / det;
    }
    (a, -b / a, np, nn)
}

/// One episode's detections.
fn record(
    scene: &Scene,
    seed: u64,
    sims: u64,
    overrides: &PipelineOverrides,
) -> anyhow::Result<Vec<ScoreRow>> {
    // the planner's default sensor model, as the calibration was fitted with
    let cfg = episode_config(scene, sims, seed, false, None)?;
    let mut robot = episode_robot(scene, true, Seeds::eval(seed));
    let mut rec = Recording::new(scene, overrides, Seeds::eval(seed), None, false)?;
    // an episode that cannot start records nothing (as the harness did)
    let _ = episode(scene, &cfg, &mut robot, &mut rec, &mut |_| {});
    Ok(rec.rows)
}

/// The 5, 10, 25, 50, 75, 90 and 95 % points (sorts `v`).
fn q7(v: &mut [f32]) -> [f32; 7] {
    v.sort_by(f32::total_cmp);
    [0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95].map(|f| {
        v.get((f * v.len() as f32) as usize)
            .copied()
            .unwrap_or(f32::NAN)
    })
}

fn jq(q: [f32; 7]) -> serde_json::Value {
    json!(q.map(|x| num(x as f64)))
}

pub fn run(a: ScoresArgs) -> anyhow::Result<()> {
    super::check_seeds(a.seeds)?;
    super::check_sims(a.sims)?;
    let scenes = super::load_scenes_or_builtin(&a.scenes)?;
    let overrides = a.pipeline.resolve()?;
    let pool = super::pool(a.jobs)?;
    let report = Report::create("scores", &a.out)?;
    let jobs = super::scene_seeds(scenes.len(), a.seeds, 1);
    let rows = super::run_jobs(&pool, &jobs, "episodes", |&(i, seed)| {
        record(&scenes[i], seed, a.sims, &overrides)
    });
    let mut all: Vec<ScoreRow> = Vec::new();
    for r in rows {
        all.extend(r?);
    }
    let min_f = perception::detector::DetectorConfig::default().min_features;
    let regimes: Vec<_> = [("SIFT informative", true), ("too few features", false)]
        .into_iter()
        .map(|(label, informative)| regime(&report, label, informative, &all, min_f))
        .collect();
    let fits = logistic_fits(&report, &all, min_f);
    let reported = reported_scores(&report, &all);
    report.finish(&json!({
        "scenes": scenes.iter().map(|s| s.name.clone()).collect::<Vec<_>>(),
        "seeds": a.seeds,
        "sims": a.sims,
        "pipeline_overrides": overrides.to_json(),
        "detections": all.len(),
        "regimes": regimes,
        "logistic_fits": fits,
        "reported": reported,
    }))?;
    Ok(())
}

/// One regime's lines (SIFT informative: at least `min_f` features, or
/// not): quantiles and ROC areas of `s^d`, `s^y` and their combination, the
/// target's against the others'; and their numbers.
fn regime(
    report: &Report,
    label: &str,
    informative: bool,
    all: &[ScoreRow],
    min_f: usize,
) -> serde_json::Value {
    let sel: Vec<&ScoreRow> = all
        .iter()
        .filter(|r| (r.1 >= min_f) == informative)
        .collect();
    let split = |f: &dyn Fn(&ScoreRow) -> f32| -> (Vec<f32>, Vec<f32>) {
        (
            sel.iter().filter(|r| r.0).map(|r| f(r)).collect(),
            sel.iter().filter(|r| !r.0).map(|r| f(r)).collect(),
        )
    };
    let (mut sd_t, mut sd_o) = split(&|r| r.2);
    let (mut sy_t, mut sy_o) = split(&|r| r.3);
    let (mut c_t, mut c_o) = split(&|r| if informative { 0.5 * (r.2 + r.3) } else { r.3 });
    let (auc_sd, auc_sy, auc_c) = (auc(&sd_t, &sd_o), auc(&sy_t, &sy_o), auc(&c_t, &c_o));
    let (q_sd_t, q_sd_o, q_sy_t, q_sy_o, q_c_t, q_c_o) = (
        q7(&mut sd_t),
        q7(&mut sd_o),
        q7(&mut sy_t),
        q7(&mut sy_o),
        q7(&mut c_t),
        q7(&mut c_o),
    );
    report.line(format!(
        "{label}: s^d AUC {auc_sd:.3} target {q_sd_t:?} others {q_sd_o:?}"
    ));
    report.line(format!(
        "{label}: s^y AUC {auc_sy:.3} target {q_sy_t:?} others {q_sy_o:?}"
    ));
    report.line(format!(
        "{label}: raw AUC {auc_c:.3} target n={} {q_c_t:?} others n={} {q_c_o:?}",
        c_t.len(),
        c_o.len(),
    ));
    json!({
        "regime": label,
        "s_d": {"auc": num(auc_sd as f64), "target_quantiles": jq(q_sd_t), "others_quantiles": jq(q_sd_o)},
        "s_y": {"auc": num(auc_sy as f64), "target_quantiles": jq(q_sy_t), "others_quantiles": jq(q_sy_o)},
        "raw": {"auc": num(auc_c as f64), "target_n": c_t.len(), "others_n": c_o.len(),
                "target_quantiles": jq(q_c_t), "others_quantiles": jq(q_c_o)},
    })
}

/// Balanced logistic regression of the target label on the raw combination,
/// over both regimes and per regime: the lines and the numbers.
fn logistic_fits(report: &Report, all: &[ScoreRow], min_f: usize) -> Vec<serde_json::Value> {
    let raw = |informative: Option<bool>| -> Vec<(f64, bool)> {
        all.iter()
            .filter(|r| informative.is_none_or(|i| (r.1 >= min_f) == i))
            .map(|r| {
                let c = if r.1 >= min_f { 0.5 * (r.2 + r.3) } else { r.3 };
                (c as f64, r.0)
            })
            .collect()
    };
    let mut fits = Vec::new();
    for (label, regime) in [
        ("the raw score", None),
        ("SIFT informative", Some(true)),
        ("too few features (s^y alone)", Some(false)),
    ] {
        let (slope, centre, np, nn) = balanced_logistic_fit(&raw(regime));
        report.line(format!(
            "balanced logistic fit of {label}: slope {slope:.1}, centre {centre:.3} (n target {np}, others {nn})"
        ));
        fits.push(json!({"of": label, "slope": num(slope), "centre": num(centre), "target_n": np, "others_n": nn}));
    }
    fits
}

/// The reported (calibrated) scores: ROC area, quantiles, and the share on
/// the right side of 0.5; the line and the numbers.
fn reported_scores(report: &Report, all: &[ScoreRow]) -> serde_json::Value {
    let mut fin_t: Vec<f32> = all.iter().filter(|r| r.0).map(|r| r.4).collect();
    let mut fin_o: Vec<f32> = all.iter().filter(|r| !r.0).map(|r| r.4).collect();
    let right =
        fin_t.iter().filter(|s| **s > 0.5).count() + fin_o.iter().filter(|s| **s < 0.5).count();
    let auc_f = auc(&fin_t, &fin_o);
    let (q_t, q_o) = (q7(&mut fin_t), q7(&mut fin_o));
    let right_pct = 100.0 * right as f32 / all.len().max(1) as f32;
    report.line(format!(
        "reported: AUC {auc_f:.3} target n={} {q_t:?} others n={} {q_o:?}; right side of 0.5: {right_pct:.0}%",
        fin_t.len(),
        fin_o.len(),
    ));
    json!({"auc": num(auc_f as f64), "target_n": fin_t.len(), "others_n": fin_o.len(),
           "target_quantiles": jq(q_t), "others_quantiles": jq(q_o),
           "right_side_of_half_pct": num(right_pct as f64)})
}

#[cfg(test)]
mod tests {
    use super::balanced_logistic_fit;

    #[test]
    fn the_fit_centres_between_the_classes() {
        let raw: Vec<(f64, bool)> = (0..20)
            .map(|i| (i as f64 / 20.0, i >= 10))
            .chain([(0.52, false), (0.47, true)])
            .collect();
        let (slope, centre, np, nn) = balanced_logistic_fit(&raw);
        assert!(slope > 5.0, "{slope}");
        assert!((centre - 0.5).abs() < 0.05, "{centre}");
        assert_eq!((np, nn), (11, 11));
    }
}
