"""Communication graphs of the team: who hears whom in one consensus round.

A :class:`CommGraph` is undirected; node ``k`` is the ``k``-th agent of the team as handed to the
allocator (its position in the sequence, which for a scenario is the agent's index in the file).
IACA's MAX-consensus needs at most ``diameter()`` rounds on a connected graph (thesis 2.3.2), so
every graph this module builds is connected. Topologies are registered by name; an unknown name
raises an error listing the valid ones.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from models.errors import InputError
from models.registry import Registry


@dataclass(frozen=True)
class CommGraph:
    """An undirected communication graph on ``n`` agents; ``edges`` holds pairs (i, j), i < j."""

    n: int
    edges: frozenset[tuple[int, int]] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if not isinstance(self.n, int | np.integer) or self.n < 1:
            raise InputError(f"expected a number of agents >= 1, got {self.n!r}", field="comm.n")
        for e in self.edges:
            if len(e) != 2 or not (0 <= e[0] < e[1] < self.n):
                raise InputError(
                    f"edge {e!r} must be a pair (i, j) with 0 <= i < j < {self.n}",
                    field="comm.edges",
                )

    @cached_property
    def _adjacency(self) -> tuple[tuple[int, ...], ...]:
        adj: list[list[int]] = [[] for _ in range(self.n)]
        for i, j in self.edges:
            adj[i].append(j)
            adj[j].append(i)
        return tuple(tuple(sorted(a)) for a in adj)

    def neighbours(self, i: int) -> tuple[int, ...]:
        """Agents that hear agent ``i`` directly, ascending."""
        if not 0 <= i < self.n:
            raise InputError(f"agent index {i} is outside [0, {self.n - 1}]", field="comm.node")
        return self._adjacency[i]

    def hops_from(self, source: int, active: Sequence[bool] | np.ndarray | None = None) -> list[int]:
        """Breadth-first hop counts from ``source`` (-1: unreachable) over ``active`` nodes only."""
        on = [True] * self.n if active is None else list(active)
        dist = [-1] * self.n
        if not on[source]:
            return dist
        dist[source] = 0
        queue = deque([source])
        while queue:
            u = queue.popleft()
            for v in self._adjacency[u]:
                if on[v] and dist[v] < 0:
                    dist[v] = dist[u] + 1
                    queue.append(v)
        return dist

    def is_connected(self, active: Sequence[bool] | np.ndarray | None = None) -> bool:
        """Tell whether every (active) node reaches every other one."""
        on = [True] * self.n if active is None else list(active)
        nodes = [k for k in range(self.n) if on[k]]
        if not nodes:
            return True
        dist = self.hops_from(nodes[0], on)
        return all(dist[k] >= 0 for k in nodes)

    def diameter(self, active: Sequence[bool] | np.ndarray | None = None) -> int:
        """Longest shortest path in hops over the (active) nodes; InputError when not connected."""
        on = [True] * self.n if active is None else list(active)
        if not self.is_connected(on):
            raise InputError(
                "the comm graph is not connected, so it has no finite diameter", field="comm.edges"
            )
        best = 0
        for k in range(self.n):
            if on[k]:
                best = max(best, max(self.hops_from(k, on)))
        return best

    @cached_property
    def directed(self) -> tuple[np.ndarray, np.ndarray]:
        """Both directions of every edge as (sources, destinations) index arrays, sorted."""
        pairs = sorted([(i, j) for i, j in self.edges] + [(j, i) for i, j in self.edges])
        src = np.array([p[0] for p in pairs], dtype=np.int64)
        dst = np.array([p[1] for p in pairs], dtype=np.int64)
        return src, dst


def _normalise(edges: Iterable[Sequence[int]], n: int) -> frozenset[tuple[int, int]]:
    out = set()
    for k, e in enumerate(edges):
        a, b = (int(e[0]), int(e[1])) if len(e) == 2 else (-1, -1)
        if not (0 <= a < n and 0 <= b < n) or a == b:
            raise InputError(
                f"edge {list(e)!r} must join two different agent indices in [0, {n - 1}]",
                field=f"comm.edges[{k}]",
            )
        out.add((min(a, b), max(a, b)))
    return frozenset(out)


def _complete(n: int, rng: np.random.Generator, edges) -> frozenset[tuple[int, int]]:
    return frozenset((i, j) for i in range(n) for j in range(i + 1, n))


def _star(n: int, rng: np.random.Generator, edges) -> frozenset[tuple[int, int]]:
    return frozenset((0, j) for j in range(1, n))


def _line(n: int, rng: np.random.Generator, edges) -> frozenset[tuple[int, int]]:
    return frozenset((i, i + 1) for i in range(n - 1))


def _ring(n: int, rng: np.random.Generator, edges) -> frozenset[tuple[int, int]]:
    out = set(_line(n, rng, edges))
    if n >= 3:
        out.add((0, n - 1))
    return frozenset(out)


def _random(n: int, rng: np.random.Generator, edges) -> frozenset[tuple[int, int]]:
    # A random spanning tree (each node, in a random order, links to a random earlier one) makes the
    # graph connected; every other pair is then added with probability min(1, 2 / n), so the mean
    # degree stays near 4 whatever the team size.
    order = rng.permutation(n)
    out = set()
    for k in range(1, n):
        a, b = int(order[k]), int(order[rng.integers(k)])
        out.add((min(a, b), max(a, b)))
    p = min(1.0, 2.0 / n)
    for i in range(n):
        for j in range(i + 1, n):
            if (i, j) not in out and rng.random() < p:
                out.add((i, j))
    return frozenset(out)


def _explicit(n: int, rng: np.random.Generator, edges) -> frozenset[tuple[int, int]]:
    return _normalise(edges, n)


#: Topologies by name: ``(n, rng, edges) -> edge set``.
TOPOLOGIES: Registry[Callable[[int, np.random.Generator, Sequence], frozenset[tuple[int, int]]]] = Registry(
    "topology",
    {
        "complete": _complete,
        "star": _star,
        "ring": _ring,
        "line": _line,
        "random": _random,
        "explicit": _explicit,
    },
    field="comm.topology",
)


def make_comm_graph(
    topology: str,
    n: int,
    *,
    rng: np.random.Generator,
    edges: Iterable[Sequence[int]] = (),
) -> CommGraph:
    """Build the connected comm graph ``topology`` on ``n`` agents.

    ``random`` draws its links from ``rng`` (same generator state, same graph); ``explicit``
    takes ``edges`` (pairs of agent indices) and must be connected. ``edges`` with any other
    topology is an error, as in the scenario file. The star's hub is agent 0.
    """
    build = TOPOLOGIES.get(topology)
    if not isinstance(n, int | np.integer) or n < 1:
        raise InputError(f"expected a number of agents >= 1, got {n!r}", field="comm.n")
    edges = list(edges)
    if edges and topology != "explicit":
        raise InputError(
            f"edges are only read with topology 'explicit', got topology {topology!r}",
            field="comm.edges",
        )
    graph = CommGraph(int(n), build(int(n), rng, edges))
    if not graph.is_connected():
        raise InputError(
            f"the comm graph {sorted(graph.edges)} on {n} agents is not connected",
            field="comm.edges",
        )
    return graph
