//! D* Lite (Koenig & Likhachev 2002, the optimised final version with `k_m` and a moving start):
//! incremental replanning while obstacles appear and disappear under a moving robot.
//!
//! Hand-written because no maintained crate implements D* Lite.
//!
//! The search runs backwards from the goal. `g(s)` is the current estimate of the distance from
//! `s` to the goal and `rhs(s)` its one-step lookahead, `min c(s, s') + g(s')` over successors.
//! A vertex is consistent when the two agree; the inconsistent ones wait in a priority queue
//! keyed `[min(g, rhs) + h(start, s) + k_m, min(g, rhs)]`. When the robot moves, `k_m` grows by
//! the heuristic distance moved instead of every queued key being recomputed, so old keys stay
//! lower bounds and are corrected lazily when they reach the top.
//!
//! Lengths are exact, `a + b√2` with integer `a` and `b`. With `f64` sums, keys that tie in
//! truth come out an ulp apart in either direction, the heap then surfaces a vertex that ends
//! the search while a truly smaller key waits behind it, and the start keeps a stale distance.

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;
use std::ops::Add;

use qpath_environments::{Cell, Connectivity, Grid};

/// An exact path length, `ones + roots·√2`, or no path at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Length {
    Finite { ones: i64, roots: i64 },
    Infinite,
}

impl Length {
    const ZERO: Length = Length::finite(0, 0);

    const fn finite(ones: i64, roots: i64) -> Self {
        Length::Finite { ones, roots }
    }

    /// The cost of the move from `from` to the adjacent `to`.
    fn step(from: Cell, to: Cell) -> Self {
        if from.x != to.x && from.y != to.y {
            Length::finite(0, 1)
        } else {
            Length::finite(1, 0)
        }
    }

    /// [`Connectivity::free_space_distance`], exactly.
    fn free_space(connectivity: Connectivity, a: Cell, b: Cell) -> Self {
        // Grid sides fit in memory, so they fit in i64.
        let dx = a.x.abs_diff(b.x) as i64;
        let dy = a.y.abs_diff(b.y) as i64;
        match connectivity {
            Connectivity::Four => Length::finite(dx + dy, 0),
            Connectivity::Eight => Length::finite(dx.max(dy) - dx.min(dy), dx.min(dy)),
        }
    }

    fn to_f64(self) -> Option<f64> {
        match self {
            Length::Finite { ones, roots } => {
                Some(ones as f64 + roots as f64 * std::f64::consts::SQRT_2)
            }
            Length::Infinite => None,
        }
    }
}

impl Add for Length {
    type Output = Length;

    fn add(self, other: Length) -> Length {
        match (self, other) {
            (Length::Finite { ones: a, roots: b }, Length::Finite { ones: c, roots: d }) => {
                Length::finite(a + c, b + d)
            }
            _ => Length::Infinite,
        }
    }
}

impl Ord for Length {
    fn cmp(&self, other: &Self) -> Ordering {
        match (*self, *other) {
            (Length::Infinite, Length::Infinite) => Ordering::Equal,
            (Length::Infinite, Length::Finite { .. }) => Ordering::Greater,
            (Length::Finite { .. }, Length::Infinite) => Ordering::Less,
            (Length::Finite { ones: a, roots: b }, Length::Finite { ones: c, roots: d }) => {
                // The sign of x + y·√2; when x and y differ in sign, compare x² with 2y².
                let (x, y) = (i128::from(a - c), i128::from(b - d));
                match (x.cmp(&0), y.cmp(&0)) {
                    (Ordering::Equal, sign) | (sign, Ordering::Equal) => sign,
                    (Ordering::Greater, Ordering::Greater) => Ordering::Greater,
                    (Ordering::Less, Ordering::Less) => Ordering::Less,
                    (Ordering::Greater, Ordering::Less) => (x * x).cmp(&(2 * y * y)),
                    (Ordering::Less, Ordering::Greater) => (2 * y * y).cmp(&(x * x)),
                }
            }
        }
    }
}

impl PartialOrd for Length {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// A queue priority, compared lexicographically.
type Key = (Length, Length);

/// At most eight edges leave a cell; kept on the stack because they are read on every expansion.
type Edges = ([(usize, Length); 8], usize);

/// An incremental shortest-path planner from a moving start to a fixed goal on a [`Grid`] whose
/// cells may become blocked or free, with the move costs and corner rule of [`Grid::neighbours`].
#[derive(Debug, Clone)]
pub struct DStarLite {
    grid: Grid,
    connectivity: Connectivity,
    start: Cell,
    goal: Cell,
    k_m: Length,
    g: Vec<Length>,
    rhs: Vec<Length>,
    /// The key each vertex is queued under, `None` when it is consistent and so not queued. Heap
    /// entries that disagree with it are stale (lazy deletion) and skipped when they surface.
    queued: Vec<Option<Key>>,
    heap: BinaryHeap<Reverse<(Key, usize)>>,
    expansions: u64,
}

impl DStarLite {
    /// Plans from `start` to `goal` on `grid` (cost 1 orthogonal, √2 diagonal, no corner cutting:
    /// the moves of [`Grid::neighbours`] under `connectivity`). Endpoints that are blocked or off
    /// the grid are accepted; the goal is then unreachable and [`cost`](Self::cost) is `None`.
    pub fn new(grid: Grid, start: Cell, goal: Cell, connectivity: Connectivity) -> Self {
        let n = grid.n_cells();
        let mut planner = Self {
            grid,
            connectivity,
            start,
            goal,
            k_m: Length::ZERO,
            g: vec![Length::Infinite; n],
            rhs: vec![Length::Infinite; n],
            queued: vec![None; n],
            heap: BinaryHeap::new(),
            expansions: 0,
        };
        if let Some(goal_index) = planner.vertex(goal) {
            planner.rhs[goal_index] = planner.lookahead(goal);
            planner.update_vertex(goal_index);
        }
        planner.compute_shortest_path();
        planner
    }

    /// Length of the current shortest path from the current start to the goal; `None` if the
    /// goal cannot be reached (or the start or goal is blocked or off the grid).
    pub fn cost(&self) -> Option<f64> {
        self.g[self.vertex(self.start)?].to_f64()
    }

    /// The best next cell from the current start (the successor minimising move cost plus its
    /// distance to the goal, the first in [`Connectivity::moves`] order on ties); `None` if the
    /// goal is unreachable or the start is the goal.
    pub fn next_cell(&self) -> Option<Cell> {
        self.cost()?;
        self.best_successor(self.start)
    }

    /// The current shortest path, start and goal included, following [`next_cell`](Self::next_cell)
    /// from cell to cell; `None` if the goal is unreachable.
    pub fn path(&self) -> Option<Vec<Cell>> {
        self.cost()?;
        let mut path = vec![self.start];
        let mut current = self.start;
        while current != self.goal {
            assert!(
                path.len() <= self.grid.n_cells(),
                "D* Lite invariant broken: following g values looped"
            );
            current = self
                .best_successor(current)
                .expect("D* Lite invariant: a cell at finite distance has a successor closer");
            path.push(current);
        }
        Some(path)
    }

    /// The robot moved to `cell`: `k_m` grows by the heuristic distance from the previous start.
    /// Then the search resumes only as far as the new start needs, which costs no expansions
    /// when `cell` was [`next_cell`](Self::next_cell), and makes [`cost`](Self::cost) exact after
    /// a move anywhere else. A cell that is blocked or off the grid makes the goal unreachable.
    pub fn move_start(&mut self, cell: Cell) {
        self.k_m = self.k_m + Length::free_space(self.connectivity, self.start, cell);
        self.start = cell;
        self.compute_shortest_path();
    }

    /// Cells that became blocked (`true`) or free (`false`), applied in order, then a replan.
    /// Cells already in the requested state and cells off the grid are ignored. The start or the
    /// goal may be blocked too; [`cost`](Self::cost) is then `None` until it is freed again.
    pub fn set_blocked(&mut self, changes: &[(Cell, bool)]) {
        let mut changed = Vec::new();
        for &(cell, blocked) in changes {
            if self.grid.contains(cell) && self.grid.is_free(cell) == blocked {
                self.grid.set_blocked(cell, blocked);
                changed.push(cell);
            }
        }
        if changed.is_empty() {
            return;
        }
        // A cell's state decides its own edges and, through the corner rule, diagonal edges
        // between its orthogonal neighbours, so every vertex whose outgoing edges may differ is
        // the cell or one move away from it; their lookaheads are recomputed from scratch.
        let mut affected: Vec<usize> = changed
            .iter()
            .flat_map(|&cell| {
                let moves = self.connectivity.moves().iter();
                std::iter::once(Some(cell))
                    .chain(moves.map(move |&(dx, dy)| {
                        Some(Cell::new(
                            cell.x.checked_add_signed(dx)?,
                            cell.y.checked_add_signed(dy)?,
                        ))
                    }))
                    .flatten()
            })
            .filter_map(|cell| self.vertex(cell))
            .collect();
        affected.sort_unstable();
        affected.dedup();
        for index in affected {
            self.rhs[index] = self.lookahead(self.grid.cell(index));
            self.update_vertex(index);
        }
        self.compute_shortest_path();
    }

    /// The planner's current view of the map, with every change so far applied.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Vertex expansions so far, over the initial plan and every replan.
    pub fn expansions(&self) -> u64 {
        self.expansions
    }

    fn vertex(&self, cell: Cell) -> Option<usize> {
        self.grid.contains(cell).then(|| self.grid.index(cell))
    }

    /// The edges leaving `cell` as (vertex, cost). The grid graph is symmetric, so these are also
    /// the edges entering it. A blocked cell has none: [`Grid::step`] only checks where a move
    /// lands, but an edge out of an obstacle must cost ∞ like one into it.
    fn edges(&self, cell: Cell) -> Edges {
        let mut edges = ([(0, Length::ZERO); 8], 0);
        if self.grid.is_free(cell) {
            for (next, _) in self.grid.neighbours(cell, self.connectivity) {
                edges.0[edges.1] = (self.grid.index(next), Length::step(cell, next));
                edges.1 += 1;
            }
        }
        edges
    }

    /// `rhs(cell)`: 0 at a free goal, otherwise the best move cost plus successor distance.
    fn lookahead(&self, cell: Cell) -> Length {
        if cell == self.goal {
            return if self.grid.is_free(cell) {
                Length::ZERO
            } else {
                Length::Infinite
            };
        }
        let (edges, n) = self.edges(cell);
        edges[..n]
            .iter()
            .map(|&(next, cost)| cost + self.g[next])
            .min()
            .unwrap_or(Length::Infinite)
    }

    fn best_successor(&self, from: Cell) -> Option<Cell> {
        if from == self.goal {
            return None;
        }
        let (edges, n) = self.edges(from);
        edges[..n]
            .iter()
            .map(|&(next, cost)| (cost + self.g[next], next))
            .filter(|&(via, _)| via != Length::Infinite)
            // `min_by_key` keeps the first of equal minima: ties go to the earlier move.
            .min_by_key(|&(via, _)| via)
            .map(|(_, next)| self.grid.cell(next))
    }

    fn key(&self, index: usize) -> Key {
        let best = self.g[index].min(self.rhs[index]);
        let h = Length::free_space(self.connectivity, self.start, self.grid.cell(index));
        (best + h + self.k_m, best)
    }

    /// The start's key, and whether the start is consistent; an off-grid start is never reached.
    fn start_state(&self) -> (Key, bool) {
        match self.vertex(self.start) {
            Some(s) => (self.key(s), self.g[s] == self.rhs[s]),
            None => ((Length::Infinite, Length::Infinite), true),
        }
    }

    fn update_vertex(&mut self, index: usize) {
        if self.g[index] == self.rhs[index] {
            self.queued[index] = None;
        } else {
            let key = self.key(index);
            if self.queued[index] != Some(key) {
                self.push(index, key);
            }
        }
    }

    fn push(&mut self, index: usize, key: Key) {
        self.queued[index] = Some(key);
        self.heap.push(Reverse((key, index)));
        // Each vertex has at most one live entry, so past this size most entries are stale:
        // rebuilding from `queued` bounds memory over a long run at amortised O(1) per push.
        if self.heap.len() > 2 * self.grid.n_cells() + 64 {
            self.heap = self
                .queued
                .iter()
                .enumerate()
                .filter_map(|(i, key)| key.map(|key| Reverse((key, i))))
                .collect();
        }
    }

    /// The live queue entry with the smallest key, dropping stale entries above it.
    fn top(&mut self) -> Option<(Key, usize)> {
        while let Some(&Reverse((key, index))) = self.heap.peek() {
            if self.queued[index] == Some(key) {
                return Some((key, index));
            }
            self.heap.pop();
        }
        None
    }

    /// ComputeShortestPath of the optimised D* Lite, until the start is consistent and no queued
    /// key is below its key.
    fn compute_shortest_path(&mut self) {
        while let Some((k_old, u)) = self.top() {
            let (start_key, start_consistent) = self.start_state();
            if k_old >= start_key && start_consistent {
                break;
            }
            let k_new = self.key(u);
            if k_old < k_new {
                // Queued under an older start: only a lower bound, so requeue with the real key.
                self.push(u, k_new);
                continue;
            }
            self.expansions += 1;
            let (edges, n) = self.edges(self.grid.cell(u));
            if self.g[u] > self.rhs[u] {
                self.g[u] = self.rhs[u];
                self.queued[u] = None;
                for &(pred, cost) in &edges[..n] {
                    // The goal's rhs is fixed at 0, and `cost + g(u)` cannot beat it.
                    self.rhs[pred] = self.rhs[pred].min(cost + self.g[u]);
                    self.update_vertex(pred);
                }
            } else {
                let g_old = self.g[u];
                self.g[u] = Length::Infinite;
                for &(pred, cost) in &edges[..n] {
                    // `rhs(pred)` depended on `g(u)` only if `u` was one of its minimisers.
                    if self.rhs[pred] == cost + g_old {
                        self.rhs[pred] = self.lookahead(self.grid.cell(pred));
                    }
                    self.update_vertex(pred);
                }
                // `rhs(u)` does not depend on `g(u)`, but `u` itself may now be inconsistent.
                self.update_vertex(u);
            }
        }
    }
}
