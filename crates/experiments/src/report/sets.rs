//! A map set's section: its families, aggregates, the trap condition as a predictor, growth
//! exponents and every map's row.

use std::fmt::Write as _;

use crate::aggregate::ScoreAggregate;
use qpath_algorithms::Heuristic;

use crate::analysis::{SpecOutcome, Verdict};
use crate::scaling::{MIN_FIT_MAPS, ScalingRow, SetOutcome};
use crate::stats::censored_median;
use crate::tables::first_seen;

use super::format::*;

/// A map set: how learning cost grows with the map, and the fitted exponents.
pub(super) fn set_section(md: &mut String, set: &SetOutcome, members: &[SpecOutcome]) {
    let _ = writeln!(md, "## `{}` — {}\n", set.name, set.title);
    let Some(first) = members.first() else {
        return;
    };
    let spec = &first.spec;
    let _ = writeln!(
        md,
        "Spec `{}`: {} maps, {} learners, {} seeds per map, at most {} episodes of at most {} steps, greedy path \
         sampled every {} episodes; statistics as in [Methods](#methods).\n",
        spec.path.display(),
        members.len(),
        spec.learners.len(),
        spec.seeds,
        spec.episodes,
        spec.mdp.config().step_cap,
        spec.eval_every,
    );
    if !set.exponents.is_empty() {
        exponent_table(md, set, members);
    }
    if set.rows.iter().any(|r| r.bay_depth.is_some()) {
        depth_table(md, set, members);
    }
    claims_table(md, members);
    family_table(md, set, members);
    aggregate_table(md, set, members);
    ranking_table(md, set, members);
    predictor_table(md, set, members);
    scaling_table(md, set);
}

/// A bay series: per depth, whether the start still reaches the goal by always-closer moves, and
/// per learner the converged share with its CI, the Kaplan–Meier median episodes, and a mark
/// where the exact optimum of the learner's own objective does not reach the goal.
fn depth_table(md: &mut String, set: &SetOutcome, members: &[SpecOutcome]) {
    let labels = members[0].spec.labels();
    let _ = writeln!(
        md,
        "The same map with a concave bay of growing depth between start and goal (at the smallest depth the map as it \
         is; each further depth blocks the bay's cap, then lengthens its arms by a cell toward the start). Per depth: whether the start is among the cells \
         that reach the goal by always-closer Euclidean moves (the trap condition), and per learner the share of \
         seeds converged [95% CI] and the Kaplan–Meier median episodes to convergence (— beyond the budget); ✗ marks \
         a learner whose own objective's exact optimum does not reach the goal (`tables/{}_depth.csv`):\n",
        set.name
    );
    let _ = writeln!(md, "| depth | start descends | {} |", labels.join(" | "));
    let _ = writeln!(md, "|---|---|{}", "---|".repeat(labels.len()));
    let mut depths: Vec<usize> = set.rows.iter().filter_map(|r| r.bay_depth).collect();
    depths.dedup();
    for depth in depths {
        let mine: Vec<&ScalingRow> = set
            .rows
            .iter()
            .filter(|r| r.bay_depth == Some(depth))
            .collect();
        let descends = mine.first().is_some_and(|r| r.start_descends);
        let cells: Vec<String> = mine
            .iter()
            .map(|r| {
                let mark = if r.objective_reaches_goal { "" } else { " ✗" };
                format!(
                    "{} ({}){mark}",
                    converged_share(r.time_to_optimal.as_ref()),
                    km_median(r.time_to_optimal.as_ref())
                )
            })
            .collect();
        let _ = writeln!(
            md,
            "| {depth} | {} | {} |",
            if descends { "yes" } else { "no" },
            cells.join(" | ")
        );
    }
    let _ = writeln!(md);
}

/// The claims the set's spec declares, evaluated on every map: on how many each verdict falls,
/// over all maps and split by the trap condition (whether the start reaches the goal by
/// always-closer moves), so a verdict that depends on the map's shape says so.
fn claims_table(md: &mut String, members: &[SpecOutcome]) {
    let Some(first) = members.first() else {
        return;
    };
    if first.analysis.claims.is_empty() {
        return;
    }
    let descends: Vec<bool> = members
        .iter()
        .map(|m| Heuristic::Euclidean.descends_to_goal(&m.spec.mdp)[m.spec.mdp.start()])
        .collect();
    let verdicts = [
        Verdict::Holds,
        Verdict::Refuted,
        Verdict::Inconclusive,
        Verdict::NotTestable,
    ];
    let count = |index: usize, side: Option<bool>| -> String {
        let on: Vec<&SpecOutcome> = members
            .iter()
            .zip(&descends)
            .filter(|(_, d)| side.is_none_or(|s| **d == s))
            .map(|(m, _)| m)
            .collect();
        let cells: Vec<String> = verdicts
            .iter()
            .map(|v| {
                let k = on
                    .iter()
                    .filter(|m| m.analysis.claims[index].verdict == *v)
                    .count();
                format!("{k}")
            })
            .collect();
        format!("{} of {}", cells.join(" / "), on.len())
    };
    let _ = writeln!(
        md,
        "The claims on each map ({}), over all maps and by the trap condition:\n",
        verdicts.map(Verdict::name).join(" / ")
    );
    let rows: Vec<Vec<String>> = first
        .analysis
        .claims
        .iter()
        .enumerate()
        .map(|(index, c)| {
            let against = c.claim.against.map_or(String::new(), |a| {
                format!(" vs {}", first.spec.learners[a].label)
            });
            vec![
                format!("`{}`{against}", c.claim.id),
                count(index, None),
                count(index, Some(true)),
                count(index, Some(false)),
            ]
        })
        .collect();
    table(
        md,
        &["claim", "all maps", "start descends", "start does not"],
        &rows,
    );
}

/// Per family and learner: the share of converged seeds over the family's maps, and the median
/// over those maps of the median env steps to convergence.
fn family_table(md: &mut String, set: &SetOutcome, members: &[SpecOutcome]) {
    let labels: Vec<&str> = members[0]
        .spec
        .learners
        .iter()
        .map(|l| l.label.as_str())
        .collect();
    let _ = writeln!(
        md,
        "Converged seeds per family, and in parentheses the median over its maps of the median env steps to \
         convergence (— where fewer than half converged):\n"
    );
    let _ = writeln!(md, "| family | maps | {} |", labels.join(" | "));
    let _ = writeln!(md, "|---|---|{}", "---|".repeat(labels.len()));
    for family in first_seen(set.rows.iter().map(|r| r.family.as_str())) {
        let maps = first_seen(
            set.rows
                .iter()
                .filter(|r| r.family == family)
                .map(|r| r.instance.as_str()),
        )
        .len();
        let cells: Vec<String> = (0..labels.len())
            .map(|learner| {
                let mine: Vec<&ScalingRow> = set
                    .rows
                    .iter()
                    .filter(|r| r.family == family && r.learner == learner)
                    .collect();
                let converged =
                    mine.iter().map(|r| r.converged).sum::<f64>() / mine.len().max(1) as f64;
                let medians: Vec<Option<f64>> = mine.iter().map(|r| r.env_steps_median).collect();
                let steps =
                    censored_median(&medians).map_or("—".to_string(), |m| format!("{m:.0}"));
                format!("{:.0}% ({steps})", 100.0 * converged)
            })
            .collect();
        let _ = writeln!(md, "| {family} | {maps} | {} |", cells.join(" | "));
    }
    let _ = writeln!(md);
}

/// The rliable aggregates: IQM of the normalised score per group and learner, and the
/// probability of improvement between learners over all maps (or the one group).
fn aggregate_table(md: &mut String, set: &SetOutcome, members: &[SpecOutcome]) {
    let scores = &set.aggregates.scores;
    let Some(first) = scores.first() else {
        return;
    };
    let labels = members[0].spec.labels();
    let groups = first_seen(scores.iter().map(|s| s.group.as_str()));
    let _ = writeln!(
        md,
        "Aggregate score of [Methods](#methods) ({} seeds per map; \
         `tables/{}_aggregates.csv`, performance profiles in `tables/{1}_profiles.csv`, the IQM score within \
         each budget of env steps and of value updates — the sample-efficiency curves — in \
         `tables/{1}_efficiency.csv`):\n",
        first.runs / first.maps.max(1),
        set.name
    );
    // Scores are group-major, learners in spec order within a group. The score is near yes/no,
    // so beside the IQM table stands the mean and the share of runs that reach the goal.
    let mut headers = vec!["group", "maps"];
    headers.extend(labels.iter().map(String::as_str));
    let rows = |cell: &dyn Fn(&ScoreAggregate) -> String| -> Vec<Vec<String>> {
        scores
            .chunks(labels.len())
            .map(|row| {
                let mut cells = vec![row[0].group.clone(), row[0].maps.to_string()];
                cells.extend(row.iter().map(cell));
                cells
            })
            .collect()
    };
    table(
        md,
        &headers,
        &rows(&|s| format!("{:.2} [{:.2}, {:.2}]", s.iqm.0, s.iqm.1, s.iqm.2)),
    );
    let _ = writeln!(md, "The same runs: mean score; runs that reach the goal.\n");
    table(md, &headers, &rows(&score_cell));
    let overall = groups.last().copied().unwrap_or_default();
    // Oracle-guided learners are bounds, not methods: they are not ranked against the others.
    let methods: Vec<usize> = (0..labels.len())
        .filter(|&l| !members[0].spec.learners[l].oracle_guided())
        .collect();
    let _ = writeln!(
        md,
        "P(row scores higher than column) over {overall}, oracle-guided learners left out \
         (`tables/{}_improvement.csv` has every group and learner):\n",
        set.name
    );
    let mut headers = vec!["P(row > column)"];
    headers.extend(methods.iter().map(|&l| labels[l].as_str()));
    let rows: Vec<Vec<String>> = methods
        .iter()
        .map(|&x| {
            let mut row = vec![labels[x].clone()];
            row.extend(methods.iter().map(|&y| {
                set.aggregates
                    .improvements
                    .iter()
                    .find(|i| i.group == overall && i.x == x && i.y == y)
                    .map_or("—".to_string(), |i| probability(i.p))
            }));
            row
        })
        .collect();
    table(md, &headers, &rows);
}

/// The learners (not oracle-guided) ranked by their IQM score over all maps (then their mean),
/// where learners the paired test cannot separate share a rank: the best unranked learner takes
/// the next rank, with every unranked learner whose P(best > it) has a 95% CI that holds ½; the rank after a group
/// of k is k further down ("1, 1, 3"), so an order that noise decides is not printed as one.
fn ranking_table(md: &mut String, set: &SetOutcome, members: &[SpecOutcome]) {
    let spec = &members[0].spec;
    let overall = "all maps";
    let score = |l: usize| {
        set.aggregates
            .scores
            .iter()
            .find(|s| s.group == overall && s.learner == l)
    };
    let iqm = |l: usize| score(l).map(|s| s.iqm);
    let p = |x: usize, y: usize| {
        set.aggregates
            .improvements
            .iter()
            .find(|i| i.group == overall && i.x == x && i.y == y)
            .map(|i| i.p)
    };
    let mut unranked: Vec<usize> = (0..spec.learners.len())
        .filter(|&l| !spec.learners[l].oracle_guided() && iqm(l).is_some())
        .collect();
    if unranked.len() < 2 {
        return;
    }
    // By IQM, then by the mean score where IQMs tie (many runs at the same score).
    let key = |l: usize| score(l).map_or((0.0, 0.0), |s| (s.iqm.0, s.mean.0));
    unranked.sort_by(|&a, &b| {
        let (a, b) = (key(a), key(b));
        b.0.total_cmp(&a.0).then(b.1.total_cmp(&a.1))
    });
    let tied = |best: usize, l: usize| p(best, l).is_some_and(|p| p.1 <= 0.5 && 0.5 <= p.2);
    let rows: Vec<Vec<String>> = ranks(&unranked, tied)
        .into_iter()
        .map(|(rank, best, l)| {
            let against = if l == best {
                "— (the rank's best)".to_string()
            } else {
                p(best, l).map_or("—".to_string(), probability)
            };
            vec![
                rank.to_string(),
                row_name(&spec.learners[l]),
                iqm(l).map_or("—".to_string(), estimate),
                against,
            ]
        })
        .collect();
    let _ = writeln!(
        md,
        "Ranking over all maps by IQM score (then mean score); learners whose P against their rank's best has a \
         95% CI holding ½ share its rank:\n"
    );
    table(
        md,
        &[
            "rank",
            "learner",
            "IQM score [95% CI]",
            "P(rank's best scores higher) [95% CI]",
        ],
        &rows,
    );
}

/// Competition ranks of `order` (best first): the first unranked learner opens a rank that every
/// later unranked learner `tied` to it shares; the next rank is counted past them ("1, 1, 3").
/// Returns `(rank, the rank's best, learner)` in rank order.
fn ranks(order: &[usize], tied: impl Fn(usize, usize) -> bool) -> Vec<(usize, usize, usize)> {
    let mut unranked = order.to_vec();
    let mut out = Vec::new();
    let mut rank = 1;
    while let Some(&best) = unranked.first() {
        let group: Vec<usize> = unranked
            .iter()
            .copied()
            .filter(|&l| l == best || tied(best, l))
            .collect();
        out.extend(group.iter().map(|&l| (rank, best, l)));
        rank += group.len();
        unranked.retain(|l| !group.contains(l));
    }
    out
}

/// A learner's converged share over the maps of a set where the start does (or does not) reach
/// the goal by always-closer moves, and how many maps that is; `None` where there are none.
fn converged_where(rows: &[ScalingRow], learner: usize, descends: bool) -> Option<(f64, usize)> {
    let side: Vec<f64> = rows
        .iter()
        .filter(|r| r.learner == learner && r.start_descends == descends)
        .map(|r| r.converged)
        .collect();
    (!side.is_empty()).then(|| (side.iter().sum::<f64>() / side.len() as f64, side.len()))
}

/// How well the trap condition (the start reaches the goal by always-closer Euclidean moves, or
/// not) predicts each learner's success over the maps of a set.
fn predictor_table(md: &mut String, set: &SetOutcome, members: &[SpecOutcome]) {
    let inside = set
        .rows
        .iter()
        .filter(|r| r.start_descends)
        .map(|r| r.instance.as_str());
    let (n_inside, n_all) = (
        first_seen(inside).len(),
        first_seen(set.rows.iter().map(|r| r.instance.as_str())).len(),
    );
    let _ = writeln!(
        md,
        "The trap condition as a predictor: the start descends on {n_inside} of {n_all} maps. Share of seeds \
         converged, over the maps on each side:\n"
    );
    let _ = writeln!(
        md,
        "| learner | start descends | start does not | objective reaches the goal on |"
    );
    let _ = writeln!(md, "|---|---|---|---|");
    for (index, learner) in members[0].spec.learners.iter().enumerate() {
        let mine: Vec<&ScalingRow> = set.rows.iter().filter(|r| r.learner == index).collect();
        let share = |descends: bool| {
            converged_where(&set.rows, index, descends)
                .map_or("—".to_string(), |(share, maps)| {
                    format!("{:.0}% ({maps} maps)", 100.0 * share)
                })
        };
        let objective = mine.iter().filter(|r| r.objective_reaches_goal).count();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {objective} of {} maps |",
            row_name(learner),
            share(true),
            share(false),
            mine.len()
        );
    }
    let _ = writeln!(md);
}

fn exponent_table(md: &mut String, set: &SetOutcome, members: &[SpecOutcome]) {
    let _ = writeln!(
        md,
        "Growth exponent k in *median env steps to convergence ∝ (free cells)^k* (the median over all seeds, a seed \
         that did not converge counting as infinite), least squares on log-log over the maps where at least half the \
         seeds converged, per map family (95% CI from Student's t):\n"
    );
    let _ = writeln!(
        md,
        "| family | learner | exponent k | 95% CI | R² | maps in fit |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    let families = first_seen(set.rows.iter().map(|r| r.family.as_str()));
    for family in families {
        for (index, learner) in members[0].spec.learners.iter().enumerate() {
            let label = &learner.label;
            match set
                .exponents
                .iter()
                .find(|e| e.family == family && e.learner == index)
            {
                Some(e) => {
                    let _ = writeln!(
                        md,
                        "| {family} | {label} | {:.2} | [{:.2}, {:.2}] | {:.3} | {} |",
                        e.slope, e.ci.0, e.ci.1, e.r2, e.points
                    );
                }
                None => {
                    let _ = writeln!(
                        md,
                        "| {family} | {label} | — (not fitted: fewer than {MIN_FIT_MAPS} map sizes where half the seeds converged) | | | |"
                    );
                }
            }
        }
    }
    let _ = writeln!(md);
}

fn scaling_table(md: &mut String, set: &SetOutcome) {
    let _ = writeln!(
        md,
        "<details><summary>Every map and learner</summary>\n\n\
         | map | free cells | optimal | learner | converged seeds [95% CI] | episodes to convergence: KM median [95% CI] | env steps to convergence (converged seeds) | Q table |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for row in &set.rows {
        let _ = writeln!(
            md,
            "| {} | {} | {:.0} | {} | {} | {} | {} | {:.0} KiB |",
            row.instance,
            row.free_cells,
            row.optimal_length,
            row.label,
            converged_share(row.time_to_optimal.as_ref()),
            km_median(row.time_to_optimal.as_ref()),
            mean_ci(row.env_steps.as_ref(), 0),
            row.q_table_bytes as f64 / 1024.0,
        );
    }
    let _ = writeln!(md, "\n</details>");
    let _ = writeln!(
        md,
        "\nTables: `tables/{0}_scaling.csv`, `tables/{0}_exponents.csv`, `tables/{0}_scaling_timing.csv` (wall time per run \
         and of one A* plan on the same map, the planner reference), and per map `tables/{0}-MAP_*`.\n",
        set.name
    );
    for figure in set.files.iter().filter(|f| f.ends_with(".png")) {
        let _ = writeln!(md, "![{figure}]({figure})\n");
    }
}

#[cfg(test)]
mod tests {
    use super::ranks;

    #[test]
    fn learners_the_test_cannot_separate_share_a_rank_and_the_next_rank_counts_past_them() {
        // 0 is best; 2 is tied with 0, 1 is not; 3 is tied with 1, the next rank's best.
        let tied = |best: usize, l: usize| matches!((best, l), (0, 2) | (1, 3));
        assert_eq!(
            ranks(&[0, 1, 2, 3], tied),
            vec![(1, 0, 0), (1, 0, 2), (3, 1, 1), (3, 1, 3)]
        );
        // Nobody tied: ranks 1, 2, 3.
        assert_eq!(
            ranks(&[5, 4, 6], |_, _| false),
            vec![(1, 5, 5), (2, 4, 4), (3, 6, 6)]
        );
        // Everybody tied with the best: one rank.
        assert_eq!(ranks(&[1, 0], |_, _| true), vec![(1, 1, 1), (1, 1, 0)]);
        assert!(ranks(&[], |_, _| true).is_empty());
    }
}
