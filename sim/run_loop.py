"""The shell ``mps run`` (sim.episode) and ``mps sim`` (sim.scripted) both run in, around one Runner.

What the two commands share lives here once: their common options (:class:`LoopOptions`), the input
checks before any physics (:func:`check_run_inputs`), the world and its followers
(:func:`build_world`), the logging callbacks at their rates (transforms, IMU, executed trails, video
frames, the progress bar: :class:`RunShell`), the interrupt / failure handling around the loop and the
tail that finalises the MCAP, writes ``summary.json`` with signals held and re-raises. Each command keeps
only what is its own: the task (sim.mission_task.MissionTask, sim.scripted.ScriptedTask), its extra
channels and its summary.

API::

    terrain = check_run_inputs(scenario, opts)            # follow name, terrain, UGV starts (bad input)
    world, followers = build_world(scenario, terrain, routes, render=opts.render, blocked=None)
    shell = RunShell(scenario, out_dir, world, opts, wall0, time_limit_reason="time_limit")
    with ExitStack() as stack:
        shell.drive(lambda: start(stack))                 # start opens shell.open_recorder(stack), ...
                                                          # and returns a reset Runner; the shell runs it
        rec = shell.finalise()                            # signals held, end logged; rec known open
        ...                                               # the command's closing log lines
    summary = shell.finish(lambda: {...})                 # summary.json, signals released, re-raise

``shell.stop_reason`` is the runner's end reason (``time_limit_reason`` for sim.runner.TIME_LIMIT),
``"interrupted"`` (SIGINT / SIGTERM, or an error a signal caused) or ``"failure"`` (an MpsError:
``shell.failure`` its text; re-raised by :meth:`RunShell.finish`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager, ExitStack, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from mission.scenario import Scenario
from models.errors import InputError, MpsError
from models.outputs import write_json
from models.signals import finalising, signals_received
from models.terrain import Terrain
from sim.recorder import RecorderConfig
from sim.render import RenderConfig
from sim.run_common import check_starts, open_recorder, open_video, robot_overlay, scenario_terrain, start_yaw
from sim.runner import TIME_LIMIT, RateCallback, Runner

if TYPE_CHECKING:
    from sim.recorder import Recorder
    from sim.world import World

Timer = Callable[[str], AbstractContextManager[None]]


@dataclass(frozen=True)
class LoopOptions:
    """The settings ``mps run`` and ``mps sim`` share (sim seconds and Hz unless noted).

    Attributes:
        duration_s: sim-time limit; None takes the scenario's ``run.time_limit_s``.
        render: write run.mp4 and /camera images.
        quiet: no progress bar on stderr.
        follow: robot the follow camera tracks; None = the first UGV, else the first robot.
        tf_hz, imu_hz, trail_hz, camera_hz: logging rates (each a whole number of control ticks).
        render_config, recorder_config: see sim.render / sim.recorder.
        live_port: serve the run live over the Foxglove WebSocket protocol on this port of 127.0.0.1
            while it runs (sim.live; 0 = any free port); None = no live view.
        command: the command line recorded in manifest.json and the MCAP metadata.

    """

    RATES: ClassVar[tuple[str, ...]] = ("tf_hz", "imu_hz", "trail_hz", "camera_hz")

    duration_s: float | None = None
    render: bool = True
    quiet: bool = False
    follow: str | None = None
    tf_hz: float = 50.0
    imu_hz: float = 50.0
    trail_hz: float = 1.0
    camera_hz: float = 2.0
    render_config: RenderConfig = field(default_factory=RenderConfig)
    recorder_config: RecorderConfig = field(default_factory=RecorderConfig)
    live_port: int | None = None
    command: str = "mps sim"

    def __post_init__(self) -> None:
        if self.duration_s is not None and not (
            isinstance(self.duration_s, int | float)
            and math.isfinite(self.duration_s)
            and self.duration_s > 0
        ):
            raise InputError(
                f"expected a positive number of seconds, got {self.duration_s!r}", field="--duration"
            )
        for key in self.RATES:
            v = getattr(self, key)
            if not (isinstance(v, int | float) and v > 0):
                raise InputError(f"expected a positive rate in Hz, got {v!r}", field=key)


def check_run_inputs(scenario: Scenario, opts: LoopOptions) -> Terrain:
    """The follow camera's robot, the scenario's terrain and the UGV starts, checked before any physics."""
    names = [a.name for a in scenario.agents]
    if opts.follow is not None and opts.follow not in names:
        raise InputError(f"no agent named {opts.follow!r}; agents: {names}", field="--follow")
    terrain = scenario_terrain(scenario)
    check_starts(scenario, terrain)
    return terrain


def follow_name(scenario: Scenario, opts: LoopOptions) -> str:
    """The follow camera's robot: ``opts.follow``, else the first UGV, else the first robot."""
    return opts.follow or next((a.name for a in scenario.agents if a.kind == "ugv"), scenario.agents[0].name)


def build_world(
    scenario: Scenario,
    terrain: Terrain,
    routes: Mapping[str, Sequence[tuple[float, float]]],
    *,
    render: bool,
    blocked: np.ndarray | None = None,
) -> tuple[World, dict[str, Any]]:
    """The world with every agent (facing the first point of its route) and the task markers; followers.

    One follower per robot (sim.follower; UAVs at their ``altitude``). The DEM texture only when there is a
    video (``render``).
    """
    from models.scene import RobotPlacement, SceneOptions, TaskMarker
    from sim.follower import make_follower
    from sim.world import World

    placements = [
        RobotPlacement(a.name, a.kind, a.start[0], a.start[1], start_yaw(a.start, list(routes[a.name])))
        for a in scenario.agents
    ]
    markers = [TaskMarker(t.name, t.kind, t.position[0], t.position[1], t.radius) for t in scenario.tasks]
    world = World.build(
        terrain, placements, markers, options=SceneOptions(terrain_texture=render), blocked=blocked
    )
    followers = {
        a.name: make_follower(world, a.name, speed=a.speed, altitude=a.altitude if a.kind == "uav" else None)
        for a in scenario.agents
    }
    return world, followers


def terrain_entry(terrain: Terrain) -> dict[str, Any]:
    """summary.json's ``terrain``: source name, cells (rows, cols), cell size (m)."""
    return {"source": terrain.name, "cells": list(terrain.shape), "cell_size_m": terrain.cell_size}


class RunShell:
    """The loop's shell of one ``mps run`` / ``mps sim`` (module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        out_dir: Path,
        world: World,
        opts: LoopOptions,
        wall0: float,
        *,
        time_limit_reason: str = TIME_LIMIT,
        timer: Timer | None = None,
    ) -> None:
        self.scenario = scenario
        self.out_dir = out_dir
        self.world = world
        self.opts = opts
        self.wall0 = wall0
        self.time_limit_reason = time_limit_reason
        self.timer: Timer = timer if timer is not None else (lambda _name: nullcontext())
        self.hold = finalising()  # from the loop's end until summary.json is written, signals wait
        self.rec: Recorder | None = None
        self.video: Any = None
        self.frames = 0
        self.trails: dict[str, list[tuple[float, float, float]]] = {n: [] for n in world.robots}
        self.stop_reason: str | None = None
        self.interrupted = False
        self.failure: str | None = None
        self.failure_exc: MpsError | None = None

    # -- opening -----------------------------------------------------------------------------------
    def open_recorder(self, stack: ExitStack) -> Recorder:
        """Open run.mcap inside ``stack`` (sim.run_common.open_recorder); kept for the tail."""
        self.rec = open_recorder(stack, self.out_dir / "run.mcap", self.scenario, self.world, self.opts)
        return self.rec

    def open_video(self, stack: ExitStack, render_config: RenderConfig) -> Any:
        """Open run.mp4 inside ``stack`` when rendering (sim.run_common.open_video); None otherwise."""
        if self.opts.render:
            self.video = open_video(
                stack, self.world, self.out_dir / "run.mp4", render_config, self.rec, self.opts.camera_hz
            )
        return self.video

    # -- the callbacks -----------------------------------------------------------------------------
    def pose_callbacks(self) -> list[RateCallback]:
        """/tf (``tf_hz``), /imu (``imu_hz``) and the executed trails (``trail_hz``) of every robot."""
        rec, opts, timer, robots = self.rec, self.opts, self.timer, self.world.robots
        assert rec is not None, "open the recorder first"

        def tf(world: World, t: float) -> None:
            with timer("recording"):
                poses = {n: world.pose(n) for n in robots}
                rec.log_transforms(t, {n: (p.position, p.quat) for n, p in poses.items()})

        def imu(world: World, t: float) -> None:
            with timer("recording"):
                for n in robots:
                    m = world.imu(n)
                    rec.log_imu(t, n, m.accel, m.gyro, m.orientation)

        def trails(world: World, t: float) -> None:
            with timer("recording"):
                for n in robots:
                    x, y, z = (float(v) for v in world.pose(n).position)
                    trail = self.trails[n]
                    trail.append((x, y, z))
                    if len(trail) >= 2:
                        rec.log_path(t, n, np.array(trail), planned=False)

        return [
            RateCallback(opts.tf_hz, tf, "tf"),
            RateCallback(opts.imu_hz, imu, "imu"),
            RateCallback(opts.trail_hz, trails, "trails"),
        ]

    def video_callback(
        self, follow: str, frame: Callable[[World, dict, float], tuple[Any, str]]
    ) -> RateCallback:
        """A video frame whenever the stream is due; ``frame(world, poses, t) -> (overlay, caption)``."""
        from sim.render import FollowTarget

        def shoot(world: World, t: float) -> None:
            video = self.video
            if video is None or not video.due(t):
                return
            with self.timer("render"):
                poses = {n: world.pose(n) for n in world.robots}
                fp = poses[follow]
                overlay, caption = frame(world, poses, t)
                video.submit(
                    t,
                    world.data.qpos,
                    follow=FollowTarget(tuple(fp.position), fp.yaw, follow),
                    overlay=overlay,
                    caption=caption,
                )
                self.frames += 1

        return RateCallback(self.world.rates.control_hz, shoot, "video")

    def overlay(self, poses: dict, lines: list, markers: list | None = None) -> Any:
        """The video overlay: beacons over every robot, ``lines`` ((N, 3), rgba), extra ``markers``."""
        return robot_overlay(self.world, poses, lines, markers)

    def progress_callback(self, bar: Any, state: Callable[[float], tuple[int, float | None]]) -> RateCallback:
        """The progress bar every tick: ``state(t) -> (done, estimated end s)`` (sim.progress)."""

        def update(world: World, t: float) -> None:
            bar.update_to(t, *state(t))

        return RateCallback(self.world.rates.control_hz, update, "progress")

    # -- the loop and its end ----------------------------------------------------------------------
    def drive(self, start: Callable[[], Runner]) -> None:
        """``start()`` (opens the outputs, returns a reset Runner), then run it to its end; catch the stop."""
        try:
            runner = start()
            reason = runner.run()
            self.stop_reason = self.time_limit_reason if reason == TIME_LIMIT else reason
        except KeyboardInterrupt:
            self.interrupted, self.stop_reason = True, "interrupted"
            if self.video is not None:
                self.video.abort()
        except MpsError as exc:
            if signals_received():  # an error a signal caused (inside a C call): the signal's stop
                self.interrupted, self.stop_reason = True, "interrupted"
            else:
                self.failure, self.failure_exc, self.stop_reason = str(exc), exc, "failure"

    def finalise(self) -> Recorder:
        """The loop has ended: hold signals and log how (sim.run_common.start_finalising)."""
        from sim.run_common import start_finalising

        return start_finalising(
            self.rec,
            self.out_dir / "run.mcap",
            self.hold,
            self.world.time_s,
            self.interrupted,
            self.failure_exc,
        )

    def outcome(self, wall: float) -> dict[str, Any]:
        """The summary fields every run has: how it ended, sim and ``wall`` time (s), video frames."""
        sim_t = self.world.time_s
        return {
            "stop_reason": self.stop_reason,
            "interrupted": self.interrupted,
            "failure": self.failure,
            "sim_time_s": round(sim_t, 4),
            "wall_time_s": round(wall, 3),
            "real_time_factor": round(sim_t / wall, 3) if wall > 0 else None,
            "video_frames": self.frames,
        }

    def wall_s(self) -> float:
        """Wall seconds since the command started."""
        return time.perf_counter() - self.wall0

    def finish(self, summarise: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """Write ``summarise()`` as summary.json, release the signals, re-raise the stop; the summary."""
        try:
            summary = summarise()
            write_json(self.out_dir / "summary.json", summary)
        finally:
            self.hold.__exit__(None, None, None)
        if self.interrupted:
            raise KeyboardInterrupt
        if self.failure_exc is not None:
            raise self.failure_exc
        return summary


__all__ = [
    "LoopOptions",
    "RunShell",
    "build_world",
    "check_run_inputs",
    "follow_name",
    "terrain_entry",
]
