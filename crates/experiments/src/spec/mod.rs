//! Experiment specs: TOML files that say what to run and what to produce, validated into a
//! typed [`Spec`].
//!
//! [`file`] is the TOML as written (serde); this module checks it field by field and builds the
//! MDP and the learners; [`sets`] expands a `[[maps]]` set into one spec per map; [`dynamic`]
//! checks the movers and how methods are driven among them. Nothing outside this module sees
//! the raw file.

mod claims;
mod dynamic;
mod file;
mod resources;
mod sets;

pub use resources::{Estimate, estimate, gigabytes, machine_memory, parse_bytes};

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};

use qpath_algorithms::Algorithm;
use qpath_environments::{
    Cell, CollisionMode, Connectivity, Grid, Mdp, MdpConfig, Traffic, load_map,
};

pub use claims::{Claim, ClaimMetric};
pub use dynamic::{DrivePlanner, DynamicConfig};
pub use sets::SetMember;

use file::SpecFile;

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

/// A figure a spec may ask for (`outputs.figures`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FigureKind {
    /// Fig. 1: steps per episode, greedy length and success against episodes.
    Steps,
    /// Fig. 2: the training-episode cost per learner.
    Cost,
    /// Seed 0's greedy paths over the map, with A*'s.
    Path,
    /// Bars of success, length and episodes to convergence per learner.
    Ablation,
    /// Fig. 3: the drives among the movers (and their GIF).
    Dynamic,
    /// A map set's log-log plot of learning cost against map size.
    Scaling,
    /// Converged share and the objective's reach against the heuristic weight.
    Weights,
    /// A map set's performance profiles (the share of runs scoring above each threshold) and
    /// the IQM of the score per family, two figures.
    Profiles,
    /// A bay series' converged share and time to convergence against the bay's depth.
    Depth,
    /// Seed 0's learned values max Q(s, ·) over the map, one panel per learner, with its greedy
    /// path (needs the recording's snapshots).
    Values,
}

impl FigureKind {
    /// Every figure kind.
    pub const ALL: [FigureKind; 10] = [
        FigureKind::Steps,
        FigureKind::Cost,
        FigureKind::Path,
        FigureKind::Ablation,
        FigureKind::Dynamic,
        FigureKind::Scaling,
        FigureKind::Weights,
        FigureKind::Profiles,
        FigureKind::Depth,
        FigureKind::Values,
    ];

    /// Its name in specs and in output file names.
    pub fn name(self) -> &'static str {
        match self {
            FigureKind::Steps => "steps",
            FigureKind::Cost => "cost",
            FigureKind::Path => "path",
            FigureKind::Ablation => "ablation",
            FigureKind::Dynamic => "dynamic",
            FigureKind::Scaling => "scaling",
            FigureKind::Weights => "weights",
            FigureKind::Profiles => "profiles",
            FigureKind::Depth => "depth",
            FigureKind::Values => "values",
        }
    }

    /// Whether it is drawn once for a whole map set rather than per map.
    pub fn per_set(self) -> bool {
        matches!(
            self,
            FigureKind::Scaling | FigureKind::Profiles | FigureKind::Depth
        )
    }
}

/// A section of `REPORT.md` a spec feeds (`report.sections`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReportSection {
    /// The Fig. 1 claim: the learners against each other at the paper's settings.
    Claims,
    /// The Fig. 2 claim: the training cost and the greedy policy's cost.
    Cost,
    /// The collision-semantics comparison: one column per spec that feeds it.
    Collision,
    /// What each reading of the paper did.
    Ablation,
    /// The heuristic-weight sweep.
    Weights,
    /// The Fig. 3 claim: drives among the movers.
    Dynamic,
    /// How the baselines' own settings move their results (the sensitivity of QL and RNH-QL).
    Baselines,
}

impl ReportSection {
    /// Every section.
    pub const ALL: [ReportSection; 7] = [
        ReportSection::Claims,
        ReportSection::Cost,
        ReportSection::Collision,
        ReportSection::Ablation,
        ReportSection::Weights,
        ReportSection::Dynamic,
        ReportSection::Baselines,
    ];

    /// Its name in specs.
    pub fn name(self) -> &'static str {
        match self {
            ReportSection::Claims => "claims",
            ReportSection::Cost => "cost",
            ReportSection::Collision => "collision",
            ReportSection::Ablation => "ablation",
            ReportSection::Weights => "weights",
            ReportSection::Dynamic => "dynamic",
            ReportSection::Baselines => "baselines",
        }
    }
}

/// What a spec gives the report (`[report]`), with learners as indices into [`Spec::learners`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReportPlan {
    /// The sections it feeds, besides its own section (every spec has one).
    pub sections: Vec<ReportSection>,
    /// Pairs `(a, b)` of learners the claims compare, "a against b".
    pub compare: Vec<(usize, usize)>,
    /// The learner that stands for the paper's method in the claims.
    pub method: Option<usize>,
    /// Where the spec goes among those that feed the same section: lowest first, then in
    /// spec-file order.
    pub order: i32,
    /// The paper's claims it tests (`[[claims]]`).
    pub claims: Vec<Claim>,
}

/// Where a learner's runs come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Method {
    /// A built-in learner of the registry, trained by the runner.
    Builtin(Algorithm),
    /// Runs made elsewhere under the run protocol (docs/protocol.md), read from this folder
    /// (`runs.csv`, `episodes.csv`, `evaluations.csv`, `tasks.json`; [`crate::external`]).
    External(PathBuf),
}

/// One learner of a spec.
#[derive(Debug, Clone)]
pub struct Learner {
    /// Its label in tables and figures (unique in the spec).
    pub label: String,
    /// The learner, or the folder of its runs.
    pub method: Method,
    /// Whether it trains among the movers instead of on the static map.
    pub online: bool,
    /// Its parameters as written, `(key, value)` in key order (for the report).
    pub params: Vec<(String, String)>,
}

impl Learner {
    /// The built-in learner, `None` for external runs.
    pub fn algorithm(&self) -> Option<&Algorithm> {
        match &self.method {
            Method::Builtin(algorithm) => Some(algorithm),
            Method::External(_) => None,
        }
    }

    /// Whether it is told the exact distance to the goal (a bound, not a method); external runs
    /// are taken as methods.
    pub fn oracle_guided(&self) -> bool {
        self.algorithm().is_some_and(Algorithm::oracle_guided)
    }

    /// Value updates per env step: 1, or 1 + planning steps for Dyna-Q; 1 for external runs,
    /// whose updates the protocol does not count.
    pub fn value_updates_per_step(&self) -> u64 {
        self.algorithm()
            .map_or(1, Algorithm::value_updates_per_step)
    }
}

/// A validated spec: the MDP built, the learners configured, every choice typed.
#[derive(Debug, Clone)]
pub struct Spec {
    /// Where it was read from.
    pub path: PathBuf,
    /// Short name; output files are named after it (`SET-INSTANCE` for a map of a set).
    pub name: String,
    /// One line saying what the experiment shows.
    pub title: String,
    /// Master seed; run seeds derive from it ([`crate::seeds::run_seed`]).
    pub seed: u64,
    /// Independent runs per learner (after `--quick`).
    pub seeds: NonZeroUsize,
    /// Training episodes per run.
    pub episodes: NonZeroUsize,
    /// Greedy evaluation every this many episodes.
    pub eval_every: NonZeroUsize,
    /// Tolerance on the greedy length for "converged".
    pub convergence_tolerance: f64,
    /// The map file as the spec names it; `None` for a map of a set.
    pub map_file: Option<PathBuf>,
    /// The world.
    pub mdp: Mdp,
    /// The learners, in spec order.
    pub learners: Vec<Learner>,
    /// The figures to draw.
    pub figures: Vec<FigureKind>,
    /// Whether to write a Rerun recording.
    pub recording: bool,
    /// Heatmaps and trajectories every this many episodes in the recording.
    pub record_every: NonZeroUsize,
    /// What the spec gives the report.
    pub report: ReportPlan,
    /// The movers and how methods are driven among them; `None` for a static spec.
    pub dynamic: Option<DynamicConfig>,
    /// Which map of a map set this is; `None` for a one-map spec.
    pub set: Option<SetMember>,
}

impl Spec {
    /// The traffic every method meets on drive `seed_index`: the same for all of them, so
    /// drives are paired across methods like training runs.
    pub fn traffic(&self, seed_index: usize) -> Option<Traffic> {
        self.dynamic.as_ref().map(|d| {
            let seed = crate::seeds::run_seed(self.seed, seed_index);
            Traffic::new(self.mdp.grid(), &d.movers, seed, d.budget)
        })
    }

    /// The name a spec file's outputs go under: the spec's, or its map set's.
    pub fn file_name(&self) -> &str {
        self.set
            .as_ref()
            .map_or(self.name.as_str(), |s| s.set.as_str())
    }

    /// The labels of the learners, in spec order.
    pub fn labels(&self) -> Vec<String> {
        self.learners.iter().map(|l| l.label.clone()).collect()
    }

    /// Whether the spec feeds `section` of the report.
    pub fn feeds(&self, section: ReportSection) -> bool {
        self.report.sections.contains(&section)
    }

    /// Whether it asks for `figure`.
    pub fn draws(&self, figure: FigureKind) -> bool {
        self.figures.contains(&figure)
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
    parse_specs(path, &text, quick)
}

/// [`load_specs`] of a spec's text; `path` names it in errors and anchors relative map paths.
pub fn parse_specs(path: &Path, text: &str, quick: bool) -> Result<Vec<Spec>, SpecError> {
    let mut file: SpecFile = toml::from_str(text).map_err(|e| SpecError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().replace('\n', " "),
    })?;
    if quick {
        file = file.quick();
    }
    let field = |field: &str, message: String| SpecError::Field {
        path: path.to_path_buf(),
        field: field.to_string(),
        message,
    };
    // The curves sample the greedy path every `eval_every` episodes: past the last episode,
    // they would have no point (and a figure of empty panels).
    // (Zero episodes get their own error, below.)
    if file.episodes > 0 && file.eval_every > file.episodes {
        let (name, applied) = if quick {
            ("quick.eval_every", " with [quick] applied")
        } else {
            ("eval_every", "")
        };
        return Err(field(
            name,
            format!(
                "{} is more than the {} episodes{applied}: the greedy path would never be sampled",
                file.eval_every, file.episodes
            ),
        ));
    }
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
        let name = file.name.clone();
        return Ok(vec![validate(path, &file, name, grid, endpoints, None)?]);
    }
    if env.map.is_some() || env.start.is_some() || env.goal.is_some() {
        return Err(field(
            "environment",
            "`map`, `start` and `goal` come from [[maps]] in a map set; remove them".to_string(),
        ));
    }
    let mut specs: Vec<Spec> = Vec::new();
    for (index, entry) in file.maps.iter().enumerate() {
        let fail = |message| field(&format!("maps[{index}]"), message);
        for member in sets::expand_maps(path, entry, &fail)? {
            let name = format!("{}-{}", file.name, member.instance);
            if specs.iter().any(|s| s.name == name) {
                return Err(fail(format!("map {name} appears twice in the set")));
            }
            let set = SetMember {
                set: file.name.clone(),
                instance: member.instance,
                family: member.family,
                bay_depth: member.bay_depth,
            };
            specs.push(validate(
                path,
                &file,
                name,
                member.grid,
                member.endpoints,
                Some(set),
            )?);
        }
    }
    Ok(specs)
}

fn validate(
    path: &Path,
    file: &SpecFile,
    name: String,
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
        NonZeroUsize::new(value)
            .ok_or_else(|| field(name, "must be a positive integer".to_string()))
    };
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
    let seeds = positive("seeds", file.seeds)?;
    let episodes = positive("episodes", file.episodes)?;
    at_most("seeds", file.seeds, 10_000)?;
    at_most("episodes", file.episodes, 10_000_000)?;
    at_most(
        "seeds × episodes",
        file.seeds.saturating_mul(file.episodes),
        100_000_000,
    )?;
    let eval_every = positive("eval_every", file.eval_every)?;
    let env = &file.environment;
    positive("environment.step_cap", env.step_cap)?;
    at_most("environment.step_cap", env.step_cap, 10_000_000)?;
    at_most("environment.movers", env.movers.len(), 1_000)?;
    let record_every = match file.outputs.record_every {
        Some(every) => positive("outputs.record_every", every)?,
        None => eval_every,
    };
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
    let figures = file
        .outputs
        .figures
        .iter()
        .map(|name| {
            by_name(&FigureKind::ALL, FigureKind::name, name, "figure")
                .map_err(|m| field("outputs.figures", m))
        })
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(kind) = figures
        .iter()
        .find(|k| k.per_set())
        .filter(|_| set.is_none())
    {
        return Err(field(
            "outputs.figures",
            format!("the `{}` figure needs a [[maps]] set", kind.name()),
        ));
    }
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
    grid.check_endpoints(start, goal)
        .map_err(|e| field("environment", e.to_string()))?;
    let mdp =
        Mdp::new(grid, start, goal, config).map_err(|e| field("environment", e.to_string()))?;
    let learners = validate_learners(path, file, &field)?;
    let dynamic = dynamic::validate_dynamic(
        &env.movers,
        file.dynamic.as_ref(),
        env.step_cap,
        &mdp,
        &field,
    )?;
    if figures.contains(&FigureKind::Values) && !file.outputs.recording {
        return Err(field(
            "outputs.figures",
            "the `values` figure needs `recording = true` (it draws the recording's last snapshot)"
                .to_string(),
        ));
    }
    if dynamic.is_none() && figures.contains(&FigureKind::Dynamic) {
        return Err(field(
            "outputs.figures",
            "the `dynamic` figure needs [[environment.movers]] and [dynamic]".to_string(),
        ));
    }
    if let Some(d) = &dynamic {
        // Drives are grouped by method name: a learner may not take a planner's.
        for learner in &learners {
            if d.planners.iter().any(|p| p.name() == learner.label) {
                return Err(field(
                    "algorithms",
                    format!(
                        "label {:?} is the name of a planner baseline; pick another",
                        learner.label
                    ),
                ));
            }
        }
    }
    for (index, learner) in learners.iter().enumerate() {
        if dynamic.is_some() && learner.algorithm().is_none() {
            return Err(field(
                &format!("algorithms[{index}].external"),
                "external runs hold no policy to drive among the movers: not in a dynamic spec"
                    .to_string(),
            ));
        }
        if learner.online && dynamic.is_none() {
            return Err(field(
                &format!("algorithms[{index}].online"),
                "needs environment.movers to learn among".to_string(),
            ));
        }
    }
    let report = validate_report(file, &learners, dynamic.is_some(), &field)?;
    Ok(Spec {
        path: path.to_path_buf(),
        name,
        title: file.title.clone(),
        seed: file.seed,
        seeds,
        episodes,
        eval_every,
        convergence_tolerance: file.convergence_tolerance,
        map_file: env.map.clone(),
        mdp,
        learners,
        figures,
        recording: file.outputs.recording,
        record_every,
        report,
        dynamic,
        set,
    })
}

/// The value of `all` named `name`, or a message listing the known names.
pub(super) fn by_name<T: Copy>(
    all: &[T],
    name_of: fn(T) -> &'static str,
    name: &str,
    what: &str,
) -> Result<T, String> {
    all.iter()
        .copied()
        .find(|&v| name_of(v) == name)
        .ok_or_else(|| {
            let known: Vec<&str> = all.iter().map(|&v| name_of(v)).collect();
            format!("unknown {what} {name:?} (known: {})", known.join(", "))
        })
}

fn validate_learners(
    path: &Path,
    file: &SpecFile,
    field: &impl Fn(&str, String) -> SpecError,
) -> Result<Vec<Learner>, SpecError> {
    if file.algorithms.is_empty() {
        return Err(field(
            "algorithms",
            "at least one algorithm is needed".to_string(),
        ));
    }
    let mut learners: Vec<Learner> = Vec::new();
    for (index, spec) in file.algorithms.iter().enumerate() {
        let name = format!("algorithms[{index}]");
        let params: Vec<(String, String)> = spec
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
        let pairs: Vec<(&str, &str)> = params
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        let (method, label) = match (&spec.name, &spec.external) {
            (Some(algo), None) => (
                Method::Builtin(
                    Algorithm::from_params(algo, &pairs)
                        .map_err(|e| field(&name, e.to_string()))?,
                ),
                spec.label.clone().unwrap_or_else(|| algo.clone()),
            ),
            (None, Some(folder)) => {
                let label = spec.label.clone().ok_or_else(|| {
                    field(
                        &format!("{name}.label"),
                        "an external learner needs a label".to_string(),
                    )
                })?;
                if !params.is_empty() || spec.online {
                    return Err(field(
                        &name,
                        "an external learner takes no params and no online: its runs are made elsewhere"
                            .to_string(),
                    ));
                }
                let base = path.parent().unwrap_or(Path::new("."));
                (Method::External(lexical(&base.join(folder))), label)
            }
            _ => {
                return Err(field(
                    &name,
                    "give exactly one of `name` (a built-in learner) and `external` (a folder of runs)"
                        .to_string(),
                ));
            }
        };
        if learners.iter().any(|l| l.label == label) {
            return Err(field(
                &format!("{name}.label"),
                format!("duplicate label {label:?}"),
            ));
        }
        learners.push(Learner {
            label,
            method,
            online: spec.online,
            params,
        });
    }
    Ok(learners)
}

/// `path` with `.` and `dir/..` pairs removed, as written (no file system access): the folder
/// of external runs named the way a reader would write it (`runs/x`, not `examples/../runs/x`).
fn lexical(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for part in path.components() {
        match part {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    if out.is_empty() {
        PathBuf::from(".")
    } else {
        out.iter().collect()
    }
}

fn validate_report(
    file: &SpecFile,
    learners: &[Learner],
    dynamic: bool,
    field: &impl Fn(&str, String) -> SpecError,
) -> Result<ReportPlan, SpecError> {
    let report = &file.report;
    let mut sections = Vec::new();
    for name in &report.sections {
        let section = by_name(
            &ReportSection::ALL,
            ReportSection::name,
            name,
            "report section",
        )
        .map_err(|m| field("report.sections", m))?;
        if section == ReportSection::Dynamic && !dynamic {
            return Err(field(
                "report.sections",
                "the `dynamic` section needs [[environment.movers]] and [dynamic]".to_string(),
            ));
        }
        if sections.contains(&section) {
            return Err(field(
                "report.sections",
                format!("section {name:?} is listed twice"),
            ));
        }
        sections.push(section);
    }
    let learner =
        |name: &str, label: &str| labelled(learners, label).map_err(|why| field(name, why));
    let compare = report
        .compare
        .iter()
        .enumerate()
        .map(|(index, [a, b])| {
            let name = format!("report.compare[{index}]");
            let pair = (learner(&name, a)?, learner(&name, b)?);
            if pair.0 == pair.1 {
                return Err(field(&name, format!("compares {a:?} with itself")));
            }
            Ok(pair)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let method = report
        .method
        .as_deref()
        .map(|label| learner("report.method", label))
        .transpose()?;
    Ok(ReportPlan {
        sections,
        compare,
        method,
        order: report.order,
        claims: claims::validate_claims(&file.claims, learners, dynamic, field)?,
    })
}

/// The index of the learner labelled `label`, or why there is none (naming the labels there are).
pub(super) fn labelled(learners: &[Learner], label: &str) -> Result<usize, String> {
    learners
        .iter()
        .position(|l| l.label == label)
        .ok_or_else(|| {
            let labels: Vec<String> = learners.iter().map(|l| format!("{:?}", l.label)).collect();
            format!(
                "no learner is labelled {label:?} (labels: {})",
                labels.join(", ")
            )
        })
}

#[cfg(test)]
mod reference;
#[cfg(test)]
mod tests;
