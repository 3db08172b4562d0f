"""Pieces shared by the physics runners (`mps sim` in sim.scripted, `mps run` in sim.episode).

What lives here: the scenario's terrain tile and the start checks (bad input before any physics),
the output folder (models.outputs), route polylines for logs and video, the video
(sim.video.VideoStream) and the beacon overlay. Nothing here steps physics or knows the mission rules.

API::

    terrain = scenario_terrain(scenario)          # TerrainError names the scenario file
    check_starts(scenario, terrain)                # ScenarioError for a blocked / cliff UGV start
    out = prepare_out_dir(Path("out"))             # models.outputs: InputError when unusable
    line = route_line(terrain, [(x0, y0), (x1, y1)], lift=0.15)   # (N, 3) metres
    video = open_video(stack, world, out / "run.mp4", RenderConfig(), rec)   # run.mp4 playable or none
    rec = start_finalising(rec, out / "run.mcap", hold, t, interrupted, failure)   # after the loop
    overlay = robot_overlay(world, poses, lines)
"""

from __future__ import annotations

import itertools
import math
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from mission.plan import load_terrain
from mission.scenario import Scenario, scenario_error
from models.outputs import prepare_out_dir  # noqa: F401  (re-exported: the name the runners always had)
from models.terrain import Terrain

if TYPE_CHECKING:
    from sim.recorder import Recorder
    from sim.world import World

TIP_LIMIT_DEG = 60.0
"""A robot whose roll or pitch passes this many degrees has tipped over."""
START_SLOPE_LIMIT_DEG = 35.0
"""A UGV cannot start on ground steeper than this (it would start inside the slope or roll over)."""
BEACON_COLOURS = {"ugv": (1.0, 0.85, 0.1, 1.0), "uav": (0.1, 0.85, 1.0, 1.0)}
ROUTE_COLOURS = {"ugv": (1.0, 0.6, 0.1, 0.9), "uav": (0.2, 0.6, 1.0, 0.9)}


def round_or_none(v: float | None, nd: int = 3) -> float | None:
    """Round for JSON; None and non-finite values become None."""
    return None if v is None or not math.isfinite(float(v)) else round(float(v), nd)


def scenario_terrain(scenario: Scenario) -> Terrain:
    """Build the scenario's planning tile; a broken DEM raises TerrainError naming both files.

    The procedural tile draws from ``default_rng(seed)``, the same stream ``mps sim`` always used.
    """
    return load_terrain(scenario, np.random.default_rng(scenario.seed))


def check_starts(scenario: Scenario, terrain: Terrain) -> None:
    """Refuse UGV starts that the terrain makes impossible: a blocked cell or a cliff-steep cell.

    Blocked cells (obstacles, ``max_slope_deg``) come from :func:`mission.grid.build_grid` and
    :func:`mission.grid.check_placements`; a UGV start on a cell steeper than
    ``START_SLOPE_LIMIT_DEG`` (steepest neighbour slope) would put the chassis inside the ground.
    """
    from mission.features import slope_map_deg
    from mission.grid import build_grid, check_placements

    grid = build_grid(scenario, terrain, np.random.default_rng(scenario.seed))
    check_placements(scenario, grid)
    slope = slope_map_deg(terrain.height, terrain.cell_size)
    for a in scenario.agents:
        if a.kind != "ugv":
            continue
        rc = grid.cell_of(*a.start)
        if slope[rc] > START_SLOPE_LIMIT_DEG:
            raise scenario_error(
                scenario,
                f"agents[{a.id}].start",
                f"UGV {a.name!r} starts at {list(a.start)} m on a {slope[rc]:.0f} deg slope (cell "
                f"{list(rc)}), inside the terrain's cliff; expected ground under "
                f"{START_SLOPE_LIMIT_DEG:g} deg",
            )


def start_yaw(start: tuple[float, float], route: list[tuple[float, float]]) -> float:
    """Return the heading (rad) from the start to the first waypoint not on it (0 if none)."""
    for wx, wy in route:
        if math.hypot(wx - start[0], wy - start[1]) > 1e-6:
            return math.atan2(wy - start[1], wx - start[0])
    return 0.0


def route_line(terrain: Terrain, pts: list[tuple[float, float]], lift: float) -> np.ndarray:
    """Return the (N, 3) polyline through ``pts``, one point per cell, ``lift`` m above ground."""
    out: list[np.ndarray] = []
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        n = max(2, int(math.hypot(x1 - x0, y1 - y0) / terrain.cell_size) + 1)
        s = np.linspace(0.0, 1.0, n)
        out.append(np.column_stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)]))
    if not out:
        return np.zeros((0, 3))
    xy = np.concatenate(out)
    z = terrain.height_at(xy[:, 0], xy[:, 1]) + lift
    return np.column_stack([xy, z])


def open_video(
    stack: ExitStack, world: World, path: Path, config: Any, rec: Any = None, camera_hz: float = 1.0
) -> Any:
    """Open the run's video (sim.video.VideoStream: rendered in a second process) inside ``stack``.

    Camera JPEGs (``camera_hz`` of sim time) go to ``rec.log_image`` when a recorder is given. When
    ``stack`` closes, after the stream has finished the MP4, a file without frames or without its
    ``moov`` index is removed: ``path`` is a playable video or absent, never a stub.
    """
    from sim.video import VideoStream

    on_image = rec.log_image if rec is not None else None
    stack.callback(_drop_unplayable, Path(path))  # runs after the stream's close
    return stack.enter_context(
        VideoStream(world, path, config, on_image=on_image, camera_every_s=1.0 / camera_hz)
    )


def mp4_has_index(path: Path) -> bool:
    """True when the MP4 file at ``path`` has its top-level ``moov`` box whole (it can be played)."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        pos = 0
        while pos + 8 <= size:
            fh.seek(pos)
            head = fh.read(8)
            n, kind = int.from_bytes(head[:4], "big"), head[4:]
            if n == 1:
                n = int.from_bytes(fh.read(8), "big")
            elif n == 0:
                n = size - pos
            if n < 8:
                return False
            if kind == b"moov":
                return pos + n <= size
            pos += n
    return False


def _drop_unplayable(path: Path) -> None:
    if path.is_file() and not mp4_has_index(path):
        path.unlink()


class RecorderOptions(Protocol):
    """The settings ``mps run`` and ``mps sim`` share for their log (RunOptions, SimOptions)."""

    @property
    def command(self) -> str:
        """The command recorded in the metadata."""

    @property
    def recorder_config(self) -> Any:
        """The log settings (sim.recorder.RecorderConfig)."""

    @property
    def live_port(self) -> int | None:
        """Live view port, None = off."""

    @property
    def quiet(self) -> bool:
        """No lines on stderr."""


def open_recorder(
    stack: ExitStack, path: Path, scenario: Scenario, world: World, opts: RecorderOptions
) -> Recorder:
    """Open the run's MCAP inside ``stack``: scenario metadata, robots and terrain logged at t = 0.

    ``opts.live_port``: also serve the run live (sim.live.LiveServer on 127.0.0.1; 0 = any free port);
    unless ``opts.quiet``, one line on stderr says where.
    """
    import sys

    from sim.recorder import Recorder

    command = opts.command
    live = None
    if opts.live_port is not None:
        from sim.live import LiveServer

        live = LiveServer(port=opts.live_port)
        if not opts.quiet:
            print(
                f"{command}: live view on {live.url} (Foxglove: Open connection > Foxglove WebSocket)",
                file=sys.stderr,
            )
    try:
        rec = stack.enter_context(Recorder(path, config=opts.recorder_config, live=live))
    except BaseException:
        if live is not None:
            live.close()
        raise
    rec.write_metadata(
        "scenario",
        {
            "name": scenario.name,
            "seed": str(scenario.seed),
            "path": str(scenario.path or ""),
            "command": command,
        },
    )
    rec.log_robots(0.0, {n: world.kind(n) for n in world.robots})
    rec.log_terrain(0.0, world.terrain)
    return rec


def start_finalising(
    rec: Recorder | None, mcap: Path, hold: Any, t: float, interrupted: bool, failure: Exception | None
) -> Recorder:
    """The loop has ended: hold signals (``hold``, a models.signals.finalising) and log how it ended.

    Returns ``rec`` (known open from here on).

    When the recorder never opened (``rec`` None: stopped while the MCAP was being created) the
    partial file is removed and the stop goes on at once (the failure, else KeyboardInterrupt).
    """
    if rec is None:
        mcap.unlink(missing_ok=True)
        raise failure or KeyboardInterrupt()
    hold.__enter__()
    if interrupted:
        rec.log(t, "run interrupted (Ctrl-C or SIGTERM)", level="warning")
    elif failure is not None:
        rec.log(t, f"run failed: {failure}", level="error")
    return rec


def robot_overlay(world: World, poses: dict[str, Any], lines: list, extra_markers: list | None = None) -> Any:
    """Beacons above every robot (by kind) plus ``lines`` ((N, 3), rgba) for the video."""
    from sim.render import Overlay

    markers = []
    for n, p in poses.items():
        kind = world.kind(n)
        lift = 1.2 if kind == "ugv" else 0.8
        markers.append(((p.position[0], p.position[1], p.position[2] + lift), BEACON_COLOURS[kind]))
    markers.extend(extra_markers or [])
    return Overlay(markers=markers, lines=lines)
