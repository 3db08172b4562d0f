"""`mps train` end to end on tiny budgets, the convergence summary and seeded determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

from policies.policy import load_policy
from policies.train import TrainConfig, read_monitor, running_mean, summarise, train
from scripts.mps import main

TINY = ["--n-envs", "2", "--quiet", "--source", "procedural"]


def test_mps_train_a2c_end_to_end(tmp_path):
    out = tmp_path / "a2c"
    rc = main(
        [
            "train",
            "a2c",
            "--size",
            "20",
            "--steps",
            "300",
            "--out",
            str(out),
            "--eval-freq",
            "150",
            "--eval-episodes",
            "1",
            "--checkpoint-freq",
            "150",
            *TINY,
        ]
    )
    assert rc == 0
    for name in (
        "model.zip",
        "model.json",
        "monitor.csv",
        "progress.csv",
        "curves.png",
        "train.json",
        "evaluations.npz",
    ):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("a2c_*.zip"))
    meta = json.loads((out / "model.json").read_text())
    assert meta["algo"] == "a2c" and meta["size"] == 20 and meta["variant"] == "thesis"
    summary = json.loads((out / "train.json").read_text())
    assert summary["config"]["steps"] == 300 and summary["wall_s"] > 0
    pol = load_policy("a2c", out / "model.zip")
    assert pol.act(np.array([0, 1] + [0.5] * 8, np.float32)) in range(4)


def test_mps_train_q_and_dqn_run(tmp_path):
    assert main(["train", "q", "--size", "8", "--steps", "400", "--out", str(tmp_path / "q"), *TINY]) == 0
    assert (tmp_path / "q" / "model.npz").is_file() and (tmp_path / "q" / "curves.png").is_file()
    mon = read_monitor(tmp_path / "q" / "monitor.csv")
    assert mon["r"].size >= 1 and mon["l"].sum() <= 400
    assert (
        main(
            [
                "train",
                "dqn",
                "--size",
                "8",
                "--steps",
                "300",
                "--out",
                str(tmp_path / "dqn"),
                "--eval-freq",
                "0",
                "--hyper",
                '{"learning_starts": 100, "buffer_size": 1000}',
                *TINY,
            ]
        )
        == 0
    )
    assert load_policy("dqn", tmp_path / "dqn" / "model.zip").name == "dqn"


def test_mps_train_q_fixed_environment_mode(tmp_path):
    out = tmp_path / "qf"
    args = ["train", "q", "--q-mode", "fixed", "--size", "8", "--steps", "6000", "--out", str(out)]
    assert main([*args, "--quiet", "--source", "procedural", "--planner", "astar"]) == 0
    s = json.loads((out / "train.json").read_text())
    assert s["convergence_by"].startswith("greedy roll-out") and s["config"]["q_mode"] == "fixed"
    with np.load(out / "evaluations.npz") as z:
        ok = z["successes"][:, 0]
    # it stops once the greedy policy reached the goal q_patience (10) times in a row
    assert s["converged"] and ok[-10:].all() and s["episodes"] == ok.size < 6000 // 8
    pol = load_policy("q", out / "model.npz")
    assert pol.table.config.state == "exact"
    assert json.loads((out / "model.json").read_text())["q_mode"] == "fixed"


def test_mps_train_dqn_patch_cnn(tmp_path):
    out = tmp_path / "dqn"
    hyper = '{"learning_starts": 100, "buffer_size": 1000, "channels": 4, "features_dim": 16}'
    args = ["train", "dqn", "--variant", "patch", "--size", "8", "--steps", "300", "--out", str(out)]
    assert main([*args, "--eval-freq", "0", "--checkpoint-freq", "0", "--hyper", hyper, *TINY]) == 0
    pol = load_policy("dqn", out / "model.zip")
    extractor = pol.model.q_net.features_extractor
    assert type(extractor).__name__ == "PatchCNN" and extractor.side == 5
    assert extractor.conv[0].out_channels == 4
    env_obs = np.zeros(35, np.float32)
    assert pol.act(env_obs) in range(4)
    assert main(["train", "dqn", "--out", str(tmp_path), "--q-mode", "fixed"]) == 2


def test_bad_arguments_exit_2(tmp_path):
    assert main(["train", "a2c", "--out", str(tmp_path), "--hyper", "{nope"]) == 2
    assert main(["train", "q", "--out", str(tmp_path), "--variant", "patch"]) == 2
    assert main(["train", "a2c", "--out", str(tmp_path), "--steps", "0"]) == 2


def _tiny_a2c(**kw) -> TrainConfig:
    """A2C on a 10 x 10 procedural tile, two envs, no evaluations or checkpoints."""
    base = dict(algo="a2c", size=10, n_envs=2, eval_freq=0, checkpoint_freq=0, source="procedural")
    return TrainConfig(**(base | kw))


def test_same_seed_same_model(tmp_path):
    def params(d):
        res = train(_tiny_a2c(steps=160, seed=4), tmp_path / d, quiet=True)
        pol = load_policy("a2c", res.model_path)
        return np.concatenate([p.detach().numpy().ravel() for p in pol.model.policy.parameters()])

    a, b = params("a"), params("b")
    assert np.array_equal(a, b)


def test_a_wall_limited_run_records_the_steps_it_took(tmp_path):
    res = train(_tiny_a2c(steps=100_000, seed=0, max_wall_s=0.5), tmp_path / "w", quiet=True)
    meta = json.loads(res.model_path.with_suffix(".json").read_text())
    assert meta["steps_requested"] == 100_000
    assert 0 < meta["steps"] < 100_000  # stopped by the wall limit, and says so
    assert load_policy("a2c", res.model_path).model.num_timesteps == meta["steps"]


def test_summary_convergence_from_monitor_and_validations(tmp_path):
    n = 300
    succ = np.r_[np.zeros(120), np.ones(180)]
    mon = {"r": np.zeros(n), "l": np.full(n, 10.0), "t": np.arange(n, dtype=float), "is_success": succ}
    s = summarise(mon, 5.0)
    # the running mean over 100 episodes first reaches 0.9 at episode 120 + 90
    assert s["converged"] and s["convergence_episode"] == 210 and s["convergence_step"] == 2100
    assert summarise({**mon, "is_success": np.zeros(n)}, 5.0)["converged"] is False
    relapse = np.r_[np.zeros(50), np.ones(150), np.zeros(100)]
    assert summarise({**mon, "is_success": relapse}, 5.0)["converged"] is False
    np.savez(
        tmp_path / "evaluations.npz",
        timesteps=np.array([500, 1000, 1500, 2000]),
        successes=np.array([[1, 1], [0, 0], [1, 1], [1, 1]]),
        results=np.zeros((4, 2)),
        ep_lengths=np.ones((4, 2)),
    )
    s2 = summarise(mon, 5.0, tmp_path / "evaluations.npz")
    assert s2["convergence_step"] == 1500 and s2["convergence_episode"] == 150
    assert running_mean(np.array([1.0, 0.0, 1.0]), 2).tolist() == pytest.approx([1.0, 0.5, 0.5])


@pytest.mark.slow
def test_subproc_vec_env_matches_dummy(tmp_path):
    for vec in ("dummy", "subproc"):
        assert (
            main(
                [
                    "train",
                    "a2c",
                    "--size",
                    "10",
                    "--steps",
                    "200",
                    "--out",
                    str(tmp_path / vec),
                    "--vec",
                    vec,
                    "--eval-freq",
                    "0",
                    *TINY,
                ]
            )
            == 0
        )
    a = read_monitor(tmp_path / "dummy" / "monitor.csv")
    b = read_monitor(tmp_path / "subproc" / "monitor.csv")
    assert np.array_equal(a["l"], b["l"]) and np.allclose(a["r"], b["r"])
