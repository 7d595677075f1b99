//! The vector lanes kernel: `kernel` steps lanes of one learner together, written once over
//! the operations of `vector`; `avx512` instantiates it in eight lanes of AVX-512 registers,
//! `avx2` in four of AVX2 registers. [`WideLearner`] is what a learner hands it
//! (`Agent::wide`).

#[cfg(target_arch = "x86_64")]
pub(super) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(super) mod avx512;
#[cfg(target_arch = "x86_64")]
pub(super) mod kernel;
#[cfg(target_arch = "x86_64")]
mod vector;

use super::QTable;

/// The learners the vector lanes kernels step (`avx512`, `avx2`, x86-64 only), by how they
/// bootstrap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) enum WideKind {
    /// From the next state's best value, plus the reward addend of `terms` when it has one
    /// (Q-learning; `improved-ql` and `shaped-ql` in the readings that add to the reward, among
    /// the moves their reduction allows).
    QLearning,
    /// From the value of the next action the behaviour policy takes.
    Sarsa,
    /// From the mean of the next state's values under the ε-greedy policy.
    ExpectedSarsa,
    /// A coin picks which table learns, from the other's value of its own best next action.
    DoubleQ,
    /// Q-learning acting on HAQL's biased preferences.
    Haql,
}

/// What the vector lanes kernels read and write of a learner.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct WideLearner<'a> {
    pub(crate) kind: WideKind,
    /// The Q table, 4 actions per state (Double Q's first).
    pub(crate) table: &'a mut [f64],
    /// Double Q's second table; empty for the others.
    pub(crate) second: &'a mut [f64],
    /// The reward addend of each (state, action), or empty for none.
    pub(crate) terms: &'a [f64],
    /// HAQL's preferred action per state (`u32::MAX` for none), or empty.
    pub(crate) preferred: &'a [u32],
    /// HAQL's ξ and η.
    pub(crate) bias: (f64, f64),
    /// Which moves a reduction allows, per (state, action), or empty for all.
    pub(crate) allowed: &'a [bool],
    /// The paper's reduction: the visited flag per state, and the states first visited this
    /// episode, which the kernel sets and adds to as the scalar `select` does.
    pub(crate) visits: Option<(&'a mut [u32], &'a mut Vec<usize>)>,
    pub(crate) epsilon: f64,
}

impl<'a> WideLearner<'a> {
    /// A learner of one table and no reward addend.
    pub(crate) fn single(kind: WideKind, table: &'a mut QTable, epsilon: f64) -> Self {
        Self {
            kind,
            table: &mut table.values,
            second: &mut [],
            terms: &[],
            preferred: &[],
            bias: (0.0, 0.0),
            allowed: &[],
            visits: None,
            epsilon,
        }
    }
}
