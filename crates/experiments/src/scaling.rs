//! Map sets: how the cost of learning grows with the map. One row per (map, learner), the
//! growth exponent of each learner fitted on a log-log scale, and the figure.

use polars::prelude::*;
use qpath_algorithms::Heuristic;

use crate::aggregate::{Improvement, ScoreAggregate, SetAggregates, THRESHOLDS};
use crate::analysis::{LearnerSummary, SpecOutcome, Spend};
use crate::stats::{CensoredSummary, Summary, censored_median};
use crate::tables::first_seen;

/// What a map set left for the report, besides its members' outcomes.
#[derive(Debug, Clone)]
pub struct SetOutcome {
    /// The set spec's name.
    pub name: String,
    /// Its title.
    pub title: String,
    /// One row per (map, learner).
    pub rows: Vec<ScalingRow>,
    /// The fitted growth exponents.
    pub exponents: Vec<Exponent>,
    /// Output files written, relative to the output folder.
    pub files: Vec<String>,
    /// Env steps per second per core over every run of the set.
    pub steps_per_second: f64,
    /// Scores aggregated over its maps: IQM, performance profiles, probability of improvement.
    pub aggregates: SetAggregates,
}

/// One learner on one map of a set.
#[derive(Debug, Clone)]
pub struct ScalingRow {
    /// The map's label.
    pub instance: String,
    /// Its family.
    pub family: String,
    /// The depth of the bay added to the map, in a bay series.
    pub bay_depth: Option<usize>,
    /// Width × height.
    pub size: (usize, usize),
    /// Free cells (the states that matter).
    pub free_cells: usize,
    /// Optimal start–goal length (A*).
    pub optimal_length: f64,
    /// Share of free cells that reach the goal by always-closer (Euclidean) moves.
    pub descends_share: f64,
    /// Whether the start is one of them: where it is not, pruning moves away from the goal
    /// (the paper's reduction) cuts the goal off, and greedy Euclidean guidance must fail.
    pub start_descends: bool,
    /// Whether the exact optimum of this learner's objective reaches the goal (`solve`).
    pub objective_reaches_goal: bool,
    /// Learner index in the spec.
    pub learner: usize,
    /// Learner label.
    pub label: String,
    /// Share of seeds whose greedy path became and stayed optimal.
    pub converged: f64,
    /// Episodes to convergence over the converged seeds.
    pub episodes: Option<Summary>,
    /// Environment steps to convergence over the converged seeds.
    pub env_steps: Option<Summary>,
    /// Episodes to convergence over every seed, censored at the budget.
    pub time_to_optimal: Option<CensoredSummary>,
    /// The median over all seeds of env steps to convergence, a seed that did not converge
    /// counting as infinitely many (the ⌈n/2⌉-th smallest): finite when at least half converged,
    /// and not biased toward the lucky seeds the way the mean over converged seeds is.
    pub env_steps_median: Option<f64>,
    /// Bytes of one Q table (states × actions × 8), computed rather than measured because the
    /// runs share one process. Double-Q keeps two such tables and Dyna-Q a model beside it.
    pub q_table_bytes: usize,
    /// Mean wall time of a run, seconds (not deterministic).
    pub wall_s: f64,
}

/// The rows of a set's member outcomes, in set order then learner order.
pub fn scaling_rows(members: &[SpecOutcome]) -> Vec<ScalingRow> {
    let mut rows = Vec::new();
    for outcome in members {
        let spec = &outcome.spec;
        let Some(set) = &spec.set else { continue };
        let grid = spec.mdp.grid();
        let descends = Heuristic::Euclidean.descends_to_goal(&spec.mdp);
        let descends_share =
            descends.iter().filter(|d| **d).count() as f64 / grid.n_free().max(1) as f64;
        let analysis = &outcome.analysis;
        for (index, (learner, summary)) in spec.learners.iter().zip(&analysis.learners).enumerate()
        {
            rows.push(ScalingRow {
                instance: set.instance.clone(),
                family: set.family.clone(),
                bay_depth: set.bay_depth,
                size: (grid.width(), grid.height()),
                free_cells: grid.n_free(),
                optimal_length: spec.mdp.optimal_length(),
                descends_share,
                start_descends: descends[spec.mdp.start()],
                objective_reaches_goal: analysis.objectives[index].length().is_some(),
                learner: index,
                label: learner.label.clone(),
                converged: LearnerSummary::share(summary.converged.as_ref()),
                episodes: summary.converged_episode,
                env_steps: summary.env_steps_to_convergence,
                time_to_optimal: summary.time_to_optimal,
                env_steps_median: censored_median(&analysis.convergence_steps[index]),
                q_table_bytes: spec.mdp.n_states() * spec.mdp.n_actions() * 8,
                wall_s: analysis.wall_seconds[index],
            });
        }
    }
    rows
}

/// A power law `metric ≈ c · free_cells^slope`, fitted by least squares on logarithms.
#[derive(Debug, Clone, PartialEq)]
pub struct Exponent {
    /// Map family.
    pub family: String,
    /// Learner index in the spec.
    pub learner: usize,
    /// Learner label.
    pub label: String,
    /// Maps in the fit.
    pub points: usize,
    /// The growth exponent.
    pub slope: f64,
    /// 95% confidence interval of the slope (Student t on the residuals); NaN for 2 points.
    pub ci: (f64, f64),
    /// Coefficient of determination of the fit.
    pub r2: f64,
}

/// Growth exponents of the median env steps to convergence against free cells, one per
/// (family, learner). A map enters a fit when at least half its seeds converged (the median is
/// then finite); a family is fitted only when its maps span at least a factor 2 in free cells,
/// since maps of about one size (a family sampled at one size) have no slope to measure.
pub fn growth_exponents(rows: &[ScalingRow]) -> Vec<Exponent> {
    let mut exponents = Vec::new();
    for family in first_seen(rows.iter().map(|r| r.family.as_str())) {
        let learners = rows.iter().map(|r| r.learner + 1).max().unwrap_or(0);
        for learner in 0..learners {
            let mine = || {
                rows.iter()
                    .filter(move |r| r.family == family && r.learner == learner)
            };
            let Some(label) = mine().next().map(|r| r.label.clone()) else {
                continue;
            };
            let points: Vec<(f64, f64)> = mine()
                .filter_map(|r| {
                    let steps = r.env_steps_median?;
                    (steps > 0.0).then(|| ((r.free_cells as f64).ln(), steps.ln()))
                })
                .collect();
            let (low, high) = points
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                    (l.min(p.0), h.max(p.0))
                });
            // An exponent from two or three maps has a CI too wide to read (or none): fit from
            // at least `MIN_FIT_MAPS` spanning a factor of two in size, or not at all.
            if high - low < std::f64::consts::LN_2 || points.len() < MIN_FIT_MAPS {
                continue;
            }
            if let Some((slope, ci, r2)) = fit(&points) {
                exponents.push(Exponent {
                    family: family.to_string(),
                    learner,
                    label,
                    points: points.len(),
                    slope,
                    ci,
                    r2,
                });
            }
        }
    }
    exponents
}

/// The fewest maps a growth exponent is fitted from.
pub const MIN_FIT_MAPS: usize = 4;

/// Least-squares slope of `y` on `x`, its 95% CI and R²; `None` below two distinct x.
fn fit(points: &[(f64, f64)]) -> Option<(f64, (f64, f64), f64)> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let (mx, my) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let syy: f64 = points.iter().map(|p| (p.1 - my).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let residual: f64 = points
        .iter()
        .map(|p| (p.1 - my - slope * (p.0 - mx)).powi(2))
        .sum();
    let r2 = if syy > 0.0 { 1.0 - residual / syy } else { 1.0 };
    let ci = match points.len() - 2 {
        0 => (f64::NAN, f64::NAN),
        dof => {
            let se = (residual / dof as f64 / sxx).sqrt();
            let t = student_t_975(dof);
            (slope - t * se, slope + t * se)
        }
    };
    Some((slope, ci, r2))
}

/// The 97.5% quantile of Student's t with `dof` degrees of freedom (two-sided 95%): the
/// standard table to 30, then the Cornish–Fisher expansion, within 1e-3 of the exact value.
fn student_t_975(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::NAN,
        1..=30 => TABLE[dof - 1],
        _ => {
            let (z, v) = (1.959_964_f64, dof as f64);
            z + (z.powi(3) + z) / (4.0 * v)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v)
        }
    }
}

/// The deterministic scaling table.
pub fn scaling_frame(rows: &[ScalingRow]) -> PolarsResult<DataFrame> {
    let get = |f: fn(&ScalingRow) -> Option<f64>| rows.iter().map(f).collect::<Vec<_>>();
    df!(
        "instance" => rows.iter().map(|r| r.instance.clone()).collect::<Vec<_>>(),
        "family" => rows.iter().map(|r| r.family.clone()).collect::<Vec<_>>(),
        "width" => rows.iter().map(|r| r.size.0 as u32).collect::<Vec<_>>(),
        "height" => rows.iter().map(|r| r.size.1 as u32).collect::<Vec<_>>(),
        "free_cells" => rows.iter().map(|r| r.free_cells as u32).collect::<Vec<_>>(),
        "optimal_length" => rows.iter().map(|r| r.optimal_length).collect::<Vec<_>>(),
        "descends_share" => rows.iter().map(|r| r.descends_share).collect::<Vec<_>>(),
        "start_descends" => rows.iter().map(|r| r.start_descends).collect::<Vec<_>>(),
        "algorithm" => rows.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "objective_reaches_goal" => rows.iter().map(|r| r.objective_reaches_goal).collect::<Vec<_>>(),
        "converged" => rows.iter().map(|r| r.converged).collect::<Vec<_>>(),
        "episodes_mean" => get(|r| r.episodes.map(|s| s.mean)),
        "episodes_ci95_low" => get(|r| r.episodes.map(|s| s.ci_low)),
        "episodes_ci95_high" => get(|r| r.episodes.map(|s| s.ci_high)),
        "env_steps_mean" => get(|r| r.env_steps.map(|s| s.mean)),
        "env_steps_ci95_low" => get(|r| r.env_steps.map(|s| s.ci_low)),
        "env_steps_ci95_high" => get(|r| r.env_steps.map(|s| s.ci_high)),
        "env_steps_median_all_seeds" => get(|r| r.env_steps_median),
        "episodes_km_median" => get(|r| r.time_to_optimal.and_then(|t| t.median.0)),
        "episodes_km_median_ci95_low" => get(|r| r.time_to_optimal.and_then(|t| t.median.1)),
        "episodes_km_median_ci95_high" => get(|r| r.time_to_optimal.and_then(|t| t.median.2)),
        "q_table_bytes" => rows.iter().map(|r| r.q_table_bytes as u64).collect::<Vec<_>>(),
    )
}

/// A bay series against the bay's depth: per depth and learner, whether the start still reaches
/// the goal by always-closer moves, whether the objective's optimum reaches it, the converged
/// share with its CI and the Kaplan–Meier median episodes to convergence.
pub fn depth_frame(rows: &[ScalingRow]) -> PolarsResult<DataFrame> {
    let rows: Vec<&ScalingRow> = rows.iter().filter(|r| r.bay_depth.is_some()).collect();
    let get = |f: fn(&ScalingRow) -> Option<f64>| rows.iter().map(|r| f(r)).collect::<Vec<_>>();
    df!(
        "bay_depth" => rows.iter().map(|r| r.bay_depth.unwrap_or(0) as u32).collect::<Vec<_>>(),
        "optimal_length" => rows.iter().map(|r| r.optimal_length).collect::<Vec<_>>(),
        "descends_share" => rows.iter().map(|r| r.descends_share).collect::<Vec<_>>(),
        "start_descends" => rows.iter().map(|r| r.start_descends).collect::<Vec<_>>(),
        "algorithm" => rows.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "objective_reaches_goal" => rows.iter().map(|r| r.objective_reaches_goal).collect::<Vec<_>>(),
        "converged_share" => get(|r| r.time_to_optimal.map(|t| t.share.0)),
        "converged_share_ci95_low" => get(|r| r.time_to_optimal.map(|t| t.share.1)),
        "converged_share_ci95_high" => get(|r| r.time_to_optimal.map(|t| t.share.2)),
        "episodes_km_median" => get(|r| r.time_to_optimal.and_then(|t| t.median.0)),
        "episodes_km_median_ci95_low" => get(|r| r.time_to_optimal.and_then(|t| t.median.1)),
        "episodes_km_median_ci95_high" => get(|r| r.time_to_optimal.and_then(|t| t.median.2)),
    )
}

/// Wall times: of the learners' runs and of one A* plan on the same map (the reference).
pub fn scaling_timing_frame(
    rows: &[ScalingRow],
    members: &[SpecOutcome],
) -> PolarsResult<DataFrame> {
    let astar_s: Vec<(String, f64)> = members
        .iter()
        .filter_map(|o| {
            let instance = o.spec.set.as_ref()?.instance.clone();
            Some((instance, o.analysis.reference_seconds))
        })
        .collect();
    df!(
        "instance" => rows.iter().map(|r| r.instance.clone()).collect::<Vec<_>>(),
        "algorithm" => rows.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "run_wall_s" => rows.iter().map(|r| r.wall_s).collect::<Vec<_>>(),
        "astar_wall_s" => rows
            .iter()
            .map(|r| astar_s.iter().find(|(i, _)| *i == r.instance).map(|(_, s)| *s))
            .collect::<Vec<_>>(),
    )
}

/// The aggregate scores per group and learner.
pub fn aggregates_frame(scores: &[ScoreAggregate]) -> PolarsResult<DataFrame> {
    let get = |f: fn(&ScoreAggregate) -> f64| scores.iter().map(f).collect::<Vec<_>>();
    df!(
        "group" => scores.iter().map(|s| s.group.clone()).collect::<Vec<_>>(),
        "algorithm" => scores.iter().map(|s| s.label.clone()).collect::<Vec<_>>(),
        "maps" => scores.iter().map(|s| s.maps as u32).collect::<Vec<_>>(),
        "runs" => scores.iter().map(|s| s.runs as u32).collect::<Vec<_>>(),
        "score_iqm" => get(|s| s.iqm.0),
        "score_iqm_ci95_low" => get(|s| s.iqm.1),
        "score_iqm_ci95_high" => get(|s| s.iqm.2),
        "score_mean" => get(|s| s.mean.0),
        "score_mean_ci95_low" => get(|s| s.mean.1),
        "score_mean_ci95_high" => get(|s| s.mean.2),
    )
}

/// The performance profiles: per group, learner and threshold τ, the share of runs scoring above τ.
pub fn profiles_frame(scores: &[ScoreAggregate]) -> PolarsResult<DataFrame> {
    let rows = || {
        scores.iter().flat_map(|s| {
            s.profile
                .iter()
                .zip(THRESHOLDS)
                .map(move |(p, t)| (s, t, *p))
        })
    };
    df!(
        "group" => rows().map(|(s, _, _)| s.group.clone()).collect::<Vec<_>>(),
        "algorithm" => rows().map(|(s, _, _)| s.label.clone()).collect::<Vec<_>>(),
        "tau" => rows().map(|(_, t, _)| t).collect::<Vec<_>>(),
        "share_above" => rows().map(|(_, _, p)| p.0).collect::<Vec<_>>(),
        "ci95_low" => rows().map(|(_, _, p)| p.1).collect::<Vec<_>>(),
        "ci95_high" => rows().map(|(_, _, p)| p.2).collect::<Vec<_>>(),
    )
}

/// The sample-efficiency curves: IQM score within each budget of env steps and of value updates,
/// per group and learner.
pub fn efficiency_frame(scores: &[ScoreAggregate]) -> PolarsResult<DataFrame> {
    let budgets = crate::analysis::efficiency_budgets();
    let mut rows = Vec::new();
    for s in scores {
        for spend in Spend::ALL {
            for (e, b) in spend.part(&s.efficiency).iter().zip(&budgets) {
                rows.push((s, spend, *b, *e));
            }
        }
    }
    let rows = || rows.iter().copied();
    df!(
        "group" => rows().map(|(s, ..)| s.group.clone()).collect::<Vec<_>>(),
        "algorithm" => rows().map(|(s, ..)| s.label.clone()).collect::<Vec<_>>(),
        "spend" => rows().map(|(_, spend, ..)| spend.name()).collect::<Vec<_>>(),
        "budget" => rows().map(|(_, _, b, _)| b.round()).collect::<Vec<_>>(),
        "iqm_score" => rows().map(|(.., e)| e.0).collect::<Vec<_>>(),
        "ci95_low" => rows().map(|(.., e)| e.1).collect::<Vec<_>>(),
        "ci95_high" => rows().map(|(.., e)| e.2).collect::<Vec<_>>(),
    )
}

/// The probability of improvement for every ordered pair of learners, per group.
pub fn improvements_frame(
    labels: &[String],
    improvements: &[Improvement],
) -> PolarsResult<DataFrame> {
    df!(
        "group" => improvements.iter().map(|i| i.group.clone()).collect::<Vec<_>>(),
        "x" => improvements.iter().map(|i| labels[i.x].clone()).collect::<Vec<_>>(),
        "y" => improvements.iter().map(|i| labels[i.y].clone()).collect::<Vec<_>>(),
        "p_x_scores_higher" => improvements.iter().map(|i| i.p.0).collect::<Vec<_>>(),
        "ci95_low" => improvements.iter().map(|i| i.p.1).collect::<Vec<_>>(),
        "ci95_high" => improvements.iter().map(|i| i.p.2).collect::<Vec<_>>(),
    )
}

/// The exponents as a table. Rounded to 9 digits: they go through `ln`, which the platform's
/// math library need not round the same way everywhere, and the last bits are noise anyway.
pub fn exponents_frame(exponents: &[Exponent]) -> PolarsResult<DataFrame> {
    let round = |v: f64| (v * 1e9).round() / 1e9;
    df!(
        "family" => exponents.iter().map(|e| e.family.clone()).collect::<Vec<_>>(),
        "algorithm" => exponents.iter().map(|e| e.label.clone()).collect::<Vec<_>>(),
        "maps_in_fit" => exponents.iter().map(|e| e.points as u32).collect::<Vec<_>>(),
        "exponent" => exponents.iter().map(|e| round(e.slope)).collect::<Vec<_>>(),
        "ci95_low" => exponents.iter().map(|e| round(e.ci.0)).collect::<Vec<_>>(),
        "ci95_high" => exponents.iter().map(|e| round(e.ci.1)).collect::<Vec<_>>(),
        "r2" => exponents.iter().map(|e| round(e.r2)).collect::<Vec<_>>(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn student_t_beyond_the_table() {
        assert!((student_t_975(31) - 2.040).abs() < 1e-3);
        assert!((student_t_975(120) - 1.980).abs() < 1e-3);
    }

    #[test]
    fn fit_recovers_a_power_law() {
        // y = 3 x^1.5 exactly: slope 1.5, R² 1, a zero-width CI.
        let points: Vec<(f64, f64)> = [10.0f64, 100.0, 1000.0, 10000.0]
            .iter()
            .map(|&x| (x.ln(), (3.0 * x.powf(1.5)).ln()))
            .collect();
        let (slope, (low, high), r2) = fit(&points).unwrap();
        assert!((slope - 1.5).abs() < 1e-12);
        assert!((r2 - 1.0).abs() < 1e-12);
        assert!((high - low).abs() < 1e-9);
        assert!(fit(&points[..1]).is_none());
        // Noise widens the interval around the slope.
        let noisy = [(0.0, 0.0), (1.0, 1.2), (2.0, 1.9), (3.0, 3.1)];
        let (slope, (low, high), r2) = fit(&noisy).unwrap();
        assert!(low < slope && slope < high && r2 < 1.0);
        assert!((slope - 1.0).abs() < 0.1, "{slope}");
    }
}
