"""What qpath.benchmark costs per env step, against the loops an author would write by hand.

One task (the open workshop, the paper's settings, 200 episodes), one agent (the pure-Python
Q-learning of tests/test_benchmark.py, drawing from qpath.Rng), three loops, each calling the
same greedy check (EnvCore.greedy_reaches_within) after every episode:

1. qpath.benchmark.run_task: the harness, with its per-episode bookkeeping;
2. a bare loop over the same transition table (EnvCore.transitions), no bookkeeping;
3. a bare loop stepping the Gymnasium environment (qpath/WorkshopOpen-v0), as gymnasium.make
   builds it (wrappers included).

    QPATH_BIN=target/release/qpath python crates/python/bench/harness.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import gymnasium

import qpath
import qpath.benchmark as bench

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "crates" / "python" / "tests"))
from test_benchmark import ReplicaQL  # noqa: E402


def task() -> dict:
    listing = bench.tasks(ROOT / "experiments" / "fig1-open.toml", quick=True)
    return dict(listing["tasks"][0], episodes=200)


def harness(t: dict) -> tuple[float, int]:
    started = time.perf_counter()
    run = bench.run_task(t, lambda task, seed: ReplicaQL(task, seed, alpha=0.01))
    return time.perf_counter() - started, run["env_steps"]


def bare_table(t: dict) -> tuple[float, int]:
    core = qpath.EnvCore(qpath.parse_map(t["map"], "m"), tuple(t["start"]), tuple(t["goal"]), 4, "stay", [])
    table, agent, bound = core.transitions(), ReplicaQL(t, t["seed"], alpha=0.01), t["optimal_length"]
    steps = 0
    started = time.perf_counter()
    for _ in range(t["episodes"]):
        state = core.start
        for _ in range(t["step_cap"]):
            action = agent.act(state)
            nxt, reward, terminal = table[state][action]
            agent.learn(state, action, reward, nxt, terminal)
            state, steps = nxt, steps + 1
            if terminal:
                break
        core.greedy_reaches_within(agent.q_table(), bound)
    return time.perf_counter() - started, steps


def bare_gymnasium(t: dict) -> tuple[float, int]:
    env = gymnasium.make("qpath/WorkshopOpen-v0", max_episode_steps=t["step_cap"])
    core = env.unwrapped._core
    agent, bound = ReplicaQL(t, t["seed"], alpha=0.01), t["optimal_length"]
    steps = 0
    started = time.perf_counter()
    for episode in range(t["episodes"]):
        obs, _ = env.reset(seed=episode)
        while True:
            action = agent.act(obs)
            nxt, reward, terminated, truncated, _ = env.step(action)
            agent.learn(obs, action, reward, nxt, terminated)
            obs, steps = nxt, steps + 1
            if terminated or truncated:
                break
        core.greedy_reaches_within(agent.q_table(), bound)
    return time.perf_counter() - started, steps


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    t = task()
    for name, loop in [("harness", harness), ("bare loop, table", bare_table), ("bare loop, Gymnasium", bare_gymnasium)]:
        per_step = []
        for _ in range(args.repeats):
            seconds, steps = loop(t)
            per_step.append(1e6 * seconds / steps)
        print(f"{name}: {statistics.median(per_step):.2f} µs per env step (median of {args.repeats}; "
              f"{min(per_step):.2f}–{max(per_step):.2f})")


if __name__ == "__main__":
    main()
