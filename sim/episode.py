"""The ``mps run`` episode: plan with IACA, execute in MuJoCo under the mission task, log everything.

API::

    scenario = load_scenario("examples/run_crossing.toml")   # or builtin_scenario()
    summary = run_mission(scenario, Path("out"), RunOptions(render=False))

The loop (DESIGN.md data flow step 6; the rules live in :class:`sim.mission_task.MissionTask`)::

    plan = plan_mission(scenario)               # IACA + A* + situation assessment + CBCA
    world = World.build(terrain, robots, task markers)
    task.initialize_episode(world)
    while task.stop_reason is None and t < time limit:
        log transforms / IMU / trails / video frames (at their rates)
        task.before_step(world)                 # followers write controls (50 Hz)
        world.step_control()                    # 10 physics steps of 2 ms
        task.after_step(world)                  # completion, failures, CBCA + SA at the mission tick
        events -> /allocation, /cbca, /tasks, /paths/<agent>, /log

Outputs in ``out``: ``run.mcap`` (channels in docs/run.md), ``run.mp4`` (overview + follow view,
unless ``render`` is off), ``summary.json`` (SCENARIO.md plus documented extras) and ``map.png``
(the plan.png figure of mission.plot with the executed trails on top). The run's wall time is split
into sections (physics, control, lidar, perception, planning, recording, render) by
:class:`SectionTimer`; they go into ``summary.json`` under ``timing_s``.

The folder belongs to this run (models.outputs.RunFolder): the files it owns are removed before it
starts and ``manifest.json`` is written last. SIGINT or SIGTERM (models.signals) at any moment: during
start-up or planning nothing but the manifest is written; from the moment the MCAP is open the MCAP is
finalised and a summary marked ``interrupted`` is written before the KeyboardInterrupt goes on; once
the outputs are being finalised further signals wait until they are written. A PhysicsError does the
same with ``failure`` set and is re-raised. Exit status (scripts/cmd_run.py): 0 when every task was
completed, 1 otherwise, 130 on an interrupt.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.scenario import Scenario, load_scenario
from models.errors import InputError, MpsError
from models.outputs import RUN_OUTPUTS, RunFolder, atomic_path, check_out_dir, write_json
from models.signals import finalising, interrupts, signals_received
from sim.mission_task import MissionConfig, MissionTask
from sim.recorder import Recorder, RecorderConfig, TaskState
from sim.render import RenderConfig
from sim.run_common import (
    ROUTE_COLOURS,
    check_starts,
    open_recorder,
    open_video,
    robot_overlay,
    round_or_none,
    route_line,
    scenario_terrain,
    start_finalising,
    start_yaw,
)

if TYPE_CHECKING:
    from sim.world import World

SUPPORTED_CONTROLLERS = ("astar", "a2c", "dqn", "q", "ga")
"""UGV controllers ``mps run`` drives: A* routes; a learned policy (policies.load_policy) that picks
the next cell from the UGV's sensed tau; or the GA local planner (sim.mission_task.GaDriver) stepping
0.5..1 m at a time over the sensed sector taus. The last two need sensing on (docs/run.md)."""
POLICY_CONTROLLERS = ("a2c", "dqn", "q", "ga")
SECTIONS = ("physics", "control", "lidar", "perception", "planning", "recording", "render")
EVENT_SCHEMA = {
    "allocation": {
        "title": "mps.Allocation",
        "type": "object",
        "description": "Task bundles per agent (execution order): the plan's, then each re-auction.",
    },
    "cbca": {
        "title": "mps.CbcaEvent",
        "type": "object",
        "description": "A live CBCA conflict, repair (replan), hold or promotion between UGVs.",
    },
    "mission": {
        "title": "mps.MissionEvent",
        "type": "object",
        "description": "A task completion, a failure or a UGV-UGV collision.",
    },
}


def builtin_scenario() -> Scenario:
    """The built-in default scenario (package data ``mission/scenarios/default.toml``)."""
    ref = resources.files("mission").joinpath("scenarios", "default.toml")
    with resources.as_file(ref) as path:
        if not Path(path).is_file():
            raise InputError("the built-in scenario is missing from the package", path=str(path))
        return load_scenario(path)


@dataclass(frozen=True)
class RunOptions:
    """Settings of one ``mps run`` (sim seconds and Hz unless noted).

    Attributes:
        duration_s: sim-time limit; None takes the scenario's ``run.time_limit_s``.
        render: write run.mp4 and /camera images.
        quiet: no progress bar.
        follow: robot of the follow camera; None = the first UGV, else the first robot.
        tf_hz, imu_hz, trail_hz, camera_hz: logging rates (each a whole number of control ticks).
        sensing: every UGV carries a LiDAR (sim.sensing.TerrainSensor, preset ``lidar``) that scans
            at the world's LiDAR rate (10 Hz) into its local elevation map of ``local_map_cells``
            square cells; point clouds are logged at ``cloud_hz`` and the sensed tau grid at
            ``tau_hz`` (the LiDAR rate caps both). ``tau_table_steps`` (degrees, metres) is the node
            spacing of the fuzzy model's lookup table for the sensed tau: (0.1, 0.0005) builds in
            about 0.5 s instead of about 6 s for the default (0.02, 0.0001), within 0.005 of it
            (docs/run.md); None keeps mission.fuzzy's default.
        mission: the mission rules' settings (sim.mission_task.MissionConfig).
        render_config, recorder_config: see sim.render / sim.recorder.
        live_port: serve the run live over the Foxglove WebSocket protocol on this port of
            127.0.0.1 while it runs (sim.live; 0 = any free port); None = no live view.
        command: the command line recorded in manifest.json and the MCAP metadata.

    """

    duration_s: float | None = None
    render: bool = True
    quiet: bool = False
    follow: str | None = None
    tf_hz: float = 25.0
    imu_hz: float = 25.0
    trail_hz: float = 2.0
    camera_hz: float = 1.0
    sensing: bool = True
    lidar: str = "light"
    cloud_hz: float = 2.0
    tau_hz: float = 1.0
    local_map_cells: int = 48
    tau_table_steps: tuple[float, float] | None = (0.1, 0.0005)
    mission: MissionConfig = field(default_factory=MissionConfig)
    render_config: RenderConfig = field(default_factory=lambda: RenderConfig(width=480, height=368, fps=10.0))
    recorder_config: RecorderConfig = field(default_factory=RecorderConfig)
    live_port: int | None = None
    command: str = "mps run"

    def __post_init__(self) -> None:
        if self.duration_s is not None and not (
            isinstance(self.duration_s, int | float)
            and math.isfinite(self.duration_s)
            and self.duration_s > 0
        ):
            raise InputError(
                f"expected a positive number of seconds, got {self.duration_s!r}", field="--duration"
            )
        for key in ("tf_hz", "imu_hz", "trail_hz", "camera_hz", "cloud_hz", "tau_hz"):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and v > 0):
                raise InputError(f"expected a positive rate in Hz, got {v!r}", field=key)


class SectionTimer:
    """Wall seconds spent per named section (``with timer("physics"): ...``)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = dict.fromkeys(SECTIONS, 0.0)

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        """Time the block into section ``name``."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    def shares(self, total_s: float) -> dict[str, float]:
        """Each section's fraction of ``total_s`` (wall seconds)."""
        return {k: round(v / total_s, 4) if total_s > 0 else 0.0 for k, v in self.seconds.items()}


def _check_controllers(scenario: Scenario, sensing: bool) -> None:
    for a in scenario.agents:
        if a.kind != "ugv":
            continue
        at_path, at_field = str(scenario.path or "<scenario>"), f"agents[{a.id}].controller"
        if a.controller not in SUPPORTED_CONTROLLERS:
            raise InputError(
                f"UGV {a.name!r} has controller {a.controller!r}; `mps run` drives "
                f"{list(SUPPORTED_CONTROLLERS)}",
                path=at_path,
                field=at_field,
            )
        if a.controller in POLICY_CONTROLLERS and not sensing:
            raise InputError(
                f"UGV {a.name!r} is driven by {a.controller!r}, which reads the LiDAR's "
                "sensed tau; expected sensing on (drop --no-lidar)",
                path=at_path,
                field=at_field,
            )


def _load_policies(scenario: Scenario) -> dict[str, Any]:
    from policies.policy import load_policy
    from sim.mission_task import GaDriver

    out = {
        a.name: GaDriver() if a.controller == "ga" else load_policy(a.controller)
        for a in scenario.agents
        if a.kind == "ugv" and a.controller in POLICY_CONTROLLERS
    }
    for name, pol in out.items():
        # the mission runner builds eq. 3.20's state (sim/mission_task.py); a patch-state model
        # (the shipped DQN) runs in mps eval / mps validate only, until the runner builds that state too
        variant = getattr(pol, "variant", "thesis")
        if variant != "thesis":
            raise InputError(
                f"UGV {name!r}: the {pol.name} weights read the {variant!r} state; mps run feeds "
                "policies the thesis state (eq. 3.20); expected a2c, q or thesis-state weights",
                field="controller",
            )
    return out


def run_mission(scenario: Scenario, out_dir: Path, options: RunOptions | None = None) -> dict[str, Any]:
    """Plan and execute ``scenario`` in physics; write the outputs in ``out_dir``; return the summary."""
    with interrupts():
        return _run_mission(scenario, out_dir, options or RunOptions())


def _run_mission(scenario: Scenario, out_dir: Path, opts: RunOptions) -> dict[str, Any]:
    """run_mission's body: the input checks, then the run inside its claimed folder."""
    wall0 = time.perf_counter()
    timer = SectionTimer()
    _check_controllers(scenario, opts.sensing)
    policies = _load_policies(scenario)
    if opts.follow is not None and opts.follow not in [a.name for a in scenario.agents]:
        raise InputError(
            f"no agent named {opts.follow!r}; agents: {[a.name for a in scenario.agents]}", field="--follow"
        )
    terrain = scenario_terrain(scenario)
    check_starts(scenario, terrain)
    out_dir = check_out_dir(out_dir)
    with RunFolder(out_dir, opts.command, RUN_OUTPUTS):  # makes and claims the folder
        # [comm] transport = "zenoh": one process per agent, ended on every exit path (sim.distributed)
        from sim.distributed.session import agent_processes

        with agent_processes(scenario, out_dir) as dist:
            return _execute(scenario, out_dir, opts, terrain, policies, timer, wall0, dist)


def _execute(
    scenario: Scenario,
    out_dir: Path,
    opts: RunOptions,
    terrain: Any,
    policies: dict[str, Any],
    timer: SectionTimer,
    wall0: float,
    dist: Any = None,
) -> dict[str, Any]:
    """Plan, build the world and run the loop (module docstring); write the outputs.

    ``dist``: the agent processes of a distributed run (sim.distributed.session); the world
    participant then stands in for the MissionTask.
    """
    from mission.plan import plan_mission, plan_to_json
    from models.scene import RobotPlacement, SceneOptions, TaskMarker
    from sim.follower import make_follower
    from sim.progress import MissionProgress, planned_end_s, remaining_end_s
    from sim.render import FollowTarget
    from sim.world import World

    root_rng = np.random.default_rng(scenario.seed)
    with timer("planning"):
        plan = plan_mission(scenario, rng=root_rng, terrain=terrain)
    live_rng = root_rng.spawn(1)[0]  # after the plan's five streams: its own, from the same seed
    limit = opts.duration_s if opts.duration_s is not None else scenario.run.time_limit_s

    def first_target(name: str) -> list[tuple[float, float]]:
        return list(plan.agents[name].path[1:])

    placements = [
        RobotPlacement(a.name, a.kind, a.start[0], a.start[1], start_yaw(a.start, first_target(a.name)))
        for a in scenario.agents
    ]
    markers = [TaskMarker(t.name, t.kind, t.position[0], t.position[1], t.radius) for t in scenario.tasks]
    look = SceneOptions(terrain_texture=opts.render)  # the DEM texture only when there is a video
    world = World.build(terrain, placements, markers, options=look, blocked=plan.grid.blocked)
    followers = {}
    for a in scenario.agents:
        altitude = a.altitude if a.kind == "uav" else None
        followers[a.name] = make_follower(world, a.name, speed=a.speed, altitude=altitude)
    sensors = _make_sensors(world, scenario, opts)
    if dist is not None:  # the world participant of a distributed run
        task = dist.world(
            plan, followers, mission=opts.mission, rng=live_rng, sensors=sensors, policies=policies
        )
    else:
        task = MissionTask(
            plan,
            followers,
            config=opts.mission,
            rng=live_rng,
            timer=timer,
            sensors=sensors,
            policies=policies,
        )
    lidar_rng = live_rng.spawn(1)[0]
    lidar_every = world.rates.lidar_every
    scans_per_cloud = max(1, round(world.rates.lidar_hz / opts.cloud_hz))
    scans_per_tau = max(1, round(world.rates.lidar_hz / opts.tau_hz))
    n_scans = 0
    ctrl_dt = world.rates.control_dt
    every = {k: max(1, round(1.0 / (getattr(opts, k) * ctrl_dt))) for k in ("tf_hz", "imu_hz", "trail_hz")}
    trails: dict[str, list[tuple[float, float, float]]] = {n: [] for n in world.robots}
    lines: dict[str, tuple[np.ndarray, tuple]] = {}
    kinds = {a.name: a.kind for a in scenario.agents}
    lifts = {a.name: (a.altitude if a.kind == "uav" else 0.15) for a in scenario.agents}
    stop_reason, failure, failure_exc, interrupted, frames = None, None, None, False, 0

    def task_states() -> list[TaskState]:
        out = []
        for tk in scenario.tasks:
            state, agent = task.task_state(tk.name)
            z = float(terrain.height_at(*tk.position))
            out.append(
                TaskState(tk.name, tk.kind, tk.position[0], tk.position[1], z, tk.radius, state, agent)
            )
        return out

    tasks_logged = [0]  # tasks done so far, as /mission reports them (tasks_done: a plottable count)

    def drain(rec: Recorder) -> None:
        tasks_changed = False
        for t_ev, kind, payload in task.drain_events():
            if kind == "path":
                name = payload["agent"]
                line = route_line(terrain, [tuple(p) for p in payload["xy"]], lifts[name])
                if len(line) >= 2:
                    rec.log_path(t_ev, name, line, planned=True, colour=ROUTE_COLOURS[kinds[name]][:3])
                    lines[name] = (line, ROUTE_COLOURS[kinds[name]])
                else:
                    lines.pop(name, None)
            elif kind == "allocation":
                rec.log_json("/allocation", t_ev, payload, EVENT_SCHEMA["allocation"])
                rec.log(t_ev, f"allocation ({payload['reason']}): {payload['bundles']}")
                tasks_changed = True
            elif kind == "cbca":
                rec.log_json("/cbca", t_ev, payload, EVENT_SCHEMA["cbca"])
                if payload["kind"] in ("conflict", "replan", "replan_failed"):
                    rec.log(t_ev, f"CBCA {payload['kind']}: {payload['agents']} {payload['detail']}")
            elif kind == "log":
                rec.log(t_ev, payload["text"], level=payload["level"])
            else:  # task, failure, collision
                if kind == "task" and payload.get("state") == "done":
                    tasks_logged[0] += 1
                event = {"event": kind, **payload, "tasks_done": tasks_logged[0]}
                rec.log_json("/mission", t_ev, event, EVENT_SCHEMA["mission"])
                level = "info" if kind == "task" else "warning"
                rec.log(t_ev, f"{kind}: {json.dumps(payload)}", level=level)
                tasks_changed = True
        if tasks_changed:
            rec.log_tasks(world.time_s, task_states())

    hold = finalising()  # from the loop's end until summary.json is written, signals wait
    rec = video = None
    with ExitStack() as stack:
        try:
            rec = open_recorder(stack, out_dir / "run.mcap", scenario, world, opts)
            rec.log_json("/plan", 0.0, plan_to_json(plan), {"title": "mps.Plan", "type": "object"})
            _log_blocked(rec, plan.grid)
            follow = opts.follow or next(
                (a.name for a in scenario.agents if a.kind == "ugv"), scenario.agents[0].name
            )
            video = None
            if opts.render:
                video = open_video(stack, world, out_dir / "run.mp4", opts.render_config, rec, opts.camera_hz)
            speeds = {a.name: a.speed for a in scenario.agents}
            planned = planned_end_s(plan, speeds)
            bar = stack.enter_context(
                MissionProgress(
                    planned, limit, len(scenario.tasks), quiet=opts.quiet, desc=f"mps run {scenario.name}"
                )
            )
            tick = 0
            task.initialize_episode(world)
            with timer("recording"):
                drain(rec)
                rec.log_tasks(0.0, task_states())
            while True:
                t = world.time_s
                with timer("recording"):
                    if tick % every["tf_hz"] == 0:
                        poses = {n: world.pose(n) for n in world.robots}
                        rec.log_transforms(t, {n: (p.position, p.quat) for n, p in poses.items()})
                    if tick % every["imu_hz"] == 0:
                        for n in world.robots:
                            imu = world.imu(n)
                            rec.log_imu(t, n, imu.accel, imu.gyro, imu.orientation)
                    if tick % every["trail_hz"] == 0:
                        for n in world.robots:
                            x, y, z = (float(v) for v in world.pose(n).position)
                            trails[n].append((x, y, z))
                            if len(trails[n]) >= 2:
                                rec.log_path(t, n, np.array(trails[n]), planned=False)
                if video is not None and video.due(t):
                    with timer("render"):
                        poses = {n: world.pose(n) for n in world.robots}
                        fp = poses[follow]
                        done = [
                            (
                                (
                                    *task.tasks[k].position,
                                    float(terrain.height_at(*task.tasks[k].position)) + 0.6,
                                ),
                                (0.1, 0.9, 0.2, 1.0),
                            )
                            for k in task.done_at
                        ]
                        trail_lines = [
                            (np.array(pts), TRAIL_RGBA) for pts in trails.values() if len(pts) >= 2
                        ]
                        overlay = robot_overlay(world, poses, [*trail_lines, *lines.values()], done)
                        n_done = len(task.done_at)
                        video.submit(
                            t,
                            world.data.qpos,
                            follow=FollowTarget(tuple(fp.position), fp.yaw, follow),
                            overlay=overlay,
                            caption=f"{scenario.name}  t = {t:5.1f} s  tasks {n_done}/{len(scenario.tasks)}",
                        )
                        frames += 1
                busy = {n for n, st in task.agents.items() if st.bundle and not st.failed}
                bar.update_to(t, len(task.done_at), remaining_end_s(t, followers, speeds, busy))
                if task.stop_reason is not None:
                    stop_reason = task.stop_reason
                    break
                if t >= limit - 1e-9:
                    stop_reason = "time_limit"
                    break
                with timer("control"):
                    task.before_step(world)
                with timer("physics"):
                    world.step_control()
                with timer("control"):
                    task.after_step(world)
                if sensors and (tick + 1) % lidar_every == 0:
                    n_scans += 1
                    _sense(
                        rec, timer, world, task, sensors, lidar_rng, n_scans, scans_per_cloud, scans_per_tau
                    )
                if task.events:
                    with timer("recording"):
                        drain(rec)
                tick += 1
        except KeyboardInterrupt:
            interrupted, stop_reason = True, "interrupted"
            if video is not None:
                video.abort()
        except MpsError as exc:
            if signals_received():  # an error a signal caused (inside a C call): the signal's stop
                interrupted, stop_reason = True, "interrupted"
            else:
                failure, failure_exc, stop_reason = str(exc), exc, "failure"
        rec = start_finalising(rec, out_dir / "run.mcap", hold, world.time_s, interrupted, failure_exc)
        with contextlib.suppress(MpsError):
            drain(rec)
        rec.log(
            world.time_s, f"mission ended: {stop_reason}; tasks {len(task.done_at)}/{len(scenario.tasks)}"
        )
    try:
        wall = time.perf_counter() - wall0
        summary = _summary(
            scenario, plan, task, world, stop_reason, interrupted, failure, wall, frames, opts, timer
        )
        summary["timing_s"]["total"] = round(wall, 3)
        if dist is not None:
            dist.add_to_summary(summary)
        if video is not None:  # the render process (in parallel): wall s drawing, CPU s by part
            summary["render_worker_busy_s"] = round(video.worker_busy_s, 3)
            summary["render_worker_cpu_s"] = video.worker_cpu_s
        summary["outputs"]["mp4"] = "run.mp4" if (out_dir / "run.mp4").is_file() else None
        try:
            from mission.plot import plan_figure

            with atomic_path(out_dir / "map.png") as tmp:
                _draw_map(plan_figure(plan), plan, task, trails, tmp)
        except MpsError:
            summary["outputs"]["map"] = None
        write_json(out_dir / "summary.json", summary)
    finally:
        hold.__exit__(None, None, None)
    if interrupted:
        raise KeyboardInterrupt
    if failure_exc is not None:
        raise failure_exc
    return summary


def _make_sensors(world: World, scenario: Scenario, opts: RunOptions) -> dict[str, Any]:
    """One TerrainSensor per UGV (sim.sensing), or none when sensing is off."""
    if not opts.sensing:
        return {}
    from dataclasses import replace

    from mission.fuzzy import FuzzyConfig, FuzzyModel
    from sim.sensing import TerrainSensor

    cfg = FuzzyConfig()
    if opts.tau_table_steps is not None:
        slope_step, rough_step = opts.tau_table_steps
        cfg = replace(cfg, table_steps=(float(slope_step), float(rough_step)))
    model = FuzzyModel(cfg)
    n = int(opts.local_map_cells)
    return {
        a.name: TerrainSensor(world, a.name, lidar=opts.lidar, map_shape=(n, n), model=model)
        for a in scenario.agents
        if a.kind == "ugv"
    }


def _sense(
    rec: Recorder,
    timer: SectionTimer,
    world: World,
    task: MissionTask,
    sensors: dict[str, Any],
    rng: np.random.Generator,
    k: int,
    cloud_every: int,
    tau_every: int,
) -> None:
    """One LiDAR tick: every working UGV scans into its map; clouds and tau grids at their rates.

    A failed UGV, or one parked with nothing left to do (no bundle, under 5 cm/s), does not scan.
    """
    t = world.time_s
    for name, sensor in sensors.items():
        st = task.agents[name]
        if st.failed or (not st.bundle and float(np.hypot(*world.twist(name).linear[:2])) < 0.05):
            continue
        with timer("lidar"):
            scan = sensor.update(rng)
        if k % cloud_every == 0:
            with timer("recording"):
                rec.log_point_cloud(t, name, scan)
        if k % tau_every == 0:
            with timer("perception"):
                tau = sensor.tau()
            with timer("recording"):
                _log_tau(rec, t, name, sensor.map, tau, float(world.pose(name).position[2]) - 0.15)


def _log_tau(rec: Recorder, t: float, name: str, lmap: Any, tau: np.ndarray, z: float) -> None:
    """Log /tau/<agent>: the sensed tau (0..1, NaN unknown) of the UGV's local map as a foxglove Grid.

    The grid lies flat at height ``z`` (metres: just under the robot), its south-west corner at the
    map's origin.
    """
    from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Pose, Vector2

    from sim.recorder import _quat, _stamp, _vec3

    x0, y0 = lmap.origin_xy
    data = np.ascontiguousarray(tau, dtype="<f4")
    msg = Grid(
        timestamp=_stamp(t),
        frame_id="world",
        pose=Pose(position=_vec3((x0, y0, z)), orientation=_quat((1, 0, 0, 0))),
        column_count=int(data.shape[1]),
        cell_size=Vector2(x=lmap.cell_size, y=lmap.cell_size),
        row_stride=int(data.shape[1]) * 4,
        cell_stride=4,
        fields=[PackedElementField(name="tau", offset=0, type=PackedElementFieldNumericType.Float32)],
        data=data.tobytes(),
    )
    rec.log_message(f"/tau/{name}", t, msg)


TRAIL_RGBA = (1.0, 1.0, 1.0, 0.85)
"""Executed trails in the video (white; planned routes keep their kind colour)."""


def _log_blocked(rec: Recorder, grid: Any) -> None:
    """Log /grid/blocked: the occupancy grid (1 = blocked for UGVs) as a foxglove Grid."""
    from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Pose, Vector2

    from sim.recorder import _quat, _stamp, _vec3

    data = np.ascontiguousarray(grid.blocked.astype(np.uint8) * 255)
    cols = data.shape[1]
    msg = Grid(
        timestamp=_stamp(0.0),
        frame_id="world",
        pose=Pose(position=_vec3((0.0, 0.0, 0.0)), orientation=_quat((1, 0, 0, 0))),
        column_count=cols,
        cell_size=Vector2(x=grid.cell_size, y=grid.cell_size),
        row_stride=cols,
        cell_stride=1,
        fields=[PackedElementField(name="blocked", offset=0, type=PackedElementFieldNumericType.Uint8)],
        data=data.tobytes(),
    )
    rec.log_message("/grid/blocked", 0.0, msg)


def _summary(
    scenario: Scenario,
    plan: Any,
    task: MissionTask,
    world: World,
    stop_reason: str | None,
    interrupted: bool,
    failure: str | None,
    wall: float,
    frames: int,
    opts: RunOptions,
    timer: SectionTimer,
) -> dict[str, Any]:
    sim_t = world.time_s
    mission_t = task.mission_time_s if task.mission_time_s is not None else sim_t
    # what drove each robot: a UGV's scenario controller; a UAV flies straight legs
    controllers = {a.name: a.controller if a.kind == "ugv" else "straight" for a in scenario.agents}
    agents = {}
    for n, st in task.agents.items():
        agents[n] = {
            "kind": st.kind,
            "controller": controllers[n],
            "completed": list(st.completed),
            "distance_m": round(st.distance_m, 3),
            "max_roll_deg": round(st.max_roll_deg, 2),
            "max_pitch_deg": round(st.max_pitch_deg, 2),
            "tipped": st.tipped,
            "stuck": st.stuck,
            "collisions": st.collisions,
            "failed": st.failed,
            "failure": st.failure,
            "failed_at_s": round_or_none(st.failed_at_s),
            "final_bundle": list(st.bundle),
            "final_position": [round(float(v), 3) for v in world.pose(n).position],
        }
    failures = [
        {"agent": n, "reason": st.failure, "time_s": round_or_none(st.failed_at_s)}
        for n, st in task.agents.items()
        if st.failed
    ]
    plan_reruns = len(plan.reruns)
    done = len(task.done_at)
    return {
        "scenario": scenario.name,
        "seed": scenario.seed,
        "tasks_total": len(scenario.tasks),
        "tasks_completed": done,
        "mission_time_s": round(mission_t, 3),
        "wall_time_s": round(wall, 3),
        "allocation": {n: list(ap.bundle) for n, ap in plan.agents.items() if ap.bundle},
        "reruns": plan_reruns + task.sa_reruns,
        "min_ugv_separation_m": round_or_none(task.min_ugv_separation_m),
        "agents": agents,
        # extras (docs/run.md)
        "command": "run",
        "success": done == len(scenario.tasks) and not interrupted and failure is None,
        "stop_reason": stop_reason,
        "interrupted": interrupted,
        "failure": failure,
        "failures": failures,
        "unassigned": sorted(set(task.unassigned) - set(task.done_at)),
        "tasks": {
            tk.name: {
                "state": task.task_state(tk.name)[0],
                "agent": task.done_by.get(tk.name) or task.task_state(tk.name)[1],
                "done_at_s": round_or_none(task.done_at.get(tk.name)),
            }
            for tk in scenario.tasks
        },
        "plan_reruns": plan_reruns,
        "reauctions": task.reauctions,
        "cbca": {**task.cbca_totals, "keep_out_stops": task.safety_stops},
        "policy": {
            "agents": {n: p.name for n, p in task.policies.items()},
            "decisions": task.policy_decisions,
            "overrides": task.policy_overrides,
        },
        "mission_tick_s": round(task.tick_s, 4),
        "sim_time_s": round(sim_t, 4),
        "real_time_factor": round(sim_t / wall, 3) if wall > 0 else None,
        "video_frames": frames,
        "render": opts.render,
        "timing_s": {k: round(v, 3) for k, v in timer.seconds.items()},
        "terrain": {
            "source": world.terrain.name,
            "cells": list(world.terrain.shape),
            "cell_size_m": world.terrain.cell_size,
        },
        "outputs": {
            "mcap": "run.mcap",
            "mp4": "run.mp4" if opts.render else None,
            "summary": "summary.json",
            "map": "map.png",
        },
    }


def _draw_map(fig: Any, plan: Any, task: MissionTask, trails: dict, out: Path) -> None:
    """map.png: the plan figure with the executed trails (white-edged) and done tasks on top."""
    from mission.plot import agent_colours

    ax = fig.axes[0]
    colours = agent_colours(plan)
    for n, pts in trails.items():
        if len(pts) >= 2:
            xy = np.array(pts)[:, :2]
            ax.plot(xy[:, 0], xy[:, 1], color="white", lw=3.6, alpha=0.9, zorder=6)
            ax.plot(xy[:, 0], xy[:, 1], color=colours[n], lw=1.8, zorder=7)
            ax.plot(*xy[-1], marker="o", ms=6, mfc=colours[n], mec="black", zorder=8)
        st = task.agents[n]
        if st.failed:
            ax.plot(*np.array(pts[-1][:2]), marker="x", ms=12, mew=3, color="black", zorder=9)
    for name in task.done_at:
        x, y = task.tasks[name].position
        ax.plot(x, y, marker="o", ms=14, mfc="none", mec="#00c000", mew=2.0, zorder=9)
    from matplotlib.lines import Line2D

    old = ax.get_legend()
    handles = list(old.legend_handles) if old is not None else []
    labels = [t.get_text() for t in old.get_texts()] if old is not None else []
    handles += [
        Line2D([], [], color="grey", lw=1.8),
        Line2D([], [], ls="none", marker="o", ms=10, mfc="none", mec="#00c000", mew=2.0),
        Line2D([], [], ls="none", marker="x", ms=9, mew=2.5, color="black"),
    ]
    labels += ["executed trail", "task done", "agent failed"]
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    done = len(task.done_at)
    lines = [f"executed: {done}/{len(task.tasks)} tasks done", f"end: {task.stop_reason}"]
    lines += [f"re-auctions: {len(task.reauctions)}", f"CBCA repairs: {task.cbca_totals['replans']}"]
    lines += [f"{n} failed: {st.failure}" for n, st in task.agents.items() if st.failed]
    ax.text(1.02, 0.0, "\n".join(lines), transform=ax.transAxes, va="bottom", ha="left", fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
