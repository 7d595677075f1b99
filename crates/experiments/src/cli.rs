//! The `run` and `reproduce` subcommands (their flags and what they do).

use std::path::{Path, PathBuf};

use qpath_algorithms::Backend;

use crate::analysis::SpecOutcome;
use crate::external::{ExternalError, read_external};
use crate::output::{OutputError, Staging};
use crate::produce::{LiveViewer, ProduceOptions, produce, produce_set};
use crate::report;
use crate::runner::{RunResult, Shard, run_specs};
use crate::scaling::SetOutcome;
use crate::shards::{ShardError, read_manifests, read_results, spec_digest, write_shard};
use crate::spec::{Estimate, Spec, SpecError, estimate, gigabytes, load_specs, machine_memory};

/// Flags of `qpath run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The spec file (TOML).
    pub spec: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "reports")]
    pub out: PathBuf,
    /// Smoke-sized run: the spec's [quick] overrides.
    #[arg(long)]
    pub quick: bool,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, allow_negative_numbers = true, value_parser = threads)]
    pub threads: Option<std::num::NonZeroUsize>,
    /// Refuse to start a spec whose estimated peak memory exceeds this (16G, 512M, bytes;
    /// default: this machine's memory).
    #[arg(long, value_name = "SIZE", value_parser = crate::spec::parse_bytes)]
    pub max_memory: Option<u64>,
    /// Also stream the recording to a running Rerun viewer.
    #[arg(long, conflicts_with = "spawn")]
    pub connect: bool,
    /// Also stream the recording to a Rerun viewer started for it (needs `rerun` on PATH).
    #[arg(long)]
    pub spawn: bool,
    /// Run only slice I of N of the jobs (job j belongs to slice j mod N) and write its
    /// partial tables to OUT/shards/NAME/I-of-N; `qpath merge` combines the slices.
    #[arg(long, value_name = "I/N", conflicts_with_all = ["connect", "spawn"])]
    pub shard: Option<Shard>,
}

/// Flags of `qpath merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Shard folders, or folders to search for them (e.g. OUT/shards/NAME).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// The spec (default: the path recorded by the shards).
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "reports")]
    pub out: PathBuf,
}

/// Flags of `qpath reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Folder of spec files; every *.toml in it runs, in name order.
    #[arg(long, default_value = "experiments")]
    pub specs: PathBuf,
    /// Output folder; REPORT.md goes at its top.
    #[arg(long, default_value = "reports")]
    pub out: PathBuf,
    /// Smoke-sized run.
    #[arg(long)]
    pub quick: bool,
    /// Worker threads (default: all cores).
    #[arg(long, allow_negative_numbers = true, value_parser = threads)]
    pub threads: Option<std::num::NonZeroUsize>,
    /// Refuse to start a spec whose estimated peak memory exceeds this (16G, 512M, bytes;
    /// default: this machine's memory).
    #[arg(long, value_name = "SIZE", value_parser = crate::spec::parse_bytes)]
    pub max_memory: Option<u64>,
}

/// What `run` and `reproduce` can fail with.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// A spec is unusable.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// Shards that cannot be merged.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// An external learner's runs that do not fit the spec.
    #[error(transparent)]
    External(#[from] ExternalError),
    /// Something else about the arguments.
    #[error("{0}")]
    Usage(String),
}

/// The estimate of running `specs` on `threads` threads ([`estimate`]), or an error saying
/// what to lower when its peak exceeds `max_memory` (default: this machine's memory).
pub fn check_resources(
    path: &Path,
    specs: &[Spec],
    threads: usize,
    max_memory: Option<u64>,
) -> Result<Estimate, CliError> {
    let estimate = estimate(specs, threads);
    let (limit, whose) = match max_memory {
        Some(limit) => (Some(limit), "--max-memory"),
        None => (machine_memory(), "this machine's memory"),
    };
    if let Some(limit) = limit
        && estimate.peak_bytes > limit
    {
        return Err(CliError::Usage(format!(
            "{}: needs about {} at its peak ({} for the exact solve of {} objective(s) at once, {} \
             for the maps, {} for training), more than the {} of {whose}; lower the map size, the \
             distinct objectives (learners of one reading share one) or --threads, or raise \
             --max-memory",
            path.display(),
            gigabytes(estimate.peak_bytes),
            gigabytes(estimate.solve_bytes),
            estimate.objectives_at_once,
            gigabytes(estimate.map_bytes),
            gigabytes(estimate.training_bytes),
            gigabytes(limit),
        )));
    }
    Ok(estimate)
}

/// `--threads`: a whole number of at least 1, said so (clap's own message for `-2` would be
/// "invalid digit").
fn threads(text: &str) -> Result<std::num::NonZeroUsize, String> {
    text.trim()
        .parse()
        .map_err(|_| format!("expected a whole number of threads from 1 up, found {text:?}"))
}

fn pool(threads: Option<std::num::NonZeroUsize>) -> Result<rayon::ThreadPool, CliError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.map_or(0, |t| t.get()))
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start worker threads: {e}")))
}

/// The name a spec file's outputs stage under: the spec's, or its map set's.
fn file_name(specs: &[Spec]) -> &str {
    specs[0].file_name()
}

/// What one spec file produced.
struct FileOutcome {
    files: Vec<String>,
    outcomes: Vec<SpecOutcome>,
    set: Option<SetOutcome>,
}

/// Writes the outputs of a spec file's specs from their runs; a map set also gets its own.
///
/// The specs of a map set are written as many at a time as the pool has threads: their analyses
/// (the exact objectives, the statistics) and files are independent, and one at a time they left
/// a core idle for most of a set's outputs. `runs` is read only as far as the specs being written,
/// so a merge holds as many specs' runs in memory as there are threads, not the whole set's.
fn produce_file(
    specs: &[Spec],
    mut runs: impl Iterator<Item = Result<Vec<RunResult>, CliError>>,
    staging: &Staging,
    options: ProduceOptions,
) -> Result<FileOutcome, CliError> {
    use rayon::prelude::*;
    let mut files = Vec::new();
    let mut outcomes = Vec::new();
    // A live viewer gets the specs' recordings one at a time: two at once could each start one.
    let at_a_time = match options.live {
        Some(_) => 1,
        None => rayon::current_num_threads(),
    };
    for batch in specs.chunks(at_a_time) {
        let batch_runs = runs
            .by_ref()
            .take(batch.len())
            .collect::<Result<Vec<_>, _>>()?;
        let produced: Vec<Result<SpecOutcome, _>> = batch
            .par_iter()
            .zip(&batch_runs)
            .map(|(spec, runs)| produce(spec, runs, staging, options))
            .collect();
        // The first failing spec in file order, whichever failed first in time.
        for outcome in produced {
            let outcome = outcome?;
            files.extend(outcome.files.iter().cloned());
            outcomes.push(outcome);
        }
    }
    let set = match specs[0].set {
        Some(_) => {
            let set = produce_set(&outcomes, staging)?;
            files.extend(set.files.iter().cloned());
            Some(set)
        }
        None => None,
    };
    Ok(FileOutcome {
        files,
        outcomes,
        set,
    })
}

/// The runs of every spec of a file (`shard` of each), the specs' jobs in one pool at once: a
/// map set's maps then share the cores instead of each map waiting for its slowest job.
///
/// External learners' runs are read and checked first, so that a bad runs file fails before
/// anything trains; they join the trained runs in job order (learner, then seed). A sharded run
/// trains the built-in learners' slice only: the merge reads the external runs.
fn run_file(
    pool: &rayon::ThreadPool,
    specs: &[Spec],
    shard: Shard,
    backend: Backend,
) -> Result<Vec<Vec<RunResult>>, CliError> {
    let external = if shard == Shard::ALL {
        read_external(specs)?
    } else {
        specs.iter().map(|_| Vec::new()).collect()
    };
    let recording: Vec<bool> = specs.iter().map(|spec| spec.recording).collect();
    let trained = pool.install(|| run_specs(specs, shard, &recording, backend));
    Ok(trained
        .into_iter()
        .zip(external)
        .map(|(runs, external)| with_external(runs, external))
        .collect())
}

/// A spec's trained (or merged) runs with its external learners' runs, in job order: learner,
/// then seed.
fn with_external(mut runs: Vec<RunResult>, external: Vec<RunResult>) -> Vec<RunResult> {
    runs.extend(external);
    runs.sort_by_key(|r| (r.algorithm_index, r.seed_index));
    runs
}

/// Runs one spec file (one spec, or every map of a map set) into `args.out`, executed by
/// `backend` (which changes no result, only the speed).
pub fn run(args: &RunArgs, backend: Backend) -> Result<(), CliError> {
    let specs = load_specs(&args.spec, args.quick)?;
    if specs.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: none of the optional maps of this set exists",
            args.spec.display()
        )));
    }
    let live = match (args.connect, args.spawn) {
        (true, _) => Some(LiveViewer::Connect),
        (_, true) => Some(LiveViewer::Spawn),
        _ => None,
    };
    let pool = pool(args.threads)?;
    check_resources(
        &args.spec,
        &specs,
        pool.current_num_threads(),
        args.max_memory,
    )?;
    let commit = report::describe_commit();
    #[expect(clippy::disallowed_methods, reason = "the report's elapsed-time line")]
    let started = std::time::Instant::now();
    let elapsed = || started.elapsed().as_secs_f64();
    // Shards of one sweep may run at once into the same folder: each stages on its own.
    let stage_name = match args.shard {
        Some(shard) => format!("{}-{}-of-{}", file_name(&specs), shard.index, shard.count),
        None => file_name(&specs).to_string(),
    };
    let staging = Staging::new(&args.out, &stage_name)?;
    let runs = run_file(&pool, &specs, args.shard.unwrap_or(Shard::ALL), backend)?;
    let files = match args.shard {
        Some(shard) => {
            let mut files = Vec::new();
            for (spec, runs) in specs.iter().zip(&runs) {
                files.extend(write_shard(spec, args.quick, shard, runs, &staging)?);
            }
            files
        }
        None => {
            let runs = runs.into_iter().map(Ok);
            let outcome =
                pool.install(|| produce_file(&specs, runs, &staging, ProduceOptions { live }))?;
            let info = report::RunInfo {
                spec: Some(args.spec.display().to_string()),
                commit,
                quick: args.quick,
                elapsed_s: Some(elapsed()),
                threads: pool.current_num_threads(),
            };
            stage_report(&specs, outcome, &info, &staging)?
        }
    };
    staging.commit()?;
    report_written(&args.out, &files);
    Ok(())
}

fn report_written(out: &Path, files: &[String]) {
    for file in files {
        eprintln!("wrote {}", out.join(file).display());
    }
}

/// Combines complete sets of shards of one spec file into the outputs `run` writes unsharded.
pub fn merge(args: &MergeArgs) -> Result<(), CliError> {
    let groups = read_manifests(&args.shards)?;
    let first = &groups[0].0;
    let spec_path = args.spec.clone().unwrap_or(first.spec_path.clone());
    let all = load_specs(&spec_path, first.quick)?;
    // Every spec of the file needs its shards, and every shard its spec, unchanged.
    let mut specs = Vec::new();
    for spec in all {
        let Some((manifest, _)) = groups.iter().find(|(m, _)| m.spec == spec.name) else {
            return Err(CliError::Usage(format!(
                "{}: no shards of {} among the folders given",
                spec_path.display(),
                spec.name
            )));
        };
        if spec_digest(&spec) != manifest.digest {
            return Err(CliError::Usage(format!(
                "{}: the spec or its map changed since the shards were run (digest {} vs {})",
                spec_path.display(),
                &spec_digest(&spec)[..12],
                &manifest.digest[..12.min(manifest.digest.len())]
            )));
        }
        specs.push(spec);
    }
    if let Some((stray, _)) = groups
        .iter()
        .find(|(m, _)| !specs.iter().any(|s| s.name == m.spec))
    {
        return Err(CliError::Usage(format!(
            "{}: has no spec {} (shards of another version of the file?)",
            spec_path.display(),
            stray.spec
        )));
    }
    let staging = Staging::new(&args.out, file_name(&specs))?;
    // The shards hold the built-in learners' runs; external learners' come from their folders.
    let external = read_external(&specs)?;
    let runs = specs.iter().zip(external).map(|(spec, external)| {
        let (_, folders) = groups
            .iter()
            .find(|(m, _)| m.spec == spec.name)
            .expect("checked above");
        Ok(with_external(read_results(spec, folders)?, external))
    });
    let pool = pool(None)?;
    let commit = report::describe_commit();
    let outcome =
        pool.install(|| produce_file(&specs, runs, &staging, ProduceOptions::default()))?;
    let info = report::RunInfo {
        spec: Some(spec_path.display().to_string()),
        commit,
        quick: first.quick,
        // The runs' time is the shards'; the merge's own is not the spec's.
        elapsed_s: None,
        threads: pool.current_num_threads(),
    };
    let files = stage_report(&specs, outcome, &info, &staging)?;
    staging.commit()?;
    report_written(&args.out, &files);
    Ok(())
}

/// Stages the report of one spec file's outcome as `NAME.md` (the renderer of `REPORT.md`, the
/// spec file's sections alone) and returns every staged output.
fn stage_report(
    specs: &[Spec],
    outcome: FileOutcome,
    info: &report::RunInfo,
    staging: &Staging,
) -> Result<Vec<String>, CliError> {
    let (mut outcomes, mut sets) = (Vec::new(), Vec::new());
    match outcome.set {
        Some(set) => sets.push((set, outcome.outcomes)),
        None => outcomes.extend(outcome.outcomes),
    }
    let text = report::render(&outcomes, &sets, info);
    let relative = format!("{}.md", file_name(specs));
    let file = staging.file(&relative)?;
    std::fs::write(&file, text).map_err(crate::output::io_at(&file))?;
    let mut files = outcome.files;
    files.push(relative);
    Ok(files)
}

/// The spec files of a folder, in name order.
pub fn spec_files(folder: &Path) -> Result<Vec<PathBuf>, CliError> {
    let entries = std::fs::read_dir(folder)
        .map_err(|e| CliError::Usage(format!("{}: {e}", folder.display())))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no *.toml spec files",
            folder.display()
        )));
    }
    Ok(files)
}

/// Runs every spec and rewrites the output folder and its REPORT.md. All specs are validated
/// before any runs, and all outputs are staged and moved into place only once every spec
/// succeeded, so a failure leaves the previous reports untouched.
pub fn reproduce(args: &ReproduceArgs, backend: Backend) -> Result<(), CliError> {
    let mut files = Vec::new();
    for path in spec_files(&args.specs)? {
        let specs = load_specs(&path, args.quick)?;
        if specs.is_empty() {
            eprintln!(
                "skipping {}: none of its optional maps exists",
                path.display()
            );
        } else {
            files.push(specs);
        }
    }
    let pool = pool(args.threads)?;
    // Every spec file's needs, checked before any trains.
    for specs in &files {
        check_resources(
            &specs[0].path,
            specs,
            pool.current_num_threads(),
            args.max_memory,
        )?;
    }
    let commit = report::describe_commit();
    #[expect(clippy::disallowed_methods, reason = "the report's elapsed-time line")]
    let started = std::time::Instant::now();
    let mut staged: Vec<(Staging, FileOutcome)> = Vec::new();
    // Where the time goes, per spec file: training (and the per-episode greedy checks), and
    // everything after it (analysis, exact objectives, tables, figures, recordings). One file's
    // outputs are not overlapped with the next file's training: that won nothing measurable in
    // a full run (docs/performance.md, "Tried and not kept"), and the stages' threads then steal
    // each other's work, so that these two columns stop saying where the time went.
    let mut timing = String::from("spec_file,training_s,outputs_s\n");
    for specs in &files {
        let staging = Staging::new(&args.out, file_name(specs))?;
        #[expect(clippy::disallowed_methods, reason = "reproduce_timing.csv only")]
        let file_started = std::time::Instant::now();
        let runs = run_file(&pool, specs, Shard::ALL, backend)?;
        let training_s = file_started.elapsed().as_secs_f64();
        let runs = runs.into_iter().map(Ok);
        let outcome =
            pool.install(|| produce_file(specs, runs, &staging, ProduceOptions::default()))?;
        let outputs_s = file_started.elapsed().as_secs_f64() - training_s;
        let name = file_name(specs);
        eprintln!("{name}: {training_s:.1} s training, {outputs_s:.1} s outputs");
        timing.push_str(&format!("{name},{training_s:.2},{outputs_s:.2}\n"));
        staged.push((staging, outcome));
    }
    let elapsed_s = started.elapsed().as_secs_f64();
    let mut outcomes = Vec::new();
    let mut sets = Vec::new();
    for (staging, outcome) in staged {
        staging.commit()?;
        // A set's members are reported through the set, not one section per map.
        match outcome.set {
            Some(set) => sets.push((set, outcome.outcomes)),
            None => outcomes.extend(outcome.outcomes),
        }
    }
    let text = report::render(
        &outcomes,
        &sets,
        &report::RunInfo {
            spec: None,
            commit,
            quick: args.quick,
            elapsed_s: Some(elapsed_s),
            threads: pool.current_num_threads(),
        },
    );
    // reproduce's own files are published as the specs' are: all or nothing.
    let staging = Staging::new(&args.out, "reproduce")?;
    for (relative, contents) in [
        ("tables/reproduce_timing.csv", timing.as_bytes()),
        ("REPORT.md", text.as_bytes()),
    ] {
        let file = staging.file(relative)?;
        std::fs::write(&file, contents).map_err(crate::output::io_at(&file))?;
    }
    staging.commit()?;
    let path = args.out.join("REPORT.md");
    eprintln!(
        "wrote {} ({} spec files, {:.0} s)",
        path.display(),
        files.len(),
        elapsed_s
    );
    Ok(())
}
