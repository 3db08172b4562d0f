"""The scenario's ``[comm]`` table: its schema (:class:`CommSpec`) and its parsing, in one place.

:func:`read_comm` reads the table on its own; :func:`check_comm_agents` runs the checks that need the
team (edge indices, an explicit graph that is connected) once the agents are read. The topologies
are the names of :data:`mission.comm.TOPOLOGIES`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from mission.comm import TOPOLOGIES
from mission.distributed.network import NETWORK_KEYS, NetworkSpec, parse_network
from mission.toml_reader import TomlReader

#: The keys of ``[comm]``.
COMM_KEYS = {"topology", "edges", "loss", *NETWORK_KEYS}


@dataclass(frozen=True)
class CommSpec:
    """`[comm]`: the communication graph of the team, its message loss and the network model."""

    topology: str = "random"
    edges: tuple[tuple[int, int], ...] = ()
    loss: float = 0.0
    network: NetworkSpec = field(default_factory=NetworkSpec)  # transport, latency, partitions...


def read_comm(r: TomlReader, data: Any) -> CommSpec:
    """The ``[comm]`` table ``data`` (None when absent) as a :class:`CommSpec`.

    The network model (:func:`mission.distributed.network.parse_network`) needs the team's names:
    :func:`check_comm_agents` reads it.
    """
    c = r.table(data, "comm", COMM_KEYS)
    comm = CommSpec(
        topology=r.name(c, "topology", "comm", "random", TOPOLOGIES),
        edges=r.vectors(c.get("edges", []), "comm.edges", 2, integer=True),
        loss=r.number(c, "loss", "comm", 0.0, lo=0.0, hi=1.0),
    )
    if comm.loss >= 1.0:
        raise r.fail(
            "comm.loss",
            f"expected a probability < 1 (every message lost never converges), got {comm.loss}",
        )
    if comm.edges and comm.topology != "explicit":
        raise r.fail(
            "comm.edges",
            f'edges are only read with topology = "explicit", got topology {comm.topology!r}',
        )
    return comm


def check_comm_agents(r: TomlReader, comm: CommSpec, data: Any, names: list[str]) -> CommSpec:
    """``comm`` with its network model read from ``data``, for the team ``names``.

    Refuses edges that do not join two of the agents, and an explicit graph that is not connected.
    """
    n = len(names)
    for i, (ea, eb) in enumerate(comm.edges):
        if not (0 <= ea < n and 0 <= eb < n) or ea == eb:
            raise r.fail(
                f"comm.edges[{i}]",
                f"edge [{ea}, {eb}] must join two different agent indices in [0, {n - 1}]",
            )
    if comm.topology == "explicit":
        _check_connected(r, n, comm.edges)
    network = parse_network(r.table(data, "comm", COMM_KEYS), r.fail, loss=comm.loss, agent_names=names)
    return replace(comm, network=network)


def _check_connected(r: TomlReader, n: int, edges: tuple[tuple[int, int], ...]) -> None:
    adj: dict[int, set[int]] = {i: set() for i in range(n)}
    for ea, eb in edges:
        adj[ea].add(eb)
        adj[eb].add(ea)
    seen, stack = {0}, [0]
    while stack:
        for j in adj[stack.pop()] - seen:
            seen.add(j)
            stack.append(j)
    if len(seen) != n:
        missing = sorted(set(range(n)) - seen)
        raise r.fail("comm.edges", f"the comm graph is not connected: agents {missing} cannot reach agent 0")
