"""qpath from Python: tabular RL path planning on grid maps, with a Rust core.

The paper's packaging workshop and any grid map as Gymnasium environments, registered on
import::

    import gymnasium, qpath
    env = gymnasium.make("qpath/Workshop-v0")
    obs, info = env.reset(seed=0)

=====================================  ==================================================
``qpath/Workshop-v0``                  the reconstructed 30x30 workshop, start (23,22), goal (9,3)
``qpath/WorkshopOpen-v0``              the same with two doorways: no trap between start and goal
``qpath/DynamicWorkshop-v0``           the same among the six movers of Fig. 3 (traffic seeded by reset)
``qpath/Grid-v0``                      a MovingAI ``.map`` file (``map=PATH``) or a generated family
                                       (``family``, ``size``, ``density``, ``seed``), ``start``, ``goal``
=====================================  ==================================================

Observations are ``Discrete(width * height)`` (the robot's cell ``y * width + x``, as in
FrozenLake), actions 4 (up, down, left, right) or 8 (then the diagonals) by ``connectivity``.
The reward is the paper's: +1 at the goal, -1 for moving into an obstacle, the border or a
mover, 0 otherwise. ``collision="stay"`` keeps the robot in place, ``"terminate"`` ends the
episode. ``info`` has ``cell`` (x, y) and ``collided``.

The Rust side: :func:`load_map`, :func:`parse_map`, :func:`generate_map`, :func:`plan`,
:func:`oracle`, :func:`train` and :func:`train_seeds` (any learner of :data:`LEARNERS`, the
same names and parameters as ``qpath train``, listed with their defaults by :func:`learners`;
a bad one raises ``ValueError`` with the command line's message).

Other methods enter the benchmark through :mod:`qpath.benchmark`, which runs any agent on a
spec's tasks under the suite's run protocol (``docs/protocol.md``), with the suite's greedy check
(:meth:`EnvCore.greedy_path`, :meth:`EnvCore.greedy_reaches_within`) and, for agents that want
the built-in learners' random numbers, their generator (:class:`Rng`, :func:`splitmix64`).
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium

from ._qpath import EnvCore, Map, MapError, Rng, experiment_file, parse_map, splitmix64
from ._qpath import generate_map as _generate_map
from ._qpath import load_map as _load_map
from ._qpath import oracle as _oracle
from ._qpath import plan as _plan
from ._qpath import train as _train
from ._qpath import common_params, learners

#: Every learner's name, from the registry (``learners()`` has their parameters).
LEARNERS = tuple(learner["name"] for learner in learners())

__all__ = [
    "Map",
    "MapError",
    "load_map",
    "parse_map",
    "generate_map",
    "plan",
    "oracle",
    "train",
    "train_seeds",
    "learners",
    "common_params",
    "LEARNERS",
    "EnvCore",
    "Rng",
    "splitmix64",
    "experiment_file",
]

from . import _checks

# Names the core checks itself (learners, planners, connectivity, collision) are left to it:
# its messages are the command line's. These two it would not name.
BACKENDS = ("auto", "scalar", "avx2", "avx512")
NEAR_ZERO = ("auto", "emulated", "hardware")


def load_map(path: str | os.PathLike) -> Map:
    """A MovingAI ``.map`` file or a plain ASCII map (``.`` free, ``#`` blocked) as a
    :class:`Map`; a bad file raises :class:`MapError` naming the file and line."""
    return _load_map(_checks.path("path", path))


def generate_map(family: str, width: int, height: int, density: float | None = None, seed: int = 0) -> Map:
    """A generated map of ``family`` (``random`` with ``density`` in [0, 1), ``maze``, ``rooms``,
    ``warehouse``), the same map a spec's ``[[maps]]`` set and ``qpath generate`` make."""
    _checks.choice("family", _checks.text("family", family), ("random", "maze", "rooms", "warehouse"))
    width = _checks.integer("width", width, minimum=1)
    height = _checks.integer("height", height, minimum=1)
    if density is not None:
        density = _checks.number("density", density)
    return _generate_map(family, width, height, density, _checks.integer("seed", seed))


def _as_map(map: Any) -> Map:
    return map if isinstance(map, Map) else load_map(_checks.path("map", map))


def plan(map: Map | str | os.PathLike, start, goal, connectivity: int = 4, planner: str = "astar") -> dict:
    """Shortest path from ``start`` to ``goal`` (cells as ``(x, y)``) with ``astar``, ``dijkstra``,
    ``bfs`` or ``jps`` (jump point search; A* on 4-connected grids). Returns
    ``{"found": bool, "length": float | None, "path": [(x, y), ...]}``, what ``qpath plan``
    prints."""
    start, goal = _checks.cell("start", start), _checks.cell("goal", goal)
    return _plan(_as_map(map), start, goal, connectivity, planner)


def oracle(map: Map | str | os.PathLike, goal, connectivity: int = 4):
    """The exact optimal length from every cell to ``goal`` as a float array of shape
    (height, width), indexed ``[y, x]``; ``inf`` where the goal cannot be reached."""
    goal = _checks.cell("goal", goal)
    return _oracle(_as_map(map), goal, connectivity)


def _param_text(value: Any) -> str:
    # repr() of a float is its shortest round-trip form, so Rust parses back the same double.
    return repr(value) if isinstance(value, float) else str(value)


def train(
    map: Map | str | os.PathLike,
    start,
    goal,
    algo: str,
    episodes: int = 5000,
    seed: int = 0,
    *,
    connectivity: int = 4,
    collision: str = "stay",
    step_cap: int = 1000,
    eval_every: int = 10,
    near_zero: str = "auto",
    **params: Any,
) -> dict:
    """Trains one learner, exactly as ``qpath train`` with the same arguments does (bit for bit).

    ``algo`` is one of {learners}; ``params`` are its parameters (``alpha=0.1``,
    ``reduction="safe"``, ...; ``learners()`` lists each learner's), defaults the paper's
    (alpha 0.01, gamma 0.9, epsilon 0.1). ``near_zero`` is how updates near
    zero do their arithmetic (``"auto"``, ``"emulated"``, ``"hardware"``; the same bits either
    way, only the speed differs). Returns ``algo``, ``episodes``, ``seed``, ``env_steps``,
    ``greedy_path_length`` (None when the greedy policy does not reach the goal),
    ``optimal_length``, ``converged_episode`` (the first episode after which the greedy path
    stayed optimal to the end, checked after every episode; ``eval_every`` does not change it),
    ``wall_s`` and ``q``, the Q table as an array of shape (n_states, n_actions)."""
    return train_seeds(
        map, start, goal, algo, episodes, [_checks.integer("seed", seed)],
        connectivity=connectivity, collision=collision, step_cap=step_cap,
        eval_every=eval_every, backend="scalar", near_zero=near_zero, **params,
    )[0]


train.__doc__ = train.__doc__.format(learners=", ".join(LEARNERS))


def train_seeds(
    map: Map | str | os.PathLike,
    start,
    goal,
    algo: str,
    episodes: int,
    seeds,
    *,
    connectivity: int = 4,
    collision: str = "stay",
    step_cap: int = 1000,
    eval_every: int = 10,
    backend: str = "auto",
    near_zero: str = "auto",
    **params: Any,
) -> list[dict]:
    """Trains one run per seed of ``seeds``, each the run ``train`` gives for that seed (bit for
    bit), stepped as lanes of one core: ``backend`` names the loop that steps them
    (``"auto"``, the widest vector kernel of this CPU; ``"scalar"``, ``"avx2"``, ``"avx512"``),
    which changes only the speed. Returns ``train``'s dict per seed, in the order of ``seeds``."""
    start, goal = _checks.cell("start", start), _checks.cell("goal", goal)
    _checks.text("algo", algo)
    episodes = _checks.integer("episodes", episodes, minimum=1)
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
        raise TypeError(f"seeds must be a list of integers, found {seeds!r}")
    seeds = [_checks.integer("seeds[]", seed) for seed in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    step_cap = _checks.integer("step_cap", step_cap, minimum=1)
    eval_every = _checks.integer("eval_every", eval_every, minimum=1)
    _checks.choice("backend", backend, BACKENDS)
    _checks.choice("near_zero", near_zero, NEAR_ZERO)
    pairs = [(key, _param_text(value)) for key, value in params.items()]
    return _train(
        _as_map(map),
        start,
        goal,
        algo,
        episodes,
        seeds,
        connectivity,
        collision,
        step_cap,
        eval_every,
        pairs,
        backend,
        near_zero,
    )


def _register() -> None:
    from .envs import STEP_CAP

    for env_id, entry in [
        ("qpath/Workshop-v0", "qpath.envs:WorkshopEnv"),
        ("qpath/WorkshopOpen-v0", "qpath.envs:WorkshopOpenEnv"),
        ("qpath/DynamicWorkshop-v0", "qpath.envs:DynamicWorkshopEnv"),
        ("qpath/Grid-v0", "qpath.envs:GridEnv"),
    ]:
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry, max_episode_steps=STEP_CAP)


_register()
