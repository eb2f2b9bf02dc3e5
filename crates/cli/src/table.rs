//! The experiment tables: one row per scene, one column per planner, each
//! cell the paper's triple `mean return ± 95% CI | mean steps ± 95% CI |
//! success %`, with 95% CI = 1.96 * sd / sqrt(n) (as the brief and the paper
//! state it; `pomdp::stats::RunningStats::ci95` would use Student's t).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use pomdp::RunningStats;

use crate::trials::TrialRow;

/// Planners in the paper's column order; unknown names follow alphabetically.
const PLANNER_ORDER: [&str; 4] = ["gpomcp_m", "gpomcp_b", "pomcp_f", "pomcp"];

/// A sort key that orders `objects_2` before `objects_10`.
pub fn natural_key(s: &str) -> (String, u64, String) {
    let digits = s.len() - s.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    let (head, num) = s.split_at(s.len() - digits);
    (head.to_string(), num.parse().unwrap_or(0), s.to_string())
}

fn planner_key(p: &str) -> (usize, String) {
    (
        PLANNER_ORDER
            .iter()
            .position(|q| *q == p)
            .unwrap_or(PLANNER_ORDER.len()),
        p.to_string(),
    )
}

/// The statistics of one (scene, planner) cell.
#[derive(Clone, Debug, Default)]
pub struct Cell {
    pub ret: RunningStats,
    pub steps: RunningStats,
    pub successes: u64,
    /// Trials left out because they stopped on an error.
    pub errors: u64,
    pub planning_ms: f64,
    pub sims: f64,
    pub n_plan_steps: u64,
    pub hashes: Vec<String>,
}

impl Cell {
    pub fn n(&self) -> u64 {
        self.ret.count()
    }

    pub fn success_pct(&self) -> f64 {
        if self.n() == 0 {
            0.0
        } else {
            100.0 * self.successes as f64 / self.n() as f64
        }
    }

    pub fn planning_ms_per_step(&self) -> f64 {
        if self.n_plan_steps == 0 {
            0.0
        } else {
            self.planning_ms / self.n_plan_steps as f64
        }
    }

    pub fn sims_per_step(&self) -> f64 {
        if self.n_plan_steps == 0 {
            0.0
        } else {
            self.sims / self.n_plan_steps as f64
        }
    }
}

/// Half-width of the 95% interval of the mean: 1.96 * sd / sqrt(n) (0 for n < 2).
pub fn ci95(s: &RunningStats) -> f64 {
    if s.count() < 2 {
        0.0
    } else {
        1.96 * s.sd() / (s.count() as f64).sqrt()
    }
}

pub struct Tables {
    pub scenes: Vec<String>,
    pub planners: Vec<String>,
    pub cells: BTreeMap<(String, String), Cell>,
    pub budgets: Vec<String>,
}

impl Tables {
    pub fn from_rows(rows: &[TrialRow]) -> Self {
        let mut cells: BTreeMap<(String, String), Cell> = BTreeMap::new();
        let mut budgets: Vec<String> = Vec::new();
        for r in rows {
            let c = cells
                .entry((r.scene.clone(), r.planner.clone()))
                .or_default();
            if !c.hashes.contains(&r.config_hash) {
                c.hashes.push(r.config_hash.clone());
            }
            let b = match r.time_ms {
                Some(t) => format!("{t} ms per step"),
                None => format!("{} sims per step", r.sims),
            };
            let b = format!(
                "{b}, {} particles, n_odds {}, grid {} m, {} perception (min cells seen {})",
                r.particles, r.n_odds, r.grid_resolution, r.perception, r.min_cells_seen
            );
            if !budgets.contains(&b) {
                budgets.push(b);
            }
            if r.error.is_some() {
                c.errors += 1;
                continue;
            }
            c.ret.push(r.discounted_return);
            c.steps.push(r.steps as f64);
            c.successes += r.success as u64;
            c.planning_ms += r.step_planning_ms.iter().sum::<f64>();
            c.sims += r.step_sims.iter().map(|&s| s as f64).sum::<f64>();
            c.n_plan_steps += r.step_planning_ms.len() as u64;
        }
        let mut scenes: Vec<String> = cells.keys().map(|k| k.0.clone()).collect();
        scenes.sort_by_key(|s| natural_key(s));
        scenes.dedup();
        let mut planners: Vec<String> = cells.keys().map(|k| k.1.clone()).collect();
        planners.sort_by_key(|p| planner_key(p));
        planners.dedup();
        Self {
            scenes,
            planners,
            cells,
            budgets,
        }
    }

    fn cell(&self, s: &str, p: &str) -> Option<&Cell> {
        self.cells.get(&(s.to_string(), p.to_string()))
    }

    /// The triple of one cell, for Markdown (`|` escaped).
    fn triple(c: Option<&Cell>) -> String {
        match c {
            None => "-".into(),
            Some(c) if c.n() == 0 => format!("no valid trials ({} errors)", c.errors),
            Some(c) => format!(
                "{:.1} ± {:.1} \\| {:.2} ± {:.2} \\| {:.0}%",
                c.ret.mean(),
                ci95(&c.ret),
                c.steps.mean(),
                ci95(&c.steps),
                c.success_pct()
            ),
        }
    }

    pub fn markdown(&self, title: &str) -> String {
        let mut m = String::new();
        let _ = writeln!(m, "# Experiment `{title}`\n");
        for b in &self.budgets {
            let _ = writeln!(m, "- {b}");
        }
        let _ = writeln!(
            m,
            "\nEach cell: mean discounted return ± 95% CI | mean steps ± 95% CI | success rate within the step limit; 95% CI = 1.96 sd / sqrt(n); trials that stopped on an error are left out (counted below).\n"
        );
        let header = |m: &mut String| {
            let _ = write!(m, "| scene |");
            for p in &self.planners {
                let _ = write!(m, " {p} |");
            }
            let _ = write!(m, "\n|---|");
            for _ in &self.planners {
                let _ = write!(m, "---|");
            }
            m.push('\n');
        };
        header(&mut m);
        for s in &self.scenes {
            let _ = write!(m, "| {s} |");
            for p in &self.planners {
                let _ = write!(m, " {} |", Self::triple(self.cell(s, p)));
            }
            m.push('\n');
        }
        let _ = writeln!(
            m,
            "\nMean planning time per step (ms) and simulations per step:\n"
        );
        header(&mut m);
        for s in &self.scenes {
            let _ = write!(m, "| {s} |");
            for p in &self.planners {
                match self.cell(s, p) {
                    Some(c) if c.n_plan_steps > 0 => {
                        let _ = write!(
                            m,
                            " {:.1} ms, {:.0} sims |",
                            c.planning_ms_per_step(),
                            c.sims_per_step()
                        );
                    }
                    _ => m.push_str(" - |"),
                }
            }
            m.push('\n');
        }
        let _ = writeln!(m, "\nTrials per cell (n valid / errors):\n");
        header(&mut m);
        for s in &self.scenes {
            let _ = write!(m, "| {s} |");
            for p in &self.planners {
                match self.cell(s, p) {
                    Some(c) => {
                        let mixed = if c.hashes.len() > 1 {
                            " (mixed configurations!)"
                        } else {
                            ""
                        };
                        let _ = write!(m, " {} / {}{mixed} |", c.n(), c.errors);
                    }
                    None => m.push_str(" - |"),
                }
            }
            m.push('\n');
        }
        m
    }

    /// One row per scene; per planner: n, errors, return mean and CI, steps mean and CI, success %, ms and sims per step.
    pub fn csv(&self) -> String {
        const FIELDS: [&str; 9] = [
            "n",
            "errors",
            "return_mean",
            "return_ci95",
            "steps_mean",
            "steps_ci95",
            "success_pct",
            "planning_ms_per_step",
            "sims_per_step",
        ];
        let mut out = String::from("scene");
        for p in &self.planners {
            for f in FIELDS {
                let _ = write!(out, ",{}_{f}", csv_field(p));
            }
        }
        out.push('\n');
        for s in &self.scenes {
            out.push_str(&csv_field(s));
            for p in &self.planners {
                match self.cell(s, p) {
                    Some(c) if c.n() > 0 => {
                        let _ = write!(
                            out,
                            ",{},{},{:.3},{:.3},{:.3},{:.3},{:.1},{:.3},{:.1}",
                            c.n(),
                            c.errors,
                            c.ret.mean(),
                            ci95(&c.ret),
                            c.steps.mean(),
                            ci95(&c.steps),
                            c.success_pct(),
                            c.planning_ms_per_step(),
                            c.sims_per_step()
                        );
                    }
                    Some(c) => {
                        let _ = write!(out, ",0,{},,,,,,,", c.errors);
                    }
                    None => out.push_str(",,,,,,,,,"),
                }
            }
            out.push('\n');
        }
        out
    }
}

/// Quotes a CSV field when it needs it.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_and_ci() {
        let mut v = vec!["objects_10", "objects_2", "hidden_1"];
        v.sort_by_key(|s| natural_key(s));
        assert_eq!(v, ["hidden_1", "objects_2", "objects_10"]);
        let mut s = RunningStats::new();
        for x in [1.0, 3.0] {
            s.push(x);
        }
        // sd = sqrt(2), n = 2: 1.96 * sqrt(2) / sqrt(2) = 1.96
        assert!((ci95(&s) - 1.96).abs() < 1e-12);
    }
}
