"""Run a Python agent on a spec's tasks under the suite's run protocol (``docs/protocol.md``).

The tasks come from ``qpath tasks SPEC`` (the binary named by ``$QPATH_BIN``, else ``qpath`` on
the ``PATH``): one per map and seed, with the seed the suite's own learners get. A run steps the
task's static map exactly as the suite does (the paper's reward, the step cap, ``stay`` or
``terminate`` collisions), and after every episode checks the agent's greedy policy with the
suite's own code (:meth:`qpath.EnvCore.greedy_reaches_within`, not a copy), so its converged
episode means what a built-in learner's means::

    import qpath.benchmark as bench

    class Agent:  # what make_agent(task, seed) returns
        def act(self, obs): ...                  # the action to take in state obs
        def learn(self, obs, action, reward, next_obs, terminated): ...
        def q_table(self): ...                   # (n_states, n_actions) array, or greedy(obs)
        def begin_episode(self, episode): ...    # optional

    runs = bench.run("experiments/fig1-open.toml", lambda task, seed: Agent(...),
                     out="runs/mine", quick=True, executor=None)

``executor`` is any :class:`concurrent.futures.Executor` (a process pool, or a distributed
engine's, e.g. Dask's ``Client.get_executor()``): each task is one call of :func:`run_task`, so
``make_agent`` must be picklable for a process or cluster executor. ``out`` gets ``runs.csv``,
``episodes.csv``, ``evaluations.csv`` and ``tasks.json`` (the tasks and their digest); the
columns are those of the suite's ``_runs.csv`` (plus ``final_path``, the greedy path's states),
``_episodes.parquet`` and ``_evaluations.parquet`` (``docs/outputs.md``). A spec then scores the
runs beside the built-in learners: ``[[algorithms]] external = "runs/mine"``, ``label = ...``.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from ._qpath import EnvCore, parse_map

__all__ = ["tasks", "run_task", "run", "write_runs", "run_shard", "reproduce"]


def _binary() -> str:
    found = os.environ.get("QPATH_BIN") or shutil.which("qpath")
    if not found:
        raise FileNotFoundError(
            "qpath.benchmark needs the qpath binary for a spec's tasks: set QPATH_BIN or put "
            "qpath on the PATH (cargo build --release builds it)"
        )
    return found


def _qpath(args: list[str], error: type[Exception]) -> str:
    """The qpath binary's stdout for ``args``; its one-line error message raised as ``error``."""
    done = subprocess.run([_binary(), *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise error(done.stderr.strip())
    return done.stdout


def tasks(spec: str | os.PathLike, quick: bool = False) -> dict[str, Any]:
    """``qpath tasks SPEC`` as a dict: ``tasks`` (one dict per map and seed) and
    ``tasks_digest``. A bad spec raises ``ValueError`` with the command line's message."""
    return json.loads(_qpath(["tasks", os.fspath(spec)] + (["--quick"] if quick else []), ValueError))


def _greedy_table(agent: Any, n_states: int, n_actions: int) -> np.ndarray:
    """The agent's Q table, or a one-hot table of its greedy actions (ties go to the lowest
    action in the suite's check, so the greedy action is the only maximum)."""
    if hasattr(agent, "q_table"):
        return np.ascontiguousarray(agent.q_table(), dtype=np.float64)
    table = np.zeros((n_states, n_actions))
    for state in range(n_states):
        table[state, int(agent.greedy(state))] = 1.0
    return table


def run_task(task: dict[str, Any], make_agent: Callable[[dict[str, Any], int], Any]) -> dict[str, Any]:
    """One run of ``task`` by the agent ``make_agent(task, task["seed"])``, under the protocol:
    the episodes' statistics, the greedy length every ``eval_every`` episodes, the final greedy
    path's length, the converged episode (``None`` when it never converged) and the env steps."""
    grid = parse_map(task["map"], task["task"])
    core = EnvCore(
        grid,
        tuple(task["start"]),
        tuple(task["goal"]),
        task["connectivity"],
        task["collision"],
        [],
    )
    table = core.transitions()
    n_states, n_actions = core.n_states, core.n_actions
    agent = make_agent(task, task["seed"])
    # The cost value (Eq. 12) discounts by the agent's own γ, the paper's 0.9 when it has none.
    gamma = float(getattr(agent, "gamma", 0.9))
    bound = task["optimal_length"] + task["convergence_tolerance"]
    start, goal, cap, every = core.start, core.goal, task["step_cap"], task["eval_every"]
    episodes, evaluations = [], []
    optimal_since, env_steps = None, 0
    for episode in range(task["episodes"]):
        if hasattr(agent, "begin_episode"):
            agent.begin_episode(episode)
        state, steps, collisions, discounted, discount = start, 0, 0, 0.0, 1.0
        terminal = False
        while True:
            action = int(agent.act(state))
            nxt, reward, terminal = table[state][action]
            steps += 1
            discounted += discount * reward
            discount *= gamma
            collisions += reward < 0
            agent.learn(state, action, reward, nxt, terminal)
            state = nxt
            if terminal or steps >= cap:
                break
        env_steps += steps
        reached = state == goal
        episodes.append(
            {
                "episode": episode,
                "steps": steps,
                "total_reward": float(-collisions + (1 if reached and terminal else 0)),
                "discounted_return": discounted,
                "reached_goal": reached,
                "collisions": collisions,
                "truncated": not terminal,
            }
        )
        q = _greedy_table(agent, n_states, n_actions)
        done = episode + 1
        if core.greedy_reaches_within(q, bound):
            optimal_since = optimal_since or done
        else:
            optimal_since = None
        if done % every == 0:
            evaluations.append({"episodes": done, "greedy_length": core.greedy_path(q)[1]})
    final = core.greedy_path(_greedy_table(agent, n_states, n_actions))
    return {
        "task": task["task"],
        "seed_index": task["seed_index"],
        "seed": task["seed"],
        "final_length": final[1],
        "final_path": final[0],
        "optimal_length": task["optimal_length"],
        "converged_episode": optimal_since,
        "env_steps": env_steps,
        "episodes": episodes,
        "evaluations": evaluations,
    }


def write_runs(runs: Iterable[dict[str, Any]], out: str | os.PathLike, label: str, listing: dict[str, Any]) -> None:
    """Writes ``runs`` (of :func:`run_task`) under ``out`` in the suite's columns, with
    ``tasks.json``: the listing they were made from (its ``tasks_digest`` says which tasks)."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    runs = list(runs)

    def write(name: str, columns: list[str], rows: Iterable[dict[str, Any]]) -> None:
        # Staged, then moved into place: a failed run leaves no half-written table.
        staged = folder / f".{name}.partial"
        with staged.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(columns)
            for row in rows:
                writer.writerow(["" if row[c] is None else row[c] for c in columns])
        staged.replace(folder / name)

    write(
        "runs.csv",
        ["task", "algorithm", "seed_index", "seed", "final_length", "optimal_length", "converged_episode", "env_steps", "final_path"],
        ({**r, "algorithm": label, "final_path": " ".join(map(str, r["final_path"]))} for r in runs),
    )
    write(
        "episodes.csv",
        ["task", "algorithm", "seed_index", "episode", "steps", "total_reward", "discounted_return", "reached_goal", "collisions", "truncated"],
        ({"task": r["task"], "algorithm": label, "seed_index": r["seed_index"], **e} for r in runs for e in r["episodes"]),
    )
    write(
        "evaluations.csv",
        ["task", "algorithm", "seed_index", "episodes", "greedy_length"],
        ({"task": r["task"], "algorithm": label, "seed_index": r["seed_index"], **e} for r in runs for e in r["evaluations"]),
    )
    staged = folder / ".tasks.json.partial"
    staged.write_text(json.dumps(listing, indent=1) + "\n")
    staged.replace(folder / "tasks.json")


def run(
    spec: str | os.PathLike,
    make_agent: Callable[[dict[str, Any], int], Any],
    out: str | os.PathLike | None = None,
    quick: bool = False,
    executor: Any = None,
    label: str = "external",
    progress: bool | None = None,
) -> list[dict[str, Any]]:
    """Every task of ``spec`` run by ``make_agent``'s agents, on ``executor`` (in this process
    when ``None``), in task order; written under ``out`` when given. ``progress`` shows a tqdm
    bar of the episodes done, a task at a time, with the tasks done beside it (default: when
    standard error is a terminal)."""
    listing = tasks(spec, quick)
    todo = listing["tasks"]
    if executor is None:
        results: Iterable[dict[str, Any]] = (run_task(t, make_agent) for t in todo)
    else:
        results = executor.map(run_task, todo, [make_agent] * len(todo))
    if progress is None:
        progress = sys.stderr.isatty()
    runs = []
    if progress:
        from tqdm import tqdm

        with tqdm(total=sum(t["episodes"] for t in todo), unit="episode") as bar:
            for task, result in zip(todo, results):
                runs.append(result)
                bar.update(task["episodes"])
                bar.set_postfix(tasks=f"{len(runs)}/{len(todo)}")
    else:
        runs = list(results)
    if out is not None:
        write_runs(runs, out, label, listing)
    return runs


def run_shard(spec: str, out: str, index: int, count: int, quick: bool = False, threads: int = 1) -> str:
    """``qpath run SPEC --shard INDEX/COUNT --out OUT``: one slice of the spec's built-in jobs,
    written losslessly under ``OUT/shards/`` (docs/commands.md, "Sharded sweeps"). Returns the
    slice's name; a failure raises ``RuntimeError`` with the command line's message."""
    args = ["run", spec, "--shard", f"{index}/{count}", "--out", out, "--threads", str(threads)]
    _qpath(args + (["--quick"] if quick else []), RuntimeError)
    return f"{index}/{count}"


def reproduce(
    spec: str | os.PathLike,
    out: str | os.PathLike,
    executor: Any = None,
    shards: int = 2,
    quick: bool = False,
) -> Path:
    """qpath's own learners on ``executor``: the spec's ``run --shard I/N`` slices as tasks (in
    this process one after the other when ``None``), then ``qpath merge`` of them into ``out``.
    The outputs are those of a local ``qpath run SPEC --out OUT``, byte for byte, wall times
    (``*_timing.csv``) and the recording's row ids aside. Every worker needs the qpath binary
    and sees ``out`` (one machine, or a shared folder)."""
    spec, out = os.fspath(Path(spec).resolve()), Path(out).resolve()
    staged = out / ".qpath-shards"
    args = [(spec, os.fspath(staged), i, shards, quick) for i in range(shards)]
    if executor is None:
        for a in args:
            run_shard(*a)
    else:
        list(executor.map(run_shard, *zip(*args)))
    _qpath(["merge", os.fspath(staged / "shards"), "--spec", spec, "--out", os.fspath(out)], RuntimeError)
    shutil.rmtree(staged)
    return out
