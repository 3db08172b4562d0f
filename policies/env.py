"""The thesis's terrain-navigation MDP (section 3.4) as a Gymnasium environment.

One module (over 500 lines) because it is one MDP: the episode draw, the approximate path and its
re-plans, the observation variants and the reward all read the same episode state, and the physics
env (sim.nav_physics) reuses them as one unit.

One episode: a ``size x size`` crop of a terrain tile (1 m cells) with its per-cell traversability tau,
random rectangular obstacles, a start and a goal, all drawn from the env's seeded generator
(``reset(seed=...)``). The agent moves one cell per step, actions ``N, S, E, W`` (eq. 3.21; N = +row).
An approximate path from start to goal is planned on the obstacle grid (RRT* through
:func:`mission.sampling.estimate_path`, as in the thesis, or the exact A* estimator by name); the *current
subgoal* is the point ``lookahead_cells`` ahead of the agent's progress along it, and the path is
re-planned from the agent's cell when the agent strays farther than ``replan_epsilon_cells`` from it.

Observation variants (registry :data:`OBSERVATIONS`):

* ``thesis`` (eq. 3.20): ``[sin theta, cos theta, tau_1 .. tau_8]``; theta is the direction to the
  subgoal (x east = 0, counter-clockwise), fed as (sin, cos) so the policy sees no jump where the angle
  wraps; tau_k of the 8 neighbours in the order N, NE, E, SE, S, SW, W, NW, and ``OBSTACLE_OBS`` (-1)
  for an obstacle or a cell off the map (a free cell's tau is >= 0, so the two never look alike; with
  obstacles at 0 a rough free cell at tau 0.1 was nearly indistinguishable from a wall and the
  deterministic policies kept bumping into walls).
* ``scalar`` (ablation only, no env id): the thesis state with theta fed as one number theta / pi in
  [-1, 1], which jumps from +1 to -1 when the subgoal crosses due west; docs/rl.md compares it.
* ``patch`` (ours, richer): the subgoal direction and distance, the goal direction and straight-line
  distance, the 5x5 tau patch around the agent (obstacles -1) and the previous action one-hot.

Reward, eq. 3.25 with the constants of :class:`RewardConfig`::

    r = c1 * tau(s') + c2 * (D(s) - D(s')) - w_obs * I_obstacle + w_goal * I_goal - step_cost

where D is the distance to the goal in cells. ``distance="geodesic"`` (default) is the obstacle-aware
4-connected step count, so every move along a shortest path gains exactly ``c2``;
``"euclidean"`` is the straight line. With ``c1 < 1`` every move that makes no progress costs at least
``step_cost - c1 > 0``, so wandering never pays, and the undiscounted return of an episode that reaches
the goal is ``c1 * sum(tau) - (extra moves) + w_goal``: the optimal policy is the oracle path of
:func:`policies.grid4.cheapest_path` with cell cost ``1 - c1 * tau``. Bumping into an obstacle or the
map edge leaves the agent in place. An episode terminates at the goal and is truncated after
``max_steps`` (default ``8 * size``: 400 at 50x50, as the thesis's A2C).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mission.grid import Grid, center_of
from mission.sampling import estimate_path
from mission.traversability import neighbour_tau, tau_window
from models.errors import InputError, PlanningError, RunError
from models.registry import Registry
from models.terrain import procedural
from policies.grid4 import MOVES, step_distances
from policies.tiles import CELL_SIZE_M, load_tile, resolve_sources

#: Action names in index order (eq. 3.21).
ACTIONS: tuple[str, ...] = ("N", "S", "E", "W")

#: Observation value of an obstacle or off-map cell in the tau slots.
OBSTACLE_OBS = -1.0


@dataclass(frozen=True)
class RewardConfig:
    """Constants of eq. 3.25 (dimensionless reward units per step).

    Attributes:
        c1_tau: weight of the entered cell's tau (< 1 so that no detour pays for itself).
        c2_distance: weight of the progress D(s) - D(s') in cells.
        obstacle_penalty: subtracted when a move hits an obstacle or the map edge (I_obstacle).
        goal_bonus: added when the goal is reached (I_goal).
        step_cost: subtracted every step (the thesis's -1).
        distance: ``geodesic`` (4-connected steps around obstacles) or ``euclidean`` (straight line).
    """

    c1_tau: float = 0.5
    c2_distance: float = 1.0
    obstacle_penalty: float = 1.0
    goal_bonus: float = 1.0
    step_cost: float = 1.0
    distance: str = "geodesic"

    def __post_init__(self) -> None:
        if self.distance not in ("geodesic", "euclidean"):
            raise InputError(
                f"expected 'geodesic' or 'euclidean', got {self.distance!r}", field="reward.distance"
            )
        for name in ("c1_tau", "c2_distance", "obstacle_penalty", "goal_bonus", "step_cost"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"expected a finite number >= 0, got {v!r}", field=f"reward.{name}")


@dataclass(frozen=True)
class NavConfig:
    """Everything that defines the episode distribution of a :class:`TerrainNavEnv`.

    Attributes:
        size: crop side in cells (1 m each).
        variant: observation variant, a key of :data:`OBSERVATIONS`.
        source: terrain source: ``train``, ``eval``, ``builtin``, ``procedural``, ``flat`` or a DEM path
            (:func:`policies.tiles.resolve_sources`).
        procedural_fraction: probability that an episode uses procedural terrain when DEM tiles exist.
        procedural_relief_m: (low, high) range of the procedural tiles' relief, metres.
        obstacle_fraction: target share of cells covered by random rectangles.
        max_steps: step limit; None = ``8 * size``.
        path_planner: approximate-path estimator (``rrtstar`` as the thesis, ``astar`` exact, ``prm``).
        planner_budget_s: time budget of one planner call, seconds.
        planner_nodes: RRT*/PRM iteration cap (keeps the path repeatable for a seed).
        replan_epsilon_cells: re-plan when the agent is farther than this from the path, cells.
        lookahead_cells: the subgoal lies this far ahead of the agent's progress along the path, cells.
        min_start_goal_cells: least 4-connected steps between start and goal; None = ``max(2, size // 2)``.
        patch_radius: half side of the ``patch`` variant's tau window, cells.
        reward: eq. 3.25 constants.
    """

    size: int = 20
    variant: str = "thesis"
    source: str = "train"
    procedural_fraction: float = 0.25
    procedural_relief_m: tuple[float, float] = (1.0, 6.0)
    obstacle_fraction: float = 0.20
    max_steps: int | None = None
    path_planner: str = "rrtstar"
    planner_budget_s: float = 0.05
    planner_nodes: int = 20000
    replan_epsilon_cells: float = 3.0
    lookahead_cells: float = 3.0
    min_start_goal_cells: int | None = None
    patch_radius: int = 2
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if isinstance(self.size, bool) or not isinstance(self.size, int) or self.size < 3:
            raise InputError(f"expected an integer >= 3 cells, got {self.size!r}", field="size")
        OBSERVATIONS.check(self.variant)
        if not 0.0 <= self.obstacle_fraction < 0.6:
            raise InputError(
                f"expected a fraction in [0, 0.6), got {self.obstacle_fraction!r}", field="obstacle_fraction"
            )
        if not 0.0 <= self.procedural_fraction <= 1.0:
            raise InputError(
                f"expected a probability in [0, 1], got {self.procedural_fraction!r}",
                field="procedural_fraction",
            )
        if self.max_steps is not None and (not isinstance(self.max_steps, int) or self.max_steps < 1):
            raise InputError(f"expected an integer >= 1 or None, got {self.max_steps!r}", field="max_steps")
        for name in ("replan_epsilon_cells", "lookahead_cells", "planner_budget_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"expected a positive number, got {v!r}", field=name)

    @property
    def step_limit(self) -> int:
        """The effective step limit."""
        return self.max_steps if self.max_steps is not None else 8 * self.size

    @property
    def min_steps(self) -> int:
        """The effective least start-goal distance in steps."""
        s = self.min_start_goal_cells
        return s if s is not None else max(2, self.size // 2)


@dataclass(frozen=True)
class Layout:
    """One episode's world: terrain crop, obstacles, start and goal (cells are ``(row, col)``).

    Attributes:
        source: name of the tile the crop came from.
        height: (size, size) metres.
        tau: (size, size) traversability in [0, 1].
        blocked: (size, size) bool obstacles.
        start, goal: cells.
        dist: (size, size) the reward's D, cells to the goal (inf where unreachable).
        shortest_steps: fewest 4-connected moves from start to goal.
        origin: (row, col) of the crop in its tile (None for generated terrain).
    """

    source: str
    height: np.ndarray
    tau: np.ndarray
    blocked: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]
    dist: np.ndarray
    shortest_steps: int
    origin: tuple[int, int] | None = None


# ------------------------------------------------------------------------------------------------------
# Observation variants


def _unit(angle_rad: float) -> tuple[float, float]:
    return math.sin(angle_rad), math.cos(angle_rad)


def thesis_observation(angle_rad: float, tau8) -> np.ndarray:
    """Eq. 3.20 state: ``[sin theta, cos theta, tau_1..tau_8]`` (float32); tau order N, NE, E, ... NW.

    ``angle_rad`` is the direction to the subgoal (x east = 0, counter-clockwise); tau_k is in [0, 1], or
    :data:`OBSTACLE_OBS` (-1) for an obstacle or off-map neighbour. This is what a physics runner builds
    from its own sensing.
    """
    t = np.asarray(tau8, dtype=np.float64).reshape(-1)
    ok = ((t >= 0) & (t <= 1)) | (t == OBSTACLE_OBS)
    if t.size != 8 or not np.all(np.isfinite(t)) or not np.all(ok):
        raise InputError(
            f"expected 8 values in [0, 1] or {OBSTACLE_OBS} (obstacle), got {tau8!r}", field="tau8"
        )
    s, c = _unit(angle_rad)
    return np.concatenate([[s, c], t]).astype(np.float32)


def thesis_observation_at(
    tau: np.ndarray,
    blocked: np.ndarray,
    cell: tuple[int, int],
    subgoal_xy: tuple[float, float],
    cell_size: float,
) -> np.ndarray:
    """The thesis state of an agent at ``cell`` heading for ``subgoal_xy`` (metres) on a tau map.

    ``tau`` (rows, cols) in [0, 1] and ``blocked`` (rows, cols) bool are the runner's current maps (NaN
    tau counts as an obstacle); this is the helper a physics runner calls before
    :meth:`policies.policy.Policy.next_cell`.
    """
    t = np.asarray(tau, dtype=np.float64)
    b = np.asarray(blocked, dtype=bool)
    if t.shape != b.shape or t.ndim != 2:
        raise InputError(f"tau {t.shape} and blocked {b.shape} must be the same 2-D shape", field="tau")
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < b.shape[0] and 0 <= c < b.shape[1]):
        raise InputError(f"{(r, c)} is off the {b.shape[0]}x{b.shape[1]} map", field="cell")
    tau8 = neighbour_tau(t, r, c, blocked=b, obstacle=OBSTACLE_OBS, unknown=OBSTACLE_OBS)
    x, y = center_of(r, c, cell_size)
    return thesis_observation(math.atan2(subgoal_xy[1] - y, subgoal_xy[0] - x), tau8)


def patch_observation(
    angle_rad: float,
    subgoal_dist_cells: float,
    goal_angle_rad: float,
    goal_dist_cells: float,
    patch,
    last_action: int | None,
    *,
    lookahead_cells: float,
    size: int,
) -> np.ndarray:
    """The richer ``patch`` state (float32), documented in the module docstring.

    Distances are scaled to [0, 1] and saturate: the subgoal's by ``2 * lookahead_cells``, the goal's by
    the map ``size``. ``patch`` is the (2k+1, 2k+1) tau window centred on the agent, row 0 south.
    """
    p = np.asarray(patch, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] != p.shape[1] or p.shape[0] % 2 != 1:
        raise InputError(f"expected an odd square tau window, got shape {p.shape}", field="patch")
    onehot = np.zeros(len(ACTIONS))
    if last_action is not None:
        onehot[int(last_action)] = 1.0
    head = [
        *_unit(angle_rad),
        min(subgoal_dist_cells / (2.0 * lookahead_cells), 1.0),
        *_unit(goal_angle_rad),
        min(goal_dist_cells / size, 1.0),
    ]
    return np.concatenate([head, p.ravel(), onehot]).astype(np.float32)


def _thesis_space(cfg: NavConfig) -> spaces.Box:
    low = np.array([-1.0, -1.0] + [OBSTACLE_OBS] * 8, dtype=np.float32)
    return spaces.Box(low, np.ones(10, dtype=np.float32), dtype=np.float32)


def _scalar_space(cfg: NavConfig) -> spaces.Box:
    low = np.array([-1.0] + [OBSTACLE_OBS] * 8, dtype=np.float32)
    return spaces.Box(low, np.ones(9, dtype=np.float32), dtype=np.float32)


def _patch_space(cfg: NavConfig) -> spaces.Box:
    n = (2 * cfg.patch_radius + 1) ** 2
    low = np.array([-1, -1, 0, -1, -1, 0] + [OBSTACLE_OBS] * n + [0] * 4, dtype=np.float32)
    return spaces.Box(low, np.ones_like(low), dtype=np.float32)


def _thesis_obs(env: TerrainNavEnv) -> np.ndarray:
    return thesis_observation(env.subgoal_angle(), env.neighbour_tau())


def _scalar_obs(env: TerrainNavEnv) -> np.ndarray:
    o = thesis_observation(env.subgoal_angle(), env.neighbour_tau())
    return np.concatenate([[np.float32(math.atan2(o[0], o[1]) / math.pi)], o[2:]]).astype(np.float32)


def _patch_obs(env: TerrainNavEnv) -> np.ndarray:
    cfg = env.config
    sub = env.subgoal_xy()
    here = env.agent_xy()
    gx, gy = env.goal_xy()
    cell = env.cell_size
    goal_d = math.hypot(gx - here[0], gy - here[1]) / cell
    return patch_observation(
        env.subgoal_angle(),
        math.hypot(sub[0] - here[0], sub[1] - here[1]) / cell,
        math.atan2(gy - here[1], gx - here[0]) if goal_d > 0 else 0.0,
        goal_d,
        env.tau_patch(cfg.patch_radius),
        env.last_action,
        lookahead_cells=cfg.lookahead_cells,
        size=cfg.size,
    )


#: Observation variants by name: (space builder, observation builder).
OBSERVATIONS: Registry[tuple[Any, Any]] = Registry(
    "observation variant",
    {
        "thesis": (_thesis_space, _thesis_obs),
        "patch": (_patch_space, _patch_obs),
        "scalar": (_scalar_space, _scalar_obs),
    },
    field="variant",
)


# ------------------------------------------------------------------------------------------------------
# The environment


class TerrainNavEnv(gym.Env):
    """Grid navigation over terrain (thesis 3.4); see the module docstring for the MDP.

    Construct with a :class:`NavConfig` or its fields as keywords (``TerrainNavEnv(size=50,
    variant="patch")``). ``reset(options=...)`` may fix parts of the layout: ``height`` (metres),
    ``tau``, ``blocked``, ``start``, ``goal``; the rest is drawn.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium's class attribute

    def __init__(self, config: NavConfig | None = None, **overrides: Any) -> None:
        super().__init__()
        if "reward" in overrides and isinstance(overrides["reward"], dict):
            overrides["reward"] = RewardConfig(**overrides["reward"])
        self.config = replace(config or NavConfig(), **overrides)
        self.cell_size = CELL_SIZE_M
        self._sources, self._procedural = resolve_sources(self.config.source)
        space_fn, self._obs_fn = OBSERVATIONS[self.config.variant]
        self.observation_space = space_fn(self.config)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self.layout: Layout | None = None
        self.cell: tuple[int, int] = (0, 0)
        self.trajectory: list[tuple[int, int]] = []
        self.last_action: int | None = None
        self.steps = 0
        self.replans = 0
        self._path = np.zeros((0, 2))
        self._cum = np.zeros(0)
        self._progress = 0.0
        self._plan_rng = np.random.default_rng(0)

    @property
    def active_layout(self) -> Layout:
        """The layout of the current episode; RunError before the first ``reset()``."""
        if self.layout is None:
            raise RunError("the env has no layout before reset()")
        return self.layout

    # -- geometry ----------------------------------------------------------------------------------
    def agent_xy(self) -> tuple[float, float]:
        """The agent's cell centre, metres."""
        return center_of(self.cell[0], self.cell[1], self.cell_size)

    def goal_xy(self) -> tuple[float, float]:
        """The goal cell centre, metres."""
        return center_of(self.active_layout.goal[0], self.active_layout.goal[1], self.cell_size)

    def approx_path_xy(self) -> np.ndarray:
        """The current approximate path, (n, 2) metres [x, y], start first."""
        return self._path.copy()

    def _set_path(self, pts: np.ndarray) -> None:
        self._path = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        seg = np.hypot(*np.diff(self._path, axis=0).T) if len(self._path) > 1 else np.zeros(0)
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        self._progress = 0.0

    def _project(self, p: tuple[float, float]) -> tuple[float, float]:
        """(distance to the path, arc length of the closest point), metres."""
        pts = self._path
        if len(pts) == 1:
            return math.hypot(p[0] - pts[0, 0], p[1] - pts[0, 1]), 0.0
        a, b = pts[:-1], pts[1:]
        ab = b - a
        L2 = np.maximum((ab**2).sum(axis=1), 1e-12)
        t = np.clip(((np.asarray(p) - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
        q = a + ab * t[:, None]
        d = np.hypot(q[:, 0] - p[0], q[:, 1] - p[1])
        k = int(np.argmin(d))
        return float(d[k]), float(self._cum[k] + t[k] * math.sqrt(L2[k]))

    def _point_at(self, s: float) -> tuple[float, float]:
        s = min(max(s, 0.0), float(self._cum[-1]))
        k = int(np.searchsorted(self._cum, s, side="right") - 1)
        k = min(k, len(self._path) - 2) if len(self._path) > 1 else 0
        if len(self._path) == 1:
            return float(self._path[0, 0]), float(self._path[0, 1])
        seg = self._cum[k + 1] - self._cum[k]
        t = 0.0 if seg <= 0 else (s - self._cum[k]) / seg
        p = self._path[k] + t * (self._path[k + 1] - self._path[k])
        return float(p[0]), float(p[1])

    def subgoal_xy(self) -> tuple[float, float]:
        """The current subgoal, metres: ``lookahead_cells`` beyond the agent's progress on the path."""
        return self._point_at(self._progress + self.config.lookahead_cells * self.cell_size)

    def subgoal_angle(self) -> float:
        """Direction from the agent to the subgoal, radians (x east = 0); the goal's when they coincide."""
        x, y = self.agent_xy()
        sx, sy = self.subgoal_xy()
        if math.hypot(sx - x, sy - y) < 1e-9:
            sx, sy = self.goal_xy()
        return math.atan2(sy - y, sx - x)

    def _free(self, r: int, c: int) -> bool:
        n = self.config.size
        return 0 <= r < n and 0 <= c < n and not self.active_layout.blocked[r, c]

    def neighbour_tau(self) -> np.ndarray:
        """Tau of the 8 neighbours, order N, NE, E, SE, S, SW, W, NW; -1 for obstacles and off-map.

        Read from the layout's per-cell tau map by :func:`mission.traversability.neighbour_tau`, the one
        definition the runner and ``mps validate`` apply to the UGV's sensed map.
        """
        lay = self.active_layout
        return neighbour_tau(
            lay.tau, *self.cell, blocked=lay.blocked, obstacle=OBSTACLE_OBS, unknown=OBSTACLE_OBS
        )

    def tau_patch(self, radius: int) -> np.ndarray:
        """The (2 radius + 1)^2 tau window around the agent (row 0 south); obstacles and off-map -1."""
        lay = self.active_layout
        return tau_window(
            lay.tau, *self.cell, radius, blocked=lay.blocked, obstacle=OBSTACLE_OBS, unknown=OBSTACLE_OBS
        )

    # -- planning ----------------------------------------------------------------------------------
    def _plan(self, start: tuple[int, int]) -> None:
        """Plan the approximate path from ``start`` to the goal (falls back to exact A* if unsolved)."""
        grid = Grid.from_blocked(self.active_layout.blocked, self.cell_size)
        a = center_of(start[0], start[1], self.cell_size)
        seed = int(self._plan_rng.integers(1, 2**31 - 1))
        budget = self.config.planner_budget_s * (1 + self.replans)
        est = estimate_path(
            grid,
            a,
            self.goal_xy(),
            planner=self.config.path_planner,
            budget_s=budget,
            seed=seed,
            node_budget=self.config.planner_nodes,
        )
        if not est.solved:
            est = estimate_path(grid, a, self.goal_xy(), planner="astar", budget_s=budget, seed=seed)
        if not est.solved:
            raise PlanningError(f"no approximate path from {start} to {self.active_layout.goal}")
        self._set_path(np.array(est.path_xy))

    def _track(self) -> bool:
        """Update the progress along the path; re-plan past epsilon. True when it re-planned."""
        d, s = self._project(self.agent_xy())
        if d > self.config.replan_epsilon_cells * self.cell_size:
            self.replans += 1
            self._plan(self.cell)
            return True
        self._progress = max(self._progress, s)
        return False

    # -- episode draws -----------------------------------------------------------------------------
    def _draw_terrain(self, rng: np.random.Generator) -> tuple[str, np.ndarray, np.ndarray, Any]:
        n = self.config.size
        use_proc = self._procedural and (not self._sources or rng.random() < self.config.procedural_fraction)
        if use_proc:
            lo, hi = self.config.procedural_relief_m
            t = procedural(n, n, self.cell_size, rng=rng, relief_m=float(rng.uniform(lo, hi)))
            from policies.tiles import terrain_tau

            return "procedural", np.array(t.height), terrain_tau(t.height, self.cell_size), None
        if not self._sources:
            return "flat", np.zeros((n, n)), np.ones((n, n)), None
        tile = load_tile(self._sources[int(rng.integers(len(self._sources)))])
        rows, cols = tile.shape
        if rows < n or cols < n:
            raise InputError(f"tile {tile.name} is {rows}x{cols} cells, smaller than size {n}", field="size")
        r0, c0 = int(rng.integers(rows - n + 1)), int(rng.integers(cols - n + 1))
        h = tile.height[r0 : r0 + n, c0 : c0 + n]
        return tile.name, h - h.min(), np.array(tile.tau[r0 : r0 + n, c0 : c0 + n]), (r0, c0)

    def _draw_obstacles(self, rng: np.random.Generator) -> np.ndarray:
        n = self.config.size
        blocked = np.zeros((n, n), dtype=bool)
        target = self.config.obstacle_fraction * n * n
        side = max(2, n // 6)
        while blocked.sum() < target:
            h, w = (int(v) for v in rng.integers(1, side + 1, size=2))
            r, c = int(rng.integers(n - h + 1)), int(rng.integers(n - w + 1))
            blocked[r : r + h, c : c + w] = True
        return blocked

    def _distance_field(self, blocked: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
        steps = step_distances(blocked, goal)
        if self.config.reward.distance == "geodesic":
            return steps
        n = self.config.size
        rr, cc = np.mgrid[0:n, 0:n]
        return np.where(np.isfinite(steps), np.hypot(rr - goal[0], cc - goal[1]), np.inf)

    def _draw_layout(self, rng: np.random.Generator, options: dict) -> Layout:
        n = self.config.size
        for _ in range(100):
            if "height" in options:
                h = np.asarray(options["height"], dtype=np.float64)
                if h.shape != (n, n):
                    raise InputError(f"expected shape {(n, n)}, got {h.shape}", field="options.height")
                tau = options.get("tau")
                from policies.tiles import terrain_tau

                tau = terrain_tau(h, self.cell_size) if tau is None else np.asarray(tau, dtype=np.float64)
                name, origin = "options", None
            else:
                name, h, tau, origin = self._draw_terrain(rng)
                tau = np.asarray(options["tau"], dtype=np.float64) if "tau" in options else tau
            blocked = (
                np.asarray(options["blocked"], dtype=bool)
                if "blocked" in options
                else self._draw_obstacles(rng)
            )
            if blocked.shape != (n, n) or tau.shape != (n, n):
                raise InputError(
                    f"blocked and tau must be {(n, n)}, got {blocked.shape} and {tau.shape}", field="options"
                )
            goal = self._pick(options, "goal", blocked, None, rng)
            if goal is None:
                continue
            steps = step_distances(blocked, goal)
            start = self._pick(options, "start", blocked, steps, rng)
            if start is None:
                continue
            dist = self._distance_field(blocked, goal)
            return Layout(name, h, tau, blocked, start, goal, dist, int(steps[start]), origin)
        raise RunError(
            f"could not draw a start and goal {self.config.min_steps}+ steps apart in 100 tries "
            f"(size {n}, obstacle_fraction {self.config.obstacle_fraction})"
        )

    def _pick(self, options, key, blocked, steps, rng) -> tuple[int, int] | None:
        n = self.config.size
        if key in options:
            r, c = (int(v) for v in options[key])
            if not (0 <= r < n and 0 <= c < n) or blocked[r, c]:
                raise InputError(f"{(r, c)} is off the {n}x{n} map or blocked", field=f"options.{key}")
            if steps is not None and not np.isfinite(steps[r, c]):
                raise InputError(f"{(r, c)} cannot reach the goal", field=f"options.{key}")
            return r, c
        ok = ~blocked
        if steps is not None:
            ok &= np.isfinite(steps) & (steps >= self.config.min_steps)
        cand = np.argwhere(ok)
        if len(cand) == 0:
            return None
        r, c = cand[int(rng.integers(len(cand)))]
        return int(r), int(c)

    # -- gymnasium API -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Draw a new layout (or take the fixed parts from ``options``) and plan its approximate path."""
        super().reset(seed=seed)
        self.layout = self._draw_layout(self.np_random, dict(options or {}))
        # Planner seeds come from their own stream, so re-plans (which depend on the policy's moves)
        # never shift the next episode's draws: every policy meets the same episodes for a seed.
        self._plan_rng = np.random.default_rng(int(self.np_random.integers(2**63)))
        self.cell = self.layout.start
        self.trajectory = [self.cell]
        self.last_action = None
        self.steps = 0
        self.replans = 0
        self._plan(self.cell)
        return self._obs_fn(self), self._info(False, False)

    def _info(self, hit: bool, replanned: bool) -> dict:
        return {
            "cell": self.cell,
            "goal": self.active_layout.goal,
            "is_success": self.cell == self.active_layout.goal,
            "hit_obstacle": hit,
            "replanned": replanned,
            "replans": self.replans,
            "source": self.active_layout.source,
        }

    def step(self, action):
        """Move one cell N, S, E or W (stay on a hit) and score the move with eq. 3.25."""
        if self.layout is None:
            raise RunError("step() called before reset()")
        a = int(action)
        if not 0 <= a < len(ACTIONS):
            raise InputError(f"expected an action in 0..{len(ACTIONS) - 1}, got {action!r}", field="action")
        rc = self.config.reward
        r, c = self.cell
        dr, dc = MOVES[a]
        hit = not self._free(r + dr, c + dc)
        new = (r, c) if hit else (r + dr, c + dc)
        d0, d1 = self.layout.dist[r, c], self.layout.dist[new]
        at_goal = new == self.layout.goal
        reward = (
            rc.c1_tau * float(self.layout.tau[new])
            + rc.c2_distance * float(d0 - d1)
            - rc.obstacle_penalty * hit
            + rc.goal_bonus * at_goal
            - rc.step_cost
        )
        self.cell = new
        self.trajectory.append(new)
        self.last_action = a
        self.steps += 1
        replanned = False if at_goal else self._track()
        truncated = (not at_goal) and self.steps >= self.config.step_limit
        return self._obs_fn(self), float(reward), bool(at_goal), bool(truncated), self._info(hit, replanned)
