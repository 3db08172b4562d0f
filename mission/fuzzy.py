"""Mamdani fuzzy traversability (thesis Figs. 3.4-3.5): slope and roughness in, tau in [0, 1] out.

Two evaluators of ONE model (:class:`mission.fuzzy_config.FuzzyConfig`, the sets and rules):

* :meth:`FuzzyModel.tau_reference` - scikit-fuzzy's ``skfuzzy.control`` Mamdani system (min AND, min
  implication, max aggregation, centroid defuzzification). It is the definition; it costs
  milliseconds
  per call.
* :meth:`FuzzyModel.tau` - the vectorised fast path: bilinear interpolation in a dense lookup table
whose
  nodes are computed by :func:`mamdani_exact`, a numpy evaluation of the same Mamdani model that is
  exact
  for piecewise-linear (triangle/trapezoid) sets. Tested to match the reference within 1e-3.

Membership sets are trapezoids ``(a, b, c, d)`` (a triangle is ``(a, b, c)``, i.e. ``b == c``);
shoulders
repeat an end point. Inputs above a universe's upper end are treated as the end value, as
``skfuzzy.control`` does with ``clip_to_bounds=True`` (the last set is a shoulder that saturates);
NaN
inputs give NaN (unknown cells) in the fast path; negative inputs are refused.

When no rule fires (possible only with a user configuration whose sets leave a gap), scikit-fuzzy
raises
instead of answering; both evaluators then return ``FuzzyConfig.no_fire_tau`` (default 0.0: a cell
the
model cannot classify is treated as untraversable).
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.fuzzy_config import FuzzyConfig, FuzzyVariable
from models.errors import InputError

# ----------------------------------------------------------------------------------------------
# exact numpy


def _interp_nodes(
    trap: tuple[float, float, float, float],
) -> tuple[list[float], list[float], float, float]:
    """``np.interp`` nodes (xp, fp, left, right) of a trapezoid; shoulders extend as 1."""
    a, b, c, d = trap
    xp: list[float] = []
    fp: list[float] = []
    for x, f in ((a, 0.0), (b, 1.0), (c, 1.0), (d, 0.0)):
        if xp and x == xp[-1]:
            continue
        xp.append(x)
        fp.append(f)
    left = 1.0 if a == b else 0.0
    right = 1.0 if c == d else 0.0
    if a == b:
        fp[0] = 1.0
    if c == d:
        fp[-1] = 1.0
    return xp, fp, left, right


def trap_membership(x: np.ndarray, trap: tuple[float, float, float, float]) -> np.ndarray:
    """Membership of ``x`` in the trapezoid (a, b, c, d); shoulders (a == b, c == d) stay at 1."""
    xp, fp, left, right = _interp_nodes(trap)
    return np.interp(np.asarray(x, dtype=np.float64), xp, fp, left=left, right=right)


def _rule_strengths(cfg: FuzzyConfig, s: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(N, K) activation of each tau set: max over its rules of min(slope, roughness) membership."""
    ms = {n: trap_membership(s, p) for n, p in cfg.slope.sets}
    mr = {n: trap_membership(r, p) for n, p in cfg.roughness.sets}
    w = np.zeros((s.size, len(cfg.tau.sets)))
    for s_name, r_name, t_name in cfg.rules:
        k = cfg.tau.names.index(t_name)
        np.maximum(w[:, k], np.minimum(ms[s_name], mr[r_name]), out=w[:, k])
    return w


@functools.lru_cache(maxsize=16)
def _edges(cfg: FuzzyConfig) -> tuple[tuple[float, float, float, float, tuple[int, ...]], ...]:
    """Sloped edges of the tau sets as (y0, mu0, y1, mu1, sets whose support overlaps the edge)."""
    out = []
    traps = [p for _, p in cfg.tau.sets]
    for a, b, c, d in traps:
        for y0, m0, y1, m1 in ((a, 0.0, b, 1.0), (c, 1.0, d, 0.0)):
            if y1 > y0:
                near = tuple(j for j, (aj, _, _, dj) in enumerate(traps) if aj < y1 and dj > y0)
                out.append((y0, m0, y1, m1, near))
    return tuple(out)


@functools.lru_cache(maxsize=16)
def _fixed_points(cfg: FuzzyConfig) -> np.ndarray:
    """Break points of the aggregated output that do not depend on the activations."""
    lo, hi = cfg.tau.universe
    pts = [lo, hi, *(p for _, trap in cfg.tau.sets for p in trap)]
    edges = _edges(cfg)
    for i, (x0, m0, x1, m1, _) in enumerate(edges):
        for y0, n0, y1, n1, _ in edges[i + 1 :]:
            s1, s2 = (m1 - m0) / (x1 - x0), (n1 - n0) / (y1 - y0)
            if s1 != s2:
                y = (n0 - s2 * y0 - m0 + s1 * x0) / (s1 - s2)
                if max(x0, y0) <= y <= min(x1, y1):
                    pts.append(y)
    return np.unique(np.clip(pts, lo, hi))


def mamdani_exact(cfg: FuzzyConfig, slope_deg: np.ndarray, roughness_m: np.ndarray) -> np.ndarray:
    """Exact centroid of the Mamdani output for piecewise-linear sets, vectorised over inputs.

    The aggregated output ``mu(y) = max_k min(w_k, mu_k(y))`` is piecewise linear; its kinks are the
    set
    break points, the crossings of two sloped edges (fixed) and the points where a sloped edge meets
    an
    activation level w_j (which depend on the input). Integrating the linear pieces between those
    points
    gives the centroid without sampling error. Inputs are clipped to [lo, universe max] like the
    reference.
    """
    s = np.clip(np.asarray(slope_deg, dtype=np.float64).ravel(), *cfg.slope.universe)
    r = np.clip(np.asarray(roughness_m, dtype=np.float64).ravel(), *cfg.roughness.universe)
    out = np.empty(s.size)
    lo, hi = cfg.tau.universe
    fixed = _fixed_points(cfg)
    edges = _edges(cfg)
    traps = [p for _, p in cfg.tau.sets]
    chunk = 20000
    for i0 in range(0, s.size, chunk):
        w = _rule_strengths(cfg, s[i0 : i0 + chunk], r[i0 : i0 + chunk])
        n = w.shape[0]
        var = [x0 + (w[:, near] - m0) * ((x1 - x0) / (m1 - m0)) for x0, m0, x1, m1, near in edges]
        y = np.concatenate([np.broadcast_to(fixed, (n, fixed.size)), *var], axis=1)
        y = np.sort(np.clip(y, lo, hi), axis=1)
        mu = np.zeros_like(y)
        for k, trap in enumerate(traps):
            np.maximum(mu, np.minimum(w[:, k : k + 1], trap_membership(y, trap)), out=mu)
        dy = np.diff(y, axis=1)
        m1, m2 = mu[:, :-1], mu[:, 1:]
        area = (dy * (m1 + m2)).sum(axis=1) / 2.0
        moment = (dy * (y[:, :-1] * (2 * m1 + m2) + y[:, 1:] * (m1 + 2 * m2))).sum(axis=1) / 6.0
        with np.errstate(invalid="ignore", divide="ignore"):
            out[i0 : i0 + n] = np.where(area > 0, moment / area, cfg.no_fire_tau)
    return out.reshape(np.shape(slope_deg))


@dataclass(frozen=True)
class LookupTable:
    """Tau on a grid: ``values[i, j]`` at slope lo + i steps[0] deg, roughness lo + j steps[1] m."""

    values: np.ndarray
    origin: tuple[float, float]
    steps: tuple[float, float]
    caps: tuple[float, float]


@functools.lru_cache(maxsize=8)
def build_table(cfg: FuzzyConfig, *, coarse: int = 8, tol: float = 2e-4) -> LookupTable:
    """Build the fast path's table of :func:`mamdani_exact` values (cached per configuration).

    The grid spans [universe lo, cap] on each axis, where the cap is the largest break point below
    the
    universe end: past it every membership is constant, so clamping there is exact. Building is
    adaptive:
    exact values at every ``coarse``-th node, bilinear fill in between, then every coarse cell whose
    3x3
    probe nodes deviate from the exact model by more than ``tol`` (and its 8 neighbours) is
    recomputed
    exactly at all of its fine nodes. Kinks of the min/max model lie on lines, so few cells need it.
    """
    c = int(coarse)
    lo = (cfg.slope.universe[0], cfg.roughness.universe[0])
    caps = (
        max(cfg.slope.cap, lo[0] + cfg.table_steps[0]),
        max(cfg.roughness.cap, lo[1] + cfg.table_steps[1]),
    )
    m = [max(1, math.ceil((caps[k] - lo[k]) / (cfg.table_steps[k] * c))) for k in (0, 1)]
    n = [mk * c + 1 for mk in m]
    steps = ((caps[0] - lo[0]) / (n[0] - 1), (caps[1] - lo[1]) / (n[1] - 1))

    def exact_at(i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return mamdani_exact(cfg, lo[0] + steps[0] * i, lo[1] + steps[1] * j)

    ci, cj = np.meshgrid(np.arange(m[0] + 1) * c, np.arange(m[1] + 1) * c, indexing="ij")
    coarse_vals = exact_at(ci, cj)
    # Bilinear fill of the fine grid from the coarse nodes (separable weights).
    ui = np.arange(n[0]) / c
    uj = np.arange(n[1]) / c
    i0 = np.minimum(ui.astype(int), m[0] - 1)
    j0 = np.minimum(uj.astype(int), m[1] - 1)
    ti, tj = (ui - i0)[:, None], (uj - j0)[None, :]
    a00 = coarse_vals[np.ix_(i0, j0)]
    a01 = coarse_vals[np.ix_(i0, j0 + 1)]
    a10 = coarse_vals[np.ix_(i0 + 1, j0)]
    a11 = coarse_vals[np.ix_(i0 + 1, j0 + 1)]
    vals = (a00 * (1 - tj) + a01 * tj) * (1 - ti) + (a10 * (1 - tj) + a11 * tj) * ti
    # Probe each coarse cell at 3x3 interior nodes.
    offs = np.array([c // 4, c // 2, (3 * c) // 4])
    pi = (np.arange(m[0])[:, None] * c + offs[None, :]).ravel()
    pj = (np.arange(m[1])[:, None] * c + offs[None, :]).ravel()
    gi, gj = np.meshgrid(pi, pj, indexing="ij")
    err = np.abs(exact_at(gi, gj) - vals[gi, gj]).reshape(m[0], 3, m[1], 3).max(axis=(1, 3))
    bad = err > tol
    grown = bad.copy()
    grown[1:, :] |= bad[:-1, :]
    grown[:-1, :] |= bad[1:, :]
    grown[:, 1:] |= grown[:, :-1].copy()
    grown[:, :-1] |= grown[:, 1:].copy()
    bi, bj = np.nonzero(grown)
    if bi.size:
        k = np.arange(c + 1)
        fi = (bi[:, None, None] * c + k[None, :, None]) + 0 * k[None, None, :]
        fj = (bj[:, None, None] * c + k[None, None, :]) + 0 * k[None, :, None]
        vals[fi, fj] = exact_at(fi, fj)
    vals.setflags(write=False)
    return LookupTable(vals, lo, steps, caps)


# -------------------------------------------------------------------------------------------------
# the model


class FuzzyModel:
    """The Mamdani traversability model: ``tau_reference`` (scikit-fuzzy) and ``tau`` (fast)."""

    def __init__(self, config: FuzzyConfig | None = None) -> None:
        self.config = config if config is not None else FuzzyConfig()
        self._sim: Any = None

    # -- reference
    # ------------------------------------------------------------------------------------
    def _universe(self, var: FuzzyVariable) -> np.ndarray:
        lo, hi = var.universe
        pts = [p for _, trap in var.sets for p in trap if lo <= p <= hi]
        return np.union1d(np.linspace(lo, hi, int(self.config.samples)), pts)

    def _simulation(self) -> Any:
        if self._sim is None:
            import skfuzzy as fuzz
            from skfuzzy import control as ctrl

            cfg = self.config
            slope = ctrl.Antecedent(self._universe(cfg.slope), "slope")
            rough = ctrl.Antecedent(self._universe(cfg.roughness), "roughness")
            tau_u = np.union1d(self._universe(cfg.tau), _fixed_points(cfg))
            tau = ctrl.Consequent(tau_u, "tau", defuzzify_method="centroid")
            for var, spec in ((slope, cfg.slope), (rough, cfg.roughness), (tau, cfg.tau)):
                for name, trap in spec.sets:
                    var[name] = fuzz.trapmf(var.universe, list(trap))
            rules = [
                ctrl.Rule(slope[a] & rough[b], tau[c], label=f"r{i}") for i, (a, b, c) in enumerate(cfg.rules)
            ]
            self._sim = ctrl.ControlSystemSimulation(
                ctrl.ControlSystem(rules), clip_to_bounds=True, cache=False
            )
        return self._sim

    def tau_reference(self, slope_deg: float, roughness_m: float) -> float:
        """Tau of one (slope deg, roughness m) pair by scikit-fuzzy (slow; the definition)."""
        for name, v in (("slope_deg", slope_deg), ("roughness_m", roughness_m)):
            if not (isinstance(v, int | float | np.floating) and math.isfinite(v) and v >= 0):
                raise InputError(f"expected a finite number >= 0, got {v!r}", field=name)
        sim = self._simulation()
        sim.input["slope"] = float(slope_deg)
        sim.input["roughness"] = float(roughness_m)
        try:
            with warnings.catch_warnings():  # skfuzzy 0.5 trips numpy 2 deprecations on every call
                warnings.simplefilter("ignore", DeprecationWarning)
                sim.compute()
        except (ValueError, AssertionError):
            # skfuzzy raises when the aggregated output is empty (no rule fired): see the module doc.
            return float(self.config.no_fire_tau)
        if "tau" not in sim.output:  # lenient simulations drop the output instead of raising
            return float(self.config.no_fire_tau)
        return float(sim.output["tau"])

    # -- fast path
    # ------------------------------------------------------------------------------------
    def tau_exact(self, slope_deg: np.ndarray, roughness_m: np.ndarray) -> np.ndarray:
        """Evaluate the same model by :func:`mamdani_exact` (vectorised, exact, slower than tau)."""
        s, r = self._checked(slope_deg, roughness_m)
        out = np.full(s.shape, np.nan)
        ok = np.isfinite(s) & np.isfinite(r)
        out[ok] = mamdani_exact(self.config, s[ok], r[ok])
        return out

    def tau(self, slope_deg: np.ndarray, roughness_m: np.ndarray) -> np.ndarray:
        """Vectorised tau by bilinear lookup (within 1e-3 of the reference); NaN gives NaN."""
        s, r = self._checked(slope_deg, roughness_m)
        t = build_table(self.config)
        ns, nr = t.values.shape
        fs = (np.minimum(s, t.caps[0]) - t.origin[0]) / t.steps[0]
        fr = (np.minimum(r, t.caps[1]) - t.origin[1]) / t.steps[1]
        with np.errstate(invalid="ignore"):
            i = np.clip(fs.astype(np.int64), 0, ns - 2)
            j = np.clip(fr.astype(np.int64), 0, nr - 2)
        u = fs - i
        v = fr - j
        flat = t.values.ravel()
        k = i * nr + j
        top = flat[k] * (1 - v) + flat[k + 1] * v
        bot = flat[k + nr] * (1 - v) + flat[k + nr + 1] * v
        return top * (1 - u) + bot * u

    def _checked(self, slope_deg: np.ndarray, roughness_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(slope_deg, dtype=np.float64)
        r = np.asarray(roughness_m, dtype=np.float64)
        if s.shape != r.shape:
            raise InputError(
                f"slope shape {s.shape} differs from roughness shape {r.shape}", field="roughness_m"
            )
        for name, a in (("slope_deg", s), ("roughness_m", r)):
            if np.any(a < 0) or np.any(np.isinf(a)):
                raise InputError(
                    f"expected finite values >= 0 (NaN = unknown), min is {np.nanmin(a)}",
                    field=name,
                )
        return s, r
