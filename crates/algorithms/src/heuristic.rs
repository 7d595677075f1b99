//! Distance-to-goal heuristics D(s, g), precomputed per state.

use qpath_environments::{Connectivity, Mdp};

/// How a learner measures distance to the goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Heuristic {
    /// Straight-line distance, the paper's D (Eq. 10).
    Euclidean,
    /// City-block distance.
    Manhattan,
    /// 8-connected free-space distance.
    Octile,
    /// The free-space distance of the map's own moves: Manhattan when they are 4-connected,
    /// octile when 8-connected. Exact on a map without obstacles.
    FreeSpace,
    /// The exact shortest-path length (the oracle): an upper bound on what any heuristic can
    /// know, included to separate "the heuristic is uninformed" from "the method is weak".
    Geodesic,
}

impl Heuristic {
    /// Every heuristic with its spec name.
    pub const NAMES: [(&'static str, Heuristic); 5] = [
        ("euclidean", Heuristic::Euclidean),
        ("manhattan", Heuristic::Manhattan),
        ("octile", Heuristic::Octile),
        ("free-space", Heuristic::FreeSpace),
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
                    Heuristic::FreeSpace => match mdp.config().connectivity {
                        Connectivity::Four => cell.manhattan(goal),
                        Connectivity::Eight => cell.octile(goal),
                    },
                    Heuristic::Geodesic if oracle[state].is_finite() => oracle[state],
                    Heuristic::Geodesic => unreachable,
                }
            })
            .collect()
    }

    /// Which states reach the goal by moves that always get strictly closer under this
    /// distance (the goal itself included). A method that prunes moves away from the goal can
    /// keep the goal reachable from the start only if the start is among them.
    pub fn descends_to_goal(self, mdp: &Mdp) -> Vec<bool> {
        let distances = self.distances(mdp);
        let mut order: Vec<usize> = (0..mdp.n_states())
            .filter(|&s| mdp.grid().is_free(mdp.grid().cell(s)))
            .collect();
        // Nearest first: a state's closer neighbours are decided before it.
        order.sort_by(|&a, &b| distances[a].total_cmp(&distances[b]));
        let mut descends = vec![false; mdp.n_states()];
        descends[mdp.goal()] = true;
        for state in order {
            descends[state] |= (0..mdp.n_actions()).any(|a| {
                mdp.target(state, a)
                    .is_some_and(|next| distances[next] < distances[state] && descends[next])
            });
        }
        descends
    }
}
