"""Grid conflicts between UGVs moving one cell per tick: vertex, swap and cross (thesis 2.3.3).

A *vertex* conflict is two agents on one cell at one tick, a *swap* two agents exchanging cells
between two ticks and a *cross* (an extension, documented in docs/planning.md) two diagonal moves
across the same 2x2 block in one tick, which would collide in its centre. CBCA
(:mod:`mission.cbca`) predicts them in shared windows; :func:`executed_conflicts` checks paths
after the fact.

A *corner* conflict (CBCA over messages only, :mod:`mission.distributed.cbca_agent`) is a diagonal
move with a robot in one of the two cells whose corner it cuts, at the move's start or end
(:func:`corner_conflict`; :func:`executed_corner_cuts` after the fact). On 1 m cells a diagonal
passes a corner cell's centre at 0.71 m: a Jackal (0.51 x 0.43 m, half-width 0.215 m, corner
0.33 m from its centre) standing there, 0.1 m off its centre as a stopped robot is, leaves a few
centimetres to a robot driving the diagonal (docs/distributed.md, "Cell execution").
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


def corner_cells(a0: Cell, a1: Cell) -> tuple[Cell, ...]:
    """The two cells whose shared corner the diagonal move ``a0 -> a1`` cuts (none for other moves)."""
    if a0[0] == a1[0] or a0[1] == a1[1]:
        return ()
    return (a0[0], a1[1]), (a1[0], a0[1])


def corner_conflict(a0: Cell, a1: Cell, b0: Cell, b1: Cell) -> str | None:
    """:func:`move_conflict`, else ``"corner"``: a diagonal with the other robot in a corner cell.

    The other robot ends the tick in one of the diagonal's two corner cells (it stands there or
    enters it). One that starts there and leaves is no conflict of the two moves: it is like a cell
    being vacated, which CBCA over messages never enters in the same tick (its filter holds a
    diagonal past a robot's current cell, mission.distributed.cbca_agent).
    """
    kind = move_conflict(a0, a1, b0, b1)
    if kind is not None:
        return kind
    if b1 in corner_cells(a0, a1) or a1 in corner_cells(b0, b1):
        return "corner"
    return None


def executed_corner_cuts(timed_paths: Sequence[Sequence[TimedCell]]) -> list[tuple[int, int, int]]:
    """Every executed diagonal move cut past another robot, as ``(i, j, tick)``.

    Agent ``i`` moved diagonally with agent ``j`` in one of its corner cells at the move's start or
    end; ``tick`` is the arrival tick; paths as for :func:`executed_conflicts`.
    """
    horizon = max((len(p) for p in timed_paths), default=0)
    at = [[(r, c) for r, c, _ in p] + [(p[-1][0], p[-1][1])] * (horizon - len(p)) for p in timed_paths]
    out = []
    for i, a in enumerate(at):
        for t in range(1, horizon):
            corners = corner_cells(a[t - 1], a[t])
            if not corners:
                continue
            out += [(i, j, t) for j, b in enumerate(at) if j != i and {b[t - 1], b[t]} & set(corners)]
    return out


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
