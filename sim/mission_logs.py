"""The log writers of ``mps run`` (sim.episode): the mission's events, the sensed tau, the blocked grid.

:class:`MissionLog` turns :meth:`sim.mission_task.MissionTask.drain_events` into MCAP messages
(``/allocation``, ``/cbca``, ``/mission``, ``/tasks``, ``/paths/<agent>``, ``/log``) and keeps the planned
route lines the video draws; :class:`LidarLog` is the LiDAR-rate callback (every working UGV scans into
its local map; ``/lidar/<agent>`` clouds and ``/tau/<agent>`` grids at their rates). The channel layout
is docs/run.md's.

API::

    log = MissionLog(rec, task, scenario, world)
    log.drain()                       # the task's events so far (and /tasks when a task changed)
    log.task_states()                 # sim.recorder.TaskState per scenario task
    lidar = LidarLog(rec, timer, task, sensors, rng, cloud_every, tau_every)
    lidar(world, t)                   # one LiDAR tick (a sim.runner.RateCallback's fn)
    log_blocked(rec, grid)            # /grid/blocked at t = 0
"""

from __future__ import annotations

import json
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.foxglove_msgs import TaskState
from sim.run_common import ROUTE_COLOURS, route_line

if TYPE_CHECKING:
    from mission.scenario import Scenario
    from sim.mission_task import MissionTask
    from sim.recorder import Recorder
    from sim.world import World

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


class MissionLog:
    """The mission task's events into the MCAP; the planned route lines (``lines``) for the video."""

    def __init__(self, rec: Recorder, task: MissionTask, scenario: Scenario, world: World) -> None:
        self.rec = rec
        self.task = task
        self.scenario = scenario
        self.world = world
        self.terrain = world.terrain
        self.lines: dict[str, tuple[np.ndarray, tuple]] = {}
        self.kinds = {a.name: a.kind for a in scenario.agents}
        self.lifts = {a.name: (a.altitude if a.kind == "uav" else 0.15) for a in scenario.agents}
        self.tasks_logged = 0  # tasks done so far, as /mission reports them (tasks_done: a plottable count)

    def task_states(self) -> list[TaskState]:
        """Every scenario task's state and holder now (for /tasks)."""
        out = []
        for tk in self.scenario.tasks:
            state, agent = self.task.task_state(tk.name)
            z = float(self.terrain.height_at(*tk.position))
            out.append(
                TaskState(tk.name, tk.kind, tk.position[0], tk.position[1], z, tk.radius, state, agent)
            )
        return out

    def drain(self) -> None:
        """Log the task's events since the last call; /tasks again when an event changed a task."""
        rec, kinds = self.rec, self.kinds
        tasks_changed = False
        for t_ev, kind, payload in self.task.drain_events():
            if kind == "path":
                name = payload["agent"]
                line = route_line(self.terrain, [tuple(p) for p in payload["xy"]], self.lifts[name])
                if len(line) >= 2:
                    rec.log_path(t_ev, name, line, planned=True, colour=ROUTE_COLOURS[kinds[name]][:3])
                    self.lines[name] = (line, ROUTE_COLOURS[kinds[name]])
                else:
                    self.lines.pop(name, None)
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
                    self.tasks_logged += 1
                event = {"event": kind, **payload, "tasks_done": self.tasks_logged}
                rec.log_json("/mission", t_ev, event, EVENT_SCHEMA["mission"])
                level = "info" if kind == "task" else "warning"
                rec.log(t_ev, f"{kind}: {json.dumps(payload)}", level=level)
                tasks_changed = True
        if tasks_changed:
            rec.log_tasks(self.world.time_s, self.task_states())


class LidarLog:
    """One LiDAR tick of ``mps run`` (module docstring), as a sim.runner.RateCallback's ``fn``.

    A failed UGV, or one parked with nothing left to do (no bundle, under 5 cm/s), does not scan.
    Clouds go out every ``cloud_every``-th tick, tau grids every ``tau_every``-th.
    """

    def __init__(
        self,
        rec: Recorder,
        timer: Callable[[str], AbstractContextManager[None]],
        task: MissionTask,
        sensors: dict[str, Any],
        rng: np.random.Generator,
        cloud_every: int,
        tau_every: int,
    ) -> None:
        self.rec, self.timer, self.task, self.sensors, self.rng = rec, timer, task, sensors, rng
        self.cloud_every, self.tau_every = cloud_every, tau_every
        self.k = 0  # LiDAR ticks so far

    def __call__(self, world: World, t: float) -> None:
        """Scan with every working UGV; log clouds and tau grids at their rates."""
        self.k += 1
        k, rec, timer = self.k, self.rec, self.timer
        for name, sensor in self.sensors.items():
            st = self.task.agents[name]
            if st.failed or (not st.bundle and float(np.hypot(*world.twist(name).linear[:2])) < 0.05):
                continue
            with timer("lidar"):
                scan = sensor.update(self.rng)
                on_scan = getattr(self.task, "on_scan", None)  # a distributed world publishes it
                if on_scan is not None:
                    on_scan(world, name, scan)
            if k % self.cloud_every == 0:
                with timer("recording"):
                    rec.log_point_cloud(t, name, scan)
            if k % self.tau_every == 0:
                with timer("perception"):
                    tau = sensor.tau()
                with timer("recording"):
                    log_tau(rec, t, name, sensor.map, tau, float(world.pose(name).position[2]) - 0.15)


def log_tau(rec: Recorder, t: float, name: str, lmap: Any, tau: np.ndarray, z: float) -> None:
    """Log /tau/<agent>: the sensed tau (0..1, NaN unknown) of the UGV's local map as a foxglove Grid.

    The grid lies flat at height ``z`` (metres: just under the robot), its south-west corner at the
    map's origin.
    """
    from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Pose, Vector2

    from sim.foxglove_msgs import quat as _quat
    from sim.foxglove_msgs import stamp as _stamp
    from sim.foxglove_msgs import vec3 as _vec3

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


def log_blocked(rec: Recorder, grid: Any) -> None:
    """Log /grid/blocked: the occupancy grid (1 = blocked for UGVs) as a foxglove Grid."""
    from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Pose, Vector2

    from sim.foxglove_msgs import quat as _quat
    from sim.foxglove_msgs import stamp as _stamp
    from sim.foxglove_msgs import vec3 as _vec3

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
