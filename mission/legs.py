"""A* legs on the planning grid and the routes chained from them, plus the polyline helpers.

:class:`LegPlanner` searches each leg (from cell, to cell) once and chains legs through a sequence
of goals, skipping goals A* cannot reach: the planner (:mod:`mission.plan`, through a bundle of
tasks) and the live runner (from a UGV's actual cell) both route with :meth:`LegPlanner.route`.
Units: cells ``(row, col)``, metres.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import TypeVar

from mission.astar import GridPath, astar
from mission.bids import BidTask
from mission.grid import Grid

Cell = tuple[int, int]
Label = TypeVar("Label")


class LegPlanner:
    """A* legs between cells, each searched once (cached by (from cell, to cell))."""

    def __init__(self, grid: Grid) -> None:
        self.grid = grid
        self._legs: dict[tuple[Cell, Cell], GridPath | None] = {}

    def leg(self, a: Cell, b: Cell) -> GridPath | None:
        """Return the A* path from cell ``a`` to cell ``b``, or None when unreachable."""
        key = (a, b)
        if key not in self._legs:
            blocked = self.grid.blocked
            self._legs[key] = None if blocked[a] or blocked[b] else astar(blocked, a, b)
        return self._legs[key]

    def route(
        self, start: Cell, goals: Sequence[tuple[Label, Cell]]
    ) -> tuple[list[Cell], list[Label], list[Label], float]:
        """A* cells from ``start`` through ``goals`` ((label, cell) pairs) in order.

        Returns (cells from ``start``, reached labels, unreachable labels, A* metres); an
        unreachable goal is skipped and the next leg starts where the last reached one ended.
        """
        here, cells, length = start, [start], 0.0
        reached: list[Label] = []
        dropped: list[Label] = []
        for label, goal in goals:
            p = self.leg(here, goal)
            if p is None:
                dropped.append(label)
                continue
            cells.extend(p.cells[1:])
            length += p.length * self.grid.cell_size
            reached.append(label)
            here = goal
        return cells, reached, dropped, length

    def bundle(
        self, start_xy: tuple[float, float], tasks: Sequence[BidTask]
    ) -> tuple[list[Cell], list[BidTask], list[BidTask], float]:
        """Cells through ``tasks`` from ``start_xy``; (cells, reached, unreachable, A* metres)."""
        goals = [(t, self.grid.cell_of(*t.position)) for t in tasks]
        return self.route(self.grid.cell_of(*start_xy), goals)


def bresenham(a: Cell, b: Cell) -> list[Cell]:
    """8-connected cells of the straight line from cell ``a`` to cell ``b``, both included."""
    (r0, c0), (r1, c1) = a, b
    dr, dc = abs(r1 - r0), abs(c1 - c0)
    sr, sc = (1 if r1 > r0 else -1), (1 if c1 > c0 else -1)
    err = dc - dr
    r, c, out = r0, c0, [(r0, c0)]
    while (r, c) != (r1, c1):
        e2 = 2 * err
        if e2 > -dr:
            err -= dr
            c += sc
        if e2 < dc:
            err += dc
            r += sr
        out.append((r, c))
    return out


def polyline_m(points: Sequence[tuple[float, float]]) -> float:
    """Metric length of a polyline of (x, y) metres."""
    return float(sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(points)))
