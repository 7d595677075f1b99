//! Tables: per-episode and per-evaluation rows to Parquet, per-run rows and summaries to CSV.

use std::path::Path;

use polars::prelude::*;

use qpath_algorithms::Execution;

use crate::OutputError;
use crate::runner::{PlannerDrive, RunResult};
use crate::spec::Spec;
use crate::stats::{Summary, settled_index, smoothing_window, summarize, tail_mean};

/// The per-algorithm summary over seeds of one metric.
#[derive(Debug, Clone)]
pub struct MetricSummary {
    /// Algorithm label.
    pub label: String,
    /// Metric name.
    pub metric: &'static str,
    /// The summary, `None` when no run has a value (e.g. none converged).
    pub summary: Option<Summary>,
}

/// Summaries of the headline metrics for each algorithm, in spec order.
pub fn summarize_runs(labels: &[String], runs: &[RunResult]) -> Vec<MetricSummary> {
    let mut rows = Vec::new();
    for label in labels {
        let mine: Vec<&RunResult> = runs.iter().filter(|r| &r.label == label).collect();
        let metric = |metric: &'static str, values: Vec<f64>| MetricSummary {
            label: label.clone(),
            metric,
            summary: summarize(&values),
        };
        rows.push(metric(
            "final_path_length",
            mine.iter().filter_map(|r| r.final_length).collect(),
        ));
        rows.push(metric(
            "final_success",
            mine.iter()
                .map(|r| f64::from(u8::from(r.final_length.is_some())))
                .collect(),
        ));
        rows.push(metric(
            "converged_episode",
            mine.iter()
                .filter_map(|r| r.converged_episode.map(|e| e as f64))
                .collect(),
        ));
        rows.push(metric(
            "env_steps_to_convergence",
            mine.iter()
                .filter_map(|r| r.env_steps_to_convergence())
                .collect(),
        ));
        rows.push(metric(
            "converged",
            mine.iter()
                .map(|r| f64::from(u8::from(r.converged_episode.is_some())))
                .collect(),
        ));
        rows.push(metric(
            "training_success_rate",
            mine.iter()
                .map(|r| {
                    r.episodes.iter().filter(|e| e.reached_goal).count() as f64
                        / r.episodes.len() as f64
                })
                .collect(),
        ));
        rows.push(metric(
            "collisions_per_episode",
            mine.iter()
                .map(|r| {
                    r.episodes.iter().map(|e| e.collisions).sum::<usize>() as f64
                        / r.episodes.len() as f64
                })
                .collect(),
        ));
        let costs = || {
            mine.iter().map(|r| {
                r.episodes
                    .iter()
                    .map(|e| e.discounted_return)
                    .collect::<Vec<f64>>()
            })
        };
        rows.push(metric(
            "cost_settled_episode",
            costs()
                .map(|c| settled_index(&c, smoothing_window(c.len())) as f64)
                .collect(),
        ));
        rows.push(metric(
            "final_cost",
            costs().map(|c| tail_mean(&c)).collect(),
        ));
        rows.push(metric(
            "env_steps",
            mine.iter().map(|r| r.env_steps as f64).collect(),
        ));
    }
    rows
}

/// One drive among the movers, of a learner's greedy policy or of a planner baseline.
#[derive(Debug, Clone, Copy)]
pub struct DriveRow<'a> {
    /// The learner's label, or the planner's name.
    pub method: &'a str,
    /// `static` (trained on the static map), `online` (trained among the movers) or `planner`.
    pub trained: &'static str,
    /// 0-based seed index (which traffic it met).
    pub seed_index: usize,
    /// What happened.
    pub drive: &'a Execution,
}

/// Every drive of a dynamic spec, learners in spec order then planners; empty when static.
pub fn drive_rows<'a>(
    spec: &Spec,
    runs: &'a [RunResult],
    planners: &'a [PlannerDrive],
) -> Vec<DriveRow<'a>> {
    let learned = runs.iter().filter_map(|r| {
        r.drive.as_ref().map(|drive| DriveRow {
            method: &r.label,
            trained: if spec.online(r.algorithm_index) {
                "online"
            } else {
                "static"
            },
            seed_index: r.seed_index,
            drive,
        })
    });
    let planned = planners.iter().map(|p| DriveRow {
        method: p.planner.name(),
        trained: "planner",
        seed_index: p.seed_index,
        drive: &p.drive,
    });
    learned.chain(planned).collect()
}

/// The distinct names of `names`, in the order they first appear.
pub fn first_seen<'a>(names: impl IntoIterator<Item = &'a str>) -> Vec<&'a str> {
    let mut seen: Vec<&str> = Vec::new();
    for name in names {
        if !seen.contains(&name) {
            seen.push(name);
        }
    }
    seen
}

/// Per-method summaries of the drives: success (goal reached with no collision), goal reached
/// within the budget, collisions, waits, and time and distance to the goal (drives that got there).
pub fn summarize_drives(rows: &[DriveRow<'_>]) -> Vec<MetricSummary> {
    let mut summaries = Vec::new();
    for method in first_seen(rows.iter().map(|r| r.method)) {
        let mine: Vec<&Execution> = rows
            .iter()
            .filter(|r| r.method == method)
            .map(|r| r.drive)
            .collect();
        let metric = |metric: &'static str, values: Vec<f64>| MetricSummary {
            label: method.to_string(),
            metric,
            summary: summarize(&values),
        };
        let flag =
            |f: fn(&Execution) -> bool| mine.iter().map(|d| f64::from(u8::from(f(d)))).collect();
        let count = |f: fn(&Execution) -> usize| mine.iter().map(|d| f(d) as f64).collect();
        let reached =
            |f: fn(&Execution) -> f64| mine.iter().filter(|d| d.reached).map(|d| f(d)).collect();
        summaries.push(metric("drive_success", flag(Execution::succeeded)));
        summaries.push(metric("drive_reached", flag(|d| d.reached)));
        summaries.push(metric("drive_collisions", count(|d| d.collisions)));
        summaries.push(metric("drive_waits", count(|d| d.waits)));
        summaries.push(metric("drive_steps", reached(|d| d.steps() as f64)));
        summaries.push(metric("drive_length", reached(|d| d.length)));
    }
    summaries
}

/// One row per drive.
pub fn drives_frame(rows: &[DriveRow<'_>]) -> PolarsResult<DataFrame> {
    df!(
        "method" => rows.iter().map(|r| r.method.to_string()).collect::<Vec<_>>(),
        "trained" => rows.iter().map(|r| r.trained.to_string()).collect::<Vec<_>>(),
        "seed_index" => rows.iter().map(|r| r.seed_index as u32).collect::<Vec<_>>(),
        "success" => rows.iter().map(|r| r.drive.succeeded()).collect::<Vec<_>>(),
        "reached" => rows.iter().map(|r| r.drive.reached).collect::<Vec<_>>(),
        "collisions" => rows.iter().map(|r| r.drive.collisions as u32).collect::<Vec<_>>(),
        "waits" => rows.iter().map(|r| r.drive.waits as u32).collect::<Vec<_>>(),
        "steps" => rows.iter().map(|r| r.drive.steps() as u32).collect::<Vec<_>>(),
        "length" => rows.iter().map(|r| r.drive.length).collect::<Vec<_>>(),
    )
}

/// The value of one metric's summary, for the report.
pub fn find<'a>(rows: &'a [MetricSummary], label: &str, metric: &str) -> Option<&'a Summary> {
    rows.iter()
        .find(|r| r.label == label && r.metric == metric)
        .and_then(|r| r.summary.as_ref())
}

/// One row per (run, episode).
pub fn episodes_frame(runs: &[RunResult]) -> PolarsResult<DataFrame> {
    let rows = || {
        runs.iter()
            .flat_map(|r| r.episodes.iter().enumerate().map(move |(i, e)| (r, i, e)))
    };
    df!(
        "algorithm" => rows().map(|(r, _, _)| r.label.clone()).collect::<Vec<_>>(),
        "seed_index" => rows().map(|(r, _, _)| r.seed_index as u32).collect::<Vec<_>>(),
        "episode" => rows().map(|(_, i, _)| i as u32).collect::<Vec<_>>(),
        "steps" => rows().map(|(_, _, e)| e.steps as u32).collect::<Vec<_>>(),
        "total_reward" => rows().map(|(_, _, e)| e.total_reward).collect::<Vec<_>>(),
        "discounted_return" => rows().map(|(_, _, e)| e.discounted_return).collect::<Vec<_>>(),
        "reached_goal" => rows().map(|(_, _, e)| e.reached_goal).collect::<Vec<_>>(),
        "collisions" => rows().map(|(_, _, e)| e.collisions as u32).collect::<Vec<_>>(),
        "truncated" => rows().map(|(_, _, e)| e.truncated).collect::<Vec<_>>(),
    )
}

/// One row per (run, evaluation point).
pub fn evaluations_frame(runs: &[RunResult], optimal: f64) -> PolarsResult<DataFrame> {
    let rows = || {
        runs.iter()
            .flat_map(|r| r.evaluations.iter().map(move |e| (r, e)))
    };
    df!(
        "algorithm" => rows().map(|(r, _)| r.label.clone()).collect::<Vec<_>>(),
        "seed_index" => rows().map(|(r, _)| r.seed_index as u32).collect::<Vec<_>>(),
        "episode" => rows().map(|(_, e)| e.0 as u32).collect::<Vec<_>>(),
        "greedy_length" => rows().map(|(_, e)| e.1).collect::<Vec<_>>(),
        "optimality_gap" => rows().map(|(_, e)| e.1.map(|l| l - optimal)).collect::<Vec<_>>(),
    )
}

/// One row per run (deterministic columns only).
pub fn runs_frame(runs: &[RunResult], optimal: f64) -> PolarsResult<DataFrame> {
    df!(
        "algorithm" => runs.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "seed_index" => runs.iter().map(|r| r.seed_index as u32).collect::<Vec<_>>(),
        "seed" => runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "final_length" => runs.iter().map(|r| r.final_length).collect::<Vec<_>>(),
        "optimal_length" => runs.iter().map(|_| optimal).collect::<Vec<_>>(),
        "converged_episode" => runs.iter().map(|r| r.converged_episode.map(|e| e as u32)).collect::<Vec<_>>(),
        "env_steps" => runs.iter().map(|r| r.env_steps).collect::<Vec<_>>(),
    )
}

/// Wall time per run: kept apart because it differs from run to run.
pub fn timing_frame(runs: &[RunResult]) -> PolarsResult<DataFrame> {
    df!(
        "algorithm" => runs.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "seed_index" => runs.iter().map(|r| r.seed_index as u32).collect::<Vec<_>>(),
        "wall_s" => runs.iter().map(|r| r.wall_s).collect::<Vec<_>>(),
        "env_steps_per_s" => runs.iter().map(|r| r.env_steps as f64 / r.wall_s.max(1e-12)).collect::<Vec<_>>(),
    )
}

/// Per learner: where the exact optimum of its objective leads (`qpath solve`), so a failed
/// run can be read as "the objective is wrong" or "the learning did not get there".
pub fn objectives_frame(labels: &[String], lengths: &[Option<f64>]) -> PolarsResult<DataFrame> {
    df!(
        "algorithm" => labels.to_vec(),
        "objective_reaches_goal" => lengths.iter().map(Option::is_some).collect::<Vec<_>>(),
        "objective_length" => lengths.to_vec(),
    )
}

/// The summaries as a table.
pub fn summary_frame(rows: &[MetricSummary]) -> PolarsResult<DataFrame> {
    let get = |f: fn(&Summary) -> f64| {
        rows.iter()
            .map(|r| r.summary.as_ref().map(f))
            .collect::<Vec<_>>()
    };
    df!(
        "algorithm" => rows.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "metric" => rows.iter().map(|r| r.metric.to_string()).collect::<Vec<_>>(),
        "n" => rows.iter().map(|r| r.summary.map_or(0, |s| s.n as u32)).collect::<Vec<_>>(),
        "mean" => get(|s| s.mean),
        "std" => get(|s| s.std),
        "median" => get(|s| s.median),
        "iqm" => get(|s| s.iqm),
        "ci95_low" => get(|s| s.ci_low),
        "ci95_high" => get(|s| s.ci_high),
    )
}

/// Writes a frame as Parquet. The footer holds no timestamps, so the bytes depend on the data only.
pub fn write_parquet(frame: &mut DataFrame, path: &Path) -> Result<(), OutputError> {
    let file = std::fs::File::create(path)?;
    ParquetWriter::new(file).finish(frame)?;
    Ok(())
}

/// Writes a frame as CSV with a header.
pub fn write_csv(frame: &mut DataFrame, path: &Path) -> Result<(), OutputError> {
    let mut file = std::fs::File::create(path)?;
    CsvWriter::new(&mut file)
        .include_header(true)
        .finish(frame)?;
    Ok(())
}
