"""The run's video rendered beside the physics: a second process draws, encodes and returns camera images.

Rendering on Mesa's llvmpipe is CPU work, several times the physics of a run. The physics process
therefore only decides *when* a frame is owed (:class:`sim.render.FrameClock`, on sim time) and what it
shows: the joint positions ``qpos``, the overlay (beacons, routes, trails), the follow target and the
caption. A worker process holds its own copy of the model, sets ``qpos``, runs ``mj_kinematics`` and
``mj_camlight`` (all the renderer reads), renders both views, appends the frame to the MP4 and sends
back the JPEGs of the frames owed to ``/camera/*``. The video is frame-exact with the sim clock: one
frame per request, in order, the same count as rendering in-process; ``in_process=True`` does exactly
that (tests, and machines where a second process is unwanted).

API::

    video = stack.enter_context(VideoStream(world, out / "run.mp4", RenderConfig(),
                                            on_image=rec.log_image, camera_every_s=1.0))
    if video.due(world.time_s):
        video.submit(world.time_s, world.data.qpos, follow=FollowTarget(...), overlay=..., caption="...")
    video.poll()            # camera JPEGs that came back go to on_image(t, view, jpeg_bytes)
    video.abort()           # (on Ctrl-C) drop the frames not rendered yet
    video.close()           # waits for the worker; the MP4 is complete; RunError if it failed

The worker is forked where the platform allows (``START_METHOD``). It ignores SIGINT (the physics
process decides when to stop) and closes its MP4 when the physics process disappears, so even a
killed run leaves a playable video of what was rendered.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import resource
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from models.errors import RunError
from sim.render import FollowTarget, FrameClock, Overlay, RenderConfig

if TYPE_CHECKING:
    from sim.world import World

QUEUE_FRAMES = 512
"""Frames the physics may run ahead of the worker before ``submit`` waits (a few MB of requests)."""
START_METHOD = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
"""How the render process starts. ``fork`` (Linux) inherits the imported modules and the compiled
model: about 50 ms instead of about a second of imports and unpickling with ``spawn`` (which is
used when this process has opened a GL context itself, since llvmpipe's threads do not fork). The child
only renders (mujoco, numpy, PIL, ffmpeg): it never touches what other threads of the physics
process may hold (the live server's runtime, the MCAP writer), and it leaves with ``os._exit``."""
CLOSE_TIMEOUT_S = 600.0
"""``close`` gives up on a worker that renders nothing for this long."""


@dataclass(frozen=True)
class FrameRequest:
    """One video frame: sim time (s), joint positions, what to draw, and whether /camera wants it."""

    t_s: float
    qpos: np.ndarray
    follow: FollowTarget | None
    overlay: Overlay | None
    caption: str
    camera: bool


class FrameJob:
    """Renders requests into the MP4 (the worker's side; also the in-process path)."""

    def __init__(
        self, source: Any, terrain: Any, path: Path, config: RenderConfig, jpeg_quality: int
    ) -> None:
        """``source``: a sim.world.World (drawn through :func:`render_model`) or an MjModel."""
        import mujoco

        model = render_model(source) if hasattr(source, "mjcf_root") else source
        from sim.render import OffscreenRenderer
        from sim.video_writer import VideoWriter

        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        w, d = terrain.extent_m
        area = (0.0, 0.0, w, d, 0.0, float(terrain.height.max()))
        self.jpeg_quality = jpeg_quality
        self.renderer = OffscreenRenderer(
            model, area=area, config=config, ground=lambda x, y: float(terrain.height_at(x, y))
        )
        try:
            self.writer = VideoWriter(path, config.fps)
        except BaseException:
            self.renderer.close()
            raise
        self.frames = 0
        self.busy_s = 0.0

    def render(self, req: FrameRequest) -> list[tuple[float, str, bytes]]:
        """Draw and append one frame; return the (t, view, JPEG) images owed to /camera."""
        from sim.foxglove_msgs import encode_jpeg

        t0 = time.perf_counter()
        mj = self._mj
        self.data.qpos[:] = req.qpos
        mj.mj_kinematics(self.model, self.data)
        mj.mj_camlight(self.model, self.data)
        frame = self.renderer.frame(self.data, follow=req.follow, overlay=req.overlay, caption=req.caption)
        self.writer.append(frame)
        self.frames += 1
        out = []
        if req.camera:
            half = frame.shape[1] // 2
            for view, img in (("overview", frame[:, :half]), ("follow", frame[:, half:])):
                out.append((req.t_s, view, encode_jpeg(img, self.jpeg_quality)))
        self.busy_s += time.perf_counter() - t0
        return out

    def close(self) -> None:
        """Finish the MP4 and free the GL context."""
        try:
            self.writer.close()
        finally:
            self.renderer.close()


def _cpu_s(who: int) -> float:
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def _worker(args: tuple, requests: Any, results: Any, abort: Any) -> None:
    """The render process: build the job, render every request until ``None``, report, exit.

    The report carries CPU seconds: start-up (GL context, MP4 writer), rendering, and the ffmpeg
    encoder (a child of this process).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cpu0 = _cpu_s(resource.RUSAGE_SELF)
    try:
        job = FrameJob(*args)
    except Exception as exc:  # GL or ffmpeg start failures: report them in the physics process
        results.put(("error", _text(exc)))
        return
    cpu_ready = _cpu_s(resource.RUSAGE_SELF)
    results.put(("ready", os.getpid()))
    parent = mp.parent_process()
    try:
        while True:
            try:
                req = requests.get(timeout=1.0)
            except queue.Empty:
                if parent is not None and not parent.is_alive():
                    break  # the physics process is gone: keep what was rendered
                continue
            if req is None:
                break
            if abort.is_set():
                continue
            for image in job.render(req):
                results.put(("image", *image))
    except Exception as exc:
        results.put(("error", _text(exc)))
    finally:
        job.close()
    cpu = {
        "startup_s": round(cpu_ready - cpu0, 3),
        "render_s": round(_cpu_s(resource.RUSAGE_SELF) - cpu_ready, 3),
        "encoder_s": round(_cpu_s(resource.RUSAGE_CHILDREN), 3),
    }
    results.put(("done", job.frames, round(job.busy_s, 3), cpu))


def render_model(world: World) -> Any:
    """The model the video draws: the world's, with the terrain lattice at one vertex per cell corner.

    The physics heightfield has 2 vertices per cell (models.hfield); drawn, its triangles cost most
    of a follow-view frame on llvmpipe. Every other vertex of that lattice is a cell corner, so the
    drawn terrain keeps every corner height exactly, over the same extent (the texture maps the
    same), with a quarter of the triangles; the surface between corners differs from the physics
    one by the bilinear twist of a cell (a few cm on the built-in tile). Bodies, joints and ``qpos``
    are the same as the world's. Other terrains (tiles, odd lattices) are drawn as they are.
    """
    import re
    import struct

    import mujoco

    root = getattr(world, "mjcf_root", None)
    k = getattr(getattr(world, "options", None), "samples_per_cell", None)
    if root is None or k is None or k % 2 or getattr(world.options, "tile_cells", None) is not None:
        return world.model
    xml = root.to_xml_string()
    assets = dict(root.get_assets())
    found = re.search(r'<hfield name="terrain" file="([^"]+)"', xml)
    if found is None or found.group(1) not in assets:
        return world.model
    blob = assets[found.group(1)]
    nrow, ncol = struct.unpack_from("<2i", blob)
    data = np.frombuffer(blob, dtype="<f4", offset=8).reshape(nrow, ncol)
    step = k  # k lattice squares per cell: keep the cell corners
    coarse = np.ascontiguousarray(data[::step, ::step])
    assets[found.group(1)] = struct.pack("<2i", *coarse.shape) + coarse.astype("<f4").tobytes()
    try:
        model = mujoco.MjModel.from_xml_string(xml, assets)
    except ValueError:
        return world.model
    if model.nq != world.model.nq or model.nbody != world.model.nbody:
        return world.model
    # this copy is the video's alone: its offscreen buffer only needs the view's size (the renderer
    # grows it to that), and llvmpipe clears the whole buffer on every render
    model.vis.global_.offwidth = model.vis.global_.offheight = 16
    return model


def _text(exc: BaseException) -> str:
    return str(exc) if isinstance(exc, RunError) else f"{type(exc).__name__}: {exc}"


class VideoStream:
    """The video of a run (module docstring): frames owed on sim time, rendered by a worker process."""

    def __init__(
        self,
        world: World,
        path: str | Path,
        config: RenderConfig,
        *,
        on_image: Any = None,
        camera_every_s: float = 1.0,
        jpeg_quality: int = 80,
        in_process: bool = False,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.config = config
        self.clock = FrameClock(config.fps)
        self._on_image = on_image
        self._camera_every_s = float(camera_every_s)
        self._next_camera_s = 0.0
        self.frames = 0
        self.worker_busy_s = 0.0
        self.worker_cpu_s: dict[str, float] = {}
        self.worker_pid: int | None = None
        self._closed = False
        self._failed = False
        args = (world, world.terrain, self.path, config, jpeg_quality)
        if in_process:
            self._job: FrameJob | None = FrameJob(*args)
            self._proc: mp.process.BaseProcess | None = None
            return
        self._job = None
        from sim.render import gl_contexts_opened

        # fork only from a process without a GL context: llvmpipe's threads do not survive a fork
        method = START_METHOD if gl_contexts_opened() == 0 else "spawn"
        ctx = mp.get_context(method)
        if method != "fork":  # a spawned worker gets the render model by pickle, made here
            args = (render_model(world), *args[1:])
        self._requests = ctx.Queue(maxsize=QUEUE_FRAMES)
        self._results = ctx.Queue()
        self._abort = ctx.Event()
        # typeshed's BaseContext (what get_context(str) returns) omits Process; every real context has it
        self._proc = ctx.Process(  # type: ignore[attr-defined]
            target=_worker, args=(args, self._requests, self._results, self._abort), daemon=True
        )
        self._proc.start()

    def __enter__(self) -> VideoStream:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
        self.close()

    def due(self, t_s: float) -> bool:
        """True when a frame is owed at sim time ``t_s`` (seconds); the clock advances."""
        return self.clock.due(t_s)

    def submit(
        self,
        t_s: float,
        qpos: np.ndarray,
        *,
        follow: FollowTarget | None,
        overlay: Overlay | None = None,
        caption: str = "",
    ) -> None:
        """Hand one frame (the state at sim time ``t_s``) to the renderer."""
        if self._closed:
            raise RunError(f"{self.path}: the video is closed")
        camera = t_s + 1e-9 >= self._next_camera_s
        if camera:
            self._next_camera_s = t_s + self._camera_every_s
        req = FrameRequest(float(t_s), np.array(qpos, dtype=float), follow, overlay, caption, camera)
        self.frames += 1
        if self._job is not None:
            for image in self._job.render(req):
                self._emit(image)
            return
        while True:
            try:
                self._requests.put(req, timeout=1.0)
                break
            except queue.Full:
                self._check_alive()
                self.poll()
        self.poll()

    def poll(self) -> None:
        """Pass the camera images that came back to ``on_image``; raise RunError if the worker failed."""
        if self._proc is None:
            return
        while True:
            try:
                msg = self._results.get_nowait()
            except queue.Empty:
                return
            self._handle(msg)

    def abort(self) -> None:
        """Drop the frames not rendered yet (Ctrl-C); the MP4 keeps the ones already drawn."""
        if self._proc is not None:
            self._abort.set()

    def close(self) -> None:
        """Wait until every submitted frame is in the MP4 and the file is finished; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        if self._job is not None:
            self.worker_busy_s = self._job.busy_s
            self._job.close()
            return
        proc = self._proc
        assert proc is not None  # no in-process job: the worker process was started
        try:
            if self._failed:
                return
            self._requests.put(None, timeout=CLOSE_TIMEOUT_S)
            deadline = time.monotonic() + CLOSE_TIMEOUT_S
            while True:
                try:
                    msg = self._results.get(timeout=1.0)
                except queue.Empty:
                    if not proc.is_alive() or time.monotonic() > deadline:
                        raise RunError(
                            f"{self.path}: the render process ended without finishing the video "
                            f"(exit code {proc.exitcode})"
                        ) from None
                    continue
                if msg[0] == "done":
                    self.worker_busy_s = float(msg[2])
                    self.worker_cpu_s = dict(msg[3])
                    break
                self._handle(msg)
        finally:
            proc.join(timeout=10.0)
            if proc.is_alive():
                proc.kill()
                proc.join()

    # -- internals
    def _emit(self, image: tuple[float, str, bytes]) -> None:
        if self._on_image is not None:
            self._on_image(*image)

    def _handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == "image":
            self._emit(msg[1:])
        elif kind == "ready":
            self.worker_pid = int(msg[1])
        elif kind == "error":
            self._abort.set()
            self._failed = True
            raise RunError(f"{self.path}: {msg[1]}")

    def _check_alive(self) -> None:
        proc = self._proc
        assert proc is not None  # called only while feeding the worker process
        if not proc.is_alive():
            self.poll()
            raise RunError(
                f"{self.path}: the render process died (exit code {proc.exitcode}); try --no-render"
            )
