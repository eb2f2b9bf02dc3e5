//! Running statistics for reporting returns: Welford's mean and variance and
//! a 95 % confidence interval of the mean.
//!
//! The interval is `t * sd / sqrt(n)` with Student's t quantile
//! `t_{0.975, n-1}` for `n <= 30` (a table) and the normal 1.96 above, so
//! small trial counts (the appendix's 20 trials) are not reported too tight.

/// Welford's online mean and variance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunningStats {
    n: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

/// `t_{0.975, df}` for `df = 1 ..= 30`.
const T_975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

/// The two-sided 95 % quantile used for a mean of `n` samples.
pub fn quantile_95(n: u64) -> f64 {
    match n {
        0 | 1 => f64::INFINITY,
        2..=31 => T_975[(n - 2) as usize],
        _ => 1.96,
    }
}

impl RunningStats {
    /// No samples yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one sample (Welford's update).
    pub fn push(&mut self, x: f64) {
        if self.n == 0 {
            self.min = x;
            self.max = x;
        } else {
            self.min = self.min.min(x);
            self.max = self.max.max(x);
        }
        self.n += 1;
        let delta = x - self.mean;
        self.mean += delta / self.n as f64;
        self.m2 += delta * (x - self.mean);
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Sample mean (0 when empty).
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// Unbiased sample variance (0 for fewer than two samples).
    pub fn variance(&self) -> f64 {
        if self.n < 2 {
            0.0
        } else {
            self.m2 / (self.n - 1) as f64
        }
    }

    /// Sample standard deviation.
    pub fn sd(&self) -> f64 {
        self.variance().sqrt()
    }

    /// Standard error of the mean.
    pub fn sem(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sd() / (self.n as f64).sqrt()
        }
    }

    /// Half-width of the 95 % confidence interval of the mean (t-based for
    /// `n <= 31`, normal above; infinite for fewer than two samples).
    pub fn ci95(&self) -> f64 {
        quantile_95(self.n) * self.sem()
    }

    /// Smallest sample.
    pub fn min(&self) -> f64 {
        self.min
    }

    /// Largest sample.
    pub fn max(&self) -> f64 {
        self.max
    }
}

/// The median of `xs` (sorts a copy; NaN-free input assumed; 0 when empty).
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    let mut v = xs.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welford_matches_two_pass() {
        let xs = [3.0, -1.5, 7.25, 0.0, 2.0, 10.0, -4.0];
        let mut s = RunningStats::new();
        for &x in &xs {
            s.push(x);
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        assert!((s.mean() - mean).abs() < 1e-12);
        assert!((s.variance() - var).abs() < 1e-12);
        assert_eq!(s.min(), -4.0);
        assert_eq!(s.max(), 10.0);
        // n = 7: t_{0.975,6} = 2.447
        assert!((s.ci95() - 2.447 * var.sqrt() / n.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn large_n_uses_normal_quantile() {
        assert_eq!(quantile_95(100), 1.96);
        assert_eq!(quantile_95(2), 12.706);
        assert!(quantile_95(1).is_infinite());
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
