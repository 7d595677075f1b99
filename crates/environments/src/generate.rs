//! Seeded generators of map families: random obstacles, perfect mazes, rooms and warehouses.
//!
//! Every map is a pure function of (family, size, seed): Xoshiro256++ is specified bit for bit,
//! and the draws are turned into choices with integer arithmetic only (bounded integers by a
//! 128-bit multiply, densities by comparing the top 53 bits), so nothing depends on the
//! platform's float library or on `rand`'s distribution code, whose output may change between
//! releases. Generated maps have no outer wall: stepping off the grid is already a collision.

use std::collections::VecDeque;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng as _, SeedableRng};

use crate::parse::MAX_CELLS;
use crate::{Cell, Grid};

/// A family of generated maps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Family {
    /// Independent random obstacles at this density, in [0, 1).
    Random {
        /// The probability that a cell is blocked.
        density: f64,
    },
    /// A perfect maze (randomized depth-first / recursive backtracker) with 1-cell corridors
    /// and walls: exactly one path between any two free cells.
    Maze,
    /// A lattice of rooms (about 8–12 cells wide) joined by 1-cell doors in the walls.
    Rooms,
    /// A warehouse / packaging workshop: packing stations along the top, below them parallel
    /// rows of pallet racks (blocked runs) with aisles between and cross aisles every 8–14
    /// cells, inside a 2-cell perimeter aisle. A scaled-up `experiments/maps/workshop.map`.
    Warehouse,
    /// A packaging workshop in the paper's vocabulary, the size of its 30 × 30 map: an outer
    /// wall, packing stations along the top, two conveyors across the floor with a gap each,
    /// pallet racks in the lower left, the goal in the top-left corner and the start in the
    /// lower right ([`workshop_endpoints`]). With `trap`, a concave bay (an L of wall above and
    /// left of the start, open toward it) makes greedy descent toward the goal stop in its
    /// corner: the case of the trap workshop, `experiments/maps/workshop.map`.
    Workshop {
        /// Whether the start sits in a bay.
        trap: bool,
    },
}

impl Family {
    /// Parses `"random"`, `"maze"`, `"rooms"` or `"warehouse"`. `density` is required for
    /// `random` and refused for the others, so that a density given by mistake is not ignored.
    pub fn from_name(name: &str, density: Option<f64>) -> Result<Family, GenerateError> {
        let family = match name {
            "random" => Family::Random {
                density: density.ok_or(GenerateError::MissingDensity)?,
            },
            "maze" => Family::Maze,
            "rooms" => Family::Rooms,
            "warehouse" => Family::Warehouse,
            "workshop" => Family::Workshop { trap: false },
            "workshop-trap" => Family::Workshop { trap: true },
            _ => {
                return Err(GenerateError::UnknownFamily {
                    name: name.to_string(),
                });
            }
        };
        if let (
            Family::Maze | Family::Rooms | Family::Warehouse | Family::Workshop { .. },
            Some(density),
        ) = (family, density)
        {
            return Err(GenerateError::UnexpectedDensity {
                family: family.name(),
                density,
            });
        }
        family.check_density()?;
        Ok(family)
    }

    /// The name [`Family::from_name`] reads.
    pub fn name(&self) -> &'static str {
        match self {
            Family::Random { .. } => "random",
            Family::Maze => "maze",
            Family::Rooms => "rooms",
            Family::Warehouse => "warehouse",
            Family::Workshop { trap: false } => "workshop",
            Family::Workshop { trap: true } => "workshop-trap",
        }
    }

    /// The smallest `(width, height)` on which the family's layout still fits.
    fn min_size(self) -> (usize, usize) {
        match self {
            Family::Random { .. } => (1, 1),
            // Two maze cells each way with the wall between them.
            Family::Maze => (3, 3),
            Family::Rooms | Family::Warehouse => (10, 10),
            Family::Workshop { .. } => (24, 24),
        }
    }

    fn check_density(self) -> Result<(), GenerateError> {
        match self {
            // `contains` is false for NaN, and the range excludes the infinities.
            Family::Random { density } if !(0.0..1.0).contains(&density) => {
                Err(GenerateError::InvalidDensity { density })
            }
            _ => Ok(()),
        }
    }
}

/// Why a map could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenerateError {
    /// A random-obstacle density outside [0, 1) or not finite.
    #[error("density must be in [0, 1), found {density}")]
    InvalidDensity {
        /// The density asked for.
        density: f64,
    },
    /// The `random` family was named without a density.
    #[error("the random family needs a density in [0, 1)")]
    MissingDensity,
    /// A density was given to a family that has none.
    #[error("the {family} family takes no density, found {density}")]
    UnexpectedDensity {
        /// The family named.
        family: &'static str,
        /// The density given.
        density: f64,
    },
    /// The family name is not one of the known ones.
    #[error(
        "unknown map family {name:?}, expected one of: random, maze, rooms, warehouse, workshop, workshop-trap"
    )]
    UnknownFamily {
        /// The name given.
        name: String,
    },
    /// The map is too small for the family's layout.
    #[error("a {family} map needs at least {min_width}x{min_height} cells, found {width}x{height}")]
    TooSmall {
        /// The family asked for.
        family: &'static str,
        /// Width asked for.
        width: usize,
        /// Height asked for.
        height: usize,
        /// The family's minimum width.
        min_width: usize,
        /// The family's minimum height.
        min_height: usize,
    },
    /// A bay whose cap is not one straight row or column, or that leaves the map.
    #[error("bay {from}–{to}: {problem}")]
    InvalidBay {
        /// One end of the cap.
        from: Cell,
        /// The other end.
        to: Cell,
        /// What is wrong, lowercase.
        problem: &'static str,
    },
    /// The map has more cells than any map may have.
    #[error("a {width}x{height} map exceeds the supported {max_cells} cells")]
    TooLarge {
        /// Width asked for.
        width: usize,
        /// Height asked for.
        height: usize,
        /// The limit.
        max_cells: usize,
    },
}

/// Generates a `width`×`height` map of `family` from `seed`, the same bit for bit on every
/// machine. Maze, rooms and warehouse maps have all their free cells 4-connected; random maps
/// need not be (use [`far_endpoints`] to pick a reachable pair).
pub fn generate(
    family: Family,
    width: usize,
    height: usize,
    seed: u64,
) -> Result<Grid, GenerateError> {
    family.check_density()?;
    // Size checks come before any allocation, so that absurd sizes fail instead of aborting.
    if width.saturating_mul(height) > MAX_CELLS {
        return Err(GenerateError::TooLarge {
            width,
            height,
            max_cells: MAX_CELLS,
        });
    }
    let (min_width, min_height) = family.min_size();
    if width < min_width || height < min_height {
        return Err(GenerateError::TooSmall {
            family: family.name(),
            width,
            height,
            min_width,
            min_height,
        });
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    Ok(match family {
        Family::Random { density } => random(width, height, density, &mut rng),
        Family::Maze => maze(width, height, &mut rng),
        Family::Rooms => rooms(width, height, &mut rng),
        Family::Warehouse => warehouse(width, height, &mut rng),
        Family::Workshop { trap } => workshop(width, height, trap, &mut rng).0,
    })
}

/// The start and goal of a [`Family::Workshop`] map generated from `seed`, as the generator
/// placed them; `None` for the other families (whose sets take [`far_endpoints`]).
pub fn workshop_endpoints(
    family: Family,
    width: usize,
    height: usize,
    seed: u64,
) -> Option<(Cell, Cell)> {
    let Family::Workshop { trap } = family else {
        return None;
    };
    if width < family.min_size().0
        || height < family.min_size().1
        || width.saturating_mul(height) > MAX_CELLS
    {
        return None;
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    Some(workshop(width, height, trap, &mut rng).1)
}

/// A workshop layout and its (start, goal). Drawn in layers that each leave an aisle: the outer
/// wall, packing stations, conveyors, racks and, with `trap`, the bay; then any layout whose
/// start cannot reach the goal is drawn again from the next numbers of `rng` (the gaps and
/// aisles make that rare), so every map returned is solvable.
fn workshop(
    width: usize,
    height: usize,
    trap: bool,
    rng: &mut Xoshiro256PlusPlus,
) -> (Grid, (Cell, Cell)) {
    loop {
        let mut grid = Grid::open(width, height);
        let block = |grid: &mut Grid, x: usize, y: usize, w: usize, h: usize| {
            for cy in y..(y + h).min(height) {
                for cx in x..(x + w).min(width) {
                    grid.set_blocked(Cell::new(cx, cy), true);
                }
            }
        };
        // The outer wall.
        block(&mut grid, 0, 0, width, 1);
        block(&mut grid, 0, height - 1, width, 1);
        block(&mut grid, 0, 0, 1, height);
        block(&mut grid, width - 1, 0, 1, height);
        // Packing stations: 2 × 2 blocks along the top, right of the goal's corner.
        let mut x = between(rng, 7, 9);
        while x + 2 < width - 2 {
            block(&mut grid, x, 2, 2, 2);
            x += between(rng, 4, 6);
        }
        // Two conveyors across the floor, each with a gap of 2 cells somewhere along it.
        for band in [
            (height * 3 / 10, height * 4 / 10),
            (height / 2, height * 6 / 10),
        ] {
            let y = between(rng, band.0, band.1);
            let (from, to) = (between(rng, 2, 5), width - between(rng, 3, 6));
            let gap = between(rng, from + 1, to.saturating_sub(3).max(from + 1));
            for cx in from..to {
                if cx != gap && cx != gap + 1 {
                    grid.set_blocked(Cell::new(cx, y), true);
                }
            }
        }
        // Pallet racks in the lower left: 2-wide columns with 2-cell aisles.
        let rack_top = height * 7 / 10;
        let mut x = 3;
        while x + 2 < width / 2 {
            let h = between(rng, 3, height - 3 - rack_top);
            block(&mut grid, x, rack_top, 2, h);
            x += 2 + between(rng, 2, 3);
        }
        let goal = Cell::new(between(rng, 2, 4), between(rng, 1, 2));
        let start = Cell::new(
            width - 1 - between(rng, 4, 7),
            height - 1 - between(rng, 3, 5),
        );
        if trap {
            // An L of wall: a cap `above` rows over the start from `left` columns left of it
            // to one column right of it, and an arm down the left side to below the start.
            let (above, left) = (between(rng, 2, 3), between(rng, 3, 5));
            let (cap_y, arm_x) = (start.y - above, start.x - left);
            for cx in arm_x..=start.x + 1 {
                grid.set_blocked(Cell::new(cx, cap_y), true);
            }
            for cy in cap_y..=start.y + 1 {
                grid.set_blocked(Cell::new(arm_x, cy), true);
            }
        }
        grid.set_blocked(start, false);
        grid.set_blocked(goal, false);
        let mut reached = false;
        let target = goal.y * width + goal.x;
        let mut seen = vec![false; width * height];
        bfs(
            &grid,
            start.y * width + start.x,
            &mut VecDeque::new(),
            |index, _| {
                reached |= index == target;
                !std::mem::replace(&mut seen[index], true)
            },
        );
        if reached {
            return (grid, (start, goal));
        }
    }
}

/// A concave bay to add to a map: a straight wall, the cap, from `from` to `to` (both included),
/// and two arms that run from the cells just beyond the cap's ends toward the side of `toward`.
/// Seen from `toward`, the bay is a pocket that greedy descent toward the far side walks into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bay {
    /// One end of the cap.
    pub from: Cell,
    /// The other end, in the same row or column.
    pub to: Cell,
    /// A cell on the side the pocket opens to (the start's side).
    pub toward: Cell,
}

/// `grid` with `bay` of `depth`: depth 0 is the map as it is, depth d ≥ 1 blocks the cap and
/// arms of d − 1 cells. Cells already blocked stay blocked.
pub fn with_bay(grid: &Grid, bay: Bay, depth: usize) -> Result<Grid, GenerateError> {
    let (from, to) = (bay.from, bay.to);
    let invalid = |problem| GenerateError::InvalidBay { from, to, problem };
    let mut out = grid.clone();
    if depth == 0 {
        return Ok(out);
    }
    let horizontal = from.y == to.y;
    if !horizontal && from.x != to.x {
        return Err(invalid("the cap must lie in one row or one column"));
    }
    // Cap cells along the line, and the perpendicular direction toward the opening.
    let (line, across, toward) = if horizontal {
        ((from.x.min(to.x), from.x.max(to.x)), from.y, bay.toward.y)
    } else {
        ((from.y.min(to.y), from.y.max(to.y)), from.x, bay.toward.x)
    };
    if toward == across {
        return Err(invalid("`toward` must lie off the cap's line"));
    }
    let cell = |along: usize, off: usize| {
        if horizontal {
            Cell::new(along, off)
        } else {
            Cell::new(off, along)
        }
    };
    let mut wall = Vec::new();
    for along in line.0..=line.1 {
        wall.push(cell(along, across));
    }
    let Some(before) = line.0.checked_sub(1) else {
        return Err(invalid("the arms would leave the map"));
    };
    let after = line.1 + 1;
    for step in 1..depth {
        let off = if toward > across {
            Some(across + step)
        } else {
            across.checked_sub(step)
        };
        let Some(off) = off else {
            return Err(invalid("the arms would leave the map"));
        };
        wall.push(cell(before, off));
        wall.push(cell(after, off));
    }
    if wall.iter().any(|&c| !grid.contains(c)) {
        return Err(invalid("the bay would leave the map"));
    }
    for c in wall {
        out.set_blocked(c, true);
    }
    Ok(out)
}

/// Two far-apart free cells of the largest 4-connected component (ties: the component found
/// first in row-major order): its free cell nearest the top-left corner (least `x + y`, then
/// least row-major index), and the cell farthest from that one by 4-connected BFS distance
/// (ties: least index). `None` when that component has fewer than 2 cells.
pub fn far_endpoints(grid: &Grid) -> Option<(Cell, Cell)> {
    let n = grid.n_cells();
    let mut label = vec![usize::MAX; n];
    let mut queue = VecDeque::new();
    // (size, label) of the largest component so far; `>` keeps the first of equal sizes.
    let mut largest = (0, usize::MAX);
    for first in 0..n {
        if label[first] != usize::MAX || !grid.is_free(grid.cell(first)) {
            continue;
        }
        let mut size = 0;
        bfs(grid, first, &mut queue, |index, _| {
            if label[index] != usize::MAX {
                return false;
            }
            label[index] = first;
            size += 1;
            true
        });
        if size > largest.0 {
            largest = (size, first);
        }
    }
    let (size, component) = largest;
    if size < 2 {
        return None;
    }
    let start = (0..n).filter(|&i| label[i] == component).min_by_key(|&i| {
        let cell = grid.cell(i);
        (cell.x + cell.y, i)
    })?;
    let mut depth = vec![usize::MAX; n];
    // BFS visits depths in increasing order, so the farthest is the last depth's least index.
    let mut farthest = (0, start);
    bfs(grid, start, &mut queue, |index, d| {
        if depth[index] != usize::MAX {
            return false;
        }
        depth[index] = d;
        if d > farthest.0 || (d == farthest.0 && index < farthest.1) {
            farthest = (d, index);
        }
        true
    });
    Some((grid.cell(start), grid.cell(farthest.1)))
}

/// Breadth-first search over free 4-neighbours from `source`. `visit(index, depth)` claims a
/// cell and returns whether it was new; the search expands only new cells.
fn bfs(
    grid: &Grid,
    source: usize,
    queue: &mut VecDeque<(usize, usize)>,
    mut visit: impl FnMut(usize, usize) -> bool,
) {
    let (width, height) = (grid.width(), grid.height());
    queue.clear();
    if visit(source, 0) {
        queue.push_back((source, 0));
    }
    while let Some((index, depth)) = queue.pop_front() {
        let (x, y) = (index % width, index / width);
        let neighbours = [
            (y > 0).then(|| index - width),
            (y + 1 < height).then(|| index + width),
            (x > 0).then(|| index - 1),
            (x + 1 < width).then(|| index + 1),
        ];
        for next in neighbours.into_iter().flatten() {
            if grid.is_free(grid.cell(next)) && visit(next, depth + 1) {
                queue.push_back((next, depth + 1));
            }
        }
    }
}

/// A uniform integer in `0..n` (`n > 0`): the high half of a 64×64-bit product, biased by at
/// most n/2⁶⁴, and unlike `rand`'s range sampling fixed forever.
fn below(rng: &mut Xoshiro256PlusPlus, n: usize) -> usize {
    ((u128::from(rng.next_u64()) * n as u128) >> 64) as usize
}

/// A uniform integer in `low..=high`.
fn between(rng: &mut Xoshiro256PlusPlus, low: usize, high: usize) -> usize {
    low + below(rng, high - low + 1)
}

fn random(width: usize, height: usize, density: f64, rng: &mut Xoshiro256PlusPlus) -> Grid {
    // The top 53 bits scaled by 2⁻⁵³ is exact, so the comparison is the same everywhere.
    let scale = 1.0 / (1u64 << 53) as f64;
    let blocked = (0..width * height)
        .map(|_| ((rng.next_u64() >> 11) as f64 * scale) < density)
        .collect();
    Grid::from_blocked(width, height, blocked)
}

/// Randomized depth-first search (the recursive backtracker) over a `columns`×`rows` lattice:
/// calls `join(a, b)` for each edge of the spanning tree it grows, `a` and `b` as
/// `(column, row)`, `b` newly reached. The stack is explicit because a maze path can be 2²⁴
/// nodes long, far beyond the call stack.
fn spanning_tree(
    columns: usize,
    rows: usize,
    rng: &mut Xoshiro256PlusPlus,
    mut join: impl FnMut((usize, usize), (usize, usize)),
) {
    let mut visited = vec![false; columns * rows];
    visited[0] = true;
    let mut stack = vec![(0, 0)];
    let mut options = Vec::with_capacity(4);
    while let Some(&(x, y)) = stack.last() {
        options.clear();
        let candidates = [
            (y > 0).then(|| (x, y - 1)),
            (y + 1 < rows).then(|| (x, y + 1)),
            (x > 0).then(|| (x - 1, y)),
            (x + 1 < columns).then(|| (x + 1, y)),
        ];
        options.extend(
            candidates
                .into_iter()
                .flatten()
                .filter(|&(nx, ny)| !visited[ny * columns + nx]),
        );
        if options.is_empty() {
            stack.pop();
            continue;
        }
        let next = options[below(rng, options.len())];
        visited[next.1 * columns + next.0] = true;
        join((x, y), next);
        stack.push(next);
    }
}

fn maze(width: usize, height: usize, rng: &mut Xoshiro256PlusPlus) -> Grid {
    // Maze cells at even coordinates, walls at odd ones; an even size leaves its last column
    // (row) solid, which keeps every corridor and wall exactly one cell thick.
    let mut grid = Grid::from_blocked(width, height, vec![true; width * height]);
    grid.set_blocked(Cell::new(0, 0), false);
    spanning_tree(width.div_ceil(2), height.div_ceil(2), rng, |a, b| {
        grid.set_blocked(Cell::new(a.0 + b.0, a.1 + b.1), false);
        grid.set_blocked(Cell::new(2 * b.0, 2 * b.1), false);
    });
    grid
}

/// Positions of the 1-cell walls that split `length` cells into rooms about 10 wide: evenly
/// spaced, each moved by −1, 0 or +1, so rooms are 8–12 wide on large maps and at least 2 on
/// the smallest (spacing ≥ 5.5 there, shrunk by at most 3 by jitter and rounding).
fn wall_positions(length: usize, rng: &mut Xoshiro256PlusPlus) -> Vec<usize> {
    let rooms = ((length + 1 + 5) / 11).max(2);
    (1..rooms)
        .map(|i| i * (length + 1) / rooms - 1 + below(rng, 3) - 1)
        .collect()
}

/// The `[first, last]` cell spans between walls, walls excluded.
fn spans(walls: &[usize], length: usize) -> Vec<(usize, usize)> {
    let starts = std::iter::once(0).chain(walls.iter().map(|&w| w + 1));
    let ends = walls
        .iter()
        .map(|&w| w - 1)
        .chain(std::iter::once(length - 1));
    starts.zip(ends).collect()
}

fn rooms(width: usize, height: usize, rng: &mut Xoshiro256PlusPlus) -> Grid {
    let wall_xs = wall_positions(width, rng);
    let wall_ys = wall_positions(height, rng);
    let (columns, rows) = (spans(&wall_xs, width), spans(&wall_ys, height));
    let mut grid = Grid::open(width, height);
    for &x in &wall_xs {
        (0..height).for_each(|y| grid.set_blocked(Cell::new(x, y), true));
    }
    for &y in &wall_ys {
        (0..width).for_each(|x| grid.set_blocked(Cell::new(x, y), true));
    }
    // Walls between lattice neighbours, indexed (room, 0 = east wall / 1 = south wall). A
    // spanning tree of doors connects every room; the other walls get a door with one chance
    // in four, for the loops that give more than one route.
    let n_columns = columns.len();
    let mut in_tree = vec![false; n_columns * rows.len() * 2];
    spanning_tree(n_columns, rows.len(), rng, |a, b| {
        let (low, high) = (a.min(b), a.max(b));
        in_tree[(low.1 * n_columns + low.0) * 2 + usize::from(high.1 != low.1)] = true;
    });
    for (row, &(top, bottom)) in rows.iter().enumerate() {
        for (column, &(left, right)) in columns.iter().enumerate() {
            let room = row * n_columns + column;
            if column + 1 < n_columns && (in_tree[room * 2] || below(rng, 4) == 0) {
                let door = Cell::new(wall_xs[column], between(rng, top, bottom));
                grid.set_blocked(door, false);
            }
            if row + 1 < rows.len() && (in_tree[room * 2 + 1] || below(rng, 4) == 0) {
                let door = Cell::new(between(rng, left, right), wall_ys[row]);
                grid.set_blocked(door, false);
            }
        }
    }
    grid
}

/// Rows 0..PACKING_ROWS hold the packing stations: 2 rows of stations with a free row above
/// and below, so they never touch the racks or the top edge.
const PACKING_ROWS: usize = 4;
/// Free aisle between the racks and the left, right and bottom edges.
const PERIMETER_AISLE: usize = 2;

fn warehouse(width: usize, height: usize, rng: &mut Xoshiro256PlusPlus) -> Grid {
    // Every obstacle is a rectangle with a free cell on each side (no two even touch at a
    // corner) and none touches an edge; walking up and around obstacles then reaches the
    // free top row from anywhere, so all free cells are 4-connected.
    let mut grid = Grid::open(width, height);
    let mut fill = |x: usize, y: usize, w: usize, h: usize| {
        for cy in y..y + h {
            (x..x + w).for_each(|cx| grid.set_blocked(Cell::new(cx, cy), true));
        }
    };
    // Packing stations, one per 16 columns, each 2–3 wide somewhere inside its own slot with
    // a free column either side.
    let slots = (width / 16).max(1);
    for slot in 0..slots {
        let (start, end) = (slot * width / slots, (slot + 1) * width / slots);
        let station = between(rng, 2, 3);
        fill(between(rng, start + 1, end - 1 - station), 1, station, 2);
    }
    // Rack runs along x, 8–14 long, separated by cross aisles 1–2 wide that line up in every
    // rack row; a leftover under 4 cells joins the last run rather than standing alone.
    let right = width - PERIMETER_AISLE;
    let mut runs = Vec::new();
    let mut x = PERIMETER_AISLE;
    while x < right {
        let mut end = (x + between(rng, 8, 14)).min(right);
        if right - end < 4 {
            end = right;
        }
        runs.push((x, end - x));
        x = end + between(rng, 1, 2);
    }
    // Rack rows 1–2 deep (single or back to back) with aisles 1–3 wide between them.
    let bottom = height - PERIMETER_AISLE;
    let mut y = PACKING_ROWS;
    loop {
        let depth = between(rng, 1, 2);
        if y + depth > bottom {
            break;
        }
        for &(x, length) in &runs {
            fill(x, y, length, depth);
        }
        y += depth + between(rng, 1, 3);
    }
    grid
}
