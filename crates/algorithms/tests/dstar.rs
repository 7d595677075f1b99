//! D* Lite against hand-computed costs and, after every change and move, a fresh A*.

use std::f64::consts::SQRT_2;

use proptest::collection::vec;
use proptest::prelude::*;
use proptest::sample::Index;
use qpath_algorithms::{DStarLite, Planner, path_length, plan};
use qpath_environments::{Cell, Connectivity, Grid, parse_map};

/// A wall under the top row: blocking (2,0) forces the long way round through the bottom row.
const CORRIDORS: &str = ".....\n.###.\n.....\n";

fn corridors() -> Grid {
    parse_map(CORRIDORS, "corridors".as_ref()).expect("the inline map parses")
}

fn cells(xy: &[(usize, usize)]) -> Vec<Cell> {
    xy.iter().map(|&(x, y)| Cell::new(x, y)).collect()
}

#[test]
fn blocking_and_unblocking_a_cell_on_the_path_changes_the_cost_as_computed_by_hand() {
    for connectivity in [Connectivity::Four, Connectivity::Eight] {
        let (start, goal) = (Cell::new(0, 0), Cell::new(4, 0));
        let mut planner = DStarLite::new(corridors(), start, goal, connectivity);
        assert_eq!(planner.cost(), Some(4.0), "{connectivity:?}");
        let straight = cells(&[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)]);
        assert_eq!(planner.path(), Some(straight.clone()));
        assert_eq!(planner.next_cell(), Some(Cell::new(1, 0)));

        // Around the wall: 2 down, 4 across, 2 up. With 8 moves no diagonal helps, because each
        // would cut a corner of the wall, so the lengths agree.
        planner.set_blocked(&[(Cell::new(2, 0), true)]);
        assert_eq!(planner.cost(), Some(8.0), "{connectivity:?}");
        let around = cells(&[
            (0, 0),
            (0, 1),
            (0, 2),
            (1, 2),
            (2, 2),
            (3, 2),
            (4, 2),
            (4, 1),
            (4, 0),
        ]);
        assert_eq!(planner.path(), Some(around));

        planner.set_blocked(&[(Cell::new(2, 2), true)]);
        assert_eq!(planner.cost(), None);
        assert_eq!(planner.path(), None);
        assert_eq!(planner.next_cell(), None);

        planner.set_blocked(&[(Cell::new(2, 0), false)]);
        assert_eq!(planner.cost(), Some(4.0));
        assert_eq!(planner.path(), Some(straight));
        assert!(!planner.grid().is_free(Cell::new(2, 2)));
    }
}

#[test]
fn a_robot_that_meets_a_new_obstacle_turns_back_and_still_reaches_the_goal() {
    let (start, goal) = (Cell::new(0, 0), Cell::new(4, 0));
    let mut planner = DStarLite::new(corridors(), start, goal, Connectivity::Four);
    let first = planner.next_cell().expect("the goal is reachable");
    assert_eq!(first, Cell::new(1, 0));
    let before = planner.expansions();
    planner.move_start(first);
    assert_eq!(
        planner.expansions(),
        before,
        "moving along the path needs no search"
    );
    assert_eq!(planner.cost(), Some(3.0));

    // From (1,0): back 1, down 2, across 4, up 2.
    planner.set_blocked(&[(Cell::new(2, 0), true)]);
    assert_eq!(planner.cost(), Some(9.0));
    let mut walked = vec![first];
    while let Some(next) = planner.next_cell() {
        planner.move_start(next);
        walked.push(next);
        assert!(walked.len() < 20, "the walk does not end: {walked:?}");
    }
    assert_eq!(walked.last(), Some(&goal));
    assert_eq!(path_length(&walked), 9.0);
    assert_eq!(planner.cost(), Some(0.0));
    assert_eq!(planner.path(), Some(vec![goal]));
}

#[test]
fn blocked_or_off_grid_endpoints_make_the_goal_unreachable_without_panicking() {
    let (start, goal) = (Cell::new(0, 0), Cell::new(4, 0));
    let mut planner = DStarLite::new(corridors(), start, goal, Connectivity::Eight);
    planner.set_blocked(&[(goal, true)]);
    assert_eq!((planner.cost(), planner.path()), (None, None));
    planner.set_blocked(&[(goal, false), (start, true)]);
    assert_eq!((planner.cost(), planner.next_cell()), (None, None));
    planner.set_blocked(&[(start, false), (Cell::new(99, 0), true)]);
    assert_eq!(planner.cost(), Some(4.0));

    planner.move_start(Cell::new(7, 7));
    assert_eq!((planner.cost(), planner.path()), (None, None));
    planner.move_start(Cell::new(1, 0));
    assert_eq!(planner.cost(), Some(3.0));

    let off_grid_goal = DStarLite::new(corridors(), start, Cell::new(5, 0), Connectivity::Four);
    assert_eq!(off_grid_goal.cost(), None);
    let blocked_start = DStarLite::new(corridors(), Cell::new(1, 1), goal, Connectivity::Four);
    assert_eq!(blocked_start.cost(), None);
    let at_goal = DStarLite::new(corridors(), goal, goal, Connectivity::Four);
    assert_eq!(
        (at_goal.cost(), at_goal.next_cell()),
        (Some(0.0), None::<Cell>)
    );
}

#[test]
fn blocking_a_cell_far_from_the_path_costs_a_small_fraction_of_the_initial_search() {
    for connectivity in [Connectivity::Four, Connectivity::Eight] {
        let (start, goal) = (Cell::new(0, 0), Cell::new(59, 40));
        let mut planner = DStarLite::new(Grid::open(60, 60), start, goal, connectivity);
        let initial = planner.expansions();
        let far = Cell::new(59, 0);
        planner.set_blocked(&[(far, true)]);
        let delta = planner.expansions() - initial;
        assert!(
            delta < initial / 10,
            "{connectivity:?}: {delta} expansions to replan after {initial} for the first plan"
        );
        let expected = plan(planner.grid(), start, goal, connectivity, Planner::AStar)
            .map(|p| p.length)
            .expect("the open grid connects every pair");
        let cost = planner.cost().expect("still reachable");
        assert!((cost - expected).abs() < 1e-9, "{cost} vs {expected}");
    }
}

#[test]
fn a_search_resumed_after_a_move_off_the_path_sees_every_tying_key() {
    // Found by the property test when keys were `f64`: after the jump to (1,0) and the goal being
    // blocked, keys tying the start's came out an ulp apart and the search stopped with the start
    // still holding its old distance.
    let goal = Cell::new(3, 3);
    let mut planner = DStarLite::new(Grid::open(4, 4), Cell::new(2, 1), goal, Connectivity::Eight);
    planner.move_start(Cell::new(1, 0));
    assert!(
        planner
            .cost()
            .is_some_and(|c| (c - (1.0 + 2.0 * SQRT_2)).abs() < 1e-12)
    );
    planner.set_blocked(&[(goal, true)]);
    assert_eq!(planner.cost(), None);
}

/// One step of the random walk of changes and moves.
#[derive(Debug, Clone)]
enum Op {
    /// Flip 1–3 cells; repeats are allowed, so a batch may undo itself.
    Flip(Vec<Index>),
    /// Request a state that may already hold, which must change nothing.
    Set(Index, bool),
    /// The robot takes the planned next step.
    Walk,
    /// The robot moves to any free neighbour, on the planned path or not.
    Jump(Index),
    /// Flip the goal (`true`) or the start (`false`).
    FlipEndpoint(bool),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => vec(any::<Index>(), 1..=3).prop_map(Op::Flip),
        1 => (any::<Index>(), any::<bool>()).prop_map(|(i, b)| Op::Set(i, b)),
        4 => Just(Op::Walk),
        2 => any::<Index>().prop_map(Op::Jump),
        1 => any::<bool>().prop_map(Op::FlipEndpoint),
    ]
}

/// A map, its connectivity, start and goal picks among its free cells, and the operations.
fn scenario() -> impl Strategy<Value = (Grid, Connectivity, Index, Index, Vec<Op>)> {
    (4usize..14, 4usize..14, 0.0f64..0.35, any::<bool>()).prop_flat_map(
        |(width, height, density, eight)| {
            let connectivity = if eight {
                Connectivity::Eight
            } else {
                Connectivity::Four
            };
            (
                vec(proptest::bool::weighted(density), width * height)
                    .prop_map(move |blocked| Grid::from_blocked(width, height, blocked)),
                Just(connectivity),
                any::<Index>(),
                any::<Index>(),
                vec(op(), 0..=20),
            )
        },
    )
}

/// The planner agrees with a fresh A* on the map the test kept itself, and its path is legal.
fn check(
    planner: &DStarLite,
    map: &Grid,
    start: Cell,
    goal: Cell,
    connectivity: Connectivity,
) -> Result<(), TestCaseError> {
    prop_assert_eq!(planner.grid(), map);
    let expected = plan(map, start, goal, connectivity, Planner::AStar).map(|p| p.length);
    let cost = planner.cost();
    match (cost, expected) {
        (None, None) => {}
        (Some(cost), Some(expected)) => {
            prop_assert!((cost - expected).abs() < 1e-9, "{} vs {}", cost, expected);
        }
        _ => prop_assert!(false, "D* Lite {:?}, A* {:?}", cost, expected),
    }
    let path = planner.path();
    prop_assert_eq!(path.is_some(), cost.is_some());
    match (path, cost) {
        (Some(path), Some(cost)) => {
            prop_assert_eq!(path.first(), Some(&start));
            prop_assert_eq!(path.last(), Some(&goal));
            for w in path.windows(2) {
                let legal = connectivity
                    .moves()
                    .iter()
                    .any(|&m| map.step(w[0], m) == Some(w[1]));
                prop_assert!(legal, "{} to {} is not a legal move", w[0], w[1]);
            }
            prop_assert!((path_length(&path) - cost).abs() < 1e-9);
            prop_assert_eq!(planner.next_cell(), path.get(1).copied());
        }
        _ => prop_assert_eq!(planner.next_cell(), None),
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn replanning_matches_a_fresh_astar_after_every_change_and_move(
        (grid, connectivity, s, g, ops) in scenario(),
    ) {
        let free: Vec<Cell> = grid.free_cells().collect();
        prop_assume!(!free.is_empty());
        let (mut start, goal) = (*s.get(&free), *g.get(&free));
        let mut map = grid.clone();
        let mut planner = DStarLite::new(grid, start, goal, connectivity);
        check(&planner, &map, start, goal, connectivity)?;
        for op in ops {
            match op {
                Op::Flip(picks) => {
                    let changes: Vec<(Cell, bool)> = picks
                        .iter()
                        .map(|i| {
                            let cell = map.cell(i.index(map.n_cells()));
                            let blocked = map.is_free(cell);
                            map.set_blocked(cell, blocked);
                            (cell, blocked)
                        })
                        .collect();
                    planner.set_blocked(&changes);
                }
                Op::Set(i, blocked) => {
                    let cell = map.cell(i.index(map.n_cells()));
                    map.set_blocked(cell, blocked);
                    planner.set_blocked(&[(cell, blocked)]);
                }
                Op::Walk => {
                    if let Some(next) = planner.next_cell() {
                        let before = planner.expansions();
                        planner.move_start(next);
                        start = next;
                        prop_assert_eq!(planner.expansions(), before);
                    }
                }
                Op::Jump(i) => {
                    let options: Vec<Cell> =
                        map.neighbours(start, connectivity).map(|(c, _)| c).collect();
                    if !options.is_empty() {
                        start = *i.get(&options);
                        planner.move_start(start);
                    }
                }
                Op::FlipEndpoint(is_goal) => {
                    let cell = if is_goal { goal } else { start };
                    let blocked = map.is_free(cell);
                    map.set_blocked(cell, blocked);
                    planner.set_blocked(&[(cell, blocked)]);
                }
            }
            check(&planner, &map, start, goal, connectivity)?;
        }
    }
}
