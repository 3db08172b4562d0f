"""Foxglove message pieces for the run log: sim time stamps, vectors, colours, and our topics' look.

The colours and sizes of tasks and robots (documented in docs/outputs.md), the world frame and the
JSON schema of /imu/<agent> live here with the small builders (:func:`stamp`, :func:`vec3`,
:func:`point3`, :func:`quat`, :func:`color_msg`) that turn floats into foxglove messages; the
MCAP writer itself is :class:`sim.recorder.Recorder`.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from models.errors import RunError

Vector = Sequence[float] | np.ndarray
"""A small float vector (a position, a quaternion) as a sequence or an array."""

#: Foxglove colours (r, g, b, a in 0..1) of task kinds and states; documented in docs/outputs.md.
KIND_COLOURS: dict[str, tuple[float, float, float]] = {
    "uav": (0.20, 0.55, 1.00),
    "ugv": (1.00, 0.55, 0.10),
    "any": (0.70, 0.30, 0.90),
}
STATE_ALPHA: dict[str, float] = {"pending": 0.35, "assigned": 0.8, "done": 0.9, "failed": 0.6}
DONE_COLOUR = (0.15, 0.85, 0.25)
FAILED_COLOUR = (0.45, 0.45, 0.45)
ROBOT_COLOURS: dict[str, tuple[float, float, float]] = {
    "ugv": (0.95, 0.75, 0.10),
    "uav": (0.10, 0.80, 0.95),
}
#: Box drawn at each robot's frame on /robots (metres: length, width, height).
ROBOT_BOX_M: dict[str, tuple[float, float, float]] = {
    "ugv": (0.51, 0.43, 0.25),
    "uav": (0.6, 0.6, 0.12),
}

WORLD_FRAME = "world"
#: JSON schema of /imu/<agent>. Foxglove has no IMU schema; the field names follow ROS
#: sensor_msgs/Imu so Foxglove's Plot panel reads them (``/imu/ugv1.linear_acceleration.z``) and
#: ROS users recognise them.
IMU_SCHEMA: dict[str, Any] = {
    "title": "mps.Imu",
    "type": "object",
    "description": "Body-frame IMU sample: accelerometer (m/s^2, gravity included), gyro (rad/s), "
    "orientation of the body in the world frame (unit quaternion).",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "frame_id": {"type": "string"},
        "linear_acceleration": {"$ref": "#/$defs/vector3"},
        "angular_velocity": {"$ref": "#/$defs/vector3"},
        "orientation": {
            "type": "object",
            "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")},
        },
    },
    "$defs": {
        "vector3": {
            "type": "object",
            "properties": {k: {"type": "number"} for k in ("x", "y", "z")},
        }
    },
}


@dataclass(frozen=True)
class TaskState:
    """A task marker on /tasks: position in metres (z = ground height), state for the colour.

    ``state`` is one of ``pending``, ``assigned``, ``done``, ``failed``; ``agent`` the assignee, if
    any.
    """

    name: str
    kind: str
    x: float
    y: float
    z: float
    radius: float
    state: str = "pending"
    agent: str | None = None


def encode_jpeg(rgb: np.ndarray, quality: int = 80) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def sim_ns(t_s: float) -> int:
    """Convert sim seconds to integer nanoseconds (the MCAP log time); refuse negative or NaN."""
    if not (t_s >= 0.0):
        raise RunError(f"sim time must be a finite number of seconds >= 0, got {t_s!r}")
    return round(t_s * 1e9)


def stamp(t_s: float) -> Any:
    """A foxglove Timestamp of sim time ``t_s`` seconds."""
    from foxglove.messages import Timestamp

    ns = sim_ns(t_s)
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def vec3(v: Vector) -> Any:
    """A foxglove Vector3 of (x, y, z)."""
    from foxglove.messages import Vector3

    x, y, z = (float(a) for a in v)
    return Vector3(x=x, y=y, z=z)


def point3(v: Vector) -> Any:
    """A foxglove Point3 of (x, y, z) metres."""
    from foxglove.messages import Point3

    x, y, z = (float(a) for a in v)
    return Point3(x=x, y=y, z=z)


def quat(wxyz: Vector) -> Any:
    """A foxglove Quaternion of a (w, x, y, z) unit quaternion."""
    from foxglove.messages import Quaternion

    w, x, y, z = (float(a) for a in wxyz)
    return Quaternion(x=x, y=y, z=z, w=w)


def color_msg(rgb: Sequence[float], a: float) -> Any:
    """A foxglove Color of (r, g, b) and alpha ``a``, all in 0..1."""
    from foxglove.messages import Color

    r, g, b = (float(c) for c in rgb[:3])
    return Color(r=r, g=g, b=b, a=float(a))


def label_msg(xyz: Vector, font_size: float, rgb: Sequence[float], text: str) -> Any:
    """A foxglove TextPrimitive: an opaque billboard label at ``xyz`` (metres, in its entity's frame)."""
    from foxglove.messages import Pose, TextPrimitive

    return TextPrimitive(
        pose=Pose(position=vec3(xyz), orientation=quat((1, 0, 0, 0))),
        billboard=True,
        font_size=font_size,
        scale_invariant=True,
        color=color_msg(rgb, 1.0),
        text=text,
    )
