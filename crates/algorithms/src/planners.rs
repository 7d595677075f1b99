//! Grid planners — A*, Dijkstra, BFS — through the `pathfinding` crate, the optimality reference.

use ordered_float::OrderedFloat;
use qpath_environments::{Cell, Connectivity, Grid};

/// Which search to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Planner {
    /// A* with the free-space distance (Manhattan or octile) as its admissible heuristic.
    AStar,
    /// Dijkstra's algorithm.
    Dijkstra,
    /// Breadth-first search: fewest moves, so optimal in length only on 4-connected grids.
    Bfs,
}

impl Planner {
    /// Every planner, in a fixed order.
    pub const ALL: [Planner; 3] = [Planner::AStar, Planner::Dijkstra, Planner::Bfs];

    /// The planner's name as written in specs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Planner::AStar => "astar",
            Planner::Dijkstra => "dijkstra",
            Planner::Bfs => "bfs",
        }
    }

    /// The planner with this name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// A planned path, start and goal included.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPath {
    /// The cells from start to goal inclusive.
    pub cells: Vec<Cell>,
    /// Its length: 1 per straight move, √2 per diagonal.
    pub length: f64,
}

/// Plans from `start` to `goal`; `None` when the goal cannot be reached (or an endpoint is
/// blocked or off the grid).
pub fn plan(
    grid: &Grid,
    start: Cell,
    goal: Cell,
    connectivity: Connectivity,
    planner: Planner,
) -> Option<PlannedPath> {
    if !grid.is_free(start) || !grid.is_free(goal) {
        return None;
    }
    let successors = |cell: &Cell| {
        grid.neighbours(*cell, connectivity)
            .map(|(next, cost)| (next, OrderedFloat(cost)))
            .collect::<Vec<_>>()
    };
    let cells = match planner {
        Planner::AStar => {
            pathfinding::directed::astar::astar(
                &start,
                successors,
                |cell| OrderedFloat(connectivity.free_space_distance(*cell, goal)),
                |cell| *cell == goal,
            )?
            .0
        }
        Planner::Dijkstra => {
            pathfinding::directed::dijkstra::dijkstra(&start, successors, |cell| *cell == goal)?.0
        }
        Planner::Bfs => pathfinding::directed::bfs::bfs(
            &start,
            |cell| grid.neighbours(*cell, connectivity).map(|(next, _)| next),
            |cell| *cell == goal,
        )?,
    };
    let length = path_length(&cells);
    Some(PlannedPath { cells, length })
}

/// Length of a path of adjacent cells: 1 per straight move, √2 per diagonal.
pub fn path_length(cells: &[Cell]) -> f64 {
    cells
        .windows(2)
        .map(|w| {
            if w[0].x != w[1].x && w[0].y != w[1].y {
                std::f64::consts::SQRT_2
            } else {
                1.0
            }
        })
        .sum()
}

/// How a planner did on a MovingAI scenario file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenarioCheck {
    /// Scenarios planned.
    pub scenarios: usize,
    /// Those whose planned length matches the file's optimal length (to 1e-4: files print
    /// lengths with 5 to 8 decimals).
    pub matched: usize,
    /// The largest |planned − optimal|; infinite when some goal was not reached.
    pub max_abs_error: f64,
}

/// A scenario written for a map of another size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("scenario {line} is for a {}x{} map, but the map is {}x{}", expected.0, expected.1, found.0, found.1)]
pub struct ScenarioSizeError {
    /// 1-based scenario number.
    pub line: usize,
    /// The size the scenario expects.
    pub expected: (usize, usize),
    /// The map's size.
    pub found: (usize, usize),
}

/// Plans every scenario on `grid` and compares with its optimal length.
pub fn check_scenarios(
    grid: &Grid,
    scenarios: &[qpath_environments::Scenario],
    connectivity: Connectivity,
    planner: Planner,
) -> Result<ScenarioCheck, ScenarioSizeError> {
    let found = (grid.width(), grid.height());
    if let Some((index, s)) = scenarios
        .iter()
        .enumerate()
        .find(|(_, s)| (s.width, s.height) != found)
    {
        return Err(ScenarioSizeError {
            line: index + 1,
            expected: (s.width, s.height),
            found,
        });
    }
    let mut check = ScenarioCheck {
        scenarios: scenarios.len(),
        matched: 0,
        max_abs_error: 0.0,
    };
    for s in scenarios {
        let length = plan(grid, s.start, s.goal, connectivity, planner).map(|p| p.length);
        let error = length.map_or(f64::INFINITY, |l| (l - s.optimal_length).abs());
        if error <= 1e-4 {
            check.matched += 1;
        }
        check.max_abs_error = check.max_abs_error.max(error);
    }
    Ok(check)
}
