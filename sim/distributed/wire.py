"""The simulator's own messages in a distributed run: sync acks and run control, over any Transport.

API::

    cp = ControlPlane(transport, run)            # a mission.distributed Transport (Zenoh or loopback)
    cp.put(cp.keys.ack("ugv1"), {"t": 1.2})      # msgpack map, version field added
    cp.on(cp.keys.ack("*"), callback)            # callback(last key chunk, message dict)
    cp.on_alive(callback)                        # callback(participant, alive) for alive/* tokens

The robots' states and commands are the mission floor's messages (mission.distributed.messages
``RobotState``, ``RouteCommand``, ``NextCellCommand``); these are what only the simulation needs:

| key | from -> to | fields (besides ``v``) |
|---|---|---|
| ``mps/<run>/sim/ack/<agent>`` | agent -> world | ``t`` (RobotState handled), ``traffic``, ``consensus`` |
| ``mps/<run>/sim/control`` | world -> agents | ``cmd`` (``stop``) |

Neither passes through the network model: a robot's state and commands travel between the robot
and its own onboard brain, and the sync ack is the simulation's clock, not radio traffic
(docs/distributed.md "Synchronisation").
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgpack

from mission.distributed import keys as mkeys
from models.errors import RunError

WIRE_VERSION = 1
"""Version of the control-plane messages; a message of another version is dropped."""


@dataclass(frozen=True)
class Keys:
    """Key expressions of one run: the simulator's (``mps/<run>/sim/...``) and the shared ones."""

    run: str

    def ack(self, agent: str) -> str:
        """Agent -> world: it has handled the robot state of sim time ``t`` and sent its commands."""
        return f"mps/{self.run}/sim/ack/{agent}"

    def control(self) -> str:
        """World -> every agent: run control (``stop``)."""
        return f"mps/{self.run}/sim/control"

    def alive(self, agent: str) -> str:
        """Liveliness token of a participant (mission.distributed.keys.alive)."""
        return mkeys.alive(self.run, agent)

    def state(self, robot: str) -> str:
        """World -> agent: RobotState (mission.distributed.keys.robot_state)."""
        return mkeys.robot_state(self.run, robot)

    def cmd(self, robot: str) -> str:
        """Agent -> world: RouteCommand / NextCellCommand (mission.distributed.keys.command)."""
        return f"mps/{self.run}/robot/{robot}/cmd" if robot == "*" else mkeys.command(self.run, robot)


def encode(msg: dict[str, Any]) -> bytes:
    """The msgpack bytes of ``msg`` with ``v`` = WIRE_VERSION."""
    return msgpack.packb({**msg, "v": WIRE_VERSION}, use_bin_type=True)


def decode(data: bytes) -> dict[str, Any]:
    """The message in ``data``; RunError for a message of another version or not a map."""
    try:
        msg = msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several types for malformed bytes
        raise RunError(f"control plane: {len(data)} bytes are not msgpack: {exc}") from None
    if not isinstance(msg, dict) or msg.get("v") != WIRE_VERSION:
        got = msg.get("v") if isinstance(msg, dict) else type(msg).__name__
        raise RunError(f"control plane: expected a version-{WIRE_VERSION} message map, got version {got!r}")
    return msg


class ControlPlane:
    """The control-plane messages of one run over a transport (module docstring)."""

    def __init__(self, transport: Any, run: str) -> None:
        self.transport = transport
        self.keys = Keys(run)

    def put(self, key: str, msg: dict[str, Any]) -> None:
        """Publish ``msg`` on ``key``."""
        self.transport.publish(key, encode(msg))

    def on(self, key_expr: str, callback: Callable[[str, dict[str, Any]], None]) -> None:
        """Call ``callback(last key chunk, message)`` for each message on ``key_expr``; bad ones dropped."""

        def on_payload(key: str, payload: bytes) -> None:
            with contextlib.suppress(RunError):
                callback(mkeys.last_chunk(key), decode(payload))

        self.transport.subscribe(key_expr, on_payload)

    def on_alive(self, callback: Callable[[str, bool], None]) -> None:
        """Call ``callback(participant, alive)`` as liveliness tokens appear or vanish."""
        self.transport.watch_liveliness(self.keys.alive("*"), lambda k, a: callback(mkeys.last_chunk(k), a))

    def poll(self) -> int:
        """Run the transport's pending callbacks on this thread."""
        return int(self.transport.poll())
