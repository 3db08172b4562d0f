"""Seeded multi-UGV avoidance instances for CBCA tests and benchmarks (grid, starts, goals)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission.conflicts import Cell
from models.errors import PlanningError

LAYOUTS = ("open", "corridor", "crossing", "swap")


@dataclass(frozen=True)
class CbcaInstance:
    """A multi-UGV avoidance problem: a grid and distinct start and goal cells per agent."""

    layout: str
    blocked: np.ndarray
    starts: tuple[Cell, ...]
    goals: tuple[Cell, ...]


def _free_cells(blocked: np.ndarray, mask: np.ndarray | None = None) -> list[Cell]:
    ok = ~blocked if mask is None else (~blocked & mask)
    return [(int(r), int(c)) for r, c in np.argwhere(ok)]


def _pick(rng: np.random.Generator, cells: list[Cell], k: int, taken: set[Cell]) -> list[Cell]:
    pool = [c for c in cells if c not in taken]
    if len(pool) < k:
        raise PlanningError(f"only {len(pool)} free cells for {k} agents")
    idx = rng.choice(len(pool), size=k, replace=False)
    return [pool[int(i)] for i in idx]


def make_instance(rng: np.random.Generator, *, layout: str, size: int, n_agents: int) -> CbcaInstance:
    """Draw a seeded ``size x size`` instance with ``n_agents`` UGVs, every goal reachable.

    Layouts: ``"open"`` (10 % random obstacles, random starts and goals), ``"corridor"`` (two rooms
    joined by a 1- or 2-cell corridor with side bays; agents cross head-on), ``"crossing"`` (two
    2-cell corridors crossing in a plus; agents go to the opposite arm), ``"swap"`` (5 % obstacles;
    agents in pairs exchange their cells).
    """
    from mission.astar import astar

    if layout not in LAYOUTS:
        raise PlanningError(f"unknown layout {layout!r}; expected one of {list(LAYOUTS)}")
    n = int(size)
    for _attempt in range(50):
        blocked = np.zeros((n, n), dtype=bool)
        cols = np.arange(n)[None, :]
        if layout == "open":
            blocked = rng.random((n, n)) < 0.10
            free = _free_cells(blocked)
            starts = _pick(rng, free, n_agents, set())
            goals = _pick(rng, free, n_agents, set())
        elif layout == "swap":
            blocked = rng.random((n, n)) < 0.05
            free = _free_cells(blocked)
            cells = _pick(rng, free, n_agents + n_agents % 2, set())
            starts, goals = [], []
            for k in range(0, n_agents, 2):
                a, b = cells[k], cells[k + 1]
                starts += [a, b]
                goals += [b, a]
            starts, goals = starts[:n_agents], goals[:n_agents]
            if n_agents % 2:  # an odd agent out goes somewhere else
                goals[-1] = _pick(rng, free, 1, set(goals))[0]
        elif layout == "corridor":
            room = max(3, n // 5)
            width = int(rng.integers(1, 3))
            mid = n // 2
            blocked[:] = True
            blocked[:, :room] = False
            blocked[:, n - room :] = False
            blocked[mid : mid + width, :] = False
            for c in range(room + 2, n - room - 1, int(rng.integers(3, 7))):
                blocked[mid + width, c] = False  # a bay to step aside into
            left = _free_cells(blocked, np.broadcast_to(cols < room, (n, n)))
            right = _free_cells(blocked, np.broadcast_to(cols >= n - room, (n, n)))
            half = (n_agents + 1) // 2
            s_left = _pick(rng, left, half, set())
            s_right = _pick(rng, right, n_agents - half, set())
            g_right = _pick(rng, right, half, set(s_right))
            g_left = _pick(rng, left, n_agents - half, set(s_left))
            starts, goals = s_left + s_right, g_right + g_left
        else:  # crossing
            mid = n // 2
            blocked[:] = True
            blocked[mid - 1 : mid + 1, :] = False
            blocked[:, mid - 1 : mid + 1] = False
            ends = {
                "w": [(mid - 1 + k, c) for k in range(2) for c in range(0, 3)],
                "e": [(mid - 1 + k, c) for k in range(2) for c in range(n - 3, n)],
                "s": [(r, mid - 1 + k) for k in range(2) for r in range(0, 3)],
                "n": [(r, mid - 1 + k) for k in range(2) for r in range(n - 3, n)],
            }
            opposite = {"w": "e", "e": "w", "s": "n", "n": "s"}
            order = [str(a) for a in rng.permutation(["w", "e", "s", "n"])]
            starts, goals = [], []
            for k in range(n_agents):
                arm = order[k % 4]
                starts += _pick(rng, ends[arm], 1, set(starts))
                goals += _pick(rng, ends[opposite[arm]], 1, set(goals))
        if len(set(starts)) < n_agents or len(set(goals)) < n_agents:
            continue
        if all(astar(blocked, s, g) is not None for s, g in zip(starts, goals, strict=True)):
            return CbcaInstance(layout, blocked, tuple(starts), tuple(goals))
    raise PlanningError(f"could not draw a solvable {layout} instance of {n}x{n} with {n_agents} agents")
