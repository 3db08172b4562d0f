"""Calibrating the fuzzy traversability model against physics trials (pure numpy; no mujoco).

Pieces used by ``scripts/calibrate_traversability.py`` (docs/calibration.md):

* :func:`route_cells` / :func:`route_features` - the cells a straight drive crosses and their slope
  (max eq. 3.2, degrees) and roughness (3x3 std, metres) features, exactly as
  :func:`mission.traversability.tau_maps` computes them for the planner.
* :func:`route_score` - tau along the route from those features, aggregated by ``"min"`` (the weakest
  cell: one untraversable cell fails the drive; the score the calibration uses) or ``"mean"``.
* :func:`roc_auc`, :func:`roc_curve`, :func:`best_threshold`, :func:`confusion` - how well a score
  separates successes (label True) from failures; higher score = predicted traversable.
* :func:`config_from_breaks` / :func:`breaks_of` - the eight break points tuned (slope and roughness
  set edges) to and from a :class:`~mission.fuzzy_config.FuzzyConfig`; :func:`tilted_plane_ok` - the
  monotonicity contract every tuned config must keep; :func:`tune` - seeded random search plus
  coordinate refinement of the break points maximising the AUC on a tuning split.

Tau here comes from :func:`mission.fuzzy.mamdani_exact` (the exact evaluator; the planner's fast table
matches it within 1e-3), so a candidate costs milliseconds and no lookup table is built during search.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from mission.features import roughness_map_m, slope_map_deg
from mission.fuzzy import mamdani_exact
from mission.fuzzy_config import FuzzyConfig, FuzzyVariable
from models.errors import InputError

AGGREGATES = ("min", "mean")
"""How tau is aggregated along a route: the weakest cell, or the average."""

#: Names of the eight tuned break points, in :func:`breaks_of` order (degrees, then metres).
BREAK_NAMES = (
    "slope_flat_end",  # flat = [0, 0, s1, s2]
    "slope_sloped_start",  # sloped = [s1, s2, s3, s4]
    "slope_sloped_end",
    "slope_steep_start",  # steep = [s3, s4, hi, hi]
    "rough_flat_end",
    "rough_medium_start",
    "rough_medium_end",
    "rough_rough_start",
)

#: Search box of the break points: slope 0-35 deg, roughness 0-0.30 m (keeps the fast path's lookup
#: table small: its size is set by the largest break point).
SEARCH_BOX = (35.0, 0.30)
#: Grid of the search (degrees, metres): tuned break points are multiples of these.
SEARCH_GRID = (0.5, 0.005)
#: Narrowest ramp (b - a and d - c of a set) the search accepts (degrees, metres). Nearly crisp sets
#: overfit the trials, and their steep membership edges are where the fast path's bilinear table
#: errs most (its error grows with the gradient jump across a kink); at these widths it stays < 1e-3.
MIN_RAMP = (7.0, 0.05)


# ----------------------------------------------------------------------------------------------
# route features


def route_cells(
    shape: tuple[int, int], cell_size: float, start: Sequence[float], goal: Sequence[float]
) -> np.ndarray:
    """(K, 2) unique (row, col) cells under the straight segment start -> goal (metres), in order.

    Sampled every quarter cell; a cell is the one whose square contains the sample (cell centres at
    ``((col + .5) c, (row + .5) c)``).
    """
    if not (math.isfinite(cell_size) and cell_size > 0):
        raise InputError(f"expected a positive cell size in metres, got {cell_size!r}", field="cell_size")
    rows, cols = shape
    (x0, y0), (x1, y1) = (tuple(float(v) for v in p) for p in (start, goal))
    for name, (x, y) in (("start", (x0, y0)), ("goal", (x1, y1))):
        if not (0.0 <= x < cols * cell_size and 0.0 <= y < rows * cell_size):
            raise InputError(
                f"({x}, {y}) m is off the {cols * cell_size:g} x {rows * cell_size:g} m grid", field=name
            )
    n = max(2, math.ceil(math.hypot(x1 - x0, y1 - y0) / (0.25 * cell_size)) + 1)
    t = np.linspace(0.0, 1.0, n)
    c = np.minimum((x0 + t * (x1 - x0)) // cell_size, cols - 1).astype(np.int64)
    r = np.minimum((y0 + t * (y1 - y0)) // cell_size, rows - 1).astype(np.int64)
    keep = np.ones(n, dtype=bool)
    keep[1:] = (np.diff(r) != 0) | (np.diff(c) != 0)
    return np.stack([r[keep], c[keep]], axis=1)


@dataclass(frozen=True)
class RouteFeatures:
    """Features of the cells a route crosses (same length, route order).

    Attributes:
        slope_deg: per-cell slope feature (max eq. 3.2 to the 8 neighbours), degrees.
        roughness_m: 3x3 height standard deviation, metres.

    """

    slope_deg: np.ndarray
    roughness_m: np.ndarray


def route_features(
    height: np.ndarray, cell_size: float, start: Sequence[float], goal: Sequence[float]
) -> RouteFeatures:
    """Slope and roughness (as the planner computes them on the whole patch) of the route's cells."""
    h = np.asarray(height, dtype=np.float64)
    cells = route_cells(h.shape, cell_size, start, goal)
    s = slope_map_deg(h, cell_size)[cells[:, 0], cells[:, 1]]
    r = roughness_map_m(h)[cells[:, 0], cells[:, 1]]
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(r))):
        raise InputError("the route crosses unknown (NaN) cells", field="height")
    return RouteFeatures(s, r)


def route_score(cfg: FuzzyConfig, feats: RouteFeatures, how: str = "min") -> float:
    """Tau along one route under ``cfg``, aggregated by ``how`` (see :data:`AGGREGATES`)."""
    return float(route_scores(cfg, [feats], how)[0])


def route_scores(cfg: FuzzyConfig, feats: Sequence[RouteFeatures], how: str = "min") -> np.ndarray:
    """:func:`route_score` of many routes in one vectorised evaluation."""
    if how not in AGGREGATES:
        raise InputError(f"unknown aggregate {how!r}; expected one of {list(AGGREGATES)}", field="how")
    if not feats:
        return np.zeros(0)
    lens = np.array([f.slope_deg.size for f in feats])
    s = np.concatenate([f.slope_deg for f in feats])
    r = np.concatenate([f.roughness_m for f in feats])
    tau = mamdani_exact(cfg, s, r)
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
    if how == "min":
        return np.minimum.reduceat(tau, starts)
    return np.add.reduceat(tau, starts) / lens


# ----------------------------------------------------------------------------------------------
# ROC


def _check_scores(
    scores: Sequence[float] | np.ndarray, labels: Sequence[bool] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels, dtype=bool)
    if s.ndim != 1 or s.shape != y.shape:
        raise InputError(
            f"scores {s.shape} and labels {y.shape} must be 1-D and the same length", field="scores"
        )
    if not np.all(np.isfinite(s)):
        raise InputError("scores must be finite", field="scores")
    return s, y


def roc_auc(scores: Sequence[float] | np.ndarray, labels: Sequence[bool] | np.ndarray) -> float:
    """Area under the ROC curve: P(score of a success > score of a failure), ties counted half.

    ``labels`` True = success (traversed). NaN when one class is empty (the AUC is undefined).
    """
    s, y = _check_scores(scores, labels)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(s.size)
    sorted_s = s[order]
    # average ranks over ties (1-based)
    i = 0
    while i < s.size:
        j = i
        while j + 1 < s.size and sorted_s[j + 1] == sorted_s[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2.0
    return float(u / (n_pos * n_neg))


def roc_curve(
    scores: Sequence[float] | np.ndarray, labels: Sequence[bool] | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(false-positive rate, true-positive rate, thresholds), predicting success when score >= threshold.

    Thresholds run from +inf (nothing predicted traversable) down to the lowest score.
    """
    s, y = _check_scores(scores, labels)
    thr = np.concatenate([[np.inf], np.unique(s)[::-1]])
    n_pos, n_neg = max(1, int(y.sum())), max(1, int((~y).sum()))
    tpr = np.array([np.sum(y & (s >= t)) for t in thr]) / n_pos
    fpr = np.array([np.sum(~y & (s >= t)) for t in thr]) / n_neg
    return fpr, tpr, thr


@dataclass(frozen=True)
class Confusion:
    """Counts at a threshold; positive = success, predicted traversable when score >= threshold."""

    threshold: float
    tp: int  # traversed, predicted traversable
    fp: int  # failed, predicted traversable (the dangerous error)
    tn: int  # failed, predicted untraversable
    fn: int  # traversed, predicted untraversable (a lost route)

    @property
    def accuracy(self) -> float:
        """Fraction classified right."""
        n = self.tp + self.fp + self.tn + self.fn
        return (self.tp + self.tn) / n if n else float("nan")

    @property
    def tpr(self) -> float:
        """Successes predicted traversable / successes."""
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else float("nan")

    @property
    def fpr(self) -> float:
        """Failures predicted traversable / failures."""
        return self.fp / (self.fp + self.tn) if self.fp + self.tn else float("nan")

    def to_dict(self) -> dict:
        """Plain data."""
        return {
            "threshold": self.threshold,
            "tp": self.tp,
            "fp": self.fp,
            "tn": self.tn,
            "fn": self.fn,
            "accuracy": self.accuracy,
            "tpr": self.tpr,
            "fpr": self.fpr,
        }


def confusion(
    scores: Sequence[float] | np.ndarray, labels: Sequence[bool] | np.ndarray, threshold: float
) -> Confusion:
    """Confusion counts predicting success when score >= ``threshold``."""
    s, y = _check_scores(scores, labels)
    pred = s >= threshold
    return Confusion(
        float(threshold),
        int(np.sum(pred & y)),
        int(np.sum(pred & ~y)),
        int(np.sum(~pred & ~y)),
        int(np.sum(~pred & y)),
    )


def best_threshold(scores: Sequence[float] | np.ndarray, labels: Sequence[bool] | np.ndarray) -> float:
    """The threshold maximising Youden's J = TPR - FPR (midway between the two scores it splits).

    Scores within 1e-9 of each other count as one (the same centroid computed twice can differ in
    its last bits, and a threshold between them would split by rounding noise).
    """
    s, y = _check_scores(scores, labels)
    u = np.unique(s)
    u = u[np.concatenate([[True], np.diff(u) > 1e-9])]  # float noise of one centroid is one score
    if u.size < 2:
        return float(u[0]) if u.size else 0.5
    cands = np.concatenate([[u[0]], 0.5 * (u[1:] + u[:-1])])
    best, best_j = float(cands[0]), -np.inf
    for t in cands:
        c = confusion(s, y, float(t))
        j = (0.0 if math.isnan(c.tpr) else c.tpr) - (0.0 if math.isnan(c.fpr) else c.fpr)
        if j > best_j + 1e-12:
            best, best_j = float(t), j
    return best


# ----------------------------------------------------------------------------------------------
# tuning


def breaks_of(cfg: FuzzyConfig) -> np.ndarray:
    """The eight tuned break points (:data:`BREAK_NAMES`) of a three-set slope/roughness config."""
    out = []
    layout = ((cfg.slope, ("flat", "sloped", "steep")), (cfg.roughness, ("flat", "medium", "rough")))
    for var, names in layout:
        sets = dict(var.sets)
        if tuple(var.names) != names:
            raise InputError(f"expected sets {list(names)}, got {list(var.names)}", field=var.name)
        lo_set, mid, hi_set = (sets[n] for n in names)
        out += [mid[0], mid[1], mid[2], mid[3]]
        if (lo_set[2], lo_set[3]) != (mid[0], mid[1]) or (hi_set[0], hi_set[1]) != (mid[2], mid[3]):
            raise InputError(f"{var.name} sets are not the shouldered 3-set layout", field=var.name)
    return np.array(out, dtype=np.float64)


def config_from_breaks(breaks: Sequence[float] | np.ndarray, base: FuzzyConfig | None = None) -> FuzzyConfig:
    """``base`` with slope and roughness sets rebuilt from the eight break points (sorted per input)."""
    base = base if base is not None else FuzzyConfig()
    b = np.asarray(breaks, dtype=np.float64)
    if b.shape != (8,) or not np.all(np.isfinite(b)) or np.any(b < 0):
        raise InputError(f"expected 8 finite break points >= 0, got {b.tolist()}", field="breaks")

    def three(var: FuzzyVariable, pts: np.ndarray, names: tuple[str, str, str]) -> FuzzyVariable:
        p1, p2, p3, p4 = (float(v) for v in np.sort(pts))
        lo, hi = var.universe
        if p4 >= hi:
            raise InputError(f"{var.name} break {p4} must lie below the universe end {hi}", field=var.name)
        sets = ((names[0], (lo, lo, p1, p2)), (names[1], (p1, p2, p3, p4)), (names[2], (p3, p4, hi, hi)))
        return FuzzyVariable(var.name, var.unit, var.universe, sets)

    return replace(
        base,
        slope=three(base.slope, b[:4], ("flat", "sloped", "steep")),
        roughness=three(base.roughness, b[4:], ("flat", "medium", "rough")),
    )


def _plane_features(deg: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre-cell slope and roughness of 7x7 planes tilted by ``deg`` along x (the test's planes)."""
    g = np.tan(np.radians(deg))
    # max eq. 3.2 over the neighbours is the slope itself; 3x3 std of a plane = sqrt(2/3) c tan s
    return np.degrees(np.arctan(g)), math.sqrt(2.0 / 3.0) * cell * g


def tilted_plane_ok(cfg: FuzzyConfig, cells: Sequence[float] = (0.5, 1.0)) -> bool:
    """The tilted-plane contract: on planes of 0..40 deg tau never rises, > 0.85 at 0, < 0.15 at 40.

    Checked on a 0.1-degree grid with the exact evaluator (with 2e-4 of slack for the fast table).
    """
    deg = np.linspace(0.0, 40.0, 401)
    for c in cells:
        s, r = _plane_features(deg, c)
        tau = mamdani_exact(cfg, s, r)
        if np.any(np.diff(tau) > 2e-4) or tau[0] <= 0.86 or tau[-1] >= 0.14:
            return False
    return True


@dataclass(frozen=True)
class TuneResult:
    """Outcome of :func:`tune`: the best config, its break points and AUC on the tuning split."""

    config: FuzzyConfig
    breaks: np.ndarray
    auc: float
    evaluated: int


def _objective(cfg: FuzzyConfig, feats: Sequence[RouteFeatures], labels: np.ndarray, how: str) -> float:
    return roc_auc(route_scores(cfg, feats, how), labels)


def tune(
    feats: Sequence[RouteFeatures],
    labels: Sequence[bool],
    *,
    rng: np.random.Generator,
    base: FuzzyConfig | None = None,
    how: str = "min",
    n_random: int = 400,
    n_rounds: int = 3,
    progress: object = None,
) -> TuneResult:
    """Maximise the route-score AUC over the eight break points (seeded; tuning split only).

    Random search in :data:`SEARCH_BOX` (sorted draws per input, snapped to :data:`SEARCH_GRID`), then
    ``n_rounds`` of coordinate refinement around the best (each break moved by +-step; steps start at
    4 grid units and halve per round; up to 5 passes per step while the AUC improves). Candidates that
    break :func:`tilted_plane_ok` or have a ramp narrower than :data:`MIN_RAMP` are rejected. Ties
    keep the earlier (closer to ``base``) candidate; ``base`` is the first candidate. ``progress``
    (optional) is called with no arguments per candidate.
    """
    base = base if base is not None else FuzzyConfig()
    y = np.asarray(labels, dtype=bool)
    if len(feats) != y.size:
        raise InputError(f"{len(feats)} routes but {y.size} labels", field="labels")
    if y.all() or not y.any():
        raise InputError("tuning needs both successes and failures", field="labels")
    tick = progress if callable(progress) else (lambda: None)
    best_b = breaks_of(base)
    best_auc = _objective(base, feats, y, how) if tilted_plane_ok(base) else -1.0
    n = 1

    def consider(b: np.ndarray) -> None:
        nonlocal best_b, best_auc, n
        gs, gr = SEARCH_GRID
        b = np.concatenate([np.sort(np.round(b[:4] / gs) * gs), np.sort(np.round(b[4:] / gr) * gr)])
        n += 1
        tick()
        if np.any(b[[1, 3]] - b[[0, 2]] < MIN_RAMP[0] - 1e-9) or np.any(
            b[[5, 7]] - b[[4, 6]] < MIN_RAMP[1] - 1e-9
        ):
            return
        try:
            cfg = config_from_breaks(b, base)
        except InputError:
            return
        if not tilted_plane_ok(cfg):
            return
        auc = _objective(cfg, feats, y, how)
        if auc > best_auc + 1e-9:
            best_b, best_auc = b, auc

    smax, rmax = SEARCH_BOX
    for _ in range(n_random):
        consider(np.concatenate([rng.uniform(0.0, smax, 4), rng.uniform(0.0, rmax, 4)]))
    steps = np.array([4 * SEARCH_GRID[0]] * 4 + [4 * SEARCH_GRID[1]] * 4)
    for _ in range(n_rounds):
        for _ in range(5):  # passes at this step size until none improves (at most 5)
            before = best_auc
            for k in range(8):
                for sign in (-1.0, 1.0):
                    b = best_b.copy()
                    b[k] = min(max(b[k] + sign * steps[k], 0.0), (smax, rmax)[k // 4])
                    consider(b)
            if best_auc <= before:
                break
        steps = steps / 2.0
    return TuneResult(config_from_breaks(best_b, base), best_b, float(best_auc), n)
