"""Pure helpers of the live mission (``mps run``): re-auctions, routes from actual positions, gaps.

The physics runner (sim.mission_reauction) calls these with what the robots actually did; nothing here
imports mujoco, so every rule is testable on plain arrays.

- :func:`reauction`: IACA (:func:`mission.iaca.run_iaca`) over the tasks not yet done, among the
  agents still active, from their current positions, each with the bundle room it has left. UGV
  bids come from the scenario's estimator (:class:`mission.plan.UgvEstimator`), UAV bids are
  straight lines. The comm graph is the scenario's, restricted to the active agents
  (:func:`active_subgraph`).
- :func:`route_gap`: the live situation assessment of Fig. 3.19: ``(executed + remaining -
  estimate) / estimate``, metres, signed (positive: the route turned out longer than the bid).
- :func:`deviation_gap`: a policy UGV's gap, its distance from its approximate path over its
  estimate; :func:`assessment_fires`: the rule that re-opens the auction (gap past zeta and, for an
  A* route, grown since the bid). ``mps run`` in process (sim.mission_reauction) and each agent of a
  distributed run (sim.distributed.assessment) call these same functions.

Routes from a UGV's current cell through its bundle are :meth:`mission.legs.LegPlanner.route`;
polyline lengths :func:`mission.legs.polyline_m`.

Units: metres, cells ``(row, col)``; conversions only through :mod:`mission.grid`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mission.bids import BidAgent, BidTask, euclidean
from mission.comm import CommGraph
from mission.grid import Grid
from mission.iaca import IacaResult, run_iaca
from mission.plan import UgvEstimator
from models.errors import PlanningError

Cell = tuple[int, int]


@dataclass(frozen=True)
class LiveAgent:
    """An agent as a live re-auction sees it.

    Attributes:
        id, name, kind, speed: as in the scenario (speed m/s).
        position: where it bids from, (x, y) metres (UGVs: the centre of their last free cell).
        room: bundle slots left (the scenario's ``bundle_limit`` minus tasks it completed), >= 1.

    """

    id: int
    name: str
    kind: str
    position: tuple[float, float]
    speed: float
    room: int


@dataclass(frozen=True)
class Reauction:
    """The outcome of one live re-auction.

    Attributes:
        result: the IACA result (bundles in execution order, unassigned, traffic).
        estimates_m: per agent, the bid estimate of its new bundle from its position, metres.
        graph: the comm graph the auction ran on (node k = the k-th active agent).
        relinked: True when the active agents' subgraph was disconnected and had to be relinked.

    """

    result: IacaResult
    estimates_m: dict[str, float]
    graph: CommGraph
    relinked: bool


def route_gap(executed_m: float, remaining_m: float, estimate_m: float) -> float:
    """Relative gap ``(executed + remaining - estimate) / estimate`` (0 when the estimate is 0)."""
    if not estimate_m > 0 or not math.isfinite(estimate_m):
        return 0.0
    return (executed_m + remaining_m - estimate_m) / estimate_m


def deviation_gap(deviation_m: float, estimate_m: float, cell_size: float, threshold: float) -> float:
    """A policy UGV's gap: metres off its approximate path over its estimate (at least 2 cells / zeta)."""
    return deviation_m / max(estimate_m, 2.0 * cell_size / threshold)


def assessment_fires(gap: float, threshold: float, gap_at_bid: float | None = None) -> bool:
    """Whether a gap re-opens the auction: past ``threshold`` (zeta) and above ``gap_at_bid``.

    ``gap_at_bid`` is the gap the bid itself accepted (an A* route against its estimate, nothing
    driven yet); None for a policy UGV's deviation gap, which has no such baseline.
    """
    return gap > threshold and (gap_at_bid is None or gap > gap_at_bid + 1e-9)


def active_subgraph(graph: CommGraph, keep: Sequence[int]) -> tuple[CommGraph, bool]:
    """The comm graph restricted to agent indices ``keep`` (renumbered 0..k-1, in that order).

    When the survivors' links no longer connect them, consecutive components are joined by one
    link each (the lowest indices), standing in for a relay the team would establish; the second
    value says whether that happened.
    """
    pos = {a: k for k, a in enumerate(keep)}
    edges = {(min(pos[i], pos[j]), max(pos[i], pos[j])) for i, j in graph.edges if i in pos and j in pos}
    sub = CommGraph(len(keep), frozenset(edges))
    if sub.is_connected():
        return sub, False
    comp = [-1] * len(keep)
    for k in range(len(keep)):
        if comp[k] < 0:
            hops = sub.hops_from(k)
            for m, h in enumerate(hops):
                if h >= 0 and comp[m] < 0:
                    comp[m] = k
    roots = sorted(set(comp))
    for a, b in itertools.pairwise(roots):
        edges.add((a, b))
    return CommGraph(len(keep), frozenset(edges)), True


def reauction(
    grid: Grid,
    agents: Sequence[LiveAgent],
    tasks: Sequence[BidTask],
    graph: CommGraph,
    agent_index: dict[str, int],
    *,
    discount: float,
    estimator: str,
    budget_s: float,
    seed: int,
    rng: np.random.Generator,
    loss: float = 0.0,
) -> Reauction:
    """Re-run IACA for ``tasks`` among ``agents`` from where they are now (module docstring).

    ``graph`` is the scenario's comm graph over all agents; ``agent_index`` maps an agent name to
    its node there. Raises PlanningError when no agent is left.
    """
    if not agents:
        raise PlanningError("no active agent is left to take the remaining tasks")
    sub, relinked = active_subgraph(graph, [agent_index[a.name] for a in agents])
    bidders = [BidAgent(a.id, a.name, a.kind, a.position, a.speed, max(1, a.room)) for a in agents]
    ugv = UgvEstimator(grid, estimator, budget_s=budget_s, seed=seed)

    def distance(agent: BidAgent, from_xy: tuple[float, float], task: BidTask) -> float:
        return euclidean(agent, from_xy, task) if agent.kind == "uav" else ugv(agent, from_xy, task)

    if not tasks:
        res = IacaResult({a.name: () for a in agents}, (), 0.0, 0, 0, 0)
    else:
        res = run_iaca(bidders, tasks, distance, sub, discount=discount, rng=rng, loss=loss)
    by_name = {t.name: t for t in tasks}
    estimates: dict[str, float] = {}
    for b in bidders:
        here, est = b.position, 0.0
        for name in res.bundles.get(b.name, ()):
            est += distance(b, here, by_name[name])
            here = by_name[name].position
        estimates[b.name] = est
    return Reauction(res, estimates, sub, relinked)
