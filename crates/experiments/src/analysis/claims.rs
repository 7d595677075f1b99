//! The paper's claims evaluated: each declared claim of a spec ([`crate::spec::Claim`]) becomes a
//! typed [`Verdict`] with its evidence and, where it does not hold, a diagnosis from the exact
//! solution of the method's objective.
//!
//! The rule, for a paired metric: the claim *holds* when the 95% CI of P(method better) lies
//! above ½ and the CI of the paired difference excludes 0 in the claimed direction; it is
//! *refuted* in the mirror case; otherwise it is *inconclusive*, with the reason (both fail
//! within the budget, every pair tied, or the sample cannot separate them); and it is *not
//! testable as stated* when the metric does not exist (the path length of a learner whose greedy
//! path never reaches the goal) or the paper gives no criterion. A drive-success claim holds
//! when the Wilson interval of the share lies at or above the declared share, and is refuted when
//! it lies below.

use super::{Drive, ObjectiveCheck, Trained, runs_of};
use crate::runner::RunResult;
use crate::spec::{Claim, ClaimMetric, Spec};
use crate::stats::{Comparison, Z95, compare_censored, tail_mean, wilson};

/// The normal quantile of 80% power, for the power line.
pub(super) const Z80: f64 = 0.841_621_233_572_914_3;

/// What the evidence says of a claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The data show the claimed difference.
    Holds,
    /// The data show the opposite.
    Refuted,
    /// Neither, for the [`Reason`] given.
    Inconclusive,
    /// The metric does not exist here, or the paper gives no way to measure it.
    NotTestable,
}

impl Verdict {
    /// Its name in tables and the report.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::Refuted => "refuted",
            Verdict::Inconclusive => "inconclusive",
            Verdict::NotTestable => "not testable as stated",
        }
    }
}

/// Why a verdict is what it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// The intervals lie on one side: the verdict is the data's.
    Separated,
    /// Neither learner converges in any seed within the budget.
    BothFail,
    /// Every seed gives the two learners the same value.
    AllTied,
    /// The intervals straddle no difference.
    CannotSeparate,
    /// The method's greedy path never reaches the goal, so it has no length.
    MethodNoPath,
    /// The other learner's greedy path never reaches the goal.
    AgainstNoPath,
    /// The paper states no criterion for the claim.
    NoCriterion,
}

impl Reason {
    /// A few words for the report's "why" column.
    pub fn words(self) -> &'static str {
        match self {
            Reason::Separated => "the intervals lie on one side",
            Reason::BothFail => "both fail within the budget",
            Reason::AllTied => "every pair of seeds tied",
            Reason::CannotSeparate => "the seeds cannot separate them",
            Reason::MethodNoPath => "no greedy path of the method reaches the goal",
            Reason::AgainstNoPath => "no greedy path of the other reaches the goal",
            Reason::NoCriterion => "the paper gives no criterion",
        }
    }

    /// Its name in `*_claims.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Reason::Separated => "separated",
            Reason::BothFail => "both-fail",
            Reason::AllTied => "all-tied",
            Reason::CannotSeparate => "cannot-separate",
            Reason::MethodNoPath => "method-no-path",
            Reason::AgainstNoPath => "against-no-path",
            Reason::NoCriterion => "no-criterion",
        }
    }
}

/// Where the method fails, from the exact solution of its objective (`qpath solve`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Diagnosis {
    /// The exact optimum of the method's own objective never reaches the goal: no amount of
    /// learning helps.
    ObjectiveWrong,
    /// The optimum reaches the goal, and the method converges in fewer than half the seeds.
    LearningSlow,
    /// The method learns its objective; the other learner is simply as good or better.
    Learns,
}

impl Diagnosis {
    /// A few words for the report.
    pub fn words(self) -> &'static str {
        match self {
            Diagnosis::ObjectiveWrong => {
                "the objective is wrong (its optimum never reaches the goal)"
            }
            Diagnosis::LearningSlow => "the learning is slow (the optimum reaches the goal)",
            Diagnosis::Learns => "the method learns its objective",
        }
    }

    /// Its name in `*_claims.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Diagnosis::ObjectiveWrong => "objective-wrong",
            Diagnosis::LearningSlow => "learning-slow",
            Diagnosis::Learns => "learns",
        }
    }
}

/// One claim evaluated on one spec.
#[derive(Debug, Clone, PartialEq)]
pub struct ClaimOutcome {
    /// The claim, as the spec declares it.
    pub claim: Claim,
    /// The verdict.
    pub verdict: Verdict,
    /// Why.
    pub reason: Reason,
    /// Where the method fails, when the claim does not hold.
    pub diagnosis: Option<Diagnosis>,
    /// Seeds (or pairs, or drives) the verdict rests on.
    pub n: usize,
    /// P(method better than the other), ties half, with its 95% CI (paired metrics).
    pub p_better: Option<(f64, f64, f64)>,
    /// The paired mean difference, method minus other, in the metric's unit, with its 95% CI.
    pub difference: Option<(f64, f64, f64)>,
    /// Pairs in which the two tied.
    pub ties: usize,
    /// Seeds in which the method converged (or drives that succeeded), of how many.
    pub method_share: (usize, usize),
    /// Seeds in which the other learner converged, of how many.
    pub against_share: Option<(usize, usize)>,
    /// The smallest difference in converged share that the seeds can detect: a two-sided test at
    /// the 95% level with 80% power, at the worst case of a share of ½.
    pub detectable: f64,
}

/// The smallest difference in a share that `n` seeds per learner detect (two-sided 95%, 80%
/// power, normal approximation at a share of ½).
pub fn detectable_difference(n: usize) -> f64 {
    (Z95 + Z80) * (0.5 / n.max(1) as f64).sqrt()
}

/// The verdict of a paired comparison in which lower is better (`c` of method against other).
fn paired_verdict(c: &Comparison, ties: usize) -> (Verdict, Reason) {
    if c.improvement.1 > 0.5 && c.difference.2 < 0.0 {
        (Verdict::Holds, Reason::Separated)
    } else if c.improvement.2 < 0.5 && c.difference.1 > 0.0 {
        (Verdict::Refuted, Reason::Separated)
    } else if ties == c.n {
        (Verdict::Inconclusive, Reason::AllTied)
    } else {
        (Verdict::Inconclusive, Reason::CannotSeparate)
    }
}

/// Evaluates every claim of `spec` on its runs; `objectives` is the analysis's exact optimum of
/// each learner's objective (`None` when it never reaches the goal).
pub(super) fn evaluate(
    spec: &Spec,
    runs: &[RunResult],
    objectives: &[ObjectiveCheck],
    drives: &[Drive],
) -> Vec<ClaimOutcome> {
    spec.report
        .claims
        .iter()
        .map(|claim| evaluate_one(spec, claim, runs, objectives, drives))
        .collect()
}

fn evaluate_one(
    spec: &Spec,
    claim: &Claim,
    runs: &[RunResult],
    objectives: &[ObjectiveCheck],
    drives: &[Drive],
) -> ClaimOutcome {
    let budget = spec.episodes.get() as f64;
    let converged = |a: usize| -> Vec<Option<f64>> {
        runs_of(runs, a)
            .map(|r| r.converged_episode.map(|e| e as f64))
            .collect()
    };
    let events = |times: &[Option<f64>]| times.iter().filter(|t| t.is_some()).count();
    let mine = converged(claim.method);
    let method_share = (events(&mine), mine.len());
    let against_share = claim.against.map(|a| {
        let theirs = converged(a);
        (events(&theirs), theirs.len())
    });
    let mut outcome = ClaimOutcome {
        claim: claim.clone(),
        verdict: Verdict::Inconclusive,
        reason: Reason::CannotSeparate,
        diagnosis: None,
        n: mine.len(),
        p_better: None,
        difference: None,
        ties: 0,
        method_share,
        against_share,
        detectable: detectable_difference(mine.len()),
    };
    // Lower is better for every paired metric as passed to the comparison.
    let mut compare = |x: Vec<f64>, y: Vec<f64>, sign: f64| {
        let ties = x.iter().zip(&y).filter(|(a, b)| a == b).count();
        let as_times = |v: &[f64]| v.iter().map(|t| Some(sign * t)).collect::<Vec<_>>();
        if let Some(c) = compare_censored(&as_times(&x), &as_times(&y), f64::INFINITY) {
            let (verdict, reason) = paired_verdict(&c, ties);
            outcome.verdict = verdict;
            outcome.reason = reason;
            outcome.n = c.n;
            outcome.ties = ties;
            outcome.p_better = Some(c.improvement);
            let d = c.difference;
            // Back in the metric's own unit: the sign flips the interval's ends.
            outcome.difference = Some(if sign < 0.0 { (-d.0, -d.2, -d.1) } else { d });
        }
    };
    match claim.metric {
        ClaimMetric::EpisodesToOptimal => {
            let against = claim.against.expect("validated: paired");
            let theirs = converged(against);
            if events(&mine) == 0 && events(&theirs) == 0 {
                outcome.verdict = Verdict::Inconclusive;
                outcome.reason = Reason::BothFail;
            } else {
                let capped = |v: &[Option<f64>]| -> Vec<f64> {
                    v.iter().map(|t| t.unwrap_or(budget).min(budget)).collect()
                };
                compare(capped(&mine), capped(&theirs), 1.0);
            }
        }
        ClaimMetric::PathLength => {
            let against = claim.against.expect("validated: paired");
            let lengths = |a: usize| runs_of(runs, a).map(|r| r.final_length).collect::<Vec<_>>();
            let (x, y) = (lengths(claim.method), lengths(against));
            let pairs: Vec<(f64, f64)> = x
                .iter()
                .zip(&y)
                .filter_map(|(a, b)| Some(((*a)?, (*b)?)))
                .collect();
            if x.iter().all(Option::is_none) {
                outcome.verdict = Verdict::NotTestable;
                outcome.reason = Reason::MethodNoPath;
            } else if y.iter().all(Option::is_none) || pairs.is_empty() {
                outcome.verdict = Verdict::NotTestable;
                outcome.reason = Reason::AgainstNoPath;
            } else {
                let (x, y): (Vec<f64>, Vec<f64>) = pairs.into_iter().unzip();
                compare(x, y, 1.0);
            }
        }
        ClaimMetric::TrainingCost => {
            let against = claim.against.expect("validated: paired");
            let cost = |a: usize| {
                runs_of(runs, a)
                    .map(|r| {
                        tail_mean(
                            &r.episodes
                                .iter()
                                .map(|e| e.discounted_return)
                                .collect::<Vec<_>>(),
                        )
                    })
                    .collect::<Vec<_>>()
            };
            compare(cost(claim.method), cost(against), -1.0);
        }
        ClaimMetric::CostStability => {
            outcome.verdict = Verdict::NotTestable;
            outcome.reason = Reason::NoCriterion;
        }
        ClaimMetric::DriveSuccess => {
            let label = &spec.learners[claim.method].label;
            let mine: Vec<&Drive> = drives
                .iter()
                .filter(|d| d.trained != Trained::Planner && &d.method == label)
                .collect();
            let succeeded = mine.iter().filter(|d| d.execution.succeeded()).count();
            let (_, low, high) = wilson(succeeded, mine.len());
            let at_least = claim.at_least.expect("validated: drive-success has it");
            outcome.n = mine.len();
            outcome.method_share = (succeeded, mine.len());
            outcome.detectable = detectable_difference(mine.len());
            (outcome.verdict, outcome.reason) = if low >= at_least {
                (Verdict::Holds, Reason::Separated)
            } else if high < at_least {
                (Verdict::Refuted, Reason::Separated)
            } else {
                (Verdict::Inconclusive, Reason::CannotSeparate)
            };
        }
    }
    if outcome.verdict != Verdict::Holds {
        let (converged, n) = outcome.method_share;
        outcome.diagnosis = match objectives[claim.method] {
            ObjectiveCheck::Never => Some(Diagnosis::ObjectiveWrong),
            ObjectiveCheck::Reaches(_)
                if claim.metric != ClaimMetric::DriveSuccess && 2 * converged < n =>
            {
                Some(Diagnosis::LearningSlow)
            }
            ObjectiveCheck::Reaches(_) => Some(Diagnosis::Learns),
            // Runs made elsewhere: their objective is not solved, so no diagnosis.
            ObjectiveCheck::NotSolved => None,
        };
    }
    outcome
}
