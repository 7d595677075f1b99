//! The spec file as written: the serde view of the TOML, read nowhere but in validation.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SpecFile {
    pub(super) name: String,
    pub(super) title: String,
    #[serde(default)]
    pub(super) seed: u64,
    pub(super) seeds: usize,
    pub(super) episodes: usize,
    pub(super) eval_every: usize,
    #[serde(default)]
    pub(super) convergence_tolerance: f64,
    pub(super) environment: EnvironmentFile,
    pub(super) algorithms: Vec<AlgorithmFile>,
    #[serde(default)]
    pub(super) outputs: OutputFile,
    #[serde(default)]
    pub(super) report: ReportFile,
    #[serde(default)]
    pub(super) quick: QuickFile,
    pub(super) dynamic: Option<DynamicFile>,
    #[serde(default)]
    pub(super) maps: Vec<MapSetFile>,
    #[serde(default)]
    pub(super) claims: Vec<ClaimFile>,
}

/// One `[[claims]]` entry.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ClaimFile {
    pub(super) id: String,
    pub(super) text: String,
    pub(super) source: String,
    pub(super) metric: String,
    pub(super) method: String,
    pub(super) against: Option<String>,
    pub(super) at_least: Option<f64>,
}

impl SpecFile {
    /// Applies the `[quick]` overrides.
    pub(super) fn quick(mut self) -> SpecFile {
        self.episodes = self.quick.episodes.unwrap_or(self.episodes);
        self.seeds = self.quick.seeds.unwrap_or(self.seeds);
        self.eval_every = self.quick.eval_every.unwrap_or(self.eval_every);
        self.environment.step_cap = self.quick.step_cap.unwrap_or(self.environment.step_cap);
        self
    }
}

/// One entry of `[[maps]]`: generated maps of a family, or a MovingAI map and its scenarios.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MapSetFile {
    pub(super) family: Option<String>,
    pub(super) density: Option<f64>,
    #[serde(default, deserialize_with = "opt_pairs")]
    pub(super) sizes: Option<Vec<[usize; 2]>>,
    pub(super) map_seeds: Option<Vec<u64>>,
    pub(super) file: Option<PathBuf>,
    pub(super) scen: Option<PathBuf>,
    pub(super) buckets: Option<Vec<u32>>,
    pub(super) per_bucket: Option<usize>,
    /// A bay series on `file`: its start and goal, and the bay whose depth grows.
    #[serde(default, deserialize_with = "opt_pair")]
    pub(super) start: Option<[usize; 2]>,
    #[serde(default, deserialize_with = "opt_pair")]
    pub(super) goal: Option<[usize; 2]>,
    pub(super) bay: Option<BayFile>,
    /// Skip the entry when its map file is absent (maps a user keeps outside the repository).
    #[serde(default)]
    pub(super) optional: bool,
}

/// `bay = { from = [x, y], to = [x, y], depths = [...] }`: the cap of a concave bay and the
/// depths to run (0 = the map unchanged).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct BayFile {
    #[serde(deserialize_with = "pair")]
    pub(super) from: [usize; 2],
    #[serde(deserialize_with = "pair")]
    pub(super) to: [usize; 2],
    pub(super) depths: Vec<usize>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct EnvironmentFile {
    pub(super) map: Option<PathBuf>,
    #[serde(default, deserialize_with = "opt_pair")]
    pub(super) start: Option<[usize; 2]>,
    #[serde(default, deserialize_with = "opt_pair")]
    pub(super) goal: Option<[usize; 2]>,
    #[serde(default = "default_connectivity")]
    pub(super) connectivity: u8,
    #[serde(default = "default_collision")]
    pub(super) collision: String,
    pub(super) step_cap: usize,
    #[serde(default)]
    pub(super) movers: Vec<MoverFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MoverFile {
    pub(super) name: String,
    #[serde(default, deserialize_with = "opt_pairs")]
    pub(super) route: Option<Vec<[usize; 2]>>,
    #[serde(default, deserialize_with = "opt_pair")]
    pub(super) random_walk: Option<[usize; 2]>,
    pub(super) speed: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct DynamicFile {
    #[serde(default = "default_avoidance")]
    pub(super) avoidance: String,
    pub(super) budget: usize,
    #[serde(default = "default_sense_radius")]
    pub(super) sense_radius: usize,
    pub(super) planners: Option<Vec<String>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct AlgorithmFile {
    pub(super) name: Option<String>,
    /// A folder of runs made elsewhere (docs/protocol.md), relative to the spec file.
    pub(super) external: Option<PathBuf>,
    pub(super) label: Option<String>,
    #[serde(default)]
    pub(super) params: BTreeMap<String, toml::Value>,
    #[serde(default)]
    pub(super) online: bool,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct OutputFile {
    #[serde(default)]
    pub(super) figures: Vec<String>,
    #[serde(default)]
    pub(super) recording: bool,
    pub(super) record_every: Option<usize>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ReportFile {
    #[serde(default)]
    pub(super) sections: Vec<String>,
    #[serde(default, deserialize_with = "label_pairs")]
    pub(super) compare: Vec<[String; 2]>,
    pub(super) method: Option<String>,
    #[serde(default)]
    pub(super) order: i32,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct QuickFile {
    pub(super) episodes: Option<usize>,
    pub(super) seeds: Option<usize>,
    pub(super) eval_every: Option<usize>,
    /// A smoke run's episodes that never reach the goal need not be as long as the full run's:
    /// on the large maps they are most of its time.
    pub(super) step_cap: Option<usize>,
}

fn default_connectivity() -> u8 {
    4
}

fn default_collision() -> String {
    "stay".to_string()
}

fn default_avoidance() -> String {
    "next-best".to_string()
}

fn default_sense_radius() -> usize {
    3
}

/// Exactly `N` values. serde's arrays read `N` elements and ignore the rest, so `[5, 4, 99]`
/// would be taken as `[5, 4]`: a pair is read as a list and its length checked.
fn exactly<'de, D: Deserializer<'de>, T: Deserialize<'de>, const N: usize>(
    values: Vec<T>,
    what: &str,
) -> Result<[T; N], D::Error> {
    let found = values.len();
    <[T; N]>::try_from(values)
        .map_err(|_| D::Error::custom(format!("expected exactly {N} {what}, found {found} values")))
}

const CELL: &str = "non-negative integers [x, y]";

fn pair<'de, D: Deserializer<'de>>(d: D) -> Result<[usize; 2], D::Error> {
    exactly::<D, usize, 2>(Vec::deserialize(d)?, CELL)
}

fn opt_pair<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[usize; 2]>, D::Error> {
    Option::<Vec<usize>>::deserialize(d)?
        .map(|v| exactly::<D, usize, 2>(v, CELL))
        .transpose()
}

fn opt_pairs<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<[usize; 2]>>, D::Error> {
    Option::<Vec<Vec<usize>>>::deserialize(d)?
        .map(|list| {
            list.into_iter()
                .map(|v| exactly::<D, usize, 2>(v, CELL))
                .collect()
        })
        .transpose()
}

fn label_pairs<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[String; 2]>, D::Error> {
    Vec::<Vec<String>>::deserialize(d)?
        .into_iter()
        .map(|v| exactly::<D, String, 2>(v, "learner labels [a, b]"))
        .collect()
}
