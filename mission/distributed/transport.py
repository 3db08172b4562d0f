"""The transport interface every participant talks through, and its in-process loopback.

A :class:`Transport` belongs to one participant (``name``). It publishes bytes on a key,
delivers the bytes published on keys matching a subscription's key expression (its own
publications included, as Zenoh does), and carries liveliness: a participant declares a token;
a watcher hears ``(key, True)`` when a matching token appears and ``(key, False)`` when it
goes (undeclared, its transport closed, or its process died). Callbacks run on the caller's
thread: inside :meth:`Transport.poll` for transports with threads of their own (Zenoh), inside
the clock's advance for the loopback. :class:`LoopbackBus` is the in-process network: every
delivery is a callback scheduled on one :class:`~mission.distributed.clock.ManualClock` at the
sim time of publication, so a loopback run is deterministic. Latency, loss and partitions are
not here: :class:`mission.distributed.network.ModelledTransport` wraps either transport.
"""

from __future__ import annotations

import functools
import itertools
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

from mission.distributed import keys
from mission.distributed.clock import ManualClock
from models.errors import RunError

MessageCallback = Callable[[str, bytes], None]
"""Called with (concrete key, payload bytes)."""
LivelinessCallback = Callable[[str, bool], None]
"""Called with (token key, alive)."""


class Handle(ABC):
    """A declared subscription, liveliness watcher or token; :meth:`undeclare` ends it."""

    @abstractmethod
    def undeclare(self) -> None:
        """Stop it (idempotent)."""


class Transport(ABC):
    """One participant's access to the network (see the module docstring)."""

    name: str

    @abstractmethod
    def publish(self, key: str, payload: bytes) -> None:
        """Send ``payload`` on the concrete ``key``."""

    @abstractmethod
    def subscribe(self, key_expr: str, callback: MessageCallback) -> Handle:
        """Deliver every payload published on a key matching ``key_expr`` to ``callback``."""

    @abstractmethod
    def declare_token(self, key: str) -> Handle:
        """Declare the liveliness token ``key``; it lives until undeclared or the transport closes."""

    @abstractmethod
    def watch_liveliness(self, key_expr: str, callback: LivelinessCallback) -> Handle:
        """Report tokens matching ``key_expr``: those alive now, then every appearance and loss."""

    def poll(self) -> int:
        """Run the callbacks of what has arrived so far on this thread; how many ran."""
        return 0

    @abstractmethod
    def close(self) -> None:
        """Undeclare everything and leave the network (idempotent)."""


@dataclass
class _LoopHandle(Handle):
    table: dict
    ident: int
    on_undeclare: Callable[[], None] | None = None
    done: bool = field(default=False)

    def undeclare(self) -> None:
        if self.done:
            return
        self.done = True
        self.table.pop(self.ident, None)
        if self.on_undeclare is not None:
            self.on_undeclare()


class LoopbackBus:
    """The in-process network of a run: participants' loopback transports share it and its clock."""

    def __init__(self, clock: ManualClock | None = None) -> None:
        self.clock = clock if clock is not None else ManualClock()
        self._subs: dict[int, tuple[str, str, MessageCallback]] = {}  # id -> (owner, expr, cb)
        self._watchers: dict[int, tuple[str, str, LivelinessCallback]] = {}
        self._tokens: dict[int, tuple[str, str]] = {}  # id -> (owner, key)
        self._ids = itertools.count()
        self.published = 0

    def transport(self, name: str) -> LoopbackTransport:
        """A new participant ``name`` on this bus."""
        return LoopbackTransport(self, name)

    def tokens(self) -> list[str]:
        """Keys of the liveliness tokens alive now."""
        return sorted(k for _, k in self._tokens.values())

    def _publish(self, key: str, payload: bytes) -> None:
        self.published += 1
        now = self.clock.now()
        for ident, (_, expr, cb) in sorted(self._subs.items()):
            if keys.matches(expr, key):
                self.clock.call_at(now, self._guarded(self._subs, ident, functools.partial(cb, key, payload)))

    @staticmethod
    def _guarded(table: dict, ident: int, fn: Callable[[], None]) -> Callable[[], None]:
        def run() -> None:
            if ident in table:  # undeclared before delivery: dropped, as a closed session would
                fn()

        return run

    def _liveliness(self, key: str, alive: bool) -> None:
        now = self.clock.now()
        for ident, (_, expr, cb) in sorted(self._watchers.items()):
            if keys.matches(expr, key):
                self.clock.call_at(
                    now, self._guarded(self._watchers, ident, functools.partial(cb, key, alive))
                )


class LoopbackTransport(Transport):
    """A participant on a :class:`LoopbackBus`; deliveries are clock callbacks at publication time."""

    def __init__(self, bus: LoopbackBus, name: str) -> None:
        self.bus = bus
        self.name = name
        self._handles: list[Handle] = []
        self.closed = False

    def _live(self) -> None:
        if self.closed:
            raise RunError(f"transport of {self.name!r} is closed")

    def publish(self, key: str, payload: bytes) -> None:
        """Send ``payload`` on ``key`` (see :class:`Transport`)."""
        self._live()
        self.bus._publish(key, bytes(payload))

    def subscribe(self, key_expr: str, callback: MessageCallback) -> Handle:
        """Deliver payloads on keys matching ``key_expr`` (see :class:`Transport`)."""
        self._live()
        ident = next(self.bus._ids)
        self.bus._subs[ident] = (self.name, key_expr, callback)
        h = _LoopHandle(self.bus._subs, ident)
        self._handles.append(h)
        return h

    def declare_token(self, key: str) -> Handle:
        """Declare liveliness token ``key`` (see :class:`Transport`)."""
        self._live()
        ident = next(self.bus._ids)
        self.bus._tokens[ident] = (self.name, key)
        self.bus._liveliness(key, True)
        h = _LoopHandle(self.bus._tokens, ident, lambda: self.bus._liveliness(key, False))
        self._handles.append(h)
        return h

    def watch_liveliness(self, key_expr: str, callback: LivelinessCallback) -> Handle:
        """Report tokens matching ``key_expr`` (see :class:`Transport`)."""
        self._live()
        ident = next(self.bus._ids)
        self.bus._watchers[ident] = (self.name, key_expr, callback)
        now = self.bus.clock.now()
        for key in self.bus.tokens():
            if keys.matches(key_expr, key):
                self.bus.clock.call_at(
                    now, self.bus._guarded(self.bus._watchers, ident, functools.partial(callback, key, True))
                )
        h = _LoopHandle(self.bus._watchers, ident)
        self._handles.append(h)
        return h

    def close(self) -> None:
        """Undeclare everything and leave (see :class:`Transport`)."""
        if self.closed:
            return
        # tokens last, so that the others hear of the loss after this participant stopped listening
        tokens = self.bus._tokens
        for h in sorted(self._handles, key=lambda h: isinstance(h, _LoopHandle) and h.table is tokens):
            h.undeclare()
        self.closed = True
