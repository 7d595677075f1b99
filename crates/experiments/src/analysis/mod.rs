//! The analysis stage: everything a spec's outputs need, computed once from its runs.
//!
//! [`analyze`] is pure apart from one timing: it summarises every learner's runs into named
//! statistics, solves each learner's objective exactly, plans the reference path, drives the
//! planner baselines among the movers and rebuilds seed 0's traffic. Tables, figures, the
//! recording and the report read an [`Analysis`]; none of them runs a planner or rebuilds
//! traffic.

use std::time::Instant;

use qpath_algorithms::{
    Avoidance, Execution, HeuristicUse, Objective, PlannedPath, Planner, Variant, dstar_moves,
    execute, path_moves, plan, solve_objective,
};
use qpath_environments::{Mdp, Traffic};
use rayon::prelude::*;

mod claims;
pub use claims::{ClaimOutcome, Diagnosis, Reason, Verdict, detectable_difference};

use crate::runner::RunResult;
use crate::spec::{DrivePlanner, Learner, Spec};
use crate::stats::{
    CensoredSummary, Comparison, Summary, compare_censored, summarize, summarize_censored,
    tail_mean,
};

/// One learner's runs summarised over seeds. `None` where no run has a value (e.g. none
/// converged).
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerSummary {
    /// Greedy path length after training, over the seeds whose greedy path reaches the goal.
    pub final_path_length: Option<Summary>,
    /// Share of seeds whose greedy path reaches the goal after training.
    pub final_success: Option<Summary>,
    /// Episodes until the greedy path became and stayed optimal, over the converged seeds.
    pub converged_episode: Option<Summary>,
    /// Env steps before convergence, over the converged seeds.
    pub env_steps_to_convergence: Option<Summary>,
    /// Share of seeds that converged.
    pub converged: Option<Summary>,
    /// Share of training episodes that reached the goal.
    pub training_success_rate: Option<Summary>,
    /// Collisions per training episode.
    pub collisions_per_episode: Option<Summary>,
    /// Mean training cost over the last tenth of the episodes.
    pub final_cost: Option<Summary>,
    /// Env steps of the whole run.
    pub env_steps: Option<Summary>,
    /// Value updates of the whole run: env steps plus, for Dyna-Q, its planning updates.
    pub value_updates: Option<Summary>,
    /// Episodes to convergence over every seed, a seed that did not converge censored at the
    /// episode budget: converged share, Kaplan–Meier median and restricted mean, with CIs.
    pub time_to_optimal: Option<CensoredSummary>,
}

impl LearnerSummary {
    /// Summarises the runs of one learner; `budget` is the episodes of a run, `updates_per_step`
    /// the value updates per env step (1, or 1 + planning steps for Dyna-Q).
    pub fn of(runs: &[&RunResult], budget: usize, updates_per_step: u64) -> LearnerSummary {
        let over = |f: &dyn Fn(&RunResult) -> Option<f64>| {
            summarize(&runs.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
        };
        let flag = |b: bool| f64::from(u8::from(b));
        let costs = |r: &RunResult| -> Vec<f64> {
            r.episodes.iter().map(|e| e.discounted_return).collect()
        };
        LearnerSummary {
            final_path_length: over(&|r| r.final_length),
            final_success: over(&|r| Some(flag(r.final_length.is_some()))),
            converged_episode: over(&|r| r.converged_episode.map(|e| e as f64)),
            env_steps_to_convergence: over(&RunResult::env_steps_to_convergence),
            converged: over(&|r| Some(flag(r.converged_episode.is_some()))),
            training_success_rate: over(&|r| {
                Some(
                    r.episodes.iter().filter(|e| e.reached_goal).count() as f64
                        / r.episodes.len() as f64,
                )
            }),
            collisions_per_episode: over(&|r| {
                Some(
                    r.episodes.iter().map(|e| e.collisions).sum::<usize>() as f64
                        / r.episodes.len() as f64,
                )
            }),
            final_cost: over(&|r| Some(tail_mean(&costs(r)))),
            env_steps: over(&|r| Some(r.env_steps as f64)),
            value_updates: over(&|r| Some((r.env_steps * updates_per_step) as f64)),
            time_to_optimal: summarize_censored(
                &runs
                    .iter()
                    .map(|r| r.converged_episode.map(|e| e as f64))
                    .collect::<Vec<_>>(),
                budget as f64,
            ),
        }
    }

    /// `(metric name, summary)` in table order: the names are the `metric` column of
    /// `*_summary.csv` and appear nowhere else.
    pub fn metrics(&self) -> [(&'static str, Option<&Summary>); 10] {
        [
            ("final_path_length", self.final_path_length.as_ref()),
            ("final_success", self.final_success.as_ref()),
            ("converged_episode", self.converged_episode.as_ref()),
            (
                "env_steps_to_convergence",
                self.env_steps_to_convergence.as_ref(),
            ),
            ("converged", self.converged.as_ref()),
            ("training_success_rate", self.training_success_rate.as_ref()),
            (
                "collisions_per_episode",
                self.collisions_per_episode.as_ref(),
            ),
            ("final_cost", self.final_cost.as_ref()),
            ("env_steps", self.env_steps.as_ref()),
            ("value_updates", self.value_updates.as_ref()),
        ]
    }

    /// The mean of a share-valued summary, 0 when there is none.
    pub fn share(summary: Option<&Summary>) -> f64 {
        summary.map_or(0.0, |s| s.mean)
    }
}

/// How the policy of a drive came about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trained {
    /// A learner trained on the static map.
    Static,
    /// A learner trained among the movers.
    Online,
    /// A planner baseline.
    Planner,
}

impl Trained {
    /// Its name in the drives table.
    pub fn name(self) -> &'static str {
        match self {
            Trained::Static => "static",
            Trained::Online => "online",
            Trained::Planner => "planner",
        }
    }
}

/// One drive among the movers, of a learner's greedy policy or of a planner baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct Drive {
    /// The learner's label, or the planner's name.
    pub method: String,
    /// What drove.
    pub trained: Trained,
    /// 0-based seed index: which traffic it met.
    pub seed_index: usize,
    /// What happened.
    pub execution: Execution,
}

/// One method's drives summarised over the traffic seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSummary {
    /// The learner's label, or the planner's name.
    pub method: String,
    /// Share of drives that reached the goal with no collision.
    pub success: Option<Summary>,
    /// Share that reached the goal within the budget.
    pub reached: Option<Summary>,
    /// Collisions per drive.
    pub collisions: Option<Summary>,
    /// Steps standing still per drive.
    pub waits: Option<Summary>,
    /// Time steps to the goal, over the drives that got there.
    pub steps: Option<Summary>,
    /// Distance driven to the goal, over the drives that got there.
    pub length: Option<Summary>,
}

impl DriveSummary {
    fn of(method: &str, drives: &[&Execution]) -> DriveSummary {
        let all = |f: &dyn Fn(&Execution) -> f64| {
            summarize(&drives.iter().map(|d| f(d)).collect::<Vec<_>>())
        };
        let reached = |f: &dyn Fn(&Execution) -> f64| {
            summarize(
                &drives
                    .iter()
                    .filter(|d| d.reached)
                    .map(|d| f(d))
                    .collect::<Vec<_>>(),
            )
        };
        DriveSummary {
            method: method.to_string(),
            success: all(&|d| f64::from(u8::from(d.succeeded()))),
            reached: all(&|d| f64::from(u8::from(d.reached))),
            collisions: all(&|d| d.collisions as f64),
            waits: all(&|d| d.waits as f64),
            steps: reached(&|d| d.steps() as f64),
            length: reached(&|d| d.length),
        }
    }

    /// `(metric name, summary)` in table order (the `metric` column of `*_drive_summary.csv`).
    pub fn metrics(&self) -> [(&'static str, Option<&Summary>); 6] {
        [
            ("drive_success", self.success.as_ref()),
            ("drive_reached", self.reached.as_ref()),
            ("drive_collisions", self.collisions.as_ref()),
            ("drive_waits", self.waits.as_ref()),
            ("drive_steps", self.steps.as_ref()),
            ("drive_length", self.length.as_ref()),
        ]
    }
}

/// Everything a spec's outputs need from its runs.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// Per learner in spec order.
    pub learners: Vec<LearnerSummary>,
    /// Per learner in spec order: where the exact optimum of its objective on the static map
    /// leads ([`solve_objective`]).
    pub objectives: Vec<ObjectiveCheck>,
    /// Per learner, per seed: env steps to convergence, `None` for a seed that did not
    /// converge (the scaling fit needs the censored ones too).
    pub convergence_steps: Vec<Vec<Option<f64>>>,
    /// The pairs the spec's report compares (`report.compare`), as `(x, y, comparison)` of
    /// episodes to convergence censored at the budget.
    pub comparisons: Vec<(usize, usize, Comparison)>,
    /// Per learner, per seed: the normalised score of the final greedy path, optimal length /
    /// its length, 0 when it does not reach the goal ([`crate::aggregate`]).
    pub scores: Vec<Vec<f64>>,
    /// Per learner, per seed, per budget of [`efficiency_budgets`] in env steps and then in value
    /// updates ([`Spend::part`]): the score of the greedy path at the last evaluation within the
    /// budget (0 before the first), for the sample-efficiency curves of [`crate::aggregate`].
    pub efficiency: Vec<Vec<Vec<f64>>>,
    /// Per learner: mean wall time of a run (not deterministic).
    pub wall_seconds: Vec<f64>,
    /// Env steps per second per core over the runs (throughput, not compared).
    pub steps_per_second: f64,
    /// The optimal path on the static map (A*).
    pub reference: PlannedPath,
    /// Wall time of planning it (not deterministic): the planner's cost beside the learners'.
    pub reference_seconds: f64,
    /// Every drive among the movers: learners in spec order, then planners; empty when static.
    pub drives: Vec<Drive>,
    /// Per method (learners, then planners) over its drives.
    pub drive_summaries: Vec<DriveSummary>,
    /// The traffic of seed 0, which the figures and the recording show.
    pub traffic: Option<Traffic>,
    /// The paper's claims the spec declares, evaluated ([`claims`]).
    pub claims: Vec<ClaimOutcome>,
}

/// The budgets of the sample-efficiency curves: 10² to 10⁹, four per decade. One grid for every
/// map, so curves of maps of a family pool; a budget past a run's last step keeps the run's
/// final score.
pub fn efficiency_budgets() -> Vec<f64> {
    (0..=28).map(|k| 10f64.powf(2.0 + k as f64 / 4.0)).collect()
}

/// What a sample-efficiency budget counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spend {
    /// Steps in the environment.
    EnvSteps,
    /// Value updates: env steps plus Dyna-Q's replayed model updates.
    ValueUpdates,
}

impl Spend {
    /// Both, in the order their curves are stored (see [`score_curve`]).
    pub const ALL: [Spend; 2] = [Spend::EnvSteps, Spend::ValueUpdates];

    /// Its name in tables and file names.
    pub fn name(self) -> &'static str {
        match self {
            Spend::EnvSteps => "env_steps",
            Spend::ValueUpdates => "value_updates",
        }
    }

    /// Its name in prose and on axes.
    pub fn label(self) -> &'static str {
        match self {
            Spend::EnvSteps => "env steps",
            Spend::ValueUpdates => "value updates",
        }
    }

    /// Value updates per env step for a learner that makes `updates_per_step` of them.
    fn per_step(self, updates_per_step: u64) -> f64 {
        match self {
            Spend::EnvSteps => 1.0,
            Spend::ValueUpdates => updates_per_step as f64,
        }
    }

    /// Its part of a curve that holds one value per budget for each of [`Spend::ALL`], in that
    /// order.
    pub fn part<T>(self, curve: &[T]) -> &[T] {
        debug_assert_eq!(
            curve.len() % Spend::ALL.len(),
            0,
            "one value per budget and spend"
        );
        let n = curve.len() / Spend::ALL.len();
        let index = match self {
            Spend::EnvSteps => 0,
            Spend::ValueUpdates => 1,
        };
        &curve[index * n..(index + 1) * n]
    }
}

/// A run's score (optimal / greedy length, 0 when the greedy path fails) at each budget of
/// [`efficiency_budgets`]: that of its last greedy evaluation within the budget, 0 before the
/// first evaluation. The budgets count env steps, then again value updates (`updates_per_step`
/// per env step), one after the other ([`Spend::part`] takes one).
fn score_curve(run: &RunResult, optimal: f64, updates_per_step: u64) -> Vec<f64> {
    let mut spent = 0.0;
    let mut done = 0;
    // (env steps spent when the evaluation was taken, score) per evaluation.
    let evaluated: Vec<(f64, f64)> = run
        .evaluations
        .iter()
        .map(|&(episodes, length)| {
            spent += run.episodes[done..episodes]
                .iter()
                .map(|e| e.steps as f64)
                .sum::<f64>();
            done = episodes;
            (spent, length.map_or(0.0, |l| optimal / l))
        })
        .collect();
    let budgets = efficiency_budgets();
    Spend::ALL
        .iter()
        .flat_map(|spend| {
            let per_step = spend.per_step(updates_per_step);
            budgets.iter().map(move |&budget| (budget, per_step))
        })
        .map(|(budget, per_step)| {
            evaluated
                .iter()
                .take_while(|(steps, _)| steps * per_step <= budget)
                .last()
                .map_or(0.0, |&(_, score)| score)
        })
        .collect()
}

/// The runs of learner `index`, in seed order.
pub fn runs_of(runs: &[RunResult], index: usize) -> impl Iterator<Item = &RunResult> {
    runs.iter().filter(move |r| r.algorithm_index == index)
}

/// Analyses `runs` (in job order, as [`crate::runner::run_spec`] returns them) of `spec`.
pub fn analyze(spec: &Spec, runs: &[RunResult]) -> Analysis {
    let n = spec.learners.len();
    let grid = spec.mdp.grid();
    #[expect(
        clippy::disallowed_methods,
        reason = "the A* reference time of the *_timing table"
    )]
    let started = Instant::now();
    let reference = plan(
        grid,
        grid.cell(spec.mdp.start()),
        grid.cell(spec.mdp.goal()),
        spec.mdp.config().connectivity,
        Planner::AStar,
    )
    .expect("the spec checked that the goal is reachable");
    let reference_seconds = started.elapsed().as_secs_f64();
    let mut drives: Vec<Drive> = runs
        .iter()
        .filter_map(|r| {
            r.drive.as_ref().map(|execution| Drive {
                method: r.label.clone(),
                trained: if spec.learners[r.algorithm_index].online {
                    Trained::Online
                } else {
                    Trained::Static
                },
                seed_index: r.seed_index,
                execution: execution.clone(),
            })
        })
        .collect();
    drives.extend(planner_drives(spec, &reference));
    let mut methods: Vec<&str> = Vec::new();
    for drive in &drives {
        if !methods.contains(&drive.method.as_str()) {
            methods.push(&drive.method);
        }
    }
    let drive_summaries = methods
        .iter()
        .map(|method| {
            let mine: Vec<&Execution> = drives
                .iter()
                .filter(|d| d.method == *method)
                .map(|d| &d.execution)
                .collect();
            DriveSummary::of(method, &mine)
        })
        .collect();
    let total_steps: f64 = runs.iter().map(|r| r.env_steps as f64).sum();
    let total_seconds: f64 = runs.iter().map(|r| r.wall_s).sum();
    let budget = spec.episodes.get();
    let objectives = objective_lengths(&spec.mdp, &spec.learners);
    let claims = claims::evaluate(spec, runs, &objectives, &drives);
    let converged = |a: usize| -> Vec<Option<f64>> {
        runs_of(runs, a)
            .map(|r| r.converged_episode.map(|e| e as f64))
            .collect()
    };
    Analysis {
        learners: spec
            .learners
            .iter()
            .enumerate()
            .map(|(a, learner)| {
                LearnerSummary::of(
                    &runs_of(runs, a).collect::<Vec<_>>(),
                    budget,
                    learner.value_updates_per_step(),
                )
            })
            .collect(),
        comparisons: spec
            .report
            .compare
            .iter()
            .filter_map(|&(x, y)| {
                compare_censored(&converged(x), &converged(y), budget as f64).map(|c| (x, y, c))
            })
            .collect(),
        objectives,
        convergence_steps: (0..n)
            .map(|a| {
                runs_of(runs, a)
                    .map(RunResult::env_steps_to_convergence)
                    .collect()
            })
            .collect(),
        scores: (0..n)
            .map(|a| {
                runs_of(runs, a)
                    .map(|r| {
                        r.final_length
                            .map_or(0.0, |l| spec.mdp.optimal_length() / l)
                    })
                    .collect()
            })
            .collect(),
        efficiency: (0..n)
            .map(|a| {
                let updates = spec.learners[a].value_updates_per_step();
                runs_of(runs, a)
                    .map(|r| score_curve(r, spec.mdp.optimal_length(), updates))
                    .collect()
            })
            .collect(),
        wall_seconds: (0..n)
            .map(|a| {
                let times: Vec<f64> = runs_of(runs, a).map(|r| r.wall_s).collect();
                times.iter().sum::<f64>() / times.len().max(1) as f64
            })
            .collect(),
        steps_per_second: total_steps / total_seconds.max(1e-12),
        reference,
        reference_seconds,
        drives,
        drive_summaries,
        traffic: spec.traffic(0),
        claims,
    }
}

/// Every planner baseline of a dynamic spec on every seed's traffic, in (planner, seed) order;
/// empty for a static spec. `path` is the static optimal path the A* baselines drive.
/// The greedy path length at the exact optimum of each learner's objective, in learner order.
/// Each distinct objective is solved once (in parallel): QL, Double Q, Dyna-Q and RNH-QL share
/// one, SARSA and Expected SARSA another, and each was solved once per learner before.
fn objective_lengths(mdp: &Mdp, learners: &[Learner]) -> Vec<ObjectiveCheck> {
    let mut distinct: Vec<Objective> = Vec::new();
    // The slot of each learner's objective in `distinct`; `None` for external runs, whose
    // objective is not known here.
    let slots: Vec<Option<usize>> = learners
        .iter()
        .map(|learner| {
            let objective = Objective::of(learner.algorithm()?);
            Some(
                distinct
                    .iter()
                    .position(|d| *d == objective)
                    .unwrap_or_else(|| {
                        distinct.push(objective);
                        distinct.len() - 1
                    }),
            )
        })
        .collect();
    let lengths: Vec<Option<f64>> = distinct
        .par_iter()
        .map(|&objective| solve_objective(mdp, objective).path.length)
        .collect();
    slots
        .iter()
        .map(|slot| match slot.map(|s| lengths[s]) {
            Some(Some(length)) => ObjectiveCheck::Reaches(length),
            Some(None) => ObjectiveCheck::Never,
            None => ObjectiveCheck::NotSolved,
        })
        .collect()
}

/// Where the exact optimum of a learner's own objective leads (value iteration, `qpath solve`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectiveCheck {
    /// It reaches the goal, with this greedy path length.
    Reaches(f64),
    /// It never reaches the goal: the objective is wrong, whatever the learning.
    Never,
    /// Not solved: the runs came from elsewhere and their objective is not known here.
    NotSolved,
}

impl ObjectiveCheck {
    /// The optimum's path length, when it reaches the goal.
    pub fn length(self) -> Option<f64> {
        match self {
            ObjectiveCheck::Reaches(length) => Some(length),
            ObjectiveCheck::Never | ObjectiveCheck::NotSolved => None,
        }
    }
}

fn planner_drives(spec: &Spec, path: &PlannedPath) -> Vec<Drive> {
    let Some(dynamic) = &spec.dynamic else {
        return Vec::new();
    };
    let grid = spec.mdp.grid();
    let (start, goal) = (grid.cell(spec.mdp.start()), grid.cell(spec.mdp.goal()));
    let connectivity = spec.mdp.config().connectivity;
    let jobs: Vec<(DrivePlanner, usize)> = dynamic
        .planners
        .iter()
        .flat_map(|&p| (0..spec.seeds.get()).map(move |s| (p, s)))
        .collect();
    jobs.par_iter()
        .map(|&(planner, seed_index)| {
            let traffic = spec.traffic(seed_index).expect("dynamic spec");
            let budget = dynamic.budget;
            let execution = match planner {
                DrivePlanner::DStarLite => execute(
                    &traffic,
                    start,
                    goal,
                    budget,
                    dynamic.avoidance,
                    dstar_moves(grid, goal, connectivity, &traffic, dynamic.sense_radius),
                ),
                DrivePlanner::AStar | DrivePlanner::AStarWait => {
                    let avoidance = if planner == DrivePlanner::AStar {
                        Avoidance::Blind
                    } else {
                        Avoidance::Wait
                    };
                    execute(
                        &traffic,
                        start,
                        goal,
                        budget,
                        avoidance,
                        path_moves(path.cells.clone()),
                    )
                }
            };
            Drive {
                method: planner.name().to_string(),
                trained: Trained::Planner,
                seed_index,
                execution,
            }
        })
        .collect()
}

/// The `improved-ql` learners of a weight sweep, grouped by reading (in spec order), each with its
/// `(weight, learner index)` points sorted by weight. Shared by the figure and the report.
pub fn weight_sweep(spec: &Spec) -> Vec<(HeuristicUse, Vec<(f64, usize)>)> {
    let mut sweep: Vec<(HeuristicUse, Vec<(f64, usize)>)> = Vec::new();
    for (index, learner) in spec.learners.iter().enumerate() {
        if let Some(Variant::Improved(c)) = learner.algorithm().map(|a| a.variant) {
            match sweep
                .iter_mut()
                .find(|(reading, _)| *reading == c.heuristic_use)
            {
                Some((_, points)) => points.push((c.weight, index)),
                None => sweep.push((c.heuristic_use, vec![(c.weight, index)])),
            }
        }
    }
    for (_, points) in &mut sweep {
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    sweep
}

/// What one spec's run left for the report: the spec, its analysis and the files written.
#[derive(Debug, Clone)]
pub struct SpecOutcome {
    /// The validated spec.
    pub spec: Spec,
    /// Its analysis.
    pub analysis: Analysis,
    /// Output files written, relative to the output folder.
    pub files: Vec<String>,
}

#[cfg(test)]
mod tests {
    use qpath_algorithms::EpisodeStats;

    use super::*;

    #[test]
    fn a_score_curve_counts_env_steps_and_then_value_updates() {
        // Four episodes of 50 steps, evaluated after episodes 2 and 4: the greedy path fails at
        // the first evaluation (100 steps spent) and is 10 % too long at the second (200).
        let episode = EpisodeStats {
            steps: 50,
            ..EpisodeStats::default()
        };
        let run = RunResult {
            algorithm_index: 0,
            label: "dyna".to_string(),
            seed_index: 0,
            seed: 0,
            episodes: vec![episode; 4],
            evaluations: vec![(2, None), (4, Some(11.0))],
            final_path: Vec::new(),
            final_length: Some(11.0),
            converged_episode: None,
            env_steps: 200,
            wall_s: 0.0,
            snapshots: Vec::new(),
            drive: None,
        };
        let curve = score_curve(&run, 10.0, 11);
        let budgets = efficiency_budgets();
        let (steps, updates) = (
            Spend::EnvSteps.part(&curve),
            Spend::ValueUpdates.part(&curve),
        );
        assert_eq!((steps.len(), updates.len()), (budgets.len(), budgets.len()));
        // Budgets 100, 178, 316, …: within 178 env steps only the failed evaluation.
        assert_eq!(&steps[..3], &[0.0, 0.0, 10.0 / 11.0]);
        // 11 value updates per env step: 200 env steps are 2200 updates, past 10^3.25 = 1778.
        let at = |b: f64| budgets.iter().position(|&x| x >= b).unwrap();
        assert_eq!(updates[at(1778.0)], 0.0);
        assert_eq!(updates[at(3162.0)], 10.0 / 11.0);
        assert_eq!(updates[budgets.len() - 1], 10.0 / 11.0);
    }
}
