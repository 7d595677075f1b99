//! Distance-to-goal heuristics D(s, g), precomputed per state.

use qpath_environments::Mdp;

/// How a learner measures distance to the goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Heuristic {
    /// Straight-line distance, the paper's D (Eq. 10).
    Euclidean,
    /// City-block distance.
    Manhattan,
    /// 8-connected free-space distance.
    Octile,
    /// The exact shortest-path length (the oracle): an upper bound on what any heuristic can
    /// know, included to separate "the heuristic is uninformed" from "the method is weak".
    Geodesic,
}

impl Heuristic {
    /// Every heuristic with its spec name.
    pub const NAMES: [(&'static str, Heuristic); 4] = [
        ("euclidean", Heuristic::Euclidean),
        ("manhattan", Heuristic::Manhattan),
        ("octile", Heuristic::Octile),
        ("geodesic", Heuristic::Geodesic),
    ];

    /// D(s, goal) for every state. Cells the goal cannot be reached from get the largest
    /// finite geodesic distance plus one, so comparisons stay finite.
    pub fn distances(self, mdp: &Mdp) -> Vec<f64> {
        let grid = mdp.grid();
        let goal = grid.cell(mdp.goal());
        let oracle = mdp.oracle().lengths();
        let unreachable = oracle
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max)
            + 1.0;
        (0..mdp.n_states())
            .map(|state| {
                let cell = grid.cell(state);
                match self {
                    Heuristic::Euclidean => cell.euclidean(goal),
                    Heuristic::Manhattan => cell.manhattan(goal),
                    Heuristic::Octile => cell.octile(goal),
                    Heuristic::Geodesic if oracle[state].is_finite() => oracle[state],
                    Heuristic::Geodesic => unreachable,
                }
            })
            .collect()
    }
}
