//! The methods section: every statistic the report uses, defined once; the other sections point
//! here.

use std::fmt::Write as _;

use qpath_algorithms::learner;

use crate::analysis::{Diagnosis, Reason, SpecOutcome, Verdict};
use crate::scaling::SetOutcome;
use crate::tables::first_seen;

/// The methods section: the learners that ran, then every statistic.
pub(super) fn methods(
    md: &mut String,
    outcomes: &[SpecOutcome],
    sets: &[(SetOutcome, Vec<SpecOutcome>)],
) {
    let _ = writeln!(md, "## Methods\n");
    let names = first_seen(
        outcomes
            .iter()
            .chain(sets.iter().flat_map(|(_, members)| members.first()))
            .flat_map(|o| {
                o.spec
                    .learners
                    .iter()
                    .filter_map(|l| l.algorithm().map(|a| a.name))
            }),
    );
    let learners: Vec<String> = names
        .iter()
        .filter_map(|name| learner(name).map(|l| format!("`{name}`: {}", l.summary)))
        .collect();
    let _ = writeln!(
        md,
        "- **Learners** (labels in the tables: QL, SARSA, Expected-SARSA, Double-Q, Dyna-Q, Shaped-QL, HAQL, RNH-QL, \
         improved-QL with its reading): {}. Rows marked *external* are runs made elsewhere under the run protocol \
         (docs/protocol.md) and read from their files: the same tasks, seeds and greedy check; their objective \
         is not solved. Rows marked *oracle-guided* are told the exact distance to the goal, \
         which already solves the problem: a bound, not a method.",
        learners.join("; ")
    );
    let _ = writeln!(
        md,
        "- **Runs.** A run trains one learner on one map from one seed for the spec's episodes; every learner of a \
         spec gets the same seeds, so runs are paired by seed. After every episode the greedy policy (argmax of Q, \
         first maximum on ties) is rolled out from the start; it *reaches the goal* when it arrives with no wall bump \
         and no revisited cell, which for a frozen deterministic policy would otherwise loop for ever.\n\
         - **Convergence.** A run converges at the first episode after which its greedy path is optimal (within the \
         spec's tolerance) after every episode to the end. *Episodes to optimal* count every seed, one that never \
         converged censored at the budget: the Kaplan–Meier median (`> budget` where fewer than half converged) and \
         the restricted mean, E[min(T, budget)], with seeded percentile-bootstrap CIs over seeds.\n\
         - **Shares** (converged seeds, greedy success, drive success) carry the Wilson score interval, which is \
         never of zero width: no converged seed out of twenty is a share of at most about a sixth.\n\
         - **Means** over seeds carry percentile-bootstrap CIs; lengths are over the seeds whose greedy path reaches \
         the goal (n given). An interval of zero width around a length or a time is real, not a failure of the \
         method: on a fixed map a learner whose ε has reached zero, or an oracle-guided one, returns the same path \
         in every seed.\n\
         - **Paired comparisons.** P(X better than Y) is the probability of improvement of Agarwal et al. (2021): \
         the chance that a run of X beats a run of Y, ties counting half, with a bootstrap CI that resamples seeds \
         (both learners' runs of a seed together). Where every pair ties, the words say so instead of an interval of \
         zero width. Δ is the paired mean difference, X minus Y, each time capped at the budget.\n\
         - **Verdicts.** A claim **{}** when the CI of P(method better) lies above ½ and the CI of Δ excludes zero in \
         the claimed direction; it is **{}** in the mirror case; otherwise it is **{}**, with the reason ({}; {}; \
         {}); it is **{}** when the metric does not exist ({}) or the paper gives no criterion for it. A share \
         claim (Fig. 3) holds when the share's Wilson interval lies at or above the share the spec declares, and is \
         refuted when it lies below. Oracle-guided learners, which are told the exact distance, are bounds: no claim \
         is tested on them and no P matrix or ranking includes them.\n\
         - **Diagnosis.** Where a claim does not hold, the exact solution of the method's own objective (value \
         iteration of its reward plus its heuristic term over the moves its reduction leaves, `qpath solve`) tells \
         why: {}, or {}, or {}.\n\
         - **Power.** Beside each claim, its MDE: the smallest difference in converged share (in percentage points) \
         that its seeds detect, by a \
         two-sided test at the 95% level with 80% power at the worst case of a share of one half.\n\
         - **Map sets.** The score of a run is optimal length / greedy path length after training, zero when the greedy \
         path does not reach the goal; per group of maps the IQM (interquartile mean), with the mean and the share \
         of runs that reach the goal beside it because the score is close to a yes/no quantity; 95% stratified \
         bootstrap CIs (seeds resampled within each map). The maps are fixed, so these CIs are over seeds only. The \
         *trap condition* of a map: whether its start reaches the goal by always-closer (Euclidean) moves.\n",
        Verdict::Holds.name(),
        Verdict::Refuted.name(),
        Verdict::Inconclusive.name(),
        Reason::BothFail.words(),
        Reason::AllTied.words(),
        Reason::CannotSeparate.words(),
        Verdict::NotTestable.name(),
        Reason::MethodNoPath.words(),
        Diagnosis::ObjectiveWrong.words(),
        Diagnosis::LearningSlow.words(),
        Diagnosis::Learns.words(),
    );
}
