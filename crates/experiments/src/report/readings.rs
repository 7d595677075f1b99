//! What each reading of the paper did (the ablation) and the heuristic weight sweeps.

use std::fmt::Write as _;

use qpath_algorithms::HeuristicUse;

use crate::analysis::{LearnerSummary, SpecOutcome, weight_sweep};
use crate::spec::ReportSection;

use super::format::*;
use super::{feeding, learner};

pub(super) fn ablation_findings(md: &mut String, outcomes: &[SpecOutcome]) {
    let Some(ablation) = feeding(outcomes, ReportSection::Ablation).first().copied() else {
        return;
    };
    let rows = (0..ablation.spec.learners.len()).map(|index| learner(ablation, index));
    let (good, bad): (Vec<_>, Vec<_>) =
        rows.partition(|(_, s)| LearnerSummary::share(s.converged.as_ref()) >= 0.5);
    let with_episodes: Vec<String> = good
        .iter()
        .map(|(l, s)| {
            format!(
                "{} (converged {}, KM median {} episodes)",
                l.label,
                converged_share(s.time_to_optimal.as_ref()),
                km_median(s.time_to_optimal.as_ref())
            )
        })
        .collect();
    let bad: Vec<&str> = bad.iter().map(|(l, _)| l.label.as_str()).collect();
    let _ = writeln!(
        md,
        "### What each reading did on the workshop (the `ablation` spec)\n"
    );
    let _ = writeln!(
        md,
        "- Reach the optimal greedy path in at least half the seeds: {}.",
        with_episodes.join("; ")
    );
    let _ = writeln!(md, "- Do not: {}.\n", bad.join(", "));
    let _ = writeln!(md, "{}", MECHANISMS);
}

/// The weight sweeps: per reading and weight, the converged share and whether the objective's
/// optimum reaches the goal, on both workshops.
pub(super) fn weight_findings(md: &mut String, outcomes: &[SpecOutcome]) {
    let sweeps = feeding(outcomes, ReportSection::Weights);
    if sweeps.is_empty() {
        return;
    }
    let _ = writeln!(md, "### The heuristic weight (the `weights` specs)\n");
    let _ = writeln!(
        md,
        "The weight w of the heuristic term is not in the paper. Each cell: share of seeds whose greedy path became \
         and stayed optimal / whether the exact optimum of that objective reaches the goal (✓) or not (✗). No \
         search-space reduction, so only w varies; paper's settings otherwise.\n"
    );
    for sweep in &sweeps {
        let readings = weight_sweep(&sweep.spec);
        let mut weights: Vec<f64> = readings
            .iter()
            .flat_map(|(_, points)| points.iter().map(|(w, _)| *w))
            .collect();
        weights.sort_by(f64::total_cmp);
        weights.dedup();
        let _ = writeln!(
            md,
            "**{}** (`{}`, {} seeds):\n",
            sweep.spec.title, sweep.spec.name, sweep.spec.seeds
        );
        let header: Vec<String> = weights.iter().map(|w| format!("w = {w}")).collect();
        let _ = writeln!(md, "| reading | {} |", header.join(" | "));
        let _ = writeln!(md, "|---|{}", "---|".repeat(weights.len()));
        for (reading, points) in &readings {
            let cells: Vec<String> = weights
                .iter()
                .map(|w| match points.iter().find(|(pw, _)| pw == w) {
                    Some(&(_, index)) => format!(
                        "{} / {}",
                        sweep.analysis.learners[index]
                            .time_to_optimal
                            .map_or("—".to_string(), |t| format!("{}/{}", t.events, t.n)),
                        if sweep.analysis.objectives[index].length().is_some() {
                            "✓"
                        } else {
                            "✗"
                        }
                    ),
                    None => "—".to_string(),
                })
                .collect();
            let _ = writeln!(md, "| {} | {} |", reading.name(), cells.join(" | "));
        }
        let _ = writeln!(md);
    }
    let readings: Vec<HeuristicUse> = sweeps
        .iter()
        .flat_map(|s| weight_sweep(&s.spec).into_iter().map(|(r, _)| r))
        .collect();
    if readings.contains(&HeuristicUse::Bonus) || readings.contains(&HeuristicUse::ActionBias) {
        let _ = writeln!(
            md,
            "The `bonus` and `action-bias` rows are the same at every weight by construction, not by a bug \
             (test `bonus_and_action_bias_ignore_the_weight_until_the_first_arrival`). Until a run first reaches the \
             goal its only reward is a wall bump's −1, whose heuristic term is zero; so action-bias's Q holds no w and \
             it ranks moves by progress alone, and bonus's values are w times a quantity free of w. Every weight \
             makes the same choices from the same random draws, and where no run reaches the goal (every seed of \
             the trap workshop) the runs are identical. The exact optimum, whose objective includes the goal's +1, \
             does depend on w.\n"
        );
    }
}

/// Interpretation of the ablation: what each row shows, with no number of its own (the numbers
/// are in the table above it); each point names the rows or tests that show it.
const MECHANISMS: &str = "\
What the rows above show, read against the `objective` column and the tests named:
- **The concave bay defeats every Euclidean-guided reading.** Greedy Euclidean descent from the start is trapped \
in the bay (test `greedy_euclidean_descent_is_trapped_on_the_workshop`); `iQL literal`, `iQL action-bias` and \
`HAQL` follow the heuristic into it, and the same methods told the exact distance (the `… geodesic` rows) do not. \
The paper's speed-up depends on the heuristic being right about the map.
- **The paper's reduction fails on both workshops, for two reasons.** On the trap workshop it cuts the goal off: \
seen from the start, the moves out of the bay all lead away from the goal and are deleted, so the objective's \
optimum never reaches the goal whatever the weight. On the open workshop the goal stays reachable and the learner \
still fails: after the first episode every visited state keeps only moves that get closer, so exploration becomes \
a descent that ends in the nearest local minimum of the Euclidean distance. The same penalty term without the \
reduction (`iQL penalty`, and `improved-QL without reduction` in Fig. 1) keeps the goal; with the exact distance \
the paper's rule is safe, because moves along a shortest path always get closer. Dead-end filling (`safe`) keeps \
every shortest path but removes almost nothing on these maps.
- **Potential-based shaping is policy-invariant but slow here.** With Φ = −w·D, a step-away/step-back cycle costs \
almost nothing in shaped return, so the agent cycles; `Shaped-QL` fails even with the exact distance: an unchanged \
optimum says nothing about learning speed.
- **The progress bonus loops** (`iQL bonus`; test `bonus_reading_learns_loops_penalty_does_not`).
- **On-policy and pessimistic learners stall at the paper's α.** SARSA, Expected SARSA and Double Q propagate the \
−1 of exploratory wall bumps into their values, so states near walls look worse than open floor and the agent \
settles in open areas without finding the goal. Plain Q-learning and Dyna-Q, whose max operator ignores \
exploratory bumps, learn.
";
