"""The ``mps run`` episode: plan with IACA, execute in MuJoCo under the mission task, log everything.

API::

    scenario = load_scenario("examples/run_crossing.toml")   # or builtin_scenario()
    summary = run_mission(scenario, Path("out"), RunOptions(render=False))

The loop (DESIGN.md data flow step 6; the rules live in :class:`sim.mission_task.MissionTask`, the
stepping in sim.runner.Runner, the shell it shares with ``mps sim`` in sim.run_loop)::

    plan = plan_mission(scenario)               # IACA + A* + situation assessment + CBCA
    world, followers = build_world(scenario, terrain, routes, blocked=plan.grid.blocked)
    runner = Runner(world, task, callbacks, max_time_s=time limit, timer=timer)
    runner.reset()                              # task.initialize_episode(world), the tick-0 callbacks
    runner.run()                                # per control tick (50 Hz):
        task.before_step(world)                 #   followers write controls
        world.step_control()                    #   10 physics steps of 2 ms
        task.after_step(world)                  #   completion, failures, CBCA + SA at the mission tick
        callbacks: LiDAR (10 Hz) -> /lidar, /tau; events -> /allocation, /cbca, /mission, /tasks,
                   /paths/<agent>, /log (sim.mission_logs); /tf, /imu, trails, video frames, progress
        task.termination(world) or time_limit   # the end

Outputs in ``out``: ``run.mcap`` (channels in docs/run.md), ``run.mp4`` (overview + follow view,
unless ``render`` is off), ``summary.json`` (SCENARIO.md plus documented extras) and ``map.png``
(the plan.png figure of mission.plot with the executed trails on top; both in sim.mission_outputs).
The run's wall time is split into sections (physics, control, lidar, perception, planning, recording,
render) by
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
import time
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from mission.names import scenario_controllers, sensing_controllers
from mission.scenario import Scenario, load_scenario
from models.errors import InputError, MpsError
from models.outputs import RUN_OUTPUTS, RunFolder, atomic_path, check_out_dir
from models.signals import interrupts
from sim.mission_logs import LidarLog, MissionLog, log_blocked
from sim.mission_outputs import draw_map, mission_summary
from sim.mission_state import MissionConfig
from sim.mission_task import MissionTask
from sim.render import RenderConfig
from sim.run_loop import LoopOptions, RunShell, build_world, check_run_inputs, follow_name
from sim.runner import RateCallback, Runner

if TYPE_CHECKING:
    from sim.world import World

SECTIONS = ("physics", "control", "lidar", "perception", "planning", "recording", "render")


def builtin_scenario() -> Scenario:
    """The built-in default scenario (package data ``mission/scenarios/default.toml``)."""
    ref = resources.files("mission").joinpath("scenarios", "default.toml")
    with resources.as_file(ref) as path:
        if not Path(path).is_file():
            raise InputError("the built-in scenario is missing from the package", path=str(path))
        return load_scenario(path)


@dataclass(frozen=True)
class RunOptions(LoopOptions):
    """Settings of one ``mps run``: sim.run_loop.LoopOptions with its own defaults, and the mission's.

    The shared ones (duration, render, quiet, follow, the logging rates, render and recorder configs,
    live view, command) are documented on LoopOptions; ``mps run`` logs /tf and /imu at 25 Hz, trails
    at 2 Hz, camera images at 1 Hz, and renders 480x368 at 10 fps.

    Attributes:
        sensing: every UGV carries a LiDAR (sim.sensing.TerrainSensor, preset ``lidar``) that scans
            at the world's LiDAR rate (10 Hz) into its local elevation map of ``local_map_cells``
            square cells; point clouds are logged at ``cloud_hz`` and the sensed tau grid at
            ``tau_hz`` (the LiDAR rate caps both). ``tau_table_steps`` (degrees, metres) is the node
            spacing of the fuzzy model's lookup table for the sensed tau: (0.1, 0.0005) builds in
            about 0.5 s instead of about 6 s for the default (0.02, 0.0001), within 0.005 of it
            (docs/run.md); None keeps mission.fuzzy's default.
        mission: the mission rules' settings (sim.mission_state.MissionConfig).

    """

    RATES: ClassVar[tuple[str, ...]] = (*LoopOptions.RATES, "cloud_hz", "tau_hz")

    tf_hz: float = 25.0
    imu_hz: float = 25.0
    trail_hz: float = 2.0
    camera_hz: float = 1.0
    render_config: RenderConfig = field(default_factory=lambda: RenderConfig(width=480, height=368, fps=10.0))
    command: str = "mps run"
    sensing: bool = True
    lidar: str = "light"
    cloud_hz: float = 2.0
    tau_hz: float = 1.0
    local_map_cells: int = 48
    tau_table_steps: tuple[float, float] | None = (0.1, 0.0005)
    mission: MissionConfig = field(default_factory=MissionConfig)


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
    """Refuse a UGV controller ``mps run`` does not drive, or one that reads sensed tau without sensing.

    The registry (mission.names) says which: A* routes; a learned policy (policies.load_policy) that
    picks the next cell from the UGV's sensed tau; or the GA local planner (sim.ga_driver.GaDriver)
    stepping 0.5..1 m at a time over the sensed sector taus. The last two need sensing on (docs/run.md).
    """
    supported, sensed = scenario_controllers(), sensing_controllers()
    for a in scenario.agents:
        if a.kind != "ugv":
            continue
        at_path, at_field = str(scenario.path or "<scenario>"), f"agents[{a.id}].controller"
        if a.controller not in supported:
            raise InputError(
                f"UGV {a.name!r} has controller {a.controller!r}; `mps run` drives {list(supported)}",
                path=at_path,
                field=at_field,
            )
        if a.controller in sensed and not sensing:
            raise InputError(
                f"UGV {a.name!r} is driven by {a.controller!r}, which reads the LiDAR's "
                "sensed tau; expected sensing on (drop --no-lidar)",
                path=at_path,
                field=at_field,
            )


def _load_policies(scenario: Scenario) -> dict[str, Any]:
    from policies.policy import load_policy
    from sim.ga_driver import GaDriver

    out = {
        a.name: GaDriver() if a.controller == "ga" else load_policy(a.controller)
        for a in scenario.agents
        if a.kind == "ugv" and a.controller in sensing_controllers()
    }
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
    terrain = check_run_inputs(scenario, opts)
    out_dir = check_out_dir(out_dir)
    with RunFolder(out_dir, opts.command, RUN_OUTPUTS):  # makes and claims the folder
        # [comm] transport = "zenoh": one process per agent, ended on every exit path (sim.distributed)
        from sim.distributed.onboard_policy import onboard_setup
        from sim.distributed.session import agent_processes

        with agent_processes(scenario, out_dir, onboard_setup(opts)) as dist:
            return _execute(scenario, out_dir, opts, terrain, policies, timer, wall0, dist)


TRAIL_RGBA = (1.0, 1.0, 1.0, 0.85)
"""Executed trails in the video (white; planned routes keep their kind colour)."""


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
    from mission.plan import plan_mission
    from mission.plan_json import plan_to_json
    from sim.progress import MissionProgress, planned_end_s, remaining_end_s

    root_rng = np.random.default_rng(scenario.seed)
    with timer("planning"):
        plan = plan_mission(scenario, rng=root_rng, terrain=terrain)
    live_rng = root_rng.spawn(1)[0]  # after the plan's five streams: its own, from the same seed
    limit = opts.duration_s if opts.duration_s is not None else scenario.run.time_limit_s
    routes = {a.name: list(plan.agents[a.name].path[1:]) for a in scenario.agents}
    world, followers = build_world(scenario, terrain, routes, render=opts.render, blocked=plan.grid.blocked)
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
    shell = RunShell(scenario, out_dir, world, opts, wall0, timer=timer)
    speeds = {a.name: a.speed for a in scenario.agents}
    n_tasks = len(scenario.tasks)
    log: MissionLog | None = None

    def frame(w: World, poses: dict, t: float) -> tuple[Any, str]:
        done = [
            (
                (*task.tasks[k].position, float(terrain.height_at(*task.tasks[k].position)) + 0.6),
                (0.1, 0.9, 0.2, 1.0),
            )
            for k in task.done_at
        ]
        trail_lines = [(np.array(pts), TRAIL_RGBA) for pts in shell.trails.values() if len(pts) >= 2]
        assert log is not None
        overlay = shell.overlay(poses, [*trail_lines, *log.lines.values()], done)
        return overlay, f"{scenario.name}  t = {t:5.1f} s  tasks {len(task.done_at)}/{n_tasks}"

    def progress(t: float) -> tuple[int, float | None]:
        busy = {n for n, st in task.agents.items() if st.bundle and not st.failed}
        return len(task.done_at), remaining_end_s(t, followers, speeds, busy)

    def start(stack: ExitStack) -> Runner:
        nonlocal log
        rec = shell.open_recorder(stack)
        rec.log_json("/plan", 0.0, plan_to_json(plan), {"title": "mps.Plan", "type": "object"})
        log_blocked(rec, plan.grid)
        shell.open_video(stack, opts.render_config)
        bar = stack.enter_context(
            MissionProgress(
                planned_end_s(plan, speeds), limit, n_tasks, quiet=opts.quiet, desc=f"mps run {scenario.name}"
            )
        )
        log = MissionLog(rec, task, scenario, world)
        mission_log = log
        first = [True]

        def events(w: World, t: float) -> None:  # the plan's events and /tasks at t = 0, then any new
            if first[0] or task.events:
                with timer("recording"):
                    mission_log.drain()
                    if first[0]:
                        rec.log_tasks(0.0, mission_log.task_states())
                first[0] = False

        callbacks = []
        if sensors:
            scans_per_cloud = max(1, round(world.rates.lidar_hz / opts.cloud_hz))
            scans_per_tau = max(1, round(world.rates.lidar_hz / opts.tau_hz))
            lidar = LidarLog(rec, timer, task, sensors, lidar_rng, scans_per_cloud, scans_per_tau)
            callbacks.append(RateCallback(world.rates.lidar_hz, lidar, "lidar", at_start=False))
        callbacks += [
            RateCallback(world.rates.control_hz, events, "events"),
            *shell.pose_callbacks(),
            shell.video_callback(follow_name(scenario, opts), frame),
            shell.progress_callback(bar, progress),
        ]
        runner = Runner(world, task, callbacks, max_time_s=limit, timer=timer)
        runner.reset()
        return runner

    with ExitStack() as stack:
        shell.drive(lambda: start(stack))
        rec = shell.finalise()
        if log is not None:
            with contextlib.suppress(MpsError):
                log.drain()
        rec.log(world.time_s, f"mission ended: {shell.stop_reason}; tasks {len(task.done_at)}/{n_tasks}")

    def summarise() -> dict[str, Any]:
        wall = shell.wall_s()
        summary = mission_summary(scenario, plan, task, world, shell.outcome(wall), opts, timer)
        summary["timing_s"]["total"] = round(wall, 3)
        video = shell.video
        if dist is not None:
            dist.add_to_summary(summary)
        if video is not None:  # the render process (in parallel): wall s drawing, CPU s by part
            summary["render_worker_busy_s"] = round(video.worker_busy_s, 3)
            summary["render_worker_cpu_s"] = video.worker_cpu_s
        summary["outputs"]["mp4"] = "run.mp4" if (out_dir / "run.mp4").is_file() else None
        try:
            from mission.plot import plan_figure

            with atomic_path(out_dir / "map.png") as tmp:
                draw_map(plan_figure(plan), plan, task, shell.trails, tmp)
        except MpsError:
            summary["outputs"]["map"] = None
        return summary

    return shell.finish(summarise)


def _make_sensors(world: World, scenario: Scenario, opts: RunOptions) -> dict[str, Any]:
    """One TerrainSensor per UGV (sim.sensing), or none when sensing is off."""
    if not opts.sensing:
        return {}
    from sim.sensed_map import sensing_model
    from sim.sensing import TerrainSensor

    model = sensing_model(opts.tau_table_steps)
    n = int(opts.local_map_cells)
    return {
        a.name: TerrainSensor(world, a.name, lidar=opts.lidar, map_shape=(n, n), model=model)
        for a in scenario.agents
        if a.kind == "ugv"
    }
