//! The yardstick the training loop is timed against: Q-learning written out by hand, sharing
//! nothing with the learners but the MDP.

use qpath_environments::Mdp;
use rand::{Rng as _, SeedableRng};

/// Runs `steps` steps of Q-learning (α = 0.01, γ = 0.9, ε = 0.1, Q₀ = 0) from `seed` with the
/// same work per step as the library's loop — one draw, ε-greedy with random ties, one update —
/// and none of its bookkeeping (no episode stats, visit counts or observer). Episodes restart at
/// the MDP's step cap. Returns the sum of the Q table, so the work cannot be optimised away.
pub fn bare_q_learning(mdp: &Mdp, steps: u64, seed: u64) -> f64 {
    let n_actions = mdp.n_actions();
    let step_cap = mdp.config().step_cap;
    let mut q = vec![0.0f64; mdp.n_states() * n_actions];
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    let (alpha, gamma, epsilon) = (0.01, 0.9, 0.1);
    let mut state = mdp.start();
    let mut in_episode = 0;
    for _ in 0..steps {
        let bits = rng.next_u64();
        let row = &q[state * n_actions..(state + 1) * n_actions];
        let action = if ((bits >> 11) as f64 / (1u64 << 53) as f64) < epsilon {
            ((bits & 0x7FF) as usize * n_actions) >> 11
        } else {
            let best = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let (mut ties, mut n_ties) = ([0usize; 8], 0);
            for (a, &value) in row.iter().enumerate() {
                if value == best {
                    ties[n_ties] = a;
                    n_ties += 1;
                }
            }
            ties[((bits & 0x7FF) as usize * n_ties) >> 11]
        };
        let outcome = mdp.step(state, action);
        let next_best = q[outcome.next * n_actions..(outcome.next + 1) * n_actions]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let target = if outcome.terminal {
            outcome.reward
        } else {
            outcome.reward + gamma * next_best
        };
        let entry = &mut q[state * n_actions + action];
        *entry += alpha * (target - *entry);
        in_episode += 1;
        state = if outcome.terminal || in_episode == step_cap {
            in_episode = 0;
            mdp.start()
        } else {
            outcome.next
        };
    }
    q.iter().sum()
}
