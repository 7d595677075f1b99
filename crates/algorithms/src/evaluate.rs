//! Greedy rollouts of a learned policy, and the exact episode from which a run converged.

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

/// Whether the greedy path from the start reaches the goal with a length of at most `bound`.
/// Cheap enough to run after every episode: it stops at the first step past the bound, and since
/// every move costs at least 1 it needs no visited set (a loop runs past the bound).
pub fn greedy_reaches_within(mdp: &Mdp, policy: &dyn Policy, bound: f64) -> bool {
    let mut state = mdp.start();
    let mut length = 0.0;
    while state != mdp.goal() {
        let Some(action) = greedy_action(mdp.n_actions(), policy, state) else {
            return false;
        };
        let Some(next) = mdp.target(state, action) else {
            return false;
        };
        length += mdp.action_cost(action);
        if length > bound + 1e-9 {
            return false;
        }
        state = next;
    }
    true
}

/// An [`Observer`] that finds the exact episode from which a run's greedy path stayed optimal
/// (within a tolerance), by a [`greedy_reaches_within`] check after every episode, and samples
/// the greedy path length every `every` episodes for the learning curves. The convergence
/// episode does not depend on `every`: the same run gives the same answer at any cadence.
#[derive(Debug, Clone)]
pub struct GreedyEvaluations<'a> {
    mdp: &'a Mdp,
    every: NonZeroUsize,
    bound: f64,
    points: Vec<(usize, Option<f64>)>,
    optimal_since: Option<usize>,
}

impl<'a> GreedyEvaluations<'a> {
    /// Samples the greedy path on `mdp` after every `every`-th episode; a greedy path counts as
    /// optimal when it is at most `tolerance` longer than the optimum.
    pub fn new(mdp: &'a Mdp, every: NonZeroUsize, tolerance: f64) -> Self {
        Self {
            mdp,
            every,
            bound: mdp.optimal_length() + tolerance,
            points: Vec::new(),
            optimal_since: None,
        }
    }

    /// `(episodes done, greedy length)` at every sample so far.
    pub fn points(&self) -> &[(usize, Option<f64>)] {
        &self.points
    }

    /// The number of episodes after which the greedy path was optimal and stayed so through
    /// every later episode seen; `None` if it is not optimal after the last one.
    pub fn converged_episode(&self) -> Option<usize> {
        self.optimal_since
    }
}

impl Observer for GreedyEvaluations<'_> {
    fn wants_visits(&self) -> bool {
        false
    }

    fn on_episode(
        &mut self,
        episode: usize,
        _: &EpisodeStats,
        _: &[usize],
        _: &[u32],
        policy: &dyn Policy,
    ) {
        let done = episode + 1;
        if greedy_reaches_within(self.mdp, policy, self.bound) {
            self.optimal_since.get_or_insert(done);
        } else {
            self.optimal_since = None;
        }
        if done.is_multiple_of(self.every.get()) {
            self.points
                .push((done, greedy_path(self.mdp, policy).length));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qpath_environments::{Cell, CollisionMode, Connectivity, MdpConfig, parse_map};

    /// A policy that prefers one action everywhere.
    struct Prefer(usize);

    impl Policy for Prefer {
        fn q(&self, _: usize, action: usize) -> f64 {
            f64::from(u8::from(action == self.0))
        }
    }

    #[test]
    fn convergence_is_exact_whatever_the_sampling_cadence() {
        // A corridor: start at the left end, goal at the right; action 3 moves right.
        let grid = parse_map(".....\n", "corridor".as_ref()).unwrap();
        let config = MdpConfig {
            connectivity: Connectivity::Four,
            collision: CollisionMode::Stay,
            step_cap: 100,
        };
        let mdp = Mdp::new(grid, Cell::new(0, 0), Cell::new(4, 0), config).unwrap();
        let right = Prefer(3);
        let stuck = Prefer(2);
        assert!(greedy_reaches_within(&mdp, &right, 4.0));
        assert!(!greedy_reaches_within(&mdp, &right, 3.0));
        assert!(!greedy_reaches_within(&mdp, &stuck, 10.0));
        // Optimal after episodes 3, 5, 6, 7 (0-based 2, 4, 5, 6): converged from the 5th.
        let optimal = [false, false, true, false, true, true, true];
        for every in [1, 2, 3, 7] {
            let mut evaluations =
                GreedyEvaluations::new(&mdp, NonZeroUsize::new(every).unwrap(), 0.0);
            for (episode, good) in optimal.iter().enumerate() {
                let policy = if *good { &right } else { &stuck };
                evaluations.on_episode(episode, &EpisodeStats::default(), &[], &[], policy);
            }
            assert_eq!(evaluations.converged_episode(), Some(5), "every {every}");
            assert_eq!(evaluations.points().len(), optimal.len() / every);
        }
    }
}
