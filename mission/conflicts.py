"""Grid conflicts between UGVs moving one cell per tick: vertex, swap and cross (thesis 2.3.3).

A *vertex* conflict is two agents on one cell at one tick, a *swap* two agents exchanging cells
between two ticks and a *cross* (an extension, documented in docs/planning.md) two diagonal moves
across the same 2x2 block in one tick, which would collide in its centre. CBCA
(:mod:`mission.cbca`) predicts them in shared windows; :func:`executed_conflicts` checks paths
after the fact.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from models.errors import PlanningError

Cell = tuple[int, int]
TimedCell = tuple[int, int, int]
CONFLICT_KINDS = ("vertex", "swap", "cross")


def chebyshev(a: Cell, b: Cell) -> int:
    """Cells between ``a`` and ``b`` when a diagonal step counts as one."""
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def move_conflict(a0: Cell, a1: Cell, b0: Cell, b1: Cell) -> str | None:
    """Kind of conflict between moves ``a0 -> a1`` and ``b0 -> b1`` made in one tick, or None."""
    if a1 == b1:
        return "vertex"
    if a0 != a1 and a1 == b0 and b1 == a0:
        return "swap"
    if (a0[0] != a1[0] and a0[1] != a1[1] and b0 == (a0[0], a1[1]) and b1 == (a1[0], a0[1])) or (
        a0[0] != a1[0] and a0[1] != a1[1] and b0 == (a1[0], a0[1]) and b1 == (a0[0], a1[1])
    ):
        return "cross"
    return None


def executed_conflicts(
    timed_paths: Sequence[Sequence[TimedCell]],
) -> list[tuple[str, int, int, int]]:
    """Every vertex, swap and cross conflict in executed paths, as ``(kind, i, j, tick)``.

    Each path must hold one entry per tick from 0; an agent stays on its last cell after its path
    ends.
    ``tick`` is the tick at which the agents collide (the arrival tick for swaps and crosses).
    """
    if not timed_paths:
        return []
    horizon = max(len(p) for p in timed_paths)
    pos = np.empty((len(timed_paths), horizon, 2), dtype=np.int64)
    for i, p in enumerate(timed_paths):
        arr = np.asarray([(r, c) for r, c, _ in p], dtype=np.int64)
        ticks = [t for _, _, t in p]
        if ticks != list(range(len(p))):
            raise PlanningError(
                f"timed path {i} must have one entry per tick from 0, got ticks {ticks[:8]}..."
            )
        pos[i, : len(p)] = arr
        pos[i, len(p) :] = arr[-1]
    out: list[tuple[str, int, int, int]] = []
    n = len(timed_paths)
    for i in range(n):
        for j in range(i + 1, n):
            a, b = pos[i], pos[j]
            same = np.all(a == b, axis=1)
            out += [("vertex", i, j, int(t)) for t in np.flatnonzero(same)]
            a0, a1, b0, b1 = a[:-1], a[1:], b[:-1], b[1:]
            moved = np.any(a0 != a1, axis=1)
            swap = moved & np.all(a1 == b0, axis=1) & np.all(b1 == a0, axis=1)
            out += [("swap", i, j, int(t) + 1) for t in np.flatnonzero(swap)]
            diag = (a0[:, 0] != a1[:, 0]) & (a0[:, 1] != a1[:, 1])
            c1 = (
                (b0[:, 0] == a0[:, 0])
                & (b0[:, 1] == a1[:, 1])
                & (b1[:, 0] == a1[:, 0])
                & (b1[:, 1] == a0[:, 1])
            )
            c2 = (
                (b0[:, 0] == a1[:, 0])
                & (b0[:, 1] == a0[:, 1])
                & (b1[:, 0] == a0[:, 0])
                & (b1[:, 1] == a1[:, 1])
            )
            out += [("cross", i, j, int(t) + 1) for t in np.flatnonzero(diag & (c1 | c2))]
    return out
