"""The quadrotor: rotor directions, the mixer and its saturation priorities, take-off and 5 m hover,
a 20 m flight, terrain following, and motor limits."""

from __future__ import annotations

import numpy as np
import pytest

from models.quadrotor import ROTORS, SPIN, QuadrotorParams
from models.scene import RobotPlacement
from models.terrain import flat, procedural
from sim.control.mixer import Mixer
from sim.follower import UavFollower
from sim.world import World


def _world(terrain=None, x=10.0, y=10.0):
    return World.build(terrain or flat(40, 40), [RobotPlacement("uav1", "uav", x, y, 0.0)])


def test_model_mass_and_motor_limits():
    w = _world()
    assert w.mass("uav1") == pytest.approx(1.325)
    lo, hi = w.ctrl_range("uav1")
    np.testing.assert_allclose(lo, 0.0)
    np.testing.assert_allclose(hi, 13.0)
    assert [n.split("_")[-1] for n in w.control_names("uav1")] == list(ROTORS)


def test_rotor_reaction_torques_have_the_documented_directions():
    # more thrust on the clockwise rotors (spin -1) must yaw the airframe counter-clockwise (+z)
    w = _world()
    hover = w.mass("uav1") * 9.81 / 4
    extra = np.array([0.5 if s < 0 else -0.5 for s in SPIN])
    for _ in range(25):
        w.set_controls("uav1", hover + extra)
        w.step_control()
    assert w.twist("uav1").angular[2] > 0.05
    assert abs(w.twist("uav1").angular[0]) < 0.01 and abs(w.twist("uav1").angular[1]) < 0.01


def test_mixer_inverts_the_allocation():
    mixer = Mixer.from_params(QuadrotorParams())
    req_t, req_tau = 14.0, np.array([0.2, -0.3, 0.05])
    out = mixer.mix(req_t, req_tau)
    assert not out.saturated
    t, tau = mixer.wrench(out.thrusts)
    assert t == pytest.approx(req_t)
    np.testing.assert_allclose(tau, req_tau, atol=1e-12)


def test_mixer_saturation_keeps_roll_pitch_and_drops_yaw_first():
    mixer = Mixer.from_params(QuadrotorParams())
    out = mixer.mix(13.0, np.array([0.3, 0.2, 2.0]))  # a yaw request far beyond the drag torque
    assert out.saturated
    assert np.all(out.thrusts >= 0.0) and np.all(out.thrusts <= 13.0)
    t, tau = mixer.wrench(out.thrusts)
    np.testing.assert_allclose(tau[:2], [0.3, 0.2], atol=1e-9)  # attitude kept exactly
    assert t == pytest.approx(13.0)  # collective kept
    assert 0.0 < tau[2] < 2.0  # yaw reduced, same sign
    # roll beyond what the rotors can give: scaled down, direction kept, still in range
    out = mixer.mix(20.0, np.array([10.0, -5.0, 0.0]))
    t, tau = mixer.wrench(out.thrusts)
    assert np.all(out.thrusts >= -1e-12) and np.all(out.thrusts <= 13.0 + 1e-12)
    assert tau[0] / tau[1] == pytest.approx(-2.0)
    # thrust beyond the motors with a small roll: roll kept, collective gives way
    out = mixer.mix(60.0, np.array([0.4, 0.0, 0.0]))
    t, tau = mixer.wrench(out.thrusts)
    assert tau[0] == pytest.approx(0.4) and t < 52.0 + 1e-9


def _fly(world, f, seconds, every=None):
    for _ in range(round(seconds / world.rates.control_dt)):
        f.update()
        world.step_control()
        if every is not None:
            every()


def _fly_until_done(world, f, seconds):
    """Step at most ``seconds`` of control ticks, stopping once the follower is done."""
    for _ in range(int(seconds / world.rates.control_dt)):
        f.update()
        world.step_control()
        if f.done:
            break


def test_takes_off_and_holds_5m_hover_within_10cm():
    w = _world()
    f = UavFollower(w, "uav1", altitude=5.0)
    f.update()
    w.step_control()
    assert w.pose("uav1").position[2] < 0.2  # no route yet: stays on the ground
    f.set_route([[10.0, 10.0]])
    _fly(w, f, 5.0)
    errors, thrusts = [], []

    def sample():
        errors.append(np.linalg.norm(w.pose("uav1").position - [10.0, 10.0, 5.0]))
        thrusts.append(w.data.ctrl[:4].copy())

    _fly(w, f, 5.0, sample)
    assert f.done
    assert max(errors) < 0.1
    thrusts = np.array(thrusts)
    assert thrusts.min() >= 0.0 and thrusts.max() <= 13.0


def test_flies_to_a_waypoint_20m_away_within_30cm():
    w = _world(flat(20, 50), 5.0, 10.0)
    f = UavFollower(w, "uav1", altitude=5.0, speed=5.0)
    f.set_route([[5.0, 10.0]])
    _fly(w, f, 6.0)
    f.set_route([[25.0, 10.0]])
    _fly_until_done(w, f, 15.0)
    assert f.done
    target = np.array([25.0, 10.0, 5.0])
    errs = []
    _fly(w, f, 2.0, lambda: errs.append(np.linalg.norm(w.pose("uav1").position - target)))
    assert max(errs) < 0.3
    assert f.max_cross_track_error_m < 0.3


def test_keeps_its_height_above_rolling_ground(rng):
    terrain = procedural(40, 40, 1.0, rng=rng, relief_m=4.0)
    w = _world(terrain, 5.0, 20.0)
    f = UavFollower(w, "uav1", altitude=6.0, speed=3.0)
    f.set_route([[35.0, 20.0]])
    agl = []

    def sample():
        p = w.pose("uav1").position
        if f.phase != "takeoff":
            agl.append(p[2] - terrain.height_at(p[0], p[1]))

    _fly(w, f, 20.0, sample)
    assert f.done
    assert min(agl) > 4.5 and max(agl) < 8.0


def test_new_route_in_flight_keeps_flying_and_arrives():
    w = _world(flat(40, 40), 5.0, 5.0)
    f = UavFollower(w, "uav1", altitude=4.0, speed=4.0)
    f.set_route([[35.0, 5.0]])
    _fly(w, f, 6.0)
    speed_before = np.linalg.norm(w.twist("uav1").linear[:2])
    f.set_route([[20.0, 30.0]])
    f.update()
    w.step_control()
    assert f.phase == "route" and np.linalg.norm(w.twist("uav1").linear[:2]) > 0.8 * speed_before
    _fly_until_done(w, f, 20.0)
    assert f.done
    assert np.linalg.norm(w.pose("uav1").position - [20.0, 30.0, 4.0]) < 0.3
