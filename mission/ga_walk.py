"""The multi-step GA walk of thesis section 3.3.3: GA steps on a height tile toward a goal.

Each step senses the 8 sector taus around the robot, marks sensed neighbours below ``tau_block``
as obstacles, asks a path estimator (a callable: A* here, RRT*/PRM through the mission floor's
estimators) for a polyline to the goal, and lets :func:`mission.ga.run_ga` choose the step
``[r, theta]`` of eq. 3.5 against it. The GA itself (coding, operators, the local problem) is
:mod:`mission.ga`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mission.features import NEIGHBOURS
from mission.fuzzy import FuzzyModel
from mission.ga import GAConfig, LocalProblem, closest_point_on_polyline, run_ga
from mission.traversability import neighbour_tau, tau_maps
from models.errors import InputError

# A path estimator: (blocked (rows, cols) bool, start_xy, goal_xy) -> polyline [(x, y), ...] or
# None.
PathPlanner = Callable[
    [np.ndarray, tuple[float, float], tuple[float, float]], Sequence[Sequence[float]] | None
]


@dataclass(frozen=True)
class WalkConfig:
    """Settings of the multi-step GA walk (metres unless named otherwise).

    ``tau_block``: a sensed neighbour with tau below it is marked as an obstacle (the thesis's fix
    for
    local minima); ``replan_distance_m``: re-run the path estimator when the robot is farther than
    this
    from its path; ``epsilon_cells``: obstacle buffer of eq. 3.9 in cells (0.75 keeps the search
    point
    out of the blocked square); ``blocked_penalty``: added to Phi for a search point in a blocked or
    off-tile cell (such a step is never taken); a robot that moved less than ``stall_distance_m`` over
    the last ``stall_steps`` steps is stalled: the next cell of its path is marked and the path re-run.
    """

    ga: GAConfig = field(default_factory=GAConfig)
    weights: tuple[float, float] = (0.5, 0.5)
    tau_block: float = 0.2
    replan_distance_m: float = 2.0
    goal_tolerance_m: float = 1.0
    epsilon_cells: float = 0.75
    max_steps: int = 400
    max_replans: int = 30
    blocked_penalty: float = 1000.0
    stall_steps: int = 20
    stall_distance_m: float = 1.0


@dataclass(frozen=True)
class WalkResult:
    """Outcome of :func:`walk`: reached the goal or why not, steps taken, trajectory and replans."""

    reached: bool
    steps: int
    replans: int
    trajectory: tuple[tuple[float, float], ...]
    marked_cells: int
    reason: str
    ga_time_s: float


def _cell(x: float, y: float, cell: float) -> tuple[int, int]:
    from mission.grid import cell_of

    return cell_of(x, y, cell)


def astar_planner(cell_size: float) -> PathPlanner:
    """Wrap :func:`mission.astar.astar` as a :data:`PathPlanner` over cell centres."""
    from mission.astar import astar
    from mission.grid import center_of

    def plan(blocked: np.ndarray, start_xy: tuple[float, float], goal_xy: tuple[float, float]):
        res = astar(blocked, _cell(*start_xy, cell_size), _cell(*goal_xy, cell_size))
        return None if res is None else [center_of(r, c, cell_size) for r, c in res.cells]

    return plan


def estimator_planner(
    cell_size: float, *, planner: str = "rrtstar", budget_s: float = 0.05, seed: int = 0, retries: int = 2
) -> PathPlanner:
    """Wrap :func:`mission.sampling.estimate_path` (RRT* by default, as the thesis) as a planner.

    An unsolved estimate is re-run up to ``retries`` times with twice the previous budget (seconds).
    """
    from mission.grid import Grid
    from mission.sampling import estimate_path

    def plan(blocked: np.ndarray, start_xy: tuple[float, float], goal_xy: tuple[float, float]):
        grid = Grid(blocked, np.ones(blocked.shape), cell_size)
        for k in range(retries + 1):  # an unsolved estimate is re-run with twice the budget
            est = estimate_path(
                grid, start_xy, goal_xy, planner=planner, budget_s=budget_s * 2**k, seed=seed + k
            )
            if est.solved:
                return list(est.path_xy)
        return None

    return plan


def _trim_path(path: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Keep the part of the polyline after the point closest to ``pos`` (the robot goes forward)."""
    if len(path) < 2:
        return path
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(((pos - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-300), 0, 1)
    proj = a + t[:, None] * ab
    i = int(np.argmin(((proj - pos) ** 2).sum(axis=1)))
    return np.vstack([proj[i], path[i + 1 :]])


def walk(
    height: np.ndarray,
    cell_size: float,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    *,
    planner: PathPlanner,
    rng: np.random.Generator,
    blocked: np.ndarray | None = None,
    model: FuzzyModel | None = None,
    config: WalkConfig | None = None,
    tau: np.ndarray | None = None,
) -> WalkResult:
    """Walk from start to goal by repeated GA steps over the 8 sensed neighbour taus (thesis 3.3.3).

    At each step the robot "senses" the tau of its 8 neighbour cells (perfect LiDAR, as the thesis
    assumes) by the one neighbour-tau definition (:func:`mission.traversability.neighbour_tau`) on
    ``tau``, the per-cell tau map (default: ``tau_maps(height)`` with ``model``; pass a whole tile's
    map cropped to avoid edge effects), marks those below ``tau_block`` as obstacles, and the GA picks
    [r, theta] with sector k of 8 centred on neighbour direction k. The path estimator re-runs when
    the robot strays farther than ``replan_distance_m`` from its path or a newly marked cell lies on it.
    """
    import time

    cfg = config if config is not None else WalkConfig()
    model = model if model is not None else FuzzyModel()
    h = np.asarray(height, dtype=np.float64)
    rows, cols = h.shape
    occ = np.zeros((rows, cols), dtype=bool) if blocked is None else np.array(blocked, dtype=bool)
    if occ.shape != h.shape:
        raise InputError(f"blocked shape {occ.shape} differs from height shape {h.shape}", field="blocked")
    tau_map = tau_maps(h, cell_size, model).tau if tau is None else np.asarray(tau, dtype=np.float64)
    if tau_map.shape != h.shape:
        raise InputError(f"tau shape {tau_map.shape} differs from height shape {h.shape}", field="tau")
    for name, (x, y) in (("start_xy", start_xy), ("goal_xy", goal_xy)):
        r, c = _cell(x, y, cell_size)
        if not (0 <= r < rows and 0 <= c < cols) or occ[r, c]:
            raise InputError(f"({x}, {y}) is outside the tile or in a blocked cell", field=name)
    # Sector k of the GA is centred on neighbour k's direction (theta from +x, counter-clockwise).
    angles = np.array([math.atan2(dr, dc) for dr, dc in NEIGHBOURS])
    order = np.argsort(np.mod(angles, 2 * math.pi))  # sector 0 = E (0 rad), 1 = NE, ... counter-clockwise
    pos = np.array(start_xy, dtype=np.float64)
    goal = np.array(goal_xy, dtype=np.float64)
    traj = [tuple(pos)]
    replans, marked, ga_time = 0, 0, 0.0
    last_stall = -cfg.stall_steps

    def plan(p: np.ndarray) -> np.ndarray | None:
        res = planner(occ, (float(p[0]), float(p[1])), (float(goal[0]), float(goal[1])))
        if res is None or len(res) == 0:
            return None
        return np.vstack([p, np.asarray(res, dtype=np.float64).reshape(-1, 2), goal])

    path = plan(pos)
    if path is None:
        return WalkResult(False, 0, 0, tuple(traj), 0, "no path from the estimator", 0.0)
    for step in range(cfg.max_steps):
        if np.hypot(*(goal - pos)) <= cfg.goal_tolerance_m:
            return WalkResult(True, step, replans, tuple(traj), marked, "reached", ga_time)
        r, c = _cell(pos[0], pos[1], cell_size)
        taus = neighbour_tau(tau_map, r, c, obstacle=0.0, unknown=0.0)
        new_block = False
        for k, (dr, dc) in enumerate(NEIGHBOURS):
            rr, cc = r + dr, c + dc
            if 0 <= rr < rows and 0 <= cc < cols and taus[k] < cfg.tau_block and not occ[rr, cc]:
                if _cell(goal[0], goal[1], cell_size) != (rr, cc):
                    occ[rr, cc] = True
                    marked += 1
                    new_block = True
        path = _trim_path(path, pos)
        far = float(np.hypot(*(closest_point_on_polyline(pos[None], path)[0] - pos))) > cfg.replan_distance_m
        on_path = new_block and any(
            0 <= a < rows and 0 <= b < cols and occ[a, b]
            for a, b in (_cell(x, y, cell_size) for x, y in path[1:-1])
        )
        stalled = (
            len(traj) > cfg.stall_steps
            and step - last_stall >= cfg.stall_steps
            and math.dist(traj[-1], traj[-1 - cfg.stall_steps]) < cfg.stall_distance_m
        )
        if stalled:
            # Stuck between two points (the thesis's local minimum): the cell the path enters next
            # is what keeps pulling the robot back, so it becomes an obstacle and the path is re-run.
            last_stall = step
            goal_cell = _cell(goal[0], goal[1], cell_size)
            for x, y in path[1:]:
                nxt = _cell(x, y, cell_size)
                if nxt != (r, c):
                    if nxt != goal_cell and 0 <= nxt[0] < rows and 0 <= nxt[1] < cols and not occ[nxt]:
                        occ[nxt] = True
                        marked += 1
                    break
        if far or on_path or stalled:
            if replans >= cfg.max_replans:
                return WalkResult(False, step, replans, tuple(traj), marked, "too many replans", ga_time)
            replanned = plan(pos)
            replans += 1
            if replanned is None:
                return WalkResult(False, step, replans, tuple(traj), marked, "no path after marking", ga_time)
            path = replanned
        # Obstacles near the robot (blocked cells within 2 cells, and the tile edge as a ring of
        # cells).
        rr, cc = np.mgrid[r - 2 : r + 3, c - 2 : c + 3]
        inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
        is_obs = ~inside
        is_obs[inside] = occ[rr[inside], cc[inside]]
        obs = np.stack([(cc[is_obs] + 0.5) * cell_size, (rr[is_obs] + 0.5) * cell_size], axis=1)
        problem = LocalProblem(
            position=(float(pos[0]), float(pos[1])),
            path_xy=path,
            sector_tau=taus[order],
            obstacles=obs,
            weights=cfg.weights,
            epsilon=cfg.epsilon_cells * cell_size,
        )

        def objective(x: np.ndarray, problem: LocalProblem = problem) -> np.ndarray:
            # Eq. 3.12 plus a flat penalty for a search point inside a blocked or off-tile cell: the
            # quadratic penalty alone is weak right at a cell's edge (g ~ 0.04 m there).
            pts = problem.search_points(x)
            cr = np.floor(pts[:, 1] / cell_size).astype(np.int64)
            cc_ = np.floor(pts[:, 0] / cell_size).astype(np.int64)
            off = (cr < 0) | (cr >= rows) | (cc_ < 0) | (cc_ >= cols)
            hit = off.copy()
            hit[~off] = occ[cr[~off], cc_[~off]]
            return problem(x) + cfg.blocked_penalty * hit

        t0 = time.perf_counter()
        res = run_ga(objective, cfg.ga, rng)
        ga_time += time.perf_counter() - t0
        step_xy = problem.search_points(np.array([res.x]))[0]
        nr, nc = _cell(step_xy[0], step_xy[1], cell_size)
        if 0 <= nr < rows and 0 <= nc < cols and not occ[nr, nc]:
            pos = step_xy
            traj.append((float(pos[0]), float(pos[1])))
    reached = bool(np.hypot(*(goal - pos)) <= cfg.goal_tolerance_m)
    return WalkResult(
        reached,
        cfg.max_steps,
        replans,
        tuple(traj),
        marked,
        "reached" if reached else "max steps",
        ga_time,
    )
