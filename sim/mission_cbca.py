"""Live CBCA between the UGVs of ``mps run``: the state, its tick and how its plans reach the followers.

:class:`LiveCbca` is a mixin of :class:`sim.mission_task.MissionTask`. Every mission tick
:meth:`mission.cbca.CbcaState.step` runs with every active UGV's timed cell (its last free cell when
it stands on a blocked one); a repair gives the follower the new cells, a hold brakes the UGV for
that tick. A policy UGV's horizon (the cell it stands in, then its committed next cell) is its plan
there; GA-driven UGVs are outside CBCA.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from mission.cbca import CbcaState
from mission.grid import center_of
from models.errors import PlanningError
from sim.ga_driver import GaDriver
from sim.mission_state import Cell, MissionParts

if TYPE_CHECKING:
    from sim.world import World


class LiveCbca(MissionParts):
    """The live CBCA of :class:`sim.mission_task.MissionTask` (below: the state it adds)."""

    cbca: CbcaState | None
    _cbca_names: list[str]
    _cbca_seen: int
    cbca_totals: dict[str, int]
    active: Callable[[str], bool]
    _give_cells: Callable[[World, str, list[Cell]], None]

    def _in_cbca(self) -> list[str]:
        """The UGVs live CBCA runs over: the active ones but GA-driven (they steer to points)."""
        return [n for n in self.ugvs if self.active(n) and not isinstance(self.policies.get(n), GaDriver)]

    def _horizon(self, name: str, here: Cell) -> list[Cell]:
        """A policy UGV's CBCA horizon: ``here``, then the cell its policy sent it to (if adjacent)."""
        target = self.policy_target.get(name)
        if target is None:
            return [here]
        nxt = self.grid.cell_of(*target)
        return [here, nxt] if max(abs(nxt[0] - here[0]), abs(nxt[1] - here[1])) == 1 else [here]

    def _build_cbca(self, world: World) -> None:
        names = self._in_cbca()
        self.cbca, self._cbca_names, self._cbca_seen = None, [], 0
        if len(names) < 2:
            return
        paths: list[list[Cell]] = []
        milestones: list[list[Cell]] = []
        for n in names:
            st = self.agents[n]
            here = self._cell_here(world, n)
            if n in self.policies:  # its horizon; no milestones (the policy finds its tasks)
                st.repair = False
                paths.append(self._horizon(n, here))
                milestones.append([])
                continue
            cells = st.route_cells if st.route_cells and st.route_cells[0] == here else [here]
            paths.append(cells)
            milestones.append([self.task_cells[t] for t in st.bundle] or [cells[-1]])
        sc = self.scenario.avoidance
        try:
            self.cbca = CbcaState(
                self.grid.blocked,
                paths,
                danger_radius=sc.danger_radius,
                window=sc.window,
                milestones=milestones,
            )
        except PlanningError as exc:  # e.g. two UGVs reported in one cell: retry next tick
            self._emit(world.time_s, "log", {"level": "warning", "text": f"CBCA not started: {exc}"})
            return
        self._cbca_names = names

    def _timed_cell(self, world: World, name: str) -> Cell:
        """The UGV's CBCA cell: where its position plus ``velocity * lookahead_s`` falls (free cell)."""
        p = world.pose(name).position
        v = world.twist(name).linear
        la = self.cfg.lookahead_s
        x, y = float(p[0] + v[0] * la), float(p[1] + v[1] * la)
        w, d = self.grid.extent_m
        x, y = min(max(x, 0.0), w - 1e-6), min(max(y, 0.0), d - 1e-6)
        here = self._cell_here(world, name)  # also records the last free cell
        rc = self.grid.cell_of(x, y)
        return here if self.grid.blocked[rc] else rc

    def _cbca_tick(self, world: World) -> None:
        st_cb, names = self.cbca, self._cbca_names
        assert st_cb is not None  # ticked only while a CBCA state is live (_mission_tick)
        positions = {i: self._timed_cell(world, n) for i, n in enumerate(names)}
        cur = [positions[i] for i in range(len(names))]
        for i, n in enumerate(names):
            if n not in self.policies:
                self._unwind(st_cb, i, cur[i], self.agents[n].route_cells)
            elif not self.agents[n].repair:  # its committed horizon enters the state
                h = self._horizon(n, cur[i])
                st_cb.commit(i, h[0], h[1] if len(h) > 1 else None)
        try:
            nxt = st_cb.step(positions)
        except PlanningError as exc:
            self.cbca_totals["rebuilds"] += 1
            self._emit(
                world.time_s, "log", {"level": "warning", "text": f"CBCA re-anchor failed ({exc}); rebuilt"}
            )
            for n in names:
                self._route_for(world, n)
            self._build_cbca(world)
            return
        repaired: set[int] = set()
        for ev in st_cb.events[self._cbca_seen :]:
            if ev.kind == "replan":
                repaired.update(ev.agents)
            kind = {"replan": "replans", "conflict": "conflicts", "hold": "holds", "promote": "promotions"}
            if ev.kind in kind:
                self.cbca_totals[kind[ev.kind]] += 1
            self._emit(
                world.time_s,
                "cbca",
                {
                    "tick": ev.tick,
                    "kind": ev.kind,
                    "agents": [names[i] for i in ev.agents],
                    "cell": list(ev.cell) if ev.cell is not None else None,
                    "detail": ev.detail,
                },
            )
        self._cbca_seen = len(st_cb.events)
        for i, n in enumerate(names):
            st = self.agents[n]
            plan = st_cb.plans[i]
            if n in self.policies and i in repaired and st.bundle:
                st.repair = True  # drive the repair to the committed cell, then the policy again
            held = nxt[i] == cur[i] and len(plan) > 1 and not st_cb.done(i)
            if held:
                st.held = True
                self.followers[n].route = None  # CBCA hold: brake for this tick
                continue
            old = st.route_cells
            resumed = st.held
            st.held = False
            if not st.bundle:
                continue
            if n in self.policies:
                if resumed or i in repaired:
                    self._drive_horizon(n, plan)
                continue
            if resumed or len(plan) > len(old) or old[len(old) - len(plan) :] != plan:
                self._give_cells(world, n, [cur[i], *plan] if plan[0] != cur[i] else list(plan))

    def _drive_horizon(self, name: str, plan: list[Cell]) -> None:
        """A policy UGV resumes after a hold or takes a repair: drive its CBCA plan's cells."""
        st, f = self.agents[name], self.followers[name]
        if self.policy_target.get(name) is None:  # no policy step yet: the policy starts it
            return
        cells = [c for k, c in enumerate(plan) if k == 0 or c != plan[k - 1]]
        f.set_route([center_of(r, c, self.grid.cell_size) for r, c in cells])
        if st.safety:  # keep braking until the way is clear; resume on this route
            st.paused_route, f.route = f.route, None

    @staticmethod
    def _unwind(cb: CbcaState, i: int, cell: Cell, route: list[Cell]) -> None:
        """Put back the route cells a lagging robot has not reached yet in front of its CBCA plan.

        CBCA advances a plan one cell per tick; a robot slower than nominal (starting, turning,
        climbing) is then behind its plan's first cell. When the robot is still on the route the
        follower drives, the cells from its actual cell up to the plan are restored, so the plan
        is re-anchored where the robot really is instead of being re-searched every tick.
        """
        plan = cb.plans[i]
        if cell == plan[0] or cell in plan[: cb.window + 1]:
            return
        b = len(route) - len(plan)
        if b <= 0 or route[b:] != plan:
            return
        head = route[:b]
        if cell not in head:
            return
        a = len(head) - 1 - head[::-1].index(cell)
        cb.plans[i] = route[a:b] + plan
