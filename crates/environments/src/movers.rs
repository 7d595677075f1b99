//! Moving obstacles: AGVs and forklifts that patrol cyclic routes, and seeded random walkers.
//!
//! Where every mover is at time step `t` is a pure function of the movers, the seed and `t`
//! ([`Traffic`]), so a dynamic run is reproducible bit for bit. The collision rule lives here
//! once ([`Traffic::collides`]): moving into a cell that is occupied at the next step, or
//! swapping cells with a mover.

use crate::{Cell, Grid};

/// A mover that cannot be used on a grid; the text names the mover.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("mover {name:?}: {problem}")]
pub struct MoverError {
    /// The mover's name.
    pub name: String,
    /// What is wrong, lowercase.
    pub problem: String,
}

/// How a mover moves.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// Drives a closed route through these waypoints, in order, back to the first; consecutive
    /// waypoints share a row or a column (AGV lanes are straight). Two waypoints make a
    /// back-and-forth shuttle.
    Patrol(Vec<Cell>),
    /// Starts here and moves to a random free 4-neighbour (or stays) at each of its moves.
    RandomWalk(Cell),
}

/// One moving obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct Mover {
    name: String,
    /// Cells per time step, in (0, 1]: at most one cell per step, so a swap is the only way
    /// two bodies can pass through each other and the collision rule sees every crossing.
    speed: f64,
    motion: Motion,
    /// The patrol route expanded to every cell it passes, once around.
    cycle: Vec<Cell>,
}

impl Mover {
    /// Checks the mover against `grid`: speed in (0, 1], every route cell on the map and free.
    pub fn new(name: &str, motion: Motion, speed: f64, grid: &Grid) -> Result<Self, MoverError> {
        let fail = |problem: String| MoverError {
            name: name.to_string(),
            problem,
        };
        if !(speed > 0.0 && speed <= 1.0) {
            return Err(fail(format!(
                "speed must be in (0, 1] cells per step, found {speed}"
            )));
        }
        let check = |cell: Cell| {
            if !grid.contains(cell) {
                Err(fail(format!(
                    "cell {cell} is outside the {}x{} map",
                    grid.width(),
                    grid.height()
                )))
            } else if !grid.is_free(cell) {
                Err(fail(format!("cell {cell} is an obstacle")))
            } else {
                Ok(())
            }
        };
        let cycle = match &motion {
            Motion::RandomWalk(start) => {
                check(*start)?;
                vec![*start]
            }
            Motion::Patrol(waypoints) => {
                if waypoints.is_empty() {
                    return Err(fail("route has no waypoints".to_string()));
                }
                for &w in waypoints {
                    check(w)?;
                }
                let mut cycle = Vec::new();
                for (i, &from) in waypoints.iter().enumerate() {
                    let to = waypoints[(i + 1) % waypoints.len()];
                    if from.x != to.x && from.y != to.y {
                        return Err(fail(format!(
                            "route leg {from} -> {to} is not along one row or column"
                        )));
                    }
                    let leg = straight_leg(from, to);
                    for &cell in &leg {
                        check(cell).map_err(|e| MoverError {
                            problem: format!("route leg {from} -> {to} passes {}", e.problem),
                            ..e
                        })?;
                    }
                    cycle.extend(leg);
                }
                if cycle.is_empty() {
                    // Every waypoint is the same cell: a parked vehicle.
                    cycle.push(waypoints[0]);
                }
                cycle
            }
        };
        Ok(Self {
            name: name.to_string(),
            speed,
            motion,
            cycle,
        })
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Cells per time step.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// How it moves.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    /// How many of its own moves it has made by time `t`: the `t`-th step is a move when this
    /// count goes up, so a mover at speed 1/2 moves every other step.
    fn moves_by(&self, t: u64) -> u64 {
        // The cast truncates, which is the floor of a product that is never negative, in a few
        // instructions instead of a call to `floor` (a twentieth of training among movers).
        (t as f64 * self.speed) as u64
    }
}

/// The cells from `from` (included) toward `to` (excluded) along one row or column.
fn straight_leg(from: Cell, to: Cell) -> Vec<Cell> {
    let steps = from.x.abs_diff(to.x) + from.y.abs_diff(to.y);
    (0..steps)
        .map(|i| {
            let along = |a: usize, b: usize| if b >= a { a + i } else { a - i };
            if from.x == to.x {
                Cell::new(from.x, along(from.y, to.y))
            } else {
                Cell::new(along(from.x, to.x), from.y)
            }
        })
        .collect()
}

/// Where every mover is at every time step `0..=horizon` of one run, worked out all at once
/// ([`Traffic::new`]) or as a run gets there ([`Traffic::lazy`], [`Traffic::reach`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Traffic {
    n_movers: usize,
    /// The last step with positions of its own; movers stay put after it.
    horizon: usize,
    /// The last step whose positions are worked out so far (`horizon` once all are).
    known: usize,
    seed: u64,
    /// Where in its cycle each patrol starts.
    offsets: Vec<u64>,
    /// `positions[t * n_movers + m]`.
    positions: Vec<Cell>,
}

impl Traffic {
    /// The movers' positions for `seed` from step 0 to `horizon`. The seed sets where in its
    /// cycle each patrol starts and every random walker's choices, so runs with different
    /// seeds meet the traffic at different phases.
    pub fn new(grid: &Grid, movers: &[Mover], seed: u64, horizon: usize) -> Self {
        let mut traffic = Self::lazy(movers, seed, horizon);
        traffic.work_out_to(grid, movers, horizon);
        traffic
    }

    /// [`Traffic::new`] with only step 0 worked out: [`Traffic::reach`] works out the rest as a
    /// run gets there (an episode that ends early then never works out the steps it did not
    /// reach: training among movers spent half its time on them).
    pub fn lazy(movers: &[Mover], seed: u64, horizon: usize) -> Self {
        let offsets: Vec<u64> = (0..movers.len())
            .map(|m| mix(seed, m as u64, u64::MAX) % (movers[m].cycle.len() as u64))
            .collect();
        // Step 0: patrols at their offsets, walkers where they start.
        let positions = movers
            .iter()
            .zip(&offsets)
            .map(|(mover, &offset)| match mover.motion {
                Motion::Patrol(_) => mover.cycle[offset as usize],
                Motion::RandomWalk(_) => mover.cycle[0],
            })
            .collect();
        Self {
            n_movers: movers.len(),
            horizon,
            known: 0,
            seed,
            offsets,
            positions,
        }
    }

    /// Works out the positions on to step `last` (nothing when they are known that far), for
    /// the `grid` and `movers` the traffic was made with.
    fn work_out_to(&mut self, grid: &Grid, movers: &[Mover], last: usize) {
        assert_eq!(
            movers.len(),
            self.n_movers,
            "the movers the traffic was made with"
        );
        let (n, from) = (self.n_movers, self.known + 1);
        if last < from {
            return;
        }
        self.positions.resize((last + 1) * n, Cell::new(0, 0));
        // Mover by mover, each carrying its count of moves and its place in its cycle from one
        // step to the next, instead of a division per step.
        for (m, mover) in movers.iter().enumerate() {
            let mut moved = mover.moves_by(from as u64 - 1);
            let len = mover.cycle.len() as u64;
            let mut index = (self.offsets[m] + moved) % len;
            for t in from..=last {
                let now = mover.moves_by(t as u64);
                let was = self.positions[(t - 1) * n + m];
                self.positions[t * n + m] = match mover.motion {
                    Motion::Patrol(_) => {
                        index += now - moved;
                        if index >= len {
                            index %= len;
                        }
                        mover.cycle[index as usize]
                    }
                    Motion::RandomWalk(_) if now > moved => {
                        random_step(grid, was, mix(self.seed, m as u64, t as u64))
                    }
                    Motion::RandomWalk(_) => was,
                };
                moved = now;
            }
        }
        self.known = last;
    }

    /// Works out the positions of step `t` if they are not known yet, for the `grid` and
    /// `movers` the traffic was made with, in doubling chunks, so an episode that ends early
    /// costs little more than its own steps. [`Traffic::at`] and [`Traffic::collides`] then
    /// answer as [`Traffic::new`]'s traffic does up to `t`.
    pub fn reach(&mut self, grid: &Grid, movers: &[Mover], t: usize) {
        if t > self.known && self.known < self.horizon {
            let last = (2 * self.known).max(t).max(64).min(self.horizon);
            self.work_out_to(grid, movers, last);
        }
    }

    /// The last time step with positions of its own; movers stay put after it.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Every mover's cell at step `t`, in mover order: a step after the horizon is the
    /// horizon's.
    ///
    /// # Panics
    /// If the traffic is lazy and has not [`Traffic::reach`]ed `t`: the movers would silently
    /// stand where they were last worked out. One compare a step, which a run never fails.
    pub fn at(&self, t: usize) -> &[Cell] {
        assert!(
            t <= self.known || self.known == self.horizon,
            "traffic asked for step {t}, worked out to {}",
            self.known
        );
        let t = t.min(self.known);
        &self.positions[t * self.n_movers..(t + 1) * self.n_movers]
    }

    /// Whether a mover is on `cell` at step `t`.
    pub fn occupied(&self, cell: Cell, t: usize) -> bool {
        self.at(t).contains(&cell)
    }

    /// Whether the robot collides moving from `from` to `to` between steps `t` and `t + 1`:
    /// `to` is occupied at `t + 1`, or a mover goes from `to` to `from` (a swap). Waiting
    /// (`from == to`) collides when a mover drives into the robot. Paths that cross between
    /// cells without sharing one (a diagonal robot move across a mover's orthogonal one) do not
    /// count: the rule works on cells, as the grid does.
    pub fn collides(&self, from: Cell, to: Cell, t: usize) -> bool {
        let (now, next) = (self.at(t), self.at(t + 1));
        next.contains(&to)
            || now
                .iter()
                .zip(next)
                .any(|(&was, &will)| was == to && will == from)
    }
}

/// A random free 4-neighbour of `cell`, or `cell` itself, uniformly.
fn random_step(grid: &Grid, cell: Cell, bits: u64) -> Cell {
    let mut options = [cell; 5];
    let mut count = 1;
    for (dx, dy) in [(0, -1), (0, 1), (-1, 0), (1, 0)] {
        if let Some(next) = grid.step(cell, (dx, dy)) {
            options[count] = next;
            count += 1;
        }
    }
    // Multiply-shift maps the 64 uniform bits onto 0..count without a modulo bias.
    options[((u128::from(bits) * count as u128) >> 64) as usize]
}

/// A counter-based hash of (seed, mover, step): random walkers need no sequential RNG state, so
/// the step `t` draw is the same whatever was asked before it.
fn mix(seed: u64, mover: u64, t: u64) -> u64 {
    splitmix64(seed ^ splitmix64(mover.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ splitmix64(t)))
}

/// SplitMix64's output function (Steele et al. 2014): the one seed mixer of the workspace
/// (run seeds, traffic seeds and the walkers' counter-based draws all derive through it).
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse_map;

    fn room() -> Grid {
        parse_map(".....\n.#...\n.....\n", "room".as_ref()).unwrap()
    }

    #[test]
    fn a_shuttle_goes_back_and_forth() {
        let grid = room();
        let shuttle = Mover::new(
            "s",
            Motion::Patrol(vec![Cell::new(0, 0), Cell::new(3, 0)]),
            1.0,
            &grid,
        )
        .unwrap();
        assert_eq!(shuttle.cycle.len(), 6);
        let traffic = Traffic::new(&grid, &[shuttle], 0, 12);
        let xs: Vec<usize> = (0..12).map(|t| traffic.at(t)[0].x).collect();
        // Some phase of the cycle 0 1 2 3 2 1.
        let cycle = [0, 1, 2, 3, 2, 1];
        let phase = cycle.iter().position(|&x| x == xs[0]).unwrap();
        let expected: Vec<usize> = (0..12).map(|t| cycle[(phase + t) % 6]).collect();
        assert!(
            xs == expected || {
                // x = 1 and 2 appear twice in the cycle: try the other occurrence.
                let phase = cycle.iter().rposition(|&x| x == xs[0]).unwrap();
                xs == (0..12).map(|t| cycle[(phase + t) % 6]).collect::<Vec<_>>()
            },
            "{xs:?}"
        );
    }

    /// An open 9×9 map with a random walker (at `walker_speed`) from its centre and a patrol
    /// around its border at speed 0.7.
    fn open_square(walker_speed: f64) -> (Grid, [Mover; 2]) {
        let grid = parse_map(&".........\n".repeat(9), "open".as_ref()).unwrap();
        let walker = Mover::new(
            "w",
            Motion::RandomWalk(Cell::new(4, 4)),
            walker_speed,
            &grid,
        );
        let corners = [(0, 0), (8, 0), (8, 8), (0, 8)].map(|(x, y)| Cell::new(x, y));
        let patrol = Mover::new("p", Motion::Patrol(corners.to_vec()), 0.7, &grid);
        let movers = [walker.unwrap(), patrol.unwrap()];
        (grid, movers)
    }

    #[test]
    fn occupancy_is_a_function_of_seed_and_step() {
        let (grid, movers) = open_square(1.0);
        let a = Traffic::new(&grid, &movers, 42, 300);
        assert_eq!(a, Traffic::new(&grid, &movers, 42, 300));
        // A longer horizon extends the same schedule; it does not reshuffle it.
        let longer = Traffic::new(&grid, &movers, 42, 500);
        assert!((0..=300).all(|t| a.at(t) == longer.at(t)));
        assert_ne!(a, Traffic::new(&grid, &movers, 43, 300));
        // The walker moves one cell or stays, and never leaves the free cells.
        for t in 0..300 {
            let (was, will) = (a.at(t)[0], a.at(t + 1)[0]);
            assert!(was.x.abs_diff(will.x) + was.y.abs_diff(will.y) <= 1);
            assert!(grid.is_free(will));
        }
        assert!(
            (0..300).any(|t| a.at(t)[0] != a.at(0)[0]),
            "the walker moves"
        );
    }

    /// Traffic worked out as a run gets there ([`Traffic::reach`]) is the traffic worked out at
    /// once, step for step, and stays put past its limit as that one does.
    #[test]
    fn traffic_reached_step_by_step_is_the_whole_traffic() {
        let (grid, [walker, patrol]) = open_square(0.6);
        let movers = [
            walker,
            patrol,
            // A patrol that moves every step, and a parked one (a cycle of one cell).
            Mover::new(
                "fast",
                Motion::Patrol(vec![Cell::new(2, 3), Cell::new(6, 3)]),
                1.0,
                &grid,
            )
            .unwrap(),
            Mover::new("parked", Motion::Patrol(vec![Cell::new(5, 5)]), 0.9, &grid).unwrap(),
        ];
        let whole = Traffic::new(&grid, &movers, 7, 150);
        let mut jumped = Traffic::lazy(&movers, 7, 150);
        jumped.reach(&grid, &movers, 97);
        assert_eq!(jumped.known, 97);
        assert!((0..=97).all(|t| jumped.at(t) == whole.at(t)));
        let mut lazy = Traffic::lazy(&movers, 7, 150);
        for t in 0..=200 {
            lazy.reach(&grid, &movers, t + 1);
            assert!(lazy.known > t.min(149), "step {t}");
            assert_eq!(lazy.at(t), whole.at(t), "step {t}");
            assert_eq!(lazy.at(t + 1), whole.at(t + 1), "step {}", t + 1);
        }
        assert_eq!(lazy, whole);
        assert!(
            (0..150).any(|t| whole.at(t)[0] != whole.at(0)[0]),
            "the walker moves"
        );
        // Both against the rules as written: a patrol at its offset plus its moves, a walker
        // stepping whenever its count of moves goes up.
        let moves = |t: usize, speed: f64| (t as f64 * speed).floor() as u64;
        for t in 1..=150 {
            for (m, patrol) in movers.iter().enumerate().skip(1) {
                let cycle = &patrol.cycle;
                let index = (whole.offsets[m] + moves(t, patrol.speed)) % cycle.len() as u64;
                assert_eq!(
                    whole.at(t)[m],
                    cycle[index as usize],
                    "patrol {m} at step {t}"
                );
            }
            let was = whole.at(t - 1)[0];
            let walker = if moves(t, 0.6) > moves(t - 1, 0.6) {
                random_step(&grid, was, mix(7, 0, t as u64))
            } else {
                was
            };
            assert_eq!(whole.at(t)[0], walker, "walker at step {t}");
        }
    }

    #[test]
    fn half_speed_moves_every_other_step() {
        let grid = room();
        let slow = Mover::new(
            "slow",
            Motion::Patrol(vec![Cell::new(0, 2), Cell::new(4, 2)]),
            0.5,
            &grid,
        )
        .unwrap();
        let traffic = Traffic::new(&grid, &[slow], 3, 20);
        let moved: Vec<bool> = (0..20)
            .map(|t| traffic.at(t) != traffic.at(t + 1))
            .collect();
        assert_eq!(moved.iter().filter(|&&m| m).count(), 10, "{moved:?}");
        assert!(moved.windows(2).all(|w| w[0] != w[1]), "{moved:?}");
    }

    #[test]
    fn swaps_and_arrivals_collide() {
        let grid = room();
        let shuttle = Mover::new(
            "s",
            Motion::Patrol(vec![Cell::new(0, 2), Cell::new(4, 2)]),
            1.0,
            &grid,
        )
        .unwrap();
        let traffic = Traffic::new(&grid, &[shuttle], 0, 20);
        let t = (0..19)
            .find(|&t| traffic.at(t)[0].x < traffic.at(t + 1)[0].x)
            .unwrap();
        let (was, will) = (traffic.at(t)[0], traffic.at(t + 1)[0]);
        // Moving against the shuttle into its cell: a swap.
        assert!(traffic.collides(will, was, t));
        // Moving into the cell it arrives at.
        assert!(traffic.collides(Cell::new(will.x, 1), will, t));
        // Waiting where it arrives: it drives into the robot.
        assert!(traffic.collides(will, will, t));
        // Following it one cell behind is safe.
        if was.x > 0 {
            assert!(!traffic.collides(Cell::new(was.x - 1, 2), was, t));
        }
    }

    #[test]
    fn bad_movers_name_themselves() {
        let grid = room();
        let err = |motion, speed| Mover::new("agv-7", motion, speed, &grid).unwrap_err();
        let line = |a: (usize, usize), b: (usize, usize)| {
            Motion::Patrol(vec![Cell::new(a.0, a.1), Cell::new(b.0, b.1)])
        };
        assert_eq!(
            err(line((0, 1), (4, 1)), 1.0).to_string(),
            "mover \"agv-7\": route leg (0,1) -> (4,1) passes cell (1,1) is an obstacle"
        );
        assert_eq!(
            err(line((0, 0), (9, 0)), 1.0).to_string(),
            "mover \"agv-7\": cell (9,0) is outside the 5x3 map"
        );
        assert_eq!(
            err(line((0, 0), (2, 2)), 1.0).to_string(),
            "mover \"agv-7\": route leg (0,0) -> (2,2) is not along one row or column"
        );
        for speed in [0.0, -1.0, 1.5, f64::NAN] {
            assert!(
                err(line((0, 0), (4, 0)), speed)
                    .to_string()
                    .contains("speed must be in (0, 1]"),
                "{speed}"
            );
        }
        assert!(
            err(Motion::RandomWalk(Cell::new(1, 1)), 1.0)
                .to_string()
                .contains("cell (1,1) is an obstacle")
        );
    }
}
