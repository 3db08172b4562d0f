"""A grid route made drivable, as a skid-steer operator would drive it: no loops, no staircases.

A grid planner's route is a chain of cell centres: a 4-connected A* path is a staircase that turns
through 90 degrees at every step of a diagonal, and the GA local planner's walk (thesis 3.3) can
oscillate between two points for many steps before it moves on. A skid-steer UGV following either
as given turns on the spot at every corner or reversal, and on a slope every such turn is where it
slides or stalls (docs/robots.md, docs/validation.md). An operator drives the same cells with fewer,
gentler turns. :func:`drivable_route` does that, in two passes over the points:

1. **Loops out** (``loop_m``): where the route comes back within ``loop_m`` of a point it already
   passed, the part in between is dropped (an oscillation, or a detour that returns to its start).
2. **Staircases out** (string pulling): from each kept point the route goes straight to the furthest
   later point whose straight segment is *no worse* than the route it replaces: it crosses no blocked
   cell, every cell under the segment and under its two sides (``corridor_m`` either side of the
   centre line: the robot's half width) has a tau of at least the weakest cell of the replaced
   stretch and at least ``tau_min``, and the segment's mean tau is at least the replaced stretch's
   mean tau less ``mean_slack``.

The result starts and ends at the route's own first and last point and only visits cells whose tau
the planner would accept, so a route the robot's limits (mission.robot_limits) allow stays allowed.
It is for *planned* routes (one goal at the end); a route whose order matters in itself (a patrol
that revisits a point on purpose) is handed to the follower as it is.

API: ``drivable_route(points_xy, tau, cell_size, *, blocked=None, tau_min=0.0, loop_m=0.3,
corridor_m=0.2, mean_slack=0.02) -> list[(x, y)]``; ``polyline_cells(points_xy, cell_size, shape)``
the cells a polyline crosses, in order (what the grid twin walks).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from mission.calibration import route_cells as straight_cells
from models.errors import InputError


def _drop_loops(pts: list[tuple[float, float]], loop_m: float) -> list[tuple[float, float]]:
    """``pts`` with every stretch that returns within ``loop_m`` of an earlier point cut out."""
    out: list[tuple[float, float]] = []
    i, n = 0, len(pts)
    arr = np.asarray(pts, dtype=np.float64)
    while i < n:
        out.append(pts[i])
        d = np.hypot(arr[i + 1 :, 0] - arr[i, 0], arr[i + 1 :, 1] - arr[i, 1])
        back = np.flatnonzero(d < loop_m)
        # the last later point near this one: everything up to and including it is a loop
        i = i + 1 + int(back[-1]) + 1 if len(back) else i + 1
    if out[-1] != pts[-1]:  # the route's end is kept exactly (it may be within loop_m of a kept point)
        out.append(pts[-1])
    return out


def polyline_cells(
    points_xy: Sequence[Sequence[float]], cell_size: float, shape: tuple[int, int]
) -> list[tuple[int, int]]:
    """The grid cells the polyline ``points_xy`` (metres, on the grid) passes over, in order, no repeats.

    Each leg's cells are mission.calibration.route_cells' (the cells under a straight route).
    """
    pts = [(float(p[0]), float(p[1])) for p in points_xy]
    out: list[tuple[int, int]] = []
    for a, b in itertools.pairwise(pts) if len(pts) > 1 else [(pts[0], pts[0])]:
        for r, c in straight_cells(shape, cell_size, a, b).tolist():
            if not out or out[-1] != (r, c):
                out.append((r, c))
    return out


def _side_cells(
    a: tuple[float, float], b: tuple[float, float], offset_m: float, cell_size: float, shape: tuple[int, int]
) -> np.ndarray | None:
    """Cells under a-b and under its two sides ``offset_m`` away, (K, 2); None if a side leaves the grid."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = math.hypot(dx, dy)
    lines = [(a, b)]
    if offset_m > 0.0 and length > 1e-9:
        nx, ny = -dy / length * offset_m, dx / length * offset_m
        for k in (1.0, -1.0):
            lines.append(((a[0] + k * nx, a[1] + k * ny), (b[0] + k * nx, b[1] + k * ny)))
    try:
        return np.vstack([straight_cells(shape, cell_size, p, q) for p, q in lines])
    except InputError:  # a side runs off the grid
        return None


def drivable_route(
    points_xy: Sequence[Sequence[float]],
    tau: np.ndarray,
    cell_size: float,
    *,
    blocked: np.ndarray | None = None,
    tau_min: float = 0.0,
    loop_m: float = 0.3,
    corridor_m: float = 0.2,
    mean_slack: float = 0.02,
) -> list[tuple[float, float]]:
    """``points_xy`` (metres, start first) without loops and staircases (module docstring).

    ``tau`` (rows, cols) is the per-cell tau map the route was planned on, ``blocked`` its no-go cells,
    ``tau_min`` the weakest tau a new segment may cross (the robot's threshold).
    """
    pts = [(float(p[0]), float(p[1])) for p in points_xy]
    if len(pts) < 3:
        return pts
    pts = _drop_loops(pts, loop_m)
    shape = tau.shape
    no_go = np.zeros(shape, dtype=bool) if blocked is None else np.asarray(blocked, dtype=bool)
    # tau of each stretch of the route between consecutive points (the cells under it)
    seg_tau = [tau[tuple(straight_cells(shape, cell_size, a, b).T)] for a, b in itertools.pairwise(pts)]

    def acceptable(i: int, j: int) -> bool:
        cells = _side_cells(pts[i], pts[j], corridor_m, cell_size, shape)
        if cells is None or no_go[cells[:, 0], cells[:, 1]].any():
            return False
        old = np.concatenate(seg_tau[i:j])
        new = tau[cells[:, 0], cells[:, 1]]
        floor = max(tau_min, float(old.min()))
        return float(new.min()) >= floor - 1e-9 and float(new.mean()) >= float(old.mean()) - mean_slack

    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        best = i + 1
        for j in range(i + 2, len(pts)):
            if acceptable(i, j):
                best = j
        out.append(pts[best])
        i = best
    return out
