"""The `mps sim` episode: robots follow their scripted ``waypoints`` in physics; log, video.

API::

    scenario = load_scenario("examples/sim_builtin.toml")
    summary = run_scripted(scenario, Path("out"), SimOptions(duration_s=None, render=True))

Steps: build the terrain (models.dem.terrain_from_source) and check the starts against it (a UGV
start in a blocked or cliff cell is bad input), build the world with every agent
(sim.world.World.build) and a route follower per robot (sim.follower; UAVs fly at their ``altitude``
above ground), then loop one control tick at a time until every route is done (or every unfinished
robot has tipped over) or the duration passes (default: the scenario's ``run.time_limit_s``). The loop
is sim.runner.Runner under :class:`ScriptedTask` (followers, per-robot statistics, the end) inside the
shell it shares with ``mps run`` (sim.run_loop): the transforms and IMU of every robot (at ``tf_hz`` /
``imu_hz``), executed trails at ``trail_hz``, video frames at the render config's fps of sim time and
JPEG camera images at ``camera_hz``.

Outputs in ``out``: ``run.mcap`` (sim.recorder), ``run.mp4`` (sim.render, unless ``render`` is off)
and ``summary.json`` (fields in docs/outputs.md), then ``manifest.json`` last: the folder belongs to
this run (models.outputs.RunFolder). SIGINT or SIGTERM (models.signals): before the MCAP is open
nothing but the manifest is written; after it, the MCAP is finalised and a summary marked
``interrupted`` is written before the KeyboardInterrupt goes on, further signals waiting until the
outputs are written. A PhysicsError does the same with ``failure`` set and is re-raised (exit 1).
"""

from __future__ import annotations

import math
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.scenario import Scenario
from models.outputs import RunFolder, check_out_dir
from models.signals import interrupts
from sim.foxglove_msgs import TaskState
from sim.run_common import ROUTE_COLOURS, TIP_LIMIT_DEG, route_line
from sim.run_common import round_or_none as _round
from sim.run_loop import LoopOptions, RunShell, build_world, check_run_inputs, follow_name, terrain_entry
from sim.runner import Runner

if TYPE_CHECKING:
    from sim.world import World


@dataclass(frozen=True)
class SimOptions(LoopOptions):
    """Settings of one `mps sim` run: sim.run_loop.LoopOptions with its defaults.

    50 Hz /tf and /imu, 1 Hz trails, 2 Hz camera images, 640x480 views (sim.render.RenderConfig).
    """


@dataclass
class RobotStats:
    """Per-robot running statistics; angles in degrees, distance in metres (3-D path length)."""

    kind: str
    waypoints: int
    distance_m: float = 0.0
    max_roll_deg: float = 0.0
    max_pitch_deg: float = 0.0
    max_cross_track_m: float = 0.0
    tipped: bool = False
    tipped_at_s: float | None = None
    reached: bool = False
    reached_at_s: float | None = None

    def to_dict(self, final_xyz: np.ndarray) -> dict[str, Any]:
        """Return the summary.json entry of this robot."""
        return {
            "kind": self.kind,
            "waypoints": self.waypoints,
            "reached": self.reached,
            "reached_at_s": _round(self.reached_at_s),
            "distance_m": round(self.distance_m, 3),
            "max_roll_deg": round(self.max_roll_deg, 2),
            "max_pitch_deg": round(self.max_pitch_deg, 2),
            "max_cross_track_m": round(self.max_cross_track_m, 3),
            "tipped": self.tipped,
            "tipped_at_s": _round(self.tipped_at_s),
            "final_position": [round(float(v), 3) for v in final_xyz],
        }


class ScriptedTask:
    """The runner's task of ``mps sim``: every follower drives its route; the statistics; the end.

    The statistics are taken at the start (``initialize_episode``) and after every control tick. The
    episode ends once no robot is left that has neither finished its route nor tipped: ``routes done``
    when every route is done, else ``tipped``.
    """

    def __init__(self, scenario: Scenario, followers: dict[str, Any], world: World) -> None:
        self.followers = followers
        self.stats = {a.name: RobotStats(a.kind, len(a.waypoints)) for a in scenario.agents}
        self.last_xyz = {n: world.pose(n).position.copy() for n in world.robots}

    def initialize_episode(self, world: World) -> None:
        """The statistics of the start poses."""
        self._update(world)

    def before_step(self, world: World) -> None:
        """Every follower writes its controls."""
        for n in world.robots:
            self.followers[n].update()

    def after_step(self, world: World) -> None:
        """Distance, roll / pitch extremes, cross-track error, tip-over and route end of every robot."""
        self._update(world)

    def _update(self, world: World) -> None:
        t = world.time_s
        for n in world.robots:
            p = world.pose(n)
            _update_stats(self.stats[n], self.followers[n], p, self.last_xyz[n], t)
            self.last_xyz[n] = p.position.copy()

    def active(self) -> list[str]:
        """Robots that have neither finished their route nor tipped."""
        return [n for n, st in self.stats.items() if not st.reached and not st.tipped]

    def termination(self, world: World) -> str | None:
        """``routes done`` / ``tipped`` once no robot is active; None while one is."""
        if self.active():
            return None
        return "routes done" if all(s.reached for s in self.stats.values()) else "tipped"


# -- episode
def run_scripted(scenario: Scenario, out_dir: Path, options: SimOptions | None = None) -> dict[str, Any]:
    """Run the scripted episode; write run.mcap, run.mp4 (optional) and summary.json in ``out_dir``.

    Returns the summary dict (also written to ``out_dir / 'summary.json'``).
    """
    with interrupts():
        return _run_scripted(scenario, out_dir, options or SimOptions())


SIM_OUTPUTS = ("run.mcap", "run.mp4", "summary.json")
"""The files ``mps sim`` owns in its folder."""


def _run_scripted(scenario: Scenario, out_dir: Path, opts: SimOptions) -> dict[str, Any]:
    """run_scripted's body: the input checks, then the episode inside its claimed folder."""
    wall0 = time.perf_counter()
    terrain = check_run_inputs(scenario, opts)
    duration = opts.duration_s if opts.duration_s is not None else scenario.run.time_limit_s
    out_dir = check_out_dir(out_dir)
    with RunFolder(out_dir, opts.command, SIM_OUTPUTS):  # makes and claims the folder
        return _episode(scenario, out_dir, opts, terrain, duration, wall0)


def _episode(
    scenario: Scenario, out_dir: Path, opts: SimOptions, terrain: Any, duration: float, wall0: float
) -> dict[str, Any]:
    """Build the world, drive the routes, write the outputs (module docstring)."""
    from sim.progress import MissionProgress, remaining_end_s

    routes = {a.name: list(a.waypoints) or [a.start] for a in scenario.agents}
    world, followers = build_world(scenario, terrain, routes, render=opts.render)
    for a in scenario.agents:
        followers[a.name].set_route([(float(x), float(y)) for x, y in routes[a.name]])
    task = ScriptedTask(scenario, followers, world)
    speeds = {a.name: a.speed for a in scenario.agents}
    shell = RunShell(scenario, out_dir, world, opts, wall0, time_limit_reason="duration")
    lines: list = []

    def frame(w: World, poses: dict, t: float) -> tuple[Any, str]:
        return shell.overlay(poses, lines), f"{scenario.name}  t = {t:5.1f} s"

    def progress(t: float) -> tuple[int, float | None]:
        done = sum(1 for st in task.stats.values() if st.reached)
        return done, remaining_end_s(t, followers, speeds, set(task.active()))

    def start(stack: ExitStack) -> Runner:
        rec = shell.open_recorder(stack)
        task_states = [
            TaskState(
                t.name, t.kind, t.position[0], t.position[1], float(terrain.height_at(*t.position)), t.radius
            )
            for t in scenario.tasks
        ]
        if task_states:
            rec.log_tasks(0.0, task_states)
        for a in scenario.agents:
            lift = a.altitude if a.kind == "uav" else 0.15
            line = route_line(terrain, [a.start, *routes[a.name]], lift)
            if len(line) >= 2:
                rec.log_path(0.0, a.name, line, planned=True, colour=ROUTE_COLOURS[a.kind][:3])
                lines.append((line, ROUTE_COLOURS[a.kind]))
        rec.log(
            0.0,
            f"mps sim: {len(world.robots)} robots on {terrain.name} "
            f"{terrain.shape[0]}x{terrain.shape[1]} cells, duration {duration:g} s",
        )
        shell.open_video(stack, opts.render_config)
        busy = {n for n, f in followers.items() if f.route is not None}
        first = remaining_end_s(0.0, followers, speeds, busy) or duration
        bar = stack.enter_context(
            MissionProgress(
                first,
                duration,
                len(world.robots),
                quiet=opts.quiet,
                desc=f"mps sim {scenario.name}",
                noun="routes",
            )
        )
        callbacks = [
            *shell.pose_callbacks(),
            shell.video_callback(follow_name(scenario, opts), frame),
            shell.progress_callback(bar, progress),
        ]
        runner = Runner(world, task, callbacks, max_time_s=duration)
        runner.reset()
        return runner

    with ExitStack() as stack:
        shell.drive(lambda: start(stack))
        rec = shell.finalise()
        for n, st in task.stats.items():
            verdict = "reached its last waypoint" if st.reached else "did not finish its route"
            rec.log(
                world.time_s, f"{n}: {verdict}; {st.distance_m:.1f} m driven{', TIPPED' if st.tipped else ''}"
            )

    def summarise() -> dict[str, Any]:
        return {
            "scenario": scenario.name,
            "seed": scenario.seed,
            "command": "sim",
            "terrain": {**terrain_entry(terrain), "relief_m": round(terrain.relief_m, 3)},
            "duration_s": duration,
            "render": opts.render,
            **shell.outcome(shell.wall_s()),
            "all_reached": all(s.reached for s in task.stats.values()),
            "agents": {n: task.stats[n].to_dict(world.pose(n).position) for n in world.robots},
            "outputs": {
                "mcap": "run.mcap",
                "mp4": "run.mp4" if (out_dir / "run.mp4").is_file() else None,
                "summary": "summary.json",
            },
        }

    return shell.finish(summarise)


def _update_stats(s: RobotStats, follower: Any, pose: Any, last: np.ndarray, t: float) -> None:
    s.distance_m += float(np.linalg.norm(pose.position - last))
    roll, pitch = abs(math.degrees(pose.roll)), abs(math.degrees(pose.pitch))
    s.max_roll_deg = max(s.max_roll_deg, roll)
    s.max_pitch_deg = max(s.max_pitch_deg, pitch)
    cte = getattr(follower, "cross_track_error_m", 0.0)
    if cte is not None and math.isfinite(cte):
        s.max_cross_track_m = max(s.max_cross_track_m, abs(float(cte)))
    if not s.tipped and max(roll, pitch) > TIP_LIMIT_DEG:
        s.tipped, s.tipped_at_s = True, t
    if not s.reached and follower.done:
        s.reached, s.reached_at_s = True, t
