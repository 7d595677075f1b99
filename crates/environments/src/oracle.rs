//! The oracle: exact optimal lengths from every cell to the goal.

use ordered_float::OrderedFloat;

use crate::{Cell, Connectivity, Grid};

/// The exact optimal path length from every cell to one goal: BFS depth for 4-connected grids,
/// Dijkstra with √2 diagonals for 8-connected ones (`pathfinding::dijkstra_all`). Every learned
/// policy is scored against it.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceField {
    width: usize,
    goal: Cell,
    lengths: Vec<f64>,
}

impl DistanceField {
    /// Distances to `goal` over `grid`'s legal moves. Moves are symmetric (the no-corner-cutting
    /// rule asks the same two cells of a diagonal either way), so searching outward from the goal
    /// gives the distance *to* it.
    pub fn to_goal(grid: &Grid, goal: Cell, connectivity: Connectivity) -> Self {
        let mut lengths = vec![f64::INFINITY; grid.n_cells()];
        if grid.is_free(goal) {
            lengths[grid.index(goal)] = 0.0;
            match connectivity {
                Connectivity::Four => breadth_first(grid, goal, &mut lengths),
                Connectivity::Eight => {
                    let reached = pathfinding::directed::dijkstra::dijkstra_all(&goal, |&cell| {
                        grid.neighbours(cell, connectivity)
                            .map(|(next, cost)| (next, OrderedFloat(cost)))
                    });
                    for (cell, (_, length)) in reached {
                        lengths[grid.index(cell)] = length.0;
                    }
                }
            }
        }
        Self {
            width: grid.width(),
            goal,
            lengths,
        }
    }

    /// The goal the field measures to.
    pub fn goal(&self) -> Cell {
        self.goal
    }

    /// Optimal length from `cell` to the goal; `None` when unreachable, blocked or off the grid.
    pub fn distance(&self, cell: Cell) -> Option<f64> {
        if cell.x >= self.width {
            return None;
        }
        self.lengths
            .get(cell.y * self.width + cell.x)
            .copied()
            .filter(|d| d.is_finite())
    }

    /// Row-major lengths, `f64::INFINITY` where the goal cannot be reached.
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }
}

/// BFS depths from `goal` over 4-connected moves into `lengths` (the goal's 0 already set), in a
/// flat array: every move costs 1, so the depths are exact whatever the order of the search.
/// `pathfinding`'s searches keep their nodes in hash maps, and the oracles of one `reproduce`
/// (every map of every spec, validated before anything runs) took 0.24 s of one core that way,
/// against 0.02 s here.
fn breadth_first(grid: &Grid, goal: Cell, lengths: &mut [f64]) {
    let mut queue = std::collections::VecDeque::from([goal]);
    while let Some(cell) = queue.pop_front() {
        let depth = lengths[grid.index(cell)] + 1.0;
        for (next, _) in grid.neighbours(cell, Connectivity::Four) {
            let length = &mut lengths[grid.index(next)];
            if *length == f64::INFINITY {
                *length = depth;
                queue.push_back(next);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Family, generate, parse_map};

    /// The BFS depths are the unit-cost Dijkstra's lengths, bit for bit, on every family of map
    /// (blocked cells included, where both leave +∞).
    #[test]
    fn four_connected_depths_are_the_unit_cost_dijkstra() {
        let families = [
            Family::Random { density: 0.3 },
            Family::Maze,
            Family::Rooms,
            Family::Warehouse,
        ];
        for (seed, family) in families.into_iter().enumerate() {
            let grid = generate(family, 40, 30, seed as u64).unwrap();
            let goal = (0..grid.n_cells())
                .map(|i| grid.cell(i))
                .find(|&c| grid.is_free(c))
                .unwrap();
            let field = DistanceField::to_goal(&grid, goal, Connectivity::Four);
            let mut expected = vec![f64::INFINITY; grid.n_cells()];
            expected[grid.index(goal)] = 0.0;
            let reached = pathfinding::directed::dijkstra::dijkstra_all(&goal, |&cell| {
                grid.neighbours(cell, Connectivity::Four)
                    .map(|(next, cost)| (next, OrderedFloat(cost)))
            });
            for (cell, (_, length)) in reached {
                expected[grid.index(cell)] = length.0;
            }
            let unreachable = expected.iter().filter(|d| d.is_infinite()).count();
            assert!(unreachable > 0, "{family:?} has blocked cells");
            assert_eq!(field.lengths(), expected, "{family:?}");
        }
    }

    #[test]
    fn eight_connected_distances_go_around_corners() {
        // The wall forces the path around; the corner at (1,1) cannot be cut.
        let grid = parse_map("...\n.#.\n...\n", "m".as_ref()).unwrap();
        let field = DistanceField::to_goal(&grid, Cell::new(2, 2), Connectivity::Eight);
        assert_eq!(field.distance(Cell::new(0, 0)), Some(4.0));
        // (0,1) -> (1,2) would cut the blocked corner (1,1), so it is three straight steps.
        assert_eq!(field.distance(Cell::new(0, 1)), Some(3.0));
        let open = DistanceField::to_goal(&Grid::open(3, 3), Cell::new(2, 2), Connectivity::Eight);
        assert_eq!(
            open.distance(Cell::new(0, 0)),
            Some(2.0 * std::f64::consts::SQRT_2)
        );
        assert_eq!(
            field.distance(Cell::new(1, 1)),
            None,
            "blocked cells have no distance"
        );
    }
}
