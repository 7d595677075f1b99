"""The run protocol from Python: a spec's tasks, the suite's greedy check and generator, and a
pure-Python Q-learning that reproduces the built-in one seed for seed through the harness."""

from __future__ import annotations

import concurrent.futures
from pathlib import Path

import numpy as np
import pytest

import qpath
import qpath.benchmark as bench
from qpath import Rng


class ReplicaQL:
    """Watkins' Q-learning written from docs/protocol.md alone, drawing its exploration from
    the suite's generator: one draw per step, explore when ``unit`` of it is below ε, then the
    ``pick``-th candidate (every action when exploring, the maximisers of Q when not)."""

    def __init__(self, task, seed, alpha=0.5, gamma=0.9, epsilon=0.1):
        self.n_actions = task["connectivity"]
        self.q = [[0.0] * self.n_actions for _ in range(task["width"] * task["height"])]
        self.rng = Rng(seed)
        self.alpha, self.gamma, self.epsilon = alpha, gamma, epsilon

    def act(self, state):
        bits = self.rng.next_u64()
        row = self.q[state]
        if Rng.unit(bits) < self.epsilon:
            candidates = range(self.n_actions)
        else:
            best = max(row)
            candidates = [a for a in range(self.n_actions) if row[a] == best]
        return candidates[Rng.pick(bits, len(candidates))]

    def learn(self, state, action, reward, next_state, terminated):
        # The same operations in the same order as the Rust update: r + γ·max Q(s′), no
        # bootstrap past a terminal step, then q + α·(target − q).
        target = reward if terminated else reward + self.gamma * max(self.q[next_state])
        q = self.q[state][action]
        self.q[state][action] = q + self.alpha * (target - q)

    def q_table(self):
        return np.array(self.q)


def make_replica(task, seed):
    return ReplicaQL(task, seed)


SPEC = """
name = "warehouse10"
title = "a 10x10 warehouse"
seed = 7
seeds = {seeds}
episodes = {episodes}
eval_every = 10

[environment]
map = "warehouse.map"
start = [{sx}, {sy}]
goal = [{gx}, {gy}]
step_cap = 500

[[algorithms]]
name = "q-learning"
params = {{ alpha = 0.5 }}
"""


def write_spec(folder: Path, seeds: int, episodes: int) -> Path:
    grid = qpath.generate_map("warehouse", 10, 10, seed=0)
    (folder / "warehouse.map").write_text(grid.to_movingai())
    (sx, sy), (gx, gy) = grid.far_endpoints()
    spec = folder / "warehouse10.toml"
    spec.write_text(SPEC.format(seeds=seeds, episodes=episodes, sx=sx, sy=sy, gx=gx, gy=gy))
    return spec


def builtin(task):
    grid = qpath.parse_map(task["map"], task["task"])
    return qpath.train(
        grid, task["start"], task["goal"], "q-learning", task["episodes"], task["seed"],
        step_cap=task["step_cap"], eval_every=task["eval_every"], alpha=0.5,
    )


def test_tasks_list_every_seed_with_the_suites_seeds_and_a_digest(tmp_path):
    listing = bench.tasks(write_spec(tmp_path, seeds=3, episodes=50))
    tasks = listing["tasks"]
    assert [t["seed_index"] for t in tasks] == [0, 1, 2]
    assert [t["seed"] for t in tasks] == [
        qpath.splitmix64(7 ^ qpath.splitmix64(i)) for i in range(3)
    ]
    assert len(listing["tasks_digest"]) == 64
    with pytest.raises(ValueError, match="no such file|not found|No such file"):
        bench.tasks(tmp_path / "missing.toml")


def test_the_generator_is_the_suites(tmp_path):
    # xoshiro256++ seeded by SplitMix64: the first draws of seed 0, as rand's
    # Xoshiro256PlusPlus::seed_from_u64(0) gives them.
    rng = Rng(0)
    first = [rng.next_u64() for _ in range(3)]
    assert first == [5987356902031041503, 7051070477665621255, 6633766593972829180]
    assert Rng.unit(0) == 0.0 and Rng.unit(2**64 - 1) < 1.0
    assert Rng.pick(0x7FF, 4) == 3 and Rng.pick(0, 4) == 0
    with pytest.raises(ValueError, match="n: expected at least 1"):
        Rng.pick(0, 0)


def test_a_pure_python_q_learning_reproduces_the_builtin_seed_for_seed(tmp_path):
    # Exact, not statistical: the replica does the same floating-point operations in the same
    # order on the same draws, so every seed gives the built-in run's converged episode, final
    # greedy length and env steps.
    tasks = bench.tasks(write_spec(tmp_path, seeds=20, episodes=400))["tasks"]
    converged = 0
    for task in tasks:
        ours, theirs = bench.run_task(task, make_replica), builtin(task)
        assert ours["env_steps"] == theirs["env_steps"], task["seed_index"]
        assert ours["converged_episode"] == theirs["converged_episode"], task["seed_index"]
        assert ours["final_length"] == theirs["greedy_path_length"], task["seed_index"]
        converged += ours["converged_episode"] is not None
    assert converged == 20, "a map where Q-learning converges in every seed"


def test_the_harness_checks_with_the_suites_greedy_code(tmp_path):
    task = bench.tasks(write_spec(tmp_path, seeds=1, episodes=150))["tasks"][0]
    trained = builtin(task)
    core = qpath.EnvCore(
        qpath.parse_map(task["map"], "m"), tuple(task["start"]), tuple(task["goal"]), 4, "stay", []
    )
    states, length = core.greedy_path(trained["q"])
    assert length == trained["greedy_path_length"] == task["optimal_length"]
    assert states[0] == core.start and states[-1] == core.goal
    assert core.greedy_reaches_within(trained["q"], task["optimal_length"])
    assert not core.greedy_reaches_within(trained["q"], task["optimal_length"] - 1)
    # A table that always moves up loops against the wall: no path.
    up = np.zeros_like(trained["q"])
    up[:, 0] = 1.0
    assert core.greedy_path(up)[1] is None
    with pytest.raises(ValueError, match="q: expected shape"):
        core.greedy_path(np.zeros((3, 4)))


def test_runs_are_the_same_on_any_executor_and_written_in_the_suites_columns(tmp_path):
    spec = write_spec(tmp_path, seeds=4, episodes=40)
    local = bench.run(spec, make_replica, out=tmp_path / "local", progress=True)
    with concurrent.futures.ProcessPoolExecutor(max_workers=2) as pool:
        pooled = bench.run(spec, make_replica, out=tmp_path / "pooled", executor=pool)
    assert local == pooled
    for name in ["runs.csv", "episodes.csv", "evaluations.csv"]:
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "pooled" / name).read_bytes()
    header = (tmp_path / "local" / "runs.csv").read_text().splitlines()[0]
    assert header == "task,algorithm,seed_index,seed,final_length,optimal_length,converged_episode,env_steps,final_path"
    assert len((tmp_path / "local" / "episodes.csv").read_text().splitlines()) == 1 + 4 * 40


def test_runs_on_a_dask_local_cluster_are_the_local_runs(tmp_path):
    import sys

    import cloudpickle
    import distributed

    # The agent is defined in this test file, which the workers cannot import: send it by value.
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    spec = write_spec(tmp_path, seeds=4, episodes=40)
    local = bench.run(spec, make_replica)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        remote = bench.run(spec, make_replica, executor=client.get_executor())
    assert remote == local


def test_the_q_lambda_example_learns_through_the_harness_and_is_a_function_of_its_seed(tmp_path):
    import importlib.util

    root = Path(__file__).resolve().parents[3]
    loaded = importlib.util.spec_from_file_location("q_lambda", root / "examples" / "q_lambda.py")
    example = importlib.util.module_from_spec(loaded)
    loaded.loader.exec_module(example)
    tasks = bench.tasks(write_spec(tmp_path, seeds=8, episodes=400))["tasks"]
    runs = [bench.run_task(t, example.QLambda) for t in tasks]
    # Slower than Q-learning here (traces carry the bumps' -1 back along the path too), but it
    # learns: five of the eight seeds converge within the budget.
    assert sum(r["converged_episode"] is not None for r in runs) == 5
    assert bench.run_task(tasks[0], example.QLambda) == runs[0]


def _tables(folder: Path) -> dict[str, bytes]:
    """Every output but the wall times and the recording (whose row ids are time-based)."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and ".qpath" not in p.parts and not p.name.endswith(("_timing.csv", ".rrd", ".md"))
    }


def test_qpaths_own_shards_on_a_dask_local_cluster_merge_to_the_local_run(tmp_path):
    import os
    import subprocess

    import distributed

    spec = write_spec(tmp_path, seeds=4, episodes=60)
    local = tmp_path / "local"
    subprocess.run([os.environ["QPATH_BIN"], "run", str(spec), "--out", str(local)], check=True, capture_output=True)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        merged = bench.reproduce(spec, tmp_path / "merged", executor=client.get_executor(), shards=3)
    ours, theirs = _tables(local), _tables(merged)
    assert set(ours) == set(theirs) and len(ours) > 5
    for name in ours:
        assert ours[name] == theirs[name], name


EXTERNAL = """
[[algorithms]]
external = "runs/replica"
label = "replica QL"

[[claims]]
id = "replica-speed"
text = "the replica learns as fast as the built-in"
source = "a test"
metric = "episodes-to-optimal"
method = "replica QL"
against = "q-learning"
"""


def _run(*args):
    import os
    import subprocess

    return subprocess.run([os.environ["QPATH_BIN"], *map(str, args)], capture_output=True, text=True)


def test_a_spec_scores_external_runs_beside_the_builtin_learners(tmp_path):
    spec = write_spec(tmp_path, seeds=4, episodes=60)
    bench.run(spec, make_replica, out=tmp_path / "runs" / "replica", label="replica QL")
    spec.write_text(spec.read_text() + EXTERNAL)
    assert _run("validate", spec).returncode == 0
    done = _run("run", spec, "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    runs = (tmp_path / "out" / "tables" / "warehouse10_runs.csv").read_text().splitlines()
    ours = [r.split(",") for r in runs[1:] if r.startswith("replica QL,")]
    theirs = [r.split(",") for r in runs[1:] if r.startswith("q-learning,")]
    assert len(ours) == len(theirs) == 4
    # The replica is the built-in run seed for seed, so every column but the label agrees.
    assert [o[1:] for o in ours] == [t[1:] for t in theirs]
    claims = (tmp_path / "out" / "tables" / "warehouse10_claims.csv").read_text()
    assert "replica-speed" in claims and "all-tied" in claims
    report = (tmp_path / "out" / "warehouse10.md").read_text()
    assert "replica QL *(external)*" in report and "not solved (external runs)" in report


def _broken(tmp_path, name, edit):
    tmp_path.mkdir(parents=True)
    spec = write_spec(tmp_path, seeds=3, episodes=20)
    folder = tmp_path / "runs" / "replica"
    bench.run(spec, make_replica, out=folder, label="replica QL")
    spec.write_text(spec.read_text() + EXTERNAL.split("[[claims]]")[0])
    path = folder / name
    path.write_text(edit(path.read_text()))
    done = _run("run", spec, "--out", tmp_path / "out")
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "out").exists(), "nothing written"
    return done.stderr


def test_every_bad_runs_file_is_one_line_naming_file_and_column_and_writes_nothing(tmp_path):
    # A missing seed: the last run removed.
    message = _broken(tmp_path / "a", "runs.csv", lambda t: "\n".join(t.splitlines()[:-1]) + "\n")
    assert "runs.csv" in message and "no run of task" in message and "seed index 2" in message
    # A foreign task.
    message = _broken(tmp_path / "b", "episodes.csv", lambda t: t.replace("\nwarehouse10,", "\nother,", 1))
    assert "episodes.csv: line 2, column \"task\"" in message and "not a task of this spec" in message
    # A wrong column.
    message = _broken(tmp_path / "c", "evaluations.csv", lambda t: t.replace("greedy_length", "length", 1))
    assert "evaluations.csv: no column \"greedy_length\"" in message
    # A wrong type.
    def bad_steps(text):
        lines = text.splitlines()
        cells = lines[1].split(",")
        cells[4] = "many"
        return "\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n"
    message = _broken(tmp_path / "d", "episodes.csv", bad_steps)
    assert "episodes.csv: line 2, column \"steps\": expected a step count, found \"many\"" in message
    # Runs made for other tasks (another budget).
    message = _broken(tmp_path / "e", "tasks.json", lambda t: t.replace('"tasks_digest": "', '"tasks_digest": "0', 1))
    assert "tasks.json: tasks_digest is not the digest of this spec's tasks" in message


def test_the_readmes_example_commands_score_q_lambda_beside_the_builtin_learners(tmp_path):
    import shutil
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[3]
    # The example spec and the map it names, laid out as in the checkout.
    (tmp_path / "examples").mkdir()
    (tmp_path / "experiments" / "maps").mkdir(parents=True)
    shutil.copy(root / "examples" / "q-lambda.toml", tmp_path / "examples")
    shutil.copy(root / "experiments" / "maps" / "workshop-open.map", tmp_path / "experiments" / "maps")
    spec = tmp_path / "examples" / "q-lambda.toml"
    made = subprocess.run(
        [sys.executable, root / "examples" / "q_lambda.py", spec, "--quick", "--out", tmp_path / "runs" / "q-lambda"],
        capture_output=True, text=True,
    )
    assert made.returncode == 0, made.stderr
    assert "| q-lambda | " in made.stdout
    scored = _run("run", spec, "--quick", "--out", tmp_path / "scored")
    assert scored.returncode == 0, scored.stderr
    report = (tmp_path / "scored" / "q-lambda.md").read_text()
    assert "| Q(λ) *(external)* | runs from `" in report
    assert "Q(λ) vs QL" in report or "Q(λ)" in (tmp_path / "scored" / "tables" / "q-lambda_comparisons.csv").read_text()
