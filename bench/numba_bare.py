"""The bare Q-learning loop of `qpath_algorithms::yardstick::bare_q_learning`, written for numba.

The issue-15 yardstick from the Python side: the same MDP (a MovingAI map, 4-connected moves,
+1 at the goal, -1 for a move into a wall or the border with the robot staying put, episodes
restarting at the step cap), the same work per step (one 64-bit draw from xoshiro256++,
epsilon-greedy with random ties, one Q-learning update, alpha = 0.01, gamma = 0.9,
epsilon = 0.1) and no bookkeeping. Prints one JSON line with ns per env step, to set beside
`qpath bench --algo q-learning --bare` on the same map. Run it with `just numba` (a venv under
target/ gets numba and numpy).

    python bench/numba_bare.py --map M.map [--start X,Y --goal X,Y] [--steps N] [--step-cap C]
"""

import argparse
import json
import time

import numpy as np
from numba import njit, uint64

MOVES = ((0, -1), (0, 1), (-1, 0), (1, 0))  # up, down, left, right, as in qpath


def load_map(path):
    lines = open(path).read().splitlines()
    height = int(lines[1].split()[1])
    width = int(lines[2].split()[1])
    rows = lines[4 : 4 + height]
    free = np.array([[c in ".GS" for c in row[:width]] for row in rows], dtype=bool)
    return free


def bfs_depths(free, source):
    height, width = free.shape
    depth = {source: 0}
    frontier = [source]
    while frontier:
        following = []
        for s in frontier:
            x, y = s % width, s // width
            for dx, dy in MOVES:
                tx, ty = x + dx, y + dy
                t = ty * width + tx
                if 0 <= tx < width and 0 <= ty < height and free[ty, tx] and t not in depth:
                    depth[t] = depth[s] + 1
                    following.append(t)
        frontier = following
    return depth


def far_endpoints(free):
    """qpath's `far_endpoints`: in the largest 4-connected component, the cell with the least
    x + y, and the cell farthest from it by BFS (the least index among the farthest)."""
    width = free.shape[1]
    cells = [i for i in range(free.size) if free.flat[i]]
    seen, largest = set(), []
    for c in cells:
        if c not in seen:
            component = list(bfs_depths(free, c))
            seen.update(component)
            if len(component) > len(largest):
                largest = component
    start = min(largest, key=lambda i: (i % width + i // width, i))
    depth = bfs_depths(free, start)
    far = max(depth.values())
    goal = min(i for i, d in depth.items() if d == far)
    return start, goal


def transitions(free, goal):
    height, width = free.shape
    n = width * height
    nxt = np.zeros((n, 4), dtype=np.int64)
    reward = np.zeros((n, 4), dtype=np.float64)
    terminal = np.zeros((n, 4), dtype=np.bool_)
    for s in range(n):
        x, y = s % width, s // width
        for a, (dx, dy) in enumerate(MOVES):
            tx, ty = x + dx, y + dy
            if 0 <= tx < width and 0 <= ty < height and free[ty, tx]:
                t = ty * width + tx
                nxt[s, a] = t
                if t == goal:
                    reward[s, a], terminal[s, a] = 1.0, True
            else:
                nxt[s, a], reward[s, a] = s, -1.0
    return nxt, reward, terminal


@njit(cache=False)
def rotl(x, k):
    return (x << uint64(k)) | (x >> uint64(64 - k))


@njit(cache=False)
def bare(nxt, reward, terminal, start, steps, step_cap, seed):
    n_actions = 4
    q = np.zeros(nxt.shape[0] * n_actions)
    # xoshiro256++ seeded by splitmix64, as rand's Xoshiro256PlusPlus::seed_from_u64.
    s = np.zeros(4, dtype=np.uint64)
    z = uint64(seed)
    for i in range(4):
        z = z + uint64(0x9E3779B97F4A7C15)
        x = z
        x = (x ^ (x >> uint64(30))) * uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> uint64(27))) * uint64(0x94D049BB133111EB)
        s[i] = x ^ (x >> uint64(31))
    alpha, gamma, epsilon = 0.01, 0.9, 0.1
    state, in_episode = start, 0
    ties = np.zeros(n_actions, dtype=np.int64)
    for _ in range(steps):
        bits = rotl(s[0] + s[3], 23) + s[0]
        t = s[1] << uint64(17)
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = rotl(s[3], 45)
        low = np.int64(bits & uint64(0x7FF))
        base = state * n_actions
        if np.float64(bits >> uint64(11)) / 9007199254740992.0 < epsilon:
            action = (low * n_actions) >> 11
        else:
            best = q[base]
            for a in range(1, n_actions):
                best = max(best, q[base + a])
            n_ties = 0
            for a in range(n_actions):
                if q[base + a] == best:
                    ties[n_ties] = a
                    n_ties += 1
            action = ties[(low * n_ties) >> 11]
        nx = nxt[state, action]
        if terminal[state, action]:
            target = reward[state, action]
        else:
            b = nx * n_actions
            nb = q[b]
            for a in range(1, n_actions):
                nb = max(nb, q[b + a])
            target = reward[state, action] + gamma * nb
        q[base + action] += alpha * (target - q[base + action])
        in_episode += 1
        if terminal[state, action] or in_episode == step_cap:
            in_episode = 0
            state = start
        else:
            state = nx
    return q.sum()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", required=True)
    parser.add_argument("--start", help="X,Y (default: qpath's far endpoints, as `qpath bench`)")
    parser.add_argument("--goal", help="X,Y")
    parser.add_argument("--steps", type=int, default=50_000_000)
    parser.add_argument("--step-cap", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    free = load_map(args.map)
    width = free.shape[1]
    if args.start and args.goal:
        (sx, sy), (gx, gy) = (map(int, p.split(",")) for p in (args.start, args.goal))
        start, goal = sy * width + sx, gy * width + gx
    else:
        start, goal = far_endpoints(free)
    nxt, reward, terminal = transitions(free, goal)
    bare(nxt, reward, terminal, start, 1000, args.step_cap, args.seed)  # compile
    began = time.perf_counter()
    checksum = bare(nxt, reward, terminal, start, args.steps, args.step_cap, args.seed)
    elapsed = time.perf_counter() - began
    print(json.dumps({
        "loop": "numba-bare-q-learning",
        "map": args.map,
        "start": [start % width, start // width],
        "goal": [goal % width, goal // width],
        "steps": args.steps,
        "ns_per_step": 1e9 * elapsed / args.steps,
        "checksum": checksum,
    }))


if __name__ == "__main__":
    main()
