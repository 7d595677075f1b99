//! Map sets: a spec's `[[maps]]` expanded into one map (and start, goal) per member.

use std::path::Path;

use qpath_environments::{
    Bay, Cell, Family, Grid, far_endpoints, generate, load_map, load_scenarios, with_bay,
    workshop_endpoints,
};

use super::SpecError;
use super::file::{BayFile, MapSetFile};

/// One map of a map-set spec. Each map runs as its own spec, named `SET-INSTANCE`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetMember {
    /// The set spec's name.
    pub set: String,
    /// This map's label, e.g. `warehouse-64x64-s0` or `arena-b12-0`.
    pub instance: String,
    /// The family (`random-0.2`, `maze`, ...) or, for a MovingAI map or a bay series, the
    /// map's name.
    pub family: String,
    /// The depth of the bay added to the map, in a bay series.
    pub bay_depth: Option<usize>,
}

/// One map of a set: its label, its family, the map and its (start, goal).
pub(super) struct Instance {
    pub(super) instance: String,
    pub(super) family: String,
    pub(super) bay_depth: Option<usize>,
    pub(super) grid: Grid,
    pub(super) endpoints: (Cell, Cell),
}

/// The maps of one `[[maps]]` entry, in order; `fail` turns a message into the entry's error.
pub(super) fn expand_maps(
    spec_path: &Path,
    entry: &MapSetFile,
    fail: &dyn Fn(String) -> SpecError,
) -> Result<Vec<Instance>, SpecError> {
    if entry.bay.is_none() && (entry.start.is_some() || entry.goal.is_some()) {
        return Err(fail(
            "`start` and `goal` belong to a bay series: add `bay = { from, to, depths }`".into(),
        ));
    }
    // A key of another kind of entry would be silently ignored: it is an error instead.
    let given = [
        ("density", entry.density.is_some()),
        ("sizes", entry.sizes.is_some()),
        ("map_seeds", entry.map_seeds.is_some()),
        ("scen", entry.scen.is_some()),
        ("buckets", entry.buckets.is_some()),
        ("per_bucket", entry.per_bucket.is_some()),
        ("optional", entry.optional),
    ];
    let (kind, takes, keys): (&str, &[&str], &str) = match (&entry.family, &entry.file, &entry.bay)
    {
        (Some(_), None, None) => (
            "a generated `family`",
            &["density", "sizes", "map_seeds"],
            "`family`, `density`, `sizes`, `map_seeds`",
        ),
        (None, Some(_), None) => (
            "a MovingAI `file`",
            &["scen", "buckets", "per_bucket", "optional"],
            "`file`, `scen`, `buckets`, `per_bucket`, `optional`",
        ),
        (None, Some(_), Some(_)) => ("a bay series", &[], "`file`, `start`, `goal`, `bay`"),
        _ => ("", &[], ""),
    };
    if !kind.is_empty()
        && let Some((key, _)) = given.iter().find(|(key, set)| *set && !takes.contains(key))
    {
        return Err(fail(format!(
            "`{key}` does not apply to {kind}, which takes {keys}"
        )));
    }
    match (&entry.family, &entry.file) {
        (Some(_), None) if entry.bay.is_some() => Err(fail(
            "a bay series takes a map `file`, not a `family`".into(),
        )),
        (Some(name), None) => generated(entry, name, fail),
        (None, Some(file)) => {
            let folder = spec_path.parent().unwrap_or(Path::new("."));
            match &entry.bay {
                Some(bay) => bay_series(entry, bay, folder, file, fail),
                None => movingai(entry, folder, file, fail),
            }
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
            // A workshop's generator places its start and goal on opposite sides; the other
            // families take the two farthest cells of the largest component.
            let endpoints = workshop_endpoints(family, width, height, seed)
                .or_else(|| far_endpoints(&grid))
                .ok_or_else(|| {
                    fail(format!(
                        "the {width}x{height} map of seed {seed} has no two free cells"
                    ))
                })?;
            instances.push(Instance {
                instance: format!("{slug}-{width}x{height}-s{seed}"),
                family: label.clone(),
                bay_depth: None,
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
                bay_depth: None,
                grid: grid.clone(),
                endpoints: (s.start, s.goal),
            });
        }
    }
    Ok(instances)
}

/// One map per depth of `bay` on `file`, from the entry's start and goal (the bay opens toward
/// the start). Named `STEM-bayD`; the map's name is the family, so the depths pool.
fn bay_series(
    entry: &MapSetFile,
    bay: &BayFile,
    folder: &Path,
    file: &Path,
    fail: &dyn Fn(String) -> SpecError,
) -> Result<Vec<Instance>, SpecError> {
    let grid = load_map(&folder.join(file)).map_err(|e| fail(e.to_string()))?;
    let cell = |[x, y]: [usize; 2]| Cell::new(x, y);
    let (Some(start), Some(goal)) = (entry.start.map(cell), entry.goal.map(cell)) else {
        return Err(fail("a bay series needs `start` and `goal`".into()));
    };
    if bay.depths.is_empty() {
        return Err(fail("`bay.depths` is empty: give at least one".into()));
    }
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let shape = Bay {
        from: cell(bay.from),
        to: cell(bay.to),
        toward: start,
    };
    bay.depths
        .iter()
        .map(|&depth| {
            Ok(Instance {
                instance: format!("{stem}-bay{depth}"),
                family: stem.clone(),
                bay_depth: Some(depth),
                grid: with_bay(&grid, shape, depth).map_err(|e| fail(e.to_string()))?,
                endpoints: (start, goal),
            })
        })
        .collect()
}
