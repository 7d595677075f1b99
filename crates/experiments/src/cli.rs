//! The `run` and `reproduce` subcommands (their flags and what they do).

use std::path::{Path, PathBuf};

use crate::output::{Staging, write_atomic};
use crate::shards::{ShardError, read_manifests, read_results, spec_digest, write_shard};
use crate::{
    LiveViewer, OutputError, ProduceOptions, Shard, SpecError, SpecOutcome, load_spec, produce,
    report, run_spec,
};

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
    #[arg(long)]
    pub threads: Option<usize>,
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
    #[arg(long)]
    pub threads: Option<usize>,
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
    /// Something else about the arguments.
    #[error("{0}")]
    Usage(String),
}

fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool, CliError> {
    if threads == Some(0) {
        return Err(CliError::Usage("--threads must be positive".into()));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start worker threads: {e}")))
}

/// Runs one spec into `args.out`.
pub fn run(args: &RunArgs) -> Result<(), CliError> {
    let spec = load_spec(&args.spec, args.quick)?;
    let live = match (args.connect, args.spawn) {
        (true, _) => Some(LiveViewer::Connect),
        (_, true) => Some(LiveViewer::Spawn),
        _ => None,
    };
    let pool = pool(args.threads)?;
    let mut staging = Staging::new(&args.out, &spec.file.name)?;
    let shard = args.shard.unwrap_or(Shard::ALL);
    let runs = pool.install(|| run_spec(&spec, shard, spec.file.outputs.recording));
    let files = match args.shard {
        Some(shard) => write_shard(&spec, args.quick, shard, &runs, &mut staging)?,
        None => produce(&spec, &runs, &mut staging, ProduceOptions { live })?.files,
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

/// Combines a complete set of shards of one spec into the outputs `run` writes unsharded.
pub fn merge(args: &MergeArgs) -> Result<(), CliError> {
    let (manifest, folders) = read_manifests(&args.shards)?;
    let spec_path = args.spec.clone().unwrap_or(manifest.spec_path.clone());
    let spec = load_spec(&spec_path, manifest.quick)?;
    if spec_digest(&spec) != manifest.digest {
        return Err(CliError::Usage(format!(
            "{}: the spec or its map changed since the shards were run (digest {} vs {})",
            spec_path.display(),
            &spec_digest(&spec)[..12],
            &manifest.digest[..12.min(manifest.digest.len())]
        )));
    }
    let runs = read_results(&spec, &folders)?;
    let mut staging = Staging::new(&args.out, &spec.file.name)?;
    let outcome = produce(&spec, &runs, &mut staging, ProduceOptions::default())?;
    staging.commit()?;
    report_written(&args.out, &outcome.files);
    Ok(())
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
pub fn reproduce(args: &ReproduceArgs) -> Result<(), CliError> {
    let specs = spec_files(&args.specs)?
        .iter()
        .map(|path| load_spec(path, args.quick))
        .collect::<Result<Vec<_>, _>>()?;
    let pool = pool(args.threads)?;
    let started = std::time::Instant::now();
    let mut staged: Vec<(Staging, SpecOutcome)> = Vec::new();
    for spec in &specs {
        let mut staging = Staging::new(&args.out, &spec.file.name)?;
        let runs = pool.install(|| run_spec(spec, Shard::ALL, spec.file.outputs.recording));
        let outcome = produce(spec, &runs, &mut staging, ProduceOptions::default())?;
        staged.push((staging, outcome));
    }
    let elapsed_s = started.elapsed().as_secs_f64();
    let mut outcomes = Vec::new();
    for (staging, outcome) in staged {
        staging.commit()?;
        outcomes.push(outcome);
    }
    let text = report::render(
        &outcomes,
        &report::RunInfo::collect(args.quick, elapsed_s, pool.current_num_threads()),
    );
    let path = args.out.join("REPORT.md");
    write_atomic(&path, text.as_bytes())?;
    eprintln!(
        "wrote {} ({} specs, {:.0} s)",
        path.display(),
        outcomes.len(),
        elapsed_s
    );
    Ok(())
}
