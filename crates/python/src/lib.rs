//! The Rust half of the `qpath` Python package (`qpath._qpath`): maps, planners, the oracle
//! distance field, training any learner, and the environment core that the Gymnasium
//! environments in `python/qpath/envs.py` step.
//!
//! Every check is the one the command line makes (`Algorithm::from_params`, `Mdp::new`,
//! `Mover::new`), so a bad name or value raises `ValueError` with the same one-line message,
//! and a bad map raises `qpath.MapError` (a `ValueError`) naming the file and line. PyO3 turns
//! a Rust panic into a Python exception, so nothing aborts the interpreter.

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use qpath_algorithms::{
    Algorithm, Arithmetic, Backend, COMMON_PARAMS, GreedyEvaluations, Kernel, LEARNERS, Param,
    Planner, Policy, greedy_path, greedy_reaches_within, rng, train_lanes,
};
use qpath_environments::{
    Cell, CollisionMode, Connectivity, DistanceField, Family, Grid, Mdp, MdpConfig, Motion, Mover,
    Traffic, far_endpoints, generate, splitmix64 as splitmix, step_among, to_movingai,
};

pyo3::create_exception!(
    qpath,
    MapError,
    PyValueError,
    "A map or scenario file that cannot be parsed; the message names the file and line."
);

/// The maps and specs the registered environments are built from, compiled in so that an
/// installed wheel needs no checkout. `(path relative to experiments/, text)`.
const EXPERIMENT_FILES: [(&str, &str); 5] = [
    (
        "maps/workshop.map",
        include_str!("../../../experiments/maps/workshop.map"),
    ),
    (
        "maps/workshop-open.map",
        include_str!("../../../experiments/maps/workshop-open.map"),
    ),
    ("fig1.toml", include_str!("../../../experiments/fig1.toml")),
    (
        "fig1-open.toml",
        include_str!("../../../experiments/fig1-open.toml"),
    ),
    ("fig3.toml", include_str!("../../../experiments/fig3.toml")),
];

fn value_error(err: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(err.to_string())
}

fn map_error(err: qpath_environments::MapError) -> PyErr {
    match &err {
        qpath_environments::MapError::Io { source, .. }
            if source.kind() == std::io::ErrorKind::NotFound =>
        {
            PyFileNotFoundError::new_err(err.to_string())
        }
        qpath_environments::MapError::Io { .. } => PyOSError::new_err(err.to_string()),
        _ => MapError::new_err(err.to_string()),
    }
}

/// A grid map: `(x, y)` = (column, row), origin top left, y growing downward.
#[pyclass(frozen, module = "qpath")]
struct Map {
    grid: Grid,
    source: String,
}

impl Map {
    /// `cell` as a cell of this map, or the CLI's error naming `role` and the map.
    fn cell(&self, role: &'static str, (x, y): (i64, i64)) -> PyResult<Cell> {
        let (width, height) = (self.grid.width(), self.grid.height());
        match (usize::try_from(x), usize::try_from(y)) {
            (Ok(x), Ok(y)) => {
                let cell = Cell::new(x, y);
                self.grid
                    .check_endpoint(role, cell)
                    .map_err(|e| value_error(format!("{}: {e}", self.source)))?;
                Ok(cell)
            }
            _ => Err(value_error(format!(
                "{}: {role} ({x},{y}) is outside the {width}x{height} map",
                self.source
            ))),
        }
    }
}

#[pymethods]
impl Map {
    /// Columns.
    #[getter]
    fn width(&self) -> usize {
        self.grid.width()
    }

    /// Rows.
    #[getter]
    fn height(&self) -> usize {
        self.grid.height()
    }

    /// Free (passable) cells.
    #[getter]
    fn n_free(&self) -> usize {
        self.grid.n_free()
    }

    /// Where the map came from (a file path, or a description of a generated map).
    #[getter]
    fn source(&self) -> &str {
        &self.source
    }

    /// The obstacles as a boolean array of shape (height, width), indexed `[y, x]`.
    fn blocked<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<bool>>> {
        let blocked: Vec<bool> = (0..self.grid.n_cells())
            .map(|i| !self.grid.is_free(self.grid.cell(i)))
            .collect();
        blocked
            .into_pyarray(py)
            .reshape([self.grid.height(), self.grid.width()])
    }

    /// Whether `(x, y)` is on the map and free.
    fn is_free(&self, cell: (i64, i64)) -> bool {
        match (usize::try_from(cell.0), usize::try_from(cell.1)) {
            (Ok(x), Ok(y)) => self.grid.is_free(Cell::new(x, y)),
            _ => false,
        }
    }

    /// A far-apart start and goal in the largest connected region, `((x, y), (x, y))`: the pair
    /// qpath's map sets and `qpath train` without `--start/--goal` use. `None` with fewer than
    /// two free cells.
    fn far_endpoints(&self) -> Option<((usize, usize), (usize, usize))> {
        far_endpoints(&self.grid).map(|(s, g)| ((s.x, s.y), (g.x, g.y)))
    }

    /// The map as a MovingAI `.map` text.
    fn to_movingai(&self) -> String {
        to_movingai(&self.grid)
    }

    fn __repr__(&self) -> String {
        format!(
            "<qpath.Map {}x{}, {} free cells, from {}>",
            self.grid.width(),
            self.grid.height(),
            self.grid.n_free(),
            self.source
        )
    }
}

/// Loads a MovingAI `.map` file or a plain ASCII map (`.` free, `#` blocked).
#[pyfunction]
fn load_map(path: PathBuf) -> PyResult<Map> {
    let grid = qpath_environments::load_map(&path).map_err(map_error)?;
    Ok(Map {
        grid,
        source: path.display().to_string(),
    })
}

/// Parses a map from text; `source` names it in error messages.
#[pyfunction]
#[pyo3(signature = (text, source = "<string>"))]
fn parse_map(text: &str, source: &str) -> PyResult<Map> {
    let grid = qpath_environments::parse_map(text, Path::new(source)).map_err(map_error)?;
    Ok(Map {
        grid,
        source: source.to_string(),
    })
}

/// A generated map of a family (`random` with a `density` in [0, 1), `maze`, `rooms`,
/// `warehouse`): the same map a `[[maps]]` set or `qpath generate` makes for the seed.
#[pyfunction]
#[pyo3(signature = (family, width, height, density = None, seed = 0))]
fn generate_map(
    family: &str,
    width: usize,
    height: usize,
    density: Option<f64>,
    seed: u64,
) -> PyResult<Map> {
    let kind = Family::from_name(family, density).map_err(value_error)?;
    let grid = generate(kind, width, height, seed).map_err(value_error)?;
    Ok(Map {
        grid,
        source: format!("generated {family} {width}x{height} seed {seed}"),
    })
}

fn connectivity(value: u8) -> PyResult<Connectivity> {
    match value {
        4 => Ok(Connectivity::Four),
        8 => Ok(Connectivity::Eight),
        _ => Err(value_error(format!(
            "connectivity must be 4 or 8, found {value}"
        ))),
    }
}

fn collision(name: &str) -> PyResult<CollisionMode> {
    match name {
        "stay" => Ok(CollisionMode::Stay),
        "terminate" => Ok(CollisionMode::Terminate),
        _ => Err(value_error(format!(
            "collision must be \"stay\" or \"terminate\", found {name:?}"
        ))),
    }
}

fn positive(name: &str, value: usize) -> PyResult<NonZeroUsize> {
    NonZeroUsize::new(value).ok_or_else(|| value_error(format!("{name} must be positive")))
}

/// Plans a shortest path; returns `{"found", "length", "path"}` as `qpath plan` prints it.
#[pyfunction]
#[pyo3(signature = (map, start, goal, connectivity = 4, planner = "astar"))]
fn plan<'py>(
    py: Python<'py>,
    map: &Map,
    start: (i64, i64),
    goal: (i64, i64),
    connectivity: u8,
    planner: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let (start, goal) = (map.cell("start", start)?, map.cell("goal", goal)?);
    map.grid
        .check_endpoints(start, goal)
        .map_err(|e| value_error(format!("{}: {e}", map.source)))?;
    let moves = self::connectivity(connectivity)?;
    let planner = Planner::from_name(planner).ok_or_else(|| {
        let known: Vec<_> = Planner::ALL.iter().map(|p| p.name()).collect();
        value_error(format!(
            "unknown planner {planner:?} (known: {})",
            known.join(", ")
        ))
    })?;
    let result = qpath_algorithms::plan(&map.grid, start, goal, moves, planner);
    let out = PyDict::new(py);
    out.set_item("found", result.is_some())?;
    out.set_item("length", result.as_ref().map(|p| p.length))?;
    let path: Vec<(usize, usize)> = result
        .iter()
        .flat_map(|p| p.cells.iter().map(|c| (c.x, c.y)))
        .collect();
    out.set_item("path", path)?;
    Ok(out)
}

/// The exact optimal length from every cell to `goal`, shape (height, width), `inf` where the
/// goal cannot be reached (obstacles included).
#[pyfunction]
#[pyo3(signature = (map, goal, connectivity = 4))]
fn oracle<'py>(
    py: Python<'py>,
    map: &Map,
    goal: (i64, i64),
    connectivity: u8,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let goal = map.cell("goal", goal)?;
    let field = DistanceField::to_goal(&map.grid, goal, self::connectivity(connectivity)?);
    let lengths: Vec<f64> = (0..map.grid.n_cells())
        .map(|i| field.distance(map.grid.cell(i)).unwrap_or(f64::INFINITY))
        .collect();
    lengths
        .into_pyarray(py)
        .reshape([map.grid.height(), map.grid.width()])
}

fn build_mdp(
    map: &Map,
    start: (i64, i64),
    goal: (i64, i64),
    connectivity: u8,
    collision: &str,
    step_cap: usize,
) -> PyResult<Mdp> {
    let config = MdpConfig {
        connectivity: self::connectivity(connectivity)?,
        collision: self::collision(collision)?,
        step_cap: positive("step_cap", step_cap)?.get(),
    };
    let (start, goal) = (map.cell("start", start)?, map.cell("goal", goal)?);
    map.grid
        .check_endpoints(start, goal)
        .map_err(|e| value_error(format!("{}: {e}", map.source)))?;
    Mdp::new(map.grid.clone(), start, goal, config)
        .map_err(|e| value_error(format!("{}: {e}", map.source)))
}

/// The [`Backend`] that `backend` and `near_zero` name, chosen here at the module's edge
/// (`"auto"`: the widest kernel of this CPU; the faster arithmetic, timed now).
fn backend(kernel: &str, near_zero: &str) -> PyResult<Backend> {
    let arithmetic = match near_zero {
        "auto" => None,
        name => Some(Arithmetic::from_name(name).ok_or_else(|| {
            value_error(format!(
                "near_zero = {name:?}: expected one of auto, emulated, hardware"
            ))
        })?),
    };
    let kernel = match kernel {
        "auto" => None,
        name => Some(Kernel::from_name(name).ok_or_else(|| {
            value_error(format!(
                "backend = {name:?}: expected one of auto, scalar, avx2, avx512"
            ))
        })?),
    };
    let stopwatch = |work: &mut dyn FnMut()| {
        #[expect(
            clippy::disallowed_methods,
            reason = "times two arithmetics that give the same bits, to pick the faster"
        )]
        let started = Instant::now();
        work();
        started.elapsed()
    };
    Backend::choose(kernel, arithmetic, stopwatch).map_err(|e| value_error(format!("backend: {e}")))
}

/// Trains one learner per seed of `seeds` as `qpath train` does for each (bit for bit, whatever
/// the backend), and returns a dict of its fields per seed, plus the Q table `q` of shape
/// (n_states, n_actions), states being row-major cell indices `y * width + x`. Several seeds
/// are stepped as lanes of one core, by `backend`'s kernel where it steps the learner.
#[pyfunction]
#[pyo3(signature = (map, start, goal, algo, episodes, seeds, connectivity, collision, step_cap, eval_every, params, backend, near_zero))]
#[allow(clippy::too_many_arguments)]
fn train<'py>(
    py: Python<'py>,
    map: &Map,
    start: (i64, i64),
    goal: (i64, i64),
    algo: &str,
    episodes: usize,
    seeds: Vec<u64>,
    connectivity: u8,
    collision: &str,
    step_cap: usize,
    eval_every: usize,
    params: Vec<(String, String)>,
    backend: &str,
    near_zero: &str,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let mdp = build_mdp(map, start, goal, connectivity, collision, step_cap)?;
    let pairs: Vec<(&str, &str)> = params
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_str()))
        .collect();
    let algorithm = Algorithm::from_params(algo, &pairs).map_err(value_error)?;
    positive("episodes", episodes)?;
    let eval_every = positive("eval_every", eval_every)?;
    if seeds.is_empty() {
        return Err(value_error("seeds: expected at least one seed"));
    }
    let backend = self::backend(backend, near_zero)?;
    // Training holds no Python object, so other Python threads run meanwhile.
    let (runs, wall_s) = py.detach(|| {
        let mut evaluations: Vec<GreedyEvaluations> = seeds
            .iter()
            .map(|_| GreedyEvaluations::new(&mdp, eval_every, 0.0))
            .collect();
        #[expect(
            clippy::disallowed_methods,
            reason = "wall_s of `train`, reported as timing"
        )]
        let started = Instant::now();
        // One seed through `train`: the single-run loop, as `qpath train` runs it.
        let trained = match seeds.as_slice() {
            [seed] => vec![qpath_algorithms::train(
                &mdp,
                &algorithm,
                episodes,
                *seed,
                backend.arithmetic(),
                &mut evaluations[0],
            )],
            _ => train_lanes(
                &mdp,
                &algorithm,
                episodes,
                &seeds,
                backend,
                &mut evaluations,
            ),
        };
        let wall_s = started.elapsed().as_secs_f64() / seeds.len() as f64;
        (
            trained.into_iter().zip(evaluations).collect::<Vec<_>>(),
            wall_s,
        )
    });
    let (n_states, n_actions) = (mdp.n_states(), mdp.n_actions());
    let mut out = Vec::with_capacity(runs.len());
    for ((trained, evaluations), seed) in runs.into_iter().zip(seeds) {
        let greedy = greedy_path(&mdp, trained.policy.as_ref());
        let q: Vec<f64> = (0..n_states)
            .flat_map(|s| (0..n_actions).map(move |a| (s, a)))
            .map(|(s, a)| trained.policy.q(s, a))
            .collect();
        let run = PyDict::new(py);
        run.set_item("algo", algorithm.name)?;
        run.set_item("episodes", episodes)?;
        run.set_item("seed", seed)?;
        run.set_item("env_steps", trained.env_steps)?;
        run.set_item("greedy_path_length", greedy.length)?;
        run.set_item("optimal_length", mdp.optimal_length())?;
        run.set_item("converged_episode", evaluations.converged_episode())?;
        run.set_item("wall_s", wall_s)?;
        run.set_item("q", q.into_pyarray(py).reshape([n_states, n_actions])?)?;
        out.push(run);
    }
    Ok(out)
}

/// The learners, from the registry `qpath learners` prints: each a dict of `name`, `summary`,
/// `default_epsilon_schedule` and `params` (a list of `key`, `default`, `accepts`), in table
/// order; the parameters every learner takes are `common_params()`'s.
#[pyfunction]
fn learners(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    LEARNERS
        .iter()
        .map(|learner| {
            let out = PyDict::new(py);
            out.set_item("name", learner.name)?;
            out.set_item("summary", learner.summary)?;
            out.set_item("default_epsilon_schedule", learner.default_schedule)?;
            out.set_item("params", param_dicts(py, learner.params)?)?;
            Ok(out)
        })
        .collect()
}

/// The parameters every learner takes, as `learners()` gives a learner's own.
#[pyfunction]
fn common_params(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    param_dicts(py, &COMMON_PARAMS)
}

fn param_dicts<'py>(py: Python<'py>, params: &[Param]) -> PyResult<Vec<Bound<'py, PyDict>>> {
    params
        .iter()
        .map(|param| {
            let out = PyDict::new(py);
            out.set_item("key", param.key)?;
            out.set_item("default", param.default)?;
            out.set_item("accepts", param.accepts)?;
            Ok(out)
        })
        .collect()
}

/// The stepping core of the Gymnasium environments: the paper's MDP (states are row-major cell
/// indices), and optionally movers whose traffic each `reset` reseeds. A mover collision is a
/// collision like a wall, the rule qpath's online training uses.
#[pyclass(module = "qpath._qpath")]
struct EnvCore {
    mdp: Mdp,
    movers: Vec<Mover>,
    traffic: Traffic,
    time: usize,
    state: usize,
}

/// A mover as the Python layer passes it: `(name, route, random_walk, speed)` with exactly one
/// of `route` (patrol waypoints) and `random_walk` (a start cell) given.
type MoverArgs = (
    String,
    Option<Vec<(usize, usize)>>,
    Option<(usize, usize)>,
    f64,
);

#[pymethods]
impl EnvCore {
    #[new]
    #[pyo3(signature = (map, start, goal, connectivity, collision, movers))]
    fn new(
        map: &Map,
        start: (i64, i64),
        goal: (i64, i64),
        connectivity: u8,
        collision: &str,
        movers: Vec<MoverArgs>,
    ) -> PyResult<Self> {
        // The step cap is the TimeLimit wrapper's job in Gymnasium; the MDP never reads it.
        let mdp = build_mdp(map, start, goal, connectivity, collision, usize::MAX)?;
        let movers = movers
            .into_iter()
            .map(|(name, route, walk, speed)| {
                let motion = match (route, walk) {
                    (Some(route), None) => {
                        Motion::Patrol(route.into_iter().map(|(x, y)| Cell::new(x, y)).collect())
                    }
                    (None, Some((x, y))) => Motion::RandomWalk(Cell::new(x, y)),
                    _ => {
                        return Err(value_error(format!(
                            "mover {name:?}: give exactly one of route and random_walk"
                        )));
                    }
                };
                Mover::new(&name, motion, speed, mdp.grid()).map_err(value_error)
            })
            .collect::<PyResult<Vec<_>>>()?;
        let traffic = Traffic::lazy(&movers, 0, 0);
        let state = mdp.start();
        Ok(Self {
            mdp,
            movers,
            traffic,
            time: 0,
            state,
        })
    }

    /// Number of states (every cell, obstacles included).
    #[getter]
    fn n_states(&self) -> usize {
        self.mdp.n_states()
    }

    /// Number of actions: 4 (up, down, left, right) or 8 (then the diagonals).
    #[getter]
    fn n_actions(&self) -> usize {
        self.mdp.n_actions()
    }

    /// The start state.
    #[getter]
    fn start(&self) -> usize {
        self.mdp.start()
    }

    /// The goal state.
    #[getter]
    fn goal(&self) -> usize {
        self.mdp.goal()
    }

    /// The optimal start-to-goal length on the static map.
    #[getter]
    fn optimal_length(&self) -> f64 {
        self.mdp.optimal_length()
    }

    /// The greedy check of the run protocol (docs/protocol.md), the code `qpath` runs on its own
    /// learners: the rollout of argmax `q` (shape `(n_states, n_actions)`, lowest action on
    /// ties) from the start on the static map, as `(states, length)`; `length` is `None` when
    /// it collides, revisits a state or never arrives.
    fn greedy_path(&self, q: PyReadonlyArray2<'_, f64>) -> PyResult<(Vec<usize>, Option<f64>)> {
        let table = QArray::new(&self.mdp, &q)?;
        let path = greedy_path(&self.mdp, &table);
        Ok((path.states, path.length))
    }

    /// Whether the greedy path of `q` reaches the goal within `bound`: the convergence check
    /// the suite makes after every episode, with `bound` the optimal length plus the tolerance.
    fn greedy_reaches_within(&self, q: PyReadonlyArray2<'_, f64>, bound: f64) -> PyResult<bool> {
        let table = QArray::new(&self.mdp, &q)?;
        Ok(greedy_reaches_within(&self.mdp, &table, bound))
    }

    /// Steps since the last reset.
    #[getter]
    fn time(&self) -> usize {
        self.time
    }

    /// Puts the robot on the start at time 0, with traffic seeded by `traffic_seed` and known
    /// for `horizon` steps (movers stay put after it). Returns the start state.
    fn reset(&mut self, traffic_seed: u64, horizon: usize) -> usize {
        if !self.movers.is_empty() {
            self.traffic = Traffic::lazy(&self.movers, traffic_seed, horizon);
        }
        self.time = 0;
        self.state = self.mdp.start();
        self.state
    }

    /// One step: `(next state, reward, terminated, collided)`.
    fn step(&mut self, action: usize) -> PyResult<(usize, f64, bool, bool)> {
        if action >= self.mdp.n_actions() {
            return Err(value_error(format!(
                "action {action} is not in 0..{}",
                self.mdp.n_actions()
            )));
        }
        self.traffic
            .reach(self.mdp.grid(), &self.movers, self.time + 1);
        let outcome = step_among(&self.mdp, &self.traffic, self.time, self.state, action);
        self.time += 1;
        self.state = outcome.next;
        Ok((
            outcome.next,
            outcome.reward,
            outcome.terminal,
            outcome.collided,
        ))
    }

    /// The static transition table: for every state, for every action,
    /// `(next state, reward, terminated)` (movers ignored).
    fn transitions(&self) -> Vec<Vec<(usize, f64, bool)>> {
        (0..self.mdp.n_states())
            .map(|s| {
                (0..self.mdp.n_actions())
                    .map(|a| {
                        let o = self.mdp.step(s, a);
                        (o.next, o.reward, o.terminal)
                    })
                    .collect()
            })
            .collect()
    }

    /// The movers' cells `(x, y)` at the current time, in mover order.
    fn movers_now(&self) -> Vec<(usize, usize)> {
        if self.movers.is_empty() {
            return Vec::new();
        }
        self.traffic
            .at(self.time)
            .iter()
            .map(|c| (c.x, c.y))
            .collect()
    }
}

/// A Q table from Python, checked against its MDP's shape: the greedy check reads it as a
/// [`Policy`].
struct QArray {
    values: Vec<f64>,
    n_actions: usize,
}

impl QArray {
    fn new(mdp: &Mdp, q: &PyReadonlyArray2<'_, f64>) -> PyResult<Self> {
        let view = q.as_array();
        let shape = view.shape();
        if shape != [mdp.n_states(), mdp.n_actions()] {
            return Err(value_error(format!(
                "q: expected shape ({}, {}) (states, actions), found {shape:?}",
                mdp.n_states(),
                mdp.n_actions()
            )));
        }
        let values: Vec<f64> = view.iter().copied().collect();
        if values.iter().any(|v| v.is_nan()) {
            return Err(value_error("q: holds NaN"));
        }
        Ok(Self {
            values,
            n_actions: mdp.n_actions(),
        })
    }
}

impl Policy for QArray {
    fn q(&self, state: usize, action: usize) -> f64 {
        self.values[state * self.n_actions + action]
    }
}

/// SplitMix64 of `x`: the run protocol derives run `i`'s seed as
/// `splitmix64(spec_seed ^ splitmix64(i))`.
#[pyfunction]
fn splitmix64(x: u64) -> u64 {
    splitmix(x)
}

/// The seeded generator behind every built-in learner (xoshiro256++, seeded by SplitMix64 as
/// `rand`'s `seed_from_u64`): the same numbers from the same seed on any machine. ε-greedy takes
/// one `next_u64()` per step, explores when `unit(bits) < ε`, and takes candidate
/// `pick(bits, count)` (ascending action order) among every action when exploring or the
/// maximisers of Q when not.
#[pyclass(module = "qpath")]
struct Rng(rng::Rng);

#[pymethods]
impl Rng {
    #[new]
    fn new(seed: u64) -> Self {
        Self(rng::seeded(seed))
    }

    /// The next 64 bits.
    fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// A uniform number in [0, 1) from the top 53 bits of a draw.
    #[staticmethod]
    fn unit(bits: u64) -> f64 {
        rng::unit(bits)
    }

    /// A uniform index in `0..n` from the low 11 bits of the same draw.
    #[staticmethod]
    fn pick(bits: u64, n: usize) -> PyResult<usize> {
        if n == 0 {
            return Err(value_error("n: expected at least 1"));
        }
        Ok(rng::pick(bits, n))
    }
}

/// The text of a file under `experiments/` compiled into the package (`"maps/workshop.map"`,
/// `"maps/workshop-open.map"`, `"fig1.toml"`, `"fig1-open.toml"`, `"fig3.toml"`).
#[pyfunction]
fn experiment_file(name: &str) -> PyResult<&'static str> {
    EXPERIMENT_FILES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
        .ok_or_else(|| value_error(format!("no experiment file {name:?} in the package")))
}

#[pymodule]
fn _qpath(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("MapError", m.py().get_type::<MapError>())?;
    m.add_class::<Map>()?;
    m.add_class::<EnvCore>()?;
    m.add_class::<Rng>()?;
    m.add_function(wrap_pyfunction!(splitmix64, m)?)?;
    m.add_function(wrap_pyfunction!(load_map, m)?)?;
    m.add_function(wrap_pyfunction!(parse_map, m)?)?;
    m.add_function(wrap_pyfunction!(generate_map, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(oracle, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add_function(wrap_pyfunction!(learners, m)?)?;
    m.add_function(wrap_pyfunction!(common_params, m)?)?;
    m.add_function(wrap_pyfunction!(experiment_file, m)?)?;
    Ok(())
}
