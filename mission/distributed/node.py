"""A participant: one brain bound to one transport and one sim clock.

A :class:`Brain` never touches a transport: it receives decoded messages and liveliness changes,
is woken every ``period_s`` of sim time, and returns the messages it wants sent as
``(key, message)`` pairs (its :data:`Outbox`). :class:`Node` does the plumbing: it declares the
brain's liveliness token, watches the others', subscribes to the brain's key expressions, decodes
what arrives, encodes and publishes what the brain returns, and schedules the wake-ups on the
clock. The same brain and node run over the loopback (one process) and Zenoh (one process each).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from mission.distributed import keys
from mission.distributed.clock import ManualClock
from mission.distributed.messages import Message, decode, encode
from mission.distributed.transport import Handle, Transport

Outbox = list[tuple[str, Message]]
"""Messages a brain wants sent: (concrete key, message)."""


class Brain(Protocol):
    """What a :class:`Node` drives (an IACA agent, a CBCA agent, the world's bookkeeping...)."""

    name: str
    period_s: float

    def subscriptions(self) -> Sequence[str]:
        """Key expressions whose messages the brain reads."""
        ...

    def start(self, now: float) -> Outbox:
        """First messages, at sim time ``now`` s."""
        ...

    def on_message(self, msg: Message, now: float) -> Outbox:
        """React to ``msg`` arriving at sim time ``now`` s."""
        ...

    def on_peer(self, name: str, alive: bool, now: float) -> Outbox:
        """React to participant ``name``'s liveliness token appearing (True) or going (False)."""
        ...

    def wake(self, now: float) -> Outbox:
        """Periodic wake-up every ``period_s`` (heartbeats, timers)."""
        ...


class Node:
    """Runs ``brain`` as participant ``brain.name`` of run ``run`` over ``transport`` on ``clock``."""

    def __init__(self, brain: Brain, transport: Transport, clock: ManualClock, *, run: str) -> None:
        self.brain = brain
        self.transport = transport
        self.clock = clock
        self.run = run
        self._handles: list[Handle] = []
        self.stopped = False
        self.received = 0
        self.sent = 0

    def start(self) -> None:
        """Declare the token, watch the others, subscribe, send the brain's first messages."""
        t = self.transport
        self._handles.append(t.watch_liveliness(keys.alive(self.run, "*"), self._on_token))
        for expr in self.brain.subscriptions():
            self._handles.append(t.subscribe(expr, self._on_payload))
        self._handles.append(t.declare_token(keys.alive(self.run, self.brain.name)))
        self._send(self.brain.start(self.clock.now()))
        self._schedule_wake()

    def _schedule_wake(self) -> None:
        if self.brain.period_s > 0:
            self.clock.call_at(self.clock.now() + self.brain.period_s, self._wake)

    def _wake(self) -> None:
        if self.stopped:
            return
        self._send(self.brain.wake(self.clock.now()))
        self._schedule_wake()

    def _on_payload(self, key: str, payload: bytes) -> None:
        if self.stopped:
            return
        self.received += 1
        self._send(self.brain.on_message(decode(payload), self.clock.now()))

    def _on_token(self, key: str, alive: bool) -> None:
        if self.stopped:
            return
        name = keys.last_chunk(key)
        if name != self.brain.name:
            self._send(self.brain.on_peer(name, alive, self.clock.now()))

    def send(self, out: Outbox) -> None:
        """Publish ``out`` (messages a brain returned outside a callback, e.g. a task done)."""
        self._send(out)

    def _send(self, out: Outbox) -> None:
        if self.stopped:
            return
        for key, msg in out:
            self.transport.publish(key, encode(msg))
            self.sent += 1

    def stop(self) -> None:
        """Stop the brain and close the transport (its token goes: the others see a failure)."""
        if self.stopped:
            return
        self.stopped = True
        self.transport.close()
