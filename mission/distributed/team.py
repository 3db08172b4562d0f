"""A whole team of brains on one loopback bus, and the asynchronous IACA run built on it.

:class:`LoopbackTeam` is the in-process twin of a Zenoh run: one clock, one
:class:`~mission.distributed.transport.LoopbackBus`, every participant's transport wrapped by the
same :class:`~mission.distributed.network.NetworkModel`, one :class:`~mission.distributed.node.Node`
per brain. :func:`run_async_iaca` runs :class:`~mission.distributed.iaca_agent.IacaAgent` brains
on it until a sim-time limit and reports the allocation, its agreement and the traffic;
:func:`run_cbca_over_messages` runs :class:`~mission.distributed.cbca_agent.CbcaAgent` brains on a
grid, each robot doing what its agent decides.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mission.bids import BidAgent, BidTask, DistanceFn
from mission.distributed.cbca_agent import CbcaAgent
from mission.distributed.clock import ManualClock
from mission.distributed.iaca_agent import IacaAgent
from mission.distributed.network import ModelledTransport, NetworkModel, NetworkSpec, Traffic
from mission.distributed.node import Brain, Node
from mission.distributed.transport import LoopbackBus


class LoopbackTeam:
    """``brains`` as participants of run ``run`` on one bus, under ``spec`` seeded by ``seed``."""

    def __init__(self, brains: Sequence[Brain], spec: NetworkSpec, *, seed: int, run: str = "loop") -> None:
        self.clock = ManualClock()
        self.bus = LoopbackBus(self.clock)
        self.model = NetworkModel(spec, seed)
        self.transports: dict[str, ModelledTransport] = {}
        self.nodes: dict[str, Node] = {}
        for b in brains:
            t = self.model.wrap(self.bus.transport(b.name), self.clock)
            self.transports[b.name] = t
            self.nodes[b.name] = Node(b, t, self.clock, run=run)
        for node in self.nodes.values():
            node.start()

    def advance(self, t: float) -> None:
        """Run the team to sim time ``t`` s."""
        self.clock.advance(t)

    def kill_at(self, name: str, t: float) -> None:
        """Stop participant ``name`` at sim time ``t`` (its token goes: an agent failure)."""
        self.clock.call_at(t, self.nodes[name].stop)

    def traffic(self) -> Traffic:
        """Sum of every participant's message counts."""
        total = Traffic()
        for t in self.transports.values():
            for k, v in t.traffic.as_dict().items():
                setattr(total, k, getattr(total, k) + v)
        return total


@dataclass(frozen=True)
class AsyncIacaResult:
    """The end of an asynchronous IACA run.

    ``bundles``: agent name -> its claimed task names in order (killed agents: empty);
    ``locked``: agent name -> how many of them are locked; ``unassigned``: tasks nobody holds;
    ``agreed``: every live agent's view of the winners is the same and no task is held twice;
    ``consensus_time_s``: sim time at which the last live agent saw agreement on the final
    claims (None: some never did); ``traffic``: messages sent, received and lost.
    """

    bundles: dict[str, tuple[str, ...]]
    locked: dict[str, int]
    unassigned: tuple[str, ...]
    agreed: bool
    consensus_time_s: float | None
    traffic: Traffic
    agents: dict[str, IacaAgent] = field(repr=False, default_factory=dict)

    def owners(self) -> dict[str, list[str]]:
        """Task name -> every live agent holding it (a correct allocation has one each)."""
        out: dict[str, list[str]] = {}
        for name, bundle in self.bundles.items():
            for t in bundle:
                out.setdefault(t, []).append(name)
        return out


def run_async_iaca(
    agents: Sequence[BidAgent],
    tasks: Sequence[BidTask],
    distance: DistanceFn,
    *,
    discount: float,
    spec: NetworkSpec | None = None,
    seed: int = 0,
    until_s: float = 30.0,
    heartbeat_s: float = 0.25,
    kills: Mapping[str, float] | None = None,
    per_second: bool | None = None,
    run: str = "iaca",
) -> AsyncIacaResult:
    """Run one :class:`IacaAgent` per agent on a loopback team for ``until_s`` sim seconds.

    ``spec`` is the network (default perfect), ``seed`` its draws; ``kills`` maps agent names to
    the sim time their participant stops (an agent failure).
    """
    brains = [
        IacaAgent(
            a,
            agents,
            tasks,
            distance,
            discount=discount,
            run=run,
            per_second=per_second,
            heartbeat_s=heartbeat_s,
        )
        for a in agents
    ]
    team = LoopbackTeam(brains, spec or NetworkSpec(), seed=seed, run=run)
    for name, t in (kills or {}).items():
        team.kill_at(name, t)
    team.advance(until_s)
    return summarise(team, brains)


def summarise(team: LoopbackTeam, brains: Sequence[IacaAgent]) -> AsyncIacaResult:
    """The :class:`AsyncIacaResult` of ``brains`` running on ``team`` now."""
    live = [b for b in brains if not team.nodes[b.name].stopped]
    bundles = {b.name: (b.bundle_names() if b in live else ()) for b in brains}
    held = [t for bundle in bundles.values() for t in bundle]
    views = [b.winners() for b in live]
    agreed = len(held) == len(set(held)) and all(v == views[0] for v in views)
    times = [b.agreed_at for b in live]
    names = [t.name for t in sorted(brains[0].tasks, key=lambda t: t.id)] if brains else []
    return AsyncIacaResult(
        bundles=bundles,
        locked={b.name: (b.locked if b in live else 0) for b in brains},
        unassigned=tuple(n for n in names if n not in set(held)),
        agreed=agreed,
        consensus_time_s=(max(times) if times and None not in times else None),  # type: ignore[type-var]
        traffic=team.traffic(),
        agents={b.name: b for b in brains},
    )


@dataclass(frozen=True)
class CbcaMessagesResult:
    """Grid-level CBCA over messages, as executed.

    ``timed_paths``: (row, col, tick) per agent, one entry per tick from 0; ``finished``: every
    live agent visited its milestones and stands on its last cell, after ``ticks``; ``holds``:
    moves the safety filter refused; ``step_outs``: wait-for cycles broken by a robot stepping out
    (mission.distributed.cbca_unjam); ``traffic``: messages sent, received, lost.
    """

    timed_paths: tuple[tuple[tuple[int, int, int], ...], ...]
    finished: bool
    ticks: int
    holds: int
    step_outs: int
    traffic: Traffic


def run_cbca_over_messages(
    blocked: np.ndarray,
    paths: Sequence[Sequence[tuple[int, int]]],
    *,
    danger_radius: int,
    window: int,
    spec: NetworkSpec | None = None,
    seed: int = 0,
    milestones: Sequence[Sequence[tuple[int, int]]] | None = None,
    max_ticks: int | None = None,
    tick_s: float = 0.5,
    kills: Mapping[int, int] | None = None,
    run: str = "cbca",
) -> CbcaMessagesResult:
    """Run one :class:`CbcaAgent` per path on a loopback team, each robot doing what its agent decides.

    Stops when every live agent finished or after ``max_ticks`` (default ``4 * longest path + 60``).
    ``kills`` maps agent indices to the tick at whose start their participant stops (it then stays
    where it is).
    """
    names = [f"ugv{i}" for i in range(len(paths))]
    starts = [(int(p[0][0]), int(p[0][1])) for p in paths]
    brains = [
        CbcaAgent(
            i,
            names,
            blocked,
            paths[i],
            starts,
            danger_radius=danger_radius,
            window=window,
            run=run,
            milestones=milestones[i] if milestones else None,
            tick_s=tick_s,
        )
        for i in range(len(paths))
    ]
    team = LoopbackTeam(brains, spec or NetworkSpec(), seed=seed, run=run)
    limit = max_ticks if max_ticks is not None else 4 * max(len(p) for p in paths) + 60
    for i, tick in (kills or {}).items():
        team.kill_at(names[i], tick * tick_s - 1e-6)
    ticks = 0
    while ticks < limit:
        ticks += 1
        team.advance(ticks * tick_s - 1e-6)  # every decision of tick ``ticks - 1`` made
        live = [b for b in brains if not team.nodes[b.name].stopped]
        if all(b.finished for b in live):
            break
    timed = []
    for b in brains:
        cells = b.history[: ticks + 1] + [b.history[-1]] * (ticks + 1 - len(b.history))
        timed.append(tuple((r, c, t) for t, (r, c) in enumerate(cells)))
    live = [b for b in brains if not team.nodes[b.name].stopped]
    return CbcaMessagesResult(
        timed_paths=tuple(timed),
        finished=all(b.finished for b in live),
        ticks=ticks,
        holds=sum(b.holds for b in brains),
        step_outs=sum(b.step_outs for b in brains),
        traffic=team.traffic(),
    )
