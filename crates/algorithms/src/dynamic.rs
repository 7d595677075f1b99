//! Driving a robot among movers one time step at a time: a learned policy, a fixed path, or
//! D* Lite replanning around the movers it senses, each with a choice of [`Avoidance`].

use qpath_environments::{Cell, Connectivity, Grid, Mdp, Traffic};

use crate::{DStarLite, Policy};

/// What the robot does when the move it wants would collide with a mover.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Avoidance {
    /// Nothing: it drives on and collides.
    Blind,
    /// It waits in place for one step.
    Wait,
    /// It takes the best of its other moves that is free, and waits if none is.
    NextBest,
}

impl Avoidance {
    /// Every avoidance, in the order of their names.
    pub const ALL: [Avoidance; 3] = [Avoidance::Blind, Avoidance::Wait, Avoidance::NextBest];

    /// `blind`, `wait` or `next-best`.
    pub fn name(self) -> &'static str {
        match self {
            Avoidance::Blind => "blind",
            Avoidance::Wait => "wait",
            Avoidance::NextBest => "next-best",
        }
    }

    /// The avoidance called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// One drive among movers.
#[derive(Debug, Clone, PartialEq)]
pub struct Execution {
    /// The robot's cell at every step, the start first.
    pub cells: Vec<Cell>,
    /// Whether it reached the goal within the step budget.
    pub reached: bool,
    /// Steps on which it collided with a mover: it moved into a cell occupied at the next step,
    /// swapped with a mover, or a mover drove into it while it waited.
    pub collisions: usize,
    /// Steps it stood still.
    pub waits: usize,
    /// Distance driven: 1 per straight move, √2 per diagonal one.
    pub length: f64,
}

impl Execution {
    /// Time steps taken (to the goal when [`Execution::reached`]).
    pub fn steps(&self) -> usize {
        self.cells.len() - 1
    }

    /// Reached the goal and never collided.
    pub fn succeeded(&self) -> bool {
        self.reached && self.collisions == 0
    }
}

/// Drives from `start` until `goal` or `budget` steps, starting at step 0 of `traffic`. At each
/// step `wants(cell, t)` lists the cells the controller would move to, best first (each one
/// legal move away, or the robot's own cell for staying put); an empty list means wait. A collision does not stop the robot: it is
/// counted and the drive goes on, so blind methods are scored by how often they crash.
pub fn execute(
    traffic: &Traffic,
    start: Cell,
    goal: Cell,
    budget: usize,
    avoidance: Avoidance,
    mut wants: impl FnMut(Cell, usize) -> Vec<Cell>,
) -> Execution {
    let mut cell = start;
    let mut run = Execution {
        cells: vec![start],
        reached: false,
        collisions: 0,
        waits: 0,
        length: 0.0,
    };
    for t in 0..budget {
        if cell == goal {
            break;
        }
        let options = wants(cell, t);
        let free = |to: Cell| !traffic.collides(cell, to, t);
        let next = match avoidance {
            Avoidance::Blind => options.first().copied(),
            Avoidance::Wait => options.first().copied().filter(|&to| free(to)),
            Avoidance::NextBest => options.iter().copied().find(|&to| free(to)),
        }
        .unwrap_or(cell);
        run.collisions += usize::from(!free(next));
        if next == cell {
            run.waits += 1;
        } else {
            run.length += cell.euclidean(next);
        }
        cell = next;
        run.cells.push(cell);
    }
    run.reached = cell == goal;
    run
}

/// A learned policy as a controller: its allowed actions by preference, best first (the lowest
/// action index first among equals, as in [`crate::greedy_path`]). An action into a wall or the
/// border means staying put, as in the MDP: a policy that bumps is stuck, here as in its
/// static greedy rollout, and only a mover in the way makes it consider its other actions.
pub fn policy_moves<'a>(
    mdp: &'a Mdp,
    policy: &'a dyn Policy,
) -> impl FnMut(Cell, usize) -> Vec<Cell> + 'a {
    move |cell, _| {
        let grid = mdp.grid();
        let state = grid.index(cell);
        let mut actions: Vec<(usize, f64)> = (0..mdp.n_actions())
            .filter(|&a| policy.allowed(state, a))
            .map(|a| (a, policy.preference(state, a)))
            .collect();
        // Stable: ties keep action order.
        actions.sort_by(|x, y| y.1.total_cmp(&x.1));
        actions
            .into_iter()
            .map(|(a, _)| mdp.target(state, a).map_or(cell, |s| grid.cell(s)))
            .collect()
    }
}

/// A fixed path as a controller: the cell after the robot's on `path`. Off the path (it never
/// leaves it under these controllers) or at its end it waits.
pub fn path_moves(path: Vec<Cell>) -> impl FnMut(Cell, usize) -> Vec<Cell> {
    move |cell, _| {
        path.iter()
            .position(|&c| c == cell)
            .and_then(|i| path.get(i + 1).copied())
            .into_iter()
            .collect()
    }
}

/// D* Lite as a controller. Before each step it senses every mover within `radius` cells
/// (Chebyshev distance) of the robot, with the cell that mover will be on next (announced
/// intent, as AGVs broadcast it), marks those cells blocked and the cells movers left free,
/// replans incrementally and proposes the next cell of its path.
pub fn dstar_moves<'a>(
    grid: &Grid,
    goal: Cell,
    connectivity: Connectivity,
    traffic: &'a Traffic,
    radius: usize,
) -> impl FnMut(Cell, usize) -> Vec<Cell> + 'a {
    let mut planner: Option<DStarLite> = None;
    let grid = grid.clone();
    let mut sensed: Vec<Cell> = Vec::new();
    move |cell, t| {
        let planner =
            planner.get_or_insert_with(|| DStarLite::new(grid.clone(), cell, goal, connectivity));
        planner.move_start(cell);
        let near = |c: &Cell| c.x.abs_diff(cell.x).max(c.y.abs_diff(cell.y)) <= radius;
        let mut now: Vec<Cell> = traffic
            .at(t)
            .iter()
            .zip(traffic.at(t + 1))
            .filter(|(was, _)| near(was))
            .flat_map(|(&was, &will)| [was, will])
            .filter(|&c| c != cell)
            .collect();
        now.sort_by_key(|c| (c.y, c.x));
        now.dedup();
        let changes: Vec<(Cell, bool)> = sensed
            .iter()
            .filter(|c| !now.contains(c))
            .map(|&c| (c, false))
            .chain(
                now.iter()
                    .filter(|c| !sensed.contains(c))
                    .map(|&c| (c, true)),
            )
            .collect();
        if !changes.is_empty() {
            planner.set_blocked(&changes);
        }
        sensed = now;
        planner.next_cell().into_iter().collect()
    }
}
