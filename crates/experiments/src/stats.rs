//! Summaries over seeds: mean, std, median, IQM and a percentile-bootstrap 95% CI of the mean.
//!
//! Hand-written: the bootstrap is a dozen lines, and polars has no seeded resampling, so the CI
//! would not be reproducible through it.

use rand::{RngExt, SeedableRng};

/// A sample summarised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Sample size.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1); 0 for one value.
    pub std: f64,
    /// Median.
    pub median: f64,
    /// Interquartile mean: the mean of the middle 50% (Agarwal et al. 2021).
    pub iqm: f64,
    /// Lower end of the 95% bootstrap CI of the mean.
    pub ci_low: f64,
    /// Upper end.
    pub ci_high: f64,
}

const RESAMPLES: usize = 2000;
/// Fixed so that CIs are reproducible; the data vary, the resampling scheme does not.
const BOOTSTRAP_SEED: u64 = 0x5eed_b007;

/// Summarises `values`; `None` when empty.
pub fn summarize(values: &[f64]) -> Option<Summary> {
    if values.is_empty() {
        return None;
    }
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let std = if n > 1 {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = quantile(&sorted, 0.5);
    let (low, high) = (n / 4, n - n / 4);
    let iqm = sorted[low..high].iter().sum::<f64>() / (high - low) as f64;
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(BOOTSTRAP_SEED);
    let mut means: Vec<f64> = (0..RESAMPLES)
        .map(|_| (0..n).map(|_| values[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    Some(Summary {
        n,
        mean,
        std,
        median,
        iqm,
        ci_low: quantile(&means, 0.025),
        ci_high: quantile(&means, 0.975),
    })
}

/// Trailing moving average over `window` points.
pub fn moving_average(values: &[f64], window: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0;
    for (i, v) in values.iter().enumerate() {
        sum += v;
        if i >= window {
            sum -= values[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// The mean of the last tenth of a curve (at least one point): its final level.
pub fn tail_mean(values: &[f64]) -> f64 {
    let tail = &values[values.len() - (values.len() / 10).max(1)..];
    tail.iter().sum::<f64>() / tail.len() as f64
}

/// The moving-average window for per-episode curves: 1% of the episodes.
pub fn smoothing_window(episodes: usize) -> usize {
    (episodes / 100).max(1)
}

/// The episode from which a learning curve has settled: the first index after which its
/// `window`-point moving average stays within 10% of the curve's range of its final level (the
/// mean of the last tenth). A curve that never leaves that band settled at 0.
pub fn settled_index(values: &[f64], window: usize) -> usize {
    let smooth = moving_average(values, window);
    let level = tail_mean(&smooth);
    let (low, high) = smooth
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(*v), h.max(*v))
        });
    let band = 0.1 * (high - low);
    smooth
        .iter()
        .rposition(|v| (v - level).abs() > band)
        .map_or(0, |i| i + 1)
}

/// Linear-interpolation quantile of sorted data.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let position = q * (sorted.len() - 1) as f64;
    let (below, above) = (position.floor() as usize, position.ceil() as usize);
    sorted[below] + (sorted[above] - sorted[below]) * (position - below as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_a_known_sample() {
        let s = summarize(&[1.0, 2.0, 3.0, 4.0, 100.0]).unwrap();
        assert_eq!(s.n, 5);
        assert_eq!(s.mean, 22.0);
        assert_eq!(s.median, 3.0);
        assert_eq!(s.iqm, 3.0); // middle of 5 after dropping one from each end: 2, 3, 4
        assert!(s.ci_low < s.mean && s.mean < s.ci_high);
        assert_eq!(summarize(&[7.0]).unwrap().ci_low, 7.0);
        assert!(summarize(&[]).is_none());
    }

    #[test]
    fn moving_average_and_settling() {
        assert_eq!(
            moving_average(&[2.0, 4.0, 6.0, 8.0], 2),
            vec![2.0, 3.0, 5.0, 7.0]
        );
        // Falls from 10 to 0 at index 5 and stays: settled once the 1-point average is 0.
        let curve: Vec<f64> = (0..20).map(|i| if i < 5 { 10.0 } else { 0.0 }).collect();
        assert_eq!(settled_index(&curve, 1), 5);
        assert_eq!(settled_index(&[1.0; 10], 3), 0);
    }
}
