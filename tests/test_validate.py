"""`mps validate`: grid vs physics on the same seeded episodes (sim/validation.py, validation_grid.py)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from models.errors import InputError
from policies.policy import Policy, load_policy
from policies.tiles import load_tile
from policies.validation_grid import ALL_TILES, aggregate, draw_episodes, episode_seeds, markdown_table
from scripts.mps import main
from sim.validation import ValidationConfig, validate
from sim.validation_drive import drive_policy, physics_terrain

PHYSICS_FIELDS = {
    "outcome",
    "success",
    "time_s",
    "path_m",
    "xte_mean_m",
    "xte_max_m",
    "max_roll_deg",
    "max_pitch_deg",
    "energy_j",
    "mean_tau",
}
ROW_FIELDS = {
    "success_grid",
    "success_physics",
    "grid_only",
    "time_grid_s",
    "time_physics_s",
    "path_grid_m",
    "path_physics_m",
    "xte_mean_m",
    "max_roll_deg",
    "max_pitch_deg",
    "tipovers",
    "stuck",
    "energy_j",
    "mean_tau_grid",
    "mean_tau_physics",
    "success_predicted",
    "predicted_minus_physics",
    "twin_agreement",
    "predicted_failures",
    "failure_kinds",
    "failures_within_limits",
}


def test_same_seed_same_start_goal_pairs():
    seeds = episode_seeds(7, 3)
    assert seeds == episode_seeds(7, 3)
    a = draw_episodes("builtin", size=12, seeds=seeds)
    b = draw_episodes("builtin", size=12, seeds=episode_seeds(7, 3))
    assert [(e.layout.start, e.layout.goal, e.layout.origin) for e in a] == [
        (e.layout.start, e.layout.goal, e.layout.origin) for e in b
    ]
    c = draw_episodes("builtin", size=12, seeds=episode_seeds(8, 3))
    assert [(e.layout.start, e.layout.goal) for e in a] != [(e.layout.start, e.layout.goal) for e in c]
    for e in a:  # start and goal at least size // 2 steps apart, as the env draws them
        assert e.layout.shortest_steps >= 6


def test_physics_terrain_pads_with_the_tiles_own_neighbours(monkeypatch):
    ep = draw_episodes("builtin", size=10, seeds=[3])[0]
    t = physics_terrain(ep, 3)
    assert t.shape == (16, 16)
    np.testing.assert_allclose(t.height[3:13, 3:13], ep.layout.height)
    r0, c0 = ep.layout.origin
    tile = load_tile("builtin")
    if r0 >= 3 and c0 >= 3:  # the margin is the real tile around the crop, not repeated edges
        want = tile.height[r0 - 3, c0 - 3] - tile.height[r0, c0]
        np.testing.assert_allclose(t.height[0, 0] - t.height[3, 3], want)
    # a split name ("eval") is resolved to the tile the crop came from
    monkeypatch.setattr("policies.tiles.resolve_sources", lambda source: (("builtin",), False))
    ev = dataclasses.replace(ep, source="eval")
    np.testing.assert_allclose(physics_terrain(ev, 3).height, t.height)
    flat = draw_episodes("flat", size=10, seeds=[3])[0]
    assert physics_terrain(flat, 2).shape == (14, 14)


def test_astar_on_a_procedural_tile_writes_json_and_table(tmp_path):
    out = tmp_path / "v"
    args = "validate --controller astar --dem procedural --episodes 1 --size 10 --seed 1 --quiet --out"
    rc = main([*args.split(), str(out)])
    assert rc == 0
    doc = json.loads((out / "validation.json").read_text())
    (ep,) = doc["episodes"]
    assert ep["controller"] == "astar" and ep["tile"] == "procedural"
    assert PHYSICS_FIELDS <= set(ep["physics"])
    assert {
        "success",
        "time_s",
        "path_m",
        "mean_tau",
        "cells",
        "predicted_success",
        "predicted_failure",
    } <= set(ep["grid"])
    assert doc["config"]["robot"]["tau_threshold"] == pytest.approx(0.158)  # the twin's limits are recorded
    assert ep["physics"]["energy_j"] > 0
    assert ep["physics"]["path_m"] > 0
    (row,) = doc["rows"]
    assert ROW_FIELDS <= set(row)
    md = (out / "validation.md").read_text()
    assert "| astar | procedural | 1 |" in md and "Grid twin limits" in md
    for png in ("success.png", "tau.png", "paths.png"):
        assert (out / png).stat().st_size > 1000


def test_flat_case_grid_and_physics_agree():
    res = validate(["astar", "greedy"], ["flat"], ValidationConfig(size=8, episodes=1, seed=2))
    assert len(res["episodes"]) == 2
    for ep in res["episodes"]:
        g, p = ep["grid"], ep["physics"]
        assert g["success"] and p["success"], (ep["controller"], p["detail"])
        assert p["max_roll_deg"] < 5 and p["max_pitch_deg"] < 5
        assert p["xte_max_m"] < 0.5
        assert p["blocked_cells_entered"] == 0
        assert abs(p["path_m"] - g["path_m"]) < 0.35 * g["path_m"]
    greedy = next(e["physics"] for e in res["episodes"] if e["controller"] == "greedy")
    # the policy read its neighbours from the LiDAR map: flat ground senses as easy ground
    assert greedy["decisions"] >= 4
    assert greedy["tau8_mae"] is not None and greedy["tau8_mae"] < 0.15
    assert all(r["grid_only"] == 0 for r in res["rows"])


def test_missing_weights_is_an_input_error(tmp_path, capsys):
    rc = main(
        [
            "validate",
            "--controller",
            "a2c",
            "--weights",
            f"a2c={tmp_path / 'none.zip'}",
            "--dem",
            "flat",
            "--episodes",
            "1",
            "--size",
            "8",
            "--out",
            str(tmp_path / "o"),
            "--quiet",
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert "weights" in err and "none.zip" in err
    assert not (tmp_path / "o").exists()


def test_unknown_controller_lists_the_valid_ones(tmp_path, capsys):
    rc = main(["validate", "--controller", "rrt", "--dem", "flat", "--episodes", "1", "--out", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "rrt" in err and "astar" in err and "ga" in err
    with pytest.raises(InputError):
        ValidationConfig(size=3)


def _rec(ctrl, g_ok, p_ok, outcome=None):
    phys = {
        "success": p_ok,
        "outcome": outcome or ("success" if p_ok else "stuck"),
        "time_s": 10.0,
        "path_m": 5.0,
        "xte_mean_m": 0.1,
        "xte_max_m": 0.3,
        "max_roll_deg": 4.0,
        "max_pitch_deg": 6.0,
        "energy_j": 100.0,
        "mean_tau": 0.5,
    }
    grid = {"success": g_ok, "time_s": 8.0, "path_m": 8.0, "mean_tau": 0.6}
    return {"controller": ctrl, "tile": "t", "grid": grid, "physics": phys}


def test_aggregate_counts_grid_only_failures():
    recs = [
        _rec("a2c", True, True),
        _rec("a2c", True, False),
        _rec("a2c", False, False, "tipover"),
        _rec("astar", True, True),
    ]
    rows = {r["controller"]: r for r in aggregate(recs)}
    a = rows["a2c"]
    assert a["episodes"] == 3
    assert a["success_grid"] == pytest.approx(2 / 3) and a["success_physics"] == pytest.approx(1 / 3)
    assert a["grid_only"] == 1 and a["physics_only"] == 0
    assert a["tipovers"] == 1 and a["stuck"] == 1
    assert a["energy_j_per_m"] == pytest.approx(20.0)
    assert rows["astar"]["grid_only"] == 0
    assert markdown_table(list(rows.values())).count("\n") == 4
    two = aggregate([*recs, {**_rec("a2c", True, False), "tile": "u"}])
    pooled = next(r for r in two if r["controller"] == "a2c" and r["tile"] == ALL_TILES)
    assert pooled["episodes"] == 4 and pooled["grid_only"] == 2
    assert [r["tile"] for r in two][-2:] == [ALL_TILES, ALL_TILES]


class _PatchToGoal(Policy):
    """A ``patch``-variant stand-in: the move closest to the goal direction (obs[3:5] = sin, cos)."""

    name = "patch_to_goal"
    variant = "patch"

    def __init__(self) -> None:
        self.seen: list = []

    def act(self, observation, *, deterministic=True, rng=None) -> int:
        o = np.asarray(observation, dtype=np.float64)
        self.seen.append(o)
        s, c = o[3], o[4]
        dirs = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]  # N, S, E, W as (sin, cos)
        return int(np.argmax([s * ds + c * dc for ds, dc in dirs]))


def test_patch_variant_policy_reads_the_sensed_window():
    ep = draw_episodes("flat", size=8, seeds=episode_seeds(4, 1))[0]
    pol = _PatchToGoal()
    rec = drive_policy(ep, pol, ValidationConfig(size=8, episodes=1), np.random.default_rng(0))
    assert rec["success"], rec["detail"]
    patch = np.asarray(pol.seen[-1][6:31]).reshape(5, 5)
    free = patch[patch >= 0]
    # flat ground: every sensed (or unknown -> 0.5) free cell reads easy or unknown, never blocked-low
    assert free.size > 0 and np.all(free >= 0.5 - 1e-9)


def test_same_seed_same_physics_and_random_controller_runs():
    cfg = ValidationConfig(size=6, episodes=1, seed=5)
    a = validate(["astar", "random"], ["flat"], cfg)
    b = validate(["astar", "random"], ["flat"], cfg)
    for x, y in zip(a["episodes"], b["episodes"], strict=True):
        assert x["physics"]["outcome"] == y["physics"]["outcome"]
        assert x["physics"]["energy_j"] == y["physics"]["energy_j"]
        assert x["physics"]["path_xy"] == y["physics"]["path_xy"]
        assert x["grid"]["cells"] == y["grid"]["cells"]


def test_virtual_obstacles_are_blocked_for_the_sensing_policy(monkeypatch):
    import sim.validation_drive as sv

    seen = []
    real = sv._observation

    def spy(drive, env, policy, stats):
        obs = real(drive, env, policy, stats)
        seen.append((env.neighbour_tau(), obs))
        return obs

    monkeypatch.setattr(sv, "_observation", spy)
    res = validate(["greedy"], ["flat"], ValidationConfig(size=10, episodes=1, seed=3, obstacle_fraction=0.2))
    (ep,) = res["episodes"]
    ep0 = draw_episodes("flat", size=10, seeds=episode_seeds(3, 1), obstacle_fraction=0.2)[0]
    assert ep0.layout.blocked.sum() >= 20
    grid_cells = [tuple(c) for c in ep["grid"]["cells"]]
    assert not any(ep0.layout.blocked[c] for c in grid_cells)
    p = ep["physics"]
    assert p["outcome"] in ("success", "step_limit", "stuck", "timeout")
    assert p["decisions"] >= 1
    # in physics the policy read -1 exactly where a neighbour is an obstacle or off the grid
    assert seen
    for true8, obs in seen:
        np.testing.assert_array_equal(obs[2:] == -1.0, true8 == -1.0)


def test_route_cells_hands_the_follower_the_policys_next_cells(monkeypatch):
    import sim.validation as sv

    routes: list[int] = []
    real = sv._Drive.new_route

    def spy(self, points_xy):
        routes.append(len(points_xy))
        return real(self, points_xy)

    monkeypatch.setattr(sv._Drive, "new_route", spy)
    ep = draw_episodes("flat", size=8, seeds=episode_seeds(2, 1))[0]
    greedy = load_policy("greedy")
    cfg1 = ValidationConfig(size=8, episodes=1, route_cells=1)
    one = drive_policy(ep, greedy, cfg1, np.random.default_rng(0))
    assert one["success"] and max(routes) == 1  # the thesis's execution: one cell at a time
    routes.clear()
    cfg3 = ValidationConfig(size=8, episodes=1, route_cells=3)
    three = drive_policy(ep, greedy, cfg3, np.random.default_rng(0))
    assert three["success"], three["detail"]
    assert max(routes) == 3 and routes[0] == 3  # three cells ahead from the first decision on
    assert three["decisions"] == one["decisions"]  # the same grid moves, driven as one route
    with pytest.raises(InputError, match="route_cells"):
        ValidationConfig(route_cells=0)


def test_gentle_crop_filter_keeps_only_gentle_draws_in_draw_order():
    from policies.validation_grid import crop_slope_p90, select_episodes

    every = select_episodes("builtin", size=12, seed=3, episodes=12)
    p90 = sorted(crop_slope_p90(e.layout) for e in every)
    limit = p90[len(p90) // 2]  # about half of the draws qualify
    kept = select_episodes("builtin", size=12, seed=3, episodes=3, max_slope_p90=limit)
    assert len(kept) == 3 and all(crop_slope_p90(e.layout) < limit for e in kept)
    # a kept episode is the same draw as without the filter: same index, seed, crop, start and goal
    by_index = {e.index: e for e in every}
    for e in kept:
        twin = by_index.get(e.index)
        if twin is not None:
            assert (e.seed, e.layout.origin, e.layout.start, e.layout.goal) == (
                twin.seed,
                twin.layout.origin,
                twin.layout.start,
                twin.layout.goal,
            )
    assert [e.index for e in kept] == sorted(e.index for e in kept)
    first = min(i for i, e in by_index.items() if crop_slope_p90(e.layout) < limit)
    assert kept[0].index == first
    with pytest.raises(InputError, match="nine cells in ten"):
        select_episodes("builtin", size=12, seed=3, episodes=2, max_slope_p90=0.001)
    with pytest.raises(InputError):
        ValidationConfig(max_slope_p90=-1.0)


def test_validate_cli_takes_the_gentle_filter(tmp_path):
    out = tmp_path / "v"
    args = ["validate", "--controller", "astar", "--dem", "flat", "--episodes", "1", "--size", "8"]
    rc = main([*args, "--max-slope-p90", "13", "--out", str(out), "--quiet"])
    assert rc == 0
    data = json.loads((out / "validation.json").read_text())
    assert data["config"]["max_slope_p90"] == 13.0
    assert all(e["slope_p90_deg"] < 13.0 for e in data["episodes"])
    for e in data["episodes"]:  # the route driven: made drivable, from the start to the goal centre
        assert e["grid"]["route_xy"][0] == [e["start"][1] + 0.5, e["start"][0] + 0.5]
        assert e["grid"]["route_xy"][-1] == [e["goal"][1] + 0.5, e["goal"][0] + 0.5]
