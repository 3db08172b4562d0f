"""The physics UGV's measured limits, in one place: what the grid twin and the planners may ask of it.

The grid abstraction of ``mps validate`` (policies/validation_grid.py) moves one cell per step; with
these limits it becomes a *prediction* of the physics verdict: a move the robot cannot make ends the
grid episode as a predicted failure, so the grid's success rate predicts the physics success rate
(DESIGN.md, "A grid twin that predicts physics"). Every figure has its source in :data:`SOURCES`;
``RobotLimits.load(path)`` reads a JSON file of the same fields, so a new measurement (the drivetrain
pivot-turn / climb matrix, ``scripts.robot_matrix`` writes ``robot_limits.json``) replaces the defaults
without a code change.

Rules (:func:`first_violation`, on 1 m DEM cells, a path of 4- or 8-connected cells):

1. ``tau``: the entered cell's tau (the one per-cell map, mission.traversability) is below
   ``tau_threshold``: the calibration trials' threshold, under which a route's weakest cell fails.
2. ``climb`` / ``descent``: the grade of the move, ``atan((z_b - z_a) / d)`` between the two cell
   centres, is steeper uphill than ``max_climb_deg`` or downhill than ``max_descent_deg``.
3. ``pivot`` (per-cell drivers only): the heading changes by ``pivot_turn_deg`` or more at a cell (the
   follower then stops and turns on the spot) and that cell's slope feature exceeds
   ``max_pivot_slope_deg``. Route drivers (A*, GA) hand the follower a whole route made drivable
   (mission.route_shaping: no staircases, no loops), whose few gentle corners pure pursuit rounds
   without stopping, so the rule does not apply to them; the twin walks the cells under that route.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np

from models.errors import InputError

#: Where each default comes from (docs/calibration.md, docs/robots.md). The climb, descent and pivot
#: figures are :func:`limits_from_matrix` of the drivetrain matrix (tests/test_robot_limits.py re-drives
#: its edge cells).
SOURCES: dict[str, str] = {
    "tau_threshold": (
        "docs/calibration.md, 'Re-run with the one-motor-per-side drivetrain': Youden-J threshold of the "
        "route's min tau (FuzzyConfig()) on the tuning split of 610 trials driven with today's robot "
        "(held out TPR 0.93, FPR 0.06; round 1's four-servo robot gave 0.249)"
    ),
    "max_climb_deg": (
        "docs/robots.md, 'Drivetrain test matrix' (python -m scripts.robot_matrix, drive = side): 6 m "
        "straight climbs succeed up to 40 deg and slide back from 45 (friction-limited, atan 0.9 = 42)"
    ),
    "max_descent_deg": (
        "docs/robots.md, 'Drivetrain test matrix': 6 m straight descents stay under control (never "
        "faster than 1.1 x top speed) up to 40 deg and slide from 45"
    ),
    "max_pivot_slope_deg": (
        "docs/robots.md, 'Drivetrain test matrix': pivots of 90 and 180 deg uphill, across and downhill "
        "succeed on every plane up to 40 deg, the steepest the robot stands on (tan 40 < mu 0.9)"
    ),
    "pivot_turn_deg": (
        "sim/control/ugv.py UgvControlConfig.turn_in_place_rad = 0.9 rad: past this heading error the "
        "follower stops and turns on the spot"
    ),
}


@dataclass(frozen=True)
class RobotLimits:
    """What the physics UGV can do, as the grid twin applies it (degrees; tau dimensionless).

    Attributes:
        tau_threshold: a cell with a lower tau cannot be entered.
        max_climb_deg: steepest uphill grade of a move between two cell centres.
        max_descent_deg: steepest downhill grade of a move.
        max_pivot_slope_deg: steepest cell slope feature the robot turns on the spot on.
        pivot_turn_deg: a heading change of at least this is a turn on the spot.

    """

    tau_threshold: float = 0.158
    max_climb_deg: float = 40.0
    max_descent_deg: float = 40.0
    max_pivot_slope_deg: float = 40.0
    pivot_turn_deg: float = math.degrees(0.9)

    def __post_init__(self) -> None:
        if not (isinstance(self.tau_threshold, int | float) and 0.0 <= self.tau_threshold <= 1.0):
            raise InputError(f"expected a tau in [0, 1], got {self.tau_threshold!r}", field="tau_threshold")
        for name in ("max_climb_deg", "max_descent_deg", "max_pivot_slope_deg", "pivot_turn_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 < v <= 180.0):
                raise InputError(f"expected degrees in (0, 180], got {v!r}", field=name)

    @classmethod
    def load(cls, path: str | Path) -> RobotLimits:
        """Limits from a JSON object of (some of) the fields; the others keep their defaults."""
        p = Path(path)
        try:
            data = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"{p}: cannot read robot limits ({exc})", field="robot_limits") from exc
        if not isinstance(data, dict):
            raise InputError(
                f"{p}: expected a JSON object of limits, got {type(data).__name__}", field="robot_limits"
            )
        known = {f.name for f in fields(cls)}
        extra = sorted(set(data) - known)
        if extra:
            raise InputError(
                f"{p}: unknown limit(s) {extra}; expected some of {sorted(known)}", field="robot_limits"
            )
        return cls(**data)

    def to_dict(self) -> dict:
        """The figures and their sources, for a report."""
        return {"limits": asdict(self), "sources": dict(SOURCES)}


def _steepest_clean(rows: list[dict]) -> float | None:
    """The steepest slope (degrees) up to which every row at that slope and every gentler one succeeded."""
    best = None
    for deg in sorted({float(r["slope_deg"]) for r in rows}):
        if not all(r["success"] for r in rows if float(r["slope_deg"]) == deg):
            break
        best = deg
    return best


def limits_from_matrix(matrix: dict, drive: str = "side") -> dict[str, float]:
    """The climb, descent and pivot limits of one drivetrain's turn / climb matrix (scripts.robot_matrix).

    Each limit is the steepest plane up to which *every* trial of its kind succeeded (every heading,
    both turn angles for pivots): on the matrix's 5 degree steps the true limit lies between it and the
    next slope. Returns the fields of :class:`RobotLimits` that the matrix measures (the tau threshold
    comes from the calibration trials); a kind with no successful slope is left out. Raises
    :class:`InputError` for a matrix without that drivetrain.
    """
    drives = matrix.get("drives") or {}
    if drive not in drives:
        raise InputError(
            f"the robot matrix has no drivetrain {drive!r}; it has {sorted(drives)}", field="drive"
        )
    d = drives[drive]
    out: dict[str, float] = {}
    for field, key in (
        ("max_climb_deg", "climb"),
        ("max_descent_deg", "descent"),
        ("max_pivot_slope_deg", "pivot"),
    ):
        deg = _steepest_clean(d.get(key, []))
        if deg is not None and deg > 0.0:
            out[field] = deg
    return out


class Violation(NamedTuple):
    """The first move of a path the robot cannot make.

    Attributes:
        index: position in the path of the cell being entered (the move is ``index - 1 -> index``).
        cell: that cell, (row, col).
        rule: ``tau``, ``climb``, ``descent`` or ``pivot``.
        value: the measured figure (tau, or degrees).
        limit: the limit it broke.
    """

    index: int  # type: ignore[assignment]  # a field named like tuple.index, public API; shadowing is fine
    cell: tuple[int, int]
    rule: str
    value: float
    limit: float


def first_violation(
    cells: list[tuple[int, int]],
    height: np.ndarray,
    tau: np.ndarray,
    slope_deg: np.ndarray,
    cell_size: float,
    limits: RobotLimits,
    *,
    pivots: bool,
) -> Violation | None:
    """The first move along ``cells`` (start first, no repeats) that breaks ``limits``, or None.

    ``height`` (metres), ``tau`` and ``slope_deg`` (the per-cell slope feature) are (rows, cols) maps
    of the grid; ``pivots`` applies the turn-on-the-spot rule (per-cell drivers).
    """
    prev_dir: float | None = None
    for i in range(1, len(cells)):
        (ra, ca), (rb, cb) = cells[i - 1], cells[i]
        dr, dc = rb - ra, cb - ca
        if (dr, dc) == (0, 0):
            continue
        heading = math.atan2(dr, dc)
        if pivots and prev_dir is not None:
            turn = abs(math.degrees((heading - prev_dir + math.pi) % (2 * math.pi) - math.pi))
            s = float(slope_deg[ra, ca])
            if turn >= limits.pivot_turn_deg - 1e-9 and s > limits.max_pivot_slope_deg:
                return Violation(i, (rb, cb), "pivot", s, limits.max_pivot_slope_deg)
        prev_dir = heading
        t = float(tau[rb, cb])
        if t < limits.tau_threshold:
            return Violation(i, (rb, cb), "tau", t, limits.tau_threshold)
        grade = math.degrees(
            math.atan2(float(height[rb, cb] - height[ra, ca]), cell_size * math.hypot(dr, dc))
        )
        if grade > limits.max_climb_deg:
            return Violation(i, (rb, cb), "climb", grade, limits.max_climb_deg)
        if -grade > limits.max_descent_deg:
            return Violation(i, (rb, cb), "descent", -grade, limits.max_descent_deg)
    return None
