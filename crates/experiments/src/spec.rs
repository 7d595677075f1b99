//! Experiment specs: TOML files that say what to run and what to produce.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use qpath_algorithms::{Algorithm, Avoidance};
use qpath_environments::{
    Cell, CollisionMode, Connectivity, Family, Grid, Mdp, MdpConfig, Motion, Mover, Traffic,
    far_endpoints, generate, load_map, load_scenarios,
};
use serde::Deserialize;

/// A spec that cannot be used; every variant names the spec file.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The spec file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The spec.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The TOML is malformed, a field is unknown, or a value has the wrong type.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The spec.
        path: PathBuf,
        /// The TOML parser's message (it names the field and line).
        message: String,
    },
    /// A field's value is out of range or refers to something that does not exist.
    #[error("{}: field `{field}`: {message}", path.display())]
    Field {
        /// The spec.
        path: PathBuf,
        /// The field, dotted (`algorithms[2].params`).
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// The spec as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// Short name; output files are named after it.
    pub name: String,
    /// One line saying what the experiment shows.
    pub title: String,
    /// Master seed; run seeds derive from it by a fixed rule.
    #[serde(default)]
    pub seed: u64,
    /// Independent runs per algorithm.
    pub seeds: usize,
    /// Training episodes per run.
    pub episodes: usize,
    /// Greedy evaluation every this many episodes.
    pub eval_every: usize,
    /// Tolerance on the greedy length for "converged".
    #[serde(default)]
    pub convergence_tolerance: f64,
    /// The world.
    pub environment: EnvironmentSpec,
    /// The learners.
    pub algorithms: Vec<AlgorithmSpec>,
    /// What to write.
    #[serde(default)]
    pub outputs: OutputSpec,
    /// Overrides for `--quick`.
    #[serde(default)]
    pub quick: QuickSpec,
    /// How methods are driven among the movers (only with `environment.movers`).
    pub dynamic: Option<DynamicSpec>,
    /// A map set: the spec runs once per map, instead of on `environment.map`.
    #[serde(default)]
    pub maps: Vec<MapSetSpec>,
}

/// One entry of a spec's `[[maps]]`: generated maps of a family at several sizes, or a
/// MovingAI map with start/goal pairs from its `.scen` buckets.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSetSpec {
    /// `random`, `maze`, `rooms` or `warehouse` (generated maps).
    pub family: Option<String>,
    /// Obstacle density of the `random` family, in [0, 1).
    pub density: Option<f64>,
    /// `[[width, height], ...]` of the generated maps.
    pub sizes: Option<Vec<[usize; 2]>>,
    /// Generator seeds; one map per size and seed (default `[0]`).
    pub map_seeds: Option<Vec<u64>>,
    /// A MovingAI `.map` file, relative to the spec's folder.
    pub file: Option<PathBuf>,
    /// Its `.scen` file.
    pub scen: Option<PathBuf>,
    /// Scenario buckets to take start/goal pairs from.
    pub buckets: Option<Vec<u32>>,
    /// Scenarios per bucket (the first ones of the bucket; default 1).
    pub per_bucket: Option<usize>,
    /// Skip this entry when its map file does not exist (benchmark maps kept outside the
    /// repository); otherwise a missing file is an error.
    #[serde(default)]
    pub optional: bool,
}

/// The environment part of a spec.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// Map file, relative to the spec's folder (not with `[[maps]]`).
    pub map: Option<PathBuf>,
    /// `[x, y]` (not with `[[maps]]`).
    pub start: Option<[usize; 2]>,
    /// `[x, y]` (not with `[[maps]]`).
    pub goal: Option<[usize; 2]>,
    /// 4 or 8.
    #[serde(default = "default_connectivity")]
    pub connectivity: u8,
    /// `"stay"` or `"terminate"`.
    #[serde(default = "default_collision")]
    pub collision: String,
    /// Steps per episode before it is cut.
    pub step_cap: usize,
    /// Moving obstacles (the dynamic workshop).
    #[serde(default)]
    pub movers: Vec<MoverSpec>,
}

/// One moving obstacle of a spec: a patrol `route` or a `random_walk` start, and a speed.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoverSpec {
    /// Names it in errors, tables and recordings.
    pub name: String,
    /// Waypoints `[[x, y], ...]` of a closed route (consecutive ones on one row or column).
    pub route: Option<Vec<[usize; 2]>>,
    /// Start `[x, y]` of a random walker.
    pub random_walk: Option<[usize; 2]>,
    /// Cells per time step, in (0, 1].
    pub speed: f64,
}

/// The `[dynamic]` part of a spec: how every method is driven among the movers.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicSpec {
    /// What a learned policy or D* Lite does when its move would collide: `blind`, `wait` or
    /// `next-best` (default).
    #[serde(default = "default_avoidance")]
    pub avoidance: String,
    /// Time steps per drive before the robot counts as trapped.
    pub budget: usize,
    /// How far (Chebyshev cells) D* Lite senses movers.
    #[serde(default = "default_sense_radius")]
    pub sense_radius: usize,
    /// Planner baselines driven beside the learners (default: all of [`DrivePlanner`]).
    pub planners: Option<Vec<String>>,
}

fn default_avoidance() -> String {
    "next-best".to_string()
}

fn default_sense_radius() -> usize {
    3
}

/// A planner baseline among movers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DrivePlanner {
    /// D* Lite replanning around sensed movers, with the spec's avoidance.
    DStarLite,
    /// The static A* path, driven blind.
    AStar,
    /// The static A* path, waiting whenever the next cell is taken.
    AStarWait,
}

impl DrivePlanner {
    /// Every planner baseline.
    pub const ALL: [DrivePlanner; 3] = [
        DrivePlanner::DStarLite,
        DrivePlanner::AStar,
        DrivePlanner::AStarWait,
    ];

    /// Its name in specs and tables.
    pub fn name(self) -> &'static str {
        match self {
            DrivePlanner::DStarLite => "dstar-lite",
            DrivePlanner::AStar => "astar",
            DrivePlanner::AStarWait => "astar-wait",
        }
    }
}

/// The validated `[dynamic]` part.
#[derive(Debug, Clone)]
pub struct DynamicConfig {
    /// The movers, checked against the map.
    pub movers: Vec<Mover>,
    /// Avoidance for learned policies and D* Lite.
    pub avoidance: Avoidance,
    /// Steps per drive.
    pub budget: usize,
    /// D* Lite's sensing radius.
    pub sense_radius: usize,
    /// Planner baselines.
    pub planners: Vec<DrivePlanner>,
}

fn default_connectivity() -> u8 {
    4
}

fn default_collision() -> String {
    "stay".to_string()
}

/// One learner of a spec.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgorithmSpec {
    /// Learner name, e.g. `q-learning`.
    pub name: String,
    /// Label in tables and figures (default: the name); labels must be unique.
    pub label: Option<String>,
    /// Learner parameters.
    #[serde(default)]
    pub params: BTreeMap<String, toml::Value>,
    /// Train among the movers (online, in the dynamic workshop) instead of on the static map.
    #[serde(default)]
    pub online: bool,
}

/// Which outputs a spec produces.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Figures: `steps` (Fig. 1), `cost` (Fig. 2), `path` (greedy paths), `ablation`,
    /// `dynamic` (Fig. 3: drives among the movers), `scaling` (a map set's log-log figure).
    #[serde(default)]
    pub figures: Vec<String>,
    /// Whether to write a Rerun recording.
    #[serde(default)]
    pub recording: bool,
    /// Heatmaps and trajectories every this many episodes (default: `eval_every`).
    pub record_every: Option<usize>,
}

/// `--quick` overrides.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuickSpec {
    /// Episodes in quick mode.
    pub episodes: Option<usize>,
    /// Seeds in quick mode.
    pub seeds: Option<usize>,
    /// Evaluation cadence in quick mode.
    pub eval_every: Option<usize>,
}

/// The figures a spec may ask for.
pub const FIGURE_KINDS: [&str; 7] = [
    "steps", "cost", "path", "ablation", "dynamic", "scaling", "weights",
];

/// A validated spec: the MDP built, the learners configured.
#[derive(Debug, Clone)]
pub struct Spec {
    /// Where it was read from.
    pub path: PathBuf,
    /// The spec as written (after `--quick` overrides).
    pub file: SpecFile,
    /// The world.
    pub mdp: Mdp,
    /// `(label, learner)` in spec order.
    pub algorithms: Vec<(String, Algorithm)>,
    /// The movers and how methods are driven among them; `None` for a static spec.
    pub dynamic: Option<DynamicConfig>,
    /// Which map of a map set this is; `None` for a one-map spec.
    pub set: Option<SetMember>,
}

/// One map of a map-set spec. Each map runs as its own spec, named `SET-INSTANCE`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetMember {
    /// The set spec's name.
    pub set: String,
    /// This map's label, e.g. `warehouse-64x64-s0` or `arena-b12-0`.
    pub instance: String,
    /// The family (`random-0.2`, `maze`, ...) or, for a MovingAI map, the map's name.
    pub family: String,
}

impl Spec {
    /// Whether learner `index` trains among the movers.
    pub fn online(&self, index: usize) -> bool {
        self.file.algorithms[index].online
    }

    /// The traffic every method meets on drive `seed_index`: the same for all of them, so
    /// drives are paired across methods like training runs.
    pub fn traffic(&self, seed_index: usize) -> Option<Traffic> {
        self.dynamic.as_ref().map(|d| {
            let seed = crate::run_seed(self.file.seed, seed_index);
            Traffic::new(self.mdp.grid(), &d.movers, seed, d.budget)
        })
    }

    /// Heatmap and trajectory cadence.
    pub fn record_every(&self) -> usize {
        self.file
            .outputs
            .record_every
            .unwrap_or(self.file.eval_every)
    }
}

/// Reads and validates a spec; `quick` applies its `[quick]` overrides. A one-map spec gives
/// one [`Spec`]; a map set gives one per map, in set order (none when every entry is
/// `optional` and absent).
pub fn load_specs(path: &Path, quick: bool) -> Result<Vec<Spec>, SpecError> {
    let text = std::fs::read_to_string(path).map_err(|source| SpecError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut file: SpecFile = toml::from_str(&text).map_err(|e| SpecError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().replace('\n', " "),
    })?;
    if quick {
        file.episodes = file.quick.episodes.unwrap_or(file.episodes);
        file.seeds = file.quick.seeds.unwrap_or(file.seeds);
        file.eval_every = file.quick.eval_every.unwrap_or(file.eval_every);
    }
    let field = |field: &str, message: String| SpecError::Field {
        path: path.to_path_buf(),
        field: field.to_string(),
        message,
    };
    let env = &file.environment;
    if file.maps.is_empty() {
        let (Some(map), Some(start), Some(goal)) = (&env.map, env.start, env.goal) else {
            return Err(field(
                "environment",
                "needs `map`, `start` and `goal` (or a [[maps]] set)".to_string(),
            ));
        };
        let map_path = path.parent().unwrap_or(Path::new(".")).join(map);
        let grid = load_map(&map_path).map_err(|e| field("environment.map", e.to_string()))?;
        let endpoints = (Cell::new(start[0], start[1]), Cell::new(goal[0], goal[1]));
        return Ok(vec![validate(path, file, grid, endpoints, None)?]);
    }
    if env.map.is_some() || env.start.is_some() || env.goal.is_some() {
        return Err(field(
            "environment",
            "`map`, `start` and `goal` come from [[maps]] in a map set; remove them".to_string(),
        ));
    }
    let mut specs = Vec::new();
    for (index, entry) in file.maps.iter().enumerate() {
        for (instance, family, grid, endpoints) in expand_maps(path, entry, &|message| {
            field(&format!("maps[{index}]"), message)
        })? {
            let mut member = file.clone();
            member.name = format!("{}-{instance}", file.name);
            member.maps.clear();
            let set = SetMember {
                set: file.name.clone(),
                instance,
                family,
            };
            if specs.iter().any(|s: &Spec| s.file.name == member.name) {
                return Err(field(
                    &format!("maps[{index}]"),
                    format!("map {} appears twice in the set", member.name),
                ));
            }
            specs.push(validate(path, member, grid, endpoints, Some(set))?);
        }
    }
    Ok(specs)
}

/// One map of a set: its label, its family, the map and its (start, goal).
type Instance = (String, String, Grid, (Cell, Cell));

fn expand_maps(
    path: &Path,
    entry: &MapSetSpec,
    fail: &dyn Fn(String) -> SpecError,
) -> Result<Vec<Instance>, SpecError> {
    let folder = path.parent().unwrap_or(Path::new("."));
    let mut instances = Vec::new();
    match (&entry.family, &entry.file) {
        (Some(name), None) => {
            let family = Family::from_name(name, entry.density).map_err(|e| fail(e.to_string()))?;
            // The label names output files, so it keeps to letters, digits and '-'.
            let (label, slug) = match family {
                Family::Random { density } => (
                    format!("random-{density}"),
                    format!("random{density}").replace('.', "p"),
                ),
                other => (other.name().to_string(), other.name().to_string()),
            };
            let sizes = entry
                .sizes
                .as_ref()
                .filter(|s| !s.is_empty())
                .ok_or_else(|| fail("a generated family needs `sizes = [[w, h], ...]`".into()))?;
            let seeds = entry.map_seeds.as_deref().unwrap_or(&[0]);
            if seeds.is_empty() {
                return Err(fail("`map_seeds` is empty: give at least one".into()));
            }
            for &[width, height] in sizes {
                for &seed in seeds {
                    let grid =
                        generate(family, width, height, seed).map_err(|e| fail(e.to_string()))?;
                    let endpoints = far_endpoints(&grid).ok_or_else(|| {
                        fail(format!(
                            "the {width}x{height} map of seed {seed} has no two free cells"
                        ))
                    })?;
                    let instance = format!("{slug}-{width}x{height}-s{seed}");
                    instances.push((instance, label.clone(), grid, endpoints));
                }
            }
        }
        (None, Some(file)) => {
            let map_path = folder.join(file);
            if entry.optional && !map_path.exists() {
                return Ok(instances);
            }
            let grid = load_map(&map_path).map_err(|e| fail(e.to_string()))?;
            let scen = entry
                .scen
                .as_ref()
                .ok_or_else(|| fail("a MovingAI map needs its `scen` file".into()))?;
            let scenarios = load_scenarios(&folder.join(scen)).map_err(|e| fail(e.to_string()))?;
            let stem = file
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default();
            let map_name = file
                .file_name()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default();
            if let Some(other) = scenarios.iter().find(|s| {
                Path::new(&s.map)
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    != Some(map_name.clone())
            }) {
                return Err(fail(format!(
                    "{}: scenario refers to map {:?}, not {map_name:?}",
                    scen.display(),
                    other.map
                )));
            }
            let buckets = entry
                .buckets
                .as_ref()
                .filter(|b| !b.is_empty())
                .ok_or_else(|| fail("a MovingAI map needs `buckets = [...]`".into()))?;
            let per_bucket = entry.per_bucket.unwrap_or(1);
            if per_bucket == 0 {
                return Err(fail("`per_bucket` must be positive".into()));
            }
            for &bucket in buckets {
                let chosen: Vec<_> = scenarios
                    .iter()
                    .filter(|s| s.bucket == bucket)
                    .take(per_bucket)
                    .collect();
                if chosen.is_empty() {
                    return Err(fail(format!(
                        "{}: no scenario in bucket {bucket}",
                        scen.display()
                    )));
                }
                for (i, s) in chosen.into_iter().enumerate() {
                    let instance = format!("{stem}-b{bucket}-{i}");
                    // Buckets of one map share its size: the map, not "MovingAI", is the family.
                    instances.push((instance, stem.clone(), grid.clone(), (s.start, s.goal)));
                }
            }
        }
        _ => return Err(fail("give exactly one of `family` and `file`".into())),
    }
    Ok(instances)
}

fn validate(
    path: &Path,
    file: SpecFile,
    grid: Grid,
    (start, goal): (Cell, Cell),
    set: Option<SetMember>,
) -> Result<Spec, SpecError> {
    let field = |field: &str, message: String| SpecError::Field {
        path: path.to_path_buf(),
        field: field.to_string(),
        message,
    };
    let positive = |name: &str, value: usize| {
        if value == 0 {
            Err(field(name, "must be a positive integer".to_string()))
        } else {
            Ok(())
        }
    };
    positive("seeds", file.seeds)?;
    positive("episodes", file.episodes)?;
    // Per-episode rows are kept in memory for the tables: refuse sizes no machine here holds.
    let at_most = |name: &str, value: usize, limit: usize| {
        if value > limit {
            Err(field(
                name,
                format!("must be at most {limit}, found {value}"),
            ))
        } else {
            Ok(())
        }
    };
    at_most("seeds", file.seeds, 10_000)?;
    at_most("episodes", file.episodes, 10_000_000)?;
    at_most(
        "seeds × episodes",
        file.seeds.saturating_mul(file.episodes),
        100_000_000,
    )?;
    positive("eval_every", file.eval_every)?;
    positive("environment.step_cap", file.environment.step_cap)?;
    at_most(
        "environment.step_cap",
        file.environment.step_cap,
        10_000_000,
    )?;
    at_most("environment.movers", file.environment.movers.len(), 1_000)?;
    if let Some(every) = file.outputs.record_every {
        positive("outputs.record_every", every)?;
    }
    if !(file.convergence_tolerance.is_finite() && file.convergence_tolerance >= 0.0) {
        return Err(field(
            "convergence_tolerance",
            "must be a number >= 0".to_string(),
        ));
    }
    if file.name.is_empty()
        || !file
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(field(
            "name",
            "must be non-empty letters, digits, '-' or '_'".to_string(),
        ));
    }
    for figure in &file.outputs.figures {
        if figure == "scaling" && set.is_none() {
            return Err(field(
                "outputs.figures",
                "the `scaling` figure needs a [[maps]] set".to_string(),
            ));
        }
        if !FIGURE_KINDS.contains(&figure.as_str()) {
            return Err(field(
                "outputs.figures",
                format!(
                    "unknown figure {figure:?} (known: {})",
                    FIGURE_KINDS.join(", ")
                ),
            ));
        }
    }
    let env = &file.environment;
    let connectivity = match env.connectivity {
        4 => Connectivity::Four,
        8 => Connectivity::Eight,
        other => {
            return Err(field(
                "environment.connectivity",
                format!("must be 4 or 8, found {other}"),
            ));
        }
    };
    let collision = match env.collision.as_str() {
        "stay" => CollisionMode::Stay,
        "terminate" => CollisionMode::Terminate,
        other => {
            return Err(field(
                "environment.collision",
                format!("must be \"stay\" or \"terminate\", found {other:?}"),
            ));
        }
    };
    let config = MdpConfig {
        connectivity,
        collision,
        step_cap: env.step_cap,
    };
    let mdp =
        Mdp::new(grid, start, goal, config).map_err(|e| field("environment", e.to_string()))?;
    if file.algorithms.is_empty() {
        return Err(field(
            "algorithms",
            "at least one algorithm is needed".to_string(),
        ));
    }
    let mut algorithms: Vec<(String, Algorithm)> = Vec::new();
    for (index, spec) in file.algorithms.iter().enumerate() {
        let name = format!("algorithms[{index}]");
        let values: Vec<(String, String)> = spec
            .params
            .iter()
            .map(|(k, v)| {
                let text = match v {
                    toml::Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                (k.clone(), text)
            })
            .collect();
        let pairs: Vec<(&str, &str)> = values
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        let algorithm =
            Algorithm::from_params(&spec.name, &pairs).map_err(|e| field(&name, e.to_string()))?;
        let label = spec.label.clone().unwrap_or_else(|| spec.name.clone());
        if algorithms.iter().any(|(l, _)| *l == label) {
            return Err(field(
                &format!("{name}.label"),
                format!("duplicate label {label:?}"),
            ));
        }
        algorithms.push((label, algorithm));
    }
    let dynamic = validate_dynamic(&file, &mdp, &field)?;
    if dynamic.is_none() && file.outputs.figures.iter().any(|f| f == "dynamic") {
        return Err(field(
            "outputs.figures",
            "the `dynamic` figure needs [[environment.movers]] and [dynamic]".to_string(),
        ));
    }
    if let Some(d) = &dynamic {
        // Drives are grouped by method name: a learner may not take a planner's.
        for (label, _) in &algorithms {
            if d.planners.iter().any(|p| p.name() == label) {
                return Err(field(
                    "algorithms",
                    format!("label {label:?} is the name of a planner baseline; pick another"),
                ));
            }
        }
    }
    for (index, spec) in file.algorithms.iter().enumerate() {
        if spec.online && dynamic.is_none() {
            return Err(field(
                &format!("algorithms[{index}].online"),
                "needs environment.movers to learn among".to_string(),
            ));
        }
    }
    Ok(Spec {
        path: path.to_path_buf(),
        file,
        mdp,
        algorithms,
        dynamic,
        set,
    })
}

fn validate_dynamic(
    file: &SpecFile,
    mdp: &Mdp,
    field: &impl Fn(&str, String) -> SpecError,
) -> Result<Option<DynamicConfig>, SpecError> {
    let movers_spec = &file.environment.movers;
    let Some(dynamic) = &file.dynamic else {
        if movers_spec.is_empty() {
            return Ok(None);
        }
        return Err(field(
            "dynamic",
            "a spec with environment.movers needs a [dynamic] table (at least `budget`)"
                .to_string(),
        ));
    };
    if movers_spec.is_empty() {
        return Err(field(
            "dynamic",
            "needs at least one [[environment.movers]]".to_string(),
        ));
    }
    let mut movers = Vec::new();
    for (index, spec) in movers_spec.iter().enumerate() {
        let name = format!("environment.movers[{index}]");
        let cell = |[x, y]: [usize; 2]| Cell::new(x, y);
        let motion = match (&spec.route, spec.random_walk) {
            (Some(route), None) => Motion::Patrol(route.iter().copied().map(cell).collect()),
            (None, Some(start)) => Motion::RandomWalk(cell(start)),
            _ => {
                return Err(field(
                    &name,
                    format!(
                        "mover {:?}: give exactly one of `route` and `random_walk`",
                        spec.name
                    ),
                ));
            }
        };
        if movers.iter().any(|m: &Mover| m.name() == spec.name) {
            return Err(field(
                &name,
                format!("duplicate mover name {:?}", spec.name),
            ));
        }
        movers.push(
            Mover::new(&spec.name, motion, spec.speed, mdp.grid())
                .map_err(|e| field(&name, e.to_string()))?,
        );
    }
    let avoidance = Avoidance::from_name(&dynamic.avoidance).ok_or_else(|| {
        field(
            "dynamic.avoidance",
            format!(
                "must be \"blind\", \"wait\" or \"next-best\", found {:?}",
                dynamic.avoidance
            ),
        )
    })?;
    if dynamic.budget == 0 || dynamic.budget > 1_000_000 {
        return Err(field(
            "dynamic.budget",
            format!("must be in 1..=1000000, found {}", dynamic.budget),
        ));
    }
    // Traffic holds every mover's cell at every step of a drive (and of an online episode).
    let horizon = dynamic.budget.max(file.environment.step_cap);
    if horizon.saturating_mul(movers.len()) > 50_000_000 {
        return Err(field(
            "environment.movers",
            format!(
                "{} movers over {horizon} steps is more traffic than supported (50 million mover-steps)",
                movers.len()
            ),
        ));
    }
    let planners = match &dynamic.planners {
        None => DrivePlanner::ALL.to_vec(),
        Some(names) => names
            .iter()
            .map(|name| {
                DrivePlanner::ALL
                    .into_iter()
                    .find(|p| p.name() == name)
                    .ok_or_else(|| {
                        field(
                            "dynamic.planners",
                            format!(
                                "unknown planner {name:?} (known: {})",
                                DrivePlanner::ALL.map(DrivePlanner::name).join(", ")
                            ),
                        )
                    })
            })
            .collect::<Result<_, _>>()?,
    };
    Ok(Some(DynamicConfig {
        movers,
        avoidance,
        budget: dynamic.budget,
        sense_radius: dynamic.sense_radius,
        planners,
    }))
}
