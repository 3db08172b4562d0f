"""The Policy interface: registry names, the rule and oracle baselines, determinism, the shipped A2C."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from models.errors import InputError, RunError
from policies.env import TerrainNavEnv, thesis_observation
from policies.evaluate import evaluate
from policies.policy import POLICIES, WEIGHTS_DIR, load_policy

FREE = [0.5] * 8


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(InputError) as exc:
        load_policy("ppo")
    for name in POLICIES:
        assert name in str(exc.value)


def test_plain_policies_take_no_weights_and_learned_need_a_file(tmp_path):
    with pytest.raises(InputError, match="weights"):
        load_policy("greedy", tmp_path / "x.zip")
    with pytest.raises(InputError, match="not found"):
        load_policy("a2c", tmp_path / "missing.zip")
    (tmp_path / "m.zip").write_bytes(b"junk")
    (tmp_path / "m.json").write_text(json.dumps({"algo": "dqn", "variant": "thesis"}))
    with pytest.raises(InputError, match="dqn"):
        load_policy("a2c", tmp_path / "m.zip")


def test_greedy_heads_for_the_subgoal_and_avoids_obstacles():
    g = load_policy("greedy")
    here = (5, 5)
    assert g.next_cell(thesis_observation(math.pi / 2, FREE), here) == (6, 5)  # north = +row
    assert g.next_cell(thesis_observation(0.0, FREE), here) == (5, 6)  # east = +col
    assert g.next_cell(thesis_observation(-math.pi / 2, FREE), here) == (4, 5)
    east_blocked = list(FREE)
    east_blocked[2] = -1.0
    assert g.next_cell(thesis_observation(0.2, east_blocked), here) == (6, 5)  # next best: north


def test_oracle_needs_the_env_and_follows_the_optimum():
    oracle = load_policy("astar")
    with pytest.raises(RunError):
        oracle.reset(None)
    env = TerrainNavEnv(size=10, source="procedural")
    obs, _ = env.reset(seed=1)
    oracle.reset(env)
    done, steps = False, 0
    while not done:
        obs, _r, term, trunc, info = env.step(oracle.act(obs))
        steps += 1
        done = term or trunc
    assert info["is_success"] and steps >= env.layout.shortest_steps


@pytest.fixture(scope="module")
def untrained_a2c(tmp_path_factory):
    from policies.train import TrainConfig, train

    res = train(
        TrainConfig(
            algo="a2c", size=8, steps=64, n_envs=2, eval_freq=0, checkpoint_freq=0, source="procedural"
        ),
        tmp_path_factory.mktemp("a2c"),
        quiet=True,
    )
    return res.model_path


def test_fixed_model_gives_the_same_actions(untrained_a2c):
    path = untrained_a2c
    a, b = load_policy("a2c", path), load_policy("a2c", path)
    obs = [thesis_observation(t, FREE) for t in np.linspace(-3, 3, 25)]
    assert [a.act(o) for o in obs] == [b.act(o) for o in obs]
    ra, rb = np.random.default_rng(3), np.random.default_rng(3)
    sa = [a.act(o, deterministic=False, rng=ra) for o in obs * 4]
    sb = [b.act(o, deterministic=False, rng=rb) for o in obs * 4]
    assert sa == sb and len(set(sa)) > 1
    with pytest.raises(InputError):
        a.act(obs[0], deterministic=False)


def test_same_seed_same_evaluation_episodes(untrained_a2c):
    pol = load_policy("a2c", untrained_a2c)
    kw = {"source": "procedural", "size": 10, "episodes": 3, "seed": 2, "deterministic": False}
    assert evaluate(pol, **kw)["episodes"] == evaluate(pol, **kw)["episodes"]


@pytest.mark.parametrize("file", ["a2c.zip", "a2c_thesis.zip"])
def test_shipped_a2c_on_a_tile_it_was_not_trained_on(file):
    """The default A2C and the thesis run it was fine-tuned from both ship, load and keep their card."""
    weights = WEIGHTS_DIR / file
    assert weights.is_file(), f"the A2C weights {file} must ship in policies/weights/"
    card = json.loads(weights.with_suffix(".json").read_text())
    size = int(card["size"])
    figure = card["eval"]["stochastic"]["success_rate"]
    pol = load_policy("a2c", None if file == "a2c.zip" else weights)
    assert pol.variant == card["variant"] == "thesis"
    res = evaluate(pol, source="eval", size=size, episodes=20, seed=2026, deterministic=False)
    rand = evaluate(
        load_policy("random"), source="eval", size=size, episodes=20, seed=2026, deterministic=False
    )
    ok = res["aggregate"]["success_rate"]
    assert ok >= rand["aggregate"]["success_rate"] + 0.5
    assert ok >= figure - 0.15
    assert res["aggregate"]["mean_steps_over_shortest"] <= 1.6


@pytest.mark.parametrize("name", ["q", "dqn"])
def test_shipped_q_and_dqn_on_the_evaluation_tile(name):
    """The shipped weights load by name and keep their card's deterministic figure (20 episodes)."""
    weights = WEIGHTS_DIR / {"q": "q.npz", "dqn": "dqn.zip"}[name]
    assert weights.is_file(), f"the {name} weights must ship in policies/weights/"
    card = json.loads(weights.with_suffix(".json").read_text())
    size, figure = int(card["size"]), card["eval"]["deterministic"]["success_rate"]
    pol = load_policy(name)
    res = evaluate(pol, source="eval", size=size, episodes=20, seed=2026, deterministic=True)
    rand = evaluate(
        load_policy("random"), source="eval", size=size, episodes=20, seed=2026, deterministic=False
    )
    ok = res["aggregate"]["success_rate"]
    assert ok >= rand["aggregate"]["success_rate"] + 0.3 and ok >= figure - 0.2


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_every_registered_policy_drives_an_episode(name):
    shipped = {"q": "q.npz", "dqn": "dqn.zip", "a2c": "a2c.zip"}
    if name in shipped and not (WEIGHTS_DIR / shipped[name]).is_file():
        with pytest.raises(InputError, match="mps train"):
            load_policy(name)
        return
    pol = load_policy(name)
    env = TerrainNavEnv(size=10, source="procedural", variant=pol.variant)
    obs, _ = env.reset(seed=0)
    pol.reset(env)
    rng = np.random.default_rng(0)
    for _ in range(5):
        here = env.cell
        nxt = pol.next_cell(obs, here, deterministic=False, rng=rng)
        assert abs(nxt[0] - here[0]) + abs(nxt[1] - here[1]) == 1
        obs, *_ = env.step(pol.act(obs, deterministic=True, rng=rng))
