//! The object-search POMDP's constants (MODEL.md section 3), overridable per scene.

use serde::{Deserialize, Serialize};

/// Reward values, the declaring rule and the detection model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchParams {
    /// Reward for declaring the target.
    pub r_max: f64,
    /// Cost of every action that does not end the episode.
    pub r_min: f64,
    /// Reward for declaring a non-target.
    pub r_wrong: f64,
    /// Discount factor.
    pub gamma: f64,
    /// The declaring rule averages the `n_odds` smallest (or, for obstacles,
    /// largest) of an object's 8 cell log-odds.
    pub n_odds: usize,
    /// Declare threshold `C_t`: mean of the `n_odds` smallest log-odds must exceed it.
    pub c_t: f32,
    /// Obstacle threshold `C_d`: mean of the `n_odds` largest below it marks an obstacle.
    pub c_d: f32,
    /// Episode length limit (steps).
    pub max_steps: u32,
    /// Simulated detection accuracy `p_d` used inside the planner.
    pub p_detect: f32,
    /// Clamp of every cell log-odds, `[-L_max, L_max]`.
    pub l_max: f32,
    /// The planner's sensor model: a view sees an object only when it shows
    /// at least this many of its 8 cells. 1 for the oracle, which reports any
    /// sliver; the point-cloud pipeline needs more of an object to cluster
    /// and score it ([`crate::pointcloud::MIN_CELLS_SEEN`]).
    #[serde(default = "default_min_cells_seen")]
    pub min_cells_seen: u32,
    /// Which log-odds the obstacle rule averages (MODEL.md section 3).
    #[serde(default)]
    pub obstacle_rule: ObstacleRule,
    /// Whether the tree simulates each detected object's detections with
    /// that object's own detection probability (Algorithm 7 feeds it to the
    /// tree) rather than the one global `p_detect`.
    #[serde(default)]
    pub per_object_detection: bool,
}

/// Which of an object's 8 log-odds the obstacle rule compares with `C_d`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleRule {
    /// Mean of the `n_odds` largest below `C_d`: even the object's most
    /// target-like cells speak against it.
    #[default]
    Largest,
    /// The appendix's rule: mean of the `n_odds` smallest below `C_d`.
    Smallest,
}

/// [`SearchParams::min_cells_seen`] by default (the oracle's sensor) and in
/// files written before the field existed.
pub fn default_min_cells_seen() -> u32 {
    1
}

impl Default for SearchParams {
    fn default() -> Self {
        Self {
            r_max: 100_000.0,
            r_min: -20.0,
            r_wrong: -100_000.0,
            gamma: 0.95,
            n_odds: 2,
            c_t: 2.0,
            c_d: -2.0,
            max_steps: 50,
            p_detect: 0.8,
            l_max: 10.0,
            min_cells_seen: default_min_cells_seen(),
            obstacle_rule: ObstacleRule::Largest,
            per_object_detection: false,
        }
    }
}

impl SearchParams {
    /// Checks that the numbers make a well-posed problem.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=8).contains(&self.n_odds) {
            return Err(format!("n_odds must be in 1..=8, got {}", self.n_odds));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(format!("gamma must be in (0, 1], got {}", self.gamma));
        }
        if !(self.p_detect > 0.5 && self.p_detect < 1.0) {
            return Err(format!(
                "p_detect must be in (0.5, 1), got {}",
                self.p_detect
            ));
        }
        if !(self.c_d < self.c_t) {
            return Err(format!(
                "c_d ({}) must be below c_t ({})",
                self.c_d, self.c_t
            ));
        }
        if !(self.l_max > self.c_t) {
            return Err(format!(
                "l_max ({}) must exceed c_t ({})",
                self.l_max, self.c_t
            ));
        }
        if self.max_steps == 0 {
            return Err("max_steps must be positive".into());
        }
        if !(1..=8).contains(&self.min_cells_seen) {
            return Err(format!(
                "min_cells_seen must be in 1..=8 (an object has 8 cells), got {}",
                self.min_cells_seen
            ));
        }
        Ok(())
    }

    /// The obstacle rule on 8 log-odds ([`Self::obstacle_rule`]).
    pub fn is_obstacle(&self, log_odds: &[f32; 8]) -> bool {
        let smallest = self.obstacle_rule == ObstacleRule::Smallest;
        mean_extreme(log_odds, self.n_odds, smallest) < self.c_d
    }

    /// The log-odds step of one simulated detection, `log(p_d / (1 - p_d))`.
    pub fn delta(&self) -> f32 {
        logit(self.p_detect)
    }
}

/// `log(p / (1 - p))`, with `p` clamped away from 0 and 1.
pub fn logit(p: f32) -> f32 {
    let p = p.clamp(1e-4, 1.0 - 1e-4);
    (p / (1.0 - p)).ln()
}

/// The logistic function, inverse of [`logit`].
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Mean of the `n` smallest values (`smallest = true`) or `n` largest of 8 log-odds.
///
/// The declaring rule of appendix I: `n_odds` smallest for `C_t`, `n_odds`
/// largest for `C_d`. Sorting 8 floats on the stack allocates nothing.
pub fn mean_extreme(log_odds: &[f32; 8], n: usize, smallest: bool) -> f32 {
    let mut v = *log_odds;
    v.sort_unstable_by(|a, b| a.total_cmp(b));
    let n = n.clamp(1, 8);
    let sum: f32 = if smallest {
        v[..n].iter().sum()
    } else {
        v[8 - n..].iter().sum()
    };
    sum / n as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_extreme_picks_the_right_cells() {
        let lo = [3.0, -1.0, 2.0, 5.0, 0.0, 4.0, -2.0, 1.0];
        assert_eq!(mean_extreme(&lo, 2, true), -1.5);
        assert_eq!(mean_extreme(&lo, 2, false), 4.5);
        assert_eq!(mean_extreme(&lo, 8, true), 1.5);
    }

    #[test]
    fn defaults_are_valid_and_delta_matches_p_detect() {
        let p = SearchParams::default();
        assert!(p.validate().is_ok());
        assert!((p.delta() - (0.8f32 / 0.2).ln()).abs() < 1e-6);
        assert!((sigmoid(logit(0.3)) - 0.3).abs() < 1e-5);
    }

    #[test]
    fn validation_names_the_bad_value() {
        let p = SearchParams {
            n_odds: 9,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().contains("n_odds"));
        let p = SearchParams {
            c_d: 3.0,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().contains("c_d"));
    }
}
