//! The objective a learner optimises, solved exactly by value iteration on the deterministic
//! MDP: tells "the objective is wrong" (its optimum does not reach the goal) from "the learning
//! is slow" (the optimum does, the learner does not, yet).

use qpath_environments::{Mdp, Outcome};

use crate::heuristic::Heuristic;
use crate::learners::{heuristic_terms, reduced_moves};
use crate::params::{Algorithm, HeuristicUse, ImprovedConfig, Variant};
use crate::{GreedyPath, Policy, greedy_path};

/// The exact fixed point of a learner's update rule and the greedy path it implies.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Q(s, a) at the fixed point, row-major by state, for the states the start can reach
    /// through the allowed moves (no other state's value enters the start's); `-inf` where a
    /// reduction deleted the move, NaN for the other moves of states the start cannot reach.
    pub q: Vec<f64>,
    /// The greedy rollout from the start on the learner's preference at that fixed point.
    pub path: GreedyPath,
    /// Value-iteration sweeps until no value changed any more (or the sweep cap).
    pub sweeps: usize,
}

/// A solved table read as a [`Policy`], with the learner's way of choosing among actions.
struct Solved {
    n_actions: usize,
    q: Vec<f64>,
    /// Added to Q when choosing (the action bias of `action-bias` and HAQL), else zeros.
    bias: Vec<f64>,
    allowed: Vec<bool>,
}

impl Policy for Solved {
    fn q(&self, state: usize, action: usize) -> f64 {
        self.q[state * self.n_actions + action]
    }
    fn preference(&self, state: usize, action: usize) -> f64 {
        let pair = state * self.n_actions + action;
        self.q[pair] + self.bias[pair]
    }
    fn allowed(&self, state: usize, action: usize) -> bool {
        self.allowed[state * self.n_actions + action]
    }
}

/// A cap for objectives that have no fixed point in floating point (γ = 1 with a negative
/// cycle). Otherwise the values settle bit for bit: the goal's reward reaches every state after
/// finitely many sweeps, and the geometric tails of cycles settle below an ulp (about 350
/// updates at γ = 0.9).
const MAX_SWEEPS: usize = 20_000;

/// How the backed-up value of a state is formed from its row of Q.
#[derive(Debug, Clone, Copy)]
enum Backup {
    /// max over allowed actions: Q-learning and its relatives.
    Greedy,
    /// The ε-greedy policy's expectation: SARSA and Expected SARSA with a fixed ε converge to
    /// the value of that policy, not of the greedy one.
    EpsilonGreedy(f64),
}

/// Value iteration of Q(s,a) = r(s,a) + extra(s,a) + γ·V(s′), V(s′) = 0 after a terminal step.
fn iterate(
    mdp: &Mdp,
    gamma: f64,
    extra: &[f64],
    allowed: &[bool],
    backup: Backup,
) -> (Vec<f64>, usize) {
    let (n_states, n_actions) = (mdp.n_states(), mdp.n_actions());
    let outcomes: Vec<_> = (0..n_states * n_actions)
        .map(|pair| mdp.step(pair / n_actions, pair % n_actions))
        .collect();
    let reached = reachable_from_start(mdp, &outcomes, allowed);
    // Gauss–Seidel in order of the distance to the goal, alternating outward and inward: a value
    // updated early in a sweep is used by the states after it, so the goal's reward crosses the
    // map, maze corridors included, in a few sweeps instead of one cell per sweep. Only the
    // states connected to the goal are swept: no move leads from them to the others (obstacle
    // cells, closed-off pockets), whose values, left at 0, would otherwise creep geometrically
    // toward the fixed point of a wall bump, −1/(1 − γ), for hundreds of sweeps after every
    // value that matters had stopped changing. Of those, only the states the start reaches
    // through allowed moves: a state's update reads only its successors' values, so theirs
    // change exactly as in a sweep of every state, and the start's value with them. The others
    // can be most of the map (a reduction that cuts the start off from it, or traps whose values
    // creep for hundreds of sweeps toward a cycle's fixed point): improved-QL's objective on
    // maze512-32-9 took 5.8 s, against 0.3 s for Q-learning's.
    let grid = mdp.grid();
    let distance = |s: usize| mdp.oracle().distance(grid.cell(s));
    let mut order: Vec<(f64, usize)> = (0..n_states)
        .filter(|&s| reached[s])
        .filter_map(|s| distance(s).map(|d| (d, s)))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let order: Vec<usize> = order.into_iter().map(|(_, s)| s).collect();
    let pairs = Pairs {
        outcomes: &outcomes,
        extra,
        allowed,
    };
    let (q, sweeps) = match n_actions {
        4 => sweep_to_fixed_point::<4>(&pairs, &order, n_states, gamma, backup),
        8 => sweep_to_fixed_point::<8>(&pairs, &order, n_states, gamma, backup),
        _ => unreachable!("grids have 4 or 8 moves"),
    };
    (unreached_as_nan(q, &reached, n_actions), sweeps)
}

/// Each pair of the MDP by state: its outcome, its heuristic term, and whether the move is
/// allowed.
struct Pairs<'a> {
    outcomes: &'a [Outcome],
    extra: &'a [f64],
    allowed: &'a [bool],
}

/// Gauss–Seidel sweeps over `order`, outward then inward, until one changes no value (or
/// [`MAX_SWEEPS`]); returns Q by state and the number of sweeps. `N` moves per state, as a
/// constant, so that a row is unrolled without a branch per move.
///
/// The sweep reads its tables in sweep order: rows by position in `order`, each pair as the
/// reward and the term summed once (`r + extra + γ·v` adds them first) and its successor's
/// position, with a sink whose value stays +0 for every successor that is not swept (its value
/// stays 0) and after a terminal step (γ·(+0) is what no future adds). A sweep then streams
/// through memory, forward or backward, where rows by state had it jump across tables larger
/// than this machine's L2 (on the 256×256 warehouse, 3.7 MB). The arithmetic is the same, in
/// the same order. With the masked rows of [`backed_up`], SARSA's objective on that map went
/// from 0.30 to 0.12 s (the best of 8–10 alternating runs).
fn sweep_to_fixed_point<const N: usize>(
    pairs: &Pairs<'_>,
    order: &[usize],
    n_states: usize,
    gamma: f64,
    backup: Backup,
) -> (Vec<f64>, usize) {
    let sink = order.len() as u32;
    let mut position = vec![sink; n_states];
    for (p, &state) in order.iter().enumerate() {
        position[state] = p as u32;
    }
    let rows = |state: usize| state * N..(state + 1) * N;
    let in_order = order.iter().flat_map(|&s| rows(s));
    let base: Vec<f64> = in_order
        .clone()
        .map(|pair| pairs.outcomes[pair].reward + pairs.extra[pair])
        .collect();
    let next: Vec<u32> = in_order
        .clone()
        .map(|pair| {
            let outcome = &pairs.outcomes[pair];
            if outcome.terminal {
                sink
            } else {
                position[outcome.next]
            }
        })
        .collect();
    let allowed: Vec<bool> = in_order.map(|pair| pairs.allowed[pair]).collect();
    let mut q = vec![0.0; order.len() * N];
    let mut values = vec![0.0; order.len() + 1];
    let mut sweeps = MAX_SWEEPS;
    for sweep in 1..=MAX_SWEEPS {
        let mut changed = false;
        for i in 0..order.len() {
            let p = if sweep % 2 == 1 {
                i
            } else {
                order.len() - 1 - i
            };
            let row: &mut [f64; N] = (&mut q[p * N..][..N]).try_into().expect("N moves");
            for (a, value) in row.iter_mut().enumerate() {
                *value = base[p * N + a] + gamma * values[next[p * N + a] as usize];
            }
            let allowed: &[bool; N] = allowed[p * N..][..N].try_into().expect("N moves");
            let new = backed_up(row, allowed, backup);
            // Not a tolerance: the goal's reward is worth γ^L at distance L (1e-23 at L = 500),
            // so any absolute threshold would stop before it reached a far start. A sweep that
            // changes nothing also leaves `q` consistent with `values`.
            if new != values[p] {
                values[p] = new;
                changed = true;
            }
        }
        if !changed {
            sweeps = sweep;
            break;
        }
    }
    // Rows of states that were not swept keep Q = 0, as they always have.
    let mut by_state = vec![0.0; n_states * N];
    for (row, &state) in q.chunks_exact(N).zip(order) {
        by_state[rows(state)].copy_from_slice(row);
    }
    (by_state, sweeps)
}

/// The value a state backs up from its row of Q, over the allowed moves; 0 when none is allowed.
#[inline(always)]
fn backed_up<const N: usize>(row: &[f64; N], allowed: &[bool; N], backup: Backup) -> f64 {
    let (mut best, mut sum, mut open) = (f64::NEG_INFINITY, 0.0, 0usize);
    for (&v, &ok) in row.iter().zip(allowed) {
        // A masked move instead of a skipped one, with the same bits: the max with −∞ keeps
        // `best`, and `sum`, which starts at +0 and so is never −0, is unchanged by +0.
        best = best.max(if ok { v } else { f64::NEG_INFINITY });
        sum += if ok { v } else { 0.0 };
        open += usize::from(ok);
    }
    let value = match backup {
        Backup::Greedy => best,
        Backup::EpsilonGreedy(epsilon) => {
            // Dividing by a power of two is multiplying by its inverse, bit for bit, and a
            // multiplication costs a third of a division.
            let open = open.max(1);
            let share = epsilon * sum;
            let share = if open.is_power_of_two() {
                share * (1.0 / open as f64)
            } else {
                share / open as f64
            };
            (1.0 - epsilon) * best + share
        }
    };
    if value.is_finite() { value } else { 0.0 }
}

/// Which states the start reaches through allowed, non-terminal moves.
fn reachable_from_start(mdp: &Mdp, outcomes: &[Outcome], allowed: &[bool]) -> Vec<bool> {
    let n_actions = mdp.n_actions();
    let mut reached = vec![false; mdp.n_states()];
    reached[mdp.start()] = true;
    let mut stack = vec![mdp.start()];
    while let Some(state) = stack.pop() {
        for pair in state * n_actions..(state + 1) * n_actions {
            let outcome = &outcomes[pair];
            if allowed[pair] && !outcome.terminal && !reached[outcome.next] {
                reached[outcome.next] = true;
                stack.push(outcome.next);
            }
        }
    }
    reached
}

/// `q` with NaN in the rows of the states that were not solved (a deleted move's −∞ is set
/// after).
fn unreached_as_nan(mut q: Vec<f64>, reached: &[bool], n_actions: usize) -> Vec<f64> {
    for (row, &reached) in q.chunks_exact_mut(n_actions).zip(reached) {
        if !reached {
            row.fill(f64::NAN);
        }
    }
    q
}

/// Solves the objective of `algorithm` on `mdp`: its reward plus its heuristic term, over the
/// moves its search-space reduction leaves once every state reachable from the start has been
/// visited. For plain Q-learning (and Double Q, Dyna-Q, potential shaping, RNH-QL, whose
/// shaping is potential-based) that is the true optimum, so [`Solution::path`] is a shortest
/// path; for SARSA and Expected SARSA it is the value of the ε-greedy policy at the final ε; for
/// the literal Eq. 11 it is Q = H (the update never bootstraps).
pub fn solve(mdp: &Mdp, algorithm: &Algorithm) -> Solution {
    solve_objective(mdp, Objective::of(algorithm))
}

/// What [`solve`] solves for a learner. Learners with equal objectives have the same
/// [`Solution`], so a caller with several learners solves each objective once (a map set's
/// learners share two or three).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Objective {
    /// The MDP's reward with greedy backups: Q-learning, Double Q, Dyna-Q, and RNH-QL, whose
    /// shaping is potential-based.
    Greedy {
        /// The discount.
        gamma: f64,
    },
    /// The value of the ε-greedy policy at the final ε: SARSA and Expected SARSA.
    EpsilonGreedy {
        /// The discount.
        gamma: f64,
        /// The final exploration rate.
        epsilon: f64,
    },
    /// The MDP's reward, with HAQL's bias on the preferred move when choosing.
    Haql {
        /// The discount.
        gamma: f64,
        /// The distance that picks the preferred move.
        heuristic: Heuristic,
        /// The bias's scale ξ.
        xi: f64,
        /// The bias's margin η.
        eta: f64,
    },
    /// `improved-ql`'s reading: its heuristic term and its search-space reduction.
    Improved {
        /// The discount.
        gamma: f64,
        /// The reading.
        config: ImprovedConfig,
    },
}

impl Objective {
    /// The objective `algorithm` optimises.
    pub fn of(algorithm: &Algorithm) -> Self {
        let gamma = algorithm.common.gamma;
        match algorithm.variant {
            Variant::QLearning | Variant::DoubleQ | Variant::DynaQ { .. } | Variant::RnhQl(_) => {
                Self::Greedy { gamma }
            }
            Variant::Sarsa | Variant::ExpectedSarsa => Self::EpsilonGreedy {
                gamma,
                epsilon: algorithm.common.epsilon.at(usize::MAX),
            },
            Variant::Haql { heuristic, xi, eta } => Self::Haql {
                gamma,
                heuristic,
                xi,
                eta,
            },
            Variant::Improved(config) => Self::Improved { gamma, config },
        }
    }
}

/// [`solve`] for an [`Objective`].
pub fn solve_objective(mdp: &Mdp, objective: Objective) -> Solution {
    let n_pairs = mdp.n_states() * mdp.n_actions();
    let zeros = vec![0.0; n_pairs];
    let everything = vec![true; n_pairs];
    let (q, bias, allowed, sweeps) = match objective {
        Objective::Greedy { gamma } => {
            let (q, sweeps) = iterate(mdp, gamma, &zeros, &everything, Backup::Greedy);
            (q, zeros, everything, sweeps)
        }
        Objective::EpsilonGreedy { gamma, epsilon } => {
            let backup = Backup::EpsilonGreedy(epsilon);
            let (q, sweeps) = iterate(mdp, gamma, &zeros, &everything, backup);
            (q, zeros, everything, sweeps)
        }
        Objective::Haql {
            gamma,
            heuristic,
            xi,
            eta,
        } => {
            let (q, sweeps) = iterate(mdp, gamma, &zeros, &everything, Backup::Greedy);
            let preferred = crate::learners::haql_preferred(mdp, heuristic);
            let n_actions = mdp.n_actions();
            let bias = (0..n_pairs)
                .map(|pair| {
                    let (state, action) = (pair / n_actions, pair % n_actions);
                    if preferred[state] == Some(action) {
                        let row = &q[state * n_actions..(state + 1) * n_actions];
                        let best = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        xi * (best - q[pair] + eta)
                    } else {
                        0.0
                    }
                })
                .collect();
            (q, bias, everything, sweeps)
        }
        Objective::Improved { gamma, config } => {
            let distances = config.heuristic.distances(mdp);
            let terms =
                heuristic_terms(mdp, &distances, config.heuristic_use, config.weight, gamma);
            let allowed = reduced_moves(mdp, &config, &distances);
            match config.heuristic_use {
                HeuristicUse::Literal => (terms, zeros, allowed, 0),
                HeuristicUse::ActionBias => {
                    let (q, sweeps) = iterate(mdp, gamma, &zeros, &allowed, Backup::Greedy);
                    (q, terms, allowed, sweeps)
                }
                HeuristicUse::Bonus | HeuristicUse::Penalty | HeuristicUse::Potential => {
                    let (q, sweeps) = iterate(mdp, gamma, &terms, &allowed, Backup::Greedy);
                    (q, zeros, allowed, sweeps)
                }
            }
        }
    };
    let q: Vec<f64> = q
        .iter()
        .zip(&allowed)
        .map(|(v, ok)| if *ok { *v } else { f64::NEG_INFINITY })
        .collect();
    let solved = Solved {
        n_actions: mdp.n_actions(),
        q,
        bias,
        allowed,
    };
    let path = greedy_path(mdp, &solved);
    Solution {
        q: solved.q,
        path,
        sweeps,
    }
}
