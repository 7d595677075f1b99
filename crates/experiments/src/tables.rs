//! Tables: per-episode and per-evaluation rows to Parquet, per-run rows and summaries to CSV.

use std::path::Path;

use polars::prelude::*;

use crate::analysis::{ClaimOutcome, Drive, DriveSummary, LearnerSummary, ObjectiveCheck};
use crate::output::OutputError;
use crate::runner::RunResult;
use crate::stats::{CensoredSummary, Comparison, Summary};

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

/// One row per drive.
pub fn drives_frame(drives: &[Drive]) -> PolarsResult<DataFrame> {
    df!(
        "method" => drives.iter().map(|d| d.method.clone()).collect::<Vec<_>>(),
        "trained" => drives.iter().map(|d| d.trained.name().to_string()).collect::<Vec<_>>(),
        "seed_index" => drives.iter().map(|d| d.seed_index as u32).collect::<Vec<_>>(),
        "success" => drives.iter().map(|d| d.execution.succeeded()).collect::<Vec<_>>(),
        "reached" => drives.iter().map(|d| d.execution.reached).collect::<Vec<_>>(),
        "collisions" => drives.iter().map(|d| d.execution.collisions as u32).collect::<Vec<_>>(),
        "waits" => drives.iter().map(|d| d.execution.waits as u32).collect::<Vec<_>>(),
        "steps" => drives.iter().map(|d| d.execution.steps() as u32).collect::<Vec<_>>(),
        "length" => drives.iter().map(|d| d.execution.length).collect::<Vec<_>>(),
    )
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

/// The compute of every run: env steps and value updates (deterministic) beside the wall time
/// (kept in this table because it differs from run to run). `updates_per_step` is per learner.
pub fn timing_frame(runs: &[RunResult], updates_per_step: &[u64]) -> PolarsResult<DataFrame> {
    df!(
        "algorithm" => runs.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "seed_index" => runs.iter().map(|r| r.seed_index as u32).collect::<Vec<_>>(),
        "env_steps" => runs.iter().map(|r| r.env_steps).collect::<Vec<_>>(),
        "value_updates" => runs.iter().map(|r| r.env_steps * updates_per_step[r.algorithm_index]).collect::<Vec<_>>(),
        "wall_s" => runs.iter().map(|r| r.wall_s).collect::<Vec<_>>(),
        "env_steps_per_s" => runs.iter().map(|r| r.env_steps as f64 / r.wall_s.max(1e-12)).collect::<Vec<_>>(),
    )
}

/// Per learner: episodes to convergence over every seed, the ones that did not converge
/// censored at the budget (converged share, Kaplan–Meier median, restricted mean; 95% CIs).
pub fn convergence_frame(
    labels: &[String],
    learners: &[LearnerSummary],
) -> PolarsResult<DataFrame> {
    let rows: Vec<(&String, &CensoredSummary)> = labels
        .iter()
        .zip(learners)
        .filter_map(|(l, s)| s.time_to_optimal.as_ref().map(|t| (l, t)))
        .collect();
    let get = |f: fn(&CensoredSummary) -> f64| rows.iter().map(|r| f(r.1)).collect::<Vec<_>>();
    let median =
        |f: fn(&CensoredSummary) -> Option<f64>| rows.iter().map(|r| f(r.1)).collect::<Vec<_>>();
    df!(
        "algorithm" => rows.iter().map(|r| r.0.clone()).collect::<Vec<_>>(),
        "seeds" => rows.iter().map(|r| r.1.n as u32).collect::<Vec<_>>(),
        "converged_seeds" => rows.iter().map(|r| r.1.events as u32).collect::<Vec<_>>(),
        "budget_episodes" => get(|c| c.budget),
        "converged_share" => get(|c| c.share.0),
        "converged_share_ci95_low" => get(|c| c.share.1),
        "converged_share_ci95_high" => get(|c| c.share.2),
        "km_median_episodes" => median(|c| c.median.0),
        "km_median_ci95_low" => median(|c| c.median.1),
        "km_median_ci95_high" => median(|c| c.median.2),
        "restricted_mean_episodes" => get(|c| c.restricted_mean.0),
        "restricted_mean_ci95_low" => get(|c| c.restricted_mean.1),
        "restricted_mean_ci95_high" => get(|c| c.restricted_mean.2),
    )
}

/// The paired comparisons the report makes: per declared pair (x, y), the mean over seeds of
/// x's episodes to convergence minus y's (each censored at the budget) and P(x converges
/// sooner than y), with 95% bootstrap CIs over seeds.
pub fn comparisons_frame(
    labels: &[String],
    comparisons: &[(usize, usize, Comparison)],
) -> PolarsResult<DataFrame> {
    let get = |f: fn(&Comparison) -> f64| comparisons.iter().map(|c| f(&c.2)).collect::<Vec<_>>();
    df!(
        "x" => comparisons.iter().map(|c| labels[c.0].clone()).collect::<Vec<_>>(),
        "y" => comparisons.iter().map(|c| labels[c.1].clone()).collect::<Vec<_>>(),
        "seeds" => comparisons.iter().map(|c| c.2.n as u32).collect::<Vec<_>>(),
        "mean_difference_episodes" => get(|c| c.difference.0),
        "difference_ci95_low" => get(|c| c.difference.1),
        "difference_ci95_high" => get(|c| c.difference.2),
        "p_x_sooner" => get(|c| c.improvement.0),
        "p_x_sooner_ci95_low" => get(|c| c.improvement.1),
        "p_x_sooner_ci95_high" => get(|c| c.improvement.2),
    )
}

/// The declared claims evaluated ([`crate::analysis::ClaimOutcome`]): one row per claim with its
/// verdict, reason, diagnosis and evidence; empty cells where a statistic does not apply.
pub fn claims_frame(labels: &[String], claims: &[ClaimOutcome]) -> PolarsResult<DataFrame> {
    let triple = |f: fn(&ClaimOutcome) -> Option<(f64, f64, f64)>, part: usize| {
        claims
            .iter()
            .map(|c| f(c).map(|t| [t.0, t.1, t.2][part]))
            .collect::<Vec<_>>()
    };
    df!(
        "claim" => claims.iter().map(|c| c.claim.id.clone()).collect::<Vec<_>>(),
        "metric" => claims.iter().map(|c| c.claim.metric.name().to_string()).collect::<Vec<_>>(),
        "method" => claims.iter().map(|c| labels[c.claim.method].clone()).collect::<Vec<_>>(),
        "against" => claims.iter().map(|c| c.claim.against.map(|a| labels[a].clone())).collect::<Vec<_>>(),
        "verdict" => claims.iter().map(|c| c.verdict.name().to_string()).collect::<Vec<_>>(),
        "reason" => claims.iter().map(|c| c.reason.name().to_string()).collect::<Vec<_>>(),
        "diagnosis" => claims.iter().map(|c| c.diagnosis.map(|d| d.name().to_string())).collect::<Vec<_>>(),
        "n" => claims.iter().map(|c| c.n as u32).collect::<Vec<_>>(),
        "ties" => claims.iter().map(|c| c.ties as u32).collect::<Vec<_>>(),
        "p_better" => triple(|c| c.p_better, 0),
        "p_better_ci95_low" => triple(|c| c.p_better, 1),
        "p_better_ci95_high" => triple(|c| c.p_better, 2),
        "difference" => triple(|c| c.difference, 0),
        "difference_ci95_low" => triple(|c| c.difference, 1),
        "difference_ci95_high" => triple(|c| c.difference, 2),
        "method_successes" => claims.iter().map(|c| c.method_share.0 as u32).collect::<Vec<_>>(),
        "method_of" => claims.iter().map(|c| c.method_share.1 as u32).collect::<Vec<_>>(),
        "against_successes" => claims.iter().map(|c| c.against_share.map(|s| s.0 as u32)).collect::<Vec<_>>(),
        "against_of" => claims.iter().map(|c| c.against_share.map(|s| s.1 as u32)).collect::<Vec<_>>(),
        "at_least" => claims.iter().map(|c| c.claim.at_least).collect::<Vec<_>>(),
        "detectable_share_difference" => claims.iter().map(|c| c.detectable).collect::<Vec<_>>(),
    )
}

/// Per learner: where the exact optimum of its objective leads (`qpath solve`), so a failed
/// run can be read as "the objective is wrong" or "the learning did not get there".
pub fn objectives_frame(labels: &[String], checks: &[ObjectiveCheck]) -> PolarsResult<DataFrame> {
    df!(
        "algorithm" => labels.to_vec(),
        // Empty for external runs, whose objective is not solved.
        "objective_reaches_goal" => checks
            .iter()
            .map(|c| match c {
                ObjectiveCheck::Reaches(_) => Some(true),
                ObjectiveCheck::Never => Some(false),
                ObjectiveCheck::NotSolved => None,
            })
            .collect::<Vec<_>>(),
        "objective_length" => checks.iter().map(|c| c.length()).collect::<Vec<_>>(),
    )
}

/// One summarised metric of one method: `(method, metric name, summary)`.
pub type SummaryRow<'a> = (&'a str, &'static str, Option<&'a Summary>);

/// The learners' summaries as rows, learner-major in spec order.
pub fn learner_rows<'a>(
    labels: &'a [String],
    learners: &'a [LearnerSummary],
) -> Vec<SummaryRow<'a>> {
    labels
        .iter()
        .zip(learners)
        .flat_map(|(label, s)| s.metrics().map(|(metric, v)| (label.as_str(), metric, v)))
        .collect()
}

/// The drives' summaries as rows, method-major.
pub fn drive_rows(summaries: &[DriveSummary]) -> Vec<SummaryRow<'_>> {
    summaries
        .iter()
        .flat_map(|s| {
            s.metrics()
                .map(|(metric, v)| (s.method.as_str(), metric, v))
        })
        .collect()
}

/// The summaries as a table.
pub fn summary_frame(rows: &[SummaryRow<'_>]) -> PolarsResult<DataFrame> {
    let get = |f: fn(&Summary) -> f64| rows.iter().map(|r| r.2.map(f)).collect::<Vec<_>>();
    df!(
        "algorithm" => rows.iter().map(|r| r.0.to_string()).collect::<Vec<_>>(),
        "metric" => rows.iter().map(|r| r.1.to_string()).collect::<Vec<_>>(),
        "n" => rows.iter().map(|r| r.2.map_or(0, |s| s.n as u32)).collect::<Vec<_>>(),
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
