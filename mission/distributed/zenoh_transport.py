"""The transport over Zenoh (eclipse-zenoh 1.10): peer mode on loopback TCP, no router.

Each participant opens one Zenoh session in ``peer`` mode with multicast scouting off; it listens
on its own loopback endpoint and connects to the run's rendezvous endpoint (the first
participant's, usually the world's), and Zenoh's gossip joins the peers into a mesh. Samples and
liveliness changes arrive on Zenoh's threads; they are queued and handed to the callbacks by
:meth:`ZenohTransport.poll` on the owner's thread, in arrival order. Liveliness tokens are Zenoh
liveliness tokens: a process that dies (SIGKILL included) loses its token when its session's
links close, which every watcher hears as ``(key, False)``.
"""

from __future__ import annotations

import json
import queue
import socket
from collections.abc import Callable, Sequence

import zenoh

from mission.distributed.transport import Handle, LivelinessCallback, MessageCallback, Transport
from models.errors import RunError


def free_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/host:port`` endpoint on a port free right now (for the run's rendezvous)."""
    with socket.socket() as s:
        s.bind((host, 0))
        port = s.getsockname()[1]
    return f"tcp/{host}:{port}"


def peer_config(listen: Sequence[str], connect: Sequence[str]) -> zenoh.Config:
    """Zenoh config of one peer: ``listen`` and ``connect`` endpoints, no multicast scouting."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return cfg


class _ZHandle(Handle):
    def __init__(self, obj, owner: ZenohTransport) -> None:
        self.obj = obj
        self.owner = owner
        self.done = False

    def undeclare(self) -> None:
        if self.done:
            return
        self.done = True
        if not self.owner.closed:
            self.obj.undeclare()


class ZenohTransport(Transport):
    """One participant's Zenoh session (see the module docstring).

    ``listen``: endpoints this peer listens on (default: a free loopback port); ``connect``: the
    rendezvous endpoints (none for the first participant).
    """

    def __init__(
        self,
        name: str,
        *,
        listen: Sequence[str] | None = None,
        connect: Sequence[str] = (),
    ) -> None:
        self.name = name
        self.listen = list(listen) if listen is not None else [free_endpoint()]
        try:
            self.session = zenoh.open(peer_config(self.listen, connect))
        except zenoh.ZError as exc:
            raise RunError(f"zenoh session of {name!r} did not open on {self.listen}: {exc}") from None
        self._inbox: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._handles: list[_ZHandle] = []
        self.closed = False

    @property
    def endpoint(self) -> str:
        """The first endpoint this peer listens on (what later participants connect to)."""
        return self.listen[0]

    def _live(self) -> None:
        if self.closed:
            raise RunError(f"transport of {self.name!r} is closed")

    def publish(self, key: str, payload: bytes) -> None:
        """Send ``payload`` on ``key`` (see :class:`Transport`)."""
        self._live()
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publishers[key] = self.session.declare_publisher(key)
        pub.put(bytes(payload))

    def subscribe(self, key_expr: str, callback: MessageCallback) -> Handle:
        """Deliver payloads on keys matching ``key_expr`` (see :class:`Transport`)."""
        self._live()

        def on_sample(sample: zenoh.Sample) -> None:
            key, data = str(sample.key_expr), sample.payload.to_bytes()
            self._inbox.put(lambda: callback(key, data))

        h = _ZHandle(self.session.declare_subscriber(key_expr, on_sample), self)
        self._handles.append(h)
        return h

    def declare_token(self, key: str) -> Handle:
        """Declare liveliness token ``key`` (see :class:`Transport`)."""
        self._live()
        h = _ZHandle(self.session.liveliness().declare_token(key), self)
        self._handles.append(h)
        return h

    def watch_liveliness(self, key_expr: str, callback: LivelinessCallback) -> Handle:
        """Report tokens matching ``key_expr`` (see :class:`Transport`)."""
        self._live()

        def on_sample(sample: zenoh.Sample) -> None:
            key, alive = str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
            self._inbox.put(lambda: callback(key, alive))

        sub = self.session.liveliness().declare_subscriber(key_expr, on_sample, history=True)
        h = _ZHandle(sub, self)
        self._handles.append(h)
        return h

    def poll(self) -> int:
        """Run what has arrived on this thread (see :class:`Transport`)."""
        ran = 0
        while True:
            try:
                fn = self._inbox.get_nowait()
            except queue.Empty:
                return ran
            if not self.closed:
                fn()
                ran += 1

    def close(self) -> None:
        """Undeclare everything and leave (see :class:`Transport`)."""
        if self.closed:
            return
        for h in self._handles:
            h.undeclare()
        for pub in self._publishers.values():
            pub.undeclare()
        self.closed = True
        self.session.close()
