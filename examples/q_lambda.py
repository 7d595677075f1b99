"""Watkins' Q(λ) with replacing eligibility traces: a tabular method qpath does not build in,
run on a spec's tasks through qpath.benchmark under the suite's run protocol.

    python examples/q_lambda.py experiments/fig1-open.toml --quick --out runs/q-lambda

The runs land in OUT in the suite's columns (runs.csv, episodes.csv, evaluations.csv,
tasks.json); the summary printed at the end uses the suite's convergence rule, because the
harness checks the greedy policy with the suite's own code after every episode.
"""

from __future__ import annotations

import argparse
import statistics
import sys

import numpy as np

import qpath.benchmark as bench
from qpath import Rng


class QLambda:
    """Watkins' Q(λ): traces decay by γλ after a greedy action and are cut after an exploratory
    one, so the update stays off-policy like Q-learning's (Sutton and Barto 2018, §12.10). The
    traces are a dict of the pairs still above a cut-off, so a step costs what it touches, not
    the whole table."""

    CUTOFF = 1e-6

    def __init__(self, task, seed, alpha=0.5, gamma=0.9, epsilon=0.1, lam=0.8):
        self.n_actions = task["connectivity"]
        self.q = [[0.0] * self.n_actions for _ in range(task["width"] * task["height"])]
        self.trace: dict[tuple[int, int], float] = {}
        self.rng = Rng(seed)
        self.alpha, self.gamma, self.epsilon, self.lam = alpha, gamma, epsilon, lam
        self.greedy_step = True

    def begin_episode(self, episode):
        self.trace.clear()

    def act(self, state):
        bits = self.rng.next_u64()
        row = self.q[state]
        top = max(row)
        best = [a for a in range(self.n_actions) if row[a] == top]
        candidates = range(self.n_actions) if Rng.unit(bits) < self.epsilon else best
        action = candidates[Rng.pick(bits, len(candidates))]
        self.greedy_step = action in best
        return action

    def learn(self, state, action, reward, next_state, terminated):
        target = reward if terminated else reward + self.gamma * max(self.q[next_state])
        delta = target - self.q[state][action]
        for a in range(self.n_actions):  # replacing traces: the state's other actions reset
            self.trace.pop((state, a), None)
        self.trace[(state, action)] = 1.0
        for (s, a), e in self.trace.items():
            self.q[s][a] += self.alpha * delta * e
        if not self.greedy_step:
            self.trace.clear()
            return
        decay = self.gamma * self.lam
        self.trace = {k: e * decay for k, e in self.trace.items() if e * decay > self.CUTOFF}

    def q_table(self):
        return np.array(self.q)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    runs = bench.run(args.spec, QLambda, out=args.out, quick=args.quick, label="Q(λ)")
    by_task: dict[str, list[dict]] = {}
    for run in runs:
        by_task.setdefault(run["task"], []).append(run)
    print("| task | converged seeds | median converged episode | final greedy length (mean) |")
    print("|---|---|---|---|")
    for task, mine in by_task.items():
        episodes = [r["converged_episode"] for r in mine if r["converged_episode"] is not None]
        lengths = [r["final_length"] for r in mine if r["final_length"] is not None]
        median = statistics.median(episodes) if 2 * len(episodes) >= len(mine) else None
        print(
            f"| {task} | {len(episodes)}/{len(mine)} | {'—' if median is None else median} | "
            f"{statistics.fmean(lengths) if lengths else '—'} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
