//! The map generators: parsing of family names, size and density checks, connectivity,
//! density, determinism, and pinned output.

use qpath_environments::{
    Cell, Connectivity, DistanceField, Family, GenerateError, Grid, far_endpoints, generate,
    to_movingai, workshop_endpoints,
};

const STRUCTURED: [Family; 3] = [Family::Maze, Family::Rooms, Family::Warehouse];

fn all_families() -> [Family; 4] {
    [
        Family::Random { density: 0.3 },
        Family::Maze,
        Family::Rooms,
        Family::Warehouse,
    ]
}

/// Sizes from the smallest every family accepts to the largest asked for, odd, even and
/// non-square.
const SIZES: [(usize, usize); 7] = [
    (10, 10),
    (11, 17),
    (17, 11),
    (64, 64),
    (37, 90),
    (255, 100),
    (256, 256),
];

fn blocked_fraction(grid: &Grid) -> f64 {
    (grid.n_cells() - grid.n_free()) as f64 / grid.n_cells() as f64
}

/// The cells reachable from `from` by 4-connected moves.
fn reachable(grid: &Grid, from: Cell) -> usize {
    let field = DistanceField::to_goal(grid, from, Connectivity::Four);
    field.lengths().iter().filter(|d| d.is_finite()).count()
}

#[test]
fn from_name_reads_every_family_and_name_round_trips() {
    assert_eq!(
        Family::from_name("random", Some(0.25)),
        Ok(Family::Random { density: 0.25 })
    );
    for family in all_families() {
        let density = match family {
            Family::Random { density } => Some(density),
            _ => None,
        };
        assert_eq!(Family::from_name(family.name(), density), Ok(family));
    }
}

#[test]
fn from_name_refuses_unknown_names_and_misplaced_densities() {
    let unknown = Family::from_name("labyrinth", None).unwrap_err();
    assert_eq!(
        unknown.to_string(),
        "unknown map family \"labyrinth\", expected one of: random, maze, rooms, warehouse, workshop, workshop-trap"
    );
    assert!(matches!(
        Family::from_name("Maze", None),
        Err(GenerateError::UnknownFamily { .. })
    ));
    assert_eq!(
        Family::from_name("random", None),
        Err(GenerateError::MissingDensity)
    );
    let misplaced = Family::from_name("rooms", Some(0.2)).unwrap_err();
    assert_eq!(
        misplaced.to_string(),
        "the rooms family takes no density, found 0.2"
    );
}

#[test]
fn densities_outside_zero_one_are_refused() {
    let message = Family::from_name("random", Some(1.2))
        .unwrap_err()
        .to_string();
    assert_eq!(message, "density must be in [0, 1), found 1.2");
    for density in [-0.1, 1.0, 1.2, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(matches!(
            Family::from_name("random", Some(density)),
            Err(GenerateError::InvalidDensity { .. })
        ));
        // The variant is plain data, so `generate` checks it again.
        assert!(matches!(
            generate(Family::Random { density }, 8, 8, 0),
            Err(GenerateError::InvalidDensity { .. })
        ));
    }
    assert!(Family::from_name("random", Some(0.0)).is_ok());
}

#[test]
fn sizes_below_the_family_minimum_are_refused_naming_it() {
    let cases = [
        (
            Family::Maze,
            2,
            5,
            "a maze map needs at least 3x3 cells, found 2x5",
        ),
        (
            Family::Rooms,
            9,
            10,
            "a rooms map needs at least 10x10 cells, found 9x10",
        ),
        (
            Family::Warehouse,
            30,
            9,
            "a warehouse map needs at least 10x10 cells, found 30x9",
        ),
        (
            Family::Random { density: 0.1 },
            0,
            4,
            "a random map needs at least 1x1 cells, found 0x4",
        ),
    ];
    for (family, width, height, message) in cases {
        let error = generate(family, width, height, 0).unwrap_err();
        assert!(matches!(error, GenerateError::TooSmall { .. }));
        assert_eq!(error.to_string(), message);
    }
    assert!(generate(Family::Maze, 3, 3, 0).is_ok());
}

#[test]
fn sizes_above_the_cell_limit_are_refused_before_allocating() {
    for (width, height) in [(8193, 8192), (usize::MAX, 2), (1 << 40, 1 << 40)] {
        for family in all_families() {
            let error = generate(family, width, height, 0).unwrap_err();
            assert!(
                matches!(error, GenerateError::TooLarge { max_cells, .. } if max_cells == 1 << 26),
                "{error}"
            );
        }
    }
    let message = generate(Family::Maze, 8193, 8192, 0)
        .unwrap_err()
        .to_string();
    assert_eq!(
        message,
        "a 8193x8192 map exceeds the supported 67108864 cells"
    );
}

#[test]
fn structured_families_have_all_free_cells_4_connected() {
    for family in STRUCTURED {
        for (width, height) in SIZES {
            for seed in 0..4 {
                let grid = generate(family, width, height, seed).unwrap();
                assert_eq!((grid.width(), grid.height()), (width, height));
                let (start, goal) = far_endpoints(&grid).unwrap();
                assert_eq!(
                    reachable(&grid, start),
                    grid.n_free(),
                    "{} {width}x{height} seed {seed} has unreachable free cells",
                    family.name()
                );
                assert!(start != goal);
            }
        }
    }
}

#[test]
fn every_small_size_from_the_minimum_up_is_connected() {
    // Off-by-ones in the layouts (a wall or rack touching an edge, a slot too narrow for its
    // station) would show at some small size first.
    for family in STRUCTURED {
        let min = if family == Family::Maze { 3 } else { 10 };
        for width in min..=34 {
            for height in min..=34 {
                let grid =
                    generate(family, width, height, width as u64 * 100 + height as u64).unwrap();
                let (start, _) = far_endpoints(&grid).unwrap();
                assert_eq!(
                    reachable(&grid, start),
                    grid.n_free(),
                    "{} {width}x{height}",
                    family.name()
                );
            }
        }
    }
}

#[test]
fn random_maps_put_both_endpoints_in_one_component() {
    for density in [0.0, 0.1, 0.25, 0.4, 0.45, 0.6] {
        for (width, height) in SIZES {
            for seed in 0..3 {
                let grid = generate(Family::Random { density }, width, height, seed).unwrap();
                let (start, goal) = far_endpoints(&grid).unwrap();
                assert!(grid.is_free(start) && grid.is_free(goal) && start != goal);
                let field = DistanceField::to_goal(&grid, goal, Connectivity::Four);
                assert!(
                    field.distance(start).is_some(),
                    "density {density} {width}x{height} seed {seed}"
                );
            }
        }
    }
}

#[test]
fn random_density_is_within_five_points_of_the_request() {
    for density in [0.1, 0.2, 0.3, 0.4] {
        for seed in 0..8 {
            let grid = generate(Family::Random { density }, 64, 64, seed).unwrap();
            let measured = blocked_fraction(&grid);
            println!("density {density} seed {seed}: measured {measured:.4}");
            assert!(
                (measured - density).abs() <= 0.05,
                "asked {density}, measured {measured} (seed {seed})"
            );
        }
    }
    assert_eq!(
        generate(Family::Random { density: 0.0 }, 64, 64, 1)
            .unwrap()
            .n_free(),
        64 * 64
    );
}

#[test]
fn a_seed_fixes_the_map_and_other_seeds_change_it() {
    for family in all_families() {
        for (width, height) in [(10, 10), (64, 48)] {
            let a = generate(family, width, height, 42).unwrap();
            assert_eq!(a, generate(family, width, height, 42).unwrap());
            for other in [0, 43, u64::MAX] {
                assert_ne!(
                    a,
                    generate(family, width, height, other).unwrap(),
                    "{} {width}x{height}: seeds 42 and {other} agree",
                    family.name()
                );
            }
        }
    }
}

#[test]
fn maze_is_perfect_with_one_cell_corridors() {
    for (width, height) in SIZES {
        let grid = generate(Family::Maze, width, height, 5).unwrap();
        // A connected graph with one edge fewer than vertices is a tree: exactly one path.
        let free = |x: usize, y: usize| grid.is_free(Cell::new(x, y));
        let edges: usize = grid
            .free_cells()
            .map(|c| usize::from(free(c.x + 1, c.y)) + usize::from(free(c.x, c.y + 1)))
            .sum();
        assert_eq!(edges + 1, grid.n_free(), "{width}x{height}");
        // Every maze cell (even coordinates) is free: the backtracker visits them all.
        for y in (0..height).step_by(2) {
            for x in (0..width).step_by(2) {
                assert!(free(x, y), "maze cell ({x},{y}) of {width}x{height}");
            }
        }
    }
}

#[test]
fn rooms_and_warehouses_are_mostly_open_but_not_empty() {
    for (family, low, high) in [(Family::Rooms, 0.08, 0.25), (Family::Warehouse, 0.1, 0.6)] {
        for (width, height) in SIZES {
            let grid = generate(family, width, height, 9).unwrap();
            let fraction = blocked_fraction(&grid);
            assert!(
                (low..=high).contains(&fraction),
                "{} {width}x{height}: {fraction:.3} blocked",
                family.name()
            );
        }
    }
}

#[test]
fn far_endpoints_takes_the_largest_component_and_its_farthest_cell() {
    assert_eq!(far_endpoints(&Grid::open(1, 1)), None);
    assert_eq!(
        far_endpoints(&Grid::from_blocked(2, 2, vec![true; 4])),
        None
    );
    assert_eq!(
        far_endpoints(&Grid::open(5, 4)),
        Some((Cell::new(0, 0), Cell::new(4, 3)))
    );
    // A 1-cell pocket top left and the larger region to its right: the pocket is ignored.
    let grid = qpath_environments::parse_map(".#...\n##...\n.....\n", "m".as_ref()).unwrap();
    assert_eq!(
        far_endpoints(&grid),
        Some((Cell::new(2, 0), Cell::new(0, 2)))
    );
    // Equal distances are broken towards the least row-major index.
    let grid = qpath_environments::parse_map(".#.\n...\n.#.\n", "m".as_ref()).unwrap();
    assert_eq!(
        far_endpoints(&grid),
        Some((Cell::new(0, 0), Cell::new(2, 0)))
    );
}

/// 64-bit FNV-1a, written out so that the pin does not depend on a hasher's implementation.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |hash, &byte| {
        (hash ^ u64::from(byte)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[test]
fn generator_output_is_pinned() {
    // These values pin the generators' output bit for bit (FNV-1a of the MovingAI text and the
    // number of blocked cells). A change here changes every generated benchmark map: update
    // them deliberately, never to make the test pass.
    let pins: [(Family, u64, usize); 4] = [
        (Family::Random { density: 0.3 }, 0x5b90_f739_fc74_aacf, 494),
        (Family::Maze, 0x69a0_182f_f406_9cc1, 769),
        (Family::Rooms, 0x3e30_5e01_b874_11af, 172),
        (Family::Warehouse, 0x797a_554f_5f74_7681, 549),
    ];
    let measured: Vec<(Family, u64, usize)> = pins
        .iter()
        .map(|&(family, _, _)| {
            let grid = generate(family, 48, 32, 7).unwrap();
            let hash = fnv1a(to_movingai(&grid).as_bytes());
            (family, hash, grid.n_cells() - grid.n_free())
        })
        .collect();
    assert_eq!(measured, pins);
}

/// The cells reachable from `from` by moves that each get strictly closer to `goal` as the crow
/// flies (4-connected): the trap condition holds when the goal is among them.
fn descends_to(grid: &Grid, from: Cell, goal: Cell) -> bool {
    let mut seen = vec![from];
    let mut stack = vec![from];
    while let Some(here) = stack.pop() {
        if here == goal {
            return true;
        }
        for (next, _) in grid.neighbours(here, Connectivity::Four) {
            if next.euclidean(goal) < here.euclidean(goal) && !seen.contains(&next) {
                seen.push(next);
                stack.push(next);
            }
        }
    }
    false
}

#[test]
fn workshops_put_start_and_goal_on_opposite_sides_and_the_trap_holds_the_start() {
    for trap in [false, true] {
        let family = Family::Workshop { trap };
        assert_eq!(Family::from_name(family.name(), None), Ok(family));
        for seed in 0..20 {
            let grid = generate(family, 30, 30, seed).unwrap();
            let (start, goal) = workshop_endpoints(family, 30, 30, seed).unwrap();
            // Deterministic: the same map and endpoints from the same seed.
            assert_eq!(
                to_movingai(&grid),
                to_movingai(&generate(family, 30, 30, seed).unwrap())
            );
            assert!(grid.is_free(start) && grid.is_free(goal));
            // Goal in the top-left quarter, start in the bottom-right one.
            assert!(goal.x < 15 && goal.y < 15, "{goal}");
            assert!(start.x >= 15 && start.y >= 15, "{start}");
            // Solvable: the goal is reachable from the start.
            let field = DistanceField::to_goal(&grid, goal, Connectivity::Four);
            assert!(
                field.distance(start).is_some(),
                "seed {seed}: goal unreachable"
            );
            if trap {
                assert!(
                    !descends_to(&grid, start, goal),
                    "seed {seed}: the bay must hold greedy descent"
                );
            }
        }
    }
    // The other families place no endpoints of their own.
    assert_eq!(workshop_endpoints(Family::Maze, 30, 30, 0), None);
    // Below the smallest workshop, an error, not a panic.
    assert!(matches!(
        generate(Family::Workshop { trap: true }, 12, 12, 0),
        Err(GenerateError::TooSmall { .. })
    ));
}
