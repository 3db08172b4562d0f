"""Cascaded quadrotor control at 50 Hz: position -> velocity -> acceleration/attitude -> body rates -> mixer.

Loops (each a P or PI on the error of the loop above; gains in ``QuadrotorControlConfig``, bandwidths
spaced ~3x apart so that each inner loop has settled by the time the outer one moves):

1. position (P, 1/s): ``v_des = v_ff + kp_pos * (p_ref - p)``, capped at ``max_speed_xy`` horizontally and
   ``max_climb_mps`` / ``max_descent_mps`` vertically;
2. velocity (PI, 1/s and 1/s^2): ``a_des = kp_vel * (v_des - v) + ki_vel * integral``, horizontal part
   capped at ``max_accel_xy`` and by the tilt limit ``max_tilt_rad``; the integral (bounded) absorbs drag
   and thrust-model errors;
3. attitude (geometric, SO(3)): the desired body z is along ``m (a_des + g)``, heading ``yaw_ref``;
   the collective thrust is that force projected on the *current* body z (so a tilted airframe does not
   lose height); the SO(3) attitude error maps to desired body rates through ``kp_att`` (1/s);
4. rates (P, 1/s): ``tau = I (kp_rate * (w_des - w)) + w x I w`` with the model's inertia;
5. the mixer (sim.control.mixer) turns (thrust, tau) into rotor thrusts with prioritised saturation.

The inner loops run at the control rate too (50 Hz, ZOH between ticks): ``kp_rate * dt = 0.36`` keeps the
discrete rate loop well damped. The mass and inertia come from the compiled model, not constants.

API: ``QuadrotorControlConfig`` (frozen), ``QuadrotorController(config, mass_kg, inertia (3,), mixer)``
with ``update(p_ref, v_ff, yaw_ref, position, quat, velocity_world, omega_body, dt, a_ff=0) -> MixResult`` and
``reset()``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim.control.mixer import Mixer, MixResult

Vec3 = np.ndarray | Sequence[float]
"""A 3-vector (or the wxyz quaternion) as an array or a sequence of floats."""

GRAVITY = 9.81


@dataclass(frozen=True)
class QuadrotorControlConfig:
    """Gains (per loop, x/y/z or roll/pitch/yaw) and limits (m/s, m/s^2, rad, rad/s)."""

    rate_hz: float = 50.0
    kp_pos: tuple[float, float, float] = (1.0, 1.0, 1.5)
    kp_vel: tuple[float, float, float] = (2.2, 2.2, 3.0)
    ki_vel: tuple[float, float, float] = (0.4, 0.4, 1.0)
    vel_i_limit: float = 3.0  # m/s^2 bound on the integral term
    vel_i_window: float = 0.5  # m/s: the integral only runs while the velocity error is smaller than this
    max_speed_xy: float = 8.0
    max_climb_mps: float = 2.5
    max_descent_mps: float = 1.5
    max_accel_xy: float = 4.0
    max_tilt_rad: float = 0.5  # ~29 degrees
    kp_att: tuple[float, float, float] = (6.0, 6.0, 2.5)
    max_rate: tuple[float, float, float] = (3.0, 3.0, 1.5)
    kp_rate: tuple[float, float, float] = (18.0, 18.0, 8.0)


def quat_rows(w: float, x: float, y: float, z: float) -> tuple[tuple[float, float, float], ...]:
    """Rows of the rotation matrix (world from body) of a unit quaternion wxyz, as float tuples."""
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class QuadrotorController:
    """The cascade of the module docstring for one airframe.

    Scalar float maths: 3-vectors are too small for numpy to pay off at 50 Hz with several robots.
    """

    def __init__(self, config: QuadrotorControlConfig, mass_kg: float, inertia: np.ndarray, mixer: Mixer):
        self.cfg = config
        self.mass = float(mass_kg)
        self.inertia = tuple(float(v) for v in np.asarray(inertia, dtype=np.float64).reshape(3))
        self.mixer = mixer
        self._vi = [0.0, 0.0, 0.0]
        self._tan_tilt = math.tan(config.max_tilt_rad)
        self.last_thrust_n = 0.0
        self.last_tilt_rad = 0.0

    def reset(self) -> None:
        """Clear the velocity integrator."""
        self._vi = [0.0, 0.0, 0.0]

    def update(
        self,
        p_ref: Vec3,
        v_ff: Vec3,
        yaw_ref: float,
        position: Vec3,
        quat: Vec3,
        velocity: Vec3,
        omega: Vec3,
        dt: float,
        a_ff: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> MixResult:
        """Rotor thrusts for a reference position, velocity and acceleration.

        p_ref (m), feedforward velocity v_ff (m/s) and acceleration a_ff (m/s^2, e.g. the braking of a speed
        profile, so that the velocity loop does not lag), heading
        yaw_ref (rad); state: position (m), quat wxyz, world velocity (m/s), body rates (rad/s).
        """
        cfg = self.cfg
        px, py, pz = float(position[0]), float(position[1]), float(position[2])
        vx, vy, vz = float(velocity[0]), float(velocity[1]), float(velocity[2])
        # 1. position -> velocity
        kp = cfg.kp_pos
        dvx = float(v_ff[0]) + kp[0] * (float(p_ref[0]) - px)
        dvy = float(v_ff[1]) + kp[1] * (float(p_ref[1]) - py)
        dvz = float(v_ff[2]) + kp[2] * (float(p_ref[2]) - pz)
        sxy = math.hypot(dvx, dvy)
        if sxy > cfg.max_speed_xy:
            dvx, dvy = dvx * cfg.max_speed_xy / sxy, dvy * cfg.max_speed_xy / sxy
        dvz = _clamp(dvz, -cfg.max_descent_mps, cfg.max_climb_mps)
        # 2. velocity -> acceleration (PI, bounded integral)
        ex_, ey_, ez_ = dvx - vx, dvy - vy, dvz - vz
        lim, ki, kv, win = cfg.vel_i_limit, cfg.ki_vel, cfg.kp_vel, cfg.vel_i_window
        vi = self._vi
        # conditional integration: only near the reference (no windup while ramping)
        if -win < ex_ < win:
            vi[0] = _clamp(vi[0] + ki[0] * ex_ * dt, -lim, lim)
        if -win < ey_ < win:
            vi[1] = _clamp(vi[1] + ki[1] * ey_ * dt, -lim, lim)
        if -win < ez_ < win:
            vi[2] = _clamp(vi[2] + ki[2] * ez_ * dt, -lim, lim)
        ax = kv[0] * ex_ + vi[0] + float(a_ff[0])
        ay = kv[1] * ey_ + vi[1] + float(a_ff[1])
        az = kv[2] * ez_ + vi[2] + float(a_ff[2])
        if az < -0.8 * GRAVITY:  # never ask for less than 20 % of hover thrust
            az = -0.8 * GRAVITY
        axy = math.hypot(ax, ay)
        cap = min(cfg.max_accel_xy, (az + GRAVITY) * self._tan_tilt)
        if axy > cap:
            ax, ay = ax * cap / axy, ay * cap / axy
        m = self.mass
        fx, fy, fz = m * ax, m * ay, m * (az + GRAVITY)
        # 3. attitude: desired body axes from the force direction and the heading
        qw, qx, qy, qz = float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])
        # quat_rows inlined (world-from-body rotation matrix)
        r00, r01, r02 = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)
        r10, r11, r12 = 2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)
        r20, r21, r22 = 2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        b3x, b3y, b3z = fx / fn, fy / fn, fz / fn
        cy, sy = math.cos(yaw_ref), math.sin(yaw_ref)
        b2x, b2y, b2z = -b3z * sy, b3z * cy, b3x * sy - b3y * cy  # b3 x (cos, sin, 0)
        n2 = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
        b2x, b2y, b2z = b2x / n2, b2y / n2, b2z / n2
        b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x  # b2 x b3
        thrust = fx * r02 + fy * r12 + fz * r22
        if thrust < 0.0:
            thrust = 0.0
        # e = 0.5 vee(Rd^T R - R^T Rd) with (Rd^T R)[i][j] = b_i . R[:, j]
        ex = 0.5 * ((b3x * r01 + b3y * r11 + b3z * r21) - (b2x * r02 + b2y * r12 + b2z * r22))
        ey = 0.5 * ((b1x * r02 + b1y * r12 + b1z * r22) - (b3x * r00 + b3y * r10 + b3z * r20))
        ez = 0.5 * ((b2x * r00 + b2y * r10 + b2z * r20) - (b1x * r01 + b1y * r11 + b1z * r21))
        ka, mr = cfg.kp_att, cfg.max_rate
        wd0 = _clamp(-ka[0] * ex, -mr[0], mr[0])
        wd1 = _clamp(-ka[1] * ey, -mr[1], mr[1])
        wd2 = _clamp(-ka[2] * ez, -mr[2], mr[2])
        # 4. rates -> torque: I kp (w_des - w) + w x I w
        w0, w1, w2 = float(omega[0]), float(omega[1]), float(omega[2])
        (i0, i1, i2), kr = self.inertia, cfg.kp_rate
        iw0, iw1, iw2 = i0 * w0, i1 * w1, i2 * w2
        torque = (
            i0 * kr[0] * (wd0 - w0) + (w1 * iw2 - w2 * iw1),
            i1 * kr[1] * (wd1 - w1) + (w2 * iw0 - w0 * iw2),
            i2 * kr[2] * (wd2 - w2) + (w0 * iw1 - w1 * iw0),
        )
        self.last_thrust_n = thrust
        self.last_tilt_rad = math.acos(_clamp(r22, -1.0, 1.0))
        return self.mixer.mix(thrust, torque)
