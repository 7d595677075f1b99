//! Map sets: how the cost of learning grows with the map. One row per (map, learner), the
//! growth exponent of each learner fitted on a log-log scale, and the figure.

use std::time::Instant;

use polars::prelude::*;
use qpath_algorithms::{Planner, plan};

use crate::SpecOutcome;
use crate::figures::{Curve, Panel, PanelFigure};
use crate::stats::Summary;
use crate::tables::find;

/// One learner on one map of a set.
#[derive(Debug, Clone)]
pub struct ScalingRow {
    /// The map's label.
    pub instance: String,
    /// Its family.
    pub family: String,
    /// Width × height.
    pub size: (usize, usize),
    /// Free cells (the states that matter).
    pub free_cells: usize,
    /// Optimal start–goal length (A*).
    pub optimal_length: f64,
    /// Learner label.
    pub label: String,
    /// Share of seeds whose greedy path became and stayed optimal.
    pub converged: f64,
    /// Episodes to convergence over the converged seeds.
    pub episodes: Option<Summary>,
    /// Environment steps to convergence over the converged seeds.
    pub env_steps: Option<Summary>,
    /// Bytes of the learner's Q table (states × actions × 8); the dominant memory of every
    /// learner here, computed rather than measured because runs share one process.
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
        for (index, (label, _)) in spec.algorithms.iter().enumerate() {
            rows.push(ScalingRow {
                instance: set.instance.clone(),
                family: set.family.clone(),
                size: (grid.width(), grid.height()),
                free_cells: grid.n_free(),
                optimal_length: spec.mdp.optimal_length(),
                label: label.clone(),
                converged: find(&outcome.summaries, label, "converged").map_or(0.0, |s| s.mean),
                episodes: find(&outcome.summaries, label, "converged_episode").copied(),
                env_steps: find(&outcome.summaries, label, "env_steps_to_convergence").copied(),
                q_table_bytes: spec.mdp.n_states() * spec.mdp.n_actions() * 8,
                wall_s: outcome.wall_seconds[index],
            });
        }
    }
    rows
}

/// A power law `metric ≈ c · free_cells^slope`, fitted by least squares on logarithms.
#[derive(Debug, Clone, PartialEq)]
pub struct Exponent {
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

/// Growth exponents of env steps to convergence against free cells, one per learner. A map
/// enters a learner's fit only if at least half its seeds converged: where most seeds do not,
/// the converged ones are the lucky tail and their mean would bend the fit down.
pub fn growth_exponents(rows: &[ScalingRow]) -> Vec<Exponent> {
    let mut labels: Vec<&str> = Vec::new();
    for row in rows {
        if !labels.contains(&row.label.as_str()) {
            labels.push(&row.label);
        }
    }
    labels
        .into_iter()
        .filter_map(|label| {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.label == label && r.converged >= 0.5)
                .filter_map(|r| {
                    let steps = r.env_steps?.mean;
                    (steps > 0.0).then(|| ((r.free_cells as f64).ln(), steps.ln()))
                })
                .collect();
            fit(&points).map(|(slope, ci, r2)| Exponent {
                label: label.to_string(),
                points: points.len(),
                slope,
                ci,
                r2,
            })
        })
        .collect()
}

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

/// The 97.5% quantile of Student's t with `dof` degrees of freedom (two-sided 95%).
fn student_t_975(dof: usize) -> f64 {
    const TABLE: [f64; 10] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    ];
    match dof {
        1..=10 => TABLE[dof - 1],
        11..=20 => 2.2,
        21..=40 => 2.05,
        _ => 1.96,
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
        "algorithm" => rows.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "converged" => rows.iter().map(|r| r.converged).collect::<Vec<_>>(),
        "episodes_mean" => get(|r| r.episodes.map(|s| s.mean)),
        "episodes_ci95_low" => get(|r| r.episodes.map(|s| s.ci_low)),
        "episodes_ci95_high" => get(|r| r.episodes.map(|s| s.ci_high)),
        "env_steps_mean" => get(|r| r.env_steps.map(|s| s.mean)),
        "env_steps_ci95_low" => get(|r| r.env_steps.map(|s| s.ci_low)),
        "env_steps_ci95_high" => get(|r| r.env_steps.map(|s| s.ci_high)),
        "q_table_bytes" => rows.iter().map(|r| r.q_table_bytes as u64).collect::<Vec<_>>(),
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
            let spec = &o.spec;
            let grid = spec.mdp.grid();
            let started = Instant::now();
            plan(
                grid,
                grid.cell(spec.mdp.start()),
                grid.cell(spec.mdp.goal()),
                spec.mdp.config().connectivity,
                Planner::AStar,
            )?;
            Some((
                spec.set.as_ref()?.instance.clone(),
                started.elapsed().as_secs_f64(),
            ))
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

/// The exponents as a table.
pub fn exponents_frame(exponents: &[Exponent]) -> PolarsResult<DataFrame> {
    df!(
        "algorithm" => exponents.iter().map(|e| e.label.clone()).collect::<Vec<_>>(),
        "maps_in_fit" => exponents.iter().map(|e| e.points as u32).collect::<Vec<_>>(),
        "exponent" => exponents.iter().map(|e| e.slope).collect::<Vec<_>>(),
        "ci95_low" => exponents.iter().map(|e| e.ci.0).collect::<Vec<_>>(),
        "ci95_high" => exponents.iter().map(|e| e.ci.1).collect::<Vec<_>>(),
        "r2" => exponents.iter().map(|e| e.r2).collect::<Vec<_>>(),
    )
}

/// Log-log panels of episodes and env steps to convergence against free cells, one curve per
/// learner (maps where at least half the seeds converged), with the mean's bootstrap CI.
pub fn scaling_figure(title: &str, rows: &[ScalingRow]) -> PanelFigure {
    let mut labels: Vec<&str> = Vec::new();
    for row in rows {
        if !labels.contains(&row.label.as_str()) {
            labels.push(&row.label);
        }
    }
    let xs_all: Vec<f64> = rows.iter().map(|r| (r.free_cells as f64).log10()).collect();
    let x_range = xs_all
        .iter()
        .fold(None, |range: Option<(f64, f64)>, &x| {
            Some(range.map_or((x, x), |(lo, hi)| (lo.min(x), hi.max(x))))
        })
        .map(|(lo, hi)| (lo - 0.1, hi + 0.1));
    let panel = |metric: fn(&ScalingRow) -> Option<Summary>, name: &str| Panel {
        title: format!("{name} to convergence (log-log)"),
        x_label: "log10 free cells".into(),
        y_label: format!("log10 {name}"),
        curves: labels
            .iter()
            .map(|label| {
                let mine: Vec<(f64, Summary)> = rows
                    .iter()
                    .filter(|r| r.label == *label && r.converged >= 0.5)
                    .filter_map(|r| metric(r).map(|s| ((r.free_cells as f64).log10(), s)))
                    .filter(|(_, s)| s.mean > 0.0)
                    .collect();
                let log = |v: f64| v.max(1.0).log10();
                Curve {
                    label: label.to_string(),
                    xs: mine.iter().map(|p| p.0).collect(),
                    mean: mine.iter().map(|p| log(p.1.mean)).collect(),
                    low: mine.iter().map(|p| log(p.1.ci_low)).collect(),
                    high: mine.iter().map(|p| log(p.1.ci_high)).collect(),
                }
            })
            .collect(),
        reference: None,
        x_range,
    };
    PanelFigure {
        title: format!("{title} (mean over converged seeds, 95% bootstrap CI)"),
        panels: vec![
            panel(|r| r.env_steps, "env steps"),
            panel(|r| r.episodes, "episodes"),
        ],
        columns: 2,
        color_per_panel: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
