//! External learners: runs made elsewhere under the run protocol (docs/protocol.md), read from
//! their folder and checked against the spec's tasks before anything trains or is written.
//!
//! The folder holds what `qpath.benchmark` writes: `tasks.json` (the tasks and their digest),
//! `runs.csv`, `episodes.csv` and `evaluations.csv`. Every check fails with one line that names
//! the file and, where one is at fault, the column and line: a digest of other tasks, a missing
//! or foreign task or seed, a seed other than the suite's, a missing column, a value of the
//! wrong type, an episode count other than the budget.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use qpath_algorithms::EpisodeStats;

use crate::runner::RunResult;
use crate::spec::{Method, Spec};
use crate::tasks::{tasks, tasks_digest};

/// Why an external learner's runs cannot be used; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ExternalError {
    /// A file is missing or unreadable, or not a table.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A column is missing.
    #[error("{}: no column {column:?} (expected the columns of docs/protocol.md)", path.display())]
    Column {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
    },
    /// A value is not of its column's type, or breaks the protocol.
    #[error("{}: line {line}, column {column:?}: {message}", path.display())]
    Value {
        /// The file.
        path: PathBuf,
        /// 1-based line in the file, the header being line 1.
        line: usize,
        /// The column.
        column: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The runs do not cover the spec's tasks.
    #[error("{}: {message}", path.display())]
    Tasks {
        /// The file.
        path: PathBuf,
        /// What is missing or foreign.
        message: String,
    },
}

/// A CSV file read as text columns, with typed access that names the file, line and column.
struct Table {
    path: PathBuf,
    rows: usize,
    /// The columns the protocol asks for, each cell as written (`None` where empty).
    columns: BTreeMap<&'static str, Vec<Option<String>>>,
}

impl Table {
    fn read(path: PathBuf, columns: &[&'static str]) -> Result<Table, ExternalError> {
        if !path.is_file() {
            return Err(ExternalError::File {
                path,
                message: "missing (qpath.benchmark writes it)".to_string(),
            });
        }
        // Every column as text: the types are checked here, with the line and column named.
        let frame = CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(Some(0))
            .try_into_reader_with_file_path(Some(path.clone()))
            .and_then(|reader| reader.finish())
            .map_err(|e| ExternalError::File {
                path: path.clone(),
                message: format!("not a CSV table: {e}"),
            })?;
        // Each column copied out once, so that a cell is an index, not a lookup by name.
        let mut cells = BTreeMap::new();
        for &column in columns {
            let Some(values) = frame
                .column(column)
                .ok()
                .and_then(|c| c.str().ok().cloned())
            else {
                return Err(ExternalError::Column { path, column });
            };
            let values: Vec<Option<String>> = values
                .iter()
                .map(|v| v.filter(|v| !v.is_empty()).map(str::to_string))
                .collect();
            cells.insert(column, values);
        }
        Ok(Table {
            path,
            rows: frame.height(),
            columns: cells,
        })
    }

    fn rows(&self) -> usize {
        self.rows
    }

    fn text(&self, row: usize, column: &'static str) -> Option<String> {
        self.columns.get(column)?.get(row)?.clone()
    }

    fn error(&self, row: usize, column: &'static str, message: String) -> ExternalError {
        ExternalError::Value {
            path: self.path.clone(),
            line: row + 2,
            column,
            message,
        }
    }

    fn required(&self, row: usize, column: &'static str) -> Result<String, ExternalError> {
        self.text(row, column).ok_or_else(|| {
            self.error(
                row,
                column,
                "empty, and the column takes a value".to_string(),
            )
        })
    }

    fn parse<T: std::str::FromStr>(
        &self,
        row: usize,
        column: &'static str,
        what: &str,
    ) -> Result<T, ExternalError> {
        let text = self.required(row, column)?;
        text.parse()
            .map_err(|_| self.error(row, column, format!("expected {what}, found {text:?}")))
    }

    fn optional<T: std::str::FromStr>(
        &self,
        row: usize,
        column: &'static str,
        what: &str,
    ) -> Result<Option<T>, ExternalError> {
        match self.text(row, column) {
            None => Ok(None),
            Some(text) => text.parse().map(Some).map_err(|_| {
                self.error(
                    row,
                    column,
                    format!("expected {what} or empty, found {text:?}"),
                )
            }),
        }
    }

    fn flag(&self, row: usize, column: &'static str) -> Result<bool, ExternalError> {
        match self.required(row, column)?.as_str() {
            "true" | "True" | "1" => Ok(true),
            "false" | "False" | "0" => Ok(false),
            other => Err(self.error(
                row,
                column,
                format!("expected true or false, found {other:?}"),
            )),
        }
    }
}

const RUNS: [&str; 7] = [
    "task",
    "seed_index",
    "seed",
    "final_length",
    "final_path",
    "converged_episode",
    "env_steps",
];
const EPISODES: [&str; 9] = [
    "task",
    "seed_index",
    "episode",
    "steps",
    "total_reward",
    "discounted_return",
    "reached_goal",
    "collisions",
    "truncated",
];
const EVALUATIONS: [&str; 4] = ["task", "seed_index", "episodes", "greedy_length"];

/// The runs of every external learner of `specs` (one spec, or the maps of a set), per spec and
/// learner index, checked against the specs' tasks.
pub fn read_external(specs: &[Spec]) -> Result<Vec<Vec<RunResult>>, ExternalError> {
    let mut out: Vec<Vec<RunResult>> = specs.iter().map(|_| Vec::new()).collect();
    let Some(first) = specs.first() else {
        return Ok(out);
    };
    for (learner, entry) in first.learners.iter().enumerate() {
        let Method::External(folder) = &entry.method else {
            continue;
        };
        for (spec_index, runs) in read_folder(folder, specs, learner)?.into_iter().enumerate() {
            out[spec_index].extend(runs);
        }
    }
    Ok(out)
}

/// One external learner's folder, per spec in `specs`' order, each spec's runs in seed order.
fn read_folder(
    folder: &Path,
    specs: &[Spec],
    learner: usize,
) -> Result<Vec<Vec<RunResult>>, ExternalError> {
    let listing_path = folder.join("tasks.json");
    let listing: serde_json::Value = std::fs::read_to_string(&listing_path)
        .map_err(|e| e.to_string())
        .and_then(|text| serde_json::from_str(&text).map_err(|e| e.to_string()))
        .map_err(|message| ExternalError::File {
            path: listing_path.clone(),
            message,
        })?;
    let listed = tasks(specs);
    let expected = tasks_digest(&listed);
    match listing["tasks_digest"].as_str() {
        Some(digest) if digest == expected => {}
        Some(_) => {
            return Err(ExternalError::Tasks {
                path: listing_path,
                message: "tasks_digest is not the digest of this spec's tasks: the runs were made for \
                          other maps, seeds, budget or cadence (`qpath tasks SPEC` gives this spec's)"
                    .to_string(),
            });
        }
        None => {
            return Err(ExternalError::Tasks {
                path: listing_path,
                message: "no tasks_digest".to_string(),
            });
        }
    }
    let runs = Table::read(folder.join("runs.csv"), &RUNS)?;
    let episodes = Table::read(folder.join("episodes.csv"), &EPISODES)?;
    let evaluations = Table::read(folder.join("evaluations.csv"), &EVALUATIONS)?;
    // (task, seed index) -> rows, in file order.
    let index = |table: &Table| -> Result<BTreeMap<(String, usize), Vec<usize>>, ExternalError> {
        let mut map: BTreeMap<(String, usize), Vec<usize>> = BTreeMap::new();
        for row in 0..table.rows() {
            let task = table.required(row, "task")?;
            if !specs.iter().any(|s| s.name == task) {
                return Err(table.error(
                    row,
                    "task",
                    format!("{task:?} is not a task of this spec"),
                ));
            }
            let seed_index: usize = table.parse(row, "seed_index", "a seed index")?;
            map.entry((task, seed_index)).or_default().push(row);
        }
        Ok(map)
    };
    let (run_rows, episode_rows, evaluation_rows) =
        (index(&runs)?, index(&episodes)?, index(&evaluations)?);
    let label = &specs[0].learners[learner].label;
    let mut out = Vec::new();
    for spec in specs {
        let mut mine = Vec::new();
        for task in listed.iter().filter(|t| t.task == spec.name) {
            let key = (spec.name.clone(), task.seed_index);
            let missing = |what: &str, path: &Path| ExternalError::Tasks {
                path: path.to_path_buf(),
                message: format!(
                    "columns \"task\", \"seed_index\": no {what} of task {:?}, seed index {}",
                    spec.name, task.seed_index
                ),
            };
            let rows = run_rows
                .get(&key)
                .ok_or_else(|| missing("run", &runs.path))?;
            if rows.len() > 1 {
                return Err(runs.error(
                    rows[1],
                    "seed_index",
                    format!(
                        "a second run of task {:?}, seed index {}",
                        spec.name, task.seed_index
                    ),
                ));
            }
            let row = rows[0];
            let seed: u64 = runs.parse(row, "seed", "a 64-bit seed")?;
            if seed != task.seed {
                return Err(runs.error(
                    row,
                    "seed",
                    format!(
                        "the suite's seed of this run is {}, found {seed}",
                        task.seed
                    ),
                ));
            }
            let final_path: Vec<usize> = runs
                .text(row, "final_path")
                .unwrap_or_default()
                .split_whitespace()
                .map(str::parse)
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    runs.error(
                        row,
                        "final_path",
                        "expected state indices separated by spaces".to_string(),
                    )
                })?;
            let episode_list = episode_rows
                .get(&key)
                .ok_or_else(|| missing("episodes", &episodes.path))?;
            if episode_list.len() != task.episodes {
                return Err(episodes.error(
                    *episode_list.last().expect("a listed key has rows"),
                    "episode",
                    format!(
                        "task {:?}, seed index {} has {} episodes; the spec's budget is {}",
                        spec.name,
                        task.seed_index,
                        episode_list.len(),
                        task.episodes
                    ),
                ));
            }
            let mut stats = Vec::with_capacity(task.episodes);
            for (k, &r) in episode_list.iter().enumerate() {
                let episode: usize = episodes.parse(r, "episode", "an episode index")?;
                if episode != k {
                    return Err(episodes.error(
                        r,
                        "episode",
                        format!("expected episode {k} here (episodes in order from 0)"),
                    ));
                }
                stats.push(EpisodeStats {
                    steps: episodes.parse(r, "steps", "a step count")?,
                    total_reward: episodes.parse(r, "total_reward", "a number")?,
                    discounted_return: episodes.parse(r, "discounted_return", "a number")?,
                    reached_goal: episodes.flag(r, "reached_goal")?,
                    collisions: episodes.parse(r, "collisions", "a count")?,
                    truncated: episodes.flag(r, "truncated")?,
                });
            }
            let evaluation_list = evaluation_rows.get(&key).map_or(&[][..], Vec::as_slice);
            let expected_points = task.episodes / task.eval_every;
            if evaluation_list.len() != expected_points {
                return Err(ExternalError::Tasks {
                    path: evaluations.path.clone(),
                    message: format!(
                        "task {:?}, seed index {} has {} greedy evaluations; every {} of {} episodes \
                         makes {expected_points}",
                        spec.name,
                        task.seed_index,
                        evaluation_list.len(),
                        task.eval_every,
                        task.episodes
                    ),
                });
            }
            let mut points = Vec::with_capacity(expected_points);
            for (k, &r) in evaluation_list.iter().enumerate() {
                let done: usize = evaluations.parse(r, "episodes", "an episode count")?;
                if done != (k + 1) * task.eval_every {
                    return Err(evaluations.error(
                        r,
                        "episodes",
                        format!("expected {} here", (k + 1) * task.eval_every),
                    ));
                }
                points.push((done, evaluations.optional(r, "greedy_length", "a length")?));
            }
            mine.push(RunResult {
                algorithm_index: learner,
                label: label.clone(),
                seed_index: task.seed_index,
                seed,
                episodes: stats,
                evaluations: points,
                final_path,
                final_length: runs.optional(row, "final_length", "a length")?,
                converged_episode: runs.optional(row, "converged_episode", "an episode count")?,
                env_steps: runs.parse(row, "env_steps", "a step count")?,
                // Not measured here: the runs' own time is the maker's.
                wall_s: 0.0,
                snapshots: Vec::new(),
                drive: None,
            });
        }
        out.push(mine);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
name = "tiny"
title = "t"
seed = 7
seeds = 2
episodes = 2
eval_every = 1

[environment]
map = "tiny.map"
start = [0, 0]
goal = [2, 0]
step_cap = 50

[[algorithms]]
name = "q-learning"

[[algorithms]]
external = "runs"
label = "mine"
"#;

    /// A spec with an external learner, and a valid runs folder for it (seed 0 reaches the goal in
    /// two steps, seed 1 never does).
    fn fixture() -> (tempfile::TempDir, Vec<Spec>) {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("tiny.map"), "...\n...\n").unwrap();
        let path = dir.path().join("tiny.toml");
        std::fs::write(&path, SPEC).unwrap();
        let specs = crate::spec::load_specs(&path, false).unwrap();
        let listing = tasks(&specs);
        let runs = dir.path().join("runs");
        std::fs::create_dir(&runs).unwrap();
        std::fs::write(
            runs.join("tasks.json"),
            serde_json::json!({"tasks_digest": tasks_digest(&listing)}).to_string(),
        )
        .unwrap();
        let (s0, s1) = (listing[0].seed, listing[1].seed);
        std::fs::write(
            runs.join("runs.csv"),
            format!(
                "task,seed_index,seed,final_length,final_path,converged_episode,env_steps\n\
                 tiny,0,{s0},2.0,0 1 2,1,52\ntiny,1,{s1},,0,,100\n"
            ),
        )
        .unwrap();
        let mut episodes = String::from(
            "task,seed_index,episode,steps,total_reward,discounted_return,reached_goal,collisions,truncated\n",
        );
        episodes += "tiny,0,0,50,-3.0,-1.5,False,3,True\ntiny,0,1,2,1.0,0.9,True,0,False\n";
        episodes += "tiny,1,0,50,0.0,0.0,False,0,True\ntiny,1,1,50,0.0,0.0,False,0,True\n";
        std::fs::write(runs.join("episodes.csv"), episodes).unwrap();
        std::fs::write(
            runs.join("evaluations.csv"),
            "task,seed_index,episodes,greedy_length\ntiny,0,1,\ntiny,0,2,2.0\ntiny,1,1,\ntiny,1,2,\n",
        )
        .unwrap();
        (dir, specs)
    }

    fn edit(dir: &tempfile::TempDir, file: &str, from: &str, to: &str) {
        let path = dir.path().join("runs").join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(from), "{text}");
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    }

    #[test]
    fn valid_runs_become_the_learners_runs_in_seed_order() {
        let (_dir, specs) = fixture();
        let runs = read_external(&specs).unwrap();
        let [mine] = runs.as_slice() else {
            panic!("one spec")
        };
        assert_eq!(mine.len(), 2);
        assert_eq!((mine[0].algorithm_index, mine[0].seed_index), (1, 0));
        assert_eq!(mine[0].final_path, vec![0, 1, 2]);
        assert_eq!(mine[0].final_length, Some(2.0));
        assert_eq!(mine[0].converged_episode, Some(1));
        assert_eq!(mine[0].evaluations, vec![(1, None), (2, Some(2.0))]);
        assert!(mine[0].episodes[1].reached_goal && !mine[0].episodes[1].truncated);
        assert_eq!(mine[1].final_length, None);
        assert_eq!(mine[1].env_steps, 100);
    }

    #[test]
    fn every_fault_names_its_file_and_column() {
        let cases: [(&str, &str, &str, &str); 6] = [
            (
                "runs.csv",
                "tiny,1,",
                "tinier,1,",
                "runs.csv: line 3, column \"task\": \"tinier\" is not a task of this spec",
            ),
            (
                "episodes.csv",
                "tiny,0,1,2,",
                "tiny,0,1,two,",
                "episodes.csv: line 3, column \"steps\": expected a step count, found \"two\"",
            ),
            (
                "evaluations.csv",
                "greedy_length",
                "length",
                "evaluations.csv: no column \"greedy_length\"",
            ),
            (
                "episodes.csv",
                "True,0,False",
                "yes,0,False",
                "column \"reached_goal\": expected true or false, found \"yes\"",
            ),
            (
                "runs.csv",
                ",1,52\n",
                ",1,52\ntiny,0,1,2.0,0,1,52\n",
                "runs.csv: line 3, column \"seed_index\": a second run of task \"tiny\", seed index 0",
            ),
            (
                "tasks.json",
                "{\"tasks_digest\":\"",
                "{\"tasks_digest\":\"0",
                "tasks.json: tasks_digest is not the digest of this spec's tasks",
            ),
        ];
        for (file, from, to, expected) in cases {
            let (dir, specs) = fixture();
            edit(&dir, file, from, to);
            let message = read_external(&specs).unwrap_err().to_string();
            assert!(message.contains(expected), "{file}: {message}");
            assert!(!message.contains('\n'), "one line: {message}");
        }
        // A seed that is not the suite's.
        let (dir, specs) = fixture();
        let seed = tasks(&specs)[1].seed;
        edit(&dir, "runs.csv", &format!(",{seed},"), ",12,");
        let message = read_external(&specs).unwrap_err().to_string();
        assert!(
            message.contains("column \"seed\": the suite's seed of this run is"),
            "{message}"
        );
        // A run missing.
        let (dir, specs) = fixture();
        let path = dir.path().join("runs/runs.csv");
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(
            &path,
            text.lines().take(2).collect::<Vec<_>>().join("\n") + "\n",
        )
        .unwrap();
        let message = read_external(&specs).unwrap_err().to_string();
        assert!(
            message.ends_with("no run of task \"tiny\", seed index 1"),
            "{message}"
        );
        // Too few episodes.
        let (dir, specs) = fixture();
        edit(
            &dir,
            "episodes.csv",
            "tiny,1,1,50,0.0,0.0,False,0,True\n",
            "",
        );
        let message = read_external(&specs).unwrap_err().to_string();
        assert!(
            message.contains("has 1 episodes; the spec's budget is 2"),
            "{message}"
        );
    }
}
