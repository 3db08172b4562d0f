"""CBCA over messages: one UGV's collision-avoidance brain with its own :class:`CbcaState`.

The centralised :class:`mission.cbca.CbcaState` decides every agent's next cell from one shared
picture. Here each UGV holds its own ``CbcaState`` (the team as it last heard of it) and only
``CbcaShare`` messages travel. Ticks are ``tick_s`` of sim time; in tick ``k``:

1. **Intend** (start of the tick). The agent puts each peer's latest share (its cell and intended
   move) into its own state, runs :meth:`CbcaState.step` with its own cell (windowed A* repairs,
   priorities, holds: CBCA's rules, from mission.cbca), and takes its own next cell as its
   *intention*.
2. **Share.** It publishes ``CbcaShare(tick=k, cell, next_cell=intention, key, window)``, and
   repeats it ``repeats`` times early in the tick (against loss). ``key`` is its priority for
   this tick: (aging level, planned ticks left frozen at first contact, -index); the larger keeps
   its move. The aging level is 1 + the tick at which it was last promoted (after
   :data:`mission.cbca.PATIENCE` ticks in a row in which it wanted to move and did not: the filter
   refused or its picture's safety net held it), so a later promotion ranks above an earlier one,
   as CBCA's "above every frozen key"; a robot that has finished its route has key (0, 0, -index).
3. **Decide** (at ``decide_frac`` of the tick). It moves to its intention only if, for every peer
   that might be within :data:`mission.cbca.MIN_RADIUS` cells now (its last known cell, widened
   by one cell per tick since), it holds that peer's tick-``k`` share, the intention is not the
   peer's current cell, and where the two intended moves conflict (vertex, swap, cross, corner:
   :func:`mission.conflicts.corner_conflict`) its key is the larger. Otherwise it holds its cell.

Liveness: a robot never enters an occupied cell, so robots each intending the next one's cell (a
wait-for cycle, e.g. a rotation in a crossing) would hold for good. At the intend step an agent
that held on its tick ``k - 1`` intention looks for such a cycle through itself in the tick
``k - 1`` shares (:mod:`mission.distributed.cbca_unjam`); the member with the lowest announced key
that has a free neighbour cell steps out (CBCA's windowed A* repair, forced off its cell, around
the others' shared cells and the cycle's cells) and announces that instead; the next member then
enters the cell it left, and so on round the cycle.

Corners: a diagonal move is made only with both cells whose corner it cuts free of robots at the
move's start and end (:func:`mission.conflicts.corner_conflict`): a robot standing in one, or
leaving one, holds the diagonal mover whatever the keys (like an occupied cell); a robot entering
one is a conflict the keys settle. Each agent's picture plans by the same rule
(:class:`mission.distributed.cbca_unjam.Picture`).

Moves that take longer than a tick (physics): the world reports the robot's cell as the one it
is leaving until the robot has reached the cell it was granted (``RobotState.cell``;
sim.distributed.world_node). While the reported cell differs from the granted one the agent is
*committed*: at each tick it announces the granted cell as its intention with the top key
(:data:`COMMITTED`) and moves there again without filtering, so it keeps both cells, the one it
leaves (its announced cell: nobody enters it) and the one it enters (its intention, which no peer
wins), until it has arrived. On the grid (no RobotState) a move is done at the decision and no
agent is ever committed.

Why no two UGVs ever share a cell (or swap, or cross, or cut a corner past each other): two
robots that could collide in tick ``k`` are within ``MIN_RADIUS`` cells, so each checks the
other; a robot never enters a cell occupied at the tick's start (nor cuts its corner), so a mover
never hits a holder; two movers both hold each other's share of this tick and compare the same
two keys, so at most one moves into a conflict; a committed robot's two cells are its announced
cell and an intention with the top key, so nobody enters either. Lost or late shares only make
robots hold (slower, never unsafe). The liveness rules change only what an agent intends and
announces (and its key), never the decision rule, so the argument stands. A peer whose liveliness
token went is a parked obstacle at its last known cells (the world brakes its robot).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mission.cbca import MIN_RADIUS, PATIENCE
from mission.conflicts import corner_cells, corner_conflict
from mission.distributed import keys
from mission.distributed.cbca_unjam import Picture, breaker, wait_cycle
from mission.distributed.messages import CbcaShare, Message, NextCellCommand, RobotState
from mission.distributed.node import Outbox
from models.errors import InputError

Cell = tuple[int, int]
SUBTICKS = 10  # wake-ups per tick
COMMITTED = 2**31 - 1  # the aging level of a committed agent's key: above every other key


def _cheb(a: Cell, b: Cell) -> int:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


class CbcaAgent:
    """The CBCA brain of UGV ``names[index]`` (see the module docstring).

    ``blocked``: the (rows, cols) occupancy grid; ``path``: its planned cells from its start;
    ``starts``: every UGV's start cell (index = position in ``names``); ``milestones``: its task
    cells in order (default its last cell). ``tick_s``: sim seconds per tick; ``decide_frac``:
    when in the tick it decides; ``repeats``: copies of each share, one per wake-up.
    """

    def __init__(
        self,
        index: int,
        names: Sequence[str],
        blocked: np.ndarray,
        path: Sequence[Cell],
        starts: Sequence[Cell],
        *,
        danger_radius: int,
        window: int,
        run: str,
        milestones: Sequence[Cell] | None = None,
        tick_s: float = 0.5,
        decide_frac: float = 0.6,
        repeats: int = 3,
    ) -> None:
        if len(starts) != len(names) or not 0 <= index < len(names):
            raise InputError(f"{len(starts)} starts for {len(names)} UGVs, index {index}", field="cbca")
        if not (tick_s > 0 and 0 < decide_frac < 1 and 1 <= repeats < decide_frac * SUBTICKS):
            raise InputError(
                f"tick_s {tick_s}, decide_frac {decide_frac}, repeats {repeats}: expected tick_s > 0, "
                f"0 < decide_frac < 1 and 1 <= repeats < {SUBTICKS} * decide_frac",
                field="cbca",
            )
        self.index = index
        self.names = list(names)
        self.name = self.names[index]
        self.run = run
        self.tick_s = float(tick_s)
        self.period_s = self.tick_s / SUBTICKS
        self.decide_at = round(decide_frac * SUBTICKS)
        self.repeats = repeats
        self.blocked = np.asarray(blocked, dtype=bool)
        self.danger_radius, self.window = int(danger_radius), int(window)
        probe = Picture(self.blocked, [path], danger_radius=danger_radius, window=window)  # checks the path
        self.radius, self.share = probe.radius, probe.share
        self.plan: list[Cell] = list(probe.plans[0])  # own cells from the current one on
        self.todo: list[Cell] = [(int(r), int(c)) for r, c in milestones] if milestones else [self.plan[-1]]
        self._pop_milestones()
        start = self.plan[0]
        self.cell: Cell = start
        self.tick = -1  # the tick whose share was last made
        self.intent: Cell = start
        self.granted: Cell = start  # the cell of its last decision (the world reports arrival there)
        self.key: tuple[int, ...] = ()
        self._next_plan: tuple[list[Cell], list[Cell]] = (self.plan, self.plan)  # (if it moves, if it holds)
        self.latest: dict[int, CbcaShare] = {}  # peer index -> newest share
        self.known: dict[int, tuple[int, Cell]] = {
            j: (0, (int(r), int(c))) for j, (r, c) in enumerate(starts) if j != index
        }  # peer -> (tick, cell) last known
        self.dead: set[int] = set()
        self.frozen: int | None = None  # planned ticks left when it first met a peer (CBCA's frozen key)
        self.level = 0  # aging: 1 + the tick of its last promotion (0: none); later promotions rank higher
        self.held_for = 0  # ticks in a row it wanted to move and did not (filter or its picture held it)
        self.holds = 0
        self.step_outs = 0  # wait-for cycles it broke by stepping out
        self._picture_held = False
        self.history: list[Cell] = [start]  # cell at the start of each tick 0, 1, ...
        self._decided = -1

    # -- Brain --------------------------------------------------------------------------------------

    def subscriptions(self) -> Sequence[str]:
        """CBCA shares of every UGV, and this robot's state from the world."""
        return (keys.cbca(self.run, "*"), keys.robot_state(self.run, self.name))

    def start(self, now: float) -> Outbox:
        """Nothing before the first tick."""
        return self.wake(now)

    def on_message(self, msg: Message, now: float) -> Outbox:
        """Keep each peer's newest share; take the world's cell for this robot."""
        if isinstance(msg, RobotState) and msg.robot == self.name:
            self.cell = (int(msg.cell[0]), int(msg.cell[1]))
            if _cheb(self.cell, self.granted) != 1:
                self.granted = self.cell  # arrived (or moved by something else: nothing to finish)
        elif isinstance(msg, CbcaShare) and msg.sender in self.names and msg.sender != self.name:
            j = self.names.index(msg.sender)
            old = self.latest.get(j)
            if old is None or msg.tick > old.tick:
                self.latest[j] = msg
                self.known[j] = (msg.tick, (int(msg.cell[0]), int(msg.cell[1])))
        return []

    def on_peer(self, name: str, alive: bool, now: float) -> Outbox:
        """A UGV whose token went is parked where it was last heard of."""
        if not alive and name in self.names and name != self.name:
            self.dead.add(self.names.index(name))
        return []

    def wake(self, now: float) -> Outbox:
        """Intend and share at the tick's start, repeat the share, decide at ``decide_frac``."""
        sub = round(now / self.period_s)
        k, phase = divmod(sub, SUBTICKS)
        out: Outbox = []
        if k > self.tick:
            self._intend(k)
            out.append(self._share(now))
        elif phase < self.repeats:
            out.append(self._share(now))
        if phase >= self.decide_at and self._decided < k == self.tick:
            out.append(self._decide(now))
        return out

    # -- the rules ---------------------------------------------------------------------------------

    def _pop_milestones(self) -> None:
        while self.todo and self.plan[0] == self.todo[0] and (len(self.todo) > 1 or len(self.plan) == 1):
            self.todo.pop(0)

    @property
    def committed(self) -> bool:
        """On a granted move the world has not yet reported done (the robot is between two cells)."""
        return self.granted != self.cell

    @property
    def anchor(self) -> Cell:
        """The cell its plan starts from: the one it stands in, or the one it is moving into."""
        return self.granted

    def _peer_plan(self, j: int) -> list[Cell]:
        s = self.latest.get(j)
        if s is None or j in self.dead:
            return [self.known[j][1]]
        return [self.known[j][1]] + [(int(r), int(c)) for r, c in s.window]

    def _intend(self, k: int) -> None:
        """Run CBCA on this agent's picture of the team and take its own next cell as the intention.

        The picture is a fresh :class:`Picture` (a CbcaState) of this agent and the peers that may be
        within reach, each peer's plan its last shared cell and window. Plans are padded with waits at
        their end so that CbcaState's priority (longer remaining plan keeps) orders the agents as
        their announced keys do: every agent then agrees on who yields to whom. When the last shares
        show a wait-for cycle through this agent and it is the cycle's breaker
        (:mod:`mission.distributed.cbca_unjam`), it steps out instead of running CBCA's step.
        """
        if self.committed:  # finish the granted move first: announce it with the top key
            self.tick, self.intent, self._picture_held = k, self.granted, False
            self.key = (COMMITTED, 0, -self.index)
            self._next_plan = (self.plan, self.plan)
            return
        step_out = self._breaks_cycle(k)  # on the tick k - 1 shares and keys: before the key changes
        reach = self.radius + MIN_RADIUS
        near = [
            j
            for j, (seen, last) in sorted(self.known.items())
            if _cheb(self.cell, last) - (k - seen) <= reach
        ]
        contact = any(
            _cheb(self.cell, self.known[j][1]) - (k - self.known[j][0]) <= self.radius
            for j in near
            if j not in self.dead
        )
        if not contact:
            self.frozen, self.level, self.held_for = None, 0, 0
        elif self.finished:
            self.frozen, self.level = 0, 0  # nothing left to do: the lowest key, so it makes room
        elif self.frozen is None:
            self.frozen = len(self.plan) - 1
        if contact and self.held_for >= PATIENCE:
            self.level, self.held_for = k + 1, 0
        remaining = len(self.plan) - 1
        self.key = (self.level, self.frozen if self.frozen is not None else remaining, -self.index)
        members, plans, used = [self.index], [list(self.plan)], {self.plan[0], self.cell}
        keys_: list[tuple[int, ...]] = [self.key]
        for j in near:
            p = self._peer_plan(j)
            if p[0] in used:
                continue  # a stale picture puts it on a cell already taken: leave it to the filter
            used.add(p[0])
            s = self.latest.get(j)
            members.append(j)
            plans.append(p)
            keys_.append(tuple(s.key) if s is not None and j not in self.dead else (0, 0, -j))
        rank = {m: r for r, m in enumerate(sorted(range(len(members)), key=lambda i: keys_[i]))}
        span = max(len(p) for p in plans) + 1
        padded = [p + [p[-1]] * (span * (rank[i] + 1) - len(p) + 1) for i, p in enumerate(plans)]
        todo = [list(self.todo) or [self.plan[-1]]] + [[p[-1]] for p in padded[1:]]
        state = Picture(
            self.blocked,
            padded,
            danger_radius=self.danger_radius,
            window=self.window,
            milestones=todo,
            tick=k,
        )
        if step_out is not None and state.step_out(self.cell, range(1, len(members)), step_out):
            self.step_outs += 1
            nxt, after = state.plans[0][1], list(state.plans[0][1:])
            self._picture_held = False
        else:
            nxt = state.step({0: self.cell})[0]
            after = list(state.plans[0])
            self._picture_held = any(e.kind == "hold" and e.agents == (0,) for e in state.events)
        while len(after) > 1 and after[-1] == after[-2]:
            after.pop()  # the padding
        self.tick = k
        self.intent = nxt if _cheb(nxt, self.cell) <= 1 else self.cell
        if self.intent == self.cell:
            self.plan = after if after[0] == self.cell else [self.cell, *after]
            self._next_plan = (self.plan, self.plan)
        else:
            self._next_plan = (after, [self.cell, *after])

    def _breaks_cycle(self, k: int) -> list[Cell] | None:
        """The other members' cells when this agent must break a wait-for cycle at tick ``k``, else None.

        From the tick ``k - 1`` shares (only those: a cycle then means none of its members could move,
        so all still stand where they announced) and this agent's own held intention. The breaker is
        the member with the lowest announced key that has a free neighbour cell (no robot known there,
        no member's intention); members holding the same shares pick the same one.
        """
        if self.tick != k - 1 or self.intent == self.cell:
            return None
        cells, intents, keys_ = {self.index: self.cell}, {self.index: self.intent}, {self.index: self.key}
        for j, s in self.latest.items():
            if s.tick == k - 1 and j not in self.dead:
                cells[j] = (int(s.cell[0]), int(s.cell[1]))
                intents[j] = (int(s.next_cell[0]), int(s.next_cell[1]))
                keys_[j] = tuple(s.key)
        cycle = wait_cycle(self.index, cells, intents)
        if cycle is None:
            return None
        # the members' intentions too: a member held by a robot in its corner cell intends a free
        # cell, which the others' step-out must leave to it
        occupied = {self.cell} | {last for _seen, last in self.known.values()} | {intents[m] for m in cycle}
        if breaker(cycle, keys_, cells, self.blocked, occupied) != self.index:
            return None
        return [cells[m] for m in cycle if m != self.index]

    def _share(self, now: float) -> tuple[str, CbcaShare]:
        window = (
            tuple(self.plan[1 : self.share + 1])
            if self.intent == self.cell
            else tuple(self._next_plan[0][: self.share])
        )
        msg = CbcaShare(
            t=now,
            sender=self.name,
            tick=self.tick,
            cell=self.cell,
            next_cell=self.intent,
            key=self.key,
            window=window,
        )
        return keys.cbca(self.run, self.name), msg

    def _may_move(self) -> bool:
        k, cell, intent = self.tick, self.cell, self.intent
        if intent == cell:
            return False
        if self.committed:
            return True  # its two cells are held for it (module docstring)
        corners = corner_cells(cell, intent)
        for j, (seen, last) in self.known.items():
            if j in self.dead:
                s = self.latest.get(j)
                parked = {last} | ({(int(s.next_cell[0]), int(s.next_cell[1]))} if s else set())
                if intent in parked or parked.intersection(corners):
                    return False
                continue
            if _cheb(cell, last) - (k - seen) > MIN_RADIUS:
                continue  # cannot be within reach this tick
            s = self.latest.get(j)
            if s is None or s.tick != k:
                return False  # might be near and unheard: hold
            their = (int(s.cell[0]), int(s.cell[1]))
            if intent == their or their in corners:
                return False  # occupied, or a corner it would cut past a robot standing or leaving
            nxt = (int(s.next_cell[0]), int(s.next_cell[1]))
            # vertex, swap, cross, or either of the two entering a corner cell of the other's diagonal
            conflict = corner_conflict(cell, intent, their, nxt) is not None
            if conflict and tuple(s.key) > self.key:
                return False
        return True

    def _decide(self, now: float) -> tuple[str, NextCellCommand]:
        self._decided = self.tick
        move = self._may_move()
        if move:
            self.granted = self.intent
        nxt = self.intent if move else self.cell
        if not move and self.intent != self.cell:
            self.holds += 1
        if (not move and self.intent != self.cell) or self._picture_held:
            self.held_for += 1  # aging counts the filter's holds and its picture's safety-net holds
        else:
            self.held_for = 0
        self.cell = nxt
        self.plan = self._next_plan[0] if move else self._next_plan[1]
        self._pop_milestones()
        self.history.append(nxt)
        cmd = NextCellCommand(
            t=now, sender=self.name, robot=self.name, tick=self.tick, cell=nxt, hold=not move
        )
        return keys.command(self.run, self.name), cmd

    @property
    def finished(self) -> bool:
        """Its milestones are visited and it stands on its last cell."""
        return not self.todo and len(self.plan) == 1 and self.cell == self.plan[0]
