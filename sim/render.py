"""Offscreen video of a run: an overview of the tile beside a follow view, as an H.264 MP4.

API::

    cfg = RenderConfig(width=640, height=480, fps=15.0)  # per view; frames are 2*width wide
    with OffscreenRenderer(model, area=(0, 0, 50, 50, zmin, zmax), config=cfg,
                           ground=terrain.height_at) as ren, \
         VideoWriter(out / "run.mp4", cfg.fps) as vid:
        clock = FrameClock(cfg.fps)
        ...
        if clock.due(world.time_s):
            frame = ren.frame(data, follow=FollowTarget(xyz, yaw), overlay=Overlay(markers, lines),
                              caption=f"t = {world.time_s:5.1f} s")
            vid.append(frame)

The MP4 writer and the frame captions are :mod:`sim.video_writer`.

``MUJOCO_GL`` must be set before mujoco is first imported: ``scripts/mps.py`` sets ``egl`` (Mesa's
llvmpipe renders it on a CPU); ``MUJOCO_GL=osmesa`` is the alternative (needs ``libosmesa6``, which
scripts/setup.sh installs). Importing this module sets ``MUJOCO_GL=egl`` when it is unset and
mujoco is not imported yet. Quality is cheap on purpose: shadows, reflections and the skybox are off,
multisampling is off (``model.vis.quality.offsamples = 0``) and MuJoCo's built-in shapes (beacons,
route capsules) are tessellated coarsely (``shape_slices``), since on llvmpipe every geom and every
shadow pass costs CPU time (the profile is in docs/run.md, "Speed"). Polylines are simplified before
they are drawn (``line_tolerance_m``): a straight leg is one capsule, not one per cell.

The overview is a free camera over the centre of ``area`` that keeps the whole tile in view; the
follow camera sits behind its target (smoothed yaw) and is lifted so it never goes below the ground.
Robots are small next to a tile, so :class:`Overlay` adds beacons (spheres sized to the view) and
route lines to the rendered scene; they are drawn only into the frame, never into the physics model.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.errors import InputError, RunError
from sim.video_writer import label_into

if "mujoco" not in sys.modules:
    os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass(frozen=True)
class RenderConfig:
    """Video settings.

    Attributes:
        width, height: pixels of each view; the composited frame is ``2 * width`` x ``height``.
        fps: video frames per second of sim time (frames are taken at fixed sim-time steps).
        overview_elevation_deg: camera pitch of the overview (negative looks down).
        overview_azimuth_deg: heading the overview camera looks towards (90 = north).
        follow_distance_m, follow_elevation_deg: follow camera distance and pitch.
        follow_yaw_smoothing: 0..1, fraction of the heading error the follow camera turns per frame.
        beacon_scale: beacon radius as a fraction of the overview camera distance.
        fovy_deg: vertical field of view assumed when fitting the tile into the overview.
        sun_dir, sun_diffuse: a directional light added to the rendered scene for models without
            a sun of their own (0 = none: models.scene's sun from the north-west, like the
            terrain texture's hillshade, lights our scenes; every light costs a CPU frame).
        headlight_diffuse, headlight_ambient: the camera headlight is dimmed to these (a bright
            headlight flattens the relief).
        shape_slices: slices (and half as many stacks) of MuJoCo's built-in spheres, cylinders and
            capsules; fewer triangles per beacon and route segment.
        line_tolerance_m: polyline points within this distance of the simplified line are dropped.
        follow_lines_m: the follow view draws only line segments with an end within this distance
            of its target (the far ones are a few pixels wide but cost as much as near ones).
        cache_static_overview: draw the overview's static part (the world body: terrain, task
            markers) once and only the moving bodies and decorations per frame, composited by depth.

    """

    width: int = 640
    height: int = 480
    fps: float = 15.0
    overview_elevation_deg: float = -55.0
    overview_azimuth_deg: float = 90.0
    follow_distance_m: float = 5.0
    follow_elevation_deg: float = -22.0
    follow_yaw_smoothing: float = 0.25
    beacon_scale: float = 0.012
    fovy_deg: float = 45.0
    sun_dir: tuple[float, float, float] = (0.45, -0.45, -0.6)
    sun_diffuse: float = 0.0
    headlight_diffuse: float = 0.2
    headlight_ambient: float = 0.4
    shape_slices: int = 12
    line_tolerance_m: float = 0.1
    follow_lines_m: float = 30.0
    cache_static_overview: bool = True

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 16 <= v <= 4096 and v % 16 == 0):
                raise InputError(f"expected a multiple of 16 pixels in [16, 4096], got {v!r}", field=name)
        if not 0 < self.fps <= 120:
            raise InputError(
                f"expected a frame rate in (0, 120] per sim second, got {self.fps!r}", field="fps"
            )
        if not 0 < self.follow_yaw_smoothing <= 1:
            raise InputError(
                f"expected (0, 1], got {self.follow_yaw_smoothing!r}", field="follow_yaw_smoothing"
            )


@dataclass(frozen=True)
class FollowTarget:
    """What the follow camera looks at: position (m, world), heading yaw (rad), a caption label."""

    xyz: tuple[float, float, float]
    yaw: float = 0.0
    label: str = ""


@dataclass(frozen=True)
class Overlay:
    """Decorations drawn into the rendered scene (not the model).

    ``markers``: (xyz metres, rgba 0..1) beacons, drawn above robots; ``lines``: ((N, 3) metres,
    rgba) polylines such as scripted routes or trails.
    """

    markers: Sequence[tuple[Sequence[float], Sequence[float]]] = ()
    lines: Sequence[tuple[np.ndarray, Sequence[float]]] = field(default_factory=tuple)


class FrameClock:
    """Fixed video rate in sim time: ``due(t)`` is True once per ``1/fps`` seconds of sim time."""

    def __init__(self, fps: float) -> None:
        self.period_s = 1.0 / fps
        self._next_s = 0.0
        self.frames = 0

    def due(self, t_s: float) -> bool:
        """Return True when a frame is owed at sim time ``t_s`` (seconds); advance the clock."""
        if t_s + 1e-9 >= self._next_s:
            self.frames += 1
            self._next_s = self.frames * self.period_s
            return True
        return False


_GL_CONTEXTS = [0]


def gl_contexts_opened() -> int:
    """Return how many offscreen GL contexts this process opened (one with any must not fork a renderer)."""
    return _GL_CONTEXTS[0]


def gl_backend() -> str:
    """Name the offscreen GL backend mujoco uses (``MUJOCO_GL``; mujoco's default when unset)."""
    return os.environ.get("MUJOCO_GL", "glfw (mujoco default)")


class OffscreenRenderer:
    """Two cameras (overview, follow) on one ``mujoco.Renderer``; see the module docstring."""

    def __init__(
        self,
        model: Any,
        *,
        area: Sequence[float],
        config: RenderConfig | None = None,
        ground: Callable[[float, float], float] | None = None,
    ) -> None:
        import mujoco

        self.config = cfg = config or RenderConfig()
        if len(area) != 6:
            raise InputError(
                f"expected (xmin, ymin, xmax, ymax, zmin, zmax) metres, got {area!r}", field="area"
            )
        self.area = tuple(float(a) for a in area)
        self._ground = ground
        self._mj = mujoco
        # The offscreen buffer must hold a view; MSAA off keeps llvmpipe frames cheap.
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), cfg.width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), cfg.height)
        model.vis.quality.offsamples = 0
        model.vis.quality.numslices = int(cfg.shape_slices)
        model.vis.quality.numstacks = max(4, int(cfg.shape_slices) // 2)
        model.vis.headlight.diffuse[:] = cfg.headlight_diffuse
        model.vis.headlight.ambient[:] = cfg.headlight_ambient
        model.vis.headlight.specular[:] = 0.0
        sun = np.asarray(cfg.sun_dir, float)
        self._sun_dir = sun / np.linalg.norm(sun)
        _GL_CONTEXTS[0] += 1  # from here on, llvmpipe may hold threads in this process
        try:
            self._renderer = mujoco.Renderer(model, height=cfg.height, width=cfg.width)
        except Exception as exc:  # GL context creation failures come as several exception types
            raise RunError(
                f"offscreen render failed with MUJOCO_GL={gl_backend()} "
                f"({type(exc).__name__}: {exc}); "
                "try MUJOCO_GL=egl or MUJOCO_GL=osmesa (apt-get install libosmesa6), or --no-render"
            ) from None
        self._option = mujoco.MjvOption()
        self._overview = self._overview_camera()
        self._follow = mujoco.MjvCamera()
        self._follow.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._follow_yaw: float | None = None
        self._static: tuple[np.ndarray, np.ndarray] | None = None
        self._lines: dict = {}
        self.frames = 0

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Free the GL context now (osmesa complains when it is left to the interpreter's exit)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- cameras
    def _overview_camera(self) -> Any:
        mj = self._mj
        x0, y0, x1, y1, z0, z1 = self.area
        cam = mj.MjvCamera()
        cam.type = mj.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2)
        cfg = self.config
        half = 0.5 * math.hypot(x1 - x0, y1 - y0)
        aspect = cfg.width / cfg.height
        fov = math.radians(cfg.fovy_deg) / 2
        fit = min(math.tan(fov), math.tan(fov) * aspect)
        cam.distance = 0.75 * half / fit + 0.5 * (z1 - z0)
        cam.elevation = cfg.overview_elevation_deg
        cam.azimuth = cfg.overview_azimuth_deg
        return cam

    def _aim_follow(self, target: FollowTarget) -> None:
        cfg = self.config
        yaw = float(target.yaw)
        if self._follow_yaw is None:
            self._follow_yaw = yaw
        else:
            err = math.atan2(math.sin(yaw - self._follow_yaw), math.cos(yaw - self._follow_yaw))
            self._follow_yaw += cfg.follow_yaw_smoothing * err
        cam = self._follow
        cam.lookat[:] = target.xyz
        cam.distance = cfg.follow_distance_m
        cam.azimuth = math.degrees(self._follow_yaw)
        elev = cfg.follow_elevation_deg
        if self._ground is not None:
            # Lift the camera until it is at least 0.5 m above the ground below it.
            for _ in range(12):
                e = math.radians(elev)
                back = cfg.follow_distance_m * math.cos(e)
                cx = target.xyz[0] - back * math.cos(self._follow_yaw)
                cy = target.xyz[1] - back * math.sin(self._follow_yaw)
                cz = target.xyz[2] - cfg.follow_distance_m * math.sin(e)
                if cz >= float(self._ground(cx, cy)) + 0.5 or elev <= -80:
                    break
                elev -= 6.0
        cam.elevation = elev

    # -- drawing
    def _decorate(self, overlay: Overlay | None, scale: float, near: np.ndarray | None = None) -> None:
        if overlay is None:
            return
        mj = self._mj
        scn = self._renderer.scene
        eye = np.eye(3).reshape(-1)
        for xyz, rgba in overlay.markers:
            if scn.ngeom >= scn.maxgeom:
                return
            g = scn.geoms[scn.ngeom]
            mj.mjv_initGeom(
                g,
                mj.mjtGeom.mjGEOM_SPHERE,
                np.array([scale, scale, scale]),
                np.asarray(xyz, float),
                eye,
                _opaque(rgba),
            )
            scn.ngeom += 1
        reach2 = self.config.follow_lines_m**2
        zero = np.zeros(3)
        for pts, rgba in overlay.lines:
            p = self._simplified(pts)
            colour = _opaque(rgba)
            keep = (np.diff(p, axis=0) ** 2).sum(axis=1) >= 1e-12  # per segment
            if near is not None:
                near_pt = ((p - near) ** 2).sum(axis=1) <= reach2
                keep &= near_pt[:-1] | near_pt[1:]
            for k in np.flatnonzero(keep):
                if scn.ngeom >= scn.maxgeom:
                    return
                g = scn.geoms[scn.ngeom]
                mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_CAPSULE, zero, zero, eye, colour)
                mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, scale * 0.35, p[k], p[k + 1])
                scn.ngeom += 1

    def _simplified(self, pts: Any) -> np.ndarray:
        """The polyline simplified once per distinct content (routes and trails repeat per frame)."""
        p = np.asarray(pts, float)
        key = (p.shape, p.tobytes())
        out = self._lines.get(key)
        if out is None:
            if len(self._lines) > 256:
                self._lines.clear()
            out = self._lines[key] = simplify_polyline(p, self.config.line_tolerance_m)
        return out

    def _update(
        self,
        data: Any,
        cam: Any,
        overlay: Overlay | None,
        scale: float,
        near: np.ndarray | None = None,
        catmask: int | None = None,
    ) -> None:
        mj = self._mj
        r = self._renderer
        if r is None:
            raise RunError("the renderer is closed")
        if catmask is None:
            catmask = int(mj.mjtCatBit.mjCAT_ALL)
        mj.mjv_updateScene(r.model, data, self._option, None, cam, catmask, r.scene)
        flags = r.scene.flags
        flags[mj.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mj.mjtRndFlag.mjRND_REFLECTION] = 0
        flags[mj.mjtRndFlag.mjRND_SKYBOX] = 0
        self._add_sun()
        self._decorate(overlay, scale, near)

    def _render(
        self, data: Any, cam: Any, overlay: Overlay | None, scale: float, near: np.ndarray | None = None
    ) -> np.ndarray:
        self._update(data, cam, overlay, scale, near)
        return self._renderer.render()

    def _render_depth(
        self, data: Any, cam: Any, overlay: Overlay | None, scale: float, catmask: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) and depth (H, W) of the ``catmask`` part of the scene (image row 0 at the top).

        Uses mujoco.Renderer's context and rect (mujoco 4.0.0): one render, one read of both buffers.
        """
        mj = self._mj
        self._update(data, cam, overlay, scale, catmask=catmask)
        r = self._renderer
        if r._gl_context:
            r._gl_context.make_current()
        rgb = np.empty((r.height, r.width, 3), np.uint8)
        depth = np.empty((r.height, r.width), np.float32)
        mj.mjr_render(r._rect, r.scene, r._mjr_context)
        mj.mjr_readPixels(rgb, depth, r._rect, r._mjr_context)
        return np.ascontiguousarray(rgb[::-1]), np.ascontiguousarray(depth[::-1])

    def _overview_cached(self, data: Any, overlay: Overlay | None, scale: float) -> np.ndarray:
        """The overview as the cached static scene with the moving bodies and decorations on top.

        The overview camera and everything in the world body (terrain, task markers) never move, so
        they are drawn once; each frame draws only the robots, beacons and lines and keeps a pixel of
        theirs where it is nearer than the static scene (MuJoCo's depth buffer is reversed: larger is
        nearer, the cleared value is 0).
        """
        mj = self._mj
        if self._static is None:
            static = int(mj.mjtCatBit.mjCAT_STATIC)
            self._static = self._render_depth(data, self._overview, None, scale, static)
        moving = int(mj.mjtCatBit.mjCAT_DYNAMIC) | int(mj.mjtCatBit.mjCAT_DECOR)
        rgb, depth = self._render_depth(data, self._overview, overlay, scale, moving)
        srgb, sdepth = self._static
        np.copyto(rgb, srgb, where=(depth <= sdepth)[..., None])  # the static scene where it is nearer
        return rgb

    def _add_sun(self) -> None:
        scn = self._renderer.scene
        if self.config.sun_diffuse <= 0 or scn.nlight >= len(scn.lights):
            return
        light = scn.lights[scn.nlight]
        light.type = self._mj.mjtLightType.mjLIGHT_DIRECTIONAL
        light.dir[:] = self._sun_dir
        light.pos[:] = -100.0 * self._sun_dir
        light.diffuse[:] = self.config.sun_diffuse
        light.ambient[:] = 0.0
        light.specular[:] = 0.0
        light.castshadow = 0
        light.headlight = 0
        scn.nlight += 1

    def overview(self, data: Any, overlay: Overlay | None = None) -> np.ndarray:
        """Render the (H, W, 3) uint8 view of the whole tile (static scene cached unless configured off)."""
        scale = max(0.15, self.config.beacon_scale * self._overview.distance)
        if self.config.cache_static_overview:
            return self._overview_cached(data, overlay, scale)
        return self._render(data, self._overview, overlay, scale)

    def follow(self, data: Any, target: FollowTarget, overlay: Overlay | None = None) -> np.ndarray:
        """Render the (H, W, 3) uint8 view from behind ``target``."""
        self._aim_follow(target)
        return self._render(data, self._follow, overlay, 0.06, np.asarray(target.xyz, float))

    def frame(
        self,
        data: Any,
        *,
        follow: FollowTarget | None,
        overlay: Overlay | None = None,
        caption: str = "",
    ) -> np.ndarray:
        """Render (H, 2W, 3) uint8: overview (left, beacons) and follow view (right), captioned."""
        left = label_into(self.overview(data, overlay), f"overview  {caption}".strip())
        if follow is not None:
            lines_only = Overlay(lines=overlay.lines) if overlay is not None else None
            right = label_into(self.follow(data, follow, lines_only), f"follow {follow.label}".strip())
        else:
            right = np.zeros_like(left)
        self.frames += 1
        return np.concatenate([left, right], axis=1)


def _opaque(rgba: Sequence[float]) -> np.ndarray:
    """Return ``rgba`` with alpha 1.

    Decorations are drawn opaque: MuJoCo's transparent geoms skip the depth buffer, which the cached
    overview needs, and they cost a sort.
    """
    out = np.asarray(rgba, np.float32).copy()
    out[3] = 1.0
    return out


def simplify_polyline(points: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Drop the points of an (N, 3) polyline that lie within ``tolerance_m`` of the kept line.

    Douglas-Peucker: the farthest point from the chord is kept and both halves are split again
    until every dropped point is within the tolerance; the ends are always kept. A straight route
    leg becomes one segment.
    """
    p = np.asarray(points, float)
    if len(p) <= 2 or tolerance_m <= 0:
        return p
    keep = np.zeros(len(p), bool)
    keep[[0, -1]] = True
    stack = [(0, len(p) - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, ab = p[i], p[j] - p[i]
        mid = p[i + 1 : j]
        n2 = float(ab @ ab)
        s = np.clip((mid - a) @ ab / n2, 0.0, 1.0) if n2 > 1e-12 else np.zeros(len(mid))
        dist = np.linalg.norm(mid - (a + s[:, None] * ab), axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance_m:
            keep[i + 1 + k] = True
            stack += [(i, i + 1 + k), (i + 1 + k, j)]
    return p[keep]
