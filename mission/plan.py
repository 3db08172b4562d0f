"""The planning pipeline behind ``mps plan``: scenario in, allocation and conflict-free paths out.

Steps (DESIGN.md "One mission, as data", steps 2-5, and the thesis's hybrid method, Fig. 2.16):

1. Terrain: :func:`models.dem.terrain_from_source` from ``[terrain]`` (or the ``terrain`` given).
2. Grid: :func:`mission.grid.build_grid` (slope limit, obstacles, seeded random cells), then
   :func:`mission.grid.check_placements`; UGV starts must lie in distinct cells.
3. Bids: UAVs with the straight-line distance; UGVs with ``allocation.ugv_estimator``: ``rrtstar``
   or ``prm`` (OMPL through :func:`mission.sampling.estimate_path`, ``estimator_budget_s`` per leg)
   or ``dijkstra`` (exact: one Dijkstra per leg origin gives every task at once). Every leg (agent,
   origin, task) is estimated once per auction (IACA's leg cache).
4. IACA (:func:`mission.iaca.run_iaca`) on the comm graph of ``[comm]``, drawn from the seed.
5. A* per UGV leg through its bundle (UAV legs are straight lines at cruise altitude).
6. Situation assessment (:mod:`mission.assessment`): re-run steps 3-5 with a doubled estimator
   budget while some UGV's ``|A* - estimate| / A*`` exceeds ``sa_threshold`` (``max_reruns``).
7. CBCA (:func:`mission.cbca_run.run_cbca`) over the UGV timed paths (task cells as milestones). A
   run that ends before every UGV has finished its route (a deadlock among UGVs, or the tick
   limit) would leave a truncated plan: :func:`plan_mission` raises :class:`PlanningError` naming
   the status, the unfinished UGVs and the tasks they did not reach, and returns no plan.

Randomness: one ``numpy.random.Generator`` from the scenario seed is split with ``spawn`` into the
terrain, grid, comm graph, estimator seeds and IACA (message loss) streams, so each stage's draws do
not shift another's. Same scenario and seed give the same plan.json (``wall_time_s`` aside) with the
``dijkstra`` estimator; RRT* stops at its first solution, so it repeats too unless the time budget
cuts a search short; PRM's roadmap depends on thread timing (mission/sampling.py).

The score is eq. 2.9 summed along the bundles as executed: UGV legs with their A* lengths, UAV legs
straight (IACA's own, estimate-based score is kept as ``score_estimated``). The A* legs are
:mod:`mission.legs`; the plan.json document is :mod:`mission.plan_json`. A task whose A* leg
turns out unreachable is dropped from its bundle into ``unassigned`` with a warning.
"""

from __future__ import annotations

import itertools
import math
import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mission.assessment import AssessmentResult, Rerun, assess_and_rerun
from mission.astar import dijkstra_lengths
from mission.bids import BidAgent, BidTask, bundle_score, euclidean
from mission.cbca_run import CbcaResult, run_cbca
from mission.comm import CommGraph, make_comm_graph
from mission.grid import Grid, build_grid, cell_of, center_of, check_placements
from mission.iaca import IacaResult, run_iaca
from mission.legs import LegPlanner, bresenham, polyline_m
from mission.names import UGV_ESTIMATORS
from mission.scenario import Scenario, scenario_error
from models.errors import PlanningError, TerrainError
from models.terrain import Terrain

Cell = tuple[int, int]


@dataclass(frozen=True)
class AgentPlan:
    """One agent's part of the plan.

    Attributes:
        name, kind: as in the scenario.
        bundle: task names in execution order.
        estimate_m: the bundle path length the agent bid with (estimator legs), metres.
        astar_m: UGVs: the A* length of the bundle before avoidance; UAVs: the straight length.
        length_m: metric length of ``path``, metres.
        path: (x, y) metres: UGVs the executed cell centres (waits dropped), UAVs start then tasks.
        cells: (row, col, tick), one tick per move, waits repeat a cell (UAVs: the straight legs
            rasterised to 8-connected cells).
        altitude_m: UAV cruise height above ground (None for UGVs).

    """

    name: str
    kind: str
    bundle: tuple[str, ...]
    estimate_m: float
    astar_m: float
    length_m: float
    path: tuple[tuple[float, float], ...]
    cells: tuple[tuple[int, int, int], ...]
    altitude_m: float | None = None


@dataclass(frozen=True)
class EstimatorStats:
    """What the UGV bid estimator cost in the kept auction."""

    name: str
    budget_s: float
    legs: int
    unsolved: int
    time_s: float


@dataclass(frozen=True)
class Plan:
    """A planned mission: the inputs it was built on and everything ``plan.json`` reports."""

    scenario: Scenario
    terrain: Terrain
    grid: Grid
    graph: CommGraph
    iaca: IacaResult
    assessment: AssessmentResult
    estimator: EstimatorStats
    agents: dict[str, AgentPlan]
    unassigned: tuple[str, ...]
    score: float
    avoidance: CbcaResult | None
    totals: dict[str, int]
    wall_time_s: float
    warnings: tuple[str, ...] = field(default=())

    @property
    def reruns(self) -> tuple[Rerun, ...]:
        """The situation-assessment re-runs, in order."""
        return self.assessment.reruns


# --------------------------------------------------------------------------------------------------
# Bids


class UgvEstimator:
    """The UGV leg estimator of one auction (a :data:`mission.bids.DistanceFn` for UGVs).

    ``name`` is ``rrtstar``, ``prm`` or ``dijkstra``. For the OMPL planners each leg gets its own
    seed, ``seed`` plus a CRC of (agent id, origin, task id), so a leg's estimate does not depend on
    the order the auction asks for it. Unsolved legs and tasks in blocked cells give ``inf``.
    """

    def __init__(self, grid: Grid, name: str, *, budget_s: float, seed: int) -> None:
        UGV_ESTIMATORS.check(name)
        self.grid, self.name, self.budget_s, self.seed = grid, name, float(budget_s), int(seed)
        self._fields: dict[Cell, np.ndarray] = {}
        self._cache: dict[tuple[int, float, float, int], float] = {}
        self.legs = 0
        self.unsolved = 0
        self.time_s = 0.0
        if name != "dijkstra":
            self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled validity checks and OMPL before any timed bid.

        The first call of a numba function loads its machine code (tens of milliseconds), which
        would otherwise be spent inside the first leg's time budget and change its estimate.
        """
        from mission import sampling
        from mission.grid import point_free, segment_free

        b, cell = self.grid.blocked, float(self.grid.cell_size)  # the very array types of the search
        point_free(b, cell, 0.5 * cell, 0.5 * cell)
        segment_free(b, cell, 0.5 * cell, 0.5 * cell, 0.5 * cell, 0.5 * cell)
        sampling._ompl()

    def __call__(self, agent: BidAgent, from_xy: tuple[float, float], task: BidTask) -> float:
        """Metres from ``from_xy`` to ``task`` for UGV ``agent`` (inf: unreachable or unsolved)."""
        key = (agent.id, float(from_xy[0]), float(from_xy[1]), task.id)
        if key in self._cache:
            return self._cache[key]
        t0 = time.perf_counter()
        self.legs += 1
        try:
            d = self._leg(agent, from_xy, task)
        finally:
            self.time_s += time.perf_counter() - t0
        if math.isinf(d):
            self.unsolved += 1
        self._cache[key] = d
        return d

    def _leg(self, agent: BidAgent, from_xy: tuple[float, float], task: BidTask) -> float:
        g = self.grid
        src = g.cell_of(*from_xy)
        dst = g.cell_of(*task.position)
        if g.blocked[dst] or g.blocked[src]:
            return math.inf
        if self.name == "dijkstra":
            fieldc = self._fields.get(src)
            if fieldc is None:
                fieldc = dijkstra_lengths(g.blocked, src)
                self._fields[src] = fieldc
            return float(fieldc[dst]) * g.cell_size
        from mission.sampling import estimate_path

        key = f"{agent.id}|{from_xy[0]:.6f},{from_xy[1]:.6f}|{task.id}".encode()
        seed = (self.seed + zlib.crc32(key)) % (2**31 - 2)
        est = estimate_path(g, from_xy, task.position, planner=self.name, budget_s=self.budget_s, seed=seed)
        return float(est.length_m) if est.solved else math.inf


def bid_agents(scenario: Scenario) -> list[BidAgent]:
    """Return the scenario's agents as the auction sees them."""
    return [BidAgent(a.id, a.name, a.kind, a.start, a.speed, a.bundle_limit) for a in scenario.agents]


def bid_tasks(scenario: Scenario) -> list[BidTask]:
    """Return the scenario's tasks as the auction sees them."""
    return [BidTask(t.id, t.name, t.kind, t.position, t.profit) for t in scenario.tasks]


# --------------------------------------------------------------------------------------------------
# The pipeline


def load_terrain(scenario: Scenario, rng: np.random.Generator) -> Terrain:
    """Build the planning tile of the ``[terrain]`` table; procedural tiles draw from ``rng``.

    A DEM that cannot be used raises TerrainError naming the scenario's ``terrain.source`` line and
    then the DEM's own complaint.
    """
    from models.dem import terrain_from_source

    spec = scenario.terrain
    try:
        return terrain_from_source(
            spec.source,
            cell_size=spec.cell_size,
            size=spec.size,
            offset=spec.offset,
            relief_m=spec.relief_m,
            rng=rng,
            max_hole_fraction=spec.max_hole_fraction,
            max_hole_cells=spec.max_hole_cells,
        )
    except TerrainError as exc:
        raise scenario_error(scenario, "terrain.source", str(exc), TerrainError) from None


def _check_ugv_starts(scenario: Scenario, grid: Grid) -> None:
    seen: dict[Cell, int] = {}
    for a in scenario.agents:
        if a.kind != "ugv":
            continue
        rc = grid.cell_of(*a.start)
        if rc in seen:
            raise scenario_error(
                scenario,
                f"agents[{a.id}].start",
                f"UGV {a.name!r} starts in cell {list(rc)}, the start cell of "
                f"agents[{seen[rc]}]; expected distinct UGV start cells",
            )
        seen[rc] = a.id


def truncation(avoidance: CbcaResult, names: Sequence[str], bundles: Sequence[Sequence[BidTask]]) -> str:
    """One line on a CBCA run that did not finish: its status, who did not finish, which tasks.

    ``names`` and ``bundles`` are per CBCA agent, in its order: the UGV names and the tasks of
    their paths (their milestones), in execution order.
    """
    parts = []
    for name, bundle, done, k in zip(names, bundles, avoidance.done, avoidance.tasks_left, strict=True):
        if done:
            continue
        missed = [t.name for t in bundle][len(bundle) - min(k, len(bundle)) :]
        parts.append(
            f"{name} did not reach task(s) {', '.join(repr(t) for t in missed)}"
            if missed
            else f"{name} did not get back to the end of its route"
        )
    return (
        f"avoidance (CBCA) ended in {avoidance.status} after {avoidance.ticks} ticks and the plan "
        f"would be truncated: {'; '.join(parts)}"
    )


def plan_mission(
    scenario: Scenario,
    *,
    rng: np.random.Generator | None = None,
    terrain: Terrain | None = None,
    estimator: str | None = None,
) -> Plan:
    """Plan ``scenario``: allocation, A* paths, situation assessment and CBCA (module docstring).

    ``rng`` defaults to ``numpy.random.default_rng(scenario.seed)``; ``terrain`` overrides
    ``[terrain]`` (tests); ``estimator`` overrides ``allocation.ugv_estimator`` (benchmarks).
    Raises :class:`PlanningError` (:func:`truncation`) when CBCA cannot finish every UGV's route.
    """
    t_start = time.perf_counter()
    rng = np.random.default_rng(scenario.seed) if rng is None else rng
    r_terrain, r_grid, r_comm, r_est, r_iaca = rng.spawn(5)
    alloc = scenario.allocation
    est_name = estimator or alloc.ugv_estimator
    if terrain is None:
        terrain = load_terrain(scenario, r_terrain)
    grid = build_grid(scenario, terrain, r_grid)
    check_placements(scenario, grid)
    _check_ugv_starts(scenario, grid)
    graph = make_comm_graph(
        scenario.comm.topology, len(scenario.agents), rng=r_comm, edges=scenario.comm.edges
    )
    agents, tasks = bid_agents(scenario), bid_tasks(scenario)
    by_name = {t.name: t for t in tasks}
    legs = LegPlanner(grid)
    estimators: list[UgvEstimator] = []
    auctions: list[IacaResult] = []

    def allocate(budget_s: float, attempt: int) -> IacaResult:
        ugv = UgvEstimator(grid, est_name, budget_s=budget_s, seed=int(r_est.integers(2**31 - 2)))
        estimators.append(ugv)

        def distance(agent: BidAgent, from_xy: tuple[float, float], task: BidTask) -> float:
            return euclidean(agent, from_xy, task) if agent.kind == "uav" else ugv(agent, from_xy, task)

        res = run_iaca(
            agents,
            tasks,
            distance,
            graph,
            discount=alloc.discount,
            rng=r_iaca,
            loss=scenario.comm.loss,
        )
        auctions.append(res)
        return res

    def measure(result: IacaResult) -> dict[str, tuple[float, float]]:
        ugv = estimators[-1]
        out = {}
        for a in agents:
            if a.kind != "ugv":
                continue
            bundle = [by_name[n] for n in result.bundles.get(a.name, ())]
            est, here = 0.0, a.position
            for t in bundle:
                est += ugv(a, here, t)
                here = t.position
            _, reached, _, astar_m = legs.bundle(a.position, bundle)
            out[a.name] = (est, astar_m) if len(reached) == len(bundle) else (est, math.inf)
        return out

    assessment = assess_and_rerun(
        allocate,
        measure,
        threshold=alloc.sa_threshold,
        max_reruns=alloc.max_reruns,
        budget_s=alloc.estimator_budget_s,
    )
    result: IacaResult = assessment.allocation
    ugv_est = estimators[-1]
    est_stats = EstimatorStats(est_name, ugv_est.budget_s, ugv_est.legs, ugv_est.unsolved, ugv_est.time_s)

    warnings: list[str] = []
    unassigned = list(result.unassigned)
    executed: dict[str, list[BidTask]] = {}
    ugv_paths: dict[str, tuple[list[Cell], list[Cell], float, float]] = {}
    for a in agents:
        bundle = [by_name[n] for n in result.bundles.get(a.name, ())]
        if a.kind == "ugv":
            cells, reached, dropped, astar_m = legs.bundle(a.position, bundle)
            for t in dropped:
                warnings.append(f"{a.name}: task {t.name!r} is unreachable by A*; left unassigned")
                unassigned.append(t.name)
            est, here = 0.0, a.position
            for t in reached:
                est += ugv_est(a, here, t)
                here = t.position
            milestones = [grid.cell_of(*t.position) for t in reached] or [cells[-1]]
            ugv_paths[a.name] = (cells, milestones, est, astar_m)
            executed[a.name] = reached
        else:
            executed[a.name] = bundle

    def executed_distance(agent: BidAgent, from_xy: tuple[float, float], task: BidTask) -> float:
        if agent.kind == "uav":
            return euclidean(agent, from_xy, task)
        p = legs.leg(grid.cell_of(*from_xy), grid.cell_of(*task.position))
        return math.inf if p is None else p.length * grid.cell_size

    score = sum(
        bundle_score(a, executed[a.name], executed_distance, alloc.discount, per_second=result.per_second)
        for a in agents
    )

    avoidance = None
    ugv_names = list(ugv_paths)
    timed: dict[str, tuple[tuple[int, int, int], ...]] = {}
    if ugv_names:
        avoidance = run_cbca(
            grid.blocked,
            [ugv_paths[n][0] for n in ugv_names],
            danger_radius=scenario.avoidance.danger_radius,
            window=scenario.avoidance.window,
            milestones=[ugv_paths[n][1] for n in ugv_names],
        )
        if not avoidance.success:
            raise PlanningError(truncation(avoidance, ugv_names, [executed[n] for n in ugv_names]))
        timed = dict(zip(ugv_names, avoidance.timed_paths, strict=True))

    plans: dict[str, AgentPlan] = {}
    for a, spec in zip(agents, scenario.agents, strict=True):
        names = tuple(t.name for t in executed[a.name])
        if a.kind == "ugv":
            _, _, est, astar_m = ugv_paths[a.name]
            timed_cells = timed[a.name]
            path: list[tuple[float, float]] = []
            for r, c, _t in timed_cells:
                xy = center_of(r, c, grid.cell_size)
                if not path or path[-1] != xy:
                    path.append(xy)
            plans[a.name] = AgentPlan(
                a.name, a.kind, names, est, astar_m, polyline_m(path), tuple(path), tuple(timed_cells)
            )
        else:
            pts = [a.position, *(t.position for t in executed[a.name])]
            shape = grid.shape
            wp = [cell_of(x, y, grid.cell_size, shape) for x, y in pts]
            line = [wp[0]]
            for p, q in itertools.pairwise(wp):
                line.extend(bresenham(p, q)[1:])
            length = polyline_m(pts)
            plans[a.name] = AgentPlan(
                a.name,
                a.kind,
                names,
                length,
                length,
                length,
                tuple(pts),
                tuple((r, c, k) for k, (r, c) in enumerate(line)),
                altitude_m=spec.altitude,
            )

    order = {t.name: t.id for t in tasks}
    # every auction run, the kept one included (a re-run repeats the whole auction)
    totals = {
        "auctions": len(auctions),
        "iterations": sum(r.iterations for r in auctions),
        "consensus_rounds": sum(r.consensus_rounds for r in auctions),
        "messages": sum(r.messages for r in auctions),
        "estimator_legs": sum(e.legs for e in estimators),
    }
    return Plan(
        scenario=scenario,
        terrain=terrain,
        grid=grid,
        graph=graph,
        iaca=result,
        assessment=assessment,
        estimator=est_stats,
        agents=plans,
        unassigned=tuple(sorted(set(unassigned), key=order.__getitem__)),
        score=float(score),
        avoidance=avoidance,
        totals=totals,
        wall_time_s=time.perf_counter() - t_start,
        warnings=tuple(warnings),
    )
