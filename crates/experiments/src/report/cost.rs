//! The Fig. 2 evidence: training cost against the greedy policy's cost, and the collision rule.

use std::fmt::Write as _;

use qpath_environments::CollisionMode;

use crate::analysis::SpecOutcome;
use crate::spec::ReportSection;
use crate::stats::smoothing_window;

use super::format::*;
use super::{feeding, learner};

pub(super) fn cost_claim(md: &mut String, outcomes: &[SpecOutcome]) {
    let figures = feeding(outcomes, ReportSection::Cost);
    let Some(first) = figures.first() else {
        return;
    };
    let gamma = first
        .spec
        .learners
        .first()
        .and_then(|l| l.algorithm())
        .map_or(f64::NAN, |a| a.common.gamma);
    let optimal = first.spec.mdp.optimal_length();
    let _ = writeln!(md, "### Fig. 2: the cost value\n");
    let _ = writeln!(
        md,
        "The paper's cost value (Eq. 12) is read as the discounted return Σ γ^i r_i of a training episode. On `{}` \
         the goal's +1 arrives after at least {optimal:.0} steps, worth γ^{:.0} = {:.3} at γ = {gamma}, while a wall \
         bump in the first steps costs up to −1: a training episode's cost is set almost entirely by its early \
         exploratory collisions, not by its path, and a learner that hugs walls on a good route scores below one that \
         wanders in the open. So the path is measured by the *greedy* policy's cost, γ^(L−1) for a collision-free \
         greedy path of length L (at the mean final length), beside the training cost; final cost = mean over the \
         last tenth of the episodes ({}-episode moving averages in the figures). *When* a curve \"becomes stable\" is \
         not tested: the paper gives no criterion, and any settling statistic measured against the curve's own final \
         level moves with the run's length, because at a constant ε the cost keeps drifting with the learned route.\n",
        first.spec.name,
        optimal - 1.0,
        gamma.powf(optimal - 1.0),
        smoothing_window(first.spec.episodes.get())
    );
    for fig2 in &figures {
        let _ = writeln!(md, "{}", spec_heading(&fig2.spec));
        let rows: Vec<Vec<String>> = (0..fig2.spec.learners.len())
            .map(|index| {
                let (learner, s) = learner(fig2, index);
                // The paper's γ for a learner whose runs came from elsewhere.
                let gamma = learner.algorithm().map_or(0.9, |a| a.common.gamma);
                let greedy_cost = s.final_path_length.map_or("—".to_string(), |l| {
                    format!("{:.4}", gamma.powf(l.mean - 1.0))
                });
                vec![
                    row_name(learner),
                    mean_ci(s.final_cost.as_ref(), 3),
                    mean_ci(s.collisions_per_episode.as_ref(), 2),
                    percent(s.training_success_rate.as_ref()),
                    share_of(s.final_success.as_ref()),
                    greedy_cost,
                ]
            })
            .collect();
        table(
            md,
            &[
                "method",
                "final training cost",
                "collisions / episode (all episodes)",
                "training episodes reaching goal",
                "greedy reaches goal [95% CI]",
                "greedy policy's cost",
            ],
            &rows,
        );
    }
}

pub(super) fn collision_choice(md: &mut String, outcomes: &[SpecOutcome]) {
    let mut columns = feeding(outcomes, ReportSection::Collision);
    columns.sort_by_key(|o| o.spec.mdp.config().collision != CollisionMode::Stay);
    if columns.len() < 2 {
        return;
    }
    let _ = writeln!(md, "### Collision semantics (docs/paper.md, Reading 5)\n");
    let _ = writeln!(
        md,
        "The paper does not say whether moving into an obstacle ends the episode. The same Fig. 1 setting under both \
         rules (share of training episodes that reach the goal / greedy policy reaches the goal at the end):\n"
    );
    let headers: Vec<String> = columns
        .iter()
        .map(|o| match o.spec.mdp.config().collision {
            CollisionMode::Stay => "`stay` (default)".to_string(),
            other => format!("`{}`", other.name()),
        })
        .collect();
    let _ = writeln!(md, "| method | {} |", headers.join(" | "));
    let _ = writeln!(md, "|---|{}", "---|".repeat(columns.len()));
    let index_in =
        |o: &SpecOutcome, label: &str| o.spec.learners.iter().position(|l| l.label == label);
    let rows = feeding(outcomes, ReportSection::Collision)[0];
    for row in &rows.spec.learners {
        let cells: Option<Vec<String>> = columns
            .iter()
            .map(|o| {
                let s = &o.analysis.learners[index_in(o, &row.label)?];
                Some(format!(
                    "{} / {}",
                    percent(s.training_success_rate.as_ref()),
                    share_of(s.final_success.as_ref())
                ))
            })
            .collect();
        if let Some(cells) = cells {
            let _ = writeln!(md, "| {} | {} |", row.label, cells.join(" | "));
        }
    }
    let _ = writeln!(
        md,
        "\nThe specs use `stay`: it is the rule under which standard Q-learning learns at all at the paper's α, which is \
         what the paper's Fig. 1 shows it doing.\n"
    );
}
