"""Key expressions of a run (Zenoh syntax; the loopback transport matches them the same way).

Every key starts with ``mps/<run>/`` so that two runs on one host never hear each other. A key is
``/``-separated chunks; in a subscription ``*`` matches exactly one chunk and ``**`` any number of
chunks (zero included), as in Zenoh; every key function takes ``"*"`` for a name.
docs/distributed.md lists every key and its message.
"""

from __future__ import annotations

import re

from models.errors import InputError

_CHUNK = re.compile(r"[A-Za-z0-9_.\-]+")

#: participant name of the physics world
WORLD = "world"


def _check(part: str, what: str) -> str:
    if part != "*" and not _CHUNK.fullmatch(part):  # "*": a subscription to every name
        raise InputError(
            f"{what} {part!r} must be letters, digits, '_', '.' or '-' (one key chunk)", field=what
        )
    return part


def _robot(run: str, robot: str, leaf: str) -> str:
    return f"mps/{_check(run, 'run')}/robot/{_check(robot, 'robot')}/{leaf}"


def _named(run: str, topic: str, name: str) -> str:
    return f"mps/{_check(run, 'run')}/{topic}/{_check(name, topic)}"


def robot_state(run: str, robot: str) -> str:
    """World -> agent: :class:`~mission.distributed.messages.RobotState` of ``robot``."""
    return _robot(run, robot, "state")


def lidar(run: str, robot: str) -> str:
    """World -> agent: :class:`~mission.distributed.messages.LidarScan` of ``robot``."""
    return _robot(run, robot, "lidar")


def command(run: str, robot: str) -> str:
    """Agent -> world: route and next-cell commands for ``robot``."""
    return _robot(run, robot, "cmd")


def iaca(run: str, agent: str) -> str:
    """Agent -> agents: :class:`~mission.distributed.messages.IacaBids` of ``agent``."""
    return _named(run, "iaca", agent)


def cbca(run: str, agent: str) -> str:
    """Agent -> agents: :class:`~mission.distributed.messages.CbcaShare` of ``agent``."""
    return _named(run, "cbca", agent)


def announce(run: str, participant: str) -> str:
    """Any -> all: :class:`~mission.distributed.messages.Alive` of ``participant``."""
    return _named(run, "announce", participant)


def alive(run: str, participant: str) -> str:
    """The liveliness token of ``participant`` (``*`` to watch them all)."""
    return _named(run, "alive", participant)


def last_chunk(key: str) -> str:
    """The last chunk of ``key`` (a participant name for ``iaca``, ``cbca``, ``alive`` keys)."""
    return key.rsplit("/", 1)[-1]


def matches(key_expr: str, key: str) -> bool:
    """Tell whether the concrete ``key`` matches ``key_expr`` (``*``: one chunk, ``**``: any)."""
    return _match(key_expr.split("/"), key.split("/"))


def _match(pat: list[str], parts: list[str]) -> bool:
    if not pat:
        return not parts
    head = pat[0]
    if head == "**":
        return any(_match(pat[1:], parts[k:]) for k in range(len(parts) + 1))
    if not parts:
        return False
    return (head == "*" or head == parts[0]) and _match(pat[1:], parts[1:])
