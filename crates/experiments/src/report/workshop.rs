//! The Fig. 1 evidence on the workshops: each learner's table, the objective check and the paired
//! comparisons, and the same comparison on the map sets.

use std::fmt::Write as _;
use std::path::Path;

use qpath_algorithms::EpsilonSchedule;

use qpath_algorithms::Heuristic;

use crate::analysis::{LearnerSummary, SpecOutcome};
use crate::scaling::SetOutcome;
use crate::spec::ReportSection;

use super::format::*;
use super::{feeding, learner};

/// The trap condition of a map: the share of free cells that reach the goal by always-closer
/// (Euclidean) moves, and whether the start is one of them.
fn trap_condition(outcome: &SpecOutcome) -> String {
    let mdp = &outcome.spec.mdp;
    let descends = Heuristic::Euclidean.descends_to_goal(mdp);
    let reaching = descends.iter().filter(|d| **d).count();
    format!(
        "{reaching} of {} free cells ({:.0}%) reach the goal by always-closer (Euclidean) moves, and the start is {}",
        mdp.grid().n_free(),
        100.0 * reaching as f64 / mdp.grid().n_free() as f64,
        if descends[mdp.start()] {
            "one of them: pruning moves away from the goal cannot cut it off"
        } else {
            "**not** one of them: once the paper's reduction has seen the start, the goal is cut off"
        }
    )
}

/// The Fig. 1 evidence: per workshop spec, every learner's row with its objective check, then the
/// paired comparisons the spec declares.
pub(super) fn claims(md: &mut String, outcomes: &[SpecOutcome]) {
    let figures = feeding(outcomes, ReportSection::Claims);
    if figures.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "### Fig. 1: path length and learning speed on the workshops\n"
    );
    let _ = writeln!(
        md,
        "Both workshops are reconstructions (`experiments/maps/WORKSHOP.md`): the paper's workshop figure is not \
         available. The trap workshop has a concave bay between start and goal that traps greedy Euclidean descent, \
         the case the paper's Fig. 3 claims to handle; the open workshop is the same map with two doorways. The \
         *trap condition* tells them apart:\n"
    );
    for outcome in &figures {
        let _ = writeln!(
            md,
            "- `{}` (`{}`): {}.",
            outcome.spec.name,
            outcome
                .spec
                .map_file
                .as_deref()
                .unwrap_or(Path::new("?"))
                .display(),
            trap_condition(outcome)
        );
    }
    let _ = writeln!(
        md,
        "\nThe *objective* column is the diagnosis of [Methods](#methods): where it never reaches the goal, no amount \
         of learning helps.\n"
    );
    for fig1 in &figures {
        let optimal = fig1.spec.mdp.optimal_length();
        let _ = writeln!(
            md,
            "**{}** (`{}`): optimal length {optimal:.0}, {} episodes, {} seeds.\n",
            fig1.spec.title, fig1.spec.name, fig1.spec.episodes, fig1.spec.seeds
        );
        let mut headers = vec!["method"];
        headers.extend(LEARNING_HEADERS);
        headers.push("objective (exact DP)");
        let rows: Vec<Vec<String>> = (0..fig1.spec.learners.len())
            .map(|index| {
                let (learner, summary) = learner(fig1, index);
                let mut row = vec![row_name(learner)];
                row.extend(learning_cells(summary));
                row.push(objective_cell(fig1.analysis.objectives[index]));
                row
            })
            .collect();
        table(md, &headers, &rows);
        same_length(md, fig1);
        training_against_greedy(md, fig1);
        verdicts(md, fig1);
    }
}

/// Learners whose greedy length has an interval of zero width: real, not a failure of the
/// bootstrap, and said where it shows.
fn same_length(md: &mut String, outcome: &SpecOutcome) {
    let same: Vec<&str> = (0..outcome.spec.learners.len())
        .map(|index| learner(outcome, index))
        .filter(|(_, s)| {
            s.final_path_length
                .as_ref()
                .is_some_and(|l| l.n > 1 && l.ci_low == l.ci_high)
        })
        .map(|(l, _)| l.label.as_str())
        .collect();
    if !same.is_empty() {
        let _ = writeln!(
            md,
            "Final greedy lengths with an interval of zero width ({}): every seed that reaches the goal does so by a \
             path of the same length on this fixed map, so resampling the seeds cannot move the mean.\n",
            same.join(", ")
        );
    }
}

/// A learner whose ε decays to zero, whose training episodes mostly reach the goal while its
/// greedy policy does not: the two measure different policies, and the report says which.
fn training_against_greedy(md: &mut String, outcome: &SpecOutcome) {
    for index in 0..outcome.spec.learners.len() {
        let (l, s) = learner(outcome, index);
        let greedy_at_zero = match l.algorithm().map(|a| a.common.epsilon) {
            Some(
                EpsilonSchedule::Linear { end, .. } | EpsilonSchedule::Exponential { end, .. },
            ) => end == 0.0,
            Some(EpsilonSchedule::Constant(_)) | None => false,
        };
        let training = LearnerSummary::share(s.training_success_rate.as_ref());
        let greedy = LearnerSummary::share(s.final_success.as_ref());
        if greedy_at_zero && training >= 0.5 && greedy < 0.5 {
            let _ = writeln!(
                md,
                "{}: {:.0}% of its training episodes reach the goal, its greedy policy after training in {}. The two \
                 measure different policies: once its ε is zero it still updates after every step, so a greedy training \
                 walk lowers the over-optimistic values that hold it and gets out, while the frozen greedy policy the \
                 check follows still loops (test `rnh_ql_learning_walks_arrive_where_the_frozen_greedy_path_loops`).\n",
                l.label,
                100.0 * training,
                share_of(s.final_success.as_ref())
            );
        }
    }
}

/// The pairs the spec declares (`report.compare`), one line each, and the best learner of the spec
/// that is not oracle-guided.
fn verdicts(md: &mut String, fig1: &SpecOutcome) {
    let budget = fig1.spec.episodes;
    for &(x, y, c) in &fig1.analysis.comparisons {
        let ((lx, sx), (ly, sy)) = (learner(fig1, x), learner(fig1, y));
        let (a, b) = (&lx.label, &ly.label);
        let events = |s: &LearnerSummary| s.time_to_optimal.map_or(0, |t| t.events);
        let shares = format!(
            "converged {} vs {}",
            converged_share(sx.time_to_optimal.as_ref()),
            converged_share(sy.time_to_optimal.as_ref())
        );
        let numbers = format!(
            "P({a} converges sooner) = {}, paired difference {:+.0} [{:+.0}, {:+.0}] episodes (a seed that did not \
             converge counts as {budget}); {shares}",
            probability(c.improvement),
            c.difference.0,
            c.difference.1,
            c.difference.2,
        );
        let line = match (events(sx), events(sy)) {
            (0, 0) => format!("Neither {a} nor {b} converges within the budget ({shares})."),
            // A learner that never converges is not "later": it did not get there at all.
            (0, _) => {
                format!("**{a} converges in no seed within the budget**, {b} in some: {numbers}.")
            }
            (_, 0) => {
                format!("**{b} converges in no seed within the budget**, {a} in some: {numbers}.")
            }
            _ if c.improvement.1 > 0.5 => format!("**{a} converges sooner than {b}**: {numbers}."),
            _ if c.improvement.2 < 0.5 => format!("**{a} converges later than {b}**: {numbers}."),
            _ => format!("{a} vs {b}: no difference this sample can show; {numbers}."),
        };
        let _ = writeln!(md, "- {line}");
    }
    let best = (0..fig1.spec.learners.len())
        .map(|index| learner(fig1, index))
        .filter(|(l, _)| !l.oracle_guided())
        .filter_map(|(l, s)| Some((&l.label, s.time_to_optimal?)))
        .max_by(|a, b| {
            a.1.events
                .cmp(&b.1.events)
                .then(b.1.restricted_mean.0.total_cmp(&a.1.restricted_mean.0))
        });
    match best {
        Some((label, t)) if t.events > 0 => {
            let _ = writeln!(
                md,
                "- Best method here that is not oracle-guided (most seeds converged, then the lowest restricted mean of \
                 episodes to convergence): **{label}**, converged {}, restricted mean {:.0} episodes.",
                share(t.events, t.n),
                t.restricted_mean.0
            );
        }
        _ => {
            let _ = writeln!(
                md,
                "- No method here that is not oracle-guided converged in any seed within the budget."
            );
        }
    }
    let _ = writeln!(md);
}

/// The claims on generated and benchmark maps: for every map set that feeds the `claims`
/// section, the IQM score of its declared method beside the learners it is compared with, and
/// the probability that the method scores higher, per family and over all maps.
pub(super) fn claims_across_maps(md: &mut String, sets: &[(SetOutcome, Vec<SpecOutcome>)]) {
    let feeding: Vec<&(SetOutcome, Vec<SpecOutcome>)> = sets
        .iter()
        .filter(|(_, members)| {
            members
                .first()
                .is_some_and(|m| m.spec.feeds(ReportSection::Claims))
        })
        .collect();
    if feeding.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "**Beyond the workshop.** The same comparison on generated maps and MovingAI benchmark maps (start and goal \
         far apart; MovingAI instances are scenarios of the map), by the score of [Methods](#methods); P = the \
         probability that the method scores higher than the other on a map, averaged over the maps.\n"
    );
    for (set, members) in feeding {
        let spec = &members[0].spec;
        let Some(method) = spec.report.method else {
            continue;
        };
        let others: Vec<usize> = spec
            .report
            .compare
            .iter()
            .filter(|(x, y)| *x == method && !spec.learners[*y].oracle_guided())
            .map(|(_, y)| *y)
            .collect();
        let labels = spec.labels();
        let _ = writeln!(
            md,
            "`{}` ({} maps, {} seeds each): IQM score, and P({} scores higher):\n",
            set.name,
            members.len(),
            spec.seeds,
            labels[method]
        );
        let mut header = vec![format!("{} (IQM)", labels[method])];
        for &y in &others {
            header.push(format!("{} (IQM)", labels[y]));
            header.push(format!("P(> {})", labels[y]));
        }
        let _ = writeln!(md, "| group | maps | {} |", header.join(" | "));
        let _ = writeln!(md, "|---|---|{}", "---|".repeat(header.len()));
        let n = labels.len();
        for row in set.aggregates.scores.chunks(n) {
            let group = &row[0].group;
            let iqm = |l: usize| estimate(row[l].iqm);
            let mut cells = vec![iqm(method)];
            for &y in &others {
                cells.push(iqm(y));
                cells.push(
                    set.aggregates
                        .improvements
                        .iter()
                        .find(|i| &i.group == group && i.x == method && i.y == y)
                        .map_or("—".to_string(), |i| probability(i.p)),
                );
            }
            let _ = writeln!(md, "| {group} | {} | {} |", row[0].maps, cells.join(" | "));
        }
        let _ = writeln!(md);
    }
}
