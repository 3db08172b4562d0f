"""From LiDAR scans to traversability: scans -> LocalElevationMap -> slope, roughness, tau (sensed vs true).

``TerrainSensor`` is the per-UGV glue the runner calls at the LiDAR rate: it scans (sim.lidar), keeps the
robot's ``mission.localmap.LocalElevationMap`` centred on the robot (world-aligned cells, unknown cells NaN,
never zero-filled), adds the hits within ``map_range_m`` (horizontal metres from the sensor: far hits are a
few points per cell, a height biased by where in the cell they fell), and answers the tau map and the 8
neighbour taus of the RL state (thesis 3.2, order N, NE, E, SE, S, SW, W, NW) from what it has sensed.

``drive_and_sense`` is the sensed-vs-true experiment of issue 4: drive the physics UGV (sim.follower) along
a route on a terrain tile, scan at the LiDAR rate into a map covering the whole tile, then compare the tau
computed from the sensed heights with ``mission.traversability.tau_maps`` of the DEM itself, over the
cells where the sensed tau is known (a cell's 3x3 window is fully sensed): mean absolute error, and the
coverage, the share of the cells within ``corridor_m`` of the driven path that got a sensed tau.

API:
    ``TerrainSensor(world, robot, *, lidar="light", map_shape=(64, 64), cell_size=None, map_range_m=15.0,
    model=None, backend="fast")``: ``lidar``, ``map``, ``every``, ``update(rng) -> Scan``, ``tau()``,
    ``robot_cell()``, ``tau_window(cell, radius, *, blocked, grid_origin, obstacle, unknown)``,
    ``neighbour_tau(cell, *, blocked, grid_origin, obstacle, unknown)``, ``scans``.
    ``SensingResult`` (frozen) and ``drive_and_sense(terrain, route_xy, *, rng, lidar="light", speed=1.5,
    map_range_m=15.0, corridor_m=10.0, max_sim_s=None, recorder=None, cloud_every=5, model=None,
    backend="fast") -> SensingResult``; ``compare_tau(sensed, true, mask)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mission.fuzzy import FuzzyModel
from mission.localmap import LocalElevationMap
from mission.traversability import tau_maps
from models.errors import InputError
from models.scene import RobotPlacement
from models.terrain import Terrain
from sim.follower import UgvFollower, make_follower
from sim.lidar import Lidar, LidarConfig, Scan
from sim.runner import RateCallback, Runner
from sim.sensed_map import SensedMap, add_points_near
from sim.world import World


class TerrainSensor(SensedMap):
    """A UGV's LiDAR feeding its local elevation map (a sim.sensed_map.SensedMap): tau where it knows."""

    def __init__(
        self,
        world: World,
        robot: str,
        *,
        lidar: Lidar | LidarConfig | str = "light",
        map_shape: tuple[int, int] = (64, 64),
        cell_size: float | None = None,
        map_range_m: float | None = 15.0,
        model: FuzzyModel | None = None,
        backend: str = "fast",
    ) -> None:
        self.lidar = lidar if isinstance(lidar, Lidar) else Lidar(world, robot, lidar, backend=backend)
        if map_range_m is not None and not (math.isfinite(map_range_m) and map_range_m > 0):
            raise InputError(
                f"expected a positive number of metres or None, got {map_range_m!r}", field="map_range_m"
            )
        self.world = world
        self.robot = robot
        cell = world.terrain.cell_size if cell_size is None else float(cell_size)
        pos = world.pose(robot).position
        centre = (float(pos[0]), float(pos[1]))
        super().__init__(map_shape, cell, centre, model=model, map_range_m=map_range_m)

    @property
    def every(self) -> int:
        """Control ticks per scan (the LiDAR rate)."""
        return self.lidar.every

    def update(self, rng: np.random.Generator | None = None) -> Scan:
        """Scan now, recentre the map on the robot and add the hits within ``map_range_m``."""
        scan = self.lidar.scan(rng)
        self.add_scan(scan.origin, scan.hits_world())
        return scan

    def robot_cell(self) -> tuple[int, int]:
        """Local-map (row, col) of the robot's root frame."""
        p = self.world.pose(self.robot).position
        return self.map.cell_of(float(p[0]), float(p[1]))


def add_hits(lmap: LocalElevationMap, scan: Scan, max_range_m: float | None) -> int:
    """Add the scan's hits within ``max_range_m`` horizontal metres of the sensor; returns how many landed."""
    return add_points_near(lmap, scan.hits_world(), scan.origin, max_range_m)


@dataclass(frozen=True)
class SensingResult:
    """Sensed-vs-true traversability of one drive (tau in [0, 1], heights in metres)."""

    mae_tau: float
    p95_abs_err_tau: float
    bias_tau: float
    mae_height_m: float
    coverage: float
    cells_compared: int
    cells_in_corridor: int
    scans: int
    points: int
    path_m: float
    sim_s: float
    reached: bool
    lidar_s: float
    wall_s: float
    sensed_tau: np.ndarray
    true_tau: np.ndarray

    def to_dict(self) -> dict:
        """The scalar fields, for JSON."""
        return {k: v for k, v in self.__dict__.items() if not isinstance(v, np.ndarray)}


def compare_tau(
    sensed: np.ndarray, true: np.ndarray, mask: np.ndarray | None = None
) -> tuple[float, float, float, int]:
    """(mean |error|, p95 |error|, mean error sensed - true, cells) where both are known (and ``mask``)."""
    ok = np.isfinite(sensed) & np.isfinite(true)
    if mask is not None:
        ok &= mask
    n = int(ok.sum())
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    err = sensed[ok] - true[ok]
    return float(np.abs(err).mean()), float(np.percentile(np.abs(err), 95)), float(err.mean()), n


def _corridor(terrain: Terrain, path_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """(rows, cols) True where the cell centre is within ``radius_m`` of a driven point."""
    rows, cols = terrain.shape
    c = terrain.cell_size
    ys, xs = (np.arange(rows) + 0.5) * c, (np.arange(cols) + 0.5) * c
    out = np.zeros((rows, cols), dtype=bool)
    for x, y in path_xy[:: max(1, len(path_xy) // 400)]:
        r0, r1 = np.searchsorted(ys, [y - radius_m, y + radius_m])
        c0, c1 = np.searchsorted(xs, [x - radius_m, x + radius_m])
        sub = (ys[r0:r1, None] - y) ** 2 + (xs[None, c0:c1] - x) ** 2 <= radius_m * radius_m
        out[r0:r1, c0:c1] |= sub
    return out


class _SensedDrive:
    """The runner's task of :func:`drive_and_sense`: the follower drives, each scan goes into the map."""

    STALL_S = 5.0
    """The drive ends once the follower has made no progress for this long (seconds)."""

    def __init__(
        self,
        follower: UgvFollower,
        sensor: TerrainSensor,
        rng: np.random.Generator,
        map_range_m: float | None,
        recorder: object | None,
        cloud_every: int,
    ) -> None:
        self.follower = follower
        self.sensor = sensor
        self.rng = rng
        self.map_range_m = map_range_m
        self.recorder = recorder
        self.cloud_every = cloud_every
        self.driven: list[np.ndarray] = []
        self.lidar_s = 0.0
        self.points = 0

    def initialize_episode(self, world: World) -> None:
        """Nothing to set up: the route is given before the runner starts."""

    def before_step(self, world: World) -> None:
        """The follower writes the wheel commands."""
        self.follower.update()

    def after_step(self, world: World) -> None:
        """Nothing per tick: the scans (a callback at the LiDAR rate) record the path."""

    def scan(self, world: World, t: float) -> None:
        """One LiDAR scan into the map; the robot's pose (and every ``cloud_every``-th cloud) to the log."""
        sensor = self.sensor
        t0 = time.perf_counter()
        scan = sensor.lidar.scan(self.rng)
        self.lidar_s += time.perf_counter() - t0
        self.points += add_hits(sensor.map, scan, self.map_range_m)
        sensor.scans += 1
        self.driven.append(scan.origin[:2].copy())
        rec = self.recorder
        if rec is not None:
            agent = sensor.robot
            pose = world.pose(agent)
            rec.log_transforms(t, {agent: (pose.position, pose.quat)})  # type: ignore[attr-defined]
            if sensor.scans % self.cloud_every == 0:
                rec.log_point_cloud(t, agent, scan)  # type: ignore[attr-defined]

    def termination(self, world: World) -> str | None:
        """``done`` at the route's end, ``stalled`` after :attr:`STALL_S` without progress."""
        if self.follower.done:
            return "done"
        return "stalled" if self.follower.stalled_s > self.STALL_S else None


def drive_and_sense(
    terrain: Terrain,
    route_xy: Sequence[Sequence[float]],
    *,
    rng: np.random.Generator,
    lidar: LidarConfig | str = "light",
    speed: float = 1.5,
    map_range_m: float | None = 15.0,
    corridor_m: float = 10.0,
    max_sim_s: float | None = None,
    recorder=None,
    cloud_every: int = 5,
    model: FuzzyModel | None = None,
    backend: str = "fast",
    agent: str = "ugv1",
) -> SensingResult:
    """Drive a UGV along ``route_xy`` (tile metres; the first point is the start), scanning; sensed vs true.

    ``max_sim_s`` bounds the drive (default: twice the route length at ``speed`` plus 20 s); a drive that
    stalls or runs out of time is compared on what it sensed (``reached`` False). With a ``recorder``
    (sim.recorder.Recorder) every ``cloud_every``-th scan goes to ``/lidar/<agent>`` and the robot to
    ``/tf``.
    """
    pts = np.asarray(route_xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.all(np.isfinite(pts)):
        raise InputError(
            f"expected >= 2 finite (x, y) points in metres, got shape {pts.shape}", field="route_xy"
        )
    if not (isinstance(cloud_every, int) and cloud_every >= 1):
        raise InputError(f"expected an integer >= 1, got {cloud_every!r}", field="cloud_every")
    seg = np.diff(pts, axis=0)
    yaw = math.atan2(seg[0, 1], seg[0, 0])
    length = float(np.linalg.norm(seg, axis=1).sum())
    limit = max_sim_s if max_sim_s is not None else 2.0 * length / speed + 20.0
    t_wall = time.perf_counter()
    world = World.build(terrain, [RobotPlacement(agent, "ugv", float(pts[0, 0]), float(pts[0, 1]), yaw=yaw)])
    rows, cols = terrain.shape
    c = terrain.cell_size
    sensor = TerrainSensor(
        world,
        agent,
        lidar=lidar,
        map_shape=(rows, cols),
        map_range_m=map_range_m,
        model=model,
        backend=backend,
    )
    # one window over the whole tile, never recentred: local cell (r, c) = tile cell (r, c)
    sensor.map = LocalElevationMap((rows, cols), c, ((cols // 2 + 0.5) * c, (rows // 2 + 0.5) * c))
    if sensor.map.origin_cell != (0, 0):
        raise InputError(f"map origin {sensor.map.origin_cell} is not the tile's corner", field="map")
    follower = make_follower(world, agent, speed=speed)
    assert isinstance(follower, UgvFollower)  # the agent is placed as a UGV above
    follower.set_route(pts[1:].tolist())
    drive = _SensedDrive(follower, sensor, rng, map_range_m, recorder, cloud_every)
    drive.driven.append(world.pose(agent).position[:2].copy())
    runner = Runner(
        world, drive, [RateCallback(sensor.lidar.config.rate_hz, drive.scan, "lidar", at_start=False)]
    )
    runner.reset()
    runner.run(max_ticks=math.ceil(limit / world.rates.control_dt))
    driven, lidar_s, points = drive.driven, drive.lidar_s, drive.points
    path = np.asarray(driven)
    sensed = sensor.map.tau(sensor.model)
    true = tau_maps(terrain.height, c, sensor.model).tau
    mae, p95, bias, n = compare_tau(sensed, true)
    hs = sensor.map.height
    known = np.isfinite(hs) & np.isfinite(sensed)
    mae_h = float(np.abs(hs[known] - terrain.height[known]).mean()) if known.any() else math.nan
    corridor = _corridor(terrain, path, corridor_m)
    cov = float((np.isfinite(sensed) & corridor).sum() / max(1, corridor.sum()))
    return SensingResult(
        mae_tau=mae,
        p95_abs_err_tau=p95,
        bias_tau=bias,
        mae_height_m=mae_h,
        coverage=cov,
        cells_compared=n,
        cells_in_corridor=int(corridor.sum()),
        scans=sensor.scans,
        points=points,
        path_m=float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()),
        sim_s=world.time_s,
        reached=bool(follower.done),
        lidar_s=lidar_s,
        wall_s=time.perf_counter() - t_wall,
        sensed_tau=sensed,
        true_tau=true,
    )
