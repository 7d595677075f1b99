//! Greedy rollouts of a learned policy, and when a run converged.

use std::num::NonZeroUsize;

use qpath_environments::Mdp;

use crate::{EpisodeStats, Observer, Policy};

/// The path the greedy policy takes from the start.
#[derive(Debug, Clone, PartialEq)]
pub struct GreedyPath {
    /// States visited, the start first.
    pub states: Vec<usize>,
    /// Its length when it reaches the goal; `None` when it collides, loops or stalls.
    pub length: Option<f64>,
}

/// Follows the greedy action of `policy` (highest preference among allowed actions, lowest
/// action index on ties, so the rollout itself is deterministic) from the start. Fails on a
/// collision or on revisiting a state: a deterministic policy that revisits loops forever.
pub fn greedy_path(mdp: &Mdp, policy: &dyn Policy) -> GreedyPath {
    let mut visited = vec![false; mdp.n_states()];
    let mut state = mdp.start();
    let mut states = vec![state];
    let mut length = 0.0;
    visited[state] = true;
    while state != mdp.goal() {
        let Some(action) = greedy_action(mdp.n_actions(), policy, state) else {
            return GreedyPath {
                states,
                length: None,
            };
        };
        let Some(next) = mdp.target(state, action) else {
            return GreedyPath {
                states,
                length: None,
            };
        };
        length += mdp.action_cost(action);
        states.push(next);
        if visited[next] {
            return GreedyPath {
                states,
                length: None,
            };
        }
        visited[next] = true;
        state = next;
    }
    GreedyPath {
        states,
        length: Some(length),
    }
}

fn greedy_action(n_actions: usize, policy: &dyn Policy, state: usize) -> Option<usize> {
    (0..n_actions)
        .filter(|&a| policy.allowed(state, a))
        .fold(None, |best: Option<(usize, f64)>, a| {
            let value = policy.preference(state, a);
            match best {
                Some((_, v)) if v >= value => best,
                _ => Some((a, value)),
            }
        })
        .map(|(a, _)| a)
}

/// The first evaluation episode from which every later evaluation (it included) found a greedy
/// path within `tolerance` of `optimal`; `None` if the last evaluation did not.
/// `evaluations` are `(episode, greedy length)` in episode order.
pub fn converged_episode(
    evaluations: &[(usize, Option<f64>)],
    optimal: f64,
    tolerance: f64,
) -> Option<usize> {
    let within = |length: &Option<f64>| length.is_some_and(|l| l <= optimal + tolerance + 1e-9);
    let first_bad_from_end = evaluations.iter().rposition(|(_, l)| !within(l));
    match first_bad_from_end {
        None => evaluations.first().map(|(e, _)| *e),
        Some(i) => evaluations.get(i + 1).map(|(e, _)| *e),
    }
}

/// An [`Observer`] that rolls out the greedy path every `every` episodes, for
/// [`converged_episode`]: what `qpath train` and `qpath.train` (Python) report.
#[derive(Debug, Clone)]
pub struct GreedyEvaluations<'a> {
    mdp: &'a Mdp,
    every: NonZeroUsize,
    points: Vec<(usize, Option<f64>)>,
}

impl<'a> GreedyEvaluations<'a> {
    /// Evaluates on `mdp` after every `every`-th episode.
    pub fn new(mdp: &'a Mdp, every: NonZeroUsize) -> Self {
        Self {
            mdp,
            every,
            points: Vec::new(),
        }
    }

    /// `(episodes done, greedy length)` at every evaluation so far.
    pub fn points(&self) -> &[(usize, Option<f64>)] {
        &self.points
    }

    /// The first evaluation from which the greedy path stayed optimal (see [`converged_episode`]).
    pub fn converged_episode(&self) -> Option<usize> {
        converged_episode(&self.points, self.mdp.optimal_length(), 0.0)
    }
}

impl Observer for GreedyEvaluations<'_> {
    fn on_episode(
        &mut self,
        episode: usize,
        _: &EpisodeStats,
        _: &[usize],
        _: &[u32],
        policy: &dyn Policy,
    ) {
        if (episode + 1).is_multiple_of(self.every.get()) {
            self.points
                .push((episode + 1, greedy_path(self.mdp, policy).length));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convergence_is_the_start_of_the_last_good_run() {
        let evals = [
            (0, None),
            (10, Some(12.0)),
            (20, Some(10.0)),
            (30, Some(10.0)),
        ];
        assert_eq!(converged_episode(&evals, 10.0, 0.0), Some(20));
        assert_eq!(converged_episode(&evals, 10.0, 2.0), Some(10));
        assert_eq!(
            converged_episode(&[(0, Some(10.0)), (5, None)], 10.0, 0.0),
            None
        );
        assert_eq!(converged_episode(&[], 10.0, 0.0), None);
    }
}
