//! `[[claims]]`: the paper's claims a spec tests, each a metric, the learners compared and the
//! direction the paper states, checked when the spec loads.

use super::{Learner, SpecError, file::ClaimFile};

/// What a claim measures, and so which way is "better".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClaimMetric {
    /// Episodes until the greedy path becomes and stays optimal, censored at the budget: fewer
    /// is better ("accelerates the speed of robot learning").
    EpisodesToOptimal,
    /// The greedy path's length after training, over the seeds where both reach the goal:
    /// shorter is better ("reduces the length of path").
    PathLength,
    /// The training cost (Eq. 12, the discounted return) over the last tenth of the episodes:
    /// higher is better.
    TrainingCost,
    /// When the training cost "becomes stable": the paper gives no criterion for it.
    CostStability,
    /// The share of drives among the movers that reach the goal with no collision, against a
    /// declared share (`at_least`): higher is better.
    DriveSuccess,
}

impl ClaimMetric {
    /// Every metric.
    pub const ALL: [ClaimMetric; 5] = [
        ClaimMetric::EpisodesToOptimal,
        ClaimMetric::PathLength,
        ClaimMetric::TrainingCost,
        ClaimMetric::CostStability,
        ClaimMetric::DriveSuccess,
    ];

    /// Its name in specs.
    pub fn name(self) -> &'static str {
        match self {
            ClaimMetric::EpisodesToOptimal => "episodes-to-optimal",
            ClaimMetric::PathLength => "path-length",
            ClaimMetric::TrainingCost => "training-cost",
            ClaimMetric::CostStability => "cost-stability",
            ClaimMetric::DriveSuccess => "drive-success",
        }
    }

    /// Whether it compares the method with another learner seed by seed.
    pub fn paired(self) -> bool {
        match self {
            ClaimMetric::EpisodesToOptimal
            | ClaimMetric::PathLength
            | ClaimMetric::TrainingCost
            | ClaimMetric::CostStability => true,
            ClaimMetric::DriveSuccess => false,
        }
    }
}

/// One claim of the paper, as a spec tests it.
#[derive(Debug, Clone, PartialEq)]
pub struct Claim {
    /// Unique in the spec; specs that test the same claim (at other budgets, on other maps) use
    /// the same id, and the report puts their verdicts side by side.
    pub id: String,
    /// The paper's words.
    pub text: String,
    /// Where they are in the paper.
    pub source: String,
    /// What is measured.
    pub metric: ClaimMetric,
    /// The learner that stands for the paper's method.
    pub method: usize,
    /// The learner it is compared with (paired metrics).
    pub against: Option<usize>,
    /// The share the method must reach ([`ClaimMetric::DriveSuccess`]).
    pub at_least: Option<f64>,
}

/// Checks `[[claims]]` against the spec's learners.
pub(super) fn validate_claims(
    claims: &[ClaimFile],
    learners: &[Learner],
    dynamic: bool,
    field: &impl Fn(&str, String) -> SpecError,
) -> Result<Vec<Claim>, SpecError> {
    let mut out: Vec<Claim> = Vec::new();
    for (index, claim) in claims.iter().enumerate() {
        let name = |key: &str| format!("claims[{index}].{key}");
        let learner = |key: &str, label: &str| {
            let found = super::labelled(learners, label).map_err(|why| field(&name(key), why))?;
            if learners[found].oracle_guided() {
                return Err(field(
                    &name(key),
                    format!(
                        "{label:?} is oracle-guided: a bound on what a heuristic can give, not a \
                         method a claim can test"
                    ),
                ));
            }
            Ok(found)
        };
        if claim.id.is_empty() || out.iter().any(|c| c.id == claim.id) {
            return Err(field(
                &name("id"),
                format!("{:?} is empty or used by an earlier claim", claim.id),
            ));
        }
        let metric = ClaimMetric::ALL
            .into_iter()
            .find(|m| m.name() == claim.metric)
            .ok_or_else(|| {
                field(
                    &name("metric"),
                    format!(
                        "unknown metric {:?} (expected one of: {})",
                        claim.metric,
                        ClaimMetric::ALL.map(ClaimMetric::name).join(", ")
                    ),
                )
            })?;
        let method = learner("method", &claim.method)?;
        let against = match (&claim.against, metric.paired()) {
            (Some(label), true) => {
                let against = learner("against", label)?;
                if against == method {
                    return Err(field(
                        &name("against"),
                        format!("compares {label:?} with itself"),
                    ));
                }
                Some(against)
            }
            (None, true) => {
                return Err(field(
                    &name("against"),
                    format!(
                        "metric {:?} compares two learners: name the other",
                        metric.name()
                    ),
                ));
            }
            (Some(_), false) => {
                return Err(field(
                    &name("against"),
                    format!(
                        "metric {:?} is not a comparison; remove `against`",
                        metric.name()
                    ),
                ));
            }
            (None, false) => None,
        };
        let at_least = match (claim.at_least, metric) {
            (Some(share), ClaimMetric::DriveSuccess) if share > 0.0 && share <= 1.0 => Some(share),
            (Some(share), ClaimMetric::DriveSuccess) => {
                return Err(field(
                    &name("at_least"),
                    format!("must be a share in (0, 1], found {share}"),
                ));
            }
            (None, ClaimMetric::DriveSuccess) => {
                return Err(field(
                    &name("at_least"),
                    "metric \"drive-success\" needs the share the method must reach".to_string(),
                ));
            }
            (Some(_), _) => {
                return Err(field(
                    &name("at_least"),
                    format!(
                        "only metric \"drive-success\" takes it, not {:?}",
                        metric.name()
                    ),
                ));
            }
            (None, _) => None,
        };
        if metric == ClaimMetric::DriveSuccess && !dynamic {
            return Err(field(
                &name("metric"),
                "\"drive-success\" needs [[environment.movers]] and [dynamic]".to_string(),
            ));
        }
        out.push(Claim {
            id: claim.id.clone(),
            text: claim.text.clone(),
            source: claim.source.clone(),
            metric,
            method,
            against,
            at_least,
        });
    }
    Ok(out)
}
