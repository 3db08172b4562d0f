"""Consensus-based collision avoidance (CBCA, thesis 2.3.3 and Fig. 2.15) for UGVs on the grid.

This module is the per-tick state; whole runs are :mod:`mission.cbca_run`, the conflict kinds
:mod:`mission.conflicts` and seeded test instances :mod:`mission.cbca_instances`.

UGVs execute timed grid paths tick by tick (one tick = one move of one cell, or a wait). Each tick:

1. **Danger region.** Agents whose current cells are within ``danger_radius`` cells of each other
   (Chebyshev distance: a diagonal step counts as one cell) are neighbours. The radius used is at
   least 2: two agents that can collide on the next tick are never further apart than that, so a
   smaller setting could miss an imminent conflict.
2. **Sharing.** Neighbours share their next ``danger_radius + 1`` timed cells (at least 2).
3. **Conflicts.** In the shared windows a *vertex* conflict is the same cell at the same tick, a
   *swap* conflict two agents exchanging cells between two ticks and (an extension, documented in
   docs/planning.md) a *cross* conflict two diagonal moves across the same 2x2 block in one tick,
   which would collide in its centre.
4. **MAX-consensus on path length.** Of two conflicting agents the one with the *shorter*
   remaining path (fewer planned ticks to its last cell) replans; on equal lengths the higher id
   yields. An agent's priority key is frozen when it first meets a neighbour and released when its
   danger region is empty again: otherwise a yielder that backs away grows its remaining path,
   overtakes the other and the two swap roles every tick. Frozen keys form one total order, so
   priorities never cycle.
5. **Windowed replanning.** The yielder runs :func:`mission.spacetime.windowed_astar` from its cell
   to a rejoin cell on its own path (``window`` cells ahead, or its next task cell when nearer),
   with the shared cells of its higher-priority neighbours reserved (vertices, the reversed moves
   against swaps, the crossing diagonals), and splices the repair into its path (the thesis's
   ``W_mu = W_k (+) W_mu``). Rounds repeat (at most one per agent) until the shared windows are
   free of conflicts. When the yielder finds no repair, the keeper tries one instead.
6. **Safety net.** If a conflict on the very next tick survives the rounds, the lower-priority
   mover of the pair holds its cell for this tick, cascading until the next tick is conflict-free.
   Holding is always safe because current cells are distinct, so executed paths never contain a
   conflict; the price is a wait, counted in ``holds``.
7. **Aging.** An agent held ``PATIENCE`` ticks in a row is promoted above every frozen key, which
   unjams corridors where a low-priority agent is boxed in by higher-priority ones.

Runs are bounded: :func:`mission.cbca_run.run_cbca` stops with status ``"deadlock"`` when for
``stall_ticks`` ticks in which agents met no agent got further along its own route than it had ever
been, or ``"max_ticks"``; both return the paths executed so far with ``success=False``. Progress is
measured along each agent's own plan (ticks left), never as the straight-line distance to its goal,
which grows wherever a route winds away from it; and a tick in which no unfinished agent has another
in its danger region never counts towards the limit: such an agent is never held or rerouted, so a
lone agent always finishes its route. The per-tick API (:class:`CbcaState` and
:meth:`CbcaState.step`) is what the live runner calls with the cells of the agents' actual
positions; it has no stall limit of its own. Never imports mujoco.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mission.conflicts import Cell, TimedCell, chebyshev, move_conflict
from models.errors import PlanningError

MIN_RADIUS = 2  # cells: the furthest two agents can be apart and still collide on the next tick
PATIENCE = 6  # ticks: an agent held this long in a row is promoted above its cluster (aging)


@dataclass(frozen=True)
class CbcaEvent:
    """One thing that happened during avoidance, for logs.

    Attributes:
        tick: the tick at which it was decided.
        kind: ``"conflict"`` (predicted, in the shared windows), ``"replan"``, ``"replan_failed"``,
            ``"hold"`` (safety-net wait), ``"promote"`` (aging), ``"deadlock"`` or ``"max_ticks"``.
        agents: the agent ids involved; for a conflict (yielder, keeper); for a replan the
            replanning agent.
        cell: the cell concerned (conflict cell, rejoin cell, held cell), or None.
        detail: the conflict kind and its tick, or a short note.

    """

    tick: int
    kind: str
    agents: tuple[int, ...]
    cell: Cell | None = None
    detail: str = ""


# --------------------------------------------------------------------------------------------------
# The per-tick state


class CbcaState:
    """CBCA over a team of UGVs, advanced one tick at a time with :meth:`step`.

    Args:
        blocked: (rows, cols) bool occupancy grid, True = obstacle.
        paths: per agent (index = id), its planned cells from its current cell to its last task,
            8-connected; waits may repeat a cell.
        danger_radius: epsilon, cells (Chebyshev); at least :data:`MIN_RADIUS` is used.
        window: Delta, cells/ticks of the windowed A* repair.
        milestones: per agent, the cells it must visit in order (its task cells); default its last
            cell.
        tick: the tick of the current cells.

    """

    #: the conflict rule of the shared windows and the safety net (a subclass may widen it)
    conflict_rule = staticmethod(move_conflict)

    def __init__(
        self,
        blocked: np.ndarray,
        paths: Sequence[Sequence[Cell]],
        *,
        danger_radius: int,
        window: int,
        milestones: Sequence[Sequence[Cell]] | None = None,
        tick: int = 0,
    ) -> None:
        self.blocked = np.asarray(blocked, dtype=bool)
        if self.blocked.ndim != 2:
            raise PlanningError(f"blocked must be a 2-D grid, got shape {self.blocked.shape}")
        if window < 1:
            raise PlanningError(f"window must be >= 1 tick, got {window}")
        if danger_radius < 0:
            raise PlanningError(f"danger_radius must be >= 0 cells, got {danger_radius}")
        self.window = int(window)
        self.radius = max(int(danger_radius), MIN_RADIUS)
        self.share = max(int(danger_radius), 1) + 1  # cells shared: now plus the next epsilon (>= 1)
        self.tick = int(tick)
        self.plans: list[list[Cell]] = [self._checked(i, p) for i, p in enumerate(paths)]
        if milestones is None:
            milestones = [[p[-1]] for p in self.plans]
        if len(milestones) != len(self.plans):
            raise PlanningError(f"milestones has {len(milestones)} entries for {len(self.plans)} paths")
        self.todo: list[list[Cell]] = [[(int(r), int(c)) for r, c in m] for m in milestones]
        starts = [p[0] for p in self.plans]
        if len(set(starts)) != len(starts):
            dup = sorted({s for s in starts if starts.count(s) > 1})
            raise PlanningError(f"two agents start in the same cell(s) {dup}; starts must be distinct")
        self._frozen: dict[int, tuple[int, int]] = {}
        self._seen: set[tuple] = set()
        self.conflicts = 0
        self.replans = 0
        self.holds = 0
        self.promotions = 0
        self._held_for: dict[int, int] = {}
        self.events: list[CbcaEvent] = []
        self.engaged = False  # at the last step, some unfinished agent had a neighbour
        for i in range(len(self.plans)):
            self._pop_milestones(i)

    # -- helpers -----------------------------------------------------------------------------------

    def _checked(self, i: int, path: Sequence[Cell]) -> list[Cell]:
        cells = [(int(r), int(c)) for r, c in path]
        if not cells:
            raise PlanningError(f"path of agent {i} is empty; expected at least its current cell")
        rows, cols = self.blocked.shape
        for k, (r, c) in enumerate(cells):
            if not (0 <= r < rows and 0 <= c < cols) or self.blocked[r, c]:
                raise PlanningError(f"path of agent {i}: cell {k} {(r, c)} is off the grid or blocked")
            if k and chebyshev(cells[k - 1], (r, c)) > 1:
                raise PlanningError(
                    f"path of agent {i}: cells {k - 1} and {k} {cells[k - 1]} -> {(r, c)} "
                    "are not 8-neighbours"
                )
        return cells

    def _pop_milestones(self, i: int) -> None:
        while (
            self.todo[i]
            and self.plans[i][0] == self.todo[i][0]
            and (len(self.todo[i]) > 1 or len(self.plans[i]) == 1)
        ):
            self.todo[i].pop(0)

    @property
    def n(self) -> int:
        """Number of agents."""
        return len(self.plans)

    def cells(self) -> list[Cell]:
        """Return the agents' current cells."""
        return [p[0] for p in self.plans]

    def done(self, i: int) -> bool:
        """Agent ``i`` has visited all its tasks and stands on its last cell."""
        return not self.todo[i] and len(self.plans[i]) == 1

    @property
    def all_done(self) -> bool:
        """Every agent is done."""
        return all(self.done(i) for i in range(self.n))

    def progress(self, i: int) -> int:
        """Progress of agent ``i`` along its own route: minus the planned ticks left; larger better.

        Every move along the plan is progress, however far the route winds away from the goal; a
        repair that inserts a detour or waits sets it back by their ticks, so stepping aside and
        back again is not progress.
        """
        return -self.remaining(i)

    def remaining(self, i: int) -> int:
        """Planned ticks left to agent ``i``'s last cell."""
        return len(self.plans[i]) - 1

    def shared(self, i: int) -> list[Cell]:
        """Return the ``share`` cells agent ``i`` tells its neighbours (now, then next ticks)."""
        p = self.plans[i]
        return [p[min(k, len(p) - 1)] for k in range(self.share)]

    def _key(self, i: int) -> tuple[int, int]:
        """Priority: larger keeps its path. Longer remaining path first, then lower id."""
        return self._frozen.get(i, (self.remaining(i), -i))

    def neighbours(self) -> dict[int, list[int]]:
        """Agents in each agent's danger region (Chebyshev distance <= radius), sorted by id."""
        cur = self.cells()
        out: dict[int, list[int]] = {i: [] for i in range(self.n)}
        for i in range(self.n):
            for j in range(i + 1, self.n):
                if chebyshev(cur[i], cur[j]) <= self.radius:
                    out[i].append(j)
                    out[j].append(i)
        return out

    # -- conflicts and repairs ---------------------------------------------------------------------

    def _window_conflicts(self, nb: Mapping[int, list[int]]) -> list[tuple[int, int, str, int, Cell]]:
        """Conflicts in the shared windows, as (yielder, keeper, kind, absolute tick, cell)."""
        out = []
        shared = {i: self.shared(i) for i in nb if nb[i]}
        for i in sorted(shared):
            for j in nb[i]:
                if j <= i:
                    continue
                a, b = shared[i], shared[j]
                for k in range(1, self.share):
                    kind = self.conflict_rule(a[k - 1], a[k], b[k - 1], b[k])
                    if kind is not None:
                        y, w = (i, j) if self._key(i) < self._key(j) else (j, i)
                        out.append((y, w, kind, self.tick + k, a[k]))
                        break
        return out

    def _reservations(self, i: int, others: Sequence[int]) -> tuple[set, set]:
        """Vertices (r, c, t) and moves (r0, c0, r1, c1, t) from ``others``' shared cells.

        A move key ``(r0, c0, r1, c1, t)`` forbids leaving (r0, c0) at tick t for (r1, c1) at tick t
        + 1.
        """
        verts: set[TimedCell] = set()
        edges: set[tuple[int, int, int, int, int]] = set()
        for j in others:
            s = self.shared(j)
            for k in range(1, len(s)):
                t = self.tick + k
                verts.add((s[k][0], s[k][1], t))
                a, b = s[k - 1], s[k]
                if a == b:
                    continue
                edges.add((b[0], b[1], a[0], a[1], t - 1))  # the swap
                if a[0] != b[0] and a[1] != b[1]:  # the crossing diagonal, both ways
                    edges.add((a[0], b[1], b[0], a[1], t - 1))
                    edges.add((b[0], a[1], a[0], b[1], t - 1))
            # beyond the shared window a parked agent stays put: keep it reserved through the window
            if len(self.plans[j]) <= len(s):
                last = s[-1]
                for t in range(self.tick + len(s), self.tick + self.window + 1):
                    verts.add((last[0], last[1], t))
        return verts, edges

    def _rejoin_index(self, i: int) -> int:
        """Index on agent ``i``'s plan where a repair rejoins it (``window`` ahead or next task)."""
        p = self.plans[i]
        j = min(self.window, len(p) - 1)
        if self.todo[i]:
            nxt = self.todo[i][0]
            for k in range(1, j + 1):
                if p[k] == nxt:
                    return k
        return j

    def _replan(self, i: int, others: Sequence[int]) -> bool:
        from mission.spacetime import windowed_astar

        verts, edges = self._reservations(i, others)
        j = self._rejoin_index(i)
        goal = self.plans[i][j]
        seg = windowed_astar(
            self.blocked,
            self.plans[i][0],
            goal,
            t0=self.tick,
            window=self.window,
            reserved_vertices=verts,
            reserved_edges=edges,
        )
        if not seg:
            self.events.append(CbcaEvent(self.tick, "replan_failed", (i,), goal, f"to index {j}"))
            return False
        cells = [(int(r), int(c)) for r, c, *_ in seg]
        if cells[0] != self.plans[i][0] or cells[-1] != goal:
            raise PlanningError(
                f"windowed_astar returned a path {cells[0]} -> {cells[-1]}, "
                f"expected {self.plans[i][0]} -> {goal}"
            )
        self.plans[i] = cells + self.plans[i][j + 1 :]
        self.replans += 1
        self.events.append(CbcaEvent(self.tick, "replan", (i,), goal, f"{len(cells) - 1} ticks to index {j}"))
        return True

    def _freeze(self, nb: Mapping[int, list[int]]) -> None:
        for i in range(self.n):
            if nb[i]:
                self._frozen.setdefault(i, (self.remaining(i), -i))
            else:
                self._frozen.pop(i, None)

    def _deconflict(self, nb: Mapping[int, list[int]]) -> None:
        failed: set[int] = set()
        for _ in range(self.n):
            found = self._window_conflicts(nb)
            found = [f for f in found if f[0] not in failed]
            if not found:
                return
            yielders = set()
            for y, w, kind, t, cell in found:
                key = (min(y, w), max(y, w), kind, t, cell)
                if key not in self._seen:
                    self._seen.add(key)
                    self.conflicts += 1
                    self.events.append(CbcaEvent(self.tick, "conflict", (y, w), cell, f"{kind}@{t}"))
                yielders.add(y)
            for y in sorted(yielders, key=self._key, reverse=True):
                higher = [j for j in nb[y] if self._key(j) > self._key(y)]
                if not self._replan(y, higher):
                    failed.add(y)
            # second chance: where the yielder found no repair (e.g. trapped in a dead end), the
            # keeper tries one against the yielder and its own higher-priority neighbours
            for _y, w in sorted({(y, w) for y, w, *_ in found if y in failed and w not in failed}):
                others = [j for j in nb[w] if self._key(j) > self._key(w) or j in failed]
                if not self._replan(w, others):
                    failed.add(w)

    def _next_moves(self) -> list[Cell]:
        """Next cells after the safety net: lower-priority movers hold until no conflict is left."""
        cur = self.cells()
        nxt = [p[1] if len(p) > 1 else p[0] for p in self.plans]
        held: set[int] = set()
        while True:
            worst = None
            for i in range(self.n):
                for j in range(i + 1, self.n):
                    if chebyshev(cur[i], cur[j]) > MIN_RADIUS:
                        continue
                    if self.conflict_rule(cur[i], nxt[i], cur[j], nxt[j]) is None:
                        continue
                    movers = [k for k in (i, j) if nxt[k] != cur[k]]
                    if not movers:  # two robots reported in one cell: nothing a hold can fix
                        continue
                    y = min(movers, key=self._key)
                    if worst is None or self._key(y) < self._key(worst):
                        worst = y
            if worst is None:
                break
            nxt[worst] = cur[worst]
            held.add(worst)
        for i in sorted(held):
            self.holds += 1
            self.events.append(CbcaEvent(self.tick, "hold", (i,), cur[i]))
        self._age(held)
        return nxt

    def _age(self, held: set[int]) -> None:
        """Promote an agent held ``PATIENCE`` ticks in a row above every frozen key (aging).

        Prioritised repairs are incomplete: in a 1-cell corridor a low-priority agent can be boxed
        in between higher-priority ones that wait for it to move. Raising the longest-waiting
        agent to the top lets the others make room for it. The order stays total at every tick;
        a livelock it might cause is caught by :func:`run_cbca`'s stall limit.
        """
        for i in range(self.n):
            self._held_for[i] = self._held_for.get(i, 0) + 1 if i in held else 0
            if self._held_for[i] >= PATIENCE and i in self._frozen:
                top = max(k[0] for k in self._frozen.values())
                self._frozen[i] = (top + 1, -i)
                self._held_for[i] = 0
                self.promotions += 1
                self.events.append(CbcaEvent(self.tick, "promote", (i,), self.plans[i][0]))

    def commit(self, i: int, here: Cell, nxt: Cell | None) -> None:
        """Set agent ``i``'s plan to a policy UGV's short horizon: ``here``, then its committed ``nxt``.

        A policy-driven UGV (Fig. 3.19) has no long plan, only the cell it stands in and the next
        cell its policy sent it to; that horizon enters the state like an A* UGV's planned cells
        (shared with its neighbours, deconflicted, repaired or held by :meth:`step`). ``nxt`` None,
        equal to ``here`` or not an 8-neighbour of it: the horizon is ``here`` alone (parked).
        """
        here = (int(here[0]), int(here[1]))
        cells = [here]
        if nxt is not None and chebyshev(here, nxt) == 1:
            cells.append((int(nxt[0]), int(nxt[1])))
        self.plans[i] = self._checked(i, cells)

    # -- the tick ----------------------------------------------------------------------------------

    def _reanchor(self, i: int, cell: Cell) -> None:
        """Move agent ``i``'s plan onto its actual ``cell`` (live runner: not where planned)."""
        p = self.plans[i]
        if cell == p[0]:
            return
        j = self._rejoin_index(i)  # never past the next task cell: it must not be skipped
        ahead = p[: j + 1]
        if cell in ahead:
            self.plans[i] = p[ahead.index(cell) :]
            self._pop_milestones(i)
            return
        from mission.spacetime import windowed_astar

        seg = windowed_astar(
            self.blocked,
            cell,
            p[j],
            t0=self.tick,
            window=self.window,
            reserved_vertices=set(),
            reserved_edges=set(),
        )
        if not seg:
            raise PlanningError(f"agent {i} at {cell} cannot rejoin its path at {p[j]}")
        self.plans[i] = [(int(r), int(c)) for r, c, *_ in seg] + p[j + 1 :]

    def step(self, positions: Mapping[int, Cell] | None = None) -> list[Cell]:
        """Run CBCA at the current tick, advance one tick and return every agent's next cell.

        ``positions`` (live runner): agent id -> the cell it actually occupies now; plans are
        re-anchored there first (never past an unvisited task cell). Without it the state assumes
        the agents are where their plans put them.
        """
        if positions:
            for i, cell in positions.items():
                self._reanchor(int(i), (int(cell[0]), int(cell[1])))
        nb = self.neighbours()
        self.engaged = any(nb[i] and not self.done(i) for i in range(self.n))
        self._freeze(nb)
        self._deconflict(nb)
        nxt = self._next_moves()
        for i in range(self.n):
            if len(self.plans[i]) > 1 and nxt[i] == self.plans[i][1]:
                self.plans[i] = self.plans[i][1:]
            self._pop_milestones(i)
        self.tick += 1
        return nxt
