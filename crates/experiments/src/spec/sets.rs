//! Map sets: a spec's `[[maps]]` expanded into one map (and start, goal) per member.

use std::path::Path;

use qpath_environments::{Cell, Family, Grid, far_endpoints, generate, load_map, load_scenarios};

use super::SpecError;
use super::file::MapSetFile;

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

/// One map of a set: its label, its family, the map and its (start, goal).
pub(super) struct Instance {
    pub(super) instance: String,
    pub(super) family: String,
    pub(super) grid: Grid,
    pub(super) endpoints: (Cell, Cell),
}

/// The maps of one `[[maps]]` entry, in order; `fail` turns a message into the entry's error.
pub(super) fn expand_maps(
    spec_path: &Path,
    entry: &MapSetFile,
    fail: &dyn Fn(String) -> SpecError,
) -> Result<Vec<Instance>, SpecError> {
    match (&entry.family, &entry.file) {
        (Some(name), None) => generated(entry, name, fail),
        (None, Some(file)) => {
            let folder = spec_path.parent().unwrap_or(Path::new("."));
            movingai(entry, folder, file, fail)
        }
        _ => Err(fail("give exactly one of `family` and `file`".into())),
    }
}

fn generated(
    entry: &MapSetFile,
    name: &str,
    fail: &dyn Fn(String) -> SpecError,
) -> Result<Vec<Instance>, SpecError> {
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
    let mut instances = Vec::new();
    for &[width, height] in sizes {
        for &seed in seeds {
            let grid = generate(family, width, height, seed).map_err(|e| fail(e.to_string()))?;
            let endpoints = far_endpoints(&grid).ok_or_else(|| {
                fail(format!(
                    "the {width}x{height} map of seed {seed} has no two free cells"
                ))
            })?;
            instances.push(Instance {
                instance: format!("{slug}-{width}x{height}-s{seed}"),
                family: label.clone(),
                grid,
                endpoints,
            });
        }
    }
    Ok(instances)
}

fn movingai(
    entry: &MapSetFile,
    folder: &Path,
    file: &Path,
    fail: &dyn Fn(String) -> SpecError,
) -> Result<Vec<Instance>, SpecError> {
    let map_path = folder.join(file);
    if entry.optional && !map_path.exists() {
        return Ok(Vec::new());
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
    let mut instances = Vec::new();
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
            instances.push(Instance {
                instance: format!("{stem}-b{bucket}-{i}"),
                // Buckets of one map share its size: the map, not "MovingAI", is the family.
                family: stem.clone(),
                grid: grid.clone(),
                endpoints: (s.start, s.goal),
            });
        }
    }
    Ok(instances)
}
