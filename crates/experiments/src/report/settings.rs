//! The settings table: what the paper states beside what this suite had to choose.
//!
//! [`PAPER`] is the one declared table of the paper's own values (docs/paper.md, "The paper's
//! settings"); it is the only place in the report's code where numbers are typed, and the
//! no-typed-numbers test skips this file for it alone. Every value in the suite's column is read
//! from the specs that ran.

use std::fmt::Write as _;

use qpath_algorithms::{EpsilonSchedule, Variant};

use crate::analysis::SpecOutcome;
use crate::scaling::SetOutcome;
use crate::spec::{ReportSection, Spec};

use super::feeding;
use super::format::table;

/// A row of the settings table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Setting {
    Map,
    Endpoints,
    Moves,
    Rates,
    QInit,
    Episodes,
    Cadence,
    StepCap,
    Collision,
    Weight,
    Seeds,
    Rnh,
    Elsewhere,
    Goal,
}

impl Setting {
    /// Its name in the table.
    fn name(self) -> &'static str {
        match self {
            Setting::Map => "map",
            Setting::Endpoints => "start, goal",
            Setting::Moves => "moves",
            Setting::Rates => "α, γ, ε",
            Setting::QInit => "Q₀",
            Setting::Episodes => "episodes",
            Setting::Cadence => "cadence",
            Setting::StepCap => "step cap",
            Setting::Collision => "collision",
            Setting::Weight => "heuristic weight",
            Setting::Seeds => "seeds",
            Setting::Rnh => "RNH-QL",
            Setting::Elsewhere => "α off the workshop",
            Setting::Goal => "goal",
        }
    }
}

/// The paper's values, by setting: `(setting, what the paper states)`. The suite's choice for
/// each is [`ours`].
const PAPER: [(Setting, &str); 14] = [
    (
        Setting::Map,
        "a 30 × 30 \"complicated packaging workshop\"; its figure is not available",
    ),
    (Setting::Endpoints, "(23,22) and (9,3)"),
    (Setting::Moves, "up, down, left, right"),
    (Setting::Rates, "0.01, 0.9, 0.1 (ε-greedy)"),
    (Setting::QInit, "not stated"),
    (Setting::Episodes, "5000 (Fig. 1), 20000 (Fig. 2)"),
    (
        Setting::Cadence,
        "path length recorded every 200 episodes (Fig. 1)",
    ),
    (Setting::StepCap, "not stated"),
    (
        Setting::Collision,
        "not stated: the reward is −1 when the robot moves to an obstacle",
    ),
    (Setting::Weight, "not stated"),
    (Setting::Seeds, "one run per method shown"),
    (
        Setting::Rnh,
        "the paper's ref. [9], known here from its abstract only",
    ),
    (
        Setting::Elsewhere,
        "not applicable: only the workshop is tested",
    ),
    (
        Setting::Goal,
        "the robot reselects the end position after an episode",
    ),
];

/// `α, γ, ε` of the first learner named `name` in `spec`.
fn common(spec: &Spec, name: &str) -> Option<String> {
    let (l, a) = spec
        .learners
        .iter()
        .find_map(|l| l.algorithm().filter(|a| a.name == name).map(|a| (l, a)))?;
    let c = &a.common;
    Some(format!(
        "α = {}, γ = {}, ε {} (`{}`)",
        c.alpha,
        c.gamma,
        epsilon(&c.epsilon),
        l.label
    ))
}

fn epsilon(e: &EpsilonSchedule) -> String {
    match e {
        EpsilonSchedule::Constant(e) => format!("= {e} throughout"),
        EpsilonSchedule::Linear {
            start,
            end,
            episodes,
        } => format!("from {start} to {end} linearly over {episodes} episodes"),
        EpsilonSchedule::Exponential {
            start,
            end,
            episodes,
        } => format!("from {start} toward {end} geometrically over {episodes} episodes"),
    }
}

/// The suite's choice for `setting`, read from the specs that ran.
fn ours(setting: Setting, fig1: &Spec, fig2: Option<&Spec>, sets: &[&Spec]) -> String {
    let grid = fig1.mdp.grid();
    let config = fig1.mdp.config();
    match setting {
        Setting::Map => format!(
            "{} × {} reconstructions drawn from the paper's description: `maps/workshop.map` (a concave bay \
             traps greedy descent) and `maps/workshop-open.map` (two doorways); a generated family of them",
            grid.width(),
            grid.height()
        ),
        Setting::Endpoints => format!(
            "{} and {} (x = column, y = row, from the top left)",
            grid.cell(fig1.mdp.start()),
            grid.cell(fig1.mdp.goal())
        ),
        Setting::Moves => format!("{}-connected", config.connectivity.n_actions()),
        Setting::Rates => common(fig1, "q-learning").unwrap_or_else(|| "—".to_string()),
        Setting::QInit => fig1.learners.first().map_or("—".to_string(), |l| {
            l.algorithm().map_or("—".to_string(), |a| {
                format!("{} for every entry", a.common.q_init)
            })
        }),
        Setting::Episodes => match fig2 {
            Some(fig2) => format!(
                "{} (`{}`), {} (`{}`)",
                fig1.episodes, fig1.name, fig2.episodes, fig2.name
            ),
            None => format!("{} (`{}`)", fig1.episodes, fig1.name),
        },
        Setting::Cadence => format!(
            "greedy path sampled every {} episodes; convergence checked after every episode",
            fig1.eval_every
        ),
        Setting::StepCap => format!("{} steps, then the episode is truncated", config.step_cap),
        Setting::Collision => format!(
            "`{}`: a move into a wall keeps the robot in place with −1, the episode goes on",
            config.collision.name()
        ),
        Setting::Weight => {
            let weights: Vec<String> = fig1
                .learners
                .iter()
                .filter_map(|l| match l.algorithm().map(|a| a.variant) {
                    Some(Variant::Improved(c)) if !l.oracle_guided() => Some(c.weight.to_string()),
                    _ => None,
                })
                .collect();
            let mut distinct: Vec<String> = Vec::new();
            for w in weights {
                if !distinct.contains(&w) {
                    distinct.push(w);
                }
            }
            format!(
                "w = {} in `{}`; the `weights` specs sweep it",
                distinct.join(" and "),
                fig1.name
            )
        }
        Setting::Seeds => format!("{} paired seeds per method (`{}`)", fig1.seeds, fig1.name),
        Setting::Rnh => format!(
            "reconstructed: Gaussian RBFs, semi-gradient Q-learning, potential-based shaping, ε {} \
             (docs/paper.md)",
            fig1.learners
                .iter()
                .filter_map(|l| l.algorithm())
                .find(|a| a.name == "rnh-ql")
                .map_or("—".to_string(), |a| epsilon(&a.common.epsilon))
        ),
        Setting::Elsewhere => {
            let alphas: Vec<String> = sets
                .iter()
                .filter_map(|s| {
                    let l = s
                        .learners
                        .iter()
                        .find_map(|l| l.algorithm().filter(|a| a.name == "q-learning"))?;
                    Some(format!("{} in `{}`", l.common.alpha, s.set.as_ref()?.set))
                })
                .collect();
            if alphas.is_empty() {
                "—".to_string()
            } else {
                format!("α = {}", alphas.join(", "))
            }
        }
        Setting::Goal => "one fixed start and goal per run, as Fig. 1–3 show".to_string(),
    }
}

/// The settings table, from the first spec of the Fig. 1 claim (and Fig. 2's).
pub(super) fn settings(
    md: &mut String,
    outcomes: &[SpecOutcome],
    sets: &[(SetOutcome, Vec<SpecOutcome>)],
) {
    let Some(fig1) = feeding(outcomes, ReportSection::Claims).first().copied() else {
        return;
    };
    let fig2 = feeding(outcomes, ReportSection::Cost)
        .first()
        .map(|o| &o.spec);
    let set_specs: Vec<&Spec> = sets
        .iter()
        .filter_map(|(_, members)| members.first().map(|m| &m.spec))
        .collect();
    let _ = writeln!(md, "## Settings\n");
    let _ = writeln!(
        md,
        "What the paper states, and what this suite runs where the paper is silent or its text cannot be used as \
         printed (docs/paper.md gives the reasons and what each choice decides):\n"
    );
    let rows: Vec<Vec<String>> = PAPER
        .iter()
        .map(|(setting, paper)| {
            vec![
                setting.name().to_string(),
                paper.to_string(),
                ours(*setting, &fig1.spec, fig2, &set_specs),
            ]
        })
        .collect();
    table(md, &["setting", "the paper", "this suite"], &rows);
}
