"""The network model: latency, jitter, loss, bandwidth and partitions, on sim time, seeded.

:class:`ModelledTransport` wraps any :class:`~mission.distributed.transport.Transport` (loopback
or Zenoh) and applies a :class:`NetworkSpec` (the scenario's ``[comm]``) to every message:

- **Bandwidth** (sender side): each participant's uplink sends one frame at a time at
  ``bandwidth_kbps``; a frame leaves when the link is free (its departure time, sim s) and holds
  the link ``8 * bytes / (1000 * kbps)`` s. 0 = unlimited (it leaves when published).
- **Partitions** (receiver side): a frame from ``a`` to ``b`` departing at ``t`` is cut when some
  window ``t0 <= t < t1`` names exactly one of the two (the named group is cut off from the rest;
  inside the group and inside the rest messages flow). Liveliness is not cut: a partition is a
  network fault, a lost token means a participant died (docs/distributed.md).
- **Loss** (receiver side): each frame is dropped independently with probability ``loss``.
- **Latency and jitter** (receiver side): a frame kept is delivered at departure +
  ``latency_ms`` + U(-``jitter_ms``, +``jitter_ms``) (never before departure), so the delay is
  bounded by :attr:`NetworkSpec.max_delay_s`. Delivery order between two frames may invert.

A participant's own messages come back to it at once and are never lost. The frames on the
wire are msgpack arrays ``[sender, departure s, payload]``. Draws come from one Generator per
receiving participant, derived from the run's seed and the participant's name
(:meth:`NetworkModel.rng_for`), so a loopback run is reproducible and every OS process of a Zenoh
run draws its own stream without sharing state.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np

from mission.distributed.clock import ManualClock
from mission.distributed.transport import Handle, LivelinessCallback, MessageCallback, Transport
from models.errors import RunError

TRANSPORTS = ("inprocess", "zenoh")
#: `[comm]` keys this module reads (the scenario loader allows them in the table).
NETWORK_KEYS = frozenset({"transport", "latency_ms", "jitter_ms", "bandwidth_kbps", "partitions"})


@dataclass(frozen=True)
class Partition:
    """Agents ``names`` are cut off from the rest during ``t0 <= t < t1`` (sim s)."""

    t0: float
    t1: float
    names: frozenset[str]

    def cuts(self, a: str, b: str, t: float) -> bool:
        """Tell whether a message from ``a`` to ``b`` at sim time ``t`` crosses this cut."""
        return self.t0 <= t < self.t1 and ((a in self.names) != (b in self.names))


@dataclass(frozen=True)
class NetworkSpec:
    """How messages travel (`[comm]` of SCENARIO.md); the defaults are a perfect network."""

    transport: str = "inprocess"
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    bandwidth_kbps: float = 0.0
    partitions: tuple[Partition, ...] = field(default=())

    @property
    def max_delay_s(self) -> float:
        """Largest latency + jitter of one delivered frame, s (bandwidth queueing not included)."""
        return (self.latency_ms + self.jitter_ms) / 1000.0

    def cut(self, a: str, b: str, t: float) -> bool:
        """Tell whether some partition cuts ``a`` from ``b`` at sim time ``t``."""
        return any(p.cuts(a, b, t) for p in self.partitions)


def parse_network(
    table: Mapping[str, Any],
    fail: Callable[[str, str], Exception],
    *,
    loss: float = 0.0,
    agent_names: Sequence[str] = (),
) -> NetworkSpec:
    """Read the network keys of a `[comm]` ``table``; ``fail(key, message)`` makes the error raised.

    ``loss`` is the already-checked ``comm.loss``; ``agent_names`` the team, when known (partition
    names must be agents; else check them later with :func:`check_partition_names`). Every bad
    value raises ``fail`` naming the key, the value and the expectation.
    """

    def number(key: str, default: float, hi: float | None = None) -> float:
        v = table.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise fail(f"comm.{key}", f"expected a finite number, got {v!r}")
        if v < 0 or (hi is not None and v > hi):
            top = hi if hi is not None else "inf"
            raise fail(f"comm.{key}", f"expected a value in [0, {top}], got {v!r}")
        return float(v)

    transport = table.get("transport", "inprocess")
    if transport not in TRANSPORTS:
        raise fail("comm.transport", f"expected one of {list(TRANSPORTS)}, got {transport!r}")
    latency, jitter = number("latency_ms", 0.0), number("jitter_ms", 0.0)
    raw = table.get("partitions", [])
    if not isinstance(raw, list):
        raise fail("comm.partitions", f"expected a list of [t0, t1, [names...]], got {raw!r}")
    names = set(agent_names)
    parts = []
    for k, p in enumerate(raw):
        key = f"comm.partitions[{k}]"
        ok = (
            isinstance(p, list)
            and len(p) == 3
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in p[:2])
            and isinstance(p[2], list)
            and all(isinstance(n, str) for n in p[2])
        )
        if not ok:
            raise fail(key, f"expected [t0, t1, [names...]] (seconds, seconds, agent names), got {p!r}")
        t0, t1 = float(p[0]), float(p[1])
        if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
            raise fail(key, f"expected 0 <= t0 < t1 (finite seconds), got t0 {p[0]!r}, t1 {p[1]!r}")
        if not p[2]:
            raise fail(key, "no names; expected the names of the agents cut off")
        parts.append(Partition(t0, t1, frozenset(p[2])))
    spec = NetworkSpec(
        transport=transport,
        latency_ms=latency,
        jitter_ms=jitter,
        loss=float(loss),
        bandwidth_kbps=number("bandwidth_kbps", 0.0),
        partitions=tuple(parts),
    )
    if names:
        check_partition_names(spec, agent_names, fail)
    return spec


def check_partition_names(
    spec: NetworkSpec, agent_names: Sequence[str], fail: Callable[[str, str], Exception]
) -> None:
    """Refuse a partition naming someone who is not one of ``agent_names``."""
    for k, p in enumerate(spec.partitions):
        unknown = sorted(p.names - set(agent_names))
        if unknown:
            raise fail(
                f"comm.partitions[{k}]",
                f"unknown agent names {unknown}; expected names of agents {sorted(agent_names)}",
            )


@dataclass
class Traffic:
    """Message counts of one participant: frames it ``sent``; frames to it ``received``, ``lost``."""

    sent: int = 0
    received: int = 0
    lost: int = 0
    cut: int = 0  # of ``lost``: cut by a partition

    def as_dict(self) -> dict[str, int]:
        """For summary.json: ``sent``, ``received``, ``lost`` (partitions included), ``cut``."""
        return {"sent": self.sent, "received": self.received, "lost": self.lost, "cut": self.cut}


class NetworkModel:
    """A :class:`NetworkSpec` with the run's seed: wraps each participant's transport."""

    def __init__(self, spec: NetworkSpec, seed: int) -> None:
        self.spec = spec
        self.seed = int(seed)

    @classmethod
    def from_rng(cls, spec: NetworkSpec, rng: np.random.Generator) -> NetworkModel:
        """Draw the model's seed from the run's Generator (one draw)."""
        return cls(spec, int(rng.integers(2**32)))

    def rng_for(self, name: str) -> np.random.Generator:
        """The Generator of receiving participant ``name`` (same seed and name, same stream)."""
        return np.random.default_rng([self.seed, zlib.crc32(name.encode())])

    def wrap(self, inner: Transport, clock: ManualClock) -> ModelledTransport:
        """``inner`` with this network's behaviour, on ``clock``'s sim time."""
        return ModelledTransport(inner, self.spec, clock, self.rng_for(inner.name))


class ModelledTransport(Transport):
    """A transport whose frames suffer :class:`NetworkSpec` (see the module docstring)."""

    def __init__(
        self, inner: Transport, spec: NetworkSpec, clock: ManualClock, rng: np.random.Generator
    ) -> None:
        self.inner = inner
        self.name = inner.name
        self.spec = spec
        self.clock = clock
        self.rng = rng
        self.traffic = Traffic()
        self._link_free = -math.inf

    def publish(self, key: str, payload: bytes) -> None:
        """Send ``payload`` on ``key`` (see :class:`Transport`)."""
        now = self.clock.now()
        depart = now
        if self.spec.bandwidth_kbps > 0:
            depart = max(now, self._link_free)
        frame = msgpack.packb([self.name, depart, bytes(payload)], use_bin_type=True)
        if self.spec.bandwidth_kbps > 0:
            self._link_free = depart + 8.0 * len(frame) / (1000.0 * self.spec.bandwidth_kbps)
        self.traffic.sent += 1
        if depart > now:
            self.clock.call_at(depart, lambda: self._send(key, frame))
        else:
            self._send(key, frame)

    def _send(self, key: str, frame: bytes) -> None:
        if not getattr(self.inner, "closed", False):
            self.inner.publish(key, frame)

    def subscribe(self, key_expr: str, callback: MessageCallback) -> Handle:
        """Deliver payloads on keys matching ``key_expr`` (see :class:`Transport`)."""

        def on_frame(key: str, frame: bytes) -> None:
            try:
                sender, depart, payload = msgpack.unpackb(frame, raw=False)
            except Exception as exc:
                raise RunError(f"{self.name!r}: frame on {key!r} is not [sender, t, payload]: {exc}") from exc
            if sender == self.name:
                self.clock.call_at(self.clock.now(), lambda: callback(key, payload))
                return
            lost = self.rng.random() < self.spec.loss
            jitter = self.rng.uniform(-1.0, 1.0) * self.spec.jitter_ms
            if self.spec.cut(sender, self.name, float(depart)):
                self.traffic.lost += 1
                self.traffic.cut += 1
                return
            if lost:
                self.traffic.lost += 1
                return
            delay = max(0.0, self.spec.latency_ms + jitter) / 1000.0

            def deliver() -> None:
                self.traffic.received += 1
                callback(key, payload)

            self.clock.call_at(float(depart) + delay, deliver)

        return self.inner.subscribe(key_expr, on_frame)

    def declare_token(self, key: str) -> Handle:
        """Declare liveliness token ``key`` (see :class:`Transport`)."""
        return self.inner.declare_token(key)

    def watch_liveliness(self, key_expr: str, callback: LivelinessCallback) -> Handle:
        """Report tokens matching ``key_expr`` (see :class:`Transport`)."""
        return self.inner.watch_liveliness(key_expr, callback)

    def poll(self) -> int:
        """Run what has arrived on this thread (see :class:`Transport`)."""
        return self.inner.poll()

    def close(self) -> None:
        """Undeclare everything and leave (see :class:`Transport`)."""
        self.inner.close()
