//! The baselines' sensitivity: QL and RNH-QL at other settings of their own parameters on the
//! workshops, so "the baseline was badly tuned" can be answered from a table.

use std::fmt::Write as _;

use crate::analysis::SpecOutcome;
use crate::spec::ReportSection;

use super::format::{
    converged_share, km_median, mean_ci, params_cell, share_of, spec_heading, table,
};
use super::{feeding, learner};

/// One table per spec that feeds the `baselines` section.
pub(super) fn baselines(md: &mut String, outcomes: &[SpecOutcome]) {
    let specs = feeding(outcomes, ReportSection::Baselines);
    if specs.is_empty() {
        return;
    }
    let _ = writeln!(md, "### The baselines' own settings\n");
    let _ = writeln!(
        md,
        "The verdicts compare the method with QL and RNH-QL at the paper's settings. Here each baseline runs at other \
         values of its own parameters on the same map and budget, paired by seed: if a baseline did better elsewhere, \
         the comparison above was against a badly tuned baseline.\n"
    );
    for outcome in specs {
        let _ = writeln!(md, "{}", spec_heading(&outcome.spec));
        let rows: Vec<Vec<String>> = (0..outcome.spec.learners.len())
            .map(|index| {
                let (l, s) = learner(outcome, index);
                vec![
                    l.label.clone(),
                    params_cell(l),
                    converged_share(s.time_to_optimal.as_ref()),
                    km_median(s.time_to_optimal.as_ref()),
                    share_of(s.final_success.as_ref()),
                    mean_ci(s.final_path_length.as_ref(), 1),
                ]
            })
            .collect();
        let same: Vec<String> = (0..outcome.spec.learners.len())
            .flat_map(|a| (a + 1..outcome.spec.learners.len()).map(move |b| (a, b)))
            .filter(|&(a, b)| {
                let t = |i: usize| outcome.analysis.learners[i].time_to_optimal;
                t(a).is_some_and(|x| x.events > 0) && t(a) == t(b)
            })
            .map(|(a, b)| {
                format!(
                    "{} and {}",
                    outcome.spec.learners[a].label, outcome.spec.learners[b].label
                )
            })
            .collect();
        table(
            md,
            &[
                "learner",
                "parameters",
                "converged seeds [95% CI]",
                "episodes to optimal: KM median [95% CI]",
                "greedy reaches goal [95% CI]",
                "final greedy length",
            ],
            &rows,
        );
        if !same.is_empty() {
            let _ = writeln!(
                md,
                "The same convergence statistics (share, Kaplan–Meier median and restricted mean, with their \
                 intervals): {}. Their runs differ (env steps in `tables/{}_runs.csv`), but their greedy paths \
                 become optimal at the same episodes (`converged_episode` there): the parameter changes the size \
                 of the learned values, not when the path is found.\n",
                same.join("; "),
                outcome.spec.name
            );
        }
    }
}
