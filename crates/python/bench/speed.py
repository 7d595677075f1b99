"""Speed across the Python boundary, measured side by side in one run.

1. The same tabular Q-learning agent, written in Python, stepping qpath/Workshop-v0 and
   FrozenLake-v1 through gymnasium.make (wrappers included): microseconds per env step.
2. qpath.train from Python against `qpath bench` (the CLI) on the workshop: ns per env step.

    python crates/python/bench/speed.py [--qpath target/release/qpath] [--steps 200000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import time
from pathlib import Path

import gymnasium

import qpath

ROOT = Path(__file__).resolve().parents[3]
WORKSHOP = ROOT / "experiments" / "maps" / "workshop.map"


def python_agent(env_id: str, steps: int, **kwargs) -> float:
    """Microseconds per env step of epsilon-greedy Q-learning in plain Python."""
    env = gymnasium.make(env_id, **kwargs)
    n_actions = env.action_space.n
    q = [[0.0] * n_actions for _ in range(env.observation_space.n)]
    rng = random.Random(0)
    alpha, gamma, epsilon = 0.1, 0.9, 0.1
    obs, _ = env.reset(seed=0)
    started = time.perf_counter()
    for _ in range(steps):
        row = q[obs]
        if rng.random() < epsilon:
            action = rng.randrange(n_actions)
        else:
            best = max(row)
            action = rng.choice([a for a in range(n_actions) if row[a] == best])
        nxt, reward, terminated, truncated, _ = env.step(action)
        target = reward if terminated else reward + gamma * max(q[nxt])
        row[action] += alpha * (target - row[action])
        obs = nxt
        if terminated or truncated:
            obs, _ = env.reset()
    return (time.perf_counter() - started) / steps * 1e6


def train_vs_bench(binary: str, episodes: int, repeats: int) -> tuple[float, float, int]:
    """Median ns per env step of qpath.train (one greedy evaluation at the end) and of
    `qpath bench` over the same number of steps, run alternately `repeats` times (the machine
    is shared, so one pair can be off by 50%)."""
    python_ns, cli_ns = [], []
    for _ in range(repeats):
        run = qpath.train(WORKSHOP, (23, 22), (9, 3), "q-learning", episodes=episodes, seed=0, eval_every=episodes)
        python_ns.append(run["wall_s"] * 1e9 / run["env_steps"])
        out = subprocess.run(
            [binary, "bench", "--map", str(WORKSHOP), "--start", "23,22", "--goal", "9,3", "--algo", "q-learning",
             "--steps", str(run["env_steps"])],
            capture_output=True, text=True, check=True,
        )
        cli_ns.append(json.loads(out.stdout)["ns_per_step"])
    return statistics.median(python_ns), statistics.median(cli_ns), run["env_steps"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--qpath", default=os.environ.get("QPATH_BIN", str(ROOT / "target/release/qpath")))
    parser.add_argument("--steps", type=int, default=200_000, help="Python agent steps per environment")
    parser.add_argument("--episodes", type=int, default=50_000, help="qpath.train episodes")
    parser.add_argument("--repeats", type=int, default=7, help="alternating train/bench pairs")
    args = parser.parse_args()

    rows = [
        ("qpath/Workshop-v0", {}),
        ("FrozenLake-v1 (slippery, 4x4)", {"id": "FrozenLake-v1"}),
        ("FrozenLake-v1 (is_slippery=False)", {"id": "FrozenLake-v1", "is_slippery": False}),
        ("FrozenLake8x8-v1 (slippery)", {"id": "FrozenLake8x8-v1"}),
    ]
    print(f"Python Q-learning agent through gymnasium.make, {args.steps} steps each:")
    for label, kwargs in rows:
        kwargs = dict(kwargs)
        env_id = kwargs.pop("id", label)
        print(f"  {label:36s} {python_agent(env_id, args.steps, **kwargs):6.2f} us/step")
    if Path(args.qpath).exists():
        python_ns, cli_ns, steps = train_vs_bench(args.qpath, args.episodes, args.repeats)
        print(f"q-learning on the workshop, {steps} env steps, median of {args.repeats}:")
        print(f"  qpath.train (Python)  {python_ns:6.1f} ns/step")
        print(f"  qpath bench (CLI)     {cli_ns:6.1f} ns/step   ratio {python_ns / cli_ns:.3f}")
    else:
        print(f"{args.qpath} not found: build it (cargo build --release) or pass --qpath")


if __name__ == "__main__":
    main()
