"""Seeded random allocation instances (a team, its tasks, a comm graph) for IACA tests and benchmarks.

:func:`random_team` is the one generator: the IACA invariant and fault tests, the optimum tests and
``scripts/bench_mission_iaca.py`` each call it with their own sizes, tile and draws. Every count or
value is either fixed or drawn from the generator handed in, in one documented order, so a seed
always gives the same instance:

1. the number of agents, then of tasks (when given as ranges);
2. per agent: its kind (``kinds="random"``), its (x, y) start, its speed (when a range or choice),
   its bundle limit (when a range);
3. per task: its kind (``kinds="random"``), its (x, y) position, its profit;
4. the topology (``topology="any"``), then the comm graph's own draws.

Units: metres, metres per second.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mission.bids import BidAgent, BidTask
from mission.comm import TOPOLOGIES, CommGraph, make_comm_graph
from models.errors import InputError

Count = int | tuple[int, int]
"""A fixed count, or an inclusive (low, high) range drawn with ``rng.integers``."""


def _count(rng: np.random.Generator, n: Count) -> int:
    if isinstance(n, tuple):
        return int(rng.integers(n[0], n[1] + 1))
    return int(n)


def _speed(rng: np.random.Generator, speed: float | tuple[float, float] | Sequence[float]) -> float:
    if isinstance(speed, tuple):
        return float(rng.uniform(speed[0], speed[1]))
    if isinstance(speed, Sequence):
        return float(rng.choice(list(speed)))
    return float(speed)


def random_team(
    rng: np.random.Generator,
    *,
    agents: Count,
    tasks: Count,
    tile_m: float,
    kinds: str = "random",
    speed: float | tuple[float, float] | Sequence[float] = 1.0,
    bundle_limit: Count | str = (1, 4),
    profit: tuple[float, float] = (20.0, 200.0),
    topology: str = "any",
) -> tuple[list[BidAgent], list[BidTask], CommGraph]:
    """Draw agents, tasks and a comm graph on a ``tile_m`` x ``tile_m`` m square.

    ``kinds``: ``"random"`` draws each agent's kind from uav/ugv and each task's from uav/ugv/any;
    ``"cycle"`` alternates them by index (agents ugv, uav, ...; tasks uav, ugv, any, ...).
    ``speed``: a fixed m/s, a (low, high) range (uniform) or a list to choose from.
    ``bundle_limit``: fixed, an inclusive range, or ``"fit"`` (ceil(tasks / agents): room for every
    task). ``profit``: the (low, high) range of task profits. ``topology``: a name of
    :data:`mission.comm.TOPOLOGIES`, or ``"any"`` to draw one (``explicit`` excluded).
    """
    if kinds not in ("random", "cycle"):
        raise InputError(f"expected 'random' or 'cycle', got {kinds!r}", field="kinds")
    if isinstance(bundle_limit, str) and bundle_limit != "fit":
        raise InputError(f"expected a count, a range or 'fit', got {bundle_limit!r}", field="bundle_limit")
    m, t = _count(rng, agents), _count(rng, tasks)
    fit = max(1, math.ceil(t / m)) if m else 1
    team = []
    for i in range(m):
        kind = str(rng.choice(["uav", "ugv"])) if kinds == "random" else ("uav" if i % 2 else "ugv")
        xy = tuple(rng.uniform(0, tile_m, 2))
        v = _speed(rng, speed)
        limit = fit if isinstance(bundle_limit, str) else _count(rng, bundle_limit)
        team.append(BidAgent(i, f"a{i}", kind, xy, v, limit))
    task_kinds = ("uav", "ugv", "any")
    jobs = []
    for j in range(t):
        kind = str(rng.choice(list(task_kinds))) if kinds == "random" else task_kinds[j % 3]
        xy = tuple(rng.uniform(0, tile_m, 2))
        jobs.append(BidTask(j, f"t{j}", kind, xy, float(rng.uniform(profit[0], profit[1]))))
    if topology == "any":
        topology = str(rng.choice(sorted(set(TOPOLOGIES) - {"explicit"})))
    return team, jobs, make_comm_graph(topology, m, rng=rng)
