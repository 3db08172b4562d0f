"""Statistics of a sweep's rows: the figures reported, Wilson and Student-t 95 % intervals, summaries.

Used by the sweep report (:mod:`sim.sweep_report`, tables) and its plots (:mod:`sim.plots`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

FIGURES = (
    ("success", "success rate"),
    ("mission_time_s", "mission time (s)"),
    ("score", "score (eq. 2.4)"),
    ("score_ratio", "score / optimum"),
    ("collisions", "collisions"),
    ("reauctions", "re-auctions"),
    ("reruns", "SA re-runs"),
    ("messages", "messages"),
    ("consensus_rounds", "consensus rounds"),
    ("iterations", "IACA iterations"),
    ("tasks_completed", "tasks completed"),
    ("success_grid", "success on the grid"),
    ("grid_only", "grid-only failures"),
    ("time_s", "episode time (s)"),
    ("energy_j", "energy (J)"),
    ("max_pitch_deg", "max pitch (deg)"),
    ("plan_wall_s", "planning wall time (s)"),
)
RATES = ("success_grid", "grid_only")  # booleans: Wilson intervals over the ok runs
LINE_FIGURES = ("success", "score_ratio", "plan_wall_s", "messages", "consensus_rounds", "iterations")
Z95 = 1.959963984540054


@dataclass(frozen=True)
class Estimate:
    """A mean (or rate) with its 95 % interval over ``n`` values."""

    mean: float | None
    lo: float | None
    hi: float | None
    n: int

    def text(self, nd: int = 3) -> str:
        """``mean [lo, hi]`` for a Markdown table; a dash when there are no values."""
        if self.mean is None:
            return "–"
        if self.lo is None:
            return f"{self.mean:.{nd}g}"
        return f"{self.mean:.{nd}g} [{self.lo:.{nd}g}, {self.hi:.{nd}g}]"

    def error_bar(self) -> tuple[float, float]:
        """(below, above) the mean for a matplotlib error bar; 0 where the interval is missing."""
        assert self.mean is not None, "callers plot only estimates with values"
        lo = self.lo if self.lo is not None else self.mean
        hi = self.hi if self.hi is not None else self.mean
        return max(0.0, self.mean - lo), max(0.0, hi - self.mean)


def wilson(successes: int, n: int) -> Estimate:
    """The success rate with its 95 % Wilson score interval (sound at 0 % and 100 %)."""
    if n == 0:
        return Estimate(None, None, None, 0)
    p = successes / n
    den = 1 + Z95**2 / n
    mid = (p + Z95**2 / (2 * n)) / den
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / den
    return Estimate(p, max(0.0, round(mid - half, 12)), min(1.0, round(mid + half, 12)), n)


def mean_ci(values: Sequence[float]) -> Estimate:
    """The mean with its 95 % Student-t interval (no interval for a single value)."""
    from scipy import stats

    xs = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    n = len(xs)
    if n == 0:
        return Estimate(None, None, None, 0)
    m = sum(xs) / n
    if n == 1:
        return Estimate(m, None, None, 1)
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1))
    half = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    return Estimate(m, m - half, m + half, n)


def summarise(rows: Sequence[dict[str, Any]], key: str) -> dict[str, Estimate]:
    """Estimates of every figure present in ``rows`` (success over all rows, others over ok rows)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    out = {"success": wilson(sum(bool(r.get("success")) for r in ok), len(rows))}
    for fig, _ in FIGURES[1:]:
        vals = [r.get(fig) for r in ok]
        if fig in RATES:
            if any(v is not None for v in vals):
                out[fig] = wilson(sum(bool(v) for v in vals), len(ok))
            continue
        if any(v is not None for v in vals):
            out[fig] = mean_ci([float(v) for v in vals if v is not None])
    return out


def label_value(v: Any) -> str:
    """A value as a table or tick label: file paths by their file name."""
    text = str(v)
    return Path(text).name if isinstance(v, str) and "/" in text else text
