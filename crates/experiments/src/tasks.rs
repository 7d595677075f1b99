//! A spec's tasks for other implementations: one per (map, seed), with everything a run needs
//! and nothing about the spec's learners (docs/protocol.md).
//!
//! The digest covers the tasks alone (maps, starts, goals, environment, seeds, budget and
//! cadence), so runs made for a spec stay valid when learners or figures are added to it; the
//! shards' [`crate::shards::spec_digest`] covers the whole spec and is not it.

use serde::Serialize;

use crate::seeds::run_seed;
use crate::spec::Spec;

/// One run to make: the task of one map and one seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Task {
    /// The spec file's `name`.
    pub spec: String,
    /// The task's name: the spec's, or `SET-MAP` in a map set (the prefix of its tables).
    pub task: String,
    /// The map as a MovingAI `.map` file.
    pub map: String,
    /// Its width.
    pub width: usize,
    /// Its height.
    pub height: usize,
    /// `[x, y]` of the start.
    pub start: [usize; 2],
    /// `[x, y]` of the goal.
    pub goal: [usize; 2],
    /// 4 or 8.
    pub connectivity: usize,
    /// `stay` or `terminate`.
    pub collision: &'static str,
    /// The most steps of an episode.
    pub step_cap: usize,
    /// The shortest path's length, the convergence target.
    pub optimal_length: f64,
    /// Episodes of a run.
    pub episodes: usize,
    /// Episodes between the sampled greedy lengths.
    pub eval_every: usize,
    /// How far above the optimum a greedy path still counts as optimal.
    pub convergence_tolerance: f64,
    /// Which run of the spec this is.
    pub seed_index: usize,
    /// Its seed ([`run_seed`]).
    pub seed: u64,
}

/// Every task of `specs` (one spec, or the maps of one set), map-major then seed order.
pub fn tasks(specs: &[Spec]) -> Vec<Task> {
    specs
        .iter()
        .flat_map(|spec| {
            let grid = spec.mdp.grid();
            let config = spec.mdp.config();
            let (start, goal) = (grid.cell(spec.mdp.start()), grid.cell(spec.mdp.goal()));
            let map = qpath_environments::to_movingai(grid);
            (0..spec.seeds.get()).map(move |seed_index| Task {
                spec: spec.file_name().to_string(),
                task: spec.name.clone(),
                map: map.clone(),
                width: grid.width(),
                height: grid.height(),
                start: [start.x, start.y],
                goal: [goal.x, goal.y],
                connectivity: config.connectivity.n_actions(),
                collision: config.collision.name(),
                step_cap: config.step_cap,
                optimal_length: spec.mdp.optimal_length(),
                episodes: spec.episodes.get(),
                eval_every: spec.eval_every.get(),
                convergence_tolerance: spec.convergence_tolerance,
                seed_index,
                seed: run_seed(spec.seed, seed_index),
            })
        })
        .collect()
}

/// BLAKE3 of the tasks, in order: the same for two specs that ask for the same runs.
pub fn tasks_digest(tasks: &[Task]) -> String {
    let mut hasher = blake3::Hasher::new();
    for task in tasks {
        hasher.update(
            serde_json::to_string(task)
                .expect("a task serialises")
                .as_bytes(),
        );
        hasher.update(b"\n");
    }
    hasher.finalize().to_hex().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
name = "tiny"
title = "t"
seed = 7
seeds = 2
episodes = 5
eval_every = 5

[environment]
map = "tiny.map"
start = [0, 0]
goal = [2, 0]
step_cap = 50

[[algorithms]]
name = "q-learning"
"#;

    fn load(text: &str) -> Vec<Spec> {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("tiny.map"), "...\n...\n").unwrap();
        let path = dir.path().join("tiny.toml");
        crate::spec::parse_specs(&path, text, false).unwrap()
    }

    #[test]
    fn a_task_per_seed_with_the_derived_seed_and_a_digest_of_the_tasks_alone() {
        let specs = load(SPEC);
        let tasks = tasks(&specs);
        assert_eq!(tasks.len(), 2);
        assert_eq!(tasks[1].seed_index, 1);
        assert_eq!(tasks[1].seed, run_seed(7, 1));
        assert_eq!((tasks[0].start, tasks[0].goal), ([0, 0], [2, 0]));
        assert_eq!(
            tasks[0].map,
            "type octile\nheight 2\nwidth 3\nmap\n...\n...\n"
        );
        assert_eq!(tasks[0].optimal_length, 2.0);
        let digest = tasks_digest(&tasks);
        // Another learner leaves the tasks, and so the digest, as they are.
        let more = SPEC.to_string() + "\n[[algorithms]]\nname = \"sarsa\"\n";
        assert_eq!(tasks_digest(&super::tasks(&load(&more))), digest);
        // Another budget does not.
        let longer = SPEC.replace("episodes = 5", "episodes = 6");
        assert_ne!(tasks_digest(&super::tasks(&load(&longer))), digest);
    }
}
