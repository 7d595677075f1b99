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
    hasher.update(format!("{:?}", spec.file).as_bytes());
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

const TABLES: [&str; 4] = [
    "runs.parquet",
    "episodes.parquet",
    "evaluations.parquet",
    "snapshots.parquet",
];

/// Stages one shard's results (manifest and lossless tables) for `staging`'s output folder.
pub fn write_shard(
    spec: &Spec,
    quick: bool,
    shard: Shard,
    runs: &[RunResult],
    staging: &mut Staging,
) -> Result<Vec<String>, OutputError> {
    let folder = shard_folder(&spec.file.name, shard);
    let manifest = ShardManifest {
        qpath_version: env!("CARGO_PKG_VERSION").to_string(),
        spec: spec.file.name.clone(),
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
    write_parquet(&mut runs_frame(spec, runs)?, &stage(TABLES[0])?)?;
    write_parquet(&mut episodes_frame(runs)?, &stage(TABLES[1])?)?;
    write_parquet(
        &mut evaluations_frame(runs, spec.mdp.optimal_length())?,
        &stage(TABLES[2])?,
    )?;
    write_parquet(&mut snapshots_frame(runs)?, &stage(TABLES[3])?)?;
    Ok(files)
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
    let drive = |f: fn(&Execution) -> u64| {
        runs.iter()
            .map(|r| r.drive.as_ref().map(f))
            .collect::<Vec<_>>()
    };
    let mut frame = df!(
        "algorithm" => runs.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
        "seed_index" => runs.iter().map(|r| r.seed_index as u32).collect::<Vec<_>>(),
        "seed" => runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "final_length" => runs.iter().map(|r| r.final_length).collect::<Vec<_>>(),
        "converged_episode" => runs.iter().map(|r| r.converged_episode.map(|e| e as u64)).collect::<Vec<_>>(),
        "env_steps" => runs.iter().map(|r| r.env_steps).collect::<Vec<_>>(),
        "wall_s" => runs.iter().map(|r| r.wall_s).collect::<Vec<_>>(),
        "drive_reached" => runs.iter().map(|r| r.drive.as_ref().map(|d| d.reached)).collect::<Vec<_>>(),
        "drive_collisions" => drive(|d| d.collisions as u64),
        "drive_waits" => drive(|d| d.waits as u64),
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
        "episode" => rows().map(|(_, s)| s.episode as u64).collect::<Vec<_>>(),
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

fn read_table(path: &Path) -> Result<DataFrame, ShardError> {
    let file = std::fs::File::open(path).map_err(|e| corrupt(path, e))?;
    ParquetReader::new(file)
        .finish()
        .map_err(|e| corrupt(path, e))
}

/// The results of every shard folder of `spec` (as validated by [`read_manifests`]), in job
/// order: the same vector [`crate::run_spec`] returns for the whole spec.
pub fn read_results(spec: &Spec, folders: &[PathBuf]) -> Result<Vec<RunResult>, ShardError> {
    let mut runs = Vec::new();
    for folder in folders {
        runs.extend(read_shard(spec, folder)?);
    }
    runs.sort_by_key(|r| (r.algorithm_index, r.seed_index));
    // Exactly the spec's jobs, each once, in job order.
    let jobs = (0..spec.algorithms.len()).flat_map(|a| (0..spec.file.seeds).map(move |s| (a, s)));
    let matches = runs.len() == spec.algorithms.len() * spec.file.seeds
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
                spec.algorithms.len() * spec.file.seeds
            ),
        ));
    }
    Ok(runs)
}

type Key = (String, u32);

fn read_shard(spec: &Spec, folder: &Path) -> Result<Vec<RunResult>, ShardError> {
    let grid = spec.mdp.grid();
    let path = folder.join(TABLES[0]);
    let table = read_table(&path)?;
    let bad = |e: PolarsError| corrupt(&path, e);
    let column = |name: &str| table.column(name).map_err(bad);
    let algorithm = column("algorithm")?.str().map_err(bad)?;
    let seed_index = column("seed_index")?.u32().map_err(bad)?;
    let seed = column("seed")?.u64().map_err(bad)?;
    let final_length = column("final_length")?.f64().map_err(bad)?;
    let converged = column("converged_episode")?.u64().map_err(bad)?;
    let env_steps = column("env_steps")?.u64().map_err(bad)?;
    let wall_s = column("wall_s")?.f64().map_err(bad)?;
    let final_path = column("final_path")?.list().map_err(bad)?;
    let drive_reached = column("drive_reached")?.bool().map_err(bad)?;
    let drive_collisions = column("drive_collisions")?.u64().map_err(bad)?;
    let drive_waits = column("drive_waits")?.u64().map_err(bad)?;
    let drive_length = column("drive_length")?.f64().map_err(bad)?;
    let drive_cells = column("drive_cells")?.list().map_err(bad)?;
    let mut runs = Vec::with_capacity(table.height());
    let mut index: BTreeMap<Key, usize> = BTreeMap::new();
    for row in 0..table.height() {
        let label = algorithm.get(row).unwrap_or_default().to_string();
        let algorithm_index = spec
            .algorithms
            .iter()
            .position(|(l, _)| *l == label)
            .ok_or_else(|| corrupt(&path, format!("algorithm {label:?} is not in the spec")))?;
        let seed_index = seed_index.get(row).unwrap_or_default();
        let drive = match drive_reached.get(row) {
            None => None,
            Some(reached) => Some(Execution {
                cells: states(drive_cells.get_as_series(row), &path, grid.n_cells())?
                    .into_iter()
                    .map(|i| grid.cell(i))
                    .collect(),
                reached,
                collisions: drive_collisions.get(row).unwrap_or_default() as usize,
                waits: drive_waits.get(row).unwrap_or_default() as usize,
                length: drive_length.get(row).unwrap_or_default(),
            }),
        };
        index.insert((label.clone(), seed_index), runs.len());
        runs.push(RunResult {
            algorithm_index,
            label,
            seed_index: seed_index as usize,
            seed: seed.get(row).unwrap_or_default(),
            episodes: Vec::new(),
            evaluations: Vec::new(),
            final_path: states(final_path.get_as_series(row), &path, grid.n_cells())?,
            final_length: final_length.get(row),
            converged_episode: converged.get(row).map(|e| e as usize),
            env_steps: env_steps.get(row).unwrap_or_default(),
            wall_s: wall_s.get(row).unwrap_or_default(),
            snapshots: Vec::new(),
            drive,
        });
    }
    read_episodes(&folder.join(TABLES[1]), &index, &mut runs)?;
    read_evaluations(&folder.join(TABLES[2]), &index, &mut runs)?;
    read_snapshots(&folder.join(TABLES[3]), &index, &mut runs, grid.n_cells())?;
    Ok(runs)
}

fn u32s(series: Option<Series>, path: &Path) -> Result<Vec<u32>, ShardError> {
    let series = series.ok_or_else(|| corrupt(path, "a list cell is null"))?;
    Ok(series
        .u32()
        .map_err(|e| corrupt(path, e))?
        .into_no_null_iter()
        .collect())
}

/// A list of cell indices, each checked to be on the map.
fn states(series: Option<Series>, path: &Path, n_cells: usize) -> Result<Vec<usize>, ShardError> {
    let indices = u32s(series, path)?;
    match indices.iter().find(|&&i| i as usize >= n_cells) {
        Some(i) => Err(corrupt(
            path,
            format!("cell index {i} is off the {n_cells}-cell map"),
        )),
        None => Ok(indices.into_iter().map(|i| i as usize).collect()),
    }
}

/// The run a row belongs to.
fn owner(
    index: &BTreeMap<Key, usize>,
    path: &Path,
    label: Option<&str>,
    seed_index: Option<u32>,
) -> Result<usize, ShardError> {
    let key = (
        label.unwrap_or_default().to_string(),
        seed_index.unwrap_or_default(),
    );
    index
        .get(&key)
        .copied()
        .ok_or_else(|| corrupt(path, format!("row of unknown run {key:?}")))
}

/// Calls `each(row, run)` for every row of a shard table, `run` being the index in `runs` of
/// the run the row belongs to (by its algorithm and seed index columns).
fn per_row(
    table: &DataFrame,
    path: &Path,
    index: &BTreeMap<Key, usize>,
    mut each: impl FnMut(usize, usize) -> Result<(), ShardError>,
) -> Result<(), ShardError> {
    let bad = |e: PolarsError| corrupt(path, e);
    let algorithm = table.column("algorithm").map_err(bad)?.str().map_err(bad)?;
    let seed_index = table
        .column("seed_index")
        .map_err(bad)?
        .u32()
        .map_err(bad)?;
    for row in 0..table.height() {
        each(
            row,
            owner(index, path, algorithm.get(row), seed_index.get(row))?,
        )?;
    }
    Ok(())
}

fn read_episodes(
    path: &Path,
    index: &BTreeMap<Key, usize>,
    runs: &mut [RunResult],
) -> Result<(), ShardError> {
    let table = read_table(path)?;
    let bad = |e: PolarsError| corrupt(path, e);
    let column = |name: &str| table.column(name).map_err(bad);
    let steps = column("steps")?.u32().map_err(bad)?;
    let total_reward = column("total_reward")?.f64().map_err(bad)?;
    let discounted = column("discounted_return")?.f64().map_err(bad)?;
    let reached = column("reached_goal")?.bool().map_err(bad)?;
    let collisions = column("collisions")?.u32().map_err(bad)?;
    let truncated = column("truncated")?.bool().map_err(bad)?;
    per_row(&table, path, index, |row, run| {
        runs[run].episodes.push(EpisodeStats {
            steps: steps.get(row).unwrap_or_default() as usize,
            total_reward: total_reward.get(row).unwrap_or_default(),
            discounted_return: discounted.get(row).unwrap_or_default(),
            reached_goal: reached.get(row).unwrap_or_default(),
            collisions: collisions.get(row).unwrap_or_default() as usize,
            truncated: truncated.get(row).unwrap_or_default(),
        });
        Ok(())
    })
}

fn read_evaluations(
    path: &Path,
    index: &BTreeMap<Key, usize>,
    runs: &mut [RunResult],
) -> Result<(), ShardError> {
    let table = read_table(path)?;
    let bad = |e: PolarsError| corrupt(path, e);
    let column = |name: &str| table.column(name).map_err(bad);
    let episode = column("episode")?.u32().map_err(bad)?;
    let length = column("greedy_length")?.f64().map_err(bad)?;
    per_row(&table, path, index, |row, run| {
        runs[run].evaluations.push((
            episode.get(row).unwrap_or_default() as usize,
            length.get(row),
        ));
        Ok(())
    })
}

fn read_snapshots(
    path: &Path,
    index: &BTreeMap<Key, usize>,
    runs: &mut [RunResult],
    n_cells: usize,
) -> Result<(), ShardError> {
    let table = read_table(path)?;
    let bad = |e: PolarsError| corrupt(path, e);
    let column = |name: &str| table.column(name).map_err(bad);
    let episode = column("episode")?.u64().map_err(bad)?;
    let values = column("values")?.list().map_err(bad)?;
    let visits = column("visits")?.list().map_err(bad)?;
    let trajectory = column("trajectory")?.list().map_err(bad)?;
    per_row(&table, path, index, |row, run| {
        let values = values
            .get_as_series(row)
            .ok_or_else(|| corrupt(path, "a list cell is null"))?;
        let values: Vec<f32> = values.f32().map_err(bad)?.into_no_null_iter().collect();
        let visits = u32s(visits.get_as_series(row), path)?;
        if values.len() != n_cells || visits.len() != n_cells {
            return Err(corrupt(
                path,
                format!("a snapshot does not cover the {n_cells} cells"),
            ));
        }
        runs[run].snapshots.push(Snapshot {
            episode: episode.get(row).unwrap_or_default() as usize,
            values,
            visits,
            trajectory: states(trajectory.get_as_series(row), path, n_cells)?,
        });
        Ok(())
    })
}
