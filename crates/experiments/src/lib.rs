//! Declarative experiment specs, the parallel runner, tables, figures, Rerun recordings and the report.
//!
//! Data flows one way: a [`spec`] file is validated into a [`Spec`] (the MDP built, the
//! learners configured); the [`runner`] trains every (algorithm, seed) job in parallel and
//! returns plain [`RunResult`]s in job order; [`produce`] turns them into [`tables`], [`figures`]
//! and a [`recording`], staged and then moved into place; [`report`] writes `REPORT.md` from the
//! outcomes of every spec. This is the only crate that knows serde, polars, plotters and rerun.

pub mod cli;
pub mod figures;
pub mod output;
pub mod recording;
pub mod report;
pub mod runner;
pub mod scaling;
pub mod shards;
pub mod spec;
pub mod stats;
pub mod tables;

use qpath_algorithms::{Planner, plan};

pub use output::OutputError;
pub use runner::{RunResult, Shard, run_seed, run_spec};
pub use spec::{Spec, SpecError, load_specs};

use figures::{
    BarFigure, Curve, DriveFigure, DrivePanel, Panel, PanelFigure, PathFigure, animate_drives,
    render,
};
use stats::moving_average;
use tables::MetricSummary;

/// What one spec's run left for the report.
#[derive(Debug, Clone)]
pub struct SpecOutcome {
    /// The validated spec.
    pub spec: Spec,
    /// Per-algorithm summaries.
    pub summaries: Vec<MetricSummary>,
    /// Output files written, relative to the output folder.
    pub files: Vec<String>,
    /// Mean env steps per second per core over the runs (throughput, not compared).
    pub steps_per_second: f64,
    /// Per-method summaries of the drives among the movers (dynamic specs only).
    pub drive_summaries: Vec<MetricSummary>,
    /// Mean wall time of a run, per algorithm in spec order (not deterministic).
    pub wall_seconds: Vec<f64>,
    /// Env steps to convergence of every seed, per algorithm in spec order; `None` for a seed
    /// that did not converge (the scaling fit needs the censored ones too).
    pub convergence_steps: Vec<Vec<Option<f64>>>,
    /// Per algorithm in spec order: the greedy path length at the exact optimum of its
    /// objective on the static map ([`qpath_algorithms::solve`]); `None` when that optimum
    /// does not reach the goal.
    pub objectives: Vec<Option<f64>>,
}

/// What a map set left for the report, besides its members' outcomes.
#[derive(Debug, Clone)]
pub struct SetOutcome {
    /// The set spec's name.
    pub name: String,
    /// Its title.
    pub title: String,
    /// One row per (map, learner).
    pub rows: Vec<scaling::ScalingRow>,
    /// The fitted growth exponents.
    pub exponents: Vec<scaling::Exponent>,
    /// Output files written, relative to the output folder.
    pub files: Vec<String>,
    /// Env steps per second per core over every run of the set.
    pub steps_per_second: f64,
}

/// Writes a map set's own outputs from its members' outcomes: the scaling table, the growth
/// exponents, their timing, and the `scaling` figure when asked for.
pub fn produce_set(
    members: &[SpecOutcome],
    staging: &mut output::Staging,
) -> Result<SetOutcome, OutputError> {
    let first = &members[0].spec;
    let name = first
        .set
        .as_ref()
        .map_or(first.file.name.clone(), |s| s.set.clone());
    let rows = scaling::scaling_rows(members);
    let exponents = scaling::growth_exponents(&rows);
    let mut files = Vec::new();
    let mut stage = |relative: String| -> Result<std::path::PathBuf, OutputError> {
        let path = staging.file(&relative)?;
        files.push(relative);
        Ok(path)
    };
    tables::write_csv(
        &mut scaling::scaling_frame(&rows)?,
        &stage(format!("tables/{name}_scaling.csv"))?,
    )?;
    tables::write_csv(
        &mut scaling::exponents_frame(&exponents)?,
        &stage(format!("tables/{name}_exponents.csv"))?,
    )?;
    tables::write_csv(
        &mut scaling::scaling_timing_frame(&rows, members)?,
        &stage(format!("tables/{name}_scaling_timing.csv"))?,
    )?;
    if first.file.outputs.figures.iter().any(|f| f == "scaling") {
        let base = stage(format!("figures/{name}_scaling.png"))?;
        stage(format!("figures/{name}_scaling.svg"))?;
        render(&scaling::scaling_figure(&first.file.title, &rows), &base)?;
    }
    let weights: f64 = members
        .iter()
        .map(|m| m.wall_seconds.iter().sum::<f64>())
        .sum();
    let steps_per_second = members
        .iter()
        .map(|m| m.steps_per_second * m.wall_seconds.iter().sum::<f64>())
        .sum::<f64>()
        / weights.max(1e-12);
    Ok(SetOutcome {
        name,
        title: first.file.title.clone(),
        rows,
        exponents,
        files,
        steps_per_second,
    })
}

/// Options for [`produce`].
#[derive(Debug, Clone, Copy, Default)]
pub struct ProduceOptions {
    /// Also stream the recording to a viewer.
    pub live: Option<LiveViewer>,
}

/// A live viewer to stream to besides the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveViewer {
    /// One already running.
    Connect,
    /// Start one.
    Spawn,
}

/// Writes the tables, figures and recording of `runs` into `staging`.
pub fn produce(
    spec: &Spec,
    runs: &[RunResult],
    staging: &mut output::Staging,
    options: ProduceOptions,
) -> Result<SpecOutcome, OutputError> {
    let name = &spec.file.name;
    let labels: Vec<String> = spec.algorithms.iter().map(|(l, _)| l.clone()).collect();
    let optimal = spec.mdp.optimal_length();
    let mut files: Vec<String> = Vec::new();
    let mut stage = |staging: &mut output::Staging,
                     relative: String|
     -> Result<std::path::PathBuf, OutputError> {
        let path = staging.file(&relative)?;
        files.push(relative);
        Ok(path)
    };
    tables::write_parquet(
        &mut tables::episodes_frame(runs)?,
        &stage(staging, format!("tables/{name}_episodes.parquet"))?,
    )?;
    tables::write_parquet(
        &mut tables::evaluations_frame(runs, optimal)?,
        &stage(staging, format!("tables/{name}_evaluations.parquet"))?,
    )?;
    tables::write_csv(
        &mut tables::runs_frame(runs, optimal)?,
        &stage(staging, format!("tables/{name}_runs.csv"))?,
    )?;
    let objectives: Vec<Option<f64>> = spec
        .algorithms
        .iter()
        .map(|(_, algorithm)| qpath_algorithms::solve(&spec.mdp, algorithm).path.length)
        .collect();
    tables::write_csv(
        &mut tables::objectives_frame(&labels, &objectives)?,
        &stage(staging, format!("tables/{name}_objectives.csv"))?,
    )?;
    tables::write_csv(
        &mut tables::timing_frame(runs)?,
        &stage(staging, format!("tables/{name}_timing.csv"))?,
    )?;
    let summaries = tables::summarize_runs(&labels, runs);
    tables::write_csv(
        &mut tables::summary_frame(&summaries)?,
        &stage(staging, format!("tables/{name}_summary.csv"))?,
    )?;
    let planner_drives = runner::run_planner_drives(spec);
    let drives = tables::drive_rows(spec, runs, &planner_drives);
    let drive_summaries = tables::summarize_drives(&drives);
    if !drives.is_empty() {
        tables::write_csv(
            &mut tables::drives_frame(&drives)?,
            &stage(staging, format!("tables/{name}_drives.csv"))?,
        )?;
        tables::write_csv(
            &mut tables::summary_frame(&drive_summaries)?,
            &stage(staging, format!("tables/{name}_drive_summary.csv"))?,
        )?;
    }
    // A map set's own figures are drawn once for the whole set, by `produce_set`.
    let own = spec
        .file
        .outputs
        .figures
        .iter()
        .filter(|k| !SET_FIGURES.contains(&k.as_str()));
    for kind in own {
        let base = stage(staging, format!("figures/{name}_{kind}.png"))?;
        stage(staging, format!("figures/{name}_{kind}.svg"))?;
        match kind.as_str() {
            "steps" => render(&steps_figure(spec, &labels, runs), &base)?,
            "weights" => render(&weights_figure(spec, runs, &objectives), &base)?,
            "cost" => render(&cost_figure(spec, &labels, runs), &base)?,
            "path" => render(&path_figure(spec, runs), &base)?,
            "dynamic" => {
                let figure = drive_figure(spec, &drives);
                render(&figure, &base)?;
                // The same drives, step by step, as a GIF to share (README, slides).
                animate_drives(
                    &figure,
                    &stage(staging, format!("figures/{name}_drive.gif"))?,
                )?;
            }

            _ => render(&ablation_figure(spec, &summaries), &base)?,
        }
    }
    if spec.file.outputs.recording {
        let path = stage(staging, format!("recordings/{name}.rrd"))?;
        recording::record(spec, runs, &drives, recording::Sink::File(&path))?;
        match options.live {
            Some(LiveViewer::Connect) => {
                recording::record(spec, runs, &drives, recording::Sink::Connect)?
            }
            Some(LiveViewer::Spawn) => {
                recording::record(spec, runs, &drives, recording::Sink::Spawn)?
            }
            None => {}
        }
    }
    let total_steps: f64 = runs.iter().map(|r| r.env_steps as f64).sum();
    let total_seconds: f64 = runs.iter().map(|r| r.wall_s).sum();
    Ok(SpecOutcome {
        spec: spec.clone(),
        objectives,
        summaries,
        files,
        steps_per_second: total_steps / total_seconds.max(1e-12),
        drive_summaries,
        convergence_steps: (0..spec.algorithms.len())
            .map(|a| {
                runs_of_index(runs, a)
                    .map(RunResult::env_steps_to_convergence)
                    .collect()
            })
            .collect(),
        wall_seconds: (0..spec.algorithms.len())
            .map(|a| {
                let times: Vec<f64> = runs_of_index(runs, a).map(|r| r.wall_s).collect();
                times.iter().sum::<f64>() / times.len().max(1) as f64
            })
            .collect(),
    })
}

/// Figures drawn for a whole map set rather than per map.
const SET_FIGURES: [&str; 1] = ["scaling"];

fn runs_of_index(runs: &[RunResult], algorithm: usize) -> impl Iterator<Item = &RunResult> {
    runs.iter().filter(move |r| r.algorithm_index == algorithm)
}

fn runs_of<'a>(runs: &'a [RunResult], label: &'a str) -> impl Iterator<Item = &'a RunResult> + 'a {
    runs.iter().filter(move |r| r.label == label)
}

/// The `improved-ql` learners of a weight sweep, grouped by reading (in spec order), each with its
/// `(weight, algorithm index)` points sorted by weight. Shared by the figure and the report.
pub(crate) fn weight_sweep(
    spec: &Spec,
) -> Vec<(qpath_algorithms::HeuristicUse, Vec<(f64, usize)>)> {
    let mut sweep: Vec<(qpath_algorithms::HeuristicUse, Vec<(f64, usize)>)> = Vec::new();
    for (index, (_, algorithm)) in spec.algorithms.iter().enumerate() {
        if let qpath_algorithms::Variant::Improved(c) = algorithm.variant {
            match sweep
                .iter_mut()
                .find(|(reading, _)| *reading == c.heuristic_use)
            {
                Some((_, points)) => points.push((c.weight, index)),
                None => sweep.push((c.heuristic_use, vec![(c.weight, index)])),
            }
        }
    }
    for (_, points) in &mut sweep {
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    sweep
}

/// The weight sweep: per reading of `improved-ql`, the share of seeds converged and whether the
/// objective's exact optimum reaches the goal, against log10 of the weight.
fn weights_figure(spec: &Spec, runs: &[RunResult], objectives: &[Option<f64>]) -> PanelFigure {
    let sweep = weight_sweep(spec);
    let converged: Vec<Curve> = sweep
        .iter()
        .map(|(reading, points)| {
            let xs = points.iter().map(|(w, _)| w.log10()).collect();
            let samples: Vec<Vec<f64>> = (0..spec.file.seeds)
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
                    if objectives[index].is_some() {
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
            "{} ({} seeds, mean and 95% CI)",
            spec.file.title, spec.file.seeds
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
            },
            Panel {
                title: "the exact optimum of the objective reaches the goal (1 = yes)".into(),
                x_label: "log10 of the heuristic weight w".into(),
                y_label: "objective reaches the goal".into(),
                curves: objective,
                reference: Some((0.0, "never reaches the goal".into())),
                x_range,
            },
        ],
        columns: 1,
        color_per_panel: false,
    }
}

fn steps_figure(spec: &Spec, labels: &[String], runs: &[RunResult]) -> PanelFigure {
    let episodes = spec.file.episodes;
    let window = stats::smoothing_window(episodes);
    let xs: Vec<f64> = (1..=episodes).map(|e| e as f64).collect();
    let steps: Vec<Curve> = labels
        .iter()
        .map(|label| {
            let samples: Vec<Vec<f64>> = runs_of(runs, label)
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
            Curve::from_samples(label, xs.clone(), &samples)
        })
        .collect();
    let eval_xs: Vec<f64> = runs
        .first()
        .map(|r| r.evaluations.iter().map(|e| e.0 as f64).collect())
        .unwrap_or_default();
    let lengths: Vec<Curve> = labels
        .iter()
        .map(|label| {
            let samples: Vec<Vec<f64>> = runs_of(runs, label)
                .map(|r| {
                    r.evaluations
                        .iter()
                        .map(|e| e.1.unwrap_or(f64::NAN))
                        .collect()
                })
                .collect();
            Curve::from_samples(label, eval_xs.clone(), &samples)
        })
        .collect();
    let success: Vec<Curve> = labels
        .iter()
        .map(|label| {
            let samples: Vec<Vec<f64>> = runs_of(runs, label)
                .map(|r| {
                    r.evaluations
                        .iter()
                        .map(|e| if e.1.is_some() { 100.0 } else { 0.0 })
                        .collect()
                })
                .collect();
            Curve::from_samples(label, eval_xs.clone(), &samples)
        })
        .collect();
    let seeds = spec.file.seeds;
    PanelFigure {
        title: format!("{} ({} seeds, mean and 95% CI)", spec.file.title, seeds),
        panels: vec![
            Panel {
                title: format!("steps per training episode ({window}-episode moving average)"),
                x_label: "episode".into(),
                y_label: "steps".into(),
                curves: steps,
                reference: None,
                x_range: None,
            },
            Panel {
                title: format!(
                    "greedy path length every {} episodes (runs that reach the goal)",
                    spec.file.eval_every
                ),
                x_label: "episode".into(),
                y_label: "path length".into(),
                curves: lengths,
                reference: Some((spec.mdp.optimal_length(), "optimal (oracle)".into())),
                x_range: None,
            },
            Panel {
                title: "greedy policy reaches the goal".into(),
                x_label: "episode".into(),
                y_label: "% of seeds".into(),
                curves: success,
                reference: None,
                x_range: None,
            },
        ],
        columns: 1,
        color_per_panel: false,
    }
}

fn cost_figure(spec: &Spec, labels: &[String], runs: &[RunResult]) -> PanelFigure {
    let episodes = spec.file.episodes;
    let window = stats::smoothing_window(episodes);
    let xs: Vec<f64> = (1..=episodes).map(|e| e as f64).collect();
    let panels = labels
        .iter()
        .map(|label| {
            let samples: Vec<Vec<f64>> = runs_of(runs, label)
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
            }
        })
        .collect::<Vec<_>>();
    let columns = if panels.len() > 3 { 2 } else { 1 };
    PanelFigure {
        title: format!(
            "{} ({} seeds, mean and 95% CI)",
            spec.file.title, spec.file.seeds
        ),
        panels,
        columns,
        color_per_panel: true,
    }
}

fn path_figure(spec: &Spec, runs: &[RunResult]) -> PathFigure {
    let grid = spec.mdp.grid();
    let (start, goal) = (grid.cell(spec.mdp.start()), grid.cell(spec.mdp.goal()));
    let mut paths: Vec<(String, Vec<qpath_environments::Cell>)> = runs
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
    if let Some(best) = plan(
        grid,
        start,
        goal,
        spec.mdp.config().connectivity,
        Planner::AStar,
    ) {
        paths.push((format!("A* optimal ({:.0})", best.length), best.cells));
    }
    PathFigure {
        title: format!("{}: greedy paths after training (seed 0)", spec.file.title),
        grid: grid.clone(),
        start,
        goal,
        paths,
    }
}

/// Fig. 3 among the movers: one panel per method, its seed-0 drive over the movers' tracks.
fn drive_figure(spec: &Spec, drives: &[tables::DriveRow<'_>]) -> DriveFigure {
    let grid = spec.mdp.grid();
    let traffic = spec.traffic(0);
    let budget = spec.dynamic.as_ref().map_or(0, |d| d.budget);
    let tracks = traffic
        .as_ref()
        .map(|t| {
            let mut cells: Vec<Vec<qpath_environments::Cell>> = (0..t.at(0).len())
                .map(|m| (0..=budget).map(|step| t.at(step)[m]).collect())
                .collect();
            for track in &mut cells {
                track.sort_by_key(|c| (c.y, c.x));
                track.dedup();
            }
            cells
        })
        .unwrap_or_default();
    let panels = drives
        .iter()
        .filter(|d| d.seed_index == 0)
        .map(|d| {
            let outcome = if d.drive.succeeded() {
                format!("goal in {} steps", d.drive.steps())
            } else if d.drive.reached {
                format!(
                    "goal in {} steps, {} collisions",
                    d.drive.steps(),
                    d.drive.collisions
                )
            } else {
                format!("trapped ({} collisions)", d.drive.collisions)
            };
            DrivePanel {
                title: format!("{}: {outcome}, {} waits", d.method, d.drive.waits),
                cells: d.drive.cells.clone(),
                collision_steps: d
                    .drive
                    .cells
                    .windows(2)
                    .enumerate()
                    .filter(|(t, pair)| {
                        traffic
                            .as_ref()
                            .is_some_and(|tr| tr.collides(pair[0], pair[1], *t))
                    })
                    .map(|(t, _)| t)
                    .collect(),
            }
        })
        .collect();
    DriveFigure {
        title: format!(
            "{}: drives among {} movers (seed 0; orange = cells the movers crossed, x = collision)",
            spec.file.title,
            spec.dynamic.as_ref().map_or(0, |d| d.movers.len())
        ),
        grid: grid.clone(),
        start: grid.cell(spec.mdp.start()),
        goal: grid.cell(spec.mdp.goal()),
        tracks,
        movers_at: traffic
            .as_ref()
            .map(|t| (0..=budget).map(|step| t.at(step).to_vec()).collect())
            .unwrap_or_default(),
        panels,
    }
}

fn ablation_figure(spec: &Spec, summaries: &[MetricSummary]) -> BarFigure {
    let bars = |metric: &str, scale: f64| {
        spec.algorithms
            .iter()
            .map(|(label, _)| match tables::find(summaries, label, metric) {
                Some(s) => (
                    label.clone(),
                    s.mean * scale,
                    s.ci_low * scale,
                    s.ci_high * scale,
                ),
                None => (label.clone(), f64::NAN, f64::NAN, f64::NAN),
            })
            .collect::<Vec<_>>()
    };
    BarFigure {
        title: format!(
            "{} ({} seeds, mean and 95% bootstrap CI)",
            spec.file.title, spec.file.seeds
        ),
        panels: vec![
            (
                "final greedy policy reaches goal (% of seeds)".into(),
                bars("final_success", 100.0),
            ),
            (
                "final greedy path length (successful seeds)".into(),
                bars("final_path_length", 1.0),
            ),
            (
                "episodes to convergence (converged seeds)".into(),
                bars("converged_episode", 1.0),
            ),
        ],
    }
}
