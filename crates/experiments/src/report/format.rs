//! Cell formats and the one markdown-table helper every section uses.

use std::fmt::Write as _;

use crate::aggregate::ScoreAggregate;
use crate::analysis::{LearnerSummary, ObjectiveCheck};
use crate::spec::{Learner, Method, Spec};
use crate::stats::{CensoredSummary, Summary, wilson};

/// Writes a markdown table: a header row, the separator, one line per row, a blank line.
pub(super) fn table<R: AsRef<[String]>>(md: &mut String, headers: &[&str], rows: &[R]) {
    let _ = writeln!(md, "| {} |", headers.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(headers.len()));
    for row in rows {
        let _ = writeln!(md, "| {} |", row.as_ref().join(" | "));
    }
    let _ = writeln!(md);
}

/// `mean [low, high]` with `digits` decimals, `—` where there is no value.
pub(super) fn mean_ci(s: Option<&Summary>, digits: usize) -> String {
    match s {
        Some(s) => format!(
            "{:.*} [{:.*}, {:.*}]",
            digits, s.mean, digits, s.ci_low, digits, s.ci_high
        ),
        None => "—".to_string(),
    }
}

/// `mean [low, high] (n = N)`: for metrics over a subset of the runs (those that got there).
pub(super) fn with_n(s: Option<&Summary>, digits: usize) -> String {
    match s {
        Some(summary) => format!("{} (n = {})", mean_ci(s, digits), summary.n),
        None => "—".to_string(),
    }
}

/// `k/n`, the share as a percentage and its Wilson interval: `55% [34, 74] (11/20)`.
pub(super) fn share(successes: usize, n: usize) -> String {
    let (p, low, high) = wilson(successes, n);
    if n == 0 {
        return "—".to_string();
    }
    format!(
        "{:.0}% [{:.0}, {:.0}] ({successes}/{n})",
        100.0 * p,
        100.0 * low,
        100.0 * high
    )
}

/// A share-valued summary (a mean of 0/1 values over `n` runs) with its Wilson interval.
pub(super) fn share_of(s: Option<&Summary>) -> String {
    s.map_or("—".to_string(), |s| {
        share((s.mean * s.n as f64).round() as usize, s.n)
    })
}

/// A mean share over runs (e.g. of training episodes), no interval: `80%`.
pub(super) fn percent(s: Option<&Summary>) -> String {
    s.map_or("—".to_string(), |s| format!("{:.0}%", 100.0 * s.mean))
}

/// A probability of improvement `(p, low, high)`: where resampling cannot move it (every pair
/// tied, or every seed the same on each map) the words say so instead of a zero-width interval.
pub(super) fn probability(p: (f64, f64, f64)) -> String {
    if p.1 == p.2 {
        match p.0 {
            0.5 => format!("{:.2} (every pair tied)", p.0),
            1.0 => format!("{} (better in every pair)", p.0),
            0.0 => format!("{} (worse in every pair)", p.0),
            p => format!("{p:.2} (the same in every resample)"),
        }
    } else {
        format!("{:.2} [{:.2}, {:.2}]", p.0, p.1, p.2)
    }
}

/// An estimate `(centre, low, high)` with two decimals; where resampling cannot move it (every
/// seed of every map the same), the words say so instead of an interval of zero width.
pub(super) fn estimate(e: (f64, f64, f64)) -> String {
    if e.1 == e.2 {
        format!("{:.2} (the same in every resample)", e.0)
    } else {
        format!("{:.2} [{:.2}, {:.2}]", e.0, e.1, e.2)
    }
}

/// The cells of a learner row that every learning table shares: final greedy length, greedy
/// success, episodes to optimal, converged share.
pub(super) fn learning_cells(s: &LearnerSummary) -> Vec<String> {
    vec![
        mean_ci(s.final_path_length.as_ref(), 1),
        share_of(s.final_success.as_ref()),
        km_median(s.time_to_optimal.as_ref()),
        converged_share(s.time_to_optimal.as_ref()),
        percent(s.training_success_rate.as_ref()),
    ]
}

/// The column headers of [`learning_cells`].
pub(super) const LEARNING_HEADERS: [&str; 5] = [
    "final greedy length",
    "greedy reaches goal [95% CI]",
    "episodes to optimal: KM median [95% CI]",
    "converged seeds [95% CI]",
    "training episodes reaching goal",
];

/// The Kaplan–Meier median of episodes to convergence with its CI: `> budget` where it, or an
/// end of its CI, lies beyond the budget.
pub(super) fn km_median(t: Option<&CensoredSummary>) -> String {
    let Some(t) = t else {
        return "—".to_string();
    };
    let beyond = format!("> {:.0}", t.budget);
    let end = |v: Option<f64>| v.map_or(beyond.clone(), |v| format!("{v:.0}"));
    match t.median.0 {
        Some(m) => format!("{m:.0} [{}, {}]", end(t.median.1), end(t.median.2)),
        None => beyond.clone(),
    }
}

/// The converged share with its Wilson interval and the count.
pub(super) fn converged_share(t: Option<&CensoredSummary>) -> String {
    t.map_or("—".to_string(), |t| share(t.events, t.n))
}

/// The line that opens a spec's table in a section over several specs: title, name and budget.
pub(super) fn spec_heading(spec: &Spec) -> String {
    format!(
        "**{}** (`{}`, {} episodes, {} seeds):\n",
        spec.title, spec.name, spec.episodes, spec.seeds
    )
}

/// A table row's method name, marked when it is oracle-guided.
pub(super) fn row_name(learner: &Learner) -> String {
    if learner.oracle_guided() {
        format!("{} *(oracle-guided: a bound)*", learner.label)
    } else if learner.algorithm().is_none() {
        format!("{} *(external)*", learner.label)
    } else {
        learner.label.clone()
    }
}

/// What a learner is, for a table's parameters column: the registry name and the parameters as
/// written, or where its external runs come from.
pub(super) fn params_cell(learner: &Learner) -> String {
    let mut params: Vec<String> = match &learner.method {
        Method::Builtin(algorithm) => vec![algorithm.name.to_string()],
        Method::External(folder) => vec![format!("runs from `{}`", folder.display())],
    };
    params.extend(learner.params.iter().map(|(k, v)| format!("{k}={v}")));
    params.join(", ")
}

/// Where the exact optimum of a learner's objective leads: the objective check of every row.
pub(super) fn objective_cell(check: ObjectiveCheck) -> String {
    match check {
        ObjectiveCheck::Reaches(length) => format!("reaches the goal ({length:.0})"),
        ObjectiveCheck::Never => "**never reaches the goal**".to_string(),
        ObjectiveCheck::NotSolved => "not solved (external runs)".to_string(),
    }
}

/// A set's score over a group beside its IQM: the mean and the runs that reach the goal (the
/// score is near yes/no, so the IQM alone can hide which it is).
pub(super) fn score_cell(s: &ScoreAggregate) -> String {
    let reached = (s.profile.first().map_or(0.0, |p| p.0) * s.runs as f64).round() as usize;
    format!("{:.2}; {reached}/{}", s.mean.0, s.runs)
}

/// The widest prose line of the report's source: a paragraph or list item is wrapped at spaces to
/// this width (markdown joins the lines again), so the file reads in an editor and a diff shows
/// which sentence changed. Table rows and images stay one line each.
pub(super) const PROSE_WIDTH: usize = 110;

/// Wraps every prose line of `md` at [`PROSE_WIDTH`]; a list item's continuation lines are
/// indented to stay in the item.
pub(super) fn wrap_prose(md: &str) -> String {
    let mut out = String::with_capacity(md.len() + md.len() / 50);
    for line in md.lines() {
        let keep =
            line.starts_with('|') || line.starts_with("![") || line.chars().count() <= PROSE_WIDTH;
        if keep {
            out.push_str(line);
            out.push('\n');
            continue;
        }
        let indent = if line.starts_with("- ") || line.starts_with("> ") {
            &line[..2]
        } else {
            ""
        };
        let continuation = if indent == "- " { "  " } else { indent };
        let mut width = 0;
        let mut first = true;
        for word in line[indent.len()..].split(' ') {
            let w = word.chars().count();
            if first {
                out.push_str(indent);
                out.push_str(word);
                width = indent.len() + w;
                first = false;
            } else if width + 1 + w > PROSE_WIDTH {
                out.push('\n');
                out.push_str(continuation);
                out.push_str(word);
                width = continuation.len() + w;
            } else {
                out.push(' ');
                out.push_str(word);
                width += 1 + w;
            }
        }
        out.push('\n');
    }
    out
}
