//! Summaries over seeds: mean, std, median, IQM and a percentile-bootstrap 95% CI of the mean;
//! times censored at a budget (Kaplan–Meier median, restricted mean); paired comparisons
//! (mean difference, probability of improvement).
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

/// Resamples of every bootstrap.
pub(crate) const RESAMPLES: usize = 2000;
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
    let iqm = iqm(&sorted);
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

/// A time to an event (e.g. episodes to convergence) over seeds, where a run in which the event
/// did not happen within the budget is censored at the budget, never dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CensoredSummary {
    /// Runs.
    pub n: usize,
    /// Runs in which the event happened.
    pub events: usize,
    /// The budget every censored run was censored at.
    pub budget: f64,
    /// Share of runs with the event, and its 95% Wilson score interval ([`wilson`]).
    pub share: (f64, f64, f64),
    /// The Kaplan–Meier median and its 95% bootstrap CI; `None` where the estimate lies beyond
    /// the budget (fewer than half the runs, or of a resample, had the event).
    pub median: (Option<f64>, Option<f64>, Option<f64>),
    /// The restricted mean up to the budget, E[min(T, budget)], and its 95% bootstrap CI.
    pub restricted_mean: (f64, f64, f64),
}

/// Summarises times censored at `budget` (`None` = no event within it). Every censored run is
/// censored at the same budget, so the Kaplan–Meier estimate of the survival function is the
/// empirical one up to the budget and its median is the ⌈n/2⌉-th smallest time, a censored run
/// counting as longer than any. CIs resample the runs (seeded percentile bootstrap, as
/// [`summarize`]). `None` when there are no runs.
pub fn summarize_censored(times: &[Option<f64>], budget: f64) -> Option<CensoredSummary> {
    let n = times.len();
    if n == 0 {
        return None;
    }
    let restricted = |sample: &[Option<f64>]| {
        sample
            .iter()
            .map(|t| t.unwrap_or(budget).min(budget))
            .sum::<f64>()
            / sample.len() as f64
    };
    // +∞ where the median lies beyond the budget, so resampled medians sort as order statistics.
    let median = |sample: &[Option<f64>]| censored_median(sample).unwrap_or(f64::INFINITY);
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(BOOTSTRAP_SEED);
    let mut means = Vec::with_capacity(RESAMPLES);
    let mut medians = Vec::with_capacity(RESAMPLES);
    let mut resample = vec![None; n];
    for _ in 0..RESAMPLES {
        for slot in resample.iter_mut() {
            *slot = times[rng.random_range(0..n)];
        }
        means.push(restricted(&resample));
        medians.push(median(&resample));
    }
    for values in [&mut means, &mut medians] {
        values.sort_by(f64::total_cmp);
    }
    let finite = |v: f64| v.is_finite().then_some(v);
    // The quantile of values that may be +∞: an order statistic, so ∞ stays ∞ (not NaN).
    let order = |sorted: &[f64], q: f64| sorted[((q * (sorted.len() - 1) as f64).round()) as usize];
    let events = times.iter().filter(|t| t.is_some()).count();
    Some(CensoredSummary {
        n,
        events,
        budget,
        share: wilson(events, n),
        median: (
            finite(median(times)),
            finite(order(&medians, 0.025)),
            finite(order(&medians, 0.975)),
        ),
        restricted_mean: (
            restricted(times),
            quantile(&means, 0.025),
            quantile(&means, 0.975),
        ),
    })
}

/// The two-sided normal quantile of the 95% level every interval of the suite uses.
pub const Z95: f64 = 1.959_963_984_540_054;

/// The share `successes / n` with its 95% Wilson score interval: `(share, low, high)`.
///
/// A share's bootstrap interval has zero width at 0/n and n/n ("0% [0, 0]"), which no reviewer
/// accepts; Wilson's interval is the inversion of the score test, never degenerate, with close
/// to nominal coverage at the small n here (0/20 gives [0, 16.1%]). It is five lines of closed
/// form, so it is written here rather than pulled in with a statistics crate.
pub fn wilson(successes: usize, n: usize) -> (f64, f64, f64) {
    if n == 0 {
        return (f64::NAN, 0.0, 1.0);
    }
    let (k, n) = (successes as f64, n as f64);
    let p = k / n;
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    // At 0/n and n/n the bound is exactly 0 or 1; clamping keeps rounding from crossing it.
    (p, (centre - half).max(0.0), (centre + half).min(1.0))
}

/// How learner X compares with learner Y on the same seeds (paired runs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// Seeds compared.
    pub n: usize,
    /// Mean over seeds of X's time minus Y's, each censored at the budget (min(T, budget)),
    /// with its 95% bootstrap CI over seeds: negative means X is sooner.
    pub difference: (f64, f64, f64),
    /// P(X is sooner than Y): the chance that a run of X beats a run of Y, ties counting half
    /// (the Mann–Whitney statistic; rliable's probability of improvement), with its 95% CI from
    /// resampling the seeds, both learners' runs of a seed together.
    pub improvement: (f64, f64, f64),
}

/// Compares paired censored times: `x[i]` and `y[i]` are the two learners' times on seed `i`
/// (`None` = not within `budget`). `None` when there are no pairs or the lengths differ.
pub fn compare_censored(x: &[Option<f64>], y: &[Option<f64>], budget: f64) -> Option<Comparison> {
    let n = x.len();
    if n == 0 || y.len() != n {
        return None;
    }
    let capped = |t: &Option<f64>| t.unwrap_or(budget).min(budget);
    let (xs, ys): (Vec<f64>, Vec<f64>) = (
        x.iter().map(capped).collect(),
        y.iter().map(capped).collect(),
    );
    let difference =
        |seeds: &[usize]| seeds.iter().map(|&i| xs[i] - ys[i]).sum::<f64>() / seeds.len() as f64;
    // X is sooner when Y's time is greater.
    let improvement = |seeds: &[usize]| {
        let pick = |times: &[f64]| seeds.iter().map(|&i| times[i]).collect::<Vec<f64>>();
        probability_greater(&pick(&ys), &pick(&xs))
    };
    let all: Vec<usize> = (0..n).collect();
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(BOOTSTRAP_SEED);
    let mut differences = Vec::with_capacity(RESAMPLES);
    let mut improvements = Vec::with_capacity(RESAMPLES);
    let mut seeds = vec![0; n];
    for _ in 0..RESAMPLES {
        for slot in seeds.iter_mut() {
            *slot = rng.random_range(0..n);
        }
        differences.push(difference(&seeds));
        improvements.push(improvement(&seeds));
    }
    differences.sort_by(f64::total_cmp);
    improvements.sort_by(f64::total_cmp);
    Some(Comparison {
        n,
        difference: (
            difference(&all),
            quantile(&differences, 0.025),
            quantile(&differences, 0.975),
        ),
        improvement: (
            improvement(&all),
            quantile(&improvements, 0.025),
            quantile(&improvements, 0.975),
        ),
    })
}

/// The interquartile mean: the mean of the middle half, dropping ⌊n/4⌋ from each end (as
/// `scipy.stats.trim_mean(x, 0.25)`, which rliable uses).
pub fn iqm(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let cut = sorted.len() / 4;
    let middle = &sorted[cut..sorted.len() - cut];
    middle.iter().sum::<f64>() / middle.len().max(1) as f64
}

/// The ⌈n/2⌉-th smallest value, `None` counting as +∞; `None` if that one is (or there are
/// none). With every censored run censored at one budget, this is the Kaplan–Meier median.
pub fn censored_median(values: &[Option<f64>]) -> Option<f64> {
    let mut sorted: Vec<f64> = values.iter().map(|v| v.unwrap_or(f64::INFINITY)).collect();
    sorted.sort_by(f64::total_cmp);
    let median = *sorted.get(sorted.len().div_ceil(2).checked_sub(1)?)?;
    median.is_finite().then_some(median)
}

/// Mann–Whitney: the chance that a value of `x` is greater than one of `y`, ties counting half.
pub fn probability_greater(x: &[f64], y: &[f64]) -> f64 {
    let mut wins = 0.0;
    for a in x {
        for b in y {
            wins += match a.total_cmp(b) {
                std::cmp::Ordering::Greater => 1.0,
                std::cmp::Ordering::Equal => 0.5,
                std::cmp::Ordering::Less => 0.0,
            };
        }
    }
    wins / (x.len() * y.len()).max(1) as f64
}

/// Linear-interpolation quantile of sorted data.
pub(crate) fn quantile(sorted: &[f64], q: f64) -> f64 {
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
    fn censored_times_are_summarised_without_dropping_the_censored() {
        // 3 of 5 converged, at 10, 20 and 40 episodes; two censored at the budget of 100.
        let times = [Some(20.0), None, Some(10.0), Some(40.0), None];
        let s = summarize_censored(&times, 100.0).unwrap();
        assert_eq!((s.n, s.events), (5, 3));
        assert_eq!(s.share.0, 0.6);
        // Kaplan–Meier median: the 3rd smallest of 10, 20, 40, ∞, ∞.
        assert_eq!(s.median.0, Some(40.0));
        // Restricted mean: (20 + 100 + 10 + 40 + 100) / 5.
        assert_eq!(s.restricted_mean.0, 54.0);
        let (low, high) = (s.restricted_mean.1, s.restricted_mean.2);
        assert!(
            (10.0..54.0).contains(&low) && (54.0..=100.0).contains(&high) && high > 54.0,
            "{low} {high}"
        );
        // The median's upper end is beyond the budget in many resamples: no finite bound.
        assert_eq!(s.median.2, None);
        assert!(s.median.1.is_some_and(|l| l >= 10.0));
        // Fewer than half converged: the median lies beyond the budget.
        let few = summarize_censored(&[Some(5.0), None, None], 100.0).unwrap();
        assert_eq!(few.median.0, None);
        assert_eq!(few.restricted_mean.0, 205.0 / 3.0);
        // All converged at one time: every statistic is that time, CIs of zero width.
        let same = summarize_censored(&[Some(7.0); 4], 100.0).unwrap();
        assert_eq!(same.median, (Some(7.0), Some(7.0), Some(7.0)));
        assert_eq!(same.share, wilson(4, 4));
        assert!(summarize_censored(&[], 1.0).is_none());
    }

    #[test]
    fn wilson_intervals_match_the_closed_form_and_are_never_degenerate() {
        // The values of the closed form, computed independently (Python, statistics.NormalDist).
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        let (p, low, high) = wilson(0, 20);
        assert_eq!((p, low), (0.0, 0.0));
        assert!(close(high, Z95 * Z95 / (20.0 + Z95 * Z95)), "{high}");
        assert!(high > 0.16 && high < 0.162);
        let (p, low, high) = wilson(11, 20);
        assert_eq!(p, 0.55);
        assert!(close(low, 0.342_085_342_450_342_4), "{low}");
        assert!(close(high, 0.741_802_141_744_375_8), "{high}");
        let (p, low, high) = wilson(20, 20);
        assert_eq!((p, high), (1.0, 1.0));
        assert!(close(low, 20.0 / (20.0 + Z95 * Z95)), "{low}");
        assert!(wilson(0, 0).0.is_nan());
    }

    #[test]
    fn the_censored_median_needs_half_the_seeds() {
        assert_eq!(
            censored_median(&[Some(3.0), None, Some(1.0), None]),
            Some(3.0)
        );
        assert_eq!(censored_median(&[Some(3.0), None, None]), None);
        assert_eq!(censored_median(&[Some(2.0)]), Some(2.0));
        assert_eq!(censored_median(&[]), None);
    }

    #[test]
    fn paired_comparisons_count_censored_runs_at_the_budget() {
        // X converges on every seed, Y on none: X is sooner in every pair.
        let x = [Some(10.0), Some(30.0), Some(20.0)];
        let y = [None, None, None];
        let c = compare_censored(&x, &y, 100.0).unwrap();
        assert_eq!(c.n, 3);
        assert_eq!(c.difference.0, -80.0);
        assert_eq!(c.improvement, (1.0, 1.0, 1.0));
        // Reversed, and against itself (every pair a tie or mirrored): 0 and 0.5.
        assert_eq!(compare_censored(&y, &x, 100.0).unwrap().improvement.0, 0.0);
        let own = compare_censored(&x, &x, 100.0).unwrap();
        assert_eq!((own.difference.0, own.improvement.0), (0.0, 0.5));
        // Pairs i, j over all seeds: X = [1, 3], Y = [2, 2] wins (1<2, 1<2) and loses twice.
        let mixed =
            compare_censored(&[Some(1.0), Some(3.0)], &[Some(2.0), Some(2.0)], 10.0).unwrap();
        assert_eq!(mixed.improvement.0, 0.5);
        assert!(compare_censored(&x, &y[..2], 100.0).is_none());
    }

    #[test]
    fn the_percentile_bootstrap_of_a_fixed_sample() {
        // Two values: a resample's mean is 0, 0.5 or 1 with probabilities 1/4, 1/2, 1/4, so the
        // 2.5% and 97.5% quantiles of 2000 resampled means are the extremes.
        let s = summarize(&[0.0, 1.0]).unwrap();
        assert_eq!((s.ci_low, s.ci_high), (0.0, 1.0));
        // IQM of 8 values drops the lowest and the highest 2.
        let iqm = summarize(&[100.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -50.0])
            .unwrap()
            .iqm;
        assert_eq!(iqm, 3.5);
    }

    #[test]
    fn moving_average_and_tail_mean() {
        assert_eq!(
            moving_average(&[2.0, 4.0, 6.0, 8.0], 2),
            vec![2.0, 3.0, 5.0, 7.0]
        );
        assert_eq!(
            tail_mean(&[5.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]),
            10.0
        );
    }
}
