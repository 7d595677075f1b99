//! The Fig. 3 evidence: drives among the movers.

use std::fmt::Write as _;

use crate::analysis::{DriveSummary, LearnerSummary, SpecOutcome};
use crate::spec::DrivePlanner;

use super::format::*;

/// Fig. 3's claim, the drives among the movers: does the learned policy reach the goal
/// "without being trapped", and how does it compare with D* Lite?
pub(super) fn dynamic_claim(md: &mut String, outcome: &SpecOutcome) {
    let spec = &outcome.spec;
    let Some(dynamic) = &spec.dynamic else {
        return;
    };
    let rows = &outcome.analysis.drive_summaries;
    let _ = writeln!(
        md,
        "### Fig. 3: among moving obstacles (`{}`)\n\n\
         Claim (Fig. 3): the trained robot *reaches the global goal without being trapped* among fixed and dynamic \
         obstacles. {} movers ({}) share the workshop; every method drives from the start on the same {} traffic seeds \
         (patrol phases and walkers differ per seed), at most {} steps. Learned policies act greedily on Q and, when \
         the chosen cell will be taken or a mover would swap with the robot, take `{}` avoidance. D* Lite senses the \
         movers within {} cells (and the cell each will enter next) and replans; `astar` drives the static optimal \
         path blind, `astar-wait` waits when its next cell is taken. *Success* = goal reached with no collision. \
         A collision is counted and the drive goes on (a blind robot drives through; in online training a mover \
         collision instead keeps the robot in place with reward −1, like a wall). *Waits* are steps standing still, \
         whatever the reason: yielding to a mover, a greedy action into a wall, or D* Lite seeing no free path. Time \
         and length are over the drives that reached the goal (n of them).\n",
        spec.name,
        dynamic.movers.len(),
        dynamic
            .movers
            .iter()
            .map(|m| format!("`{}`", m.name()))
            .collect::<Vec<_>>()
            .join(", "),
        spec.seeds,
        dynamic.budget,
        dynamic.avoidance.name(),
        dynamic.sense_radius,
    );
    let _ = writeln!(
        md,
        "| method | success | goal reached | collisions / drive | waits / drive | time to goal (steps) | path length |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for s in rows {
        let method = match spec.learners.iter().find(|l| l.label == s.method) {
            Some(l) => row_name(l),
            None => s.method.clone(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} |",
            method,
            share_of(s.success.as_ref()),
            share_of(s.reached.as_ref()),
            mean_ci(s.collisions.as_ref(), 2),
            mean_ci(s.waits.as_ref(), 1),
            with_n(s.steps.as_ref(), 1),
            with_n(s.length.as_ref(), 1),
        );
    }
    // Drive summaries are in method order: the learners in spec order, then the planners.
    let success = |s: &DriveSummary| LearnerSummary::share(s.success.as_ref());
    let steps = |s: &DriveSummary| s.steps.map(|s| s.mean);
    let planner = |p: DrivePlanner| rows.iter().find(|s| s.method == p.name());
    let _ = writeln!(md);
    if let Some(index) = spec.report.method {
        let paper = &spec.learners[index].label;
        let drives = &rows[index];
        let reached = LearnerSummary::share(drives.reached.as_ref());
        let static_success =
            LearnerSummary::share(outcome.analysis.learners[index].final_success.as_ref());
        let why = if reached >= 0.999 {
            String::new()
        } else if static_success < 0.5 {
            format!(
                " In the other {:.0}% it is trapped before the goal; its greedy policy already fails on the static map \
                 in {:.0}% of seeds (stalls against a wall, loops, or has every move pruned).",
                100.0 * (1.0 - reached),
                100.0 * (1.0 - static_success)
            )
        } else {
            format!(
                " In the other {:.0}% it is trapped although its greedy policy reaches the goal on the static map in \
                 {:.0}% of seeds: the movers push it off that path.",
                100.0 * (1.0 - reached),
                100.0 * static_success
            )
        };
        let _ = writeln!(
            md,
            "- The paper's method as read here (**{paper}**) reaches the goal without a collision in **{:.0}%** of \
             drives (goal reached at all: {:.0}%).{why}",
            100.0 * success(drives),
            100.0 * reached,
        );
    }
    // Oracle-guided learners are bounds: the best *learned* policy is among the others.
    let best = rows[..spec.learners.len()]
        .iter()
        .zip(&spec.learners)
        .filter(|(_, l)| !l.oracle_guided())
        .map(|(s, _)| s)
        .max_by(|a, b| {
            success(a).total_cmp(&success(b)).then(
                steps(b)
                    .unwrap_or(f64::INFINITY)
                    .total_cmp(&steps(a).unwrap_or(f64::INFINITY)),
            )
        });
    if let (Some(best), Some(dstar), Some(astar)) = (
        best,
        planner(DrivePlanner::DStarLite),
        planner(DrivePlanner::AStar),
    ) {
        let _ = writeln!(
            md,
            "- Best learned policy: **{}**, {:.0}% success, {} steps to the goal; D* Lite: {:.0}% success, {} steps. \
             Blind A* on the static path: {:.0}% success ({} collisions per drive).",
            best.method,
            100.0 * success(best),
            steps(best).map_or("—".to_string(), |s| format!("{s:.1}")),
            100.0 * success(dstar),
            steps(dstar).map_or("—".to_string(), |s| format!("{s:.1}")),
            100.0 * success(astar),
            mean_ci(astar.collisions.as_ref(), 2),
        );
    }
    let _ = writeln!(
        md,
        "\nTables: `tables/{0}_drives.csv` (every drive), `tables/{0}_drive_summary.csv`. Figure `figures/{0}_dynamic.png` \
         shows the first traffic seed, `figures/{0}_drive.gif` animates it step by step, and the recording replays it on the `step` \
         timeline.\n",
        spec.name
    );
}
