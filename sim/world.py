"""The MuJoCo world: one object holding the model, the data, the terrain and the rates, with named accessors.

One module (over 500 lines) because it is the one owner of MjModel/MjData: building the scene,
stepping, the state checks and the named accessors must stay together so that nothing else touches
MuJoCo's arrays (a test holds stepping to this file).

Everything that reads or drives the physics goes through a ``World`` (no module globals). Robots are looked
up by name; their MJCF parts are ``<robot>/<part>`` (models.scene). ``step_control`` advances one control
period (``rates.control_substeps`` physics steps with the controls held) and then checks the state: a
non-finite or runaway velocity, or any MuJoCo warning (bad qpos/qvel/qacc/ctrl, contact or constraint
buffer full), raises ``PhysicsError`` naming the body, the robot and the sim time. MuJoCo's auto-reset
stays on: a bad qpos/qvel/qacc is rewound to the model's start state *before* the next collision pass
(mujoco 4.1 segfaults in the heightfield collider on a NaN pose), and the warning it raises is reported
after the tick, with the tick replayed from its start to name where the divergence began. Nothing is
rewound silently.

Contact culling (speed, not physics): before each tick, a UAV whose lowest point is more than
``SceneOptions.airborne_clearance_m`` (plus two ticks of travel) above the highest ground near it stops
testing contacts against the terrain (``AirborneCull``); it still collides with robots and any other geom.
Nothing can touch it from the terrain within the tick, so trajectories are unchanged; the wheel-less
airframe then costs nothing in the heightfield narrowphase. ``airborne(name)`` says which mode a UAV is in.
Sensors are computed in the last physics step of each tick only (they are read between ticks), which
leaves ``sensordata`` exactly as a plain ``mj_step`` would.

Units: metres, seconds, radians; ``pose`` and ``twist`` are of the robot's root frame (the body origin of
models.ugv / models.quadrotor).

API (stable; H3/H7 build on it):
    ``World.build(terrain, robots, tasks=(), *, rates=Rates(), options=SceneOptions(),
    blocked=None) -> World``
    attributes ``model``, ``data``, ``terrain``, ``rates``, ``options``, ``mjcf_root``; ``time_s``;
    ``robots`` (names, in placement order); ``kind(name)``; ``params(name)`` (UgvParams/QuadrotorParams);
    ``pose(name) -> Pose``; ``twist(name) -> Twist``; ``root_state(name)`` (the same as plain floats);
    ``imu(name) -> Imu``; ``lidar_site(name) -> int``;
    ``robot_geoms(name) -> np.ndarray``; ``joint_positions(name)`` / ``joint_velocities(name)`` /
    ``joint_torques(name)`` (UGV wheel angles / speeds / actuator torques in WHEELS order);
    ``robot_body(name) -> int`` (root body id, for ``mj_ray``'s ``bodyexclude`` use the child
    ``base_body``); ``base_body(name)``; ``terrain_geoms() -> np.ndarray``;
    ``mass(name)``; ``inertia(name)``; ``control_names(name)``; ``ctrl_range(name)``;
    ``set_controls(name, values)``; ``step_control(on_physics_step=None)``; ``reset()``; ``check()``;
    ``airborne(name)``.
    ``Pose(position, quat, roll, pitch, yaw)``, ``Twist(linear, angular)``, ``Imu(accel, gyro, orientation)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from models.errors import InputError, PhysicsError, RunError
from models.hfield import terrain_geom_names
from models.quadrotor import QuadrotorParams
from models.scene import RobotPlacement, SceneOptions, TaskMarker, build_scene
from models.terrain import Terrain
from models.ugv import UgvParams
from sim.rates import Rates

DEFAULT_RATES = Rates()
DEFAULT_SCENE = SceneOptions()

MAX_LINEAR_SPEED = 200.0
"""m/s: a free body faster than this has diverged."""
MAX_ANGULAR_SPEED = 2000.0
"""rad/s: any dof spinning faster than this has diverged."""

_SENSOR_BIT = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)

_FATAL_WARNINGS = (  # in the order the error message names them (dof-indexed ones first)
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)


_RESET_WARNINGS = (  # the warnings whose bad value makes MuJoCo's auto-reset rewind the data
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)


@dataclass(frozen=True)
class Pose:
    """World pose: position (3,) m, quat (4,) wxyz world-from-body, and ZYX Euler angles in radians."""

    position: np.ndarray
    quat: np.ndarray
    roll: float
    pitch: float
    yaw: float


@dataclass(frozen=True)
class Twist:
    """Velocity: linear (3,) m/s in the world frame, angular (3,) rad/s in the body frame."""

    linear: np.ndarray
    angular: np.ndarray


@dataclass(frozen=True)
class Imu:
    """IMU reading.

    accel (3,) m/s^2 specific force in body frame (reads +9.81 z at rest), gyro (3,) rad/s body frame,
    orientation (4,) wxyz world-from-body.
    """

    accel: np.ndarray
    gyro: np.ndarray
    orientation: np.ndarray


@dataclass(frozen=True)
class _Robot:
    name: str
    kind: str
    params: UgvParams | QuadrotorParams
    root_body: int
    base_body: int
    qpos_adr: int
    qvel_adr: int
    actuators: np.ndarray
    act_slice: slice | None
    ctrl_lo: np.ndarray
    ctrl_hi: np.ndarray
    sens_accel: slice
    sens_gyro: slice
    sens_quat: slice
    lidar_site: int
    joint_qpos: np.ndarray
    joint_qvel: np.ndarray
    ctrl_lo_list: list = field(repr=False)
    ctrl_hi_list: list = field(repr=False)
    ctrl_box: tuple[float, float] | None = field(repr=False)  # (lo, hi) when every actuator shares it
    geoms: np.ndarray = field(repr=False)


AIRBORNE_CONTYPE = 5
"""contype of an airborne UAV's geoms: bits 0 and 2 (the terrain's conaffinity is bit 1: models.hfield)."""
AIRBORNE_CONAFFINITY = 6
"""conaffinity of an airborne UAV's geoms: bits 1 and 2 (the terrain's contype is bit 0)."""


def _uniform_box(ranges: np.ndarray) -> tuple[float, float] | None:
    """(lo, hi) with the 1e-9 slack of set_controls when every actuator has the same range, else None."""
    if ranges.size == 0 or not np.all(ranges == ranges[0]):
        return None
    return float(ranges[0, 0]) - 1e-9, float(ranges[0, 1]) + 1e-9


def max_filter(height: np.ndarray, half_width: int) -> np.ndarray:
    """Each cell's maximum over the (2 h + 1)^2 cells around it (edges clamped), metres."""
    if half_width <= 0:
        return height.copy()
    win = 2 * half_width + 1
    padded = np.pad(height, half_width, mode="edge")
    rows = np.lib.stride_tricks.sliding_window_view(padded, win, axis=0).max(axis=-1)
    return np.lib.stride_tricks.sliding_window_view(rows, win, axis=1).max(axis=-1)


class AirborneCull:
    """Switches a UAV's terrain contacts off while it is well clear of the ground (see the module docstring).

    The test is conservative: the UAV's lowest point is bounded by its root height minus its bounding
    radius ``reach_m`` (any attitude), and the ground by the highest DEM sample within ``reach_m +
    window_m`` (bilinear and triangle surfaces never exceed their samples). Contacts are switched back on
    before that bound comes within ``clearance_m + 2 ticks x speed``; at speeds where one tick covers more
    than half the window they stay on. Airborne geoms use contype 5 / conaffinity 6 against the terrain's
    1 / 2, so they still collide with robots, with each other and with any geom left at MuJoCo's default.
    """

    WINDOW_M = 1.0
    """Horizontal margin (m) of the ground window beyond the UAV's reach."""

    def __init__(self, world: World, names: Sequence[str], clearance_m: float) -> None:
        m = world.model
        self.clearance_m = float(clearance_m)
        self.dt = world.rates.control_dt
        terrain = world.terrain
        self.cell = terrain.cell_size
        self.rows, self.cols = terrain.shape
        self._qpos = world.data.qpos
        self._qvel = world.data.qvel
        self._contype = m.geom_contype
        self._conaffinity = m.geom_conaffinity
        self.entries: list[tuple[str, int, int, float, list[int], list[int], list[int]]] = []
        reach_max = 0.0
        for n in names:
            r = world._robot(n)
            geoms = [int(g) for g in r.geoms if m.geom_contype[g] or m.geom_conaffinity[g]]
            if not geoms:
                continue
            root = world.data.xpos[r.root_body]
            reach = max(
                float(np.linalg.norm(world.data.geom_xpos[g] - root) + m.geom_rbound[g]) for g in geoms
            )
            reach_max = max(reach_max, reach)
            self.entries.append(
                (
                    n,
                    r.qpos_adr,
                    r.qvel_adr,
                    reach,
                    geoms,
                    [int(m.geom_contype[g]) for g in geoms],
                    [int(m.geom_conaffinity[g]) for g in geoms],
                )
            )
        half = math.ceil((reach_max + self.WINDOW_M) / self.cell) + 2  # + the interpolation support
        hmax = max_filter(terrain.height, half)
        self.hmax = hmax.tolist() if hmax.size <= 1_000_000 else hmax
        self.air: dict[str, bool] = {e[0]: False for e in self.entries}

    def _set(self, entry: tuple, airborne: bool) -> None:
        name, _, _, _, geoms, ct, ca = entry
        for g, t, a in zip(geoms, ct, ca, strict=True):
            self._contype[g] = AIRBORNE_CONTYPE if airborne else t
            self._conaffinity[g] = AIRBORNE_CONAFFINITY if airborne else a
        self.air[name] = airborne

    def update(self) -> None:
        """Choose each UAV's mode for the coming tick from its current position and speed."""
        qp, qv, c, hmax, air = self._qpos, self._qvel, self.cell, self.hmax, self.air
        two_dt, half_window, clearance = 2.0 * self.dt, 0.5 * self.WINDOW_M, self.clearance_m
        last_col, last_row = self.cols - 1, self.rows - 1
        for entry in self.entries:
            name, pa, va, reach = entry[0], entry[1], entry[2], entry[3]
            x, y, z = qp[pa : pa + 3].tolist()
            vx, vy, vz = qv[va : va + 3].tolist()
            travel = two_dt * math.sqrt(vx * vx + vy * vy + vz * vz)
            up = False
            if travel < half_window and x == x and y == y:  # (NaN: keep contacts, check() reports it)
                col, row = int(x / c), int(y / c)
                col = 0 if col < 0 else last_col if col > last_col else col
                row = 0 if row < 0 else last_row if row > last_row else row
                up = z - reach - hmax[row][col] > clearance + travel
            if up != air[name]:
                self._set(entry, up)

    def reset(self) -> None:
        """Every UAV back to full contacts."""
        for entry in self.entries:
            self._set(entry, False)


def quat_to_euler(q: Sequence[float]) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) in radians of a unit quaternion wxyz."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = 2.0 * (w * y - z * x)
    sp = sp if sp < 1.0 else 1.0  # max(-1, min(1, .)) without the calls (NaN -> 1, as min/max)
    sp = sp if sp > -1.0 else -1.0
    pitch = math.asin(sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


class World:
    """The physics world of one run (see the module docstring)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        terrain: Terrain,
        rates: Rates,
        placements: Sequence[RobotPlacement],
        *,
        options: SceneOptions,
        mjcf_root: object = None,
    ) -> None:
        self.model = model
        self.data = data
        self.terrain = terrain
        self.rates = rates
        self.options = options
        self.mjcf_root = mjcf_root
        if abs(model.opt.timestep - rates.physics_dt) > 1e-12:
            raise InputError(
                f"model timestep {model.opt.timestep} s differs from rates.physics_dt {rates.physics_dt} s",
                field="rates.physics_dt",
            )
        # auto-reset on (MuJoCo's default): a NaN never reaches the collider; check() reports the reset
        model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self._robots: dict[str, _Robot] = {}
        for p in placements:
            self._robots[p.name] = self._resolve(p)
        names = [model.geom(i).name for i in range(model.ngeom)]
        self._terrain_geoms = np.array([model.geom(n).id for n in terrain_geom_names(names)], dtype=np.int32)
        self._free_qvel = np.array(
            [r.qvel_adr + k for r in self._robots.values() for k in range(3)], dtype=np.int64
        )
        self._warn_idx = np.array([int(w) for w in _FATAL_WARNINGS], dtype=np.int64)
        self._warn_seen = np.zeros(len(_FATAL_WARNINGS), dtype=np.int64)
        self._warn_total = 0
        self._fired = ""
        self._state_sig = int(mujoco.mjtState.mjSTATE_INTEGRATION)
        self._tick_start = np.empty(mujoco.mj_stateSize(model, self._state_sig))
        # views into MjData (stable for its lifetime): the per-tick checks avoid the attribute look-ups
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl
        self._warn_number = data.warning.number
        self._opt = model.opt  # one wrapper, kept: every attribute access would build a new one
        self._nsensor = int(model.nsensor)
        mujoco.mj_forward(model, data)
        self._sync_warnings()
        clearance = getattr(options, "airborne_clearance_m", None)
        uavs = [n for n, r in self._robots.items() if r.kind == "uav"]
        self._cull = AirborneCull(self, uavs, clearance) if clearance is not None and uavs else None

    # -- construction -------------------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        terrain: Terrain,
        robots: Sequence[RobotPlacement],
        tasks: Sequence[TaskMarker] = (),
        *,
        rates: Rates = DEFAULT_RATES,
        options: SceneOptions = DEFAULT_SCENE,
        blocked: np.ndarray | None = None,
    ) -> World:
        """Compose the scene (models.scene), compile it and resolve every robot's names to ids.

        ``blocked`` (rows, cols) bool: cells drawn as blocked into the terrain's texture (look only).
        """
        options = replace(options, timestep=rates.physics_dt)
        root = build_scene(terrain, robots, tasks, options=options, blocked=blocked)
        try:
            model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        except ValueError as exc:  # MuJoCo's compiler error: a bug in our MJCF, not user input
            raise RunError(f"the scene MJCF does not compile: {exc}") from exc
        data = mujoco.MjData(model)
        return cls(model, data, terrain, rates, robots, options=options, mjcf_root=root)

    def _resolve(self, p: RobotPlacement) -> _Robot:
        m = self.model
        root = m.body(f"{p.name}/").id
        base = m.body(f"{p.name}/base").id
        jnt = m.joint(f"{p.name}/root/").id
        acts = np.array(
            [i for i in range(m.nu) if m.actuator(i).name.startswith(f"{p.name}/")], dtype=np.int32
        )
        contiguous = acts.size > 0 and bool(np.all(np.diff(acts) == 1))
        act_slice = slice(int(acts[0]), int(acts[-1]) + 1) if contiguous else None

        def sens(tag: str) -> slice:
            s = m.sensor(f"{p.name}/{tag}")
            adr = int(s.adr[0])
            return slice(adr, adr + int(s.dim[0]))

        lidar = -1
        if p.kind == "ugv":
            lidar = m.site(f"{p.name}/lidar").id
        geoms = np.flatnonzero(m.body_rootid[m.geom_bodyid] == root).astype(np.int32)
        joints = [j for j in range(m.njnt) if j != jnt and m.body_rootid[m.jnt_bodyid[j]] == root]
        return _Robot(
            name=p.name,
            kind=p.kind,
            params=self.options.params(p.kind),
            root_body=root,
            base_body=base,
            qpos_adr=int(m.jnt_qposadr[jnt]),
            qvel_adr=int(m.jnt_dofadr[jnt]),
            actuators=acts,
            act_slice=act_slice,
            ctrl_lo=m.actuator_ctrlrange[acts, 0].copy(),
            ctrl_hi=m.actuator_ctrlrange[acts, 1].copy(),
            sens_accel=sens("accel"),
            sens_gyro=sens("gyro"),
            sens_quat=sens("quat"),
            lidar_site=lidar,
            joint_qpos=np.array([m.jnt_qposadr[j] for j in joints], dtype=np.int64),
            joint_qvel=np.array([m.jnt_dofadr[j] for j in joints], dtype=np.int64),
            ctrl_lo_list=(m.actuator_ctrlrange[acts, 0] - 1e-9).tolist(),
            ctrl_hi_list=(m.actuator_ctrlrange[acts, 1] + 1e-9).tolist(),
            ctrl_box=_uniform_box(m.actuator_ctrlrange[acts]),
            geoms=geoms,
        )

    # -- lookup -------------------------------------------------------------------------------------
    def _robot(self, name: str) -> _Robot:
        try:
            return self._robots[name]
        except KeyError:
            raise InputError(
                f"unknown robot {name!r}; the world has {sorted(self._robots)}", field="robot"
            ) from None

    @property
    def robots(self) -> tuple[str, ...]:
        """Robot names in placement order."""
        return tuple(self._robots)

    @property
    def time_s(self) -> float:
        """Simulation time, seconds."""
        return float(self.data.time)

    def kind(self, name: str) -> str:
        """'ugv' or 'uav'."""
        return self._robot(name).kind

    def params(self, name: str) -> UgvParams | QuadrotorParams:
        """The robot's physical parameters (models.ugv.UgvParams or models.quadrotor.QuadrotorParams)."""
        return self._robot(name).params

    def robot_body(self, name: str) -> int:
        """Body id of the robot's root frame (``<name>/``, carries the free joint)."""
        return self._robot(name).root_body

    def base_body(self, name: str) -> int:
        """Body id of the robot's ``<name>/base`` body (chassis / airframe)."""
        return self._robot(name).base_body

    def robot_geoms(self, name: str) -> np.ndarray:
        """Geom ids of every geom on the robot (for ray exclusion and contact filtering)."""
        return self._robot(name).geoms.copy()

    def terrain_geoms(self) -> np.ndarray:
        """Geom ids of the terrain heightfield tile(s)."""
        return self._terrain_geoms.copy()

    def lidar_site(self, name: str) -> int:
        """Site id of the UGV's LiDAR mount (``<name>/lidar``); UAVs carry none."""
        r = self._robot(name)
        if r.lidar_site < 0:
            raise InputError(f"robot {name!r} is a {r.kind!r} and has no LiDAR mount", field="robot")
        return r.lidar_site

    def mass(self, name: str) -> float:
        """Total mass of the robot, kg."""
        return float(self.model.body_subtreemass[self._robot(name).root_body])

    def inertia(self, name: str) -> np.ndarray:
        """Principal inertia (3,) of the robot's base body about its COM, kg m^2."""
        return self.model.body_inertia[self._robot(name).base_body].copy()

    # -- state --------------------------------------------------------------------------------------
    def pose(self, name: str) -> Pose:
        """World pose of the robot's root frame."""
        r = self._robot(name)
        q = self.data.qpos[r.qpos_adr : r.qpos_adr + 7]
        roll, pitch, yaw = quat_to_euler(q[3:7])
        return Pose(q[0:3].copy(), q[3:7].copy(), roll, pitch, yaw)

    def root_state(self, name: str) -> tuple[list[float], list[float]]:
        """Root-frame state as plain floats in one call, for controllers at 50 Hz.

        Returns (qpos7, qvel6): position (3) m and quat wxyz (4); linear velocity (3) m/s world frame and
        angular velocity (3) rad/s body frame.
        """
        r = self._robot(name)
        a, b = r.qpos_adr, r.qvel_adr
        return self._qpos[a : a + 7].tolist(), self._qvel[b : b + 6].tolist()

    def twist(self, name: str) -> Twist:
        """Linear velocity (world frame) and angular velocity (body frame) of the robot's root frame."""
        r = self._robot(name)
        v = self.data.qvel[r.qvel_adr : r.qvel_adr + 6]
        return Twist(v[0:3].copy(), v[3:6].copy())

    def imu(self, name: str) -> Imu:
        """The robot's IMU sensors (accelerometer, gyro, orientation) at the last step."""
        r = self._robot(name)
        s = self.data.sensordata
        return Imu(s[r.sens_accel].copy(), s[r.sens_gyro].copy(), s[r.sens_quat].copy())

    def joint_positions(self, name: str) -> np.ndarray:
        """Angles (rad) of the robot's own joints (a UGV's wheels in models.ugv.WHEELS order; UAV: empty)."""
        return self.data.qpos[self._robot(name).joint_qpos]

    def joint_velocities(self, name: str) -> np.ndarray:
        """Speeds (rad/s) of the robot's own joints, same order as ``joint_positions``."""
        return self.data.qvel[self._robot(name).joint_qvel]

    def joint_torques(self, name: str) -> np.ndarray:
        """Actuator torque (N m) at each of the robot's own joints, same order as ``joint_positions``.

        With one motor per side (models.ugv ``drive="side"``) this is the motor's torque as the coupling
        shares it between the side's two wheels at this step.
        """
        return self.data.qfrc_actuator[self._robot(name).joint_qvel]

    # -- actuation ----------------------------------------------------------------------------------
    def control_names(self, name: str) -> tuple[str, ...]:
        """Actuator names of the robot, in the order ``set_controls`` takes them."""
        return tuple(self.model.actuator(int(i)).name for i in self._robot(name).actuators)

    def ctrl_range(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) control limits of the robot's actuators (rad/s for wheels, N for thrusts)."""
        r = self._robot(name)
        return r.ctrl_lo.copy(), r.ctrl_hi.copy()

    def set_controls(self, name: str, values: Sequence[float] | np.ndarray) -> None:
        """Write the robot's actuator commands; raise RunError when one is non-finite or out of range.

        Controllers clip to their limits on purpose (and say so); a value outside the actuator range here
        is a bug, so it is refused rather than clamped silently by MuJoCo.
        """
        r = self._robot(name)
        vals = values.tolist() if isinstance(values, np.ndarray) else list(map(float, values))
        lo, hi = r.ctrl_lo_list, r.ctrl_hi_list
        box = r.ctrl_box
        if box is not None and len(vals) == len(lo):  # one range for all: three builtins instead of a loop
            total = sum(vals)
            if total - total == 0.0 and box[0] <= min(vals) and max(vals) <= box[1]:  # finite, in range
                if r.act_slice is not None:
                    self._ctrl[r.act_slice] = vals
                else:
                    self._ctrl[r.actuators] = vals
                return
        if len(vals) != len(lo):
            raise RunError(
                f"{name}: expected {len(lo)} controls {self.control_names(name)}, got {len(vals)} values"
            )
        for v, a, b in zip(vals, lo, hi, strict=True):
            if not a <= v <= b:  # NaN fails too
                raise RunError(
                    f"{name}: controls {vals} outside {r.ctrl_lo.tolist()}..{r.ctrl_hi.tolist()} "
                    f"for {self.control_names(name)}"
                )
        if r.act_slice is not None:
            self._ctrl[r.act_slice] = vals
        else:
            self._ctrl[r.actuators] = vals

    def airborne(self, name: str) -> bool:
        """Whether the UAV's terrain contacts are switched off for this tick (see the module docstring)."""
        r = self._robot(name)
        return bool(self._cull is not None and self._cull.air.get(r.name, False))

    # -- stepping -----------------------------------------------------------------------------------
    def step_control(self, on_physics_step: Callable[[World], None] | None = None) -> None:
        """Advance one control period with the controls held; raise PhysicsError on divergence.

        The state at the start of the tick is kept (one cheap copy) so that a divergence can be replayed
        step by step to name the body where it *started* (NaN spreads to every coupled dof within a step).
        ``on_physics_step(world)``, when given, runs after every physics step (per-step integrals such as
        sim.trials.WheelMeter's wheel work); the steps are then taken one at a time, same trajectory.
        """
        m, d = self.model, self.data
        if self._cull is not None:
            self._cull.update()
        mujoco.mj_getState(m, d, self._tick_start, self._state_sig)
        n = self.rates.control_substeps
        t_min = d.time + (n - 0.5) * self.rates.physics_dt  # less at the end: an auto-reset rewound time
        opt = self._opt
        flags = opt.disableflags
        if on_physics_step is not None:
            skip_sensors = self._nsensor and not flags & _SENSOR_BIT
            for k in range(n):
                if skip_sensors:  # as below: sensors only in the last substep
                    opt.disableflags = flags | _SENSOR_BIT if k < n - 1 else flags
                mujoco.mj_step(m, d)
                on_physics_step(self)
            opt.disableflags = flags
        elif n > 1 and self._nsensor and not flags & _SENSOR_BIT:
            # sensors are read between ticks only: skip them (the accelerometer's post-constraint pass
            # above all) in all but the last substep, which leaves sensordata exactly as before
            opt.disableflags = flags | _SENSOR_BIT
            mujoco.mj_step(m, d, n - 1)
            opt.disableflags = flags
            mujoco.mj_step(m, d, 1)
        else:
            mujoco.mj_step(m, d, n)
        try:
            if d.time < t_min:
                self._fired = ", ".join(
                    mujoco.mjtWarning(int(w)).name for w in _RESET_WARNINGS if self._warn_number[int(w)]
                )
                raise PhysicsError(f"physics diverged: MuJoCo reset the state ({self._reset_label()})")
            self.check()
        except PhysicsError as exc:
            where = self._replay_to_first_bad()
            if where is None:
                raise
            extra = f"; MuJoCo warnings {self._fired}" if self._fired else ""
            raise PhysicsError(f"physics diverged at t={self.time_s:.3f} s: {where}{extra}") from exc

    def _replay_to_first_bad(self) -> str | None:
        """Re-run the last tick one physics step at a time; describe the first non-finite dof found."""
        m, d = self.model, self.data
        mujoco.mj_setState(m, d, self._tick_start, self._state_sig)
        where = self._locate_nonfinite()
        if where is not None:
            return f"non-finite state at {where} before the step"
        before = np.empty_like(self._tick_start)
        for _ in range(self.rates.control_substeps):
            mujoco.mj_getState(m, d, before, self._state_sig)
            t = d.time
            mujoco.mj_step(m, d)
            if d.time < t:  # reset inside the step (a bad acceleration): MuJoCo's own index names it
                where = self._reset_label()
                mujoco.mj_setState(m, d, before, self._state_sig)  # back to the step's start (its time)
                return f"first non-finite state at {where} in the next step"
            where = self._locate_nonfinite()
            if where is not None:
                return f"first non-finite state at {where}"
        return None

    def _reset_label(self) -> str:
        """Where MuJoCo's last auto-reset found its bad value (from its warning's index)."""
        for w in _RESET_WARNINGS:
            if self._warn_number[int(w)]:
                info = int(self.data.warning.lastinfo[int(w)])
                bad_qpos = w == mujoco.mjtWarning.mjWARN_BADQPOS
                label = self._qpos_label(info) if bad_qpos else self._dof_label(info)
                return f"{label} ({mujoco.mjtWarning(int(w)).name})"
        return "an unknown body"

    def reset(self) -> None:
        """Back to the start poses (the scene's rest poses), zero controls, time 0."""
        mujoco.mj_resetData(self.model, self.data)
        if self._cull is not None:
            self._cull.reset()
        mujoco.mj_forward(self.model, self.data)
        self._sync_warnings()

    def _sync_warnings(self) -> None:
        self._warn_seen = self._warn_number[self._warn_idx].copy()
        self._warn_list = self._warn_number.tolist()
        self._warn_total = int(self._warn_number.sum())

    def _body_label(self, body: int) -> str:
        bname = self.model.body(int(body)).name or "world"
        robot = bname.split("/", 1)[0] if "/" in bname else None
        return f"body {bname!r}" + (f" (robot {robot!r})" if robot else "")

    def _dof_label(self, dof: int) -> str:
        if 0 <= dof < self.model.nv:
            return self._body_label(self.model.dof_bodyid[dof]) + f", dof {dof}"
        return "an unknown body"

    def _qpos_label(self, adr: int) -> str:
        if 0 <= adr < self.model.nq:
            jnt = int(np.searchsorted(self.model.jnt_qposadr, adr, side="right") - 1)
            return self._body_label(self.model.jnt_bodyid[jnt]) + f", qpos {adr}"
        return "an unknown body"

    def _locate_nonfinite(self) -> str | None:
        """The body of the first non-finite velocity, acceleration or position; None when all are finite."""
        d = self.data
        for vec in (d.qvel, d.qacc):
            bad = np.flatnonzero(~np.isfinite(vec))
            if bad.size:
                return self._dof_label(int(bad[0]))
        bad = np.flatnonzero(~np.isfinite(d.qpos))
        return self._qpos_label(int(bad[0])) if bad.size else None

    def check(self) -> None:
        """Raise PhysicsError when the state is non-finite, runs away, or MuJoCo raised a warning."""
        d = self.data
        self._fired = ""
        numbers = self._warn_number.tolist()  # plain ints: cheaper than a numpy reduction on 8 values
        if numbers != self._warn_list:
            self._warn_list = numbers
            counts = self._warn_number[self._warn_idx]
            self._warn_total = int(sum(numbers))
            fired = [w for k, w in enumerate(_FATAL_WARNINGS) if counts[k] > self._warn_seen[k]]
            self._warn_seen = counts.copy()
            if fired:
                names = ", ".join(mujoco.mjtWarning(int(w)).name for w in fired)
                self._fired = names
                where = self._locate_nonfinite()
                if where is None:  # state still finite: fall back on MuJoCo's own index
                    w = fired[0]
                    info = int(d.warning.lastinfo[int(w)])
                    if w in (mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC):
                        where = self._dof_label(info)
                    elif w == mujoco.mjtWarning.mjWARN_BADQPOS:
                        where = self._qpos_label(info)
                    else:
                        where = f"(MuJoCo info {info})"
                raise PhysicsError(f"physics diverged at t={self.time_s:.3f} s: MuJoCo {names} at {where}")
        # fast path: one dot product is finite and small iff every velocity is finite and small; the
        # positions' squared norm is finite iff they are (or overflows only far beyond any tile)
        qvel, qpos = self._qvel, self._qpos
        energy = float(qvel @ qvel)
        if energy <= MAX_LINEAR_SPEED * MAX_LINEAR_SPEED and math.isfinite(float(qpos @ qpos)):
            return
        where = self._locate_nonfinite()
        if where is not None:
            raise PhysicsError(f"physics diverged at t={self.time_s:.3f} s: non-finite state at {where}")
        speed = np.abs(qvel)
        if speed.max() > MAX_ANGULAR_SPEED or (
            self._free_qvel.size and speed[self._free_qvel].max() > MAX_LINEAR_SPEED
        ):
            dof = int(np.argmax(speed))
            if self._free_qvel.size and speed[self._free_qvel].max() > MAX_LINEAR_SPEED:
                dof = int(self._free_qvel[np.argmax(speed[self._free_qvel])])
            raise PhysicsError(
                f"physics diverged at t={self.time_s:.3f} s: runaway velocity {qvel[dof]:.3g} at "
                f"{self._dof_label(dof)}"
            )
