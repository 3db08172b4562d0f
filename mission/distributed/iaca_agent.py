"""Asynchronous IACA: one agent's bidding brain, acting on messages as they arrive (ACBBA-style).

IACA (:mod:`mission.iaca`) runs global rounds: every agent bids, MAX-consensus runs for the
diameter, then every agent validates. Here there are no rounds. Each agent is the only authority
on its own claims and publishes them, time-stamped and versioned, in an ``IacaBids`` message:

1. **Claims.** An agent's bundle is a list of task ids in execution order with the eq. 2.9 bid it
   made on each, computed by the project's :class:`mission.bids.Bidder` with that task appended
   after the earlier ones (the same numbers synchronous IACA and the greedy auction see).
   ``version`` counts changes of the claims; every message also has a ``seq``, and a receiver
   keeps, per sender, the message with the highest ``seq`` (newer time stamps replace older).
2. **Rebuild** (on every new version of a peer, and on a failure). From its first unlocked
   position on, the agent rebuilds its bundle greedily against the claims it knows: at each
   position it takes its best task (highest bid, lower task id on ties) among those it would win
   against every live agent's latest claim (higher bid; equal bids: lower agent id) and that no
   other agent locked and nobody did, until its bundle is full or nothing is left. Where the
   choice at a position differs from what it held there, that task and everything after it go
   (their bids assumed it): CBBA's release rule, and also the re-choice CBBA lacks.
3. **Only the greedy choice holds.** Unlike CBBA, an agent does not keep a task merely because
   nobody outbid it: when a better task becomes winnable at some position, it switches. This
   makes the allocation a function of the claims: a conflict-free state in which every bundle is
   its owner's greedy choice is unique, and it is the sequential greedy auction's.
4. **Re-broadcast on change.** It publishes when its claims changed, when it processed a new
   version of someone (its ``heard`` vector changed: an acknowledgement), and every
   ``heartbeat_s`` (so a lost message is repaired).
5. **Agreement and locks.** An agent detects agreement when it holds a message from every live
   agent and each of those messages ``heard`` exactly the versions it knows of everyone (its own
   included): every agent then computed its claims from the same claims of all, and with nothing
   new none changes again. On agreement it locks its whole bundle (publishes it as ``locked``);
   locked tasks are never released, beat every bid, and only a locked task is executed
   (:meth:`IacaAgent.route`). Two agents never lock one task: agreement needs each to have heard
   the other's claim before the other had heard its, which is a cycle.
6. **Failures.** When a peer's liveliness token goes, its claims (locked ones included) are
   forgotten and its tasks return to the auction; tasks it reported done stay done.
7. **Re-auctions** (:meth:`IacaAgent.reauction`; situation assessment, docs/distributed.md).
   Claims belong to an ``epoch``: 0 is the first auction, k the k-th re-auction. An agent that
   opens re-auction k (or first hears a message of epoch k above its own) drops its whole bundle,
   locked tasks included, keeps what it did, and bids again from where it is now (the
   ``reopen(k)`` callback gives its bid position and the distance of that re-auction) with the
   room it has left (bundle limit minus tasks done). Messages of an older epoch are stale: their
   claims are ignored and they never count towards agreement (their ``done`` still counts). So a
   task locked in epoch k was agreed by every live agent in epoch k, each of which had dropped its
   older locks first: no task is held by two locks of different epochs. A task its robot reached
   just as it joined (its old route still held) is reported with :meth:`IacaAgent.credit`.

Equal to the synchronous reference: with bids that never rise as a bundle grows (``Bidder`` keeps
them diminishing), by induction on the greedy auction's picks, once its first ``k`` picks are
held and known, every other claim on pick ``k + 1``'s task is at most its bid, so its agent takes
it and keeps it; the allocation ends at the sequential greedy auction's, which is IACA's
(docs/allocation.md; the argument follows Choi, Brunet and How 2009, "Consensus-based
decentralized auctions for robust task allocation"). Convergence is bounded in
docs/distributed.md. During a partition no
agent can see agreement with the other side, so nothing new is locked until it heals; what was
locked before goes on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from mission.bids import BidAgent, Bidder, BidTask, DistanceFn, LegCache, check_discount, speeds_differ
from mission.distributed import keys
from mission.distributed.messages import IacaBids, Message
from mission.distributed.node import Outbox
from models.errors import InputError


@dataclass(frozen=True)
class _Claim:
    bid: float
    agent_id: int
    locked: bool


class IacaAgent:
    """The asynchronous IACA brain of agent ``me`` in ``team`` over ``tasks`` (see the module doc).

    ``distance`` gives leg metres (as for :func:`mission.iaca.run_iaca`), ``discount`` is lambda of
    eq. 2.9, ``per_second`` (default: when the team's speeds differ) measures embark in seconds.
    ``heartbeat_s``: sim seconds between re-broadcasts of the latest claims.
    """

    def __init__(
        self,
        me: BidAgent,
        team: Sequence[BidAgent],
        tasks: Sequence[BidTask],
        distance: DistanceFn,
        *,
        discount: float,
        run: str,
        per_second: bool | None = None,
        heartbeat_s: float = 0.25,
        reopen: Callable[[int], tuple[tuple[float, float], DistanceFn | None]] | None = None,
    ) -> None:
        check_discount(discount)
        if not heartbeat_s > 0:
            raise InputError(f"heartbeat_s {heartbeat_s!r}, expected > 0 s", field="heartbeat_s")
        names = [a.name for a in team]
        if me.name not in names:
            raise InputError(f"agent {me.name!r} is not in the team {names}", field="agents")
        self.me = me
        self.name = me.name
        self.run = run
        self.period_s = float(heartbeat_s)
        self.ids = {a.name: a.id for a in team}
        self.tasks = sorted(tasks, key=lambda t: t.id)
        self.index = {t.id: j for j, t in enumerate(self.tasks)}
        self.discount = discount
        self.per_second = speeds_differ(team) if per_second is None else per_second
        self.legs = LegCache(distance)
        self.bundle: list[int] = []  # task indices, execution order
        self.bids: list[float] = []
        self.locked = 0
        self.done: set[int] = set()
        self.version = 0
        self.seq = 0
        self.reports: dict[str, IacaBids] = {}
        self.alive = {n for n in names if n != me.name}
        self.dead: set[str] = set()
        self.agreed_at: float | None = None  # sim s: agreement first seen on the current view
        self.last_change_t = 0.0
        self._values: list[np.ndarray] = [self._fresh_bidder().values.copy()]  # bids after bundle[:p]
        self.reopen = reopen  # epoch k -> (bid position m, distance or None: the same), rule 7
        self.limit = self.room = me.bundle_limit  # the scenario's bundle limit; slots of this epoch
        self.epoch, self.epoch_t, self.epoch_by = 0, 0.0, ""
        self.epochs: list[dict] = []  # per re-auction this agent took part in: when, by whom, outcome

    # -- Brain --------------------------------------------------------------------------------------

    def subscriptions(self) -> Sequence[str]:
        """IACA messages of every agent of the run."""
        return (keys.iaca(self.run, "*"),)

    def start(self, now: float) -> Outbox:
        """Bid on what is free and tell everyone."""
        self._update(now)
        self._lock_on_agreement(now)  # alone in the team: agreed at once
        return [self._report(now)]

    def on_message(self, msg: Message, now: float) -> Outbox:
        """Keep the newest ``IacaBids`` of each peer; release, extend, re-broadcast on change."""
        if not isinstance(msg, IacaBids) or msg.sender == self.name or msg.sender not in self.ids:
            return []
        old = self.reports.get(msg.sender)
        if old is not None and old.seq >= msg.seq:
            return []
        self.reports[msg.sender] = msg
        if msg.sender in self.dead:
            return []
        if msg.epoch > self.epoch:  # a newer re-auction: bid again in it (rule 7)
            self._enter_epoch(msg.epoch, msg.epoch_t, msg.epoch_by, now)
        acked = old is None or old.version != msg.version
        changed = self._update(now) if acked else False  # same version, same claims
        if changed or acked:
            self.agreed_at = None
        locked = self._lock_on_agreement(now)
        return [self._report(now)] if changed or acked or locked else []

    def on_peer(self, name: str, alive: bool, now: float) -> Outbox:
        """A lost liveliness token: forget that agent's claims and re-auction its tasks."""
        if alive or name not in self.alive:
            return []
        self.alive.discard(name)
        self.dead.add(name)
        self._update(now)
        self.agreed_at = None
        self._lock_on_agreement(now)
        return [self._report(now)]

    def reauction(self, now: float) -> Outbox:
        """Open the next re-auction (rule 7): drop the bundle, bid again from here, tell everyone."""
        self._enter_epoch(self.epoch + 1, now, self.name, now)
        self._lock_on_agreement(now)
        return [self._report(now)]

    def _enter_epoch(self, epoch: int, opened_t: float, by: str, now: float) -> None:
        """Join re-auction ``epoch``: keep what was done, drop every claim, re-bid from the new position."""
        self.epoch, self.epoch_t, self.epoch_by = int(epoch), float(opened_t), str(by)
        self.room = self.limit - len(self.done)
        self.epochs.append({"index": self.epoch, "time_s": opened_t, "by": by, "joined_s": now})
        where, distance = self.reopen(self.epoch) if self.reopen is not None else (self.me.position, None)
        here = (float(where[0]), float(where[1]))
        self.me = replace(self.me, position=here, bundle_limit=max(1, self.room))
        self.legs = LegCache(distance if distance is not None else self.legs.distance)
        self.bundle, self.bids, self.locked = [], [], 0
        self._values = [self._fresh_bidder().values.copy()]
        self.version += 1
        self.last_change_t = now
        self.agreed_at = None
        self._update(now)

    def estimate_m(self) -> float:
        """Metres of the locked bundle as bid: the legs from the bid position through it, in order."""
        total, src, xy = 0.0, -1, self.me.position
        for j in self.bundle[: self.locked]:
            total += self.legs.leg(self.me, src, xy, j, self.tasks[j])
            src, xy = j, self.tasks[j].position
        return total

    def wake(self, now: float) -> Outbox:
        """Heartbeat: re-broadcast the latest claims (repairs lost messages)."""
        self._lock_on_agreement(now)
        return [self._report(now)]

    # -- mission side ------------------------------------------------------------------------------

    def complete(self, task_id: int, now: float) -> Outbox:
        """Report locked task ``task_id`` done (the robot reached it); it is never auctioned again."""
        j = self.index[task_id]
        if j not in self.bundle[: self.locked]:
            raise InputError(f"{self.name}: task id {task_id} is not locked in its bundle", field="task")
        self.done.add(j)
        self.version += 1
        self.last_change_t = now
        self.agreed_at = None
        return [self._report(now)]

    def credit(self, task_id: int, now: float) -> Outbox:
        """Its robot did task ``task_id`` (the world says so): report it done, locked or not.

        A locked task is :meth:`complete`. A task it no longer holds was reached in the last sync
        interval before the route that dropped it (on joining a re-auction, rule 7) reached the
        robot: it leaves the bundle (with what came after it) and the bundle is rebuilt.
        """
        j = self.index[task_id]
        if j in self.done:
            return []
        if j in self.bundle[: self.locked]:
            return self.complete(task_id, now)
        self.done.add(j)
        self.room = self.limit - len(self.done)
        if j in self.bundle:
            p = self.bundle.index(j)
            del self.bundle[p:], self.bids[p:], self._values[p + 1 :]
        self.version += 1
        self.last_change_t = now
        self.agreed_at = None
        self._update(now)
        return [self._report(now)]

    def route(self) -> list[BidTask]:
        """Locked tasks nobody has done yet, in execution order: what the robot may go and do now."""
        done = self._done_anywhere()
        return [self.tasks[j] for j in self.bundle[: self.locked] if j not in done]

    def bundle_names(self) -> tuple[str, ...]:
        """Task names of the current bundle (locked and tentative), in order."""
        return tuple(self.tasks[j].name for j in self.bundle)

    def winners(self) -> dict[str, str | None]:
        """The view of this agent: task name -> the agent holding it (None: nobody)."""
        claims = self._claims(include_self=True)
        inv = {v: k for k, v in self.ids.items()}
        return {t.name: (inv[claims[j].agent_id] if j in claims else None) for j, t in enumerate(self.tasks)}

    # -- the rules ---------------------------------------------------------------------------------

    def _fresh_bidder(self) -> Bidder:
        b = Bidder(self.me, self.tasks, self.legs, self.discount, per_second=self.per_second)
        every = np.ones(len(self.tasks), dtype=bool)
        for j in self.bundle:
            b.add(j, every)
        return b

    def _claims(self, *, include_self: bool = False) -> dict[int, _Claim]:
        """Best claim per task index among live peers (and this agent): locked first, then bid, id."""
        best: dict[int, _Claim] = {}
        sources = [
            (self.ids[n], r.bundle, r.bids, r.locked)
            for n, r in self.reports.items()
            if n in self.alive and r.epoch == self.epoch  # older epochs' claims are stale (rule 7)
        ]
        if include_self:
            sources.append(
                (self.me.id, tuple(self.tasks[j].id for j in self.bundle), tuple(self.bids), self.locked)
            )
        for agent_id, bundle, bids, locked in sources:
            for p, (tid, b) in enumerate(zip(bundle, bids, strict=True)):
                j = self.index.get(tid)
                if j is None:
                    continue
                c = _Claim(float(b), agent_id, p < locked)
                if j not in best or _beats(c, best[j]):
                    best[j] = c
        return best

    def _done_anywhere(self) -> set[int]:
        out = set(self.done)
        for r in self.reports.values():
            out.update(self.index[t] for t in r.done if t in self.index)
        return out

    def _update(self, now: float) -> bool:
        """Rebuild the unlocked part of the bundle greedily against the claims known now."""
        before = (list(self.bundle), list(self.bids))
        claims = self._claims()
        n = len(self.tasks)
        c_bid, c_id = np.full(n, -np.inf), np.full(n, np.iinfo(np.int64).max)
        blocked = np.zeros(n, dtype=bool)  # locked by another agent, or done by anyone
        for j, c in claims.items():
            c_bid[j], c_id[j], blocked[j] = c.bid, c.agent_id, c.locked
        for j in self._done_anywhere():
            blocked[j] = True
        limit = self.room
        p = self.locked
        bidder: Bidder | None = None
        while p < limit:  # walk the bundle while the greedy choice at each position is unchanged
            v = self._values[p]
            mask = ~blocked & (v > -np.inf) & ((v > c_bid) | ((v == c_bid) & (self.me.id < c_id)))
            mask[self.bundle[:p]] = False
            w = np.where(mask, v, -np.inf)
            j = int(np.argmax(w)) if n else -1
            j = j if j >= 0 and w[j] > -np.inf else -1
            if p < len(self.bundle) and self.bundle[p] == j:
                p += 1
                continue
            del self.bundle[p:], self.bids[p:], self._values[p + 1 :]
            if j < 0:
                break
            if bidder is None or len(bidder.bundle) != p:
                bidder = self._fresh_bidder()
            self.bundle.append(j)
            self.bids.append(float(v[j]))
            bidder.add(j, np.ones(n, dtype=bool))
            self._values.append(bidder.values.copy())
            p += 1
        del self._values[len(self.bundle) + 1 :]
        changed = (self.bundle, self.bids) != before
        if changed:
            self.version += 1
            self.last_change_t = now
        return changed

    def _agreed(self) -> bool:
        view = {self.name: self.version}
        for n in self.alive:
            if n not in self.reports or self.reports[n].epoch != self.epoch:
                return False
            view[n] = self.reports[n].version
        return all(all(self.reports[n].heard.get(k) == v for k, v in view.items()) for n in self.alive)

    def _lock_on_agreement(self, now: float) -> bool:
        """On agreement, record when and lock the bundle; True when the lock changed the claims."""
        if not self._agreed():
            return False
        changed = self.locked < len(self.bundle)
        if changed:
            self.locked = len(self.bundle)
            self.version += 1
            self.last_change_t = now
            self.agreed_at = None
        if self.agreed_at is None and self._agreed():  # after a lock: at once only when alone
            self.agreed_at = now
            if self.epochs and self.epochs[-1].get("agreed_s") is None:
                self.epochs[-1]["agreed_s"] = now
                self.epochs[-1]["bundle"] = list(self.bundle_names())
                self.epochs[-1]["estimate_m"] = round(self.estimate_m(), 3)
        return changed

    def _report(self, now: float) -> tuple[str, IacaBids]:
        self.seq += 1
        heard = {n: r.version for n, r in self.reports.items() if n in self.alive}
        heard[self.name] = self.version
        claims = self._claims(include_self=True)
        inv = {v: k for k, v in self.ids.items()}
        winners = tuple(inv[claims[j].agent_id] if j in claims else "" for j in range(len(self.tasks)))
        wbids = tuple(claims[j].bid if j in claims else -math.inf for j in range(len(self.tasks)))
        msg = IacaBids(
            t=now,
            sender=self.name,
            version=self.version,
            seq=self.seq,
            bundle=tuple(self.tasks[j].id for j in self.bundle),
            bids=tuple(self.bids),
            locked=self.locked,
            done=tuple(sorted(self.tasks[j].id for j in self.done)),
            heard=heard,
            winners=winners,
            winning_bids=wbids,
            epoch=self.epoch,
            epoch_t=self.epoch_t,
            epoch_by=self.epoch_by,
        )
        return keys.iaca(self.run, self.name), msg


def _beats(a: _Claim, b: _Claim) -> bool:
    """Claim ``a`` wins over ``b``: a lock, else the higher bid, else the lower agent id."""
    if a.locked != b.locked:
        return a.locked
    return (a.bid, -a.agent_id) > (b.bid, -b.agent_id)
