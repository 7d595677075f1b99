//! The first screen: one row per declared claim and place it is tested, the three reproduced
//! figures under it, and each claim's verdict at every budget it is tested at.

use std::fmt::Write as _;

use crate::analysis::{ClaimOutcome, Reason, SpecOutcome, Verdict};
use crate::scaling::SetOutcome;
use crate::spec::{ClaimMetric, FigureKind, ReportSection};
use crate::tables::first_seen;

use super::feeding;
use super::format::{probability, share, table};

/// A claim's verdict on one spec, or over the maps of a set.
struct Row<'a> {
    claim: &'a ClaimOutcome,
    /// The claim's id and the learner it is compared with.
    name: String,
    place: String,
    verdict: String,
    evidence: String,
    why: String,
}

/// `+12 [+3, +20]` with the metric's unit.
fn signed(d: (f64, f64, f64), digits: usize) -> String {
    format!(
        "{:+.*} [{:+.*}, {:+.*}]",
        digits, d.0, digits, d.1, digits, d.2
    )
}

/// The evidence cell of one spec's claim: the shares, P(better) and the paired difference.
fn evidence(c: &ClaimOutcome) -> String {
    let mut parts = Vec::new();
    let (k, n) = c.method_share;
    match c.claim.metric {
        ClaimMetric::DriveSuccess => {
            parts.push(format!("succeeded {}", share(k, n)));
            if let Some(at_least) = c.claim.at_least {
                parts.push(format!("needed at least {:.0}%", 100.0 * at_least));
            }
        }
        ClaimMetric::CostStability => {}
        ClaimMetric::EpisodesToOptimal | ClaimMetric::PathLength | ClaimMetric::TrainingCost => {
            if let Some((ka, na)) = c.against_share {
                parts.push(format!("converged {k}/{n} vs {ka}/{na}"));
            }
        }
    }
    let (better, unit, digits) = match c.claim.metric {
        ClaimMetric::EpisodesToOptimal => ("sooner", " episodes", 0),
        ClaimMetric::PathLength => ("shorter", " cells", 1),
        ClaimMetric::TrainingCost => ("higher", "", 3),
        ClaimMetric::CostStability | ClaimMetric::DriveSuccess => ("", "", 0),
    };
    if c.reason == Reason::AllTied {
        parts.push(format!("all {} pairs tied", c.n));
    } else if let (Some(p), Some(d)) = (c.p_better, c.difference) {
        let ties = if c.ties > 0 && p.1 != p.2 {
            format!(" ({} of {} pairs tied)", c.ties, c.n)
        } else {
            String::new()
        };
        parts.push(format!("P({better}) = {}{ties}", probability(p)));
        parts.push(format!("Δ = {}{unit} (n = {})", signed(d, digits), c.n));
    }
    if c.claim.metric != ClaimMetric::CostStability {
        parts.push(format!("MDE {:.0} pts", 100.0 * c.detectable));
    }
    if parts.is_empty() {
        "—".to_string()
    } else {
        parts.join("; ")
    }
}

/// The "why" cell: the reason where the data do not decide, and the diagnosis where the claim
/// does not hold.
fn why(c: &ClaimOutcome) -> String {
    let mut parts = Vec::new();
    if c.reason != Reason::Separated {
        parts.push(c.reason.words().to_string());
    }
    if let Some(d) = c.diagnosis {
        parts.push(d.words().to_string());
    }
    if parts.is_empty() {
        "—".to_string()
    } else {
        parts.join("; ")
    }
}

fn bold(verdict: Verdict) -> String {
    format!("**{}**", verdict.name())
}

/// `` `id` vs OTHER ``: the claim cell.
fn name(outcome: &SpecOutcome, c: &ClaimOutcome) -> String {
    match c.claim.against {
        Some(a) => format!("`{}` vs {}", c.claim.id, outcome.spec.learners[a].label),
        None => format!("`{}`", c.claim.id),
    }
}

/// Every spec's claims, and per set the verdict over its maps.
fn rows<'a>(
    outcomes: &'a [SpecOutcome],
    sets: &'a [(SetOutcome, Vec<SpecOutcome>)],
) -> Vec<Row<'a>> {
    let mut specs: Vec<&SpecOutcome> = outcomes
        .iter()
        .filter(|o| !o.analysis.claims.is_empty())
        .collect();
    specs.sort_by_key(|o| (o.spec.report.order, o.spec.episodes));
    let mut rows: Vec<Row> = Vec::new();
    for outcome in specs {
        let map = outcome
            .spec
            .map_file
            .as_deref()
            .and_then(|m| m.file_stem())
            .map_or(String::new(), |m| format!("`{}`, ", m.to_string_lossy()));
        for c in &outcome.analysis.claims {
            rows.push(Row {
                claim: c,
                name: name(outcome, c),
                place: format!(
                    "{map}{} episodes (`{}`)",
                    outcome.spec.episodes, outcome.spec.name
                ),
                verdict: bold(c.verdict),
                evidence: evidence(c),
                why: why(c),
            });
        }
    }
    for (set, members) in sets {
        let Some(first) = members.first() else {
            continue;
        };
        for (index, c) in first.analysis.claims.iter().enumerate() {
            let on = |verdict: Verdict| {
                members
                    .iter()
                    .filter(|m| m.analysis.claims[index].verdict == verdict)
                    .count()
            };
            let counts = [
                Verdict::Holds,
                Verdict::Refuted,
                Verdict::Inconclusive,
                Verdict::NotTestable,
            ]
            .map(|v| format!("{} on {}", v.name(), on(v)))
            .join(", ");
            let improvement = c.claim.against.and_then(|y| {
                set.aggregates
                    .improvements
                    .iter()
                    .find(|i| i.group == "all maps" && i.x == c.claim.method && i.y == y)
            });
            let untestable = on(Verdict::NotTestable) == members.len();
            let (verdict, p) = match improvement {
                _ if untestable => (Verdict::NotTestable, None),
                Some(i) if i.p.1 > 0.5 => (Verdict::Holds, Some(i.p)),
                Some(i) if i.p.2 < 0.5 => (Verdict::Refuted, Some(i.p)),
                Some(i) => (Verdict::Inconclusive, Some(i.p)),
                None => (Verdict::NotTestable, None),
            };
            rows.push(Row {
                claim: c,
                name: name(first, c),
                place: format!(
                    "{} layouts of `{}`, {} episodes",
                    members.len(),
                    set.name,
                    first.spec.episodes
                ),
                verdict: format!("{} over the set", bold(verdict)),
                evidence: format!(
                    "per layout: {counts}; P(scores higher) over the layouts = {}",
                    p.map_or("—".to_string(), probability)
                ),
                why: if untestable {
                    "not testable on any layout".to_string()
                } else {
                    "from the score over the layouts".to_string()
                },
            });
        }
    }
    rows
}

/// The verdict table, the three figures, and the budget table.
pub(super) fn verdicts(
    md: &mut String,
    outcomes: &[SpecOutcome],
    sets: &[(SetOutcome, Vec<SpecOutcome>)],
) {
    let rows = rows(outcomes, sets);
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(md, "## Verdicts\n");
    let ids = first_seen(rows.iter().map(|r| r.claim.claim.id.as_str()));
    let words: Vec<String> = ids
        .iter()
        .map(|id| {
            let c = &rows
                .iter()
                .find(|r| r.claim.claim.id == *id)
                .unwrap()
                .claim
                .claim;
            format!("`{id}`: \"{}\" ({})", c.text, c.source)
        })
        .collect();
    let _ = writeln!(
        md,
        "Each claim of the paper as a spec declares it (`[[claims]]`), the method being the paper's improved Q-learning \
         as read here (`improved-QL`), judged by the rule in [Methods](#methods): P = probability that the method is \
         better (ties counted ½), Δ = paired mean difference (method minus the other), MDE = the smallest difference in \
         converged share the seeds detect, 95% CIs. Claims: {}.\n",
        words.join("; ")
    );
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.name.clone(),
                r.place.clone(),
                r.verdict.clone(),
                r.evidence.clone(),
                r.why.clone(),
            ]
        })
        .collect();
    table(
        md,
        &["claim", "where tested", "verdict", "evidence", "why"],
        &cells,
    );
    figures(md, outcomes);
    budgets(md, outcomes);
}

/// Fig. 1, 2 and 3 as reproduced: the first spec of each claim section that draws the figure.
fn figures(md: &mut String, outcomes: &[SpecOutcome]) {
    let mut shown = Vec::new();
    for (section, kind, caption) in [
        (
            ReportSection::Claims,
            FigureKind::Steps,
            "Fig. 1 reproduced",
        ),
        (ReportSection::Cost, FigureKind::Cost, "Fig. 2 reproduced"),
        (
            ReportSection::Dynamic,
            FigureKind::Dynamic,
            "Fig. 3 reproduced",
        ),
    ] {
        let file = feeding(outcomes, section).into_iter().find_map(|o| {
            let wanted = format!("figures/{}_{}.png", o.spec.name, kind.name());
            o.files.iter().find(|f| **f == wanted).cloned()
        });
        if let Some(file) = file {
            shown.push(format!("![{caption}: {file}]({file})"));
        }
    }
    if !shown.is_empty() {
        let _ = writeln!(md, "{}\n", shown.join("\n"));
    }
}

/// Each claim tested on the same map at more than one budget: its verdict at each.
fn budgets(md: &mut String, outcomes: &[SpecOutcome]) {
    let mut tested: Vec<(&str, String, usize, Verdict)> = Vec::new();
    for o in outcomes {
        let map = o
            .spec
            .map_file
            .as_deref()
            .map_or(String::new(), |m| m.display().to_string());
        for c in &o.analysis.claims {
            tested.push((
                c.claim.id.as_str(),
                map.clone(),
                o.spec.episodes.get(),
                c.verdict,
            ));
        }
    }
    let mut budgets: Vec<usize> = tested.iter().map(|t| t.2).collect();
    budgets.sort_unstable();
    budgets.dedup();
    if budgets.len() < 2 {
        return;
    }
    let mut keys: Vec<(&str, String)> = Vec::new();
    for t in &tested {
        if !keys.iter().any(|k| k.0 == t.0 && k.1 == t.1) {
            keys.push((t.0, t.1.clone()));
        }
    }
    let rows: Vec<Vec<String>> = keys
        .iter()
        .filter(|(id, map)| tested.iter().filter(|t| t.0 == *id && t.1 == *map).count() > 1)
        .map(|(id, map)| {
            let mut row = vec![format!("`{id}`"), format!("`{map}`")];
            row.extend(budgets.iter().map(|b| {
                tested
                    .iter()
                    .find(|t| t.0 == *id && t.1 == *map && t.2 == *b)
                    .map_or("—".to_string(), |t| t.3.name().to_string())
            }));
            row
        })
        .collect();
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(md, "The same claims at each budget the paper uses:\n");
    let headers: Vec<String> = budgets.iter().map(|b| format!("{b} episodes")).collect();
    let mut all = vec!["claim", "map"];
    all.extend(headers.iter().map(String::as_str));
    table(md, &all, &rows);
}
