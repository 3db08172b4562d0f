"""MCAP run log in the standard Foxglove schemas, on sim time; survives SIGKILL to its last chunk.

API::

    with Recorder(path, config=RecorderConfig()) as rec:
        rec.log_robots(0.0, {"ugv1": "ugv", "uav1": "uav"})      # /robots: a box per robot frame
        rec.log_terrain(0.0, terrain)                             # /terrain: triangle list
        rec.log_tasks(t, [TaskState(...), ...])                   # /tasks: discs + labels
        rec.log_path(t, "ugv1", points_xyz, planned=True)         # /paths/ugv1 (or /trails/ugv1)
        rec.log_transforms(t, {"ugv1": (pos, quat_wxyz)})         # /tf: world -> robot name
        rec.log_imu(t, "ugv1", accel, gyro, quat_wxyz)            # /imu/ugv1 (JSON schema mps.Imu)
        rec.log_image(t, "overview", rgb)                         # /camera/overview (JPEG)
        rec.log(t, "reached waypoint 3", level="info")            # /log
        rec.log_point_cloud(t, "ugv1", scan)                      # /lidar/ugv1: PointCloud (sim.lidar.Scan)
        rec.log_message("/lidar/ugv1", t, foxglove.messages.PointCloud(...))  # any Foxglove type
        rec.log_json("/allocation", t, {...}, schema={...})       # any JSON-schema channel

With ``live=sim.live.LiveServer(...)`` every message also goes to a Foxglove WebSocket server while
the run goes on (``mps run --live``), same topics and schemas; the file is written as without it.

Every timestamp argument ``t`` is sim time in seconds; it becomes both the message's own
``timestamp`` field and the MCAP log time, in integer nanoseconds. Channels are created on first
use, so a run only lists the channels it wrote (docs/outputs.md lists them all).

Durability: the foxglove-sdk writer streams each chunk into the file and patches its length when the
chunk closes, so a SIGKILL loses only the open chunk. The chunk size is small (``chunk_size``) and
the writer is also flushed every ``flush_every_s`` of sim time; a killed run therefore keeps a file
that a linear MCAP reader (``mcap.reader.NonSeekingReader``, or
:func:`sim.mcap_inspect.read_messages`) reads up to its last finished chunk. Leaving the ``with``
block for any reason (KeyboardInterrupt included) finalises the file with its summary section;
:func:`sim.progress.sigterm_as_interrupt` turns SIGTERM into that path.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import InputError, RunError
from sim.foxglove_msgs import (
    DONE_COLOUR,
    FAILED_COLOUR,
    IMU_SCHEMA,
    KIND_COLOURS,
    ROBOT_BOX_M,
    ROBOT_COLOURS,
    STATE_ALPHA,
    WORLD_FRAME,
    TaskState,
    Vector,
    color_msg,
    encode_jpeg,
    label_msg,
    point3,
    quat,
    sim_ns,
    stamp,
    vec3,
)

LOG_LEVELS = ("debug", "info", "warning", "error", "fatal")


@dataclass(frozen=True)
class RecorderConfig:
    """Settings of the MCAP writer.

    Attributes:
        chunk_size: target uncompressed bytes per chunk; a SIGKILL loses at most the open chunk.
        flush_every_s: sim seconds between forced chunk flushes (bounds the loss on SIGKILL).
        compression: ``"zstd"``, ``"lz4"`` or ``None``.
        jpeg_quality: 1..95, quality of /camera images.
        terrain_max_vertices: the terrain mesh is strided until it has at most this many vertices.

    """

    chunk_size: int = 256 * 1024
    flush_every_s: float = 1.0
    compression: str | None = "zstd"
    jpeg_quality: int = 80
    terrain_max_vertices: int = 160_000

    def __post_init__(self) -> None:
        if self.chunk_size < 1024:
            raise InputError(f"expected >= 1024 bytes, got {self.chunk_size!r}", field="chunk_size")
        if not self.flush_every_s > 0:
            raise InputError(f"expected > 0 s, got {self.flush_every_s!r}", field="flush_every_s")
        if self.compression not in (None, "zstd", "lz4"):
            raise InputError(f"expected 'zstd', 'lz4' or None, got {self.compression!r}", field="compression")
        if not 1 <= self.jpeg_quality <= 95:
            raise InputError(f"expected 1..95, got {self.jpeg_quality!r}", field="jpeg_quality")


class Recorder:
    """One MCAP file per run; a context manager that finalises the file on exit (module docs)."""

    def __init__(
        self,
        path: str | Path,
        *,
        config: RecorderConfig | None = None,
        overwrite: bool = True,
        live: Any = None,
    ) -> None:
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self.path = Path(path)
        self.config = config or RecorderConfig()
        comp = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, None: None}
        options = MCAPWriteOptions(
            compression=comp[self.config.compression],
            profile="",
            chunk_size=self.config.chunk_size,
            compression_threads=0,  # deterministic bytes, no extra threads on a shared machine
        )
        if self.path.exists() and not overwrite:
            raise InputError("output file exists (pass overwrite=True to replace it)", path=str(path))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._ctx = foxglove.Context()
        try:
            self._writer = foxglove.open_mcap(
                self.path, allow_overwrite=True, context=self._ctx, writer_options=options
            )
        except OSError as exc:
            raise InputError(f"cannot open the MCAP file for writing ({exc})", path=str(path)) from None
        self._channels: dict[str, Any] = {}
        self._live = live  # sim.live.LiveServer: every message is teed to it; closed with the file
        self._last_flush_s = 0.0
        self.closed = False
        self.message_count = 0

    # -- lifecycle
    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def close(self) -> None:
        """Finalise the file (summary, statistics, footer). Safe to call twice."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.close()
            for ch in self._channels.values():
                ch.close()
        finally:
            if self._live is not None:
                self._live.close()

    def flush(self) -> None:
        """Close the open chunk and push it to the file now."""
        if not self.closed:
            self._writer.flush()

    def write_metadata(self, name: str, metadata: Mapping[str, Any]) -> None:
        """Write an MCAP metadata record (values become strings; dicts and lists JSON)."""
        flat = {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in metadata.items()}
        self._writer.write_metadata(name, flat)

    # -- generic
    @staticmethod
    def _typed_maker(topic: str, message: Any) -> Any:
        """A function of a foxglove Context making the typed channel of ``message`` on ``topic``."""
        import foxglove.channels as fc

        cls = getattr(fc, f"{type(message).__name__}Channel", None)
        if cls is None:
            raise RunError(f"{topic}: no Foxglove channel type for {type(message).__name__}")
        return lambda ctx: cls(topic, context=ctx)

    def _typed_channel(self, topic: str, message: Any) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            ch = self._channels[topic] = self._typed_maker(topic, message)(self._ctx)
        return ch

    def _tick(self, t_s: float) -> int:
        if self.closed:
            raise RunError(f"{self.path}: the recorder is closed")
        ns = sim_ns(t_s)
        self.message_count += 1
        if t_s - self._last_flush_s >= self.config.flush_every_s:
            self._last_flush_s = t_s
            self._writer.flush()
        return ns

    def log_message(self, topic: str, t_s: float, message: Any) -> None:
        """Log any ``foxglove.messages`` object on ``topic`` (channel typed by its class)."""
        ns = self._tick(t_s)
        self._typed_channel(topic, message).log(message, log_time=ns)
        if self._live is not None:
            self._live.log(topic, self._typed_maker(topic, message), message, ns)

    def log_json(self, topic: str, t_s: float, payload: Mapping[str, Any], schema: Mapping[str, Any]) -> None:
        """Log a JSON message on a JSON-schema channel (``schema['title']`` names the schema)."""
        import foxglove

        ns = self._tick(t_s)
        ch = self._channels.get(topic)
        if ch is None:
            ch = foxglove.Channel(topic, schema=dict(schema), context=self._ctx)
            self._channels[topic] = ch
        ch.log(dict(payload), log_time=ns)
        if self._live is not None:
            make = lambda ctx: foxglove.Channel(topic, schema=dict(schema), context=ctx)  # noqa: E731
            self._live.log(topic, make, dict(payload), ns)

    # -- channels
    def log_transforms(self, t_s: float, poses: Mapping[str, tuple[Vector, Vector]]) -> None:
        """Log /tf: FrameTransforms ``world -> name`` for every robot; quat is (w, x, y, z)."""
        from foxglove.messages import FrameTransform, FrameTransforms

        now = stamp(t_s)
        msgs = [
            FrameTransform(
                timestamp=now,
                parent_frame_id=WORLD_FRAME,
                child_frame_id=name,
                translation=vec3(pos),
                rotation=quat(wxyz),
            )
            for name, (pos, wxyz) in poses.items()
        ]
        self.log_message("/tf", t_s, FrameTransforms(transforms=msgs))
        if self._live is not None:
            self._live.time(sim_ns(t_s))

    def log_imu(
        self,
        t_s: float,
        agent: str,
        accel: Vector,
        gyro: Vector,
        quat_wxyz: Vector,
    ) -> None:
        """Log /imu/<agent>: JSON ``mps.Imu`` (body accel m/s^2, gyro rad/s; orientation)."""
        w, x, y, z = (float(v) for v in quat_wxyz)
        ns = sim_ns(t_s)
        payload = {
            "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
            "frame_id": agent,
            "linear_acceleration": dict(zip("xyz", (float(v) for v in accel), strict=True)),
            "angular_velocity": dict(zip("xyz", (float(v) for v in gyro), strict=True)),
            "orientation": {"x": x, "y": y, "z": z, "w": w},
        }
        self.log_json(f"/imu/{agent}", t_s, payload, IMU_SCHEMA)

    def log_image(self, t_s: float, view: str, image: np.ndarray | bytes) -> None:
        """Log /camera/<view>: JPEG CompressedImage of (H, W, 3) uint8 RGB or JPEG bytes."""
        from foxglove.messages import CompressedImage

        data = image if isinstance(image, bytes) else encode_jpeg(image, self.config.jpeg_quality)
        msg = CompressedImage(timestamp=stamp(t_s), frame_id=f"camera_{view}", data=data, format="jpeg")
        self.log_message(f"/camera/{view}", t_s, msg)

    def log(self, t_s: float, message: str, *, level: str = "info", name: str = "mps") -> None:
        """Log /log: one Log line (level debug | info | warning | error | fatal)."""
        from foxglove.messages import Log, LogLevel

        levels = {
            "debug": LogLevel.Debug,
            "info": LogLevel.Info,
            "warning": LogLevel.Warning,
            "error": LogLevel.Error,
            "fatal": LogLevel.Fatal,
        }
        if level not in levels:
            raise RunError(f"log level {level!r} is not one of {list(LOG_LEVELS)}")
        self.log_message(
            "/log", t_s, Log(timestamp=stamp(t_s), level=levels[level], message=message, name=name)
        )

    def log_robots(self, t_s: float, kinds: Mapping[str, str]) -> None:
        """Log /robots: a box in each robot's own frame (frame-locked; Foxglove moves it by /tf)."""
        from foxglove.messages import CubePrimitive, Pose, SceneEntity, SceneUpdate

        ents = []
        for name, kind in kinds.items():
            size = ROBOT_BOX_M.get(kind, (0.5, 0.5, 0.5))
            ents.append(
                SceneEntity(
                    timestamp=stamp(t_s),
                    frame_id=name,
                    id=f"robot/{name}",
                    frame_locked=True,
                    cubes=[
                        CubePrimitive(
                            pose=Pose(position=vec3((0, 0, 0)), orientation=quat((1, 0, 0, 0))),
                            size=vec3(size),
                            color=color_msg(ROBOT_COLOURS.get(kind, (1, 1, 1)), 1.0),
                        )
                    ],
                    texts=[label_msg((0, 0, size[2] + 0.4), 14.0, (1, 1, 1), name)],
                )
            )
        self.log_message("/robots", t_s, SceneUpdate(entities=ents))

    def log_mesh(
        self,
        topic: str,
        t_s: float,
        vertices: np.ndarray,
        faces: np.ndarray,
        *,
        entity_id: str,
        colours: np.ndarray | None = None,
        colour: tuple[float, float, float, float] = (0.55, 0.50, 0.42, 1.0),
    ) -> None:
        """Log a SceneUpdate with one TriangleListPrimitive in the world frame.

        ``vertices`` (N, 3) metres, ``faces`` (M, 3) vertex indices (counter-clockwise seen from the
        front), ``colours`` optional (N, 4) per-vertex RGBA in 0..1.
        """
        from foxglove.messages import (
            Color,
            Point3,
            Pose,
            SceneEntity,
            SceneUpdate,
            TriangleListPrimitive,
        )

        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise RunError(f"{topic}: mesh needs (N, 3) vertices and (M, 3) faces, got {v.shape}, {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise RunError(f"{topic}: face indices outside [0, {len(v) - 1}]")
        points = [Point3(x=a, y=b, z=c) for a, b, c in v.tolist()]
        cols = None
        if colours is not None:
            cols = [Color(r=r, g=g, b=b, a=a) for r, g, b, a in np.asarray(colours, float).tolist()]
        prim = TriangleListPrimitive(
            pose=Pose(position=vec3((0, 0, 0)), orientation=quat((1, 0, 0, 0))),
            points=points,
            color=color_msg(colour[:3], colour[3]),
            colors=cols,
            indices=f.reshape(-1).tolist(),
        )
        ent = SceneEntity(timestamp=stamp(t_s), frame_id=WORLD_FRAME, id=entity_id, triangles=[prim])
        self.log_message(topic, t_s, SceneUpdate(entities=[ent]))

    def log_terrain(self, t_s: float, terrain: Any, *, stride: int | None = None) -> None:
        """Log /terrain: the tile as a triangle list coloured by height, strided if large."""
        from models.mesh import triangle_list

        rows, cols = terrain.shape
        if stride is None:
            stride = 1
            while (rows // stride + 1) * (cols // stride + 1) > self.config.terrain_max_vertices:
                stride += 1
        points, indices, colours = triangle_list(terrain, stride=stride, colors=True)
        self.log_mesh(
            "/terrain",
            t_s,
            points,
            np.asarray(indices, np.int64).reshape(-1, 3),
            entity_id="terrain",
            colours=colours,
        )

    def log_tasks(self, t_s: float, tasks: Iterable[TaskState]) -> None:
        """Log /tasks: a disc of the task's radius and a label, coloured by kind and state."""
        from foxglove.messages import (
            CylinderPrimitive,
            Pose,
            SceneEntity,
            SceneUpdate,
        )

        ents = []
        for tk in tasks:
            if tk.state not in STATE_ALPHA:
                raise RunError(f"task {tk.name}: state {tk.state!r} is not one of {list(STATE_ALPHA)}")
            rgb = {"done": DONE_COLOUR, "failed": FAILED_COLOUR}.get(
                tk.state, KIND_COLOURS.get(tk.kind, (1, 1, 1))
            )
            label = f"{tk.name} ({tk.kind}, {tk.state}{', ' + tk.agent if tk.agent else ''})"
            ents.append(
                SceneEntity(
                    timestamp=stamp(t_s),
                    frame_id=WORLD_FRAME,
                    id=f"task/{tk.name}",
                    cylinders=[
                        CylinderPrimitive(
                            pose=Pose(
                                position=vec3((tk.x, tk.y, tk.z + 0.05)),
                                orientation=quat((1, 0, 0, 0)),
                            ),
                            size=vec3((2 * tk.radius, 2 * tk.radius, 0.1)),
                            bottom_scale=1.0,
                            top_scale=1.0,
                            color=color_msg(rgb, STATE_ALPHA[tk.state]),
                        )
                    ],
                    texts=[label_msg((tk.x, tk.y, tk.z + 1.0), 12.0, rgb, label)],
                )
            )
        self.log_message("/tasks", t_s, SceneUpdate(entities=ents))

    def log_path(
        self,
        t_s: float,
        agent: str,
        points_xyz: np.ndarray,
        *,
        planned: bool = True,
        colour: tuple[float, float, float] | None = None,
    ) -> None:
        """Log /paths/<agent> (planned) or /trails/<agent> (executed): a world-frame line strip."""
        from foxglove.messages import (
            LinePrimitive,
            LinePrimitiveLineType,
            Pose,
            SceneEntity,
            SceneUpdate,
        )

        pts = np.asarray(points_xyz, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise RunError(f"path of {agent}: expected (N, 3) points in metres, got shape {pts.shape}")
        topic = f"/paths/{agent}" if planned else f"/trails/{agent}"
        rgb = colour or ((0.1, 0.9, 0.9) if planned else (1.0, 1.0, 1.0))
        line = LinePrimitive(
            type=LinePrimitiveLineType.LineStrip,
            pose=Pose(position=vec3((0, 0, 0)), orientation=quat((1, 0, 0, 0))),
            thickness=0.15 if planned else 0.08,
            scale_invariant=False,
            points=[point3(p) for p in pts.tolist()],
            color=color_msg(rgb, 1.0),
        )
        ent = SceneEntity(timestamp=stamp(t_s), frame_id=WORLD_FRAME, id=topic.strip("/"), lines=[line])
        self.log_message(topic, t_s, SceneUpdate(entities=[ent]))

    def log_point_cloud(self, t_s: float, agent: str, scan: Any) -> None:
        """Log /lidar/<agent>: the scan's hits as a ``foxglove.PointCloud`` (float32 x, y, z; world frame).

        ``scan`` is a :class:`sim.lidar.Scan` (its ``hits_world()``) or an (N, 3) array of world points (m).
        """
        from foxglove.messages import PackedElementField, PackedElementFieldNumericType, PointCloud, Pose

        pts = scan.hits_world() if hasattr(scan, "hits_world") else scan
        pts = np.asarray(pts, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
            raise RunError(f"point cloud of {agent}: expected finite (N, 3) metres, got shape {pts.shape}")
        f32 = PackedElementFieldNumericType.Float32
        msg = PointCloud(
            timestamp=stamp(t_s),
            frame_id=WORLD_FRAME,
            pose=Pose(position=vec3((0, 0, 0)), orientation=quat((1, 0, 0, 0))),
            point_stride=12,
            fields=[PackedElementField(name=k, offset=4 * i, type=f32) for i, k in enumerate("xyz")],
            data=np.ascontiguousarray(pts, dtype="<f4").tobytes(),
        )
        self.log_message(f"/lidar/{agent}", t_s, msg)
