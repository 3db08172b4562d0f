"""Seeded random auction instances (agents, tasks, comm graph) for the IACA tests and benchmarks.

One generator, so every test and benchmark draws its teams the same way: per agent its kind
(``uav``/``ugv``), start (x, y) uniform in ``[0, extent_m]`` metres, speed (m/s; drawn only when
``speed`` is a function of the generator) and bundle limit in ``[1, max_bundle]``; per task its kind
(``uav``/``ugv``/``any``), position and profit uniform in ``profit``. The draws come in that order
from the one generator handed in, so an instance is fixed by the generator's state.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mission.bids import BidAgent, BidTask
from mission.comm import TOPOLOGIES, CommGraph, make_comm_graph


def random_team(
    rng: np.random.Generator,
    n_agents: int,
    n_tasks: int,
    *,
    extent_m: float = 60.0,
    max_bundle: int = 4,
    speed: float | Callable[[np.random.Generator], float] = 1.0,
    profit: tuple[float, float] = (20.0, 200.0),
) -> tuple[list[BidAgent], list[BidTask]]:
    """``n_agents`` agents and ``n_tasks`` tasks drawn from ``rng`` (see the module docstring)."""
    agents = [
        BidAgent(
            i,
            f"a{i}",
            str(rng.choice(["uav", "ugv"])),
            tuple(rng.uniform(0, extent_m, 2)),
            float(speed(rng)) if callable(speed) else float(speed),
            int(rng.integers(1, max_bundle + 1)),
        )
        for i in range(n_agents)
    ]
    tasks = [
        BidTask(
            j,
            f"t{j}",
            str(rng.choice(["uav", "ugv", "any"])),
            tuple(rng.uniform(0, extent_m, 2)),
            float(rng.uniform(*profit)),
        )
        for j in range(n_tasks)
    ]
    return agents, tasks


def random_topology_graph(rng: np.random.Generator, n_agents: int) -> CommGraph:
    """A comm graph of a topology drawn from ``rng`` (every one but ``explicit``), then built from it."""
    topology = str(rng.choice(sorted(set(TOPOLOGIES) - {"explicit"})))
    return make_comm_graph(topology, n_agents, rng=rng)
