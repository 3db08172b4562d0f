"""A* and Dijkstra on the 8-connected grid: octile costs, no corner cutting, deterministic ties.

Moves go to the 8 neighbours; a straight move has length 1 cell, a diagonal sqrt 2. A diagonal move
needs both orthogonal cells beside it free (the MovingAI rule: no cutting a corner of an obstacle).
With a cost grid (float >= 1 per cell) a move costs its length times the mean of its two cells'
costs; the heuristic is the octile distance times the smallest cost on the grid, so it stays
admissible and consistent.

Search: without a cost grid, :func:`astar` runs jump point search (Harabor & Grastien 2011, in its
no-corner-cutting form): the same optimal octile lengths as plain A*, but only "jump points" enter
the open list, which is several times faster on room and maze maps. With a cost grid it runs plain
A*, and :func:`dijkstra_lengths` runs the same code without a heuristic.

Ties: the open list is a binary heap ordered by (f, -g, flat cell index): among equal f the node
nearer the goal (smaller h, i.e. larger g) is expanded first, then the lower flat index ``row * cols
+ col``. Directions are tried in a fixed order and a node's parent changes only on a strictly
better g. The same input therefore always gives the same path (among several optimal paths, the
JPS and the plain-A* choice may differ).

The search runs in numba (compiled on first use and cached on disk); a 1-cell blocked border is
padded around the grid so the inner loop has no bounds checks.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from mission.grid_search_core import SQRT2, octile_length, pop_fresh, push
from mission.jps import jps, trace_jumps
from models.errors import PlanningError


@dataclass(frozen=True)
class GridPath:
    """A path on the grid.

    Attributes:
        cells: (row, col) from start to goal, both included, one 8-connected move apart.
        length: geometric octile length in cells (straight 1, diagonal sqrt 2); times ``cell_size``
            gives metres.
        cost: the cost-weighted length that the search minimised (equals ``length`` without a cost
            grid).
    """

    cells: tuple[tuple[int, int], ...]
    length: float
    cost: float = field(default=float("nan"))

    def __post_init__(self) -> None:
        if math.isnan(self.cost):
            object.__setattr__(self, "cost", self.length)

    def length_m(self, cell_size: float) -> float:
        """Length in metres for cells of ``cell_size`` metres."""
        return self.length * cell_size


# --------------------------------------------------------------------------------------------------
# numba core: one search routine for A* and Dijkstra (heap: mission.grid_search_core, JPS: mission.jps)


@numba.njit(cache=True)
def _search(blocked, cost, weighted, width, start, goal, hmul):
    """Best-first search on the padded flat grid; ``goal < 0`` means Dijkstra to every cell.

    Returns (g, parent): g[i] = cost from start (inf where not reached), parent[i] = predecessor
    (-1). With a consistent heuristic a node's g is final when it is popped, so no closed set is
    kept: stale heap entries are recognised by their g, and a final node never improves again. The
    heap is one (capacity, 3) array of [f, g, index] rows so that an entry is one cache line.
    """
    n = blocked.size
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int32)
    offs = np.array([width, width + 1, 1, 1 - width, -width, -width - 1, -1, width - 1])
    drs = np.array([1, 1, 0, -1, -1, -1, 0, 1])
    dcs = np.array([0, 1, 1, 1, 0, -1, -1, -1])
    steps = np.array([1.0, SQRT2, 1.0, SQRT2, 1.0, SQRT2, 1.0, SQRT2])
    heap = np.empty((4096, 3))
    gr = goal // width
    gc = goal % width
    use_h = goal >= 0 and hmul > 0.0
    k2 = SQRT2 - 1.0

    g[start] = 0.0
    h0 = 0.0
    if use_h:
        dr = abs(start // width - gr)
        dc = abs(start % width - gc)
        h0 = hmul * (max(dr, dc) + k2 * min(dr, dc))
    heap, size = push(heap, 0, h0, 0.0, start)
    while True:
        cur, gcur, size = pop_fresh(heap, size, g)
        if cur < 0 or cur == goal:
            break
        cr = cur // width
        cc = cur - cr * width
        for k in range(8):
            nb = cur + offs[k]
            if blocked[nb]:
                continue
            if k & 1:  # diagonal: both orthogonal neighbours must be free
                if blocked[cur + offs[k - 1]] or blocked[cur + offs[(k + 1) & 7]]:
                    continue
            step = steps[k]
            if weighted:
                step = step * 0.5 * (cost[cur] + cost[nb])
            ng = gcur + step
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                fv = ng
                if use_h:
                    dr = abs(cr + drs[k] - gr)
                    dc = abs(cc + dcs[k] - gc)
                    if dr > dc:
                        fv += hmul * (dr + k2 * dc)
                    else:
                        fv += hmul * (dc + k2 * dr)
                heap, size = push(heap, size, fv, ng, nb)
    return g, parent


@numba.njit(cache=True)
def _trace(parent, goal, width):
    """Flat padded indices from start to goal, and the geometric octile length."""
    count = 0
    cur = goal
    while cur >= 0:  # the start's parent is -1
        count += 1
        cur = parent[cur]
    out = np.empty(count, dtype=np.int64)
    cur = goal
    for k in range(count - 1, -1, -1):
        out[k] = cur
        cur = parent[cur]
    return out, octile_length(out, width)


# --------------------------------------------------------------------------------------------------
# Python API


def _prepare(blocked: np.ndarray, cost: np.ndarray | None):
    b = np.asarray(blocked, dtype=bool)
    if b.ndim != 2 or min(b.shape) < 1:
        raise PlanningError(f"blocked must be a non-empty 2-D grid, got shape {b.shape}")
    rows, cols = b.shape
    pad = np.ones((rows + 2, cols + 2), dtype=np.uint8)
    pad[1:-1, 1:-1] = b
    if cost is None:
        return pad.ravel(), np.ones(1), False, 1.0
    c = np.asarray(cost, dtype=np.float64)
    if c.shape != b.shape:
        raise PlanningError(f"cost has shape {c.shape}, expected the blocked grid's {b.shape}")
    if not np.all(np.isfinite(c)) or np.any(c < 1.0):
        raise PlanningError("cost must be finite and >= 1 in every cell")
    cpad = np.ones((rows + 2, cols + 2))
    cpad[1:-1, 1:-1] = c
    return pad.ravel(), cpad.ravel(), True, float(c.min())


def _check_cell(b: np.ndarray, rc, what: str) -> tuple[int, int]:
    try:
        r, c = (int(v) for v in rc)
    except (TypeError, ValueError):
        raise PlanningError(f"{what} must be a (row, col) pair of integers, got {rc!r}") from None
    rows, cols = b.shape
    if not (0 <= r < rows and 0 <= c < cols):
        raise PlanningError(f"{what} {(r, c)} is outside the {rows}x{cols} grid")
    if b[r, c]:
        raise PlanningError(f"{what} {(r, c)} is a blocked cell; expected a free one")
    return r, c


def astar(
    blocked: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    cost: np.ndarray | None = None,
) -> GridPath | None:
    """Shortest 8-connected path from ``start`` to ``goal`` (both ``(row, col)``), or None if unreachable.

    ``blocked`` is a (rows, cols) bool grid; ``cost`` an optional (rows, cols) float grid >= 1 (see
    the module docstring). Raises :class:`PlanningError` when start or goal is off the grid or
    blocked.
    """
    b = np.asarray(blocked, dtype=bool)
    s = _check_cell(b, start, "start")
    t = _check_cell(b, goal, "goal")
    flat, cflat, weighted, hmul = _prepare(b, cost)
    width = b.shape[1] + 2
    si = (s[0] + 1) * width + s[1] + 1
    gi = (t[0] + 1) * width + t[1] + 1
    if weighted:
        g, parent = _search(flat, cflat, weighted, width, si, gi, hmul)
        trace = _trace
    else:
        g, parent = jps(flat, width, si, gi)
        trace = trace_jumps
    if not math.isfinite(g[gi]):
        return None
    idx, length = trace(parent, gi, width)
    rr = idx // width - 1
    cc = idx % width - 1
    cells = tuple(zip(rr.tolist(), cc.tolist(), strict=True))
    return GridPath(cells, float(length), float(g[gi]))


def dijkstra_lengths(
    blocked: np.ndarray, start: tuple[int, int], cost: np.ndarray | None = None
) -> np.ndarray:
    """Shortest-path distance (cells, octile; cost-weighted with ``cost``) from ``start`` to every cell.

    Returns a (rows, cols) float array, ``inf`` where unreachable or blocked. One call gives an
    agent's distance to every task at once (the ``dijkstra`` UGV estimator). The moves are
    symmetric, so the same array is also every cell's distance *to* ``start``.
    """
    b = np.asarray(blocked, dtype=bool)
    s = _check_cell(b, start, "start")
    flat, cflat, weighted, _ = _prepare(b, cost)
    width = b.shape[1] + 2
    si = (s[0] + 1) * width + s[1] + 1
    g, _ = _search(flat, cflat, weighted, width, si, -1, 0.0)
    return g.reshape(b.shape[0] + 2, width)[1:-1, 1:-1].copy()


def path_length_cells(cells) -> float:
    """Octile length (cells) of a sequence of 8-connected (row, col) cells; repeated cells (waits) add 0."""
    total = 0.0
    for (r0, c0), (r1, c1) in itertools.pairwise(cells):
        dr, dc = abs(r1 - r0), abs(c1 - c0)
        if dr > 1 or dc > 1:
            raise PlanningError(f"cells {(r0, c0)} -> {(r1, c1)} are not 8-connected neighbours")
        total += SQRT2 if (dr and dc) else float(dr or dc)
    return total
