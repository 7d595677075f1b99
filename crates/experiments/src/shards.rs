//! Sharded sweeps: one slice of a spec's jobs written as partial tables, and the merge that
//! turns a complete set of slices back into the results one machine would have produced.
//!
//! A shard folder holds `manifest.json` (which spec, which slice, a digest of the validated spec
//! and its map) and Parquet tables that keep every field of its [`RunResult`]s losslessly:
//! runs (with the final path), episodes, evaluations and the recording snapshots. Merging
//! rebuilds the results in job order, so [`crate::produce`] writes byte-identical tables.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use qpath_algorithms::{EpisodeStats, Execution};
use serde::{Deserialize, Serialize};

use crate::output::{OutputError, Staging};
use crate::runner::{RunResult, Shard, Snapshot};
use crate::spec::Spec;
use crate::tables::{episodes_frame, evaluations_frame, write_parquet};

/// Why a set of shards cannot be merged; every variant names the folder at fault.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// `--shard` is not `I/N` with `I < N`.
    #[error("--shard {0:?}: expected I/N with 0 <= I < N, e.g. 0/4")]
    BadSlice(String),
    /// A folder holds no shard.
    #[error("{}: no shard manifest.json in this folder or below", .0.display())]
    NoShards(PathBuf),
    /// A manifest or table is unreadable or inconsistent.
    #[error("{}: {message}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Shards of different specs, slicings or versions were given together.
    #[error("{}: {message}", path.display())]
    Mismatch {
        /// The shard that does not fit the first one.
        path: PathBuf,
        /// How.
        message: String,
    },
    /// Some slices are missing.
    #[error("missing shard(s) {missing:?} of {count} for spec {spec}")]
    Incomplete {
        /// The spec's name.
        spec: String,
        /// Slicing.
        count: usize,
        /// Missing indices.
        missing: Vec<usize>,
    },
}

impl std::str::FromStr for Shard {
    type Err = ShardError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let bad = || ShardError::BadSlice(text.to_string());
        let (index, count) = text.split_once('/').ok_or_else(bad)?;
        let index: usize = index.trim().parse().map_err(|_| bad())?;
        let count: usize = count.trim().parse().map_err(|_| bad())?;
        if index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// What a shard folder says about itself.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardManifest {
    /// The qpath version that wrote it; shards of different versions are not merged.
    pub qpath_version: String,
    /// The spec's name.
    pub spec: String,
    /// The spec file as given to `run` (absolute), where `merge` looks for it by default.
    pub spec_path: PathBuf,
    /// BLAKE3 of the validated spec and its map: shards of edited specs are refused.
    pub digest: String,
    /// Whether the spec's `[quick]` overrides were applied.
    pub quick: bool,
    /// This slice.
    pub index: usize,
    /// Number of slices.
    pub count: usize,
}

/// The digest a spec's shards must share: the validated spec (after `--quick`), its map, its
/// endpoints (a map set's come from generators and scenario files, not the spec text), the MDP
/// settings and the movers. `Debug` text is enough: shards are only merged by the same qpath
/// version, which the manifest also checks.
pub fn spec_digest(spec: &Spec) -> String {
    let mut hasher = blake3::Hasher::new();
    let settings = (
        &spec.name,
        &spec.title,
        spec.seed,
        spec.seeds,
        spec.episodes,
        spec.eval_every,
        spec.convergence_tolerance,
        &spec.learners,
        &spec.figures,
        spec.recording,
        spec.record_every,
    );
    hasher.update(format!("{settings:?}").as_bytes());
    hasher.update(qpath_environments::to_movingai(spec.mdp.grid()).as_bytes());
    let world = (
        spec.mdp.start(),
        spec.mdp.goal(),
        spec.mdp.config(),
        &spec.set,
        spec.dynamic.as_ref().map(|d| &d.movers),
    );
    hasher.update(format!("{world:?}").as_bytes());
    hasher.finalize().to_hex().to_string()
}

/// The folder of one shard inside an output folder: `shards/NAME/I-of-N`.
pub fn shard_folder(name: &str, shard: Shard) -> String {
    format!("shards/{name}/{}-of-{}", shard.index, shard.count)
}

/// The type of a shard column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Str,
    U32,
    U64,
    F64,
    Bool,
    ListU32,
    ListF32,
}

impl Kind {
    fn dtype(self) -> DataType {
        match self {
            Kind::Str => DataType::String,
            Kind::U32 => DataType::UInt32,
            Kind::U64 => DataType::UInt64,
            Kind::F64 => DataType::Float64,
            Kind::Bool => DataType::Boolean,
            Kind::ListU32 => DataType::List(Box::new(DataType::UInt32)),
            Kind::ListF32 => DataType::List(Box::new(DataType::Float32)),
        }
    }
}

/// `(column, type, may hold nulls)`: the one schema of a shard table, which the writer's frames
/// are tested against and the reader checks before it reads a value.
type Schema = &'static [(&'static str, Kind, bool)];

/// A shard's tables: file name and schema.
const TABLES: [(&str, Schema); 4] = [
    (
        "runs.parquet",
        &[
            ("algorithm", Kind::Str, false),
            ("seed_index", Kind::U32, false),
            ("seed", Kind::U64, false),
            ("final_length", Kind::F64, true),
            ("converged_episode", Kind::U32, true),
            ("env_steps", Kind::U64, false),
            ("wall_s", Kind::F64, false),
            // A run of a static spec has no drive: the four are null together.
            ("drive_reached", Kind::Bool, true),
            ("drive_collisions", Kind::U32, true),
            ("drive_waits", Kind::U32, true),
            ("drive_length", Kind::F64, true),
            ("drive_cells", Kind::ListU32, false),
            ("final_path", Kind::ListU32, false),
        ],
    ),
    (
        "episodes.parquet",
        &[
            ("algorithm", Kind::Str, false),
            ("seed_index", Kind::U32, false),
            ("episode", Kind::U32, false),
            ("steps", Kind::U32, false),
            ("total_reward", Kind::F64, false),
            ("discounted_return", Kind::F64, false),
            ("reached_goal", Kind::Bool, false),
            ("collisions", Kind::U32, false),
            ("truncated", Kind::Bool, false),
        ],
    ),
    (
        "evaluations.parquet",
        &[
            ("algorithm", Kind::Str, false),
            ("seed_index", Kind::U32, false),
            ("episode", Kind::U32, false),
            ("greedy_length", Kind::F64, true),
            ("optimality_gap", Kind::F64, true),
        ],
    ),
    (
        "snapshots.parquet",
        &[
            ("algorithm", Kind::Str, false),
            ("seed_index", Kind::U32, false),
            ("episode", Kind::U32, false),
            ("values", Kind::ListF32, false),
            ("visits", Kind::ListU32, false),
            ("trajectory", Kind::ListU32, false),
        ],
    ),
];

/// Checks that `frame` has exactly the columns of `schema`, of its types, with nulls only where
/// it allows them; the message names the column.
fn check_schema(frame: &DataFrame, schema: Schema) -> Result<(), String> {
    let names: Vec<&str> = frame
        .get_column_names()
        .into_iter()
        .map(|n| n.as_str())
        .collect();
    let expected: Vec<&str> = schema.iter().map(|c| c.0).collect();
    if names != expected {
        return Err(format!(
            "columns {names:?}, expected {expected:?} (a shard of another qpath version?)"
        ));
    }
    for &(name, kind, nullable) in schema {
        let column = frame.column(name).map_err(|e| e.to_string())?;
        if column.dtype() != &kind.dtype() {
            return Err(format!(
                "column `{name}` is {}, expected {}",
                column.dtype(),
                kind.dtype()
            ));
        }
        if !nullable && column.null_count() > 0 {
            return Err(format!(
                "column `{name}` has {} null values; it may have none",
                column.null_count()
            ));
        }
    }
    Ok(())
}

/// Stages one shard's results (manifest and lossless tables) for `staging`'s output folder.
pub fn write_shard(
    spec: &Spec,
    quick: bool,
    shard: Shard,
    runs: &[RunResult],
    staging: &Staging,
) -> Result<Vec<String>, OutputError> {
    let folder = shard_folder(&spec.name, shard);
    let manifest = ShardManifest {
        qpath_version: env!("CARGO_PKG_VERSION").to_string(),
        spec: spec.name.clone(),
        spec_path: std::path::absolute(&spec.path)?,
        digest: spec_digest(spec),
        quick,
        index: shard.index,
        count: shard.count,
    };
    let mut files = Vec::new();
    let mut stage = |relative: &str| -> Result<PathBuf, OutputError> {
        let relative = format!("{folder}/{relative}");
        let path = staging.file(&relative)?;
        files.push(relative);
        Ok(path)
    };
    let text = serde_json::to_string_pretty(&manifest).map_err(std::io::Error::other)?;
    std::fs::write(stage("manifest.json")?, text)?;
    for (mut frame, (name, _)) in shard_frames(spec, runs)?.into_iter().zip(TABLES) {
        write_parquet(&mut frame, &stage(name)?)?;
    }
    Ok(files)
}

/// The frames of a shard's tables, in [`TABLES`] order.
fn shard_frames(spec: &Spec, runs: &[RunResult]) -> PolarsResult<[DataFrame; 4]> {
    Ok([
        runs_frame(spec, runs)?,
        episodes_frame(runs)?,
        evaluations_frame(runs, spec.mdp.optimal_length())?,
        snapshots_frame(runs)?,
    ])
}

/// A list column; typed even when empty (polars would infer `null` from no items).
fn list_column(name: &str, items: Vec<Series>, inner: DataType) -> Column {
    if items.is_empty() {
        Series::new_empty(name.into(), &DataType::List(Box::new(inner))).into_column()
    } else {
        Series::new(name.into(), items).into_column()
    }
}

fn u32_list(name: &str, rows: impl Iterator<Item = Vec<u32>>) -> Column {
    let items = rows.map(|v| Series::new("".into(), v)).collect();
    list_column(name, items, DataType::UInt32)
}

fn runs_frame(spec: &Spec, runs: &[RunResult]) -> PolarsResult<DataFrame> {
    let grid = spec.mdp.grid();
    let drive = |f: fn(&Execution) -> u32| {
        runs.iter()
            .map(|r| r.drive.as_ref().map(f))
            .collect::<Vec<_>>()
    };
    let mut frame = df!(
        "algorithm" => runs.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "seed_index" => runs.iter().map(|r| r.seed_index as u32).collect::<Vec<_>>(),
        "seed" => runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "final_length" => runs.iter().map(|r| r.final_length).collect::<Vec<_>>(),
        "converged_episode" => runs.iter().map(|r| r.converged_episode.map(|e| e as u32)).collect::<Vec<_>>(),
        "env_steps" => runs.iter().map(|r| r.env_steps).collect::<Vec<_>>(),
        "wall_s" => runs.iter().map(|r| r.wall_s).collect::<Vec<_>>(),
        "drive_reached" => runs.iter().map(|r| r.drive.as_ref().map(|d| d.reached)).collect::<Vec<_>>(),
        "drive_collisions" => drive(|d| d.collisions as u32),
        "drive_waits" => drive(|d| d.waits as u32),
        "drive_length" => runs.iter().map(|r| r.drive.as_ref().map(|d| d.length)).collect::<Vec<_>>(),
    )?;
    frame.with_column(u32_list(
        "drive_cells",
        runs.iter().map(|r| {
            r.drive.as_ref().map_or_else(Vec::new, |d| {
                d.cells.iter().map(|&c| grid.index(c) as u32).collect()
            })
        }),
    ))?;
    frame.with_column(u32_list(
        "final_path",
        runs.iter()
            .map(|r| r.final_path.iter().map(|&s| s as u32).collect()),
    ))?;
    Ok(frame)
}

fn snapshots_frame(runs: &[RunResult]) -> PolarsResult<DataFrame> {
    let rows = || {
        runs.iter()
            .flat_map(|r| r.snapshots.iter().map(move |s| (r, s)))
    };
    let mut frame = df!(
        "algorithm" => rows().map(|(r, _)| r.label.clone()).collect::<Vec<_>>(),
        "seed_index" => rows().map(|(r, _)| r.seed_index as u32).collect::<Vec<_>>(),
        "episode" => rows().map(|(_, s)| s.episode as u32).collect::<Vec<_>>(),
    )?;
    let values: Vec<Series> = rows()
        .map(|(_, s)| Series::new("".into(), s.values.clone()))
        .collect();
    frame.with_column(list_column("values", values, DataType::Float32))?;
    frame.with_column(u32_list("visits", rows().map(|(_, s)| s.visits.clone())))?;
    frame.with_column(u32_list(
        "trajectory",
        rows().map(|(_, s)| s.trajectory.iter().map(|&x| x as u32).collect()),
    ))?;
    Ok(frame)
}

/// One shard as read back.
#[derive(Debug)]
struct LoadedShard {
    folder: PathBuf,
    manifest: ShardManifest,
}

/// Every shard folder given, or found below the given folders, in path order.
fn discover(roots: &[PathBuf]) -> Result<Vec<PathBuf>, ShardError> {
    let mut found = Vec::new();
    for root in roots {
        let before = found.len();
        let mut pending = vec![root.clone()];
        while let Some(folder) = pending.pop() {
            if folder.join("manifest.json").is_file() {
                found.push(folder);
                continue;
            }
            let entries = std::fs::read_dir(&folder).map_err(|e| ShardError::Corrupt {
                path: folder.clone(),
                message: e.to_string(),
            })?;
            pending.extend(
                entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.is_dir()),
            );
        }
        if found.len() == before {
            return Err(ShardError::NoShards(root.clone()));
        }
    }
    found.sort();
    found.dedup();
    Ok(found)
}

fn corrupt(path: &Path, message: impl std::fmt::Display) -> ShardError {
    ShardError::Corrupt {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

fn read_manifest(folder: &Path) -> Result<ShardManifest, ShardError> {
    let path = folder.join("manifest.json");
    let text = std::fs::read_to_string(&path).map_err(|e| corrupt(&path, e))?;
    serde_json::from_str(&text).map_err(|e| corrupt(&path, e))
}

/// Reads the manifests under `roots` and checks that they are complete slicings of the specs
/// of one spec file (one spec, or every map of a map set). Returns, per spec in name order, the
/// common manifest (of shard 0) and the shard folders in shard order.
pub fn read_manifests(roots: &[PathBuf]) -> Result<Vec<(ShardManifest, Vec<PathBuf>)>, ShardError> {
    let shards: Vec<LoadedShard> = discover(roots)?
        .into_iter()
        .map(|folder| read_manifest(&folder).map(|manifest| LoadedShard { folder, manifest }))
        .collect::<Result<_, _>>()?;
    let mut groups: BTreeMap<String, Vec<LoadedShard>> = BTreeMap::new();
    for shard in shards {
        groups
            .entry(shard.manifest.spec.clone())
            .or_default()
            .push(shard);
    }
    let mut complete = Vec::new();
    for (_, group) in groups {
        complete.push(check_group(group)?);
    }
    let first = &complete[0].0;
    if let Some((other, folders)) = complete
        .iter()
        .find(|(m, _)| m.spec_path != first.spec_path)
    {
        return Err(ShardError::Mismatch {
            path: folders[0].clone(),
            message: format!(
                "shard of spec file {} given with shards of {}",
                other.spec_path.display(),
                first.spec_path.display()
            ),
        });
    }
    Ok(complete)
}

/// Checks that the shards of one spec are one complete slicing of it.
fn check_group(mut shards: Vec<LoadedShard>) -> Result<(ShardManifest, Vec<PathBuf>), ShardError> {
    shards.sort_by_key(|s| s.manifest.index);
    let first = shards[0].manifest.clone();
    for shard in &shards {
        let m = &shard.manifest;
        let mismatch = |message: String| ShardError::Mismatch {
            path: shard.folder.clone(),
            message,
        };
        if (&m.digest, m.quick, &m.qpath_version)
            != (&first.digest, first.quick, &first.qpath_version)
        {
            return Err(mismatch(format!(
                "shard of spec {} (digest {}, quick {}, qpath {}) does not match the others \
                 (digest {}, quick {}, qpath {})",
                m.spec,
                &m.digest[..12.min(m.digest.len())],
                m.quick,
                m.qpath_version,
                &first.digest[..12.min(first.digest.len())],
                first.quick,
                first.qpath_version
            )));
        }
        if m.count != first.count || m.index >= m.count {
            return Err(mismatch(format!(
                "shard {}/{} in a set of {} shards",
                m.index, m.count, first.count
            )));
        }
    }
    // The count comes from a file: it sizes nothing until the folders can fill it.
    let mut seen = vec![false; first.count.min(shards.len())];
    for shard in &shards {
        let index = shard.manifest.index;
        if seen.get(index).copied().unwrap_or(false) {
            return Err(ShardError::Mismatch {
                path: shard.folder.clone(),
                message: format!("shard {index} given twice"),
            });
        }
        if let Some(slot) = seen.get_mut(index) {
            *slot = true;
        }
    }
    let missing: Vec<usize> = (0..first.count)
        .filter(|&i| !seen.get(i).copied().unwrap_or(false))
        .take(10)
        .collect();
    if !missing.is_empty() {
        return Err(ShardError::Incomplete {
            spec: first.spec,
            count: first.count,
            missing,
        });
    }
    let folders = shards.into_iter().map(|s| s.folder).collect();
    Ok((first, folders))
}

/// Reads shard table `table` of `folder`, checked against its schema.
fn read_table(folder: &Path, table: usize) -> Result<(PathBuf, DataFrame), ShardError> {
    let (name, schema) = TABLES[table];
    let path = folder.join(name);
    let file = std::fs::File::open(&path).map_err(|e| corrupt(&path, e))?;
    let frame = ParquetReader::new(file)
        .finish()
        .map_err(|e| corrupt(&path, e))?;
    check_schema(&frame, schema).map_err(|m| corrupt(&path, m))?;
    Ok((path, frame))
}

/// The results of every shard folder of `spec` (as validated by [`read_manifests`]), in job
/// order: the same vector [`crate::runner::run_spec`] returns for the whole spec.
pub fn read_results(spec: &Spec, folders: &[PathBuf]) -> Result<Vec<RunResult>, ShardError> {
    let mut runs = Vec::new();
    for folder in folders {
        runs.extend(read_shard(spec, folder)?);
    }
    runs.sort_by_key(|r| (r.algorithm_index, r.seed_index));
    // Exactly the spec's jobs, each once, in job order: the built-in learners' (external
    // learners' runs are read from their folders, not sharded).
    let seeds = spec.seeds.get();
    let builtin: Vec<usize> = (0..spec.learners.len())
        .filter(|&a| spec.learners[a].algorithm().is_some())
        .collect();
    let jobs = builtin
        .iter()
        .flat_map(|&a| (0..seeds).map(move |s| (a, s)));
    let matches = runs.len() == builtin.len() * seeds
        && runs
            .iter()
            .zip(jobs)
            .all(|(r, job)| (r.algorithm_index, r.seed_index) == job);
    if !matches {
        return Err(corrupt(
            folders.first().map_or(Path::new("."), |f| f.as_path()),
            format!(
                "the shards hold {} runs that are not the spec's {} (learner, seed) jobs, each once",
                runs.len(),
                builtin.len() * seeds
            ),
        ));
    }
    Ok(runs)
}

type Key = (String, u32);

/// The values of a column the schema declares nullable.
fn optional<T>(
    table: &DataFrame,
    path: &Path,
    name: &str,
    read: fn(&Column) -> PolarsResult<Vec<Option<T>>>,
) -> Result<Vec<Option<T>>, ShardError> {
    let column = table.column(name).map_err(|e| corrupt(path, e))?;
    read(column).map_err(|e| corrupt(path, format!("column `{name}`: {e}")))
}

/// The values of a column the schema declares non-null: a null is an error naming it.
fn values<T>(
    table: &DataFrame,
    path: &Path,
    name: &str,
    read: fn(&Column) -> PolarsResult<Vec<Option<T>>>,
) -> Result<Vec<T>, ShardError> {
    optional(table, path, name, read)?
        .into_iter()
        .enumerate()
        .map(|(row, value)| {
            value.ok_or_else(|| corrupt(path, format!("column `{name}`: null in row {row}")))
        })
        .collect()
}

fn strs(c: &Column) -> PolarsResult<Vec<Option<String>>> {
    Ok(c.str()?.iter().map(|v| v.map(str::to_string)).collect())
}
fn u32s(c: &Column) -> PolarsResult<Vec<Option<u32>>> {
    Ok(c.u32()?.iter().collect())
}
fn u64s(c: &Column) -> PolarsResult<Vec<Option<u64>>> {
    Ok(c.u64()?.iter().collect())
}
fn f64s(c: &Column) -> PolarsResult<Vec<Option<f64>>> {
    Ok(c.f64()?.iter().collect())
}
fn bools(c: &Column) -> PolarsResult<Vec<Option<bool>>> {
    Ok(c.bool()?.iter().collect())
}
fn lists(c: &Column) -> PolarsResult<Vec<Option<Series>>> {
    let lists = c.list()?;
    Ok((0..lists.len())
        .map(|row| lists.get_as_series(row))
        .collect())
}

/// A list of cell indices, each checked to be on the map.
fn states(series: &Series, path: &Path, n_cells: usize) -> Result<Vec<usize>, ShardError> {
    let indices: Vec<u32> = series
        .u32()
        .map_err(|e| corrupt(path, e))?
        .into_no_null_iter()
        .collect();
    match indices.iter().find(|&&i| i as usize >= n_cells) {
        Some(i) => Err(corrupt(
            path,
            format!("cell index {i} is off the {n_cells}-cell map"),
        )),
        None => Ok(indices.into_iter().map(|i| i as usize).collect()),
    }
}

fn read_shard(spec: &Spec, folder: &Path) -> Result<Vec<RunResult>, ShardError> {
    let grid = spec.mdp.grid();
    let (path, table) = read_table(folder, 0)?;
    let path = path.as_path();
    let algorithm = values(&table, path, "algorithm", strs)?;
    let seed_index = values(&table, path, "seed_index", u32s)?;
    let seed = values(&table, path, "seed", u64s)?;
    let final_length = optional(&table, path, "final_length", f64s)?;
    let converged = optional(&table, path, "converged_episode", u32s)?;
    let env_steps = values(&table, path, "env_steps", u64s)?;
    let wall_s = values(&table, path, "wall_s", f64s)?;
    let final_path = values(&table, path, "final_path", lists)?;
    let drive_reached = optional(&table, path, "drive_reached", bools)?;
    let drive_collisions = optional(&table, path, "drive_collisions", u32s)?;
    let drive_waits = optional(&table, path, "drive_waits", u32s)?;
    let drive_length = optional(&table, path, "drive_length", f64s)?;
    let drive_cells = values(&table, path, "drive_cells", lists)?;
    let mut runs = Vec::with_capacity(table.height());
    let mut index: BTreeMap<Key, usize> = BTreeMap::new();
    for row in 0..table.height() {
        let label = algorithm[row].clone();
        let algorithm_index = spec
            .learners
            .iter()
            .position(|l| l.label == label)
            .ok_or_else(|| corrupt(path, format!("algorithm {label:?} is not in the spec")))?;
        let drive = match (
            drive_reached[row],
            drive_collisions[row],
            drive_waits[row],
            drive_length[row],
        ) {
            (None, None, None, None) => None,
            (Some(reached), Some(collisions), Some(waits), Some(length)) => Some(Execution {
                cells: states(&drive_cells[row], path, grid.n_cells())?
                    .into_iter()
                    .map(|i| grid.cell(i))
                    .collect(),
                reached,
                collisions: collisions as usize,
                waits: waits as usize,
                length,
            }),
            _ => {
                return Err(corrupt(
                    path,
                    format!("row {row}: the drive_* columns are null in some but not all"),
                ));
            }
        };
        index.insert((label.clone(), seed_index[row]), runs.len());
        runs.push(RunResult {
            algorithm_index,
            label,
            seed_index: seed_index[row] as usize,
            seed: seed[row],
            episodes: Vec::new(),
            evaluations: Vec::new(),
            final_path: states(&final_path[row], path, grid.n_cells())?,
            final_length: final_length[row],
            converged_episode: converged[row].map(|e| e as usize),
            env_steps: env_steps[row],
            wall_s: wall_s[row],
            snapshots: Vec::new(),
            drive,
        });
    }
    read_episodes(folder, &index, &mut runs)?;
    read_evaluations(folder, &index, &mut runs)?;
    read_snapshots(folder, &index, &mut runs, grid.n_cells())?;
    Ok(runs)
}

/// For every row of a shard table, the index in `runs` of the run it belongs to (by its
/// algorithm and seed index columns).
fn owners(
    table: &DataFrame,
    path: &Path,
    index: &BTreeMap<Key, usize>,
) -> Result<Vec<usize>, ShardError> {
    let algorithm = values(table, path, "algorithm", strs)?;
    let seed_index = values(table, path, "seed_index", u32s)?;
    algorithm
        .into_iter()
        .zip(seed_index)
        .map(|key| {
            index
                .get(&key)
                .copied()
                .ok_or_else(|| corrupt(path, format!("row of unknown run {key:?}")))
        })
        .collect()
}

fn read_episodes(
    folder: &Path,
    index: &BTreeMap<Key, usize>,
    runs: &mut [RunResult],
) -> Result<(), ShardError> {
    let (path, table) = read_table(folder, 1)?;
    let path = path.as_path();
    let steps = values(&table, path, "steps", u32s)?;
    let total_reward = values(&table, path, "total_reward", f64s)?;
    let discounted = values(&table, path, "discounted_return", f64s)?;
    let reached = values(&table, path, "reached_goal", bools)?;
    let collisions = values(&table, path, "collisions", u32s)?;
    let truncated = values(&table, path, "truncated", bools)?;
    for (row, run) in owners(&table, path, index)?.into_iter().enumerate() {
        runs[run].episodes.push(EpisodeStats {
            steps: steps[row] as usize,
            total_reward: total_reward[row],
            discounted_return: discounted[row],
            reached_goal: reached[row],
            collisions: collisions[row] as usize,
            truncated: truncated[row],
        });
    }
    Ok(())
}

fn read_evaluations(
    folder: &Path,
    index: &BTreeMap<Key, usize>,
    runs: &mut [RunResult],
) -> Result<(), ShardError> {
    let (path, table) = read_table(folder, 2)?;
    let path = path.as_path();
    let episode = values(&table, path, "episode", u32s)?;
    let length = optional(&table, path, "greedy_length", f64s)?;
    for (row, run) in owners(&table, path, index)?.into_iter().enumerate() {
        runs[run]
            .evaluations
            .push((episode[row] as usize, length[row]));
    }
    Ok(())
}

fn read_snapshots(
    folder: &Path,
    index: &BTreeMap<Key, usize>,
    runs: &mut [RunResult],
    n_cells: usize,
) -> Result<(), ShardError> {
    let (path, table) = read_table(folder, 3)?;
    let path = path.as_path();
    let episode = values(&table, path, "episode", u32s)?;
    let values_column = values(&table, path, "values", lists)?;
    let visits = values(&table, path, "visits", lists)?;
    let trajectory = values(&table, path, "trajectory", lists)?;
    for (row, run) in owners(&table, path, index)?.into_iter().enumerate() {
        let bad = |e: PolarsError| corrupt(path, e);
        // Blocked cells hold NaN, not null: a null here is a defect of the file.
        let values: Vec<f32> = values_column[row]
            .f32()
            .map_err(bad)?
            .into_no_null_iter()
            .collect();
        let visits: Vec<u32> = visits[row]
            .u32()
            .map_err(bad)?
            .into_no_null_iter()
            .collect();
        if values.len() != n_cells || visits.len() != n_cells {
            return Err(corrupt(
                path,
                format!("a snapshot does not cover the {n_cells} cells"),
            ));
        }
        runs[run].snapshots.push(Snapshot {
            episode: episode[row] as usize,
            values,
            visits,
            trajectory: states(&trajectory[row], path, n_cells)?,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_of(schema: Schema) -> DataFrame {
        // One row with every column set, of the schema's types.
        let columns: Vec<Column> = schema
            .iter()
            .map(|&(name, kind, _)| {
                let series = match kind {
                    Kind::Str => Series::new(name.into(), ["a"]),
                    Kind::U32 => Series::new(name.into(), [1u32]),
                    Kind::U64 => Series::new(name.into(), [1u64]),
                    Kind::F64 => Series::new(name.into(), [1.0f64]),
                    Kind::Bool => Series::new(name.into(), [true]),
                    Kind::ListU32 => Series::new(name.into(), [Series::new("".into(), [1u32])]),
                    Kind::ListF32 => Series::new(name.into(), [Series::new("".into(), [1.0f32])]),
                };
                series.into_column()
            })
            .collect();
        DataFrame::new(1, columns).unwrap()
    }

    #[test]
    fn the_writers_frames_follow_the_readers_schema() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("room.map"), ".....\n.###.\n.....\n").unwrap();
        let text = r#"
            name = "t"
            title = "t"
            seeds = 2
            episodes = 30
            eval_every = 10
            [environment]
            map = "room.map"
            start = [0, 0]
            goal = [4, 2]
            step_cap = 100
            [[environment.movers]]
            name = "walker"
            random_walk = [4, 0]
            speed = 1.0
            [dynamic]
            budget = 20
            [[algorithms]]
            name = "q-learning"
            params = { alpha = 0.5 }
            [[algorithms]]
            name = "sarsa"
            online = true
            [outputs]
            recording = true
            record_every = 10
        "#;
        let spec = &crate::spec::parse_specs(&dir.path().join("t.toml"), text, false).unwrap()[0];
        let backend = qpath_algorithms::Backend::best(qpath_algorithms::Arithmetic::Hardware);
        let runs = crate::runner::run_spec(spec, Shard::ALL, true, backend);
        assert!(runs.iter().all(|r| r.drive.is_some()));
        assert!(runs.iter().any(|r| !r.snapshots.is_empty()));
        for (frame, (name, schema)) in shard_frames(spec, &runs).unwrap().iter().zip(TABLES) {
            assert_eq!(check_schema(frame, schema), Ok(()), "{name}");
            assert!(frame.height() > 0, "{name}");
        }
    }

    #[test]
    fn the_schema_names_the_column_that_is_null_or_of_the_wrong_type() {
        let (_, schema) = TABLES[1];
        let good = frame_of(schema);
        assert_eq!(check_schema(&good, schema), Ok(()));
        let mut null_steps = good.clone();
        null_steps
            .with_column(Series::new("steps".into(), [None::<u32>]).into_column())
            .unwrap();
        assert_eq!(
            check_schema(&null_steps, schema),
            Err("column `steps` has 1 null values; it may have none".to_string())
        );
        let mut wide_steps = good.clone();
        wide_steps
            .with_column(Series::new("steps".into(), [1u64]).into_column())
            .unwrap();
        assert_eq!(
            check_schema(&wide_steps, schema),
            Err("column `steps` is u64, expected u32".to_string())
        );
        let renamed = good.drop("truncated").unwrap();
        assert!(
            check_schema(&renamed, schema)
                .unwrap_err()
                .starts_with("columns [")
        );
    }
}
