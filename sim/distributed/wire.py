"""The world <-> agent control plane of a distributed run: Zenoh sessions, key expressions, codec.

API::

    bus = Bus.open(run_id, listen=port)                   # the world: listens on tcp/127.0.0.1:port
    bus = Bus.open(run_id, connect=port)                  # an agent process: connects to the world
    cp = ControlPlane(bus, run_id)                        # dict messages over any transport
    cp.put(cp.keys.state("ugv1"), {"t": 1.2, ...})        # msgpack, version field added
    cp.on(cp.keys.ack("*"), callback)                     # callback(last key chunk, message dict)
    bus.declare_token(cp.keys.alive("ugv1"))              # liveliness token (gone with the process)
    cp.on_alive(callback)                                 # callback(agent, alive: bool)
    bus.close()

Every process is a Zenoh *peer* on loopback: multicast scouting is off (no network beyond
127.0.0.1), the world listens on one TCP port and every agent connects to it; the peers find each
other through it (gossip scouting) and exchange messages directly. Key expressions live under
``mps/<run_id>/`` so concurrent runs never hear each other.

This plane is the simulator's, not the radio's: a robot's state and its commands travel between
the robot and its own onboard brain, and the clock is the simulation's, so the network model
(latency, loss, partitions) applies to the agents' messages to each other and not here
(docs/distributed.md "Synchronisation").
"""

from __future__ import annotations

import contextlib
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgpack

from models.errors import RunError

WIRE_VERSION = 1
"""Version of the control-plane schemas (docs/distributed.md); a message of another version is refused."""


@dataclass(frozen=True)
class Keys:
    """Key expressions of one run (``mps/<run_id>/...``)."""

    run_id: str

    def _k(self, *parts: str) -> str:
        return "/".join(("mps", self.run_id, *parts))

    def state(self, agent: str) -> str:
        """World -> agent: its robot's state at a sync point (docs/distributed.md "state")."""
        return self._k("state", agent)

    def cmd(self, agent: str) -> str:
        """Agent -> world: its robot's command (route or brake) and bundle."""
        return self._k("cmd", agent)

    def ack(self, agent: str) -> str:
        """Agent -> world: it has handled the state of sync point k and sent its commands."""
        return self._k("ack", agent)

    def event(self, agent: str) -> str:
        """Agent -> world: task done, allocation, consensus report (logged, counted in the summary)."""
        return self._k("event", agent)

    def alive(self, agent: str) -> str:
        """Liveliness token of an agent process."""
        return self._k("alive", agent)

    def control(self) -> str:
        """World -> every agent: start / stop of the run."""
        return self._k("control")


def encode(msg: dict[str, Any]) -> bytes:
    """The msgpack bytes of ``msg`` with ``v`` = WIRE_VERSION."""
    return msgpack.packb({**msg, "v": WIRE_VERSION}, use_bin_type=True)


def decode(data: bytes) -> dict[str, Any]:
    """The message in ``data``; RunError for a message of another version or not a map."""
    msg = msgpack.unpackb(data, raw=False, strict_map_key=False)
    if not isinstance(msg, dict) or msg.get("v") != WIRE_VERSION:
        got = msg.get("v") if isinstance(msg, dict) else type(msg).__name__
        raise RunError(f"control plane: expected a version-{WIRE_VERSION} message map, got version {got!r}")
    return msg


def zenoh_config(listen: int | None = None, connect: int | None = None) -> Any:
    """A Zenoh peer configuration on 127.0.0.1 only (listen and/or connect ports, no multicast)."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    listen_ep = [f"tcp/127.0.0.1:{listen}"] if listen is not None else ["tcp/127.0.0.1:0"]
    conf.insert_json5("listen/endpoints", json.dumps(listen_ep))
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{connect}"]))
    return conf


class Bus:
    """One process's Zenoh session (module docstring); the Transport methods of mission.distributed.

    ``publish(key, bytes)``, ``subscribe(expr, callback(key, bytes))``, ``declare_token(key)``,
    ``watch_liveliness(expr, callback(key, alive))``, ``poll()`` and ``close()``: callbacks run on
    Zenoh's threads, so ``poll`` has nothing to run.
    """

    def __init__(self, session: Any, keys: Keys) -> None:
        self.session = session
        self.keys = keys
        self._pubs: dict[str, Any] = {}
        self._decl: list[Any] = []
        self._lock = threading.Lock()
        self.closed = False

    @classmethod
    def open(cls, run_id: str, *, listen: int | None = None, connect: int | None = None) -> Bus:
        """Open a peer session (see :func:`zenoh_config`); RunError when Zenoh cannot open it."""
        import zenoh

        try:
            session = zenoh.open(zenoh_config(listen, connect))
        except zenoh.ZError as exc:
            raise RunError(f"zenoh: cannot open a peer session on 127.0.0.1 ({exc})") from exc
        return cls(session, Keys(run_id))

    def publish(self, key: str, payload: bytes) -> None:
        """Publish ``payload`` on ``key``; a declared publisher is kept per key."""
        with self._lock:
            pub = self._pubs.get(key)
            if pub is None:
                pub = self._pubs[key] = self.session.declare_publisher(key)
        pub.put(payload)

    def subscribe(self, key_expr: str, callback: Callable[[str, bytes], None]) -> Any:
        """Call ``callback(key, payload)`` for each sample on a key matching ``key_expr``."""

        def on_sample(sample: Any) -> None:
            callback(str(sample.key_expr), bytes(sample.payload.to_bytes()))

        sub = self.session.declare_subscriber(key_expr, on_sample)
        self._decl.append(sub)
        return sub

    def declare_token(self, key: str) -> Any:
        """Declare a liveliness token on ``key`` for the session's lifetime."""
        tok = self.session.liveliness().declare_token(key)
        self._decl.append(tok)
        return tok

    def watch_liveliness(self, key_expr: str, callback: Callable[[str, bool], None]) -> Any:
        """Call ``callback(key, alive)`` for tokens matching ``key_expr``: those alive, then changes."""
        import zenoh

        def on_sample(sample: Any) -> None:
            callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(key_expr, on_sample, history=True)
        self._decl.append(sub)
        return sub

    def poll(self) -> int:
        """Callbacks run on Zenoh's threads: nothing to run here."""
        return 0

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        if self.closed:
            return
        self.closed = True
        for obj in [*self._decl, *self._pubs.values()]:
            with contextlib.suppress(Exception):
                obj.undeclare()
        with contextlib.suppress(Exception):
            self.session.close()


def last_chunk(key: str) -> str:
    """The last ``/`` chunk of a key (the agent's name in ``state/<agent>``, ``alive/<agent>``...)."""
    return key.rsplit("/", 1)[-1]


class ControlPlane:
    """The control-plane messages of one run over a transport: dict in, msgpack out (module docstring)."""

    def __init__(self, transport: Any, run_id: str) -> None:
        self.transport = transport
        self.keys = Keys(run_id)

    def put(self, key: str, msg: dict[str, Any]) -> None:
        """Publish ``msg`` on ``key``."""
        self.transport.publish(key, encode(msg))

    def on(self, key_expr: str, callback: Callable[[str, dict[str, Any]], None]) -> None:
        """Call ``callback(last key chunk, message)`` for each message on ``key_expr``; bad ones dropped."""

        def on_payload(key: str, payload: bytes) -> None:
            with contextlib.suppress(RunError):
                callback(last_chunk(key), decode(payload))

        self.transport.subscribe(key_expr, on_payload)

    def on_alive(self, callback: Callable[[str, bool], None]) -> None:
        """Call ``callback(agent, alive)`` as agents' liveliness tokens appear or vanish."""
        self.transport.watch_liveliness(self.keys.alive("*"), lambda k, a: callback(last_chunk(k), a))

    def poll(self) -> int:
        """Run the transport's pending callbacks on this thread."""
        return int(self.transport.poll())
