"""Message schemas: one frozen dataclass per message, versioned, msgpack on the wire.

Every message carries ``t`` (sim seconds at which the sender made it) and ``sender`` (the
participant's name: an agent's name, or ``"world"``). On the wire a message is a msgpack map
``{"schema": NAME, "v": VERSION, **fields}``; tuples travel as msgpack arrays and come back as
tuples. :func:`decode` refuses an unknown schema, an unsupported version or a missing or extra
field with a :class:`MessageError` naming them. Positions are metres, angles radians, cells
``(row, col)``; docs/distributed.md lists every schema with its version.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

import msgpack

from models.errors import RunError


class MessageError(RunError):
    """A payload on the wire is not a message this build reads (schema, version or fields)."""


@dataclass(frozen=True)
class Message:
    """Base of every message: sim time ``t`` (s) and the ``sender``'s participant name."""

    SCHEMA: ClassVar[str] = ""
    VERSION: ClassVar[int] = 1

    t: float
    sender: str


@dataclass(frozen=True)
class RobotState(Message):
    """The world's measurement of one robot (world -> its agent), sim time ``t``.

    ``position`` (x, y, z) m, ``quaternion`` (w, x, y, z), ``velocity`` (vx, vy, vz) m/s in the
    world frame, ``angular_velocity`` (wx, wy, wz) rad/s, ``cell`` the grid cell (row, col) under
    it, ``braking`` True once the world brakes it (its agent failed or the run ends). Version 2
    adds ``done``: the names of the tasks the world has credited to this robot so far, in order (it
    came within a task's radius while its agent's route visited it): the robot's own knowledge of
    what it finished.
    """

    SCHEMA: ClassVar[str] = "robot_state"
    VERSION: ClassVar[int] = 2
    robot: str = ""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cell: tuple[int, int] = (0, 0)
    braking: bool = False
    done: tuple[str, ...] = ()


@dataclass(frozen=True)
class LidarScan(Message):
    """One scan of a robot's spinning multi-channel LiDAR (world -> its agent), cast at sim time ``t``.

    ``origin`` (x, y, z) m and ``rotation`` (9 floats, row-major, world-from-sensor) are the sensor's
    pose; beam ``(i, j)`` has elevation ``elevation_deg[i]`` and azimuth ``azimuth_min_deg + j *
    azimuth_step_deg`` (degrees, counter-clockwise from the sensor's x axis). ``ranges``: the
    (channels, columns) ranges in metres, row-major, as little-endian float32 bytes; NaN where a
    beam returned nothing. Version 2 (version 1 was a planar scan with ranges as a list of floats).
    """

    SCHEMA: ClassVar[str] = "lidar_scan"
    VERSION: ClassVar[int] = 2
    robot: str = ""
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    elevation_deg: tuple[float, ...] = ()
    azimuth_min_deg: float = 0.0
    azimuth_step_deg: float = 1.0
    ranges: bytes = b""


@dataclass(frozen=True)
class RouteCommand(Message):
    """An agent's route for its robot (agent -> world): ``waypoints`` (x, y) m in order.

    ``tasks`` names the tasks the route visits, in order; an empty route parks the robot.
    """

    SCHEMA: ClassVar[str] = "route_command"
    robot: str = ""
    waypoints: tuple[tuple[float, float], ...] = ()
    tasks: tuple[str, ...] = ()


@dataclass(frozen=True)
class NextCellCommand(Message):
    """An agent's next grid cell for its robot (agent -> world); ``hold`` keeps it where it is."""

    SCHEMA: ClassVar[str] = "next_cell_command"
    robot: str = ""
    tick: int = 0
    cell: tuple[int, int] = (0, 0)
    hold: bool = False


@dataclass(frozen=True)
class IacaBids(Message):
    """One agent's IACA claims and its view of the winners (agent -> all agents).

    ``version`` counts changes of the sender's own claims (bundle, lock, done); ``seq`` counts
    every publication (heartbeats included), so a receiver keeps the highest ``seq``. ``bundle``
    holds task ids in execution order with the sender's ``bids`` on them (eq. 2.9, as made);
    the first ``locked`` are locked (agreed by every live agent; never released). ``done``: task
    ids the sender completed. ``heard``: agent name -> the latest ``version`` of that agent the
    sender had processed when it made this message (its own included). ``winners``/``winning_bids``:
    the sender's view of the winner of every task id in ascending order ("" and -inf: none).
    Version 2 adds the re-auction the claims belong to: ``epoch`` (0: the first auction; k: the
    k-th re-auction), ``epoch_t`` (sim s it was opened) and ``epoch_by`` (the agent that opened
    it; "" for epoch 0). Claims of an older epoch are stale: receivers ignore them.
    """

    SCHEMA: ClassVar[str] = "iaca_bids"
    VERSION: ClassVar[int] = 2
    version: int = 0
    seq: int = 0
    bundle: tuple[int, ...] = ()
    bids: tuple[float, ...] = ()
    locked: int = 0
    done: tuple[int, ...] = ()
    heard: dict[str, int] = field(default_factory=dict)
    winners: tuple[str, ...] = ()
    winning_bids: tuple[float, ...] = ()
    epoch: int = 0
    epoch_t: float = 0.0
    epoch_by: str = ""


@dataclass(frozen=True)
class CbcaShare(Message):
    """One UGV's CBCA share for ``tick`` (agent -> all agents): where it is and where it goes.

    ``cell`` its cell at ``tick``, ``next_cell`` the move it will make in that tick if it moves
    at all (equal to ``cell``: it stays), ``key`` its priority (larger keeps its move), ``window``
    its next planned cells after ``cell`` (the CBCA shared window).
    """

    SCHEMA: ClassVar[str] = "cbca_share"
    tick: int = 0
    cell: tuple[int, int] = (0, 0)
    next_cell: tuple[int, int] = (0, 0)
    key: tuple[int, ...] = ()
    window: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class Alive(Message):
    """A participant's announcement (on start, then every few seconds): its ``role`` and ``pid``.

    Failure detection does not rest on it (the transport's liveliness tokens do); it tells the
    others (and summary.json) which OS process runs which participant.
    """

    SCHEMA: ClassVar[str] = "alive"
    role: str = "agent"  # agent | world
    pid: int = 0


SCHEMAS: dict[str, type[Message]] = {
    cls.SCHEMA: cls
    for cls in (RobotState, LidarScan, RouteCommand, NextCellCommand, IacaBids, CbcaShare, Alive)
}


def encode(msg: Message) -> bytes:
    """The msgpack bytes of ``msg`` (schema name and version first)."""
    body: dict[str, Any] = {"schema": msg.SCHEMA, "v": msg.VERSION}
    for f in dataclasses.fields(msg):
        body[f.name] = getattr(msg, f.name)
    return msgpack.packb(body, use_bin_type=True)


def decode(payload: bytes) -> Message:
    """The message in ``payload``; :class:`MessageError` for anything this build does not read."""
    try:
        body = msgpack.unpackb(payload, use_list=False, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several types for malformed bytes
        raise MessageError(f"payload of {len(payload)} bytes is not msgpack: {exc}") from None
    if not isinstance(body, dict):
        raise MessageError(f"payload is a msgpack {type(body).__name__}, expected a map")
    name, version = body.pop("schema", None), body.pop("v", None)
    cls = SCHEMAS.get(name) if isinstance(name, str) else None
    if cls is None:
        raise MessageError(f"unknown schema {name!r}; expected one of {sorted(SCHEMAS)}")
    if version != cls.VERSION:
        raise MessageError(f"schema {name!r} version {version!r}, this build reads version {cls.VERSION}")
    names = {f.name for f in dataclasses.fields(cls)}
    if set(body) != names:
        missing, extra = sorted(names - set(body)), sorted(set(body) - names)
        raise MessageError(f"schema {name!r} v{version}: missing fields {missing}, unknown fields {extra}")
    if "heard" in body:
        body["heard"] = dict(body["heard"])
    return cls(**body)
