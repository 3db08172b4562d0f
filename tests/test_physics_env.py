"""mps/TerrainNavPhysics-v0 (sim.nav_physics): the grid env's MDP with every decision driven by the UGV.

Tiny flat maps (8 x 8 cells) keep each physics step to a fraction of a second.
"""

from __future__ import annotations

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from policies.env import TerrainNavEnv
from policies.policy import WEIGHTS_DIR, load_policy
from policies.train import TrainConfig, train
from scripts.mps import main
from sim.nav_physics import FAILURE_PENALTY, TerrainNavPhysicsEnv, physics_env_factory
from sim.trials import TrialLimits
from sim.validation import ValidationConfig

TINY = {"size": 8, "source": "flat", "obstacle_fraction": 0.0}


def test_check_env_passes_and_the_id_is_registered():
    env = gym.make("mps/TerrainNavPhysics-v0", **TINY)
    assert isinstance(env.unwrapped, TerrainNavPhysicsEnv)
    grid = gym.make("mps/TerrainNav-v0", **TINY)
    assert env.observation_space == grid.observation_space
    assert env.action_space == grid.action_space
    check_env(env.unwrapped, skip_render_check=True)


def test_episodes_are_the_grid_envs_draws():
    cfg = {"size": 10, "source": "procedural", "obstacle_fraction": 0.2}
    phys, grid = TerrainNavPhysicsEnv(**cfg), TerrainNavEnv(**cfg)
    for seed in (3, None, None, 11):
        phys.reset(seed=seed)
        grid.reset(seed=seed)
        a, b = phys.grid.active_layout, grid.active_layout
        assert (a.start, a.goal) == (b.start, b.goal)
        assert np.array_equal(a.blocked, b.blocked) and np.array_equal(a.height, b.height)


def test_a_policy_reaches_the_goal_and_each_move_scores_eq_325():
    phys = TerrainNavPhysicsEnv(**TINY)
    twin = TerrainNavEnv(**TINY)  # the grid env fed the same moves scores them with eq. 3.25
    policy = load_policy("greedy")
    obs, info = phys.reset(seed=4)
    twin.reset(seed=4)
    assert info["outcome"] is None and obs in phys.observation_space
    for _ in range(phys.config.step_limit):
        a = policy.act(obs)
        obs, r, term, trunc, info = phys.step(a)
        _, r_grid, grid_goal, _, _ = twin.step(a)
        assert obs in phys.observation_space
        assert r == pytest.approx(r_grid + (0.0 if grid_goal or not term else 1.0))
        assert info["cell"] == twin.cell
        if term or trunc:
            break
    assert term and info["is_success"] and info["outcome"] == "success"
    assert info["physics"]["success"] and info["physics"]["time_s"] > 0
    assert info["sim_time_s"] == pytest.approx(info["physics"]["time_s"])


def test_a_physics_failure_ends_the_episode_with_the_penalty():
    stuck_at_once = ValidationConfig(limits=TrialLimits(stuck_s=0.04, max_time_s=300.0))
    phys = TerrainNavPhysicsEnv(physics=stuck_at_once, **TINY)
    twin = TerrainNavEnv(**TINY)
    obs, _ = phys.reset(seed=4)
    twin.reset(seed=4)
    a = load_policy("greedy").act(obs)
    _, r, term, trunc, info = phys.step(a)
    _, r_grid, _, _, _ = twin.step(a)
    assert (term, trunc, info["outcome"], info["is_success"]) == (True, False, "stuck", False)
    assert r == pytest.approx(r_grid - FAILURE_PENALTY)
    assert info["physics"]["outcome"] == "stuck"


def _weights(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist() if n.endswith(".pth")}


def test_one_fine_tuning_iteration_in_physics_over_two_processes(tmp_path):
    init = WEIGHTS_DIR / "a2c.zip"
    cfg = TrainConfig(
        algo="a2c",
        size=8,
        steps=16,  # one A2C update: n_steps 8 x 2 envs
        source="flat",
        n_envs=2,
        vec="subproc",
        eval_freq=0,
        checkpoint_freq=0,
        env={"obstacle_fraction": 0.0},
        init=str(init),
    )
    res = train(cfg, tmp_path / "run", quiet=True, make_env=physics_env_factory(), env_label="physics")
    meta = json.loads((tmp_path / "run" / "model.json").read_text())
    assert meta["trained_in"] == "physics" and meta["init"] == str(init)
    tuned, shipped = _weights(res.model_path), _weights(init)
    assert tuned.keys() == shipped.keys()
    assert tuned["policy.pth"] != shipped["policy.pth"]  # the update moved the network
    pol = load_policy("a2c", res.model_path)  # and the result loads as an a2c policy
    assert pol.variant == "thesis"


def test_bad_fine_tuning_arguments_exit_2(tmp_path):
    out = str(tmp_path / "x")
    shipped = str(WEIGHTS_DIR / "a2c.zip")
    assert main(["train", "a2c", "--env", "physics", "--init", str(tmp_path / "no.zip"), "--out", out]) == 2
    assert main(["train", "q", "--env", "physics", "--out", out]) == 2  # tabular Q trains on the grid
    assert main(["train", "dqn", "--init", shipped, "--out", out]) == 2  # a2c weights, not dqn
    assert main(["train", "a2c", "--init", shipped, "--variant", "patch", "--out", out]) == 2
    assert main(["train", "a2c", "--max-wall-s", "0", "--out", out]) == 2
    assert not (tmp_path / "x").exists()
