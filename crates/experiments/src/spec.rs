//! Experiment specs: TOML files that say what to run and what to produce.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use qpath_algorithms::Algorithm;
use qpath_environments::{Cell, CollisionMode, Connectivity, Mdp, MdpConfig, load_map};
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
}

/// The environment part of a spec.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// Map file, relative to the spec's folder.
    pub map: PathBuf,
    /// `[x, y]`.
    pub start: [usize; 2],
    /// `[x, y]`.
    pub goal: [usize; 2],
    /// 4 or 8.
    #[serde(default = "default_connectivity")]
    pub connectivity: u8,
    /// `"stay"` or `"terminate"`.
    #[serde(default = "default_collision")]
    pub collision: String,
    /// Steps per episode before it is cut.
    pub step_cap: usize,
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
}

/// Which outputs a spec produces.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Figures: `steps` (Fig. 1), `cost` (Fig. 2), `path` (Fig. 3), `ablation`.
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
pub const FIGURE_KINDS: [&str; 4] = ["steps", "cost", "path", "ablation"];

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
}

impl Spec {
    /// Heatmap and trajectory cadence.
    pub fn record_every(&self) -> usize {
        self.file
            .outputs
            .record_every
            .unwrap_or(self.file.eval_every)
    }
}

/// Reads and validates a spec; `quick` applies its `[quick]` overrides.
pub fn load_spec(path: &Path, quick: bool) -> Result<Spec, SpecError> {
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
    validate(path, file)
}

fn validate(path: &Path, file: SpecFile) -> Result<Spec, SpecError> {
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
    let map_path = path.parent().unwrap_or(Path::new(".")).join(&env.map);
    let grid = load_map(&map_path).map_err(|e| field("environment.map", e.to_string()))?;
    let config = MdpConfig {
        connectivity,
        collision,
        step_cap: env.step_cap,
    };
    let start = Cell::new(env.start[0], env.start[1]);
    let goal = Cell::new(env.goal[0], env.goal[1]);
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
    Ok(Spec {
        path: path.to_path_buf(),
        file,
        mdp,
        algorithms,
    })
}
