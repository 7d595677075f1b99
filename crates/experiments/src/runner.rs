//! Runs a spec's jobs — every (algorithm, seed) pair — in parallel, deterministically.

use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use qpath_algorithms::{
    Backend, EpisodeStats, Execution, GreedyEvaluations, Observer, Policy, Trained, execute,
    greedy_path, kernel_lanes, policy_moves, train_in, train_lanes_on,
};
use qpath_environments::{DynamicMdp, Mdp};
use rayon::prelude::*;

use crate::seeds::run_seed;
use crate::spec::Spec;

/// The state of a learner at one recorded episode (seed 0 only).
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// 0-based episode index.
    pub episode: usize,
    /// max_a Q(s, a) per state (NaN on blocked cells).
    pub values: Vec<f32>,
    /// Visits per state over all episodes so far.
    pub visits: Vec<u32>,
    /// The states of this training episode.
    pub trajectory: Vec<usize>,
}

/// Everything one (algorithm, seed) run produced.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Index of the algorithm in the spec.
    pub algorithm_index: usize,
    /// Its label.
    pub label: String,
    /// 0-based seed index.
    pub seed_index: usize,
    /// The derived RNG seed.
    pub seed: u64,
    /// One entry per episode.
    pub episodes: Vec<EpisodeStats>,
    /// `(episodes done, greedy length)` every `eval_every` episodes.
    pub evaluations: Vec<(usize, Option<f64>)>,
    /// The final greedy path's states.
    pub final_path: Vec<usize>,
    /// Its length, `None` if it fails.
    pub final_length: Option<f64>,
    /// Episodes after which the greedy path was within tolerance of optimal and stayed so through
    /// the last episode (checked after every episode, whatever `eval_every`).
    pub converged_episode: Option<usize>,
    /// Environment steps over the run.
    pub env_steps: u64,
    /// Wall time of the run; not deterministic, so kept out of the compared tables.
    pub wall_s: f64,
    /// Recorded snapshots (seed 0 with a recording only).
    pub snapshots: Vec<Snapshot>,
    /// The trained greedy policy driven among the movers (dynamic specs only).
    pub drive: Option<Execution>,
}

impl RunResult {
    /// Env steps over the episodes before the run converged; `None` if it did not.
    pub fn env_steps_to_convergence(&self) -> Option<f64> {
        self.converged_episode.map(|e| {
            self.episodes[..e.min(self.episodes.len())]
                .iter()
                .map(|s| s.steps as f64)
                .sum()
        })
    }
}

/// What a run keeps of its episodes: their stats, the greedy evaluations and (seed 0 of a
/// recorded spec) the snapshots.
struct Collector<'a> {
    mdp: &'a Mdp,
    evaluations: GreedyEvaluations<'a>,
    record_every: Option<usize>,
    episodes: Vec<EpisodeStats>,
    snapshots: Vec<Snapshot>,
}

impl Collector<'_> {
    fn records(&self, episode: usize) -> bool {
        self.record_every
            .is_some_and(|every| (episode + 1).is_multiple_of(every) || episode == 0)
    }
}

impl Observer for Collector<'_> {
    fn wants_path(&mut self, episode: usize) -> bool {
        self.records(episode)
    }

    /// Only the snapshots of a recording read them.
    fn wants_visits(&self) -> bool {
        self.record_every.is_some()
    }

    fn on_episode(
        &mut self,
        episode: usize,
        stats: &EpisodeStats,
        path: &[usize],
        visits: &[u32],
        policy: &dyn Policy,
    ) {
        self.episodes.push(*stats);
        self.evaluations
            .on_episode(episode, stats, path, visits, policy);
        if self.records(episode) {
            let grid = self.mdp.grid();
            let values = (0..self.mdp.n_states())
                .map(|s| {
                    if grid.is_free(grid.cell(s)) {
                        (0..self.mdp.n_actions())
                            .map(|a| policy.q(s, a))
                            .fold(f64::NEG_INFINITY, f64::max) as f32
                    } else {
                        f32::NAN
                    }
                })
                .collect();
            self.snapshots.push(Snapshot {
                episode,
                values,
                visits: visits.to_vec(),
                trajectory: path.to_vec(),
            });
        }
    }
}

/// Which slice of a spec's jobs to run: job `j` belongs to shard `j % count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// The whole spec.
    pub const ALL: Shard = Shard { index: 0, count: 1 };
}

/// Runs of one learner trained together on one core ([`train_lanes`]) in the scalar loop: on
/// random-32-32-20, 4 lanes of Q-learning step 1.65× as fast as the bare loop, 8 scalar lanes no
/// faster (README, speed).
const LANES: usize = 4;

/// Above this size of one Q table, lanes only for [`lanes_pay_on_large_tables`].
const LANE_TABLE_BYTES: usize = 64 * 1024;

/// Runs the spec's jobs of `shard` in parallel (rayon) and returns them in job order
/// (algorithm-major, then seed), so the result does not depend on the thread count.
/// `recording` keeps snapshots of seed 0 for the Rerun recording.
pub fn run_spec(spec: &Spec, shard: Shard, recording: bool, backend: Backend) -> Vec<RunResult> {
    run_specs(std::slice::from_ref(spec), shard, &[recording], backend)
        .pop()
        .expect("one spec, one list of runs")
}

/// One run of a spec file: its spec, learner and seed, by index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct RunId {
    spec: usize,
    learner: usize,
    seed: usize,
}

/// [`run_spec`] for every spec of a file (a map set's maps), their jobs in one pool at once, so
/// that the maps share the cores instead of each waiting for its slowest job; `recording[i]`
/// for `specs[i]`. Returns each spec's runs, in its job order.
///
/// Consecutive seeds of one learner are trained as lanes of one job, up to [`LANES`] at a time
/// (for the learners a vector kernel steps, as many as it has lanes, [`kernel_lanes`]: eight
/// with AVX-512, four with AVX2; with seed 0 alone when it is recorded, as a recorded lane
/// stays in the scalar loop); a lane's run is bit for bit the run
/// it would be alone, so neither the lanes nor the shards change a result. Learners that train
/// among movers run one seed per job, and so do the others on maps whose Q table exceeds
/// [`LANE_TABLE_BYTES`], but for [`lanes_pay_on_large_tables`]. The kernel's seeds that a map
/// leaves over after its full kernels (two of a set's ten) fill kernels together with the same
/// learner's on the file's other maps ([`train_lanes_on`]): in two scalar lanes they cost
/// 26–61 ns per env step against the AVX-512 kernel's 10–21, a third of those learners' time in
/// the scaling set. Largest maps first: a kernel with a lane whose run has ended falls back to the
/// scalar loop, and the largest maps' runs are the longest (the stalled ones, at their whole
/// budget), so they fill kernels together.
pub fn run_specs(
    specs: &[Spec],
    shard: Shard,
    recording: &[bool],
    backend: Backend,
) -> Vec<Vec<RunResult>> {
    let mut jobs: Vec<Vec<RunId>> = Vec::new();
    // Per learner index, the kernel jobs short of the kernel's lanes, to be packed across specs.
    let mut short: Vec<Vec<Vec<RunId>>> = Vec::new();
    for (spec_index, spec) in specs.iter().enumerate() {
        // External learners' runs are read from their folder ([`crate::external`]), not trained.
        let runs: Vec<RunId> = (0..spec.learners.len())
            .filter(|&learner| spec.learners[learner].algorithm().is_some())
            .flat_map(|learner| {
                (0..spec.seeds.get()).map(move |seed| RunId {
                    spec: spec_index,
                    learner,
                    seed,
                })
            })
            .enumerate()
            .filter(|(j, _)| j % shard.count == shard.index)
            .map(|(_, run)| run)
            .collect();
        for group in runs.chunk_by(|a, b| a.learner == b.learner) {
            let learner = &spec.learners[group[0].learner];
            let algorithm = learner
                .algorithm()
                .expect("only built-in learners have jobs");
            let table_bytes = spec.mdp.n_states() * spec.mdp.n_actions() * 8;
            let kernel = kernel_lanes(algorithm, &spec.mdp, backend);
            let lanes = if (spec.dynamic.is_some() && learner.online)
                || (table_bytes > LANE_TABLE_BYTES && !algorithm.lanes_pay_on_large_tables())
            {
                1
            } else {
                kernel.unwrap_or(LANES)
            };
            let in_kernel = kernel == Some(lanes);
            let recorded = usize::from(recording[spec_index] && in_kernel && group[0].seed == 0);
            let (alone, rest) = group.split_at(recorded);
            if !alone.is_empty() {
                jobs.push(alone.to_vec());
            }
            for chunk in rest.chunks(lanes) {
                let packable = in_kernel
                    && chunk.len() < lanes
                    && specs.iter().all(|other| {
                        other.learners.len() == spec.learners.len()
                            && other.learners[chunk[0].learner].algorithm() == Some(algorithm)
                            && other.episodes == spec.episodes
                    });
                if packable {
                    if short.len() <= chunk[0].learner {
                        short.resize(chunk[0].learner + 1, Vec::new());
                    }
                    short[chunk[0].learner].push(chunk.to_vec());
                } else {
                    jobs.push(chunk.to_vec());
                }
            }
        }
    }
    for mut chunks in short {
        chunks.sort_by_key(|chunk| std::cmp::Reverse(specs[chunk[0].spec].mdp.n_states()));
        let runs: Vec<RunId> = chunks.concat();
        let Some(run) = runs.first() else {
            continue;
        };
        let spec = &specs[run.spec];
        let algorithm = spec.learners[run.learner]
            .algorithm()
            .expect("only built-in learners have jobs");
        let width =
            kernel_lanes(algorithm, &spec.mdp, backend).expect("only a kernel's jobs are packed");
        jobs.extend(runs.chunks(width).map(<[RunId]>::to_vec));
    }
    let total = jobs.iter().map(Vec::len).sum::<usize>();
    let progress = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
    progress.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} runs {elapsed}")
            .expect("static template")
            .progress_chars("=> "),
    );
    progress.set_prefix(specs.first().map_or("", Spec::file_name).to_string());
    let results: Vec<Vec<(RunId, RunResult)>> = jobs
        .par_iter()
        .map(|job| {
            let results = run_job(specs, job, recording, backend);
            progress.inc(job.len() as u64);
            results
        })
        .collect();
    progress.finish_and_clear();
    let mut by_spec: Vec<Vec<(RunId, RunResult)>> = specs.iter().map(|_| Vec::new()).collect();
    for (id, result) in results.into_iter().flatten() {
        by_spec[id.spec].push((id, result));
    }
    by_spec
        .into_iter()
        .map(|mut runs| {
            runs.sort_by_key(|(id, _)| (id.learner, id.seed));
            runs.into_iter().map(|(_, result)| result).collect()
        })
        .collect()
}

/// Trains the runs of `job` (one learner, as lanes on static MDPs) and evaluates each.
fn run_job(
    specs: &[Spec],
    job: &[RunId],
    recording: &[bool],
    backend: Backend,
) -> Vec<(RunId, RunResult)> {
    let first = &specs[job[0].spec];
    let learner = &first.learners[job[0].learner];
    let algorithm = learner
        .algorithm()
        .expect("only built-in learners have jobs");
    let episodes = first.episodes.get();
    let seeds: Vec<u64> = job
        .iter()
        .map(|id| run_seed(specs[id.spec].seed, id.seed))
        .collect();
    let mut collectors: Vec<Collector> = job
        .iter()
        .map(|id| {
            let spec = &specs[id.spec];
            Collector {
                mdp: &spec.mdp,
                evaluations: GreedyEvaluations::new(
                    &spec.mdp,
                    spec.eval_every,
                    spec.convergence_tolerance,
                ),
                record_every: (recording[id.spec] && id.seed == 0).then(|| spec.record_every.get()),
                episodes: Vec::with_capacity(episodes),
                snapshots: Vec::new(),
            }
        })
        .collect();
    #[expect(
        clippy::disallowed_methods,
        reason = "wall_s of a run: *_timing tables only"
    )]
    let started = Instant::now();
    let trained: Vec<Trained> = match &first.dynamic {
        Some(dynamic) if learner.online => seeds
            .iter()
            .zip(&mut collectors)
            .map(|(&seed, collector)| {
                train_in(
                    &mut DynamicMdp::new(&first.mdp, &dynamic.movers, seed),
                    algorithm,
                    episodes,
                    seed,
                    backend.arithmetic(),
                    collector,
                )
            })
            .collect(),
        _ => {
            let mdps: Vec<&Mdp> = job.iter().map(|id| &specs[id.spec].mdp).collect();
            train_lanes_on(&mdps, algorithm, episodes, &seeds, backend, &mut collectors)
        }
    };
    // Lanes share the core, so each run is charged an equal part of the job's time.
    let wall_s = started.elapsed().as_secs_f64() / seeds.len() as f64;
    job.iter()
        .zip(seeds)
        .zip(trained.into_iter().zip(collectors))
        .map(|((&id, seed), (trained, collector))| {
            let spec = &specs[id.spec];
            let drive =
                spec.dynamic
                    .as_ref()
                    .zip(spec.traffic(id.seed))
                    .map(|(dynamic, traffic)| {
                        let grid = spec.mdp.grid();
                        execute(
                            &traffic,
                            grid.cell(spec.mdp.start()),
                            grid.cell(spec.mdp.goal()),
                            dynamic.budget,
                            dynamic.avoidance,
                            policy_moves(&spec.mdp, trained.policy.as_ref()),
                        )
                    });
            let greedy = greedy_path(&spec.mdp, trained.policy.as_ref());
            let result = RunResult {
                algorithm_index: id.learner,
                label: spec.learners[id.learner].label.clone(),
                seed_index: id.seed,
                seed,
                evaluations: collector.evaluations.points().to_vec(),
                converged_episode: collector.evaluations.converged_episode(),
                episodes: collector.episodes,
                final_path: greedy.states,
                final_length: greedy.length,
                env_steps: trained.env_steps,
                wall_s,
                snapshots: collector.snapshots,
                drive,
            };
            (id, result)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use super::*;
    use crate::spec::load_specs;

    /// A spec file in `experiments/`. The folder is read at run time, not compiled in with
    /// `env!`: a target folder shared between checkouts keeps a test binary whose sources did
    /// not change, and with them the path of the checkout that built it.
    fn experiments_file(file: &str) -> PathBuf {
        Path::new(&std::env::var("CARGO_MANIFEST_DIR").expect("run through cargo"))
            .join("../../experiments")
            .join(file)
    }

    /// The `QL` learner of a spec file in `experiments/`, alone.
    fn plain_q_learning(file: &str) -> Spec {
        let mut spec = load_specs(&experiments_file(file), false)
            .unwrap()
            .remove(0);
        spec.learners.retain(|l| l.label == "QL");
        assert_eq!(spec.learners.len(), 1, "{file} has one QL");
        spec
    }

    /// What a run learned and did, without its timing.
    fn outcome(run: &RunResult) -> impl PartialEq + std::fmt::Debug + '_ {
        (
            (run.algorithm_index, &run.label, run.seed_index, run.seed),
            (&run.episodes, &run.evaluations, run.converged_episode),
            (&run.final_path, run.final_length, run.env_steps),
        )
    }

    #[test]
    fn a_map_sets_leftover_seeds_packed_across_maps_run_as_each_map_alone() {
        // The quick scaling set: 10 maps, 2 seeds each, so every kernel learner's runs are
        // packed into 8 + 8 + 4 lanes across maps; alone, each map runs its 2 seeds in 2 lanes.
        let specs = load_specs(&experiments_file("scaling.toml"), true).unwrap();
        assert_eq!(specs.len(), 10);
        let backend = Backend::best(qpath_algorithms::Arithmetic::Hardware);
        let packed = run_specs(&specs, Shard::ALL, &[false; 10], backend);
        for (spec, packed) in specs.iter().zip(&packed) {
            let alone = run_spec(spec, Shard::ALL, false, backend);
            assert_eq!(alone.len(), spec.learners.len() * spec.seeds.get());
            let alone: Vec<_> = alone.iter().map(outcome).collect();
            let packed: Vec<_> = packed.iter().map(outcome).collect();
            assert_eq!(packed, alone, "{}", spec.name);
        }
    }

    #[test]
    fn the_same_run_converges_at_the_same_episode_in_every_spec() {
        let backend = Backend::best(qpath_algorithms::Arithmetic::Hardware);
        // fig1, fig3 and ablation run the same Q-learning (map, seeds, episodes) and sample the
        // greedy path every 200, 250 and 100 episodes.
        let specs: Vec<Spec> = ["fig1.toml", "fig3.toml", "ablation.toml"]
            .into_iter()
            .map(plain_q_learning)
            .collect();
        let cadences: Vec<usize> = specs.iter().map(|s| s.eval_every.get()).collect();
        assert_eq!(cadences, [200, 250, 100]);
        let converged: Vec<Vec<Option<usize>>> = specs
            .iter()
            .map(|spec| {
                run_spec(spec, Shard::ALL, false, backend)
                    .iter()
                    .map(|r| r.converged_episode)
                    .collect()
            })
            .collect();
        assert_eq!(converged[0], converged[1]);
        assert_eq!(converged[0], converged[2]);
        // Exact episodes, not multiples of a cadence: some seed converges between samples.
        assert!(
            converged[0]
                .iter()
                .flatten()
                .any(|e| !e.is_multiple_of(100) && !e.is_multiple_of(250)),
            "{:?}",
            converged[0]
        );
        assert!(converged[0].iter().any(Option::is_some));
    }
}
