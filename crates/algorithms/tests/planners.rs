//! Planners against the oracle, brute force, and the MovingAI scenario lengths.

use std::path::PathBuf;

use proptest::prelude::*;
use qpath_algorithms::{Planner, check_scenarios, plan};
use qpath_environments::{Cell, Connectivity, DistanceField, Grid, load_map, load_scenarios};

/// Shortest 4-connected length by exhaustive relaxation (Bellman–Ford), independent of pathfinding.
fn brute_force(grid: &Grid, start: Cell, goal: Cell) -> Option<f64> {
    let mut dist = vec![f64::INFINITY; grid.n_cells()];
    dist[grid.index(goal)] = 0.0;
    for _ in 0..grid.n_cells() {
        for cell in grid.free_cells() {
            for (next, cost) in grid.neighbours(cell, Connectivity::Four) {
                let via = dist[grid.index(next)] + cost;
                if via < dist[grid.index(cell)] {
                    dist[grid.index(cell)] = via;
                }
            }
        }
    }
    Some(dist[grid.index(start)]).filter(|d| d.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn planners_match_the_oracle_and_brute_force(
        blocked in proptest::collection::vec(proptest::bool::weighted(0.3), 49),
        s in 0usize..49,
        g in 0usize..49,
    ) {
        let grid = Grid::from_blocked(7, 7, blocked);
        let (start, goal) = (grid.cell(s), grid.cell(g));
        prop_assume!(grid.is_free(start) && grid.is_free(goal));
        let expected = brute_force(&grid, start, goal);
        let oracle = DistanceField::to_goal(&grid, goal, Connectivity::Four);
        prop_assert_eq!(oracle.distance(start), expected);
        for planner in Planner::ALL {
            let found = plan(&grid, start, goal, Connectivity::Four, planner);
            prop_assert_eq!(found.as_ref().map(|p| p.length), expected, "{}", planner.name());
            if let Some(path) = found {
                prop_assert_eq!(path.cells.first(), Some(&start));
                prop_assert_eq!(path.cells.last(), Some(&goal));
            }
        }
    }
}

/// Older scenario files (arena) print lengths with five decimals; `check_scenarios` matches to it.
const SCENARIO_TOLERANCE: f64 = 1e-4;

fn benchmarks() -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("run through cargo"))
        .join("../../../shared/benchmarks/movingai");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipping: {} not found (the shared benchmark maps are absent)",
            dir.display()
        );
        None
    }
}

#[test]
fn astar_matches_every_movingai_scenario() {
    let Some(dir) = benchmarks() else { return };
    let pairs = [
        ("arena.map", "arena.map.scen"),
        ("random-32-32-20.map", "random-32-32-20-random-1.scen"),
        ("maze512-32-9.map", "maze512-32-9.map.scen"),
    ];
    for (map, scen) in pairs {
        let grid = load_map(&dir.join(map)).unwrap();
        let scenarios = load_scenarios(&dir.join(scen)).unwrap();
        assert!(!scenarios.is_empty());
        let check =
            check_scenarios(&grid, &scenarios, Connectivity::Eight, Planner::AStar).unwrap();
        assert_eq!(check.scenarios, scenarios.len(), "{map}");
        assert_eq!(
            check.matched, check.scenarios,
            "{map}: largest error {}",
            check.max_abs_error
        );
        assert!(check.max_abs_error <= SCENARIO_TOLERANCE, "{map}");
    }
}

#[test]
fn eight_connected_oracle_matches_scenarios_on_the_random_map() {
    let Some(dir) = benchmarks() else { return };
    let grid = load_map(&dir.join("random-32-32-20.map")).unwrap();
    for s in load_scenarios(&dir.join("random-32-32-20-random-1.scen")).unwrap() {
        let field = DistanceField::to_goal(&grid, s.goal, Connectivity::Eight);
        let d = field.distance(s.start).unwrap();
        assert!((d - s.optimal_length).abs() <= 1e-6, "{:?}: {d}", s);
    }
}
