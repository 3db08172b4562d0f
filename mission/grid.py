"""Occupancy and cost grids, and THE one conversion between metres and cells.

Frame (SCENARIO.md "Frames and cells"): positions are metres ``(x, y)`` in the tile frame, x east, y
north, origin at the tile's south-west corner. Cell ``(row, col)`` covers ``y in [row*cell,
(row+1)*cell)`` and ``x in [col*cell, (col+1)*cell)``; its centre is ``((col + 0.5) * cell, (row +
0.5) * cell)``. Row 0 is the south edge, matching :class:`models.terrain.Terrain`. A MovingAI
``.map`` line ``r`` is grid row ``r`` (:mod:`mission.movingai`). No other module converts between
metres and cells by hand.

:func:`build_grid` turns a scenario and its terrain into a :class:`Grid`: the slope limit, explicit
cells and rectangles, a MovingAI map, then seeded random cells that never land on a start or a task.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from mission.scenario import scenario_error
from models.errors import PlanningError, ScenarioError
from models.terrain import Terrain

# The 8 neighbour offsets (d_row, d_col) in a fixed order: N, NE, E, SE, S, SW, W, NW with N = +row.
NEIGHBOURS: tuple[tuple[int, int], ...] = (
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
)


def cell_of(x: float, y: float, cell_size: float, shape: tuple[int, int] | None = None) -> tuple[int, int]:
    """The cell ``(row, col)`` containing the point ``(x, y)`` metres.

    Without ``shape`` this is the bare floor division. With ``shape = (rows, cols)`` the point must
    lie on the tile (``0 <= x <= cols*cell``, ``0 <= y <= rows*cell``, as the scenario loader
    allows): a point on the north or east boundary belongs to the last row or column, and a point
    off the tile raises :class:`PlanningError`.
    """
    row, col = math.floor(y / cell_size), math.floor(x / cell_size)
    if shape is None:
        return row, col
    rows, cols = shape
    if not (0.0 <= x <= cols * cell_size and 0.0 <= y <= rows * cell_size):
        raise PlanningError(
            f"point ({x}, {y}) m is off the {rows}x{cols} grid "
            f"(x in [0, {cols * cell_size}], y in [0, {rows * cell_size}] m)"
        )
    return min(row, rows - 1), min(col, cols - 1)


def center_of(row: int, col: int, cell_size: float) -> tuple[float, float]:
    """The centre ``(x, y)`` in metres of cell ``(row, col)``."""
    return (col + 0.5) * cell_size, (row + 0.5) * cell_size


def cells_of(xy: np.ndarray, cell_size: float) -> np.ndarray:
    """Vectorised :func:`cell_of` without bounds: (N, 2) metres ``[x, y]`` -> (N, 2) int ``[row, col]``."""
    a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return np.stack([np.floor(a[:, 1] / cell_size), np.floor(a[:, 0] / cell_size)], axis=1).astype(np.int64)


def centers_of(cells: np.ndarray, cell_size: float) -> np.ndarray:
    """Vectorised :func:`center_of`: (N, 2+) ``[row, col, ...]`` -> (N, 2) metres ``[x, y]``.

    Extra columns (a tick, say) are ignored.
    """
    a = np.asarray(cells).reshape(len(cells), -1)
    return np.stack([(a[:, 1] + 0.5) * cell_size, (a[:, 0] + 0.5) * cell_size], axis=1).astype(np.float64)


@numba.njit(cache=True)
def point_free(blocked: np.ndarray, cell_size: float, x: float, y: float) -> bool:
    """True when (x, y) metres is on the tile and in a free cell (north/east boundary -> last cell)."""
    rows, cols = blocked.shape
    if not (0.0 <= x <= cols * cell_size and 0.0 <= y <= rows * cell_size):
        return False
    r = min(math.floor(y / cell_size), rows - 1)
    c = min(math.floor(x / cell_size), cols - 1)
    return not blocked[r, c]


@numba.njit(cache=True, inline="always")
def _dda_axis(f0: float, d: float, cell: int) -> tuple[int, float, float]:
    """One axis of the grid traversal from ``f0`` (cells) along ``d`` (cells per unit parameter).

    Returns (step sign, parameter per cell, parameter of the first cell boundary); inf for both when
    the segment does not move along this axis.
    """
    if d > 0:
        return 1, 1.0 / d, (cell + 1 - f0) / d
    if d < 0:
        return -1, -1.0 / d, (f0 - cell) / -d
    return 0, math.inf, math.inf


@numba.njit(cache=True)
def segment_free(blocked: np.ndarray, cell_size: float, x0: float, y0: float, x1: float, y1: float) -> bool:
    """True when the straight segment (x0, y0)-(x1, y1) metres only crosses free cells.

    Exact grid traversal (Amanatides & Woo 1987): every cell the segment passes through is checked,
    and where it passes exactly through a cell corner both side cells must be free (no corner
    cutting). Both ends must be on the tile.
    """
    rows, cols = blocked.shape
    if not (point_free(blocked, cell_size, x0, y0) and point_free(blocked, cell_size, x1, y1)):
        return False
    fx0, fy0 = x0 / cell_size, y0 / cell_size
    fx1, fy1 = x1 / cell_size, y1 / cell_size
    c = min(math.floor(fx0), cols - 1)
    r = min(math.floor(fy0), rows - 1)
    ce = min(math.floor(fx1), cols - 1)
    re = min(math.floor(fy1), rows - 1)
    dx, dy = fx1 - fx0, fy1 - fy0
    sc, tdx, tmx = _dda_axis(fx0, dx, c)
    sr, tdy, tmy = _dda_axis(fy0, dy, r)
    budget = abs(ce - c) + abs(re - r)
    while budget > 0 and (r != re or c != ce):
        if tmx < tmy:
            c += sc
            tmx += tdx
            budget -= 1
        elif tmy < tmx:
            r += sr
            tmy += tdy
            budget -= 1
        else:  # through a corner: both side cells must be free
            nc, nr = c + sc, r + sr
            if (0 <= nc < cols and blocked[r, nc]) or (0 <= nr < rows and blocked[nr, c]):
                return False
            c, r = nc, nr
            tmx += tdx
            tmy += tdy
            budget -= 2
        if not (0 <= r < rows and 0 <= c < cols):
            return False  # only float rounding at the tile edge gets here: stay conservative
        if blocked[r, c]:
            return False
    return True


@dataclass(frozen=True)
class Grid:
    """An 8-connected planning grid for UGVs.

    Attributes:
        blocked: (rows, cols) bool, True = obstacle for UGVs (read-only copy).
        cost: (rows, cols) float >= 1, per-cell traversal multiplier (1 = plain ground); a move
            costs its length times the mean of its two cells' costs (:func:`mission.astar.astar`).
        cell_size: metres per cell.
    """

    blocked: np.ndarray
    cost: np.ndarray
    cell_size: float

    def __post_init__(self) -> None:
        b = np.array(self.blocked, dtype=bool)
        if b.ndim != 2 or min(b.shape) < 1:
            raise PlanningError(f"blocked must be a non-empty 2-D grid, got shape {b.shape}")
        c = np.array(self.cost, dtype=np.float64)
        if c.shape != b.shape:
            raise PlanningError(f"cost has shape {c.shape}, expected the blocked grid's {b.shape}")
        if not np.all(np.isfinite(c)) or np.any(c < 1.0):
            bad = np.argwhere(~np.isfinite(c) | (c < 1.0))[0]
            raise PlanningError(
                f"cost must be finite and >= 1 everywhere; cell {tuple(int(v) for v in bad)} "
                f"has {c[tuple(bad)]!r}"
            )
        if not (math.isfinite(self.cell_size) and self.cell_size > 0):
            raise PlanningError(f"cell_size must be a positive number of metres, got {self.cell_size!r}")
        b.setflags(write=False)
        c.setflags(write=False)
        object.__setattr__(self, "blocked", b)
        object.__setattr__(self, "cost", c)
        object.__setattr__(self, "cell_size", float(self.cell_size))

    @classmethod
    def from_blocked(cls, blocked: np.ndarray, cell_size: float = 1.0) -> Grid:
        """A grid with unit cost everywhere."""
        b = np.asarray(blocked, dtype=bool)
        return cls(b, np.ones(b.shape), cell_size)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.blocked.shape  # type: ignore[return-value]

    @property
    def extent_m(self) -> tuple[float, float]:
        """Tile size (width along x, depth along y) in metres."""
        return self.shape[1] * self.cell_size, self.shape[0] * self.cell_size

    @property
    def uniform_cost(self) -> bool:
        """True when every cell costs 1 (plain geometric planning)."""
        return bool(np.all(self.cost == 1.0))

    def in_bounds(self, row: int, col: int) -> bool:
        """True when (row, col) is a cell of the grid."""
        return 0 <= row < self.shape[0] and 0 <= col < self.shape[1]

    def free(self, row: int, col: int) -> bool:
        """True when (row, col) is on the grid and not blocked."""
        return self.in_bounds(row, col) and not self.blocked[row, col]

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The cell containing (x, y) metres; boundary points go to the last row/column, off-tile raises."""
        return cell_of(x, y, self.cell_size, self.shape)

    def center_of(self, row: int, col: int) -> tuple[float, float]:
        """Centre (x, y) metres of a cell."""
        return center_of(row, col, self.cell_size)

    def free_xy(self, x: float, y: float) -> bool:
        """True when the point (x, y) metres lies on the tile in a free cell."""
        w, d = self.extent_m
        if not (0.0 <= x <= w and 0.0 <= y <= d):
            return False
        return not self.blocked[self.cell_of(x, y)]

    def segment_free(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """True when the straight segment between points ``a`` and ``b`` (metres) crosses only free cells."""
        return bool(
            segment_free(self.blocked, self.cell_size, float(a[0]), float(a[1]), float(b[0]), float(b[1]))
        )


# --------------------------------------------------------------------------------------------------
# Slope


def slope_blocked(terrain: Terrain, max_slope_deg: float) -> np.ndarray:
    """Cells whose steepest neighbour slope exceeds ``max_slope_deg`` (strictly).

    The slope is eq. 3.2, :func:`mission.features.slope_map_deg` (the one tau reads too).
    """
    from mission.features import slope_map_deg  # features imports NEIGHBOURS from this module

    return slope_map_deg(terrain.height, terrain.cell_size) > max_slope_deg


# --------------------------------------------------------------------------------------------------
# Building the grid of a scenario


def _protected_cells(scenario, shape: tuple[int, int], cell_size: float) -> np.ndarray:
    """Cells holding an agent start or a task position (random obstacles never go there)."""
    keep = np.zeros(shape, dtype=bool)
    for a in scenario.agents:
        keep[cell_of(a.start[0], a.start[1], cell_size, shape)] = True
    for t in scenario.tasks:
        keep[cell_of(t.position[0], t.position[1], cell_size, shape)] = True
    return keep


def build_grid(scenario, terrain: Terrain, rng: np.random.Generator) -> Grid:
    """The UGV grid of ``scenario`` on ``terrain``.

    Layers, in order: cells steeper than ``terrain.max_slope_deg`` (when set), ``obstacles.cells``,
    ``obstacles.rects`` (inclusive), ``obstacles.map`` (MovingAI; its size must equal
    ``terrain.size``), then ``obstacles.random_fraction``: ``round(fraction * rows * cols)`` extra
    cells drawn without replacement from ``rng`` among the cells still free that hold no agent start
    and no task (fewer when not enough are left). Cost is 1 everywhere. Raises
    :class:`ScenarioError` naming the scenario file and field when the terrain or the map does not
    match the scenario.
    """
    from mission.movingai import load_map

    spec = scenario.terrain
    rows, cols = spec.size
    if terrain.shape != (rows, cols):
        raise scenario_error(
            scenario,
            "terrain.size",
            f"terrain has {terrain.shape[0]}x{terrain.shape[1]} cells, expected {rows}x{cols}",
        )
    if not math.isclose(terrain.cell_size, spec.cell_size, rel_tol=1e-9):
        raise scenario_error(
            scenario,
            "terrain.cell_size",
            f"terrain has {terrain.cell_size} m cells, expected {spec.cell_size}",
        )
    cell = spec.cell_size
    blocked = np.zeros((rows, cols), dtype=bool)
    if spec.max_slope_deg is not None:
        blocked |= slope_blocked(terrain, spec.max_slope_deg)
    obs = scenario.obstacles
    for i, (r, c) in enumerate(obs.cells):
        if not (0 <= r < rows and 0 <= c < cols):
            raise scenario_error(
                scenario,
                f"obstacles.cells[{i}]",
                f"cell [{r}, {c}] is outside the {rows}x{cols} grid",
            )
        blocked[r, c] = True
    for i, (r0, c0, r1, c1) in enumerate(obs.rects):
        if not (0 <= r0 <= r1 < rows and 0 <= c0 <= c1 < cols):
            raise scenario_error(
                scenario,
                f"obstacles.rects[{i}]",
                f"rect [{r0}, {c0}, {r1}, {c1}] is not inclusive [row0, col0, row1, col1] "
                f"inside the {rows}x{cols} grid",
            )
        blocked[r0 : r1 + 1, c0 : c1 + 1] = True
    if obs.map is not None:
        try:
            m = load_map(obs.map)
        except ScenarioError as exc:
            raise scenario_error(scenario, "obstacles.map", str(exc)) from None
        if m.shape != (rows, cols):
            raise scenario_error(
                scenario,
                "obstacles.map",
                f"MovingAI map {obs.map} is {m.shape[0]}x{m.shape[1]} (height x width), "
                f"expected terrain.size {rows}x{cols}",
            )
        blocked |= m.blocked
    if obs.random_fraction > 0:
        want = round(obs.random_fraction * rows * cols)
        pool = np.flatnonzero(~(blocked | _protected_cells(scenario, (rows, cols), cell)).ravel())
        take = rng.choice(pool, size=min(want, pool.size), replace=False) if pool.size else pool
        blocked.ravel()[take] = True
    return Grid(blocked, np.ones((rows, cols)), cell)


def check_placements(scenario, grid: Grid) -> None:
    """Raise :class:`ScenarioError` when a UGV start or a UGV-reachable task sits in a blocked cell.

    Checked: ``agents[i].start`` of every UGV and ``tasks[j].position`` of every task of kind
    ``ugv`` or ``any`` (a UGV may win it). UAV starts and ``uav`` tasks may lie over obstacles: a
    UAV flies.
    """

    def free_or_fail(field: str, xy, where: str, expected: str) -> None:
        rc = grid.cell_of(*xy)
        if grid.blocked[rc]:
            raise scenario_error(scenario, field, f"{where} blocked cell {list(rc)}; expected {expected}")

    for a in scenario.agents:
        if a.kind == "ugv":
            where = f"UGV {a.name!r} starts at {list(a.start)} m, inside"
            free_or_fail(f"agents[{a.id}].start", a.start, where, "a free cell")
    for t in scenario.tasks:
        if t.kind != "uav":
            where = f"{t.kind} task {t.name!r} at {list(t.position)} m is inside"
            free_or_fail(f"tasks[{t.id}].position", t.position, where, "a free cell a UGV can reach")
