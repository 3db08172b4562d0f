"""Route-shape trials: one robot follows a named route in physics, passing every waypoint in order.

The shapes are the ones that break a nearest-segment follower (issue 10): routes that double back, come
back to a point, repeat a loop, cross themselves, turn round in a one-cell corridor, or have one point.
Each is given relative to the robot's start (metres; the robot starts facing +x) and kept a few metres
across so a trial takes seconds of sim time. ``run_route_trial`` places the robot on a flat tile or a
tilted plane, hands the shape to the standard follower (sim.follower) and steps it on the one loop
(sim.runner) until it is done or the time limit passes; ``RouteTrial`` says whether every waypoint was
passed in order, when, and how closely.

API: ``SHAPES`` (name -> ``RouteShape``), ``shape(name)`` (unknown names raise ``InputError`` listing the
valid ones), ``TERRAINS`` (name -> tile maker), ``run_route_trial(kind, shape_name, terrain_name, *,
limit_s=60.0) -> RouteTrial``; ``SPEED_MPS`` and ``UAV_ALTITUDE_M`` (the trial settings).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.astar import astar
from mission.grid import center_of
from models.errors import InputError
from models.scene import RobotPlacement
from models.terrain import Terrain, flat, plane
from sim.follower import make_follower
from sim.runner import Runner
from sim.world import World

SPEED_MPS = {"ugv": 1.5, "uav": 3.0}
"""Cruise speed (m/s) requested from each kind's follower in a trial."""
UAV_ALTITUDE_M = 2.0
"""UAV flight height above the ground in a trial (m)."""
PLANE_SLOPE_DEG = 15.0
PLANE_AZIMUTH_DEG = 30.0  # the plane rises toward east-north-east: every leg climbs, descends or traverses
TILE_M = 16
START_XY = (6.0, 7.5)  # m on the tile: room for every shape around it


@dataclass(frozen=True)
class RouteShape:
    """A named route: waypoints (N, 2) relative to the start (m).

    ``corridor``: the one-cell corridor's centre line as ((x0, y), (x1, y)) relative to the start when
    the shape has one, else None.
    """

    name: str
    waypoints: tuple[tuple[float, float], ...]
    corridor: tuple[tuple[float, float], tuple[float, float]] | None = None
    about: str = ""


def _figure_eight(a: float = 2.0, n: int = 16) -> tuple[tuple[float, float], ...]:
    """A lemniscate of Gerono ``x = a sin t, y = a sin t cos t`` (m), ``n`` points from its east tip.

    It crosses itself at its centre (twice through the same point, at right angles) and ends where it
    started.
    """
    t0 = math.pi / 2
    pts = []
    for k in range(1, n + 1):
        t = t0 + 2.0 * math.pi * k / n
        pts.append((a * math.sin(t) - a, a * math.sin(t) * math.cos(t)))
    return tuple((round(x, 9), round(y, 9)) for x, y in pts)


def _corridor_uturn() -> RouteShape:
    """A* cells on a 1 m grid: into a one-cell corridor to its dead end, back out, then north."""
    blocked = np.ones((5, 9), dtype=bool)
    blocked[2, 1:8] = False  # the corridor: row 2, columns 1..7, dead end at column 7
    blocked[2:5, 1] = False  # its mouth opens north at column 1
    start, dead_end, exit_ = (2, 1), (2, 7), (4, 1)
    legs = [astar(blocked, start, dead_end), astar(blocked, dead_end, exit_)]
    cells = [start]
    for leg in legs:
        cells.extend(leg.cells[1:])  # type: ignore[union-attr]
    x0, y0 = center_of(*start, 1.0)
    pts = tuple((x - x0, y - y0) for x, y in (center_of(r, c, 1.0) for r, c in cells[1:]))
    x1, _ = center_of(*dead_end, 1.0)
    return RouteShape(
        "corridor_uturn", pts, ((0.0, 0.0), (x1 - x0, 0.0)), "A* cells into a one-cell dead end and back"
    )


SHAPES: dict[str, RouteShape] = {
    s.name: s
    for s in (
        RouteShape(
            "out_and_back", ((3.0, 0.0), (0.0, 0.0), (0.0, 2.0)), about="3 m east, back west, then 2 m north"
        ),
        RouteShape(
            "revisit",
            ((2.0, 0.0), (3.5, 1.5), (3.5, -1.5), (2.0, 0.0), (0.0, 0.0)),
            about="out, round a triangle back through the same point, home along the way out",
        ),
        RouteShape(
            "loop_twice",
            ((2.5, 0.0), (2.5, 2.5), (0.0, 2.5), (0.0, 0.0)) * 2,
            about="a 2.5 m square driven twice, ending at the start",
        ),
        RouteShape("figure_eight", _figure_eight(), about="a 4 m x 2 m figure-eight crossing itself"),
        _corridor_uturn(),
        RouteShape("single_point", ((-2.0, 1.5),), about="one point, behind the robot"),
    )
}


def shape(name: str) -> RouteShape:
    """The registered shape ``name``."""
    if name not in SHAPES:
        raise InputError(f"unknown route shape {name!r}; expected one of {sorted(SHAPES)}", field="shape")
    return SHAPES[name]


TERRAINS: dict[str, Callable[[], Terrain]] = {
    "flat": lambda: flat(TILE_M, TILE_M),
    "plane15": lambda: plane(TILE_M, TILE_M, slope_deg=PLANE_SLOPE_DEG, azimuth_deg=PLANE_AZIMUTH_DEG),
}


@dataclass(frozen=True)
class RouteTrial:
    """Outcome of one trial (metres, seconds).

    ``passed``: waypoint indices in the order they were passed; ``passed_s``: when; ``closest_m``: the
    robot's closest approach to each; ``time_s``: sim time from the route until done (or the limit);
    ``max_cross_track_m``: the follower's; ``final_error_m``: distance from the last waypoint at the end;
    ``corridor_max_offset_m``: the largest distance from the corridor's centre line while inside it (nan
    without a corridor); ``path_m``: distance driven or flown horizontally.
    """

    kind: str
    shape: str
    terrain: str
    done: bool
    time_s: float
    n_waypoints: int
    passed: tuple[int, ...]
    passed_s: tuple[float, ...]
    closest_m: tuple[float, ...]
    max_cross_track_m: float
    final_error_m: float
    corridor_max_offset_m: float
    route_m: float
    path_m: float

    @property
    def in_order(self) -> bool:
        """Every waypoint passed, each once, in the order given."""
        return self.passed == tuple(range(self.n_waypoints))


class _Track:
    """The runner's task of one trial: the follower drives; the path and the corridor offset are kept."""

    def __init__(
        self, follower: Any, x: float, y: float, corridor: tuple[float, float, float] | None
    ) -> None:
        self.follower = follower
        self.x, self.y = x, y
        self.path = 0.0
        self.corridor = corridor  # (x0, x1, y) of the one-cell corridor, tile metres
        self.offset = math.nan

    def initialize_episode(self, world: World) -> None:
        """Nothing to set up: the route is given before the runner starts."""

    def before_step(self, world: World) -> None:
        """The follower writes the controls."""
        self.follower.update()

    def after_step(self, world: World) -> None:
        """Horizontal path length, and the largest offset from the corridor's centre line inside it."""
        x, y = (float(v) for v in world.pose("r").position[:2])
        self.path += math.hypot(x - self.x, y - self.y)
        self.x, self.y = x, y
        corridor = self.corridor
        if corridor is not None and corridor[0] + 0.5 <= x <= corridor[1] + 0.5:  # past the mouth cell
            d = abs(y - corridor[2])
            self.offset = d if math.isnan(self.offset) else max(self.offset, d)

    def termination(self, world: World) -> str | None:
        """``done`` once the follower has passed its last waypoint."""
        return "done" if self.follower.done else None


def run_route_trial(
    kind: str, shape_name: str, terrain_name: str = "flat", *, limit_s: float = 60.0
) -> RouteTrial:
    """Follow ``shape_name`` with one robot of ``kind`` ("ugv" or "uav") on ``terrain_name``."""
    if kind not in SPEED_MPS:
        raise InputError(f"unknown robot kind {kind!r}; expected one of {sorted(SPEED_MPS)}", field="kind")
    if terrain_name not in TERRAINS:
        raise InputError(
            f"unknown trial terrain {terrain_name!r}; expected one of {sorted(TERRAINS)}", field="terrain"
        )
    sh = shape(shape_name)
    sx, sy = START_XY
    world = World.build(TERRAINS[terrain_name](), [RobotPlacement("r", kind, sx, sy, 0.0)])
    altitude = UAV_ALTITUDE_M if kind == "uav" else None
    f = make_follower(world, "r", speed=SPEED_MPS[kind], altitude=altitude)
    pts = np.asarray(sh.waypoints, dtype=np.float64) + np.array([sx, sy])
    f.set_route(pts)
    route_m = f.route.length_m  # type: ignore[union-attr]
    corridor = None
    if sh.corridor is not None:
        (cx0, cy), (cx1, _) = sh.corridor
        corridor = (cx0 + sx, cx1 + sx, cy + sy)
    t0 = world.time_s
    track = _Track(f, sx, sy, corridor)
    runner = Runner(world, track)
    runner.reset()
    runner.run(max_ticks=round(limit_s / world.rates.control_dt))
    px, py, path, offset = track.x, track.y, track.path, track.offset
    passages = f.passed_waypoints
    end = pts[-1]
    return RouteTrial(
        kind=kind,
        shape=shape_name,
        terrain=terrain_name,
        done=f.done,
        time_s=world.time_s - t0,
        n_waypoints=len(pts),
        passed=tuple(p.index for p in passages),
        passed_s=tuple(round(p.time_s - t0, 3) for p in passages),
        closest_m=tuple(round(p.closest_m, 3) for p in passages),
        max_cross_track_m=f.max_cross_track_error_m,
        final_error_m=math.hypot(px - end[0], py - end[1]),
        corridor_max_offset_m=offset,
        route_m=route_m,
        path_m=path,
    )
