//! Writing a spec's outputs: its analysis turned into tables, figures and a recording, each
//! staged under its final relative path.

use std::path::PathBuf;

use crate::aggregate;
use crate::analysis::{Analysis, SpecOutcome, Spend, analyze};
use crate::figures::{self, Figure, animate_drives, render};
use crate::output::{OutputError, Staging};
use crate::recording;
use crate::runner::RunResult;
use crate::scaling::{self, SetOutcome};
use crate::spec::{FigureKind, Spec};
use crate::tables;

/// Options for [`produce`].
#[derive(Debug, Clone, Copy, Default)]
pub struct ProduceOptions {
    /// Also stream the recording to a viewer.
    pub live: Option<LiveViewer>,
}

/// A live viewer to stream to besides the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveViewer {
    /// One already running.
    Connect,
    /// Start one.
    Spawn,
}

/// Stages files and remembers their relative paths, in the order written.
struct Files<'a> {
    staging: &'a Staging,
    written: Vec<String>,
}

impl Files<'_> {
    fn stage(&mut self, relative: String) -> Result<PathBuf, OutputError> {
        let path = self.staging.file(&relative)?;
        self.written.push(relative);
        Ok(path)
    }

    /// Stages `figures/{stem}.png` and its `.svg` twin and draws `figure` into both.
    fn figure(&mut self, stem: &str, figure: &impl Figure) -> Result<(), OutputError> {
        let base = self.stage(format!("figures/{stem}.png"))?;
        self.stage(format!("figures/{stem}.svg"))?;
        render(figure, &base)
    }
}

/// Analyses `runs` of `spec` and writes its tables, figures and recording into `staging`.
///
/// The recording is written beside the tables and figures, in parallel: it needs only the
/// analysis, and on the specs that record (20 seeds of up to 20 000 episodes) it was over half
/// of their outputs on one thread (perf).
pub fn produce(
    spec: &Spec,
    runs: &[RunResult],
    staging: &Staging,
    options: ProduceOptions,
) -> Result<SpecOutcome, OutputError> {
    let analysis = analyze(spec, runs);
    let (tables_and_figures, recordings) = rayon::join(
        || tables_and_figures(spec, runs, &analysis, staging),
        || recordings(spec, runs, &analysis, staging, options),
    );
    let mut files = tables_and_figures?;
    files.extend(recordings?);
    Ok(SpecOutcome {
        spec: spec.clone(),
        analysis,
        files,
    })
}

/// Writes `spec`'s tables and figures; returns their relative paths in the order written.
fn tables_and_figures(
    spec: &Spec,
    runs: &[RunResult],
    analysis: &Analysis,
    staging: &Staging,
) -> Result<Vec<String>, OutputError> {
    let name = &spec.name;
    let labels = spec.labels();
    let optimal = spec.mdp.optimal_length();
    let mut files = Files {
        staging,
        written: Vec::new(),
    };
    tables::write_parquet(
        &mut tables::episodes_frame(runs)?,
        &files.stage(format!("tables/{name}_episodes.parquet"))?,
    )?;
    tables::write_parquet(
        &mut tables::evaluations_frame(runs, optimal)?,
        &files.stage(format!("tables/{name}_evaluations.parquet"))?,
    )?;
    tables::write_csv(
        &mut tables::runs_frame(runs, optimal)?,
        &files.stage(format!("tables/{name}_runs.csv"))?,
    )?;
    tables::write_csv(
        &mut tables::objectives_frame(&labels, &analysis.objectives)?,
        &files.stage(format!("tables/{name}_objectives.csv"))?,
    )?;
    let updates: Vec<u64> = spec
        .learners
        .iter()
        .map(|l| l.value_updates_per_step())
        .collect();
    tables::write_csv(
        &mut tables::timing_frame(runs, &updates)?,
        &files.stage(format!("tables/{name}_timing.csv"))?,
    )?;
    tables::write_csv(
        &mut tables::convergence_frame(&labels, &analysis.learners)?,
        &files.stage(format!("tables/{name}_convergence.csv"))?,
    )?;
    if !analysis.claims.is_empty() {
        tables::write_csv(
            &mut tables::claims_frame(&labels, &analysis.claims)?,
            &files.stage(format!("tables/{name}_claims.csv"))?,
        )?;
    }
    if !analysis.comparisons.is_empty() {
        tables::write_csv(
            &mut tables::comparisons_frame(&labels, &analysis.comparisons)?,
            &files.stage(format!("tables/{name}_comparisons.csv"))?,
        )?;
    }
    tables::write_csv(
        &mut tables::summary_frame(&tables::learner_rows(&labels, &analysis.learners))?,
        &files.stage(format!("tables/{name}_summary.csv"))?,
    )?;
    if !analysis.drives.is_empty() {
        tables::write_csv(
            &mut tables::drives_frame(&analysis.drives)?,
            &files.stage(format!("tables/{name}_drives.csv"))?,
        )?;
        tables::write_csv(
            &mut tables::summary_frame(&tables::drive_rows(&analysis.drive_summaries))?,
            &files.stage(format!("tables/{name}_drive_summary.csv"))?,
        )?;
    }
    // A map set's own figures are drawn once for the whole set, by `produce_set`.
    for &kind in spec.figures.iter().filter(|k| !k.per_set()) {
        let stem = format!("{name}_{}", kind.name());
        match kind {
            FigureKind::Steps => files.figure(&stem, &figures::steps_figure(spec, runs))?,
            FigureKind::Weights => {
                files.figure(&stem, &figures::weights_figure(spec, runs, analysis))?
            }
            FigureKind::Cost => files.figure(&stem, &figures::cost_figure(spec, runs))?,
            FigureKind::Path => files.figure(&stem, &figures::path_figure(spec, runs, analysis))?,
            FigureKind::Ablation => {
                files.figure(&stem, &figures::ablation_figure(spec, analysis))?
            }
            FigureKind::Values => files.figure(&stem, &figures::values_figure(spec, runs))?,
            FigureKind::Dynamic => {
                let figure = figures::drive_figure(spec, analysis);
                files.figure(&stem, &figure)?;
                // The same drives, step by step, as a GIF to share (README, slides).
                animate_drives(&figure, &files.stage(format!("figures/{name}_drive.gif"))?)?;
            }
            FigureKind::Scaling | FigureKind::Profiles | FigureKind::Depth => {
                unreachable!("filtered out above: drawn per set")
            }
        }
    }
    Ok(files.written)
}

/// Writes `spec`'s recording, if it records, and streams it to a live viewer if asked; returns
/// the recording's relative path.
fn recordings(
    spec: &Spec,
    runs: &[RunResult],
    analysis: &Analysis,
    staging: &Staging,
    options: ProduceOptions,
) -> Result<Vec<String>, OutputError> {
    let mut files = Files {
        staging,
        written: Vec::new(),
    };
    if spec.recording {
        let path = files.stage(format!("recordings/{}.rrd", spec.name))?;
        recording::record(spec, runs, analysis, recording::Sink::File(&path))?;
        match options.live {
            Some(LiveViewer::Connect) => {
                recording::record(spec, runs, analysis, recording::Sink::Connect)?
            }
            Some(LiveViewer::Spawn) => {
                recording::record(spec, runs, analysis, recording::Sink::Spawn)?
            }
            None => {}
        }
    }
    Ok(files.written)
}

/// Writes a map set's own outputs from its members' outcomes: the scaling table, the growth
/// exponents, their timing, and the `scaling` figure when asked for.
pub fn produce_set(members: &[SpecOutcome], staging: &Staging) -> Result<SetOutcome, OutputError> {
    let first = &members[0].spec;
    let name = first.file_name().to_string();
    let rows = scaling::scaling_rows(members);
    let exponents = scaling::growth_exponents(&rows);
    let mut files = Files {
        staging,
        written: Vec::new(),
    };
    tables::write_csv(
        &mut scaling::scaling_frame(&rows)?,
        &files.stage(format!("tables/{name}_scaling.csv"))?,
    )?;
    tables::write_csv(
        &mut scaling::exponents_frame(&exponents)?,
        &files.stage(format!("tables/{name}_exponents.csv"))?,
    )?;
    tables::write_csv(
        &mut scaling::scaling_timing_frame(&rows, members)?,
        &files.stage(format!("tables/{name}_scaling_timing.csv"))?,
    )?;
    let families: Vec<&str> = members
        .iter()
        .map(|m| m.spec.set.as_ref().map_or("", |s| s.family.as_str()))
        .collect();
    let aggregates = aggregate::set_aggregates(members, &families);
    tables::write_csv(
        &mut scaling::aggregates_frame(&aggregates.scores)?,
        &files.stage(format!("tables/{name}_aggregates.csv"))?,
    )?;
    tables::write_csv(
        &mut scaling::profiles_frame(&aggregates.scores)?,
        &files.stage(format!("tables/{name}_profiles.csv"))?,
    )?;
    tables::write_csv(
        &mut scaling::improvements_frame(&first.labels(), &aggregates.improvements)?,
        &files.stage(format!("tables/{name}_improvement.csv"))?,
    )?;
    tables::write_csv(
        &mut scaling::efficiency_frame(&aggregates.scores)?,
        &files.stage(format!("tables/{name}_efficiency.csv"))?,
    )?;
    if first.draws(FigureKind::Scaling) {
        files.figure(
            &format!("{name}_scaling"),
            &figures::scaling_figure(&first.title, &first.labels(), &rows),
        )?;
    }
    if rows.iter().any(|r| r.bay_depth.is_some()) {
        tables::write_csv(
            &mut scaling::depth_frame(&rows)?,
            &files.stage(format!("tables/{name}_depth.csv"))?,
        )?;
    }
    if first.draws(FigureKind::Depth) {
        files.figure(
            &format!("{name}_depth"),
            &figures::depth_figure(&first.title, &first.labels(), &rows),
        )?;
    }
    if first.draws(FigureKind::Profiles) {
        files.figure(
            &format!("{name}_profiles"),
            &figures::profiles_figure(&name, first.seeds.get(), &aggregates.scores),
        )?;
        files.figure(
            &format!("{name}_iqm"),
            &figures::iqm_figure(&name, &aggregates.scores),
        )?;
        // Against value updates only where some learner updates more than once per env step.
        let replays = first
            .learners
            .iter()
            .any(|l| l.value_updates_per_step() > 1);
        for spend in Spend::ALL {
            let suffix = match spend {
                Spend::EnvSteps => "",
                Spend::ValueUpdates if replays => "_updates",
                Spend::ValueUpdates => continue,
            };
            files.figure(
                &format!("{name}_efficiency{suffix}"),
                &figures::efficiency_figure(&name, first.seeds.get(), &aggregates.scores, spend),
            )?;
        }
        files.figure(
            &format!("{name}_improvement"),
            &figures::improvement_figure(
                &name,
                &first.labels(),
                &first
                    .learners
                    .iter()
                    .map(|l| l.oracle_guided())
                    .collect::<Vec<_>>(),
                &aggregates.improvements,
            ),
        )?;
    }
    let weights: f64 = members
        .iter()
        .map(|m| m.analysis.wall_seconds.iter().sum::<f64>())
        .sum();
    let steps_per_second = members
        .iter()
        .map(|m| m.analysis.steps_per_second * m.analysis.wall_seconds.iter().sum::<f64>())
        .sum::<f64>()
        / weights.max(1e-12);
    Ok(SetOutcome {
        name,
        title: first.title.clone(),
        rows,
        exponents,
        files: files.written,
        steps_per_second,
        aggregates,
    })
}
