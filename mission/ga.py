"""The genetic-algorithm local planner of thesis section 3.3.

Decision ``x = [r, theta]`` (eq. 3.5): a step of ``0.5 <= r <= 1`` m in direction ``0 <= theta <= 2
pi``
rad from the x axis. Objective (eq. 3.6) ``f = a1 phi1 + a2 phi2`` with ``phi1 = 1 - tau_s`` (eq.
3.7;
the thesis minimises the negative of tau, and ``1 - tau`` has the same minimiser while staying >= 0
for
the Pareto plot) and ``phi2 = |P_i - P_p|^2`` (eq. 3.8), the squared distance from the search point
to
the closest point of the path polyline. Constraint (eq. 3.9) ``g = eps - |o - s| <= 0`` for the
nearest
obstacle, handled by the exterior quadratic penalty ``Phi = f + r_p max(0, g)^2`` (eqs. 3.12-3.13,
r_p =
100). The GA (as the Purdue AAE 550 code the thesis used): 8 + 10 bit Gray coding, population 2l =
36,
mutation (l + 1) / (2 N l) = 0.01466, tournament selection, uniform crossover 0.5, stop when the
bit-string affinity reaches 0.9; one elite is kept (our choice, documented in docs/ga.md).

The multi-step walker (:func:`mission.ga_walk.walk`) moves on a height tile with a path estimator
passed in as a callable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from models.errors import InputError

# ----------------------------------------------------------------------------------------------
# coding


def gray_encode(n: np.ndarray) -> np.ndarray:
    """Binary-reflected Gray code of non-negative integers."""
    n = np.asarray(n, dtype=np.int64)
    return n ^ (n >> 1)


def gray_decode(g: np.ndarray) -> np.ndarray:
    """Inverse of :func:`gray_encode`."""
    g = np.asarray(g, dtype=np.int64)
    n = g.copy()
    shift = g >> 1
    while np.any(shift):
        n ^= shift
        shift >>= 1
    return n


def bits_to_int(bits: np.ndarray) -> np.ndarray:
    """(..., L) 0/1 array (most significant bit first) to integers."""
    bits = np.asarray(bits, dtype=np.int64)
    weights = 1 << np.arange(bits.shape[-1] - 1, -1, -1, dtype=np.int64)
    return bits @ weights


def int_to_bits(n: np.ndarray, length: int) -> np.ndarray:
    """Integers to (..., length) 0/1 arrays, most significant bit first."""
    n = np.asarray(n, dtype=np.int64)
    return ((n[..., None] >> np.arange(length - 1, -1, -1)) & 1).astype(np.uint8)


def bit_string_affinity(pop: np.ndarray) -> float:
    """Mean over bit positions of the share of the population that holds the majority value."""
    ones = np.asarray(pop, dtype=np.float64).mean(axis=0)
    return float(np.maximum(ones, 1.0 - ones).mean())


# --------------------------------------------------------------------------------------------------
# GA


@dataclass(frozen=True)
class GAConfig:
    """GA settings (thesis eqs. 3.10-3.17); population/mutation None = the thesis's formulas."""

    bits: tuple[int, ...] = (8, 10)
    lower: tuple[float, ...] = (0.5, 0.0)
    upper: tuple[float, ...] = (1.0, 2.0 * math.pi)
    population: int | None = None
    mutation: float | None = None
    crossover: float = 0.5
    tournament: int = 2
    affinity_stop: float = 0.9
    max_generations: int = 200
    gray: bool = True
    elitism: bool = True

    def __post_init__(self) -> None:
        if not (len(self.bits) == len(self.lower) == len(self.upper)) or not self.bits:
            raise InputError("bits, lower and upper must have one entry per variable", field="GAConfig.bits")
        if any(b < 1 or b > 30 for b in self.bits):
            raise InputError(f"expected 1..30 bits per variable, got {self.bits}", field="GAConfig.bits")
        if any(lo >= hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise InputError(
                f"expected lower < upper, got {self.lower} / {self.upper}", field="GAConfig.lower"
            )
        if self.population is not None and self.population < 2:
            raise InputError(f"expected >= 2, got {self.population}", field="GAConfig.population")
        for name in ("crossover", "affinity_stop"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"expected a value in [0, 1], got {v}", field=f"GAConfig.{name}")
        if self.mutation is not None and not 0.0 <= self.mutation <= 1.0:
            raise InputError(f"expected a value in [0, 1], got {self.mutation}", field="GAConfig.mutation")
        if self.tournament < 1 or self.max_generations < 1:
            raise InputError("tournament and max_generations must be >= 1", field="GAConfig")

    @property
    def length(self) -> int:
        """Chromosome length l in bits."""
        return int(sum(self.bits))

    @property
    def n_pop(self) -> int:
        """Population size (eq. 3.16: 2 l)."""
        return self.population if self.population is not None else 2 * self.length

    @property
    def p_mutation(self) -> float:
        """Per-bit mutation probability (eq. 3.17: (l + 1) / (2 N l))."""
        if self.mutation is not None:
            return self.mutation
        return (self.length + 1) / (2 * self.n_pop * self.length)

    @property
    def resolution(self) -> tuple[float, ...]:
        """Step of each variable (eqs. 3.14-3.15)."""
        return tuple(
            (hi - lo) / (2**b - 1) for b, lo, hi in zip(self.bits, self.lower, self.upper, strict=True)
        )

    def decode(self, pop: np.ndarray) -> np.ndarray:
        """(N, l) chromosomes to (N, n_vars) values."""
        out = np.empty((pop.shape[0], len(self.bits)))
        i = 0
        for k, (b, lo, hi) in enumerate(zip(self.bits, self.lower, self.upper, strict=True)):
            n = bits_to_int(pop[:, i : i + b])
            if self.gray:
                n = gray_decode(n)
            out[:, k] = lo + n * (hi - lo) / (2**b - 1)
            i += b
        return out


@dataclass(frozen=True)
class GAResult:
    """Best decision found, its penalised objective and the run's statistics."""

    x: tuple[float, ...]
    value: float
    generations: int
    evaluations: int
    affinity: float
    converged: bool


def run_ga(
    objective: Callable[[np.ndarray], np.ndarray], config: GAConfig, rng: np.random.Generator
) -> GAResult:
    """Minimise ``objective`` ((N, n_vars) -> (N,) penalised values) by the binary GA."""
    n, length = config.n_pop, config.length
    pop = rng.integers(0, 2, size=(n, length), dtype=np.uint8)
    vals = np.asarray(objective(config.decode(pop)), dtype=np.float64)
    evals = n
    best_i = int(np.argmin(vals))
    best_bits, best_val = pop[best_i].copy(), float(vals[best_i])
    gen = 0
    affinity = bit_string_affinity(pop)
    while affinity < config.affinity_stop and gen < config.max_generations:
        # Tournament selection: each parent is the best of `tournament` random members.
        cand = rng.integers(0, n, size=(n, config.tournament))
        parents = pop[cand[np.arange(n), np.argmin(vals[cand], axis=1)]]
        # Uniform crossover of consecutive pairs: each bit swapped with probability `crossover`.
        kids = parents.copy()
        half = n // 2
        a, b = kids[0 : 2 * half : 2], kids[1 : 2 * half : 2]
        swap = rng.random((half, length)) < config.crossover
        a_new = np.where(swap, b, a)
        b_new = np.where(swap, a, b)
        kids[0 : 2 * half : 2], kids[1 : 2 * half : 2] = a_new, b_new
        flip = rng.random((n, length)) < config.p_mutation
        kids ^= flip.astype(np.uint8)
        kid_vals = np.asarray(objective(config.decode(kids)), dtype=np.float64)
        evals += n
        if config.elitism:
            worst = int(np.argmax(kid_vals))
            if kid_vals.min() > best_val:
                kids[worst], kid_vals[worst] = best_bits, best_val
        pop, vals = kids, kid_vals
        i = int(np.argmin(vals))
        if vals[i] < best_val:
            best_bits, best_val = pop[i].copy(), float(vals[i])
        gen += 1
        affinity = bit_string_affinity(pop)
    x = config.decode(best_bits[None, :])[0]
    return GAResult(
        tuple(float(v) for v in x), best_val, gen, evals, affinity, affinity >= config.affinity_stop
    )


# ------------------------------------------------------------------------------------- local
# objective


def closest_point_on_polyline(points: np.ndarray, path_xy: np.ndarray) -> np.ndarray:
    """(N, 2) closest points of the polyline ``path_xy`` (M, 2) to each of ``points`` (N, 2)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    path = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 1:
        return np.broadcast_to(path[0], p.shape).copy()
    a, b = path[:-1], path[1:]
    ab = b - a
    denom = np.maximum((ab * ab).sum(axis=1), 1e-300)
    t = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(axis=2) / denom[None], 0.0, 1.0)
    proj = a[None] + t[..., None] * ab[None]
    d2 = ((proj - p[:, None, :]) ** 2).sum(axis=2)
    return proj[np.arange(p.shape[0]), np.argmin(d2, axis=1)]


@dataclass(frozen=True)
class LocalProblem:
    """One local-planning step: position, path to follow, sector taus, obstacles and weights.

    ``sector_tau[k]`` is tau of sector k of ``n = len(sector_tau)`` equal sectors; sector k is
    centred on
    angle ``sector_offset + k 2 pi / n`` (radians). ``obstacles`` are (M, 2) points (metres) kept at
    least
    ``epsilon`` m away (eq. 3.9); ``penalty`` is r_p of eq. 3.12.
    """

    position: tuple[float, float]
    path_xy: np.ndarray
    sector_tau: np.ndarray
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    weights: tuple[float, float] = (0.5, 0.5)
    epsilon: float = 1.0
    penalty: float = 100.0
    sector_offset: float = 0.0

    def search_points(self, x: np.ndarray) -> np.ndarray:
        """(N, 2) search points p + r [cos theta, sin theta] of decisions x = (N, 2) [r, theta]."""
        r, th = x[:, 0], x[:, 1]
        return np.stack([self.position[0] + r * np.cos(th), self.position[1] + r * np.sin(th)], axis=1)

    def objectives(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return phi1 = 1 - tau of theta's sector, phi2 = squared distance to the path."""
        n = len(self.sector_tau)
        width = 2.0 * math.pi / n
        k = np.floor(((x[:, 1] - self.sector_offset) / width + 0.5) % n).astype(int) % n
        phi1 = 1.0 - np.asarray(self.sector_tau, dtype=np.float64)[k]
        s = self.search_points(x)
        phi2 = ((s - closest_point_on_polyline(s, self.path_xy)) ** 2).sum(axis=1)
        return phi1, phi2

    def constraint(self, x: np.ndarray) -> np.ndarray:
        """g(x) = epsilon - distance to the nearest obstacle (eq. 3.9); -inf with no obstacles."""
        if len(self.obstacles) == 0:
            return np.full(x.shape[0], -np.inf)
        s = self.search_points(x)
        d = np.sqrt(((s[:, None, :] - np.asarray(self.obstacles)[None]) ** 2).sum(axis=2)).min(axis=1)
        return self.epsilon - d

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Penalised objective Phi (eqs. 3.6, 3.12-3.13)."""
        phi1, phi2 = self.objectives(x)
        f = self.weights[0] * phi1 + self.weights[1] * phi2
        return f + self.penalty * np.maximum(0.0, self.constraint(x)) ** 2


def thesis_example(rng: np.random.Generator, weights: tuple[float, float] = (0.5, 0.5)) -> LocalProblem:
    """Build thesis 3.3.3's one-step example: p (0, 0), waypoint (5, 5), obstacle (1.5, 1.5).

    16 sectors; their taus are drawn uniformly in [0, 1] from ``rng`` (the thesis drew them at
    random too). Sector k spans [k, k + 1) * 2 pi / 16 (offset of half a sector).
    """
    return LocalProblem(
        position=(0.0, 0.0),
        path_xy=np.array([[0.0, 0.0], [5.0, 5.0]]),
        sector_tau=rng.random(16),
        obstacles=np.array([[1.5, 1.5]]),
        weights=weights,
        sector_offset=math.pi / 16,
    )
