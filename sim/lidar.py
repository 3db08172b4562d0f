"""A spinning multi-channel LiDAR on a UGV's ``lidar`` site, cast with MuJoCo rays (and a fast terrain path).

Sensor model. ``channels`` beams spread evenly over the vertical field of view ``[fov_min_deg,
fov_max_deg]`` sweep a full turn in ``azimuth_res_deg`` steps (``columns = 360 / azimuth_res_deg``) once per
scan, ``rate_hz`` times a second. A scan is cast from the sensor pose at the scan's sim time (the robot's
motion during the sweep, at most 0.2 m at 2 m/s and 10 Hz, is not modelled). Beam directions are fixed in the
sensor frame (the site frame: x forward, z up) and rotated into the world by the site's orientation. A beam
that hits nothing within ``range_m`` is a miss: range NaN, ``hit`` False, points NaN. Hits get Gaussian range
noise of standard deviation ``noise_m`` from the Generator passed to :meth:`Lidar.scan` (none when 0).

Exclusion of the robot's own geoms. MuJoCo's ``bodyexclude`` skips one body, and the wheels are separate
bodies; the cast therefore excludes the chassis body that carries the site, and any ray that still lands on
one of ``World.robot_geoms(name)`` (a wheel, a tyre sphere) is cast again from just past that hit with the
hit geom's body excluded, until it reaches something else or runs out of range. Other robots are seen.

Backends (``BACKENDS``):
- ``mujoco``, the reference: ``mujoco.mj_multiRay`` over every geom. Against one 256 x 256-cell terrain
  heightfield it manages only ~5-10k rays/s here, ~100-300k with 16-cell terrain tiles.
- ``fast`` (default): the terrain heightfields are cast with :mod:`sim.lidar_fast` (a numba grid march over
  the same triangles, read from the compiled model), a few million rays/s; rays whose direction passes
  through the bounding sphere of any non-terrain geom that is not the robot's own (other robots, obstacles)
  are also cast with ``mj_multiRay`` (with the terrain's geom groups masked off when only terrain uses
  them) and the nearer hit wins. Tests hold it to the reference: same hits, ranges within 2 cm.

API:
    ``LidarConfig`` (frozen): channels, fov_min_deg, fov_max_deg, azimuth_res_deg, range_m, rate_hz,
    noise_m; ``columns``, ``rays``. ``PRESETS`` (``light``, ``vlp16``); ``lidar_preset(name)``.
    ``Lidar(world, robot, config="light", *, backend="fast")``: ``every`` (control ticks per scan),
    ``directions_sensor`` (channels, columns, 3), ``scan(rng=None) -> Scan``.
    ``Scan`` (frozen): robot, time_s, origin (3,), rotation (3, 3) world-from-sensor, ranges / hit / geom
    (channels, columns), points_sensor / points_world (channels, columns, 3), elevation_deg, azimuth_deg;
    ``hits_world() -> (M, 3)``, ``n_rays``, ``n_hits``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from models.errors import InputError
from sim.lidar_beams import beam_directions
from sim.lidar_fast import HfieldSet
from sim.rates import compute_n_steps
from sim.world import World

BACKENDS = ("fast", "mujoco")
"""Ray-cast backends: the numba terrain march (+ MuJoCo for everything else) and MuJoCo's own cast."""

_RECAST_STEP_M = 1e-4  # start a re-cast this far past an own-geom hit
_MAX_RECASTS = 8  # own geoms a single beam may pass through


@dataclass(frozen=True)
class LidarConfig:
    """A spinning LiDAR: beams, vertical FOV and azimuth step (deg), range (m), rate (Hz), noise (m)."""

    channels: int = 16
    fov_min_deg: float = -15.0
    fov_max_deg: float = 15.0
    azimuth_res_deg: float = 1.0
    range_m: float = 30.0
    rate_hz: float = 10.0
    noise_m: float = 0.01

    def __post_init__(self) -> None:
        ch = self.channels
        if not (isinstance(ch, int) and not isinstance(ch, bool) and ch >= 1):
            raise InputError(f"expected an integer >= 1, got {self.channels!r}", field="lidar.channels")
        for key in ("fov_min_deg", "fov_max_deg", "azimuth_res_deg", "range_m", "rate_hz", "noise_m"):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)):
                raise InputError(f"expected a finite number, got {v!r}", field=f"lidar.{key}")
        if not -90.0 <= self.fov_min_deg <= self.fov_max_deg <= 90.0:
            raise InputError(
                f"expected -90 <= fov_min_deg <= fov_max_deg <= 90, "
                f"got {self.fov_min_deg}, {self.fov_max_deg}",
                field="lidar.fov_min_deg",
            )
        if self.channels > 1 and self.fov_min_deg == self.fov_max_deg:
            raise InputError(
                f"{self.channels} channels need fov_max_deg > fov_min_deg", field="lidar.fov_max_deg"
            )
        cols = 360.0 / self.azimuth_res_deg if self.azimuth_res_deg > 0 else 0.0
        if not (self.azimuth_res_deg > 0 and abs(cols - round(cols)) < 1e-6 * max(cols, 1.0)):
            raise InputError(
                f"expected a step in degrees that divides 360, got {self.azimuth_res_deg!r}",
                field="lidar.azimuth_res_deg",
            )
        for key in ("range_m", "rate_hz"):
            if not getattr(self, key) > 0:
                raise InputError(f"expected > 0, got {getattr(self, key)!r}", field=f"lidar.{key}")
        if self.noise_m < 0:
            raise InputError(f"expected >= 0 metres, got {self.noise_m!r}", field="lidar.noise_m")

    @property
    def columns(self) -> int:
        """Azimuth steps per turn."""
        return round(360.0 / self.azimuth_res_deg)

    @property
    def rays(self) -> int:
        """Beams per scan (channels x columns)."""
        return self.channels * self.columns

    def elevation_deg(self) -> np.ndarray:
        """(channels,) beam elevations, degrees, bottom to top."""
        if self.channels == 1:
            return np.array([0.5 * (self.fov_min_deg + self.fov_max_deg)])
        return np.linspace(self.fov_min_deg, self.fov_max_deg, self.channels)

    def azimuth_deg(self) -> np.ndarray:
        """(columns,) azimuths, degrees counter-clockwise from the sensor's x axis."""
        return np.arange(self.columns) * self.azimuth_res_deg


PRESETS: dict[str, LidarConfig] = {
    "light": LidarConfig(),
    "vlp16": LidarConfig(
        channels=16,
        fov_min_deg=-15.0,
        fov_max_deg=15.0,
        azimuth_res_deg=0.2,
        range_m=100.0,
        rate_hz=10.0,
        noise_m=0.03,
    ),
}
"""Named sensors. ``light``: 16 x 360 beams at 1 degree, 30 m, 10 Hz, 1 cm noise (the default).
``vlp16``: a Velodyne VLP-16 (Puck) at 600 rpm: 16 channels over +-15 degrees, 0.2 degree azimuth
(1800 columns), 100 m, 10 Hz, 3 cm range noise (the datasheet's +-3 cm accuracy)."""


def lidar_preset(name: str) -> LidarConfig:
    """The preset ``name``; an unknown name raises InputError listing the presets."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise InputError(
            f"unknown LiDAR preset {name!r}; expected one of {sorted(PRESETS)}", field="lidar"
        ) from None


@dataclass(frozen=True)
class Scan:
    """One LiDAR scan (metres, world ENU); arrays are (channels, columns[, 3]), NaN / False / -1 on a miss."""

    robot: str
    time_s: float
    origin: np.ndarray
    rotation: np.ndarray
    ranges: np.ndarray
    hit: np.ndarray
    geom: np.ndarray
    points_sensor: np.ndarray
    points_world: np.ndarray
    elevation_deg: np.ndarray
    azimuth_deg: np.ndarray

    @property
    def n_rays(self) -> int:
        """Beams cast."""
        return int(self.ranges.size)

    @property
    def n_hits(self) -> int:
        """Beams that returned."""
        return int(self.hit.sum())

    def hits_world(self) -> np.ndarray:
        """(M, 3) world points of the beams that returned."""
        return self.points_world[self.hit]


class Lidar:
    """The LiDAR on ``robot``'s ``lidar`` site in ``world`` (see the module docstring)."""

    def __init__(
        self, world: World, robot: str, config: LidarConfig | str = "light", *, backend: str = "fast"
    ) -> None:
        self.config = lidar_preset(config) if isinstance(config, str) else config
        if not isinstance(self.config, LidarConfig):
            raise InputError(f"expected a LidarConfig or a preset name, got {config!r}", field="lidar")
        if backend not in BACKENDS:
            raise InputError(
                f"unknown LiDAR backend {backend!r}; expected one of {list(BACKENDS)}", field="backend"
            )
        self.world = world
        self.robot = robot
        self.backend = backend
        self.site = world.lidar_site(robot)
        self.every = compute_n_steps(1.0 / self.config.rate_hz, world.rates.control_dt, "lidar.rate_hz")
        m = world.model
        self._body = int(m.site_bodyid[self.site])
        self._own = np.zeros(m.ngeom, dtype=bool)
        self._own[world.robot_geoms(robot)] = True
        self.directions_sensor = beam_directions(self.config.elevation_deg(), self.config.azimuth_deg())
        terrain = world.terrain_geoms()
        self._terrain = np.zeros(m.ngeom, dtype=bool)
        self._terrain[terrain] = True
        others = ~self._terrain & ~self._own
        self._others = np.flatnonzero(others).astype(np.int32)
        tgroups = set(int(g) for g in m.geom_group[terrain])
        shared = any(int(m.geom_group[g]) in tgroups for g in self._others)
        mask = np.ones(6, dtype=np.uint8)
        if not shared:
            for g in tgroups:
                if 0 <= g < 6:
                    mask[g] = 0
        self._others_mask = mask  # geom groups of the MuJoCo pass in the fast backend
        self.others_share_terrain_groups = shared

    @cached_property
    def _hfields(self) -> HfieldSet:
        w = self.world
        return HfieldSet.from_model(w.model, w.terrain_geoms(), w.data)

    # -- casting ------------------------------------------------------------------------------------
    def _mj_cast(self, origin: np.ndarray, dirs: np.ndarray, groups: np.ndarray | None, cutoff: float):
        """mj_multiRay over ``dirs`` with own geoms excluded; (dist inf on miss, geom -1)."""
        m, d = self.world.model, self.world.data
        n = dirs.shape[0]
        gid = np.full(n, -1, dtype=np.int32)
        dist = np.full(n, -1.0)
        if n:
            vec = np.ascontiguousarray(dirs, dtype=np.float64).ravel()
            mujoco.mj_multiRay(m, d, origin, vec, groups, 1, self._body, gid, dist, None, n, cutoff)
        dist = np.where(gid >= 0, dist, np.inf)
        for k in np.flatnonzero((gid >= 0) & self._own[np.maximum(gid, 0)]):
            dist[k], gid[k] = self._recast(origin, dirs[k], float(dist[k]), int(gid[k]), groups)
        return dist, gid

    def _recast(self, origin, direction, dist, geom, groups):
        """Continue a beam past the robot's own geoms; (total distance, geom) or (inf, -1)."""
        m, d = self.world.model, self.world.data
        out = np.zeros(1, dtype=np.int32)
        total = dist
        for _ in range(_MAX_RECASTS):
            start = origin + direction * (total + _RECAST_STEP_M)
            body = int(m.geom_bodyid[geom])
            step = mujoco.mj_ray(m, d, start, direction, groups, 1, body, out)
            if step < 0 or out[0] < 0:
                return math.inf, -1
            total += _RECAST_STEP_M + step
            geom = int(out[0])
            if not self._own[geom]:
                return total, geom
        return math.inf, -1

    def _candidates(self, origin: np.ndarray, dirs: np.ndarray, limit: np.ndarray) -> np.ndarray:
        """Rays that pass through the bounding sphere of a non-terrain, non-own geom before ``limit`` (m)."""
        m, d = self.world.model, self.world.data
        want = np.zeros(dirs.shape[0], dtype=bool)
        for g in self._others:
            r = float(m.geom_rbound[g])
            if r <= 0.0:  # planes: unbounded
                return np.ones(dirs.shape[0], dtype=bool)
            c = d.geom_xpos[g] - origin
            along = dirs @ c
            perp2 = float(c @ c) - along * along
            want |= (perp2 <= r * r) & (along >= -r) & (along - r <= limit)
        return want

    def _cast(self, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rng_m = self.config.range_m
        if self.backend == "mujoco":
            dist, gid = self._mj_cast(origin, dirs, None, rng_m)
        else:
            dist, gid = self._hfields.cast(origin, dirs, rng_m)
            if self._others.size:
                cand = np.flatnonzero(self._candidates(origin, dirs, np.minimum(dist, rng_m)))
                if cand.size:
                    od, og = self._mj_cast(origin, dirs[cand], self._others_mask, rng_m)
                    nearer = od < dist[cand]
                    dist[cand[nearer]] = od[nearer]
                    gid[cand[nearer]] = og[nearer]
        miss = ~(dist <= rng_m)
        dist[miss] = np.nan
        gid[miss] = -1
        return dist, gid

    def scan(self, rng: np.random.Generator | None = None) -> Scan:
        """Cast one scan from the sensor's current pose (call after mj_forward / a step)."""
        cfg = self.config
        if cfg.noise_m > 0 and rng is None:
            raise InputError(f"noise_m = {cfg.noise_m} m needs a numpy Generator", field="rng")
        d = self.world.data
        origin = d.site_xpos[self.site].copy()
        rot = d.site_xmat[self.site].reshape(3, 3).copy()
        shape = self.directions_sensor.shape[:2]
        dirs_s = self.directions_sensor.reshape(-1, 3)
        dirs_w = dirs_s @ rot.T
        dist, gid = self._cast(origin, dirs_w)
        hit = np.isfinite(dist)
        if cfg.noise_m > 0 and rng is not None:  # (checked above: noise needs a Generator)
            dist[hit] += rng.normal(0.0, cfg.noise_m, int(hit.sum()))
        p_s = dirs_s * dist[:, None]
        p_w = origin + dirs_w * dist[:, None]
        return Scan(
            robot=self.robot,
            time_s=self.world.time_s,
            origin=origin,
            rotation=rot,
            ranges=dist.reshape(shape),
            hit=hit.reshape(shape),
            geom=gid.reshape(shape),
            points_sensor=p_s.reshape(*shape, 3),
            points_world=p_w.reshape(*shape, 3),
            elevation_deg=cfg.elevation_deg(),
            azimuth_deg=cfg.azimuth_deg(),
        )
