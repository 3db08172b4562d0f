"""Approximate path-length estimators for UGV bids: RRT* and PRM through OMPL 2.x on the grid.

Problem: a 2-D :class:`ompl.base.RealVectorStateSpace` over the tile in metres (x in [0, width], y
in [0, depth]). A state is valid when its cell is free (:func:`mission.grid.point_free`); a motion
is valid when the straight segment crosses only free cells, checked *exactly* by a grid traversal
(:func:`mission.grid.segment_free`, a custom ``MotionValidator``) instead of OMPL's sampling at a
fixed resolution: no thin wall is ever jumped and one check is one compiled call.

Scheme of :func:`estimate_path` (the measured effect of each step is in docs/planners.md):

1. ``direct``: when the straight segment start -> goal is free it is the answer (exact, no
   sampling).
2. First solution: the planner runs until its first exact solution (the objective's cost threshold
   is infinite), ``budget_s`` seconds, or ``node_budget`` iterations. RRT* uses OMPL's informed
   sampling (once a solution exists, samples come from the ellipse that can still improve it).
3. Refinement: RRT* continues for ``max(refine_iterations, refine_factor x its iterations to the
   first solution)`` more iterations; PRM grows its roadmap for ``prm_refine_s`` more seconds.
   Both stop earlier when ``budget_s`` (or ``node_budget``) is spent.
   ``anytime=True`` instead refines until the whole budget is spent (the thesis's usage).
4. The path is shortened with ``PathSimplifier.simplifyMax`` (shortcuts, vertex reduction,
   smoothing; every new segment goes through the same exact motion check).

Determinism: OMPL's RNG is reseeded from ``seed`` on every call (``ompl.util.RNG.setSeed(seed %
(2**31 - 2) + 1)``; OMPL refuses seed 0). RRT* is single-threaded and its refinement is counted in
iterations, so the same seed gives the same path whenever the run ends before ``budget_s`` does
(always with a ``node_budget`` and a generous ``budget_s``); a run cut by the clock depends on the
machine's speed. PRM checks for a solution in a second thread (every millisecond) while the roadmap
grows and refines by time, so PRM is not repeatable; a ``node_budget`` is refused for PRM (its
termination condition would be called from that thread).

Unsolved -> ``Estimate(solved=False, length_m=inf)``; a start or goal off the tile or in a blocked
cell raises :class:`PlanningError`. Estimators are registered by name in :data:`ESTIMATORS`.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mission.astar import astar
from mission.grid import Grid, point_free, segment_free
from mission.problem import PlanningProblem
from models.errors import PlanningError
from models.registry import Registry


@dataclass(frozen=True)
class Estimate:
    """The result of one estimator query.

    Attributes:
        length_m: path length in metres (``inf`` when unsolved).
        path_xy: waypoints (x, y) metres from start to goal (empty when unsolved).
        solved: True when an exact collision-free path was found within the budget.
        time_s: wall time of the whole call, seconds (setup, solve, simplification).
        planner: registry name of the estimator that ran.
        solve_s: seconds inside the planner's solve (the time to the first solution).
        iterations: planner iterations (RRT*) or roadmap milestones (PRM); 0 for a direct segment /
            A*.
        method: ``"direct"``, ``"sampling"`` or ``"exact"`` (A*), for the logs.
        first_length_m: length of the planner's first solution before refinement and
            simplification, metres (``length_m`` for a direct segment or A*).
    """

    length_m: float
    path_xy: tuple[tuple[float, float], ...]
    solved: bool
    time_s: float
    planner: str
    solve_s: float = 0.0
    iterations: int = 0
    method: str = "sampling"
    first_length_m: float = math.nan


@dataclass(frozen=True)
class SamplingConfig:
    """Planner options beyond the budget (the defaults are the ones the benchmark measured).

    Attributes:
        direct: try the straight segment before sampling.
        refine_iterations: RRT* iterations after the first solution (at least).
        refine_factor: RRT* refines for at least this many times the iterations it took to find its
            first solution (harder maps get more refinement).
        prm_refine_s: PRM roadmap-growing seconds after the first solution.
        anytime: refine until ``budget_s`` is spent instead of the two limits above.
        informed: RRT* informed sampling (OMPL ``setInformedSampling``).
        simplify: shorten the solution with OMPL's ``simplifyMax``.
        range_m: RRT* extension length in metres; None = OMPL's default (0.2 x tile diagonal).
        goal_bias: RRT* probability of sampling the goal.
        prm_neighbours: PRM's k nearest neighbours per milestone; None = OMPL's default (10).
        rewire_factor: RRT* rewiring radius factor; None = OMPL's default (1.1).

    """

    direct: bool = True
    refine_iterations: int = 50
    refine_factor: float = 2.0
    prm_refine_s: float = 0.005
    anytime: bool = False
    informed: bool = True
    simplify: bool = True
    range_m: float | None = None
    goal_bias: float = 0.05
    prm_neighbours: int | None = None
    rewire_factor: float | None = None


DEFAULT_CONFIG = SamplingConfig()


def _result(path_xy, t_start: float, planner: str, **kw) -> Estimate:
    pts = tuple((float(x), float(y)) for x, y in path_xy)
    length = sum(math.dist(a, b) for a, b in itertools.pairwise(pts))
    kw.setdefault("first_length_m", length)
    return Estimate(length, pts, True, time.perf_counter() - t_start, planner, **kw)


def _unsolved(t_start: float, planner: str, **kw) -> Estimate:
    return Estimate(math.inf, (), False, time.perf_counter() - t_start, planner, **kw)


def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:  # pragma: no cover - ompl is a declared dependency
        raise PlanningError(f"the OMPL Python bindings (ompl>=2.0) cannot be imported: {exc}") from None
    return ob, og, ou


class _Counter:
    """A termination condition counted in calls (RRT* evaluates it once per iteration)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.calls = 0

    def __call__(self) -> bool:
        self.calls += 1
        return self.calls > self.limit


def _iterations(planner) -> int:
    if hasattr(planner, "numIterations"):
        return int(planner.numIterations())
    return int(planner.milestoneCount())


def _ompl_estimate(
    make_planner: Callable,
    name: str,
    problem: PlanningProblem,
    *,
    budget_s: float,
    seed: int,
    node_budget: int | None,
    config: SamplingConfig,
    t_start: float,
) -> Estimate:
    ob, og, ou = _ompl()
    ou.setLogLevel(ou.LOG_NONE)  # OMPL logs through its own handler; we raise or return instead
    ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)
    grid = problem.grid
    blocked, cell = grid.blocked, grid.cell_size
    # Load (or compile) the checks for this array type now, so that it never eats the budget.
    point_free(blocked, cell, 0.0, 0.0)
    segment_free(blocked, cell, 0.0, 0.0, 0.0, 0.0)
    width, depth = grid.extent_m
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, 0.0)
    bounds.setHigh(0, width)
    bounds.setLow(1, 0.0)
    bounds.setHigh(1, depth)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: point_free(blocked, cell, s[0], s[1]))
    si = ss.getSpaceInformation()

    motion_validator: Any = ob.MotionValidator  # a base class from a lazily imported module

    class _GridMotion(motion_validator):
        """Exact segment check against the occupancy grid."""

        def checkMotion(self, a, b):  # OMPL's method name
            return segment_free(blocked, cell, a[0], a[1], b[0], b[1])

    motion = _GridMotion(si)
    si.setMotionValidator(motion)
    start, goal = space.allocState(), space.allocState()
    start[0], start[1] = problem.start_xy
    goal[0], goal[1] = problem.goal_xy
    ss.setStartAndGoalStates(start, goal)
    objective = ob.PathLengthOptimizationObjective(si)
    objective.setCostThreshold(ob.Cost(math.inf))  # any solution satisfies: stop at the first one
    ss.setOptimizationObjective(objective)
    planner = make_planner(si, config)
    ss.setPlanner(planner)
    ss.setup()
    deadline = time.perf_counter() + budget_s  # the budget is the planner's: setup is not counted
    counter = _Counter(node_budget) if node_budget is not None else None

    def condition(seconds: float, extra: _Counter | None = None):
        ptc = ob.timedPlannerTerminationCondition(max(seconds, 1e-6))
        for c in (counter, extra):
            if c is not None:
                ptc = ob.plannerOrTerminationCondition(ptc, ob.PlannerTerminationCondition(c))
        return ptc

    t0 = time.perf_counter()
    ss.solve(condition(deadline - t0))
    solve_s = time.perf_counter() - t0
    if not ss.haveExactSolutionPath():
        return _unsolved(t_start, name, solve_s=solve_s, iterations=_iterations(planner))
    first_path = og.PathGeometric(ss.getSolutionPath())  # a copy: kept if refinement adds nothing
    first_length = float(first_path.length())
    remaining = deadline - time.perf_counter()
    rrt = name == "rrtstar"
    refine = config.anytime or (config.refine_iterations > 0 if rrt else config.prm_refine_s > 0)
    if refine and remaining > 0 and (counter is None or counter.calls <= counter.limit):
        # Clear the first solution: it met the infinite threshold and would outrank better ones.
        objective.setCostThreshold(ob.Cost(0.0))
        ss.getProblemDefinition().clearSolutionPaths()
        if config.anytime:
            ss.solve(condition(remaining))
        elif rrt:
            extra = max(config.refine_iterations, round(config.refine_factor * _iterations(planner)))
            ss.solve(condition(remaining, _Counter(extra)))
        else:
            ss.solve(condition(min(remaining, config.prm_refine_s)))
    # PRM reports nothing when its (time-bounded) refinement ends before its solution thread looks.
    path = ss.getSolutionPath() if ss.haveExactSolutionPath() else first_path
    if config.simplify:
        og.PathSimplifier(si).simplifyMax(path)
    pts = [(s[0], s[1]) for s in path.getStates()]
    for a, b in itertools.pairwise(pts):  # the answer must be collision-free, always
        if not segment_free(blocked, cell, a[0], a[1], b[0], b[1]):
            raise PlanningError(f"{name}: OMPL returned a segment {a} -> {b} through a blocked cell")
    return _result(
        pts, t_start, name, solve_s=solve_s, iterations=_iterations(planner), first_length_m=first_length
    )


def _make_rrtstar(si, config: SamplingConfig):
    from ompl import geometric as og

    p = og.RRTstar(si)
    if config.range_m is not None:
        p.setRange(float(config.range_m))
    p.setGoalBias(float(config.goal_bias))
    p.setInformedSampling(bool(config.informed))
    if config.rewire_factor is not None:
        p.setRewireFactor(float(config.rewire_factor))
    return p


def _make_prm(si, config: SamplingConfig):
    from ompl import geometric as og

    p = og.PRM(si)
    if config.prm_neighbours is not None:
        p.setMaxNearestNeighbors(int(config.prm_neighbours))
    return p


def _astar_estimate(problem: PlanningProblem, *, t_start: float, **_) -> Estimate:
    path = astar(problem.grid.blocked, problem.start_cell, problem.goal_cell)
    if path is None:
        return _unsolved(t_start, "astar", method="exact")
    centres = [problem.grid.center_of(r, c) for r, c in path.cells]
    # The exact A* length runs between cell centres; the ends are the true points.
    pts = (
        [problem.start_xy, *centres[1:-1], problem.goal_xy]
        if len(centres) > 1
        else [problem.start_xy, problem.goal_xy]
    )
    return _result(pts, t_start, "astar", method="exact")


def _sampling(make_planner: Callable, name: str) -> Callable[..., Estimate]:
    def run(problem: PlanningProblem, **kw) -> Estimate:
        return _ompl_estimate(make_planner, name, problem, **kw)

    return run


#: Estimators by name. ``astar`` is the exact grid A* (centre to centre) for comparison.
ESTIMATORS: Registry[Callable[..., Estimate]] = Registry(
    "estimator",
    {
        "rrtstar": _sampling(_make_rrtstar, "rrtstar"),
        "prm": _sampling(_make_prm, "prm"),
        "astar": _astar_estimate,
    },
    error=PlanningError,
)


def estimate_path(
    grid: Grid,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    *,
    planner: str = "rrtstar",
    budget_s: float,
    seed: int,
    node_budget: int | None = None,
    config: SamplingConfig = DEFAULT_CONFIG,
) -> Estimate:
    """Estimate the collision-free path length from ``start_xy`` to ``goal_xy`` (metres) on ``grid``.

    Args:
        grid: the occupancy grid (its ``blocked`` cells are obstacles; ``cost`` is ignored here).
        start_xy: start (x, y) in metres, tile frame.
        goal_xy: goal (x, y) in metres.
        planner: a name in :data:`ESTIMATORS` (``rrtstar``, ``prm``, ``astar``).
        budget_s: planner time limit in seconds (> 0); the caller grows it on re-runs.
        seed: seeds OMPL's RNG (see the module docstring for what is repeatable).
        node_budget: optional cap on RRT* iterations (first solution and refinement together); with a
            generous ``budget_s`` the estimate is repeatable. Not accepted for ``prm``.
        config: further options (:class:`SamplingConfig`).
    """
    t_start = time.perf_counter()
    estimate = ESTIMATORS.get(planner)
    if (
        isinstance(budget_s, bool)
        or not isinstance(budget_s, (int, float))
        or not budget_s > 0
        or not math.isfinite(budget_s)
    ):
        raise PlanningError(f"budget_s must be a positive finite number of seconds, got {budget_s!r}")
    if node_budget is not None:
        if isinstance(node_budget, bool) or not isinstance(node_budget, int) or node_budget < 1:
            raise PlanningError(f"node_budget must be an integer >= 1 or None, got {node_budget!r}")
        if planner == "prm":
            raise PlanningError(
                "node_budget is not supported for prm (its solution check runs in a "
                "second thread); use rrtstar for repeatable estimates"
            )
    problem = PlanningProblem(grid, start_xy, goal_xy)
    if config.direct and grid.segment_free(problem.start_xy, problem.goal_xy):
        return _result([problem.start_xy, problem.goal_xy], t_start, planner, method="direct")
    return estimate(
        problem,
        budget_s=float(budget_s),
        seed=int(seed),
        node_budget=node_budget,
        config=config,
        t_start=t_start,
    )


def estimate_many(
    grid: Grid,
    start_xy: tuple[float, float],
    goals_xy,
    **kw,
) -> list[Estimate]:
    """:func:`estimate_path` from one start to each goal in turn (same keyword arguments)."""
    return [estimate_path(grid, start_xy, g, **kw) for g in goals_xy]


__all__ = ["DEFAULT_CONFIG", "ESTIMATORS", "Estimate", "SamplingConfig", "estimate_many", "estimate_path"]
