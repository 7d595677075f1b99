//! The subcommands.

use std::num::{NonZeroU64, NonZeroUsize};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use qpath_algorithms::{
    Algorithm, Arithmetic, Backend, COMMON_PARAMS, GreedyEvaluations, Heuristic, Kernel, LEARNERS,
    NoObserver, Param, Planner, Trained, check_scenarios, greedy_path, kernel_lanes, learner_names,
    plan, solve, train, train_lanes_steps, train_steps, yardstick::bare_q_learning,
};
use qpath_environments::{
    Cell, CollisionMode, Connectivity, Family, Grid, Mdp, MdpConfig, far_endpoints, generate,
    load_map, load_scenarios, to_movingai, workshop_endpoints,
};
use serde_json::json;

/// Reproducible benchmark-and-visualization suite for tabular RL path planning.
#[derive(Debug, Parser)]
#[command(name = "qpath", version, about)]
pub(crate) struct Cli {
    /// How updates near zero do their arithmetic: `auto` measures this CPU once and takes the
    /// faster; both give the same bits, so this changes only the speed.
    #[arg(long, global = true, value_enum, default_value = "auto")]
    near_zero: NearZeroArg,
    /// Which loop steps lanes of runs (`run`, `reproduce`, `bench --lanes`): `auto` takes the
    /// widest vector kernel this CPU has; every kernel gives the same bits, so this changes
    /// only the speed.
    #[arg(long, global = true, value_enum, default_value = "auto")]
    backend: BackendArg,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum BackendArg {
    Auto,
    /// The scalar loop, any CPU.
    Scalar,
    /// Four lanes in AVX2 registers.
    Avx2,
    /// Eight lanes in AVX-512 registers.
    Avx512,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum NearZeroArg {
    Auto,
    /// In integers where the hardware takes a slow path on subnormals.
    Emulated,
    /// The hardware's operators throughout.
    Hardware,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Plan a shortest path (A*, Dijkstra, BFS, jump point search), or check every line of a MovingAI scenario file.
    Plan(PlanArgs),
    /// Check a spec, or a map (and optionally a start and goal): size, free cells, reachability, optimal length.
    Validate(ValidateArgs),
    /// Train one learner and print what it learned as JSON.
    Train(TrainArgs),
    /// Time a learner's training loop over a fixed number of environment steps.
    Bench(BenchArgs),
    /// Solve exactly (value iteration) the objective a learner's reading optimises, and say
    /// whether its optimum reaches the goal.
    Solve(SolveArgs),
    /// Run one experiment spec.
    Run(qpath_experiments::cli::RunArgs),
    /// Run every spec in experiments/ and rewrite reports/.
    Reproduce(qpath_experiments::cli::ReproduceArgs),
    /// Combine the shards of a `run --shard I/N` sweep into the outputs of an unsharded run.
    Merge(qpath_experiments::cli::MergeArgs),
    /// Print a generated map (the families of `[[maps]]` sets) as a MovingAI .map file.
    Generate(GenerateArgs),
    /// List the learners, each with its parameters, defaults and what they accept, as JSON.
    Learners,
    /// Print a spec's tasks as JSON, one per map and seed, for runs made outside qpath
    /// (docs/protocol.md).
    Tasks(TasksArgs),
}

#[derive(Debug, clap::Args)]
struct TasksArgs {
    /// An experiment spec (TOML).
    spec: PathBuf,
    /// The tasks of the smoke-sized run (`run --quick`).
    #[arg(long)]
    quick: bool,
}

/// `what`, then every learner's name, from the registry.
fn learner_help(what: &str) -> String {
    let names: Vec<&str> = learner_names().collect();
    format!("{what}: {}", names.join(", "))
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ConnectivityArg {
    #[value(name = "4")]
    Four,
    #[value(name = "8")]
    Eight,
}

impl From<ConnectivityArg> for Connectivity {
    fn from(c: ConnectivityArg) -> Self {
        match c {
            ConnectivityArg::Four => Connectivity::Four,
            ConnectivityArg::Eight => Connectivity::Eight,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PlannerArg {
    Astar,
    Dijkstra,
    Bfs,
    Jps,
}

impl From<PlannerArg> for Planner {
    fn from(p: PlannerArg) -> Self {
        match p {
            PlannerArg::Astar => Planner::AStar,
            PlannerArg::Dijkstra => Planner::Dijkstra,
            PlannerArg::Bfs => Planner::Bfs,
            PlannerArg::Jps => Planner::Jps,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum CollisionArg {
    Stay,
    Terminate,
}

#[derive(Debug, clap::Args)]
struct PlanArgs {
    /// Map file (MovingAI .map or plain ASCII).
    #[arg(long)]
    map: PathBuf,
    /// Start cell as X,Y (x = column, y = row, origin top left).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_cell, required_unless_present = "scen", requires = "goal")]
    start: Option<Cell>,
    /// Goal cell as X,Y.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_cell, requires = "start")]
    goal: Option<Cell>,
    /// MovingAI .scen file: plan every line and compare with its optimal length.
    #[arg(long, conflicts_with_all = ["start", "goal"])]
    scen: Option<PathBuf>,
    /// Moves: 4 (up/down/left/right) or 8 (diagonals √2, no corner cutting). Default: 4, or 8
    /// with --scen, since MovingAI optimal lengths are 8-connected.
    #[arg(long)]
    connectivity: Option<ConnectivityArg>,
    /// Search algorithm.
    #[arg(long, default_value = "astar")]
    planner: PlannerArg,
}

#[derive(Debug, clap::Args)]
struct ValidateArgs {
    /// An experiment spec (TOML) to check instead of a map.
    #[arg(conflicts_with_all = ["map", "start", "goal"], required_unless_present = "map")]
    spec: Option<PathBuf>,
    /// Map file to check.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Start cell as X,Y.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_cell, requires = "goal")]
    start: Option<Cell>,
    /// Goal cell as X,Y.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_cell, requires = "start")]
    goal: Option<Cell>,
    /// Moves: 4 or 8.
    #[arg(long, default_value = "4")]
    connectivity: ConnectivityArg,
    /// Worker threads the spec's resource estimate assumes (default: all cores, as `run`).
    #[arg(long, conflicts_with = "map", allow_negative_numbers = true, value_parser = count::<NonZeroUsize>)]
    threads: Option<NonZeroUsize>,
    /// Refuse a spec whose estimated peak memory exceeds this (16G, 512M, bytes; default: this
    /// machine's memory).
    #[arg(long, value_name = "SIZE", conflicts_with = "map", value_parser = qpath_experiments::spec::parse_bytes)]
    max_memory: Option<u64>,
}

#[derive(Debug, clap::Args)]
struct GenerateArgs {
    /// random, maze, rooms, warehouse, workshop or workshop-trap.
    #[arg(long)]
    family: String,
    /// Obstacle density of the random family, in [0, 1).
    #[arg(long)]
    density: Option<f64>,
    /// Size as WxH.
    #[arg(long, value_parser = parse_size)]
    size: (usize, usize),
    /// Generator seed.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = count::<u64>)]
    seed: u64,
}

/// A count flag's value: a whole number in `T`'s range (at least 1 for the `NonZero` types), with
/// a message that says so, where clap's would say "invalid digit" of `-5`.
fn count<T: std::str::FromStr + CountRange>(text: &str) -> Result<T, String> {
    text.trim().parse::<T>().map_err(|_| {
        format!(
            "expected a whole number from {} to {}, found {text:?}",
            T::MIN_TEXT,
            T::MAX_TEXT
        )
    })
}

/// The range a count flag accepts, for its error message.
trait CountRange {
    const MIN_TEXT: &'static str;
    const MAX_TEXT: &'static str;
}

impl CountRange for NonZeroUsize {
    const MIN_TEXT: &'static str = "1";
    const MAX_TEXT: &'static str = "18446744073709551615";
}

impl CountRange for NonZeroU64 {
    const MIN_TEXT: &'static str = "1";
    const MAX_TEXT: &'static str = "18446744073709551615";
}

impl CountRange for u64 {
    const MIN_TEXT: &'static str = "0";
    const MAX_TEXT: &'static str = "18446744073709551615";
}

fn parse_size(text: &str) -> Result<(usize, usize), String> {
    let bad = || format!("expected WxH with positive integers, e.g. 64x64, found {text:?}");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    Ok((
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    ))
}

#[derive(Debug, clap::Args)]
struct EnvironmentArgs {
    /// Map file (MovingAI .map or plain ASCII).
    #[arg(long)]
    map: PathBuf,
    /// Start cell as X,Y.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_cell)]
    start: Option<Cell>,
    /// Goal cell as X,Y.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_cell)]
    goal: Option<Cell>,
    /// Moves: 4 or 8.
    #[arg(long, default_value = "4")]
    connectivity: ConnectivityArg,
    /// What a collision does: the robot stays (episode goes on) or the episode ends.
    #[arg(long, default_value = "stay")]
    collision: CollisionArg,
    /// Episodes end after this many steps.
    #[arg(long, default_value = "1000", allow_negative_numbers = true, value_parser = count::<NonZeroUsize>)]
    step_cap: NonZeroUsize,
}

#[derive(Debug, clap::Args)]
struct TrainArgs {
    #[command(flatten)]
    environment: EnvironmentArgs,
    /// The learner (`qpath learners` lists each with its parameters).
    #[arg(long, help = learner_help("Learner"))]
    algo: String,
    /// Training episodes.
    #[arg(long, default_value = "5000", allow_negative_numbers = true, value_parser = count::<NonZeroUsize>)]
    episodes: NonZeroUsize,
    /// Seed of the run.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = count::<u64>)]
    seed: u64,
    /// Learner parameter as key=value (repeatable), e.g. --set alpha=0.1 --set reduction=safe.
    #[arg(long = "set", value_parser = parse_key_value)]
    params: Vec<(String, String)>,
    /// Sample the greedy path every this many episodes (for curves; `converged_episode` does not
    /// depend on it: convergence is checked after every episode).
    #[arg(long, default_value = "10", allow_negative_numbers = true, value_parser = count::<NonZeroUsize>)]
    eval_every: NonZeroUsize,
}

#[derive(Debug, clap::Args)]
struct SolveArgs {
    #[command(flatten)]
    environment: EnvironmentArgs,
    /// The learner whose objective to solve (its reward, heuristic term and reduction).
    #[arg(long, help = learner_help("Learner whose objective to solve (its reward, heuristic term and reduction)"))]
    algo: String,
    /// Learner parameter as key=value (repeatable).
    #[arg(long = "set", value_parser = parse_key_value)]
    params: Vec<(String, String)>,
}

#[derive(Debug, clap::Args)]
struct BenchArgs {
    #[command(flatten)]
    environment: EnvironmentArgs,
    /// The learner to time.
    #[arg(long, help = learner_help("Learner to time"))]
    algo: String,
    /// Environment steps to run, over all lanes.
    #[arg(long, default_value = "10000000", allow_negative_numbers = true, value_parser = count::<NonZeroU64>)]
    steps: NonZeroU64,
    /// Seed of the run (lane i runs seed + i).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = count::<u64>)]
    seed: u64,
    /// Runs stepped in turn on one core (seeds seed, seed + 1, ...), each for steps / lanes.
    #[arg(long, default_value = "1", allow_negative_numbers = true, value_parser = count::<NonZeroU64>)]
    lanes: NonZeroU64,
    /// Also time the bare hand-written Q-learning loop on the same MDP for the same steps,
    /// right after, and print the ratio.
    #[arg(long)]
    bare: bool,
    /// Learner parameter as key=value (repeatable).
    #[arg(long = "set", value_parser = parse_key_value)]
    params: Vec<(String, String)>,
}

fn parse_cell(text: &str) -> Result<Cell, String> {
    let parse = |part: &str| {
        part.trim()
            .parse::<usize>()
            .map_err(|_| format!("expected X,Y with non-negative integers, found {text:?}"))
    };
    match text.split_once(',') {
        Some((x, y)) => Ok(Cell::new(parse(x)?, parse(y)?)),
        None => Err(format!("expected X,Y, found {text:?}")),
    }
}

fn parse_key_value(text: &str) -> Result<(String, String), String> {
    text.split_once('=')
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .ok_or_else(|| format!("expected key=value, found {text:?}"))
}

pub(crate) fn execute(cli: Cli) -> Result<()> {
    let backend = || backend(cli.backend, cli.near_zero);
    match cli.command {
        Command::Plan(args) => plan_command(args),
        Command::Validate(args) => validate_command(args),
        Command::Train(args) => train_command(args, backend()?),
        Command::Bench(args) => bench_command(args, backend()?),
        Command::Solve(args) => solve_command(args),
        Command::Run(args) => Ok(qpath_experiments::cli::run(&args, backend()?)?),
        Command::Reproduce(args) => Ok(qpath_experiments::cli::reproduce(&args, backend()?)?),
        Command::Merge(args) => Ok(qpath_experiments::cli::merge(&args)?),
        Command::Generate(args) => generate_command(args),
        Command::Learners => learners_command(),
        Command::Tasks(args) => tasks_command(&args),
    }
}

fn tasks_command(args: &TasksArgs) -> Result<()> {
    let specs = qpath_experiments::load_specs(&args.spec, args.quick)?;
    let tasks = qpath_experiments::tasks::tasks(&specs);
    print(json!({
        "spec": args.spec.display().to_string(),
        "quick": args.quick,
        "tasks_digest": qpath_experiments::tasks::tasks_digest(&tasks),
        "tasks": tasks,
    }))
}

fn learners_command() -> Result<()> {
    let params = |params: &[Param]| -> Vec<serde_json::Value> {
        params
            .iter()
            .map(|p| json!({"key": p.key, "default": p.default, "accepts": p.accepts}))
            .collect()
    };
    let learners: Vec<serde_json::Value> = LEARNERS
        .iter()
        .map(|l| {
            json!({
                "name": l.name,
                "summary": l.summary,
                "default_epsilon_schedule": l.default_schedule,
                "params": params(l.params),
            })
        })
        .collect();
    print(json!({"learners": learners, "common_params": params(&COMMON_PARAMS)}))
}

fn generate_command(args: GenerateArgs) -> Result<()> {
    let family = Family::from_name(&args.family, args.density)?;
    let grid = generate(family, args.size.0, args.size.1, args.seed)?;
    // A workshop places its own start and goal; the other families take the far endpoints,
    // as a [[maps]] set does.
    let (start, goal) = workshop_endpoints(family, args.size.0, args.size.1, args.seed)
        .or_else(|| far_endpoints(&grid))
        .context("the map has fewer than two free cells")?;
    // The map on stdout, ready for --map; where a [[maps]] set would start and goal on stderr.
    write_out(&to_movingai(&grid))?;
    eprintln!(
        "endpoints of a [[maps]] set: --start {},{} --goal {},{}",
        start.x, start.y, goal.x, goal.y
    );
    Ok(())
}

fn load(path: &Path) -> Result<Grid> {
    Ok(load_map(path)?)
}

fn check_endpoints(grid: &Grid, path: &Path, start: Cell, goal: Cell) -> Result<()> {
    grid.check_endpoints(start, goal)
        .with_context(|| format!("{}", path.display()))
}

/// Stdout's reader has gone (a closed pipe, as in `qpath plan ... | head`): `main` ends on it
/// quietly, where `println!` would panic. Its own type, so that a broken pipe anywhere else (an
/// output path that is a FIFO) is still an error.
#[derive(Debug, thiserror::Error)]
#[error("stdout was closed")]
pub(crate) struct StdoutClosed;

/// Writes `text` to stdout.
fn write_out(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(StdoutClosed.into()),
        other => Ok(other?),
    }
}

fn print(value: serde_json::Value) -> Result<()> {
    write_out(&format!("{value}\n"))
}

fn plan_command(args: PlanArgs) -> Result<()> {
    let grid = load(&args.map)?;
    let planner = Planner::from(args.planner);
    if let Some(scen) = &args.scen {
        let connectivity = args
            .connectivity
            .map_or(Connectivity::Eight, Connectivity::from);
        let scenarios = load_scenarios(scen)?;
        let check = check_scenarios(&grid, &scenarios, connectivity, planner)
            .with_context(|| format!("{} on {}", scen.display(), args.map.display()))?;
        print(json!({
            "scenarios": check.scenarios,
            "matched": check.matched,
            "max_abs_error": check.max_abs_error,
        }))?;
        return Ok(());
    }
    let (start, goal) = (
        args.start.expect("clap requires start"),
        args.goal.expect("clap requires goal"),
    );
    check_endpoints(&grid, &args.map, start, goal)?;
    let connectivity = args
        .connectivity
        .map_or(Connectivity::Four, Connectivity::from);
    let result = plan(&grid, start, goal, connectivity, planner);
    let path: Vec<[usize; 2]> = result
        .iter()
        .flat_map(|p| p.cells.iter().map(|&c| xy(c)))
        .collect();
    print(json!({
        "found": result.is_some(),
        "length": result.as_ref().map(|p| p.length),
        "path": path,
    }))?;
    Ok(())
}

fn xy(cell: Cell) -> [usize; 2] {
    [cell.x, cell.y]
}

fn validate_command(args: ValidateArgs) -> Result<()> {
    if let Some(path) = &args.spec {
        let specs = qpath_experiments::load_specs(path, false)?;
        // The smoke-sized variant (`--quick`) must load too: its overrides meet the same checks.
        qpath_experiments::load_specs(path, true).context("with [quick] applied (run --quick)")?;
        let threads = match args.threads {
            Some(threads) => threads.get(),
            None => std::thread::available_parallelism().map_or(1, NonZeroUsize::get),
        };
        let estimate =
            qpath_experiments::cli::check_resources(path, &specs, threads, args.max_memory)?;
        // External learners' runs, checked against the tasks as `run` checks them.
        qpath_experiments::external::read_external(&specs)?;
        let Some(spec) = specs.first() else {
            bail!(
                "{}: none of the optional maps of this set exists",
                path.display()
            );
        };
        let labels = spec.labels();
        let mut report = json!({
            "spec": path.display().to_string(),
            "name": spec.file_name(),
            "algorithms": labels,
            "jobs": specs.len() * spec.learners.len() * spec.seeds.get(),
            "episodes": spec.episodes,
            "resources": {
                "peak_memory_bytes": estimate.peak_bytes,
                "map_bytes": estimate.map_bytes,
                "solve_bytes": estimate.solve_bytes,
                "objectives_at_once": estimate.objectives_at_once,
                "training_bytes": estimate.training_bytes,
                "recording_bytes": estimate.recording_bytes,
                "env_steps_at_most": estimate.env_steps,
                "threads": threads,
            },
        });
        if spec.set.is_some() {
            report["maps"] = specs
                .iter()
                .map(|s| {
                    json!({
                        "map": s.set.as_ref().map(|m| &m.instance),
                        "free_cells": s.mdp.grid().n_free(),
                        "start": xy(s.mdp.grid().cell(s.mdp.start())),
                        "goal": xy(s.mdp.grid().cell(s.mdp.goal())),
                        "optimal_length": s.mdp.optimal_length(),
                    })
                })
                .collect();
        } else {
            report["optimal_length"] = json!(spec.mdp.optimal_length());
        }
        if let Some(dynamic) = &spec.dynamic {
            report["movers"] = dynamic
                .movers
                .iter()
                .map(|m| m.name())
                .collect::<Vec<_>>()
                .into();
        }
        print(report)?;
        return Ok(());
    }
    let map = args
        .map
        .as_deref()
        .expect("clap requires --map without a spec");
    let grid = load(map)?;
    let connectivity = Connectivity::from(args.connectivity);
    let mut report = json!({
        "map": map.display().to_string(),
        "width": grid.width(),
        "height": grid.height(),
        "free_cells": grid.n_free(),
    });
    if let (Some(start), Some(goal)) = (args.start, args.goal) {
        check_endpoints(&grid, map, start, goal)?;
        let length = plan(&grid, start, goal, connectivity, Planner::AStar).map(|p| p.length);
        report["reachable"] = json!(length.is_some());
        report["optimal_length"] = json!(length);
        if length.is_some() {
            report["descends_to_goal"] = descent_report(grid, start, goal, connectivity)?;
        }
    }
    print(report)?;
    Ok(())
}

/// Per distance heuristic: the share of free cells that reach the goal by always-closer moves,
/// and whether the start is one of them (where pruning moves away cannot cut the goal off).
fn descent_report(
    grid: Grid,
    start: Cell,
    goal: Cell,
    connectivity: Connectivity,
) -> Result<serde_json::Value> {
    let config = MdpConfig {
        connectivity,
        collision: CollisionMode::Stay,
        step_cap: 1,
    };
    let n_free = grid.n_free() as f64;
    let mdp = Mdp::new(grid, start, goal, config)?;
    let mut report = serde_json::Map::new();
    for (name, heuristic) in Heuristic::NAMES {
        let descends = heuristic.descends_to_goal(&mdp);
        let share = descends.iter().filter(|d| **d).count() as f64 / n_free;
        report.insert(
            name.to_string(),
            json!({"share": share, "start_inside": descends[mdp.start()]}),
        );
    }
    Ok(report.into())
}

/// The MDP of `args`; without a start and goal, the far pair that map sets use
/// ([`far_endpoints`]), so any map can be benchmarked.
fn build_mdp(args: &EnvironmentArgs) -> Result<Mdp> {
    let grid = load(&args.map)?;
    let connectivity = Connectivity::from(args.connectivity);
    let (start, goal) = match (args.start, args.goal) {
        (Some(start), Some(goal)) => (start, goal),
        (None, None) => far_endpoints(&grid).with_context(|| {
            format!(
                "{}: the map has fewer than two free cells",
                args.map.display()
            )
        })?,
        _ => bail!("--start and --goal go together"),
    };
    check_endpoints(&grid, &args.map, start, goal)?;
    let config = MdpConfig {
        connectivity,
        collision: match args.collision {
            CollisionArg::Stay => CollisionMode::Stay,
            CollisionArg::Terminate => CollisionMode::Terminate,
        },
        step_cap: args.step_cap.get(),
    };
    Mdp::new(grid, start, goal, config).with_context(|| format!("{}", args.map.display()))
}

fn algorithm(name: &str, params: &[(String, String)]) -> Result<Algorithm> {
    if let Some((i, (key, _))) = params
        .iter()
        .enumerate()
        .find(|(i, (key, _))| params[..*i].iter().any(|(k, _)| k == key))
    {
        bail!(
            "--set {key}: given twice ({} and {}); give each parameter once",
            params
                .iter()
                .find(|(k, _)| k == key)
                .map_or("", |(_, v)| v.as_str()),
            params[i].1
        );
    }
    let pairs: Vec<(&str, &str)> = params
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_str()))
        .collect();
    Ok(Algorithm::from_params(name, &pairs)?)
}

/// The [`Backend`] the flags name: the choice is made here, at the program's edge, and passed
/// down (the library keeps no process-wide setting and reads no clock).
fn backend(kernel: BackendArg, near_zero: NearZeroArg) -> Result<Backend> {
    let arithmetic = match near_zero {
        NearZeroArg::Auto => None,
        NearZeroArg::Emulated => Some(Arithmetic::Emulated),
        NearZeroArg::Hardware => Some(Arithmetic::Hardware),
    };
    let kernel = match kernel {
        BackendArg::Auto => None,
        BackendArg::Scalar => Some(Kernel::Scalar),
        BackendArg::Avx2 => Some(Kernel::Avx2),
        BackendArg::Avx512 => Some(Kernel::Avx512),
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
    Backend::choose(kernel, arithmetic, stopwatch).context("--backend")
}

fn train_command(args: TrainArgs, backend: Backend) -> Result<()> {
    let mdp = build_mdp(&args.environment)?;
    let algorithm = algorithm(&args.algo, &args.params)?;
    let mut evaluations = GreedyEvaluations::new(&mdp, args.eval_every, 0.0);
    let (trained, wall_s) = timed(|| {
        train(
            &mdp,
            &algorithm,
            args.episodes.get(),
            args.seed,
            backend.arithmetic(),
            &mut evaluations,
        )
    });
    let greedy = greedy_path(&mdp, trained.policy.as_ref());
    let optimal = mdp.optimal_length();
    print(json!({
        "algo": algorithm.name,
        "episodes": args.episodes,
        "seed": args.seed,
        "env_steps": trained.env_steps,
        "greedy_path_length": greedy.length,
        "optimal_length": optimal,
        "converged_episode": evaluations.converged_episode(),
        "wall_s": wall_s,
    }))?;
    Ok(())
}

fn bench_command(args: BenchArgs, backend: Backend) -> Result<()> {
    let mdp = build_mdp(&args.environment)?;
    let algorithm = algorithm(&args.algo, &args.params)?;
    let lanes = args.lanes.get();
    let per_lane = args.steps.get().div_ceil(lanes);
    let seeds: Vec<u64> = (0..lanes).map(|i| args.seed.wrapping_add(i)).collect();
    let (runs, seconds) = timed(|| {
        // One lane through `train_steps`: the single-run loop, whose state stays in registers,
        // is what `--lanes 1` is meant to time (same results as one lane of `train_lanes_steps`).
        if lanes == 1 {
            vec![train_steps(
                &mdp,
                &algorithm,
                per_lane,
                args.seed,
                backend.arithmetic(),
                &mut NoObserver,
            )]
        } else {
            train_lanes_steps(&mdp, &algorithm, per_lane, &seeds, backend)
        }
    });
    let env_steps: u64 = runs.iter().map(|run| run.env_steps).sum();
    let ns_per_step = seconds * 1e9 / env_steps as f64;
    let mut report = json!({
        "algo": algorithm.name,
        "lanes": lanes,
        // The lanes the backend's vector kernel steps together (null for none): when `lanes`
        // equals it, they ran in it.
        "kernel_lanes": kernel_lanes(&algorithm, &mdp, backend),
        "backend": backend.kernel().name(),
        "env_steps": env_steps,
        "ns_per_step": ns_per_step,
        "env_steps_per_sec": env_steps as f64 / seconds,
        "near_zero": backend.arithmetic().name(),
        "q_checksum": q_checksum(&mdp, &runs),
        "subnormal_q": q_values(&mdp, &runs).filter(|q| q.is_subnormal()).count(),
    });
    if args.bare {
        let (checksum, bare_seconds) = timed(|| bare_q_learning(&mdp, env_steps, args.seed));
        let bare_ns = bare_seconds * 1e9 / env_steps as f64;
        report["bare_ns_per_step"] = json!(bare_ns);
        report["ratio_to_bare"] = json!(ns_per_step / bare_ns);
        report["bare_checksum"] = json!(checksum);
    }
    print(report)?;
    Ok(())
}

/// BLAKE3 of every run's Q(s, a) ([`q_values`]): what a speed change must leave as it was
/// (hex, 16 digits).
fn q_checksum(mdp: &Mdp, runs: &[Trained]) -> String {
    let mut hasher = blake3::Hasher::new();
    for q in q_values(mdp, runs) {
        hasher.update(&q.to_bits().to_le_bytes());
    }
    hasher.finalize().to_hex()[..16].to_string()
}

/// Every run's Q(s, a), in seed order, state by state.
fn q_values<'a>(mdp: &'a Mdp, runs: &'a [Trained]) -> impl Iterator<Item = f64> + 'a {
    runs.iter().flat_map(move |run| {
        (0..mdp.n_states())
            .flat_map(move |state| (0..mdp.n_actions()).map(move |action| (state, action)))
            .map(|(state, action)| run.policy.q(state, action))
    })
}

/// Runs `work` and returns its result with the wall seconds it took.
fn timed<T>(work: impl FnOnce() -> T) -> (T, f64) {
    #[expect(
        clippy::disallowed_methods,
        reason = "wall_s / ns_per_step: timings, not results"
    )]
    let started = Instant::now();
    let result = work();
    (result, started.elapsed().as_secs_f64())
}

fn solve_command(args: SolveArgs) -> Result<()> {
    let mdp = build_mdp(&args.environment)?;
    let algorithm = algorithm(&args.algo, &args.params)?;
    let solution = solve(&mdp, &algorithm);
    print(json!({
        "algo": algorithm.name,
        "reaches_goal": solution.path.length.is_some(),
        "length": solution.path.length,
        "optimal_length": mdp.optimal_length(),
    }))?;
    Ok(())
}
