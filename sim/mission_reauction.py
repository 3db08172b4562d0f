"""Situation assessment and re-auction of ``mps run`` (Fig. 3.19): when a route's gap exceeds zeta.

:class:`SituationAssessment` is a mixin of :class:`sim.mission_task.MissionTask`. Per UGV,
``gap = (executed + remaining planned - estimate) / estimate`` (mission.live.route_gap); when a gap
exceeds ``allocation.sa_threshold`` and has grown since the bid, IACA re-runs for the tasks not yet
done from the agents' current positions (mission.live.reauction), the estimator budget doubled per
re-run. A failed agent's tasks go through the same re-auction.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from mission.bids import BidTask
from mission.grid import center_of
from mission.legs import polyline_m
from mission.live import LiveAgent, assessment_fires, deviation_gap, reauction, route_gap
from mission.plan import Plan
from models.errors import PlanningError
from sim.mission_state import MissionParts

if TYPE_CHECKING:
    from sim.world import World


class SituationAssessment(MissionParts):
    """The assessment and re-auction of :class:`sim.mission_task.MissionTask` (below: the state it adds)."""

    plan: Plan
    agent_index: dict[str, int]
    unassigned: list[str]
    done_at: dict[str, float]
    reauctions: list[dict]
    sa_reruns: int
    _last_sa_s: float
    _build_cbca: Callable[[World], None]

    def _bid_gap(self, name: str) -> None:
        """Record a UGV's gap at its bid: its planned route against its estimate (nothing executed)."""
        st = self.agents[name]
        st.gap_at_bid = route_gap(0.0, polyline_m(st.route_xy), st.estimate_m)

    def _assess(self, world: World) -> None:
        alloc = self.scenario.allocation
        t = world.time_s
        if self.sa_reruns >= alloc.max_reruns or t - self._last_sa_s < self.cfg.sa_min_interval_s:
            return
        worst, worst_gap = None, 0.0
        for n in self.ugvs:
            st = self.agents[n]
            if st.failed or not st.bundle:
                continue
            if n in self.policies:  # Fig. 3.19: its distance from the approximate path
                x, y = (float(v) for v in world.pose(n).position[:2])
                dev = min((math.hypot(px - x, py - y) for px, py in st.route_xy), default=0.0)
                gap = deviation_gap(dev, st.estimate_m, self.grid.cell_size, alloc.sa_threshold)
                if assessment_fires(gap, alloc.sa_threshold) and gap > worst_gap:
                    worst, worst_gap = n, gap
                continue
            f = self.followers[n]
            remaining = max(0.0, f.route.length_m - f.progress_m) if f.route is not None else 0.0
            gap = route_gap(st.executed_m, remaining, st.estimate_m)
            if assessment_fires(gap, alloc.sa_threshold, st.gap_at_bid) and gap > worst_gap:
                worst, worst_gap = n, gap
        if worst is not None:
            self.sa_reruns += 1
            self._last_sa_s = t
            self._reauction(world, reason=f"assessment: {worst} gap {worst_gap:.2f} > {alloc.sa_threshold:g}")

    def _reauction(self, world: World, *, reason: str, tasks: list[str] | None = None) -> None:
        """Re-run IACA for every task not done among the active agents, from where they are."""
        t = world.time_s
        sc = self.scenario
        live, order = [], []
        for a in sc.agents:
            st = self.agents[a.name]
            room = st.bundle_limit - len(st.completed)
            if st.failed or room < 1:
                continue
            if st.kind == "ugv":
                cell = self._cell_here(world, a.name)
                pos = center_of(cell[0], cell[1], self.grid.cell_size)
            else:
                x, y = (float(v) for v in world.pose(a.name).position[:2])
                pos = (x, y)
            live.append(LiveAgent(a.id, a.name, a.kind, pos, a.speed, room))
            order.append(a.name)
        remaining = [
            BidTask(tk.id, tk.name, tk.kind, tk.position, tk.profit)
            for tk in sc.tasks
            if tk.name not in self.done_at
        ]
        k = len(self.reauctions) + 1
        budget = sc.allocation.estimator_budget_s * (2.0**k)
        t0 = time.perf_counter()
        try:
            res = reauction(
                self.grid,
                live,
                remaining,
                self.plan.graph,
                self.agent_index,
                discount=sc.allocation.discount,
                estimator=sc.allocation.ugv_estimator,
                budget_s=budget,
                seed=int(self.rng.integers(2**31 - 2)),
                rng=self.rng,
                loss=sc.comm.loss,
            )
        except PlanningError as exc:
            self.unassigned = [tk.name for tk in remaining]
            for st in self.agents.values():
                st.bundle.clear()
            self._emit(t, "log", {"level": "error", "text": f"re-auction impossible: {exc}"})
            return
        self.unassigned = list(res.result.unassigned)
        for st in self.agents.values():
            if not st.failed:
                st.bundle = list(res.result.bundles.get(st.name, ()))
                st.estimate_m = res.estimates_m.get(st.name, 0.0)
                st.executed_m = 0.0
        for n in order:
            self._route_for(world, n)
            if self.agents[n].kind == "ugv":
                self._bid_gap(n)
        self._build_cbca(world)
        rec = {
            "index": k,
            "time_s": round(t, 3),
            "reason": reason,
            "bundles": {n: list(self.agents[n].bundle) for n in order},
            "unassigned": list(self.unassigned),
            "estimates_m": {n: round(v, 3) for n, v in res.estimates_m.items()},
            "budget_s": budget,
            "iterations": res.result.iterations,
            "messages": res.result.messages,
            "relinked_comm": res.relinked,
            "wall_s": round(time.perf_counter() - t0, 4),
        }
        self.reauctions.append(rec)
        self._emit(t, "allocation", {**rec, "reason": reason})
