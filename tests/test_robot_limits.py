"""The physics UGV's limits in one place (mission/robot_limits.py) and the grid twin that applies them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mission.features import slope_map_deg
from mission.robot_limits import SOURCES, RobotLimits, first_violation, limits_from_matrix
from models.errors import InputError
from policies.validation_grid import (
    Episode,
    aggregate,
    draw_episodes,
    episode_seeds,
    failure_kind,
    twin_verdict,
)


def test_defaults_have_sources_and_load_from_json(tmp_path):
    lim = RobotLimits()
    assert set(SOURCES) == set(lim.to_dict()["limits"])
    assert lim.tau_threshold == pytest.approx(0.158)  # docs/calibration.md
    p = tmp_path / "limits.json"
    p.write_text(json.dumps({"max_pivot_slope_deg": 18.0}))
    got = RobotLimits.load(p)
    assert got.max_pivot_slope_deg == 18.0 and got.max_climb_deg == lim.max_climb_deg
    p.write_text(json.dumps({"max_pivot_slope": 18.0}))
    with pytest.raises(InputError, match="unknown limit"):
        RobotLimits.load(p)
    with pytest.raises(InputError, match="tau_threshold"):
        RobotLimits(tau_threshold=1.5)


def test_limits_from_matrix_take_the_steepest_plane_below_the_first_failure():
    def rows(ok_upto, headings=("uphill", "downhill")):
        return [
            {"slope_deg": d, "heading": h, "success": d <= ok_upto} for d in (0, 5, 10, 15) for h in headings
        ]

    pivots = rows(10)
    pivots[1]["success"] = False  # one heading at 0 deg fails: no clean slope at all
    matrix = {"drives": {"side": {"climb": rows(10), "descent": rows(5), "pivot": pivots}}}
    assert limits_from_matrix(matrix) == {"max_climb_deg": 10.0, "max_descent_deg": 5.0}
    with pytest.raises(InputError, match="no drivetrain 'wheel'"):
        limits_from_matrix(matrix, "wheel")


@pytest.mark.slow
def test_default_limits_are_the_edge_of_the_drivetrain_matrix():
    """The defaults are what the matrix measures (docs/robots.md): climbs and descents hold at the
    limit and fail 5 deg past it; every pivot holds at the limit."""
    from models.ugv import UgvParams
    from scripts.robot_matrix import HEADINGS, climb_trial, descent_trial, pivot_trial, plane

    lim, params = RobotLimits(), UgvParams()
    for trial, edge in ((climb_trial, lim.max_climb_deg), (descent_trial, lim.max_descent_deg)):
        assert trial(edge, params)["success"], trial.__name__
        assert not trial(edge + 5.0, params)["success"], trial.__name__
    ground = plane(lim.max_pivot_slope_deg)
    for yaw in HEADINGS.values():
        assert pivot_trial(ground, params, yaw, 90)["success"]


def _maps(height):
    tau = np.full(height.shape, 0.8)
    return height, tau, slope_map_deg(height, 1.0)


def test_climb_descent_tau_and_pivot_rules():
    h = np.zeros((6, 6))
    h[:, 3:] = math.tan(math.radians(44.0))  # a 44 deg step up between columns 2 and 3
    height, tau, slope = _maps(h)
    east = [(1, 0), (1, 1), (1, 2), (1, 3)]
    v = first_violation(east, height, tau, slope, 1.0, RobotLimits(), pivots=False)
    assert v.rule == "climb" and v.index == 3 and v.value == pytest.approx(44.0)
    v = first_violation(east[::-1], height, tau, slope, 1.0, RobotLimits(), pivots=False)
    assert v.rule == "descent"
    assert (
        first_violation(east, height, tau, slope, 1.0, RobotLimits(max_climb_deg=45.0), pivots=False) is None
    )
    tau[1, 1] = 0.1  # under the threshold (0.158)
    assert first_violation(east, height, tau, slope, 1.0, RobotLimits(), pivots=False).rule == "tau"
    # a 90 deg turn in cell (1, 2), whose slope feature is 44 deg (its east neighbour is the step)
    tau[1, 1] = 0.8
    turn = [(1, 0), (1, 1), (1, 2), (2, 2)]
    lim = RobotLimits(max_pivot_slope_deg=30.0)
    assert first_violation(turn, height, tau, slope, 1.0, lim, pivots=False) is None
    v = first_violation(turn, height, tau, slope, 1.0, lim, pivots=True)
    assert v.rule == "pivot" and v.cell == (2, 2)
    assert (
        first_violation(turn, height, tau, slope, 1.0, RobotLimits(max_pivot_slope_deg=45.0), pivots=True)
        is None
    )


def test_twin_predicts_success_on_flat_ground_and_failure_over_a_weak_cell():
    ep = draw_episodes("flat", size=8, seeds=episode_seeds(1, 1))[0]
    lay = ep.layout
    path = [lay.start]
    r, c = lay.start
    while (r, c) != lay.goal:  # a plain staircase to the goal
        if r != lay.goal[0]:
            r += 1 if lay.goal[0] > r else -1
        else:
            c += 1 if lay.goal[1] > c else -1
        path.append((r, c))
    rec = {"success": True, "cells": [list(x) for x in path]}
    assert twin_verdict(ep, rec, controller="a2c", limits=RobotLimits())["predicted_success"]
    weak = lay.tau.copy()
    weak[path[2]] = 0.1
    ep2 = Episode(ep.source, 0, ep.seed, type(lay)(**{**lay.__dict__, "tau": weak}))
    v = twin_verdict(ep2, rec, controller="astar", limits=RobotLimits())
    assert not v["predicted_success"] and v["predicted_failure"]["rule"] == "tau"
    assert v["predicted_failure"]["cell"] == list(path[2])
    lost = twin_verdict(ep, {**rec, "success": False}, controller="a2c", limits=RobotLimits())
    assert lost["predicted_failure"]["rule"] == "grid"


def test_aggregate_reports_predicted_physics_and_their_difference():
    def rec(pred, phys):
        g = {
            "success": True,
            "predicted_success": pred,
            "predicted_failure": None if pred else {"rule": "tau"},
            "time_s": 1.0,
            "path_m": 1.0,
            "mean_tau": 0.5,
        }
        p = {
            "success": phys,
            "outcome": "success" if phys else "stuck",
            "time_s": 1.0,
            "path_m": 1.0,
            "xte_mean_m": 0.0,
            "xte_max_m": 0.0,
            "max_roll_deg": 0.0,
            "max_pitch_deg": 0.0,
            "energy_j": 1.0,
            "mean_tau": 0.5,
        }
        return {"controller": "a2c", "tile": "t", "grid": g, "physics": p}

    (row,) = aggregate([rec(True, True), rec(False, False), rec(True, False), rec(True, True)])
    assert row["success_predicted"] == 0.75 and row["success_physics"] == 0.5
    assert row["predicted_minus_physics"] == pytest.approx(0.25)
    assert row["twin_agreement"] == 0.75 and row["predicted_failures"] == {"tau": 1}


def test_failure_kind_names_the_manoeuvre_and_judges_it_by_the_limits():
    end = {"tau": 0.6, "slope_deg": 12.0, "heading_error_deg": 80.0, "grade_deg": 5.0}
    assert failure_kind("stuck", end, RobotLimits()) == {"failure_kind": "stuck:pivot", "within_limits": True}
    assert not failure_kind("stuck", end, RobotLimits(max_pivot_slope_deg=10.0))["within_limits"]
    climb = {**end, "heading_error_deg": 20.0, "grade_deg": 42.0}
    assert failure_kind("stuck", climb, RobotLimits()) == {
        "failure_kind": "stuck:climb",
        "within_limits": False,
    }
    down = {**end, "heading_error_deg": 20.0, "grade_deg": -10.0, "tau": 0.1}
    assert failure_kind("tipover", down, RobotLimits()) == {
        "failure_kind": "tipover:descent",
        "within_limits": False,  # tau under the threshold
    }
    level = {**end, "heading_error_deg": None, "grade_deg": None}
    assert failure_kind("stuck", level, RobotLimits())["failure_kind"] == "stuck:drive"
