//! The figures of a spec, built from its analysis (and, for curves, its runs): what each
//! panel shows is decided here, how it is drawn in the parent module.

use qpath_environments::Cell;

use super::{
    BarFigure, Curve, DriveFigure, DrivePanel, Legend, MatrixFigure, Panel, PanelFigure,
    PathFigure, Style, ValueFigure,
};

/// No bounds on a quantity.
const UNBOUNDED: (f64, f64) = (f64::NEG_INFINITY, f64::INFINITY);
/// A percentage.
const PERCENT: (f64, f64) = (0.0, 100.0);
/// A share.
const SHARE: (f64, f64) = (0.0, 1.0);
use crate::aggregate::{Improvement, ScoreAggregate, THRESHOLDS};
use crate::analysis::{Analysis, LearnerSummary, Spend, efficiency_budgets, runs_of, weight_sweep};
use crate::runner::RunResult;
use crate::scaling::ScalingRow;
use crate::spec::Spec;
use crate::stats::{Summary, moving_average, smoothing_window};
use crate::tables::first_seen;

/// The weight sweep: per reading of `improved-ql`, the share of seeds converged and whether the
/// objective's exact optimum reaches the goal, against log10 of the weight.
pub fn weights_figure(spec: &Spec, runs: &[RunResult], analysis: &Analysis) -> PanelFigure {
    let objectives = &analysis.objectives;
    let sweep = weight_sweep(spec);
    let converged: Vec<Curve> = sweep
        .iter()
        .map(|(reading, points)| {
            let xs = points.iter().map(|(w, _)| w.log10()).collect();
            let samples: Vec<Vec<f64>> = (0..spec.seeds.get())
                .map(|seed| {
                    points
                        .iter()
                        .map(|&(_, index)| {
                            runs.iter()
                                .find(|r| r.algorithm_index == index && r.seed_index == seed)
                                .map_or(f64::NAN, |r| {
                                    if r.converged_episode.is_some() {
                                        100.0
                                    } else {
                                        0.0
                                    }
                                })
                        })
                        .collect()
                })
                .collect();
            Curve::from_samples(reading.name(), xs, &samples)
        })
        .collect();
    let objective: Vec<Curve> = sweep
        .iter()
        .map(|(reading, points)| {
            let xs = points.iter().map(|(w, _)| w.log10()).collect();
            let reaches = points
                .iter()
                .map(|&(_, index)| {
                    if objectives[index].length().is_some() {
                        1.0
                    } else {
                        0.0
                    }
                })
                .collect();
            Curve::from_samples(reading.name(), xs, &[reaches])
        })
        .collect();
    let x_range = {
        let all: Vec<f64> = converged.iter().flat_map(|c| c.xs.clone()).collect();
        let low = all.iter().copied().fold(f64::INFINITY, f64::min);
        let high = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (low.is_finite() && high > low).then_some((low, high))
    };
    PanelFigure {
        title: format!(
            "{} ({} seeds; mean, 95% normal band)",
            spec.title, spec.seeds
        ),
        panels: vec![
            Panel {
                title: "greedy path became and stayed optimal".into(),
                x_label: "log10 of the heuristic weight w".into(),
                y_label: "% of seeds".into(),
                curves: converged,
                // Also keeps the axis from collapsing when every reading fails.
                reference: Some((100.0, "every seed".into())),
                x_range,
                bounds: PERCENT,
                y_range: None,
                style: Style::Points,
            },
            Panel {
                title: "the exact optimum of the objective reaches the goal (1 = yes)".into(),
                x_label: "log10 of the heuristic weight w".into(),
                y_label: "objective reaches the goal".into(),
                curves: objective,
                reference: Some((0.0, "never reaches the goal".into())),
                x_range,
                bounds: SHARE,
                y_range: None,
                // A yes/no quantity: a marker per weight, no line between them.
                style: Style::Points,
            },
        ],
        columns: 1,
        color_per_panel: false,
        legend: Legend::Right,
        shared_y: false,
    }
}

/// Fig. 1: steps per episode, greedy path length and greedy success, per learner.
pub fn steps_figure(spec: &Spec, runs: &[RunResult]) -> PanelFigure {
    let episodes = spec.episodes.get();
    let window = smoothing_window(episodes);
    let xs: Vec<f64> = (1..=episodes).map(|e| e as f64).collect();
    let steps: Vec<Curve> = spec
        .learners
        .iter()
        .enumerate()
        .map(|(index, learner)| {
            let samples: Vec<Vec<f64>> = runs_of(runs, index)
                .map(|r| {
                    moving_average(
                        &r.episodes
                            .iter()
                            .map(|e| e.steps as f64)
                            .collect::<Vec<_>>(),
                        window,
                    )
                })
                .collect();
            Curve::from_samples(&learner.label, xs.clone(), &samples)
        })
        .collect();
    let eval_xs: Vec<f64> = runs
        .first()
        .map(|r| r.evaluations.iter().map(|e| e.0 as f64).collect())
        .unwrap_or_default();
    // One curve per learner of `value` at every sampled greedy length.
    let sampled = |value: fn(Option<f64>) -> f64| -> Vec<Curve> {
        spec.learners
            .iter()
            .enumerate()
            .map(|(index, learner)| {
                let samples: Vec<Vec<f64>> = runs_of(runs, index)
                    .map(|r| r.evaluations.iter().map(|e| value(e.1)).collect())
                    .collect();
                Curve::from_samples(&learner.label, eval_xs.clone(), &samples)
            })
            .collect()
    };
    let lengths = sampled(|length| length.unwrap_or(f64::NAN));
    let success = sampled(|length| if length.is_some() { 100.0 } else { 0.0 });
    let seeds = spec.seeds;
    PanelFigure {
        title: format!("{} ({} seeds; mean, 95% normal band)", spec.title, seeds),
        panels: vec![
            Panel {
                title: format!("steps per training episode ({window}-episode moving average)"),
                x_label: "episode".into(),
                y_label: "steps".into(),
                curves: steps,
                reference: None,
                x_range: None,
                bounds: (0.0, spec.mdp.config().step_cap as f64),
                y_range: None,
                style: Style::Lines,
            },
            Panel {
                title: format!(
                    "greedy path length every {} episodes (runs that reach the goal)",
                    spec.eval_every
                ),
                x_label: "episode".into(),
                y_label: "path length".into(),
                curves: lengths,
                reference: Some((spec.mdp.optimal_length(), "optimal (oracle)".into())),
                x_range: None,
                // No path is shorter than the optimum; a normal band would say otherwise.
                bounds: (spec.mdp.optimal_length(), f64::INFINITY),
                y_range: None,
                style: Style::Lines,
            },
            Panel {
                title: "greedy policy reaches the goal".into(),
                x_label: "episode".into(),
                y_label: "% of seeds".into(),
                curves: success,
                reference: None,
                x_range: None,
                bounds: PERCENT,
                y_range: None,
                style: Style::Lines,
            },
        ],
        columns: 1,
        color_per_panel: false,
        legend: Legend::Right,
        shared_y: false,
    }
}

/// Fig. 2: the training-episode cost, one panel per learner.
pub fn cost_figure(spec: &Spec, runs: &[RunResult]) -> PanelFigure {
    let episodes = spec.episodes.get();
    let window = smoothing_window(episodes);
    let xs: Vec<f64> = (1..=episodes).map(|e| e as f64).collect();
    let panels = spec
        .learners
        .iter()
        .enumerate()
        .map(|(index, learner)| {
            let label = &learner.label;
            let samples: Vec<Vec<f64>> = runs_of(runs, index)
                .map(|r| {
                    moving_average(
                        &r.episodes
                            .iter()
                            .map(|e| e.discounted_return)
                            .collect::<Vec<_>>(),
                        window,
                    )
                })
                .collect();
            Panel {
                title: label.clone(),
                x_label: "episode".into(),
                y_label: format!("cost Σγ^t r ({window}-ep. avg)"),
                curves: vec![Curve::from_samples(label, xs.clone(), &samples)],
                reference: None,
                x_range: None,
                bounds: UNBOUNDED,
                y_range: None,
                style: Style::Lines,
            }
        })
        .collect::<Vec<_>>();
    let columns = if panels.len() > 3 { 2 } else { 1 };
    PanelFigure {
        title: format!(
            "{} ({} seeds; mean, 95% normal band)",
            spec.title, spec.seeds
        ),
        panels,
        columns,
        color_per_panel: true,
        // One method per panel, named by its title: no legend; one y axis, so panels compare.
        legend: Legend::Off,
        shared_y: true,
    }
}

/// Seed 0's learned values, one panel per learner: max Q(s, ·) of the recording's last snapshot
/// (its episode in the caption: the last one when `record_every` divides the episodes), with the
/// greedy path after training (as far as it gets when it fails).
pub fn values_figure(spec: &Spec, runs: &[RunResult]) -> ValueFigure {
    let grid = spec.mdp.grid();
    let panels = runs
        .iter()
        .filter(|r| r.seed_index == 0)
        .filter_map(|r| {
            let last = r.snapshots.last()?;
            let after = last.episode + 1;
            let label = match r.final_length {
                Some(l) => format!("{}, episode {after}: greedy path {l:.0}", r.label),
                None => format!("{}, episode {after}: greedy path fails", r.label),
            };
            let path = r.final_path.iter().map(|&s| grid.cell(s)).collect();
            Some((label, last.values.clone(), path))
        })
        .collect();
    ValueFigure {
        title: format!(
            "{}: seed 0's max Q(s, ·) (shaped: Q − Φ), by rank (dark lowest, bright highest)",
            spec.title
        ),
        grid: grid.clone(),
        start: grid.cell(spec.mdp.start()),
        goal: grid.cell(spec.mdp.goal()),
        panels,
    }
}

/// Seed 0's greedy path of every learner over the map, with the optimal (A*) path.
pub fn path_figure(spec: &Spec, runs: &[RunResult], analysis: &Analysis) -> PathFigure {
    let grid = spec.mdp.grid();
    let (start, goal) = (grid.cell(spec.mdp.start()), grid.cell(spec.mdp.goal()));
    let mut paths: Vec<(String, Vec<Cell>)> = runs
        .iter()
        .filter(|r| r.seed_index == 0)
        .map(|r| {
            let cells = if r.final_length.is_some() {
                r.final_path.iter().map(|&s| grid.cell(s)).collect()
            } else {
                Vec::new()
            };
            let label = match r.final_length {
                Some(l) => format!("{} ({l:.0})", r.label),
                None => r.label.clone(),
            };
            (label, cells)
        })
        .collect();
    let best = &analysis.reference;
    paths.push((
        format!("A* optimal ({:.0})", best.length),
        best.cells.clone(),
    ));
    PathFigure {
        title: format!("{}: greedy paths after training (seed 0)", spec.title),
        grid: grid.clone(),
        start,
        goal,
        paths,
    }
}

/// Fig. 3 among the movers: one panel per method, its seed-0 drive over the movers' tracks.
pub fn drive_figure(spec: &Spec, analysis: &Analysis) -> DriveFigure {
    let grid = spec.mdp.grid();
    let traffic = analysis.traffic.as_ref();
    let budget = spec.dynamic.as_ref().map_or(0, |d| d.budget);
    let tracks = traffic
        .map(|t| {
            let mut cells: Vec<Vec<Cell>> = (0..t.at(0).len())
                .map(|m| (0..=budget).map(|step| t.at(step)[m]).collect())
                .collect();
            for track in &mut cells {
                track.sort_by_key(|c| (c.y, c.x));
                track.dedup();
            }
            cells
        })
        .unwrap_or_default();
    let panels = analysis
        .drives
        .iter()
        .filter(|d| d.seed_index == 0)
        .map(|d| {
            let drive = &d.execution;
            let outcome = if drive.succeeded() {
                format!("goal in {} steps", drive.steps())
            } else if drive.reached {
                format!(
                    "goal in {} steps, {} collisions",
                    drive.steps(),
                    drive.collisions
                )
            } else {
                format!("trapped ({} collisions)", drive.collisions)
            };
            DrivePanel {
                title: format!("{}: {outcome}, {} waits", d.method, drive.waits),
                cells: drive.cells.clone(),
                collision_steps: drive
                    .cells
                    .windows(2)
                    .enumerate()
                    .filter(|(t, pair)| traffic.is_some_and(|tr| tr.collides(pair[0], pair[1], *t)))
                    .map(|(t, _)| t)
                    .collect(),
            }
        })
        .collect();
    DriveFigure {
        title: format!(
            "{}: drives among {} movers (seed 0; orange = cells the movers crossed, x = collision)",
            spec.title,
            spec.dynamic.as_ref().map_or(0, |d| d.movers.len())
        ),
        grid: grid.clone(),
        start: grid.cell(spec.mdp.start()),
        goal: grid.cell(spec.mdp.goal()),
        tracks,
        movers_at: traffic
            .map(|t| (0..=budget).map(|step| t.at(step).to_vec()).collect())
            .unwrap_or_default(),
        panels,
    }
}

/// Bars per learner: greedy success, final length and episodes to convergence.
pub fn ablation_figure(spec: &Spec, analysis: &Analysis) -> BarFigure {
    let bars = |metric: fn(&LearnerSummary) -> Option<&Summary>, scale: f64| {
        spec.learners
            .iter()
            .zip(&analysis.learners)
            .map(|(learner, summary)| match metric(summary) {
                Some(s) => (
                    learner.label.clone(),
                    s.mean * scale,
                    s.ci_low * scale,
                    s.ci_high * scale,
                ),
                None => (learner.label.clone(), f64::NAN, f64::NAN, f64::NAN),
            })
            .collect::<Vec<_>>()
    };
    BarFigure {
        title: format!(
            "{} ({} seeds, mean and 95% bootstrap CI)",
            spec.title, spec.seeds
        ),
        columns: 3,
        panels: vec![
            (
                "final greedy policy reaches goal (% of seeds)".into(),
                bars(|s| s.final_success.as_ref(), 100.0),
            ),
            (
                "final greedy path length (successful seeds)".into(),
                bars(|s| s.final_path_length.as_ref(), 1.0),
            ),
            (
                format!(
                    "episodes to convergence, restricted mean (all seeds, capped at {})",
                    spec.episodes
                ),
                spec.learners
                    .iter()
                    .zip(&analysis.learners)
                    .map(|(learner, summary)| match summary.time_to_optimal {
                        Some(t) => (
                            learner.label.clone(),
                            t.restricted_mean.0,
                            t.restricted_mean.1,
                            t.restricted_mean.2,
                        ),
                        None => (learner.label.clone(), f64::NAN, f64::NAN, f64::NAN),
                    })
                    .collect(),
            ),
        ],
    }
}

/// The IQM of the normalised score per group of maps and learner, with stratified bootstrap CIs.
pub fn iqm_figure(name: &str, scores: &[ScoreAggregate]) -> BarFigure {
    let groups = first_seen(scores.iter().map(|s| s.group.as_str()));
    BarFigure {
        title: format!(
            "{name}: IQM of the score optimal / greedy length (0 if the goal is not reached), 95% stratified bootstrap"
        ),
        panels: groups
            .iter()
            .map(|group| {
                let mine: Vec<&ScoreAggregate> =
                    scores.iter().filter(|s| s.group == *group).collect();
                (
                    format!(
                        "{group} ({} maps): IQM score",
                        mine.first().map_or(0, |s| s.maps)
                    ),
                    mine.iter()
                        .map(|s| (s.label.clone(), s.iqm.0, s.iqm.1, s.iqm.2))
                        .collect(),
                )
            })
            .collect(),
        columns: 2,
    }
}

/// One curve per learner of a map set through the `(x, (centre, low, high))` that `point` gives
/// for each of its rows (`None` leaves the row out).
fn learner_curves(
    labels: &[String],
    rows: &[ScalingRow],
    point: impl Fn(&ScalingRow) -> Option<(f64, (f64, f64, f64))>,
) -> Vec<Curve> {
    labels
        .iter()
        .enumerate()
        .map(|(learner, label)| {
            let points = rows
                .iter()
                .filter(|r| r.learner == learner)
                .filter_map(&point);
            Curve::from_bands(label, points)
        })
        .collect()
}

/// Log-log panels against free cells, one curve per learner over the maps where at least half
/// the seeds converged: the median env steps to convergence (the fitted quantity), and the
/// episodes to convergence of the converged seeds with their bootstrap CI.
pub fn scaling_figure(title: &str, labels: &[String], rows: &[ScalingRow]) -> PanelFigure {
    let x_range = rows
        .iter()
        .map(|r| (r.free_cells as f64).log10())
        .fold(None, |range: Option<(f64, f64)>, x| {
            Some(range.map_or((x, x), |(lo, hi)| (lo.min(x), hi.max(x))))
        })
        .map(|(lo, hi)| (lo - 0.1, hi + 0.1));
    // (centre, low, high) of a row, on a log10 scale.
    type Band = fn(&ScalingRow) -> Option<(f64, f64, f64)>;
    fn log(v: f64) -> f64 {
        v.max(1.0).log10()
    }
    let panel = |band: Band, title: &str, y_label: &str| Panel {
        title: title.into(),
        x_label: "log10 free cells".into(),
        y_label: y_label.into(),
        curves: learner_curves(labels, rows, |r| {
            let b = band(r).filter(|_| r.converged >= 0.5)?;
            Some(((r.free_cells as f64).log10(), b))
        }),
        reference: None,
        x_range,
        bounds: UNBOUNDED,
        y_range: None,
        style: Style::Lines,
    };
    PanelFigure {
        title: format!("{title} (maps where at least half the seeds converged)"),
        panels: vec![
            panel(
                |r| r.env_steps_median.map(|m| (log(m), log(m), log(m))),
                "median env steps to convergence, all seeds (the fitted quantity)",
                "log10 env steps",
            ),
            panel(
                |r| {
                    r.episodes
                        .map(|s| (log(s.mean), log(s.ci_low), log(s.ci_high)))
                },
                "episodes to convergence, converged seeds (mean, 95% CI)",
                "log10 episodes",
            ),
        ],
        columns: 2,
        color_per_panel: false,
        legend: Legend::Right,
        shared_y: false,
    }
}

/// One panel per group of maps (in first-seen order), one curve per learner from `curve`;
/// `axes` are the x label, the y label and the x range.
fn group_panels(
    scores: &[ScoreAggregate],
    seeds: usize,
    (x_label, y_label, x_range): (&str, &str, (f64, f64)),
    curve: impl Fn(&ScoreAggregate) -> Curve,
) -> Vec<Panel> {
    first_seen(scores.iter().map(|s| s.group.as_str()))
        .iter()
        .map(|group| {
            let mine: Vec<&ScoreAggregate> = scores.iter().filter(|s| s.group == *group).collect();
            Panel {
                title: format!(
                    "{group} ({} maps × {seeds} seeds)",
                    mine.first().map_or(0, |s| s.maps)
                ),
                x_label: x_label.into(),
                y_label: y_label.into(),
                curves: mine.iter().map(|s| curve(s)).collect(),
                reference: None,
                x_range: Some(x_range),
                bounds: SHARE,
                y_range: None,
                style: Style::Lines,
            }
        })
        .collect()
}

/// Performance profiles (Agarwal et al. 2021): per group of maps, the share of runs whose score
/// (optimal length / greedy length, 0 when the goal is not reached) exceeds each threshold τ,
/// with stratified bootstrap CIs.
pub fn profiles_figure(name: &str, seeds: usize, scores: &[ScoreAggregate]) -> PanelFigure {
    // Scores sit near 0 (the goal not reached) or near 1: up to the first τ where some profile
    // falls, every curve is flat, so the axis starts one threshold before it.
    let first_fall = (1..THRESHOLDS.len())
        .find(|&k| scores.iter().any(|s| s.profile[k].0 != s.profile[0].0))
        .unwrap_or(1);
    let axes = (
        "score threshold τ",
        "share of runs with score > τ",
        (THRESHOLDS[first_fall - 1], 1.0),
    );
    let panels = group_panels(scores, seeds, axes, |s| {
        Curve::from_bands(
            &s.label,
            THRESHOLDS.into_iter().zip(s.profile.iter().copied()),
        )
    });
    let columns = if panels.len() > 2 { 2 } else { 1 };
    PanelFigure {
        title: format!(
            "{name}: performance profiles, score = optimal / greedy length (0 if the goal is not reached), 95% stratified bootstrap"
        ),
        panels,
        columns,
        color_per_panel: false,
        legend: Legend::Right,
        shared_y: false,
    }
}

/// Sample-efficiency curves (Agarwal et al. 2021): per group of maps, the IQM score of the greedy
/// path within each budget of `spend`, with stratified bootstrap CIs, against its log10.
/// Cut at the largest budget where some learner's curve still moves, so that the interesting
/// range fills the panel.
pub fn efficiency_figure(
    name: &str,
    seeds: usize,
    scores: &[ScoreAggregate],
    spend: Spend,
) -> PanelFigure {
    let budgets: Vec<f64> = efficiency_budgets().iter().map(|b| b.log10()).collect();
    let last_change = scores
        .iter()
        .filter_map(|s| {
            spend
                .part(&s.efficiency)
                .windows(2)
                .rposition(|w| w[0].0 != w[1].0)
                .map(|k| k + 1)
        })
        .max()
        .unwrap_or(budgets.len() - 1);
    let shown = (last_change + 2).min(budgets.len());
    let x_label = format!("log10 {}", spend.label());
    let axes = (
        x_label.as_str(),
        "IQM score within the budget",
        (budgets[0], budgets[shown - 1]),
    );
    let panels = group_panels(scores, seeds, axes, |s| {
        let points = budgets
            .iter()
            .copied()
            .zip(spend.part(&s.efficiency).iter().copied());
        Curve::from_bands(&s.label, points.take(shown))
    });
    let columns = if panels.len() > 2 { 2 } else { 1 };
    PanelFigure {
        title: format!(
            "{name}: sample efficiency, IQM score within a budget of {} (95% stratified bootstrap)",
            spend.label()
        ),
        panels,
        columns,
        color_per_panel: false,
        legend: Legend::Right,
        shared_y: false,
    }
}

/// The probability-of-improvement matrix over all maps of a set (or its one group): cell (row
/// X, column Y) is P(a run of X scores higher than a run of Y), ties counted half.
pub fn improvement_figure(
    name: &str,
    labels: &[String],
    oracle_guided: &[bool],
    improvements: &[Improvement],
) -> MatrixFigure {
    let group = improvements.last().map_or("", |i| i.group.as_str());
    // Oracle-guided learners are bounds, not methods: they are not ranked.
    let kept: Vec<usize> = (0..labels.len()).filter(|&l| !oracle_guided[l]).collect();
    let n = kept.len();
    let mut cells = vec![vec![None; n]; n];
    for i in improvements.iter().filter(|i| i.group == group) {
        if let (Some(x), Some(y)) = (
            kept.iter().position(|&k| k == i.x),
            kept.iter().position(|&k| k == i.y),
        ) {
            cells[x][y] = Some(i.p);
        }
    }
    MatrixFigure {
        title: format!(
            "{name}, {group}: P(row scores higher than column), 95% stratified bootstrap CI"
        ),
        labels: kept.iter().map(|&k| labels[k].clone()).collect(),
        cells,
    }
}

/// A bay series: per learner, the converged share (95% bootstrap CI) and the restricted mean of
/// episodes to convergence (censored at the budget) against the bay's depth.
pub fn depth_figure(title: &str, labels: &[String], rows: &[ScalingRow]) -> PanelFigure {
    type Band = fn(&crate::stats::CensoredSummary) -> (f64, f64, f64);
    let depths: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.bay_depth.map(|d| d as f64))
        .collect();
    let x_max = depths.iter().copied().fold(0.0, f64::max);
    let panel = |band: Band, bounds: (f64, f64), title: &str, y_label: &str| Panel {
        title: title.into(),
        x_label: "bay depth (0 = no bay)".into(),
        y_label: y_label.into(),
        curves: learner_curves(labels, rows, |r| {
            Some((r.bay_depth? as f64, band(r.time_to_optimal.as_ref()?)))
        }),
        reference: None,
        x_range: Some((0.0, x_max.max(1.0))),
        bounds,
        y_range: None,
        // Depths are ordinal and each point is noisy: points with error bars, no trend lines.
        style: Style::Points,
    };
    PanelFigure {
        title: format!("{title} (Wilson and bootstrap 95% intervals)"),
        panels: vec![
            panel(
                |t| t.share,
                SHARE,
                "share of seeds converged (greedy path optimal to the end)",
                "share of seeds",
            ),
            panel(
                |t| t.restricted_mean,
                (0.0, f64::INFINITY),
                "episodes to convergence, restricted mean (never = the budget)",
                "episodes",
            ),
        ],
        columns: 2,
        color_per_panel: false,
        legend: Legend::Right,
        shared_y: false,
    }
}
