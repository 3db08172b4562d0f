"""Liveness for CBCA over messages: wait-for cycles and the robot that steps out of one.

A :class:`mission.distributed.cbca_agent.CbcaAgent` never enters a cell occupied at the start of a
tick (under loss it cannot know that the occupant leaves), so a rotation, robots each intending the
cell of the next, is never executed: every member holds, tick after tick, and the robots' own CBCA
pictures keep planning it (the centralised CBCA executes it in one tick). This module finds such a
cycle from what the agents announced and picks, identically on every member that heard the same
shares, the one that breaks it:

- :func:`wait_cycle`: the members of the cycle of *waits-for* edges (``a`` intends the cell ``b``
  stands in, or a diagonal past it) through one agent, or None;
- :func:`breaker`: the lowest announced key among the members that have a free neighbour cell;
- :class:`Picture`: the CBCA state of one agent's neighbourhood (itself agent 0) with
  :meth:`Picture.step_out`, CBCA's own windowed A* repair that must leave the current cell next
  tick, around the others' shared cells and with the cycle's cells kept reserved for the window.
  A Picture also keeps diagonal moves off robots in their corner cells
  (:func:`mission.conflicts.corner_conflict`): the rule of the agents' move filter, so that their
  pictures plan round such a robot instead of intending a move the filter would hold.

Cells are (row, col) grid cells, ticks are CBCA ticks. Never imports mujoco.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence

import numpy as np

from mission.cbca import CbcaState
from mission.conflicts import Cell, chebyshev, corner_cells, corner_conflict

_STEPS = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]


def wait_cycle(me: int, cells: Mapping[int, Cell], intents: Mapping[int, Cell]) -> list[int] | None:
    """The agents of the wait-for cycle through ``me`` (in order, ``me`` first), or None.

    ``cells``: agent -> the cell it stands in; ``intents``: agent -> the cell it intends to enter
    (its own cell: it waits for nobody). ``a`` waits for ``b`` when ``intents[a]`` is ``b``'s cell,
    or when ``a`` intends a diagonal move and ``b`` stands in a cell whose corner it cuts (the
    first of :func:`mission.conflicts.corner_cells` that is occupied).
    """
    at = {c: a for a, c in cells.items()}
    seen = [me]
    a = me
    while True:
        nxt = intents.get(a)
        if nxt is None or nxt == cells.get(a):
            return None
        b = at.get(nxt)
        if b is None:
            b = next((at[q] for q in corner_cells(cells[a], nxt) if q in at), None)
        if b is None:
            return None
        if b == me:
            return seen if len(seen) >= 2 else None
        if b in seen:
            return None  # ``me`` is on a tail leading into someone else's cycle
        seen.append(b)
        a = b


def free_steps(blocked: np.ndarray, cell: Cell, occupied: Collection[Cell]) -> list[Cell]:
    """The 8-neighbours of ``cell`` a robot may step to.

    On the grid, free, unoccupied, and no corner cut past an obstacle or an occupied cell.
    """
    rows, cols = blocked.shape
    out = []
    for dr, dc in _STEPS:
        r, c = cell[0] + dr, cell[1] + dc
        if not (0 <= r < rows and 0 <= c < cols) or blocked[r, c] or (r, c) in occupied:
            continue
        if dr and dc:
            side = ((cell[0] + dr, cell[1]), (cell[0], cell[1] + dc))
            if any(blocked[q] or q in occupied for q in side):
                continue
        out.append((r, c))
    return out


def breaker(
    cycle: Sequence[int],
    keys: Mapping[int, tuple[int, ...]],
    cells: Mapping[int, Cell],
    blocked: np.ndarray,
    occupied: Collection[Cell],
) -> int | None:
    """The member of ``cycle`` with the smallest key that can step to a free cell (None: none can).

    Keys are the announced priorities (larger keeps its move), so every member that holds the same
    shares picks the same agent.
    """
    for a in sorted(cycle, key=lambda m: keys[m]):
        if free_steps(blocked, cells[a], occupied):
            return a
    return None


def _diagonals_past(q: Cell) -> list[tuple[Cell, Cell]]:
    """The diagonal moves (from, to) that cut the corner of cell ``q``."""
    r, c = q
    out = []
    for dr in (-1, 1):
        for dc in (-1, 1):
            a, b = (r + dr, c), (r, c + dc)
            out += [(a, b), (b, a)]
    return out


class Picture(CbcaState):
    """One agent's CBCA picture of its neighbourhood: agent 0 is the agent itself.

    Unlike the in-process CbcaState it counts corner conflicts (a diagonal move with a robot ending
    the tick in a corner cell) as conflicts, repairs round them and holds for them.
    """

    conflict_rule = staticmethod(corner_conflict)

    def _deconflict(self, nb: Mapping[int, list[int]]) -> None:
        """First re-plan each agent whose next move cuts the corner of a neighbour that stays put.

        Whatever the keys: a robot parked in the corner cell (a finished one, say) would hold the
        diagonal mover for ever, so the mover goes round it (around everyone's shared cells). Then
        CbcaState's rounds.
        """
        cur = self.cells()
        stays = {cur[j] for j in range(self.n) if len(self.plans[j]) == 1 or self.plans[j][1] == cur[j]}
        for i in range(self.n):
            p = self.plans[i]
            corners = corner_cells(p[0], p[1]) if len(p) > 1 else ()
            if any(cur[j] in corners and cur[j] in stays for j in nb[i]):
                self._replan(i, nb[i])
        super()._deconflict(nb)

    def _reservations(self, i: int, others: Sequence[int]) -> tuple[set, set]:
        """CbcaState's reservations, and the corner rule.

        No diagonal past another's cell at the move's start or end, and no stay in the corner cells
        of another's diagonal.
        """
        verts, edges = super()._reservations(i, others)
        for j in others:
            s = self.shared(j)
            timed = [(s[k], self.tick + k) for k in range(len(s))]
            if len(self.plans[j]) <= len(s):  # parked beyond its window
                timed += [(s[-1], t) for t in range(self.tick + len(s), self.tick + self.window + 1)]
            for k in range(1, len(s)):
                for q in corner_cells(s[k - 1], s[k]):
                    t = self.tick + k
                    verts.update(((q[0], q[1], t - 1), (q[0], q[1], t)))
            for q, t in timed:
                for a, b in _diagonals_past(q):
                    edges.update(((a[0], a[1], b[0], b[1], t - 1), (a[0], a[1], b[0], b[1], t)))
        return verts, edges

    def step_out(self, here: Cell, others: Sequence[int], parked: Collection[Cell]) -> bool:
        """Re-plan agent 0 to leave its cell next tick: CBCA's windowed A* repair, forced out.

        ``here``: the cell agent 0 stands in (its plan is re-anchored there first). The repair
        avoids the shared cells of ``others`` (as a yielder's repair does), the ``parked`` cells for
        the whole window (the cycle's other members, which cannot move before it does) and its own
        cell at the next tick. True when it found one: ``plans[0]`` is then the repair spliced into
        its plan (``plans[0][1]`` the next cell); False when every first move is taken.
        """
        from mission.spacetime import windowed_astar

        self._reanchor(0, here)
        verts, edges = self._reservations(0, others)
        verts.add((here[0], here[1], self.tick + 1))
        for r, c in parked:
            verts.update((r, c, t) for t in range(self.tick + 1, self.tick + self.window + 1))
        j = self._rejoin_index(0)
        goal = self.plans[0][j]
        seg = windowed_astar(
            self.blocked,
            here,
            goal,
            t0=self.tick,
            window=self.window,
            reserved_vertices=verts,
            reserved_edges=edges,
        )
        if not seg or len(seg) < 2 or chebyshev(here, seg[1][:2]) != 1:
            return False
        self.plans[0] = [(int(r), int(c)) for r, c, *_ in seg] + self.plans[0][j + 1 :]
        self.replans += 1
        return True
