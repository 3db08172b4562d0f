import json

import numpy as np
import pytest

from mission.fuzzy import FuzzyModel, build_table, mamdani_exact
from mission.fuzzy_config import FuzzyConfig
from models.errors import InputError


@pytest.fixture(scope="module")
def model():
    return FuzzyModel()


def test_fast_path_matches_scikit_fuzzy_on_a_grid(model):
    cfg = model.config
    s = np.linspace(0.0, cfg.slope.cap + 5.0, 30)
    r = np.linspace(0.0, cfg.roughness.cap + 0.05, 30)
    ss, rr = np.meshgrid(s, r, indexing="ij")
    ref = np.array([model.tau_reference(a, b) for a, b in zip(ss.ravel(), rr.ravel(), strict=True)])
    fast = model.tau(ss, rr).ravel()
    assert np.max(np.abs(fast - ref)) < 1e-3
    assert np.max(np.abs(model.tau_exact(ss, rr).ravel() - ref)) < 1e-5
    assert 0.0 <= ref.min() and ref.max() <= 1.0 and ref.max() - ref.min() > 0.6


def test_fast_path_matches_exact_on_dense_random_inputs(model, rng):
    s = rng.uniform(0.0, 40.0, 60000)
    r = rng.uniform(0.0, 0.4, 60000)
    assert np.max(np.abs(model.tau(s, r) - model.tau_exact(s, r))) < 1e-3


def test_tau_falls_with_slope_and_roughness(model):
    s = np.linspace(0, 40, 81)
    t = model.tau(s, np.zeros_like(s))
    assert np.all(np.diff(t) <= 1e-9) and t[0] - t[-1] > 0.6
    r = np.linspace(0, 0.5, 81)
    t = model.tau(np.zeros_like(r), r)
    assert np.all(np.diff(t) <= 1e-9) and t[0] - t[-1] > 0.4


def test_nan_and_saturation(model):
    out = model.tau(np.array([np.nan, 1.0]), np.array([0.0, np.nan]))
    assert np.all(np.isnan(out))
    # past the universe end the shoulder sets saturate, as skfuzzy's clip_to_bounds does
    assert model.tau(np.array([89.0]), np.array([5.0]))[0] == pytest.approx(
        model.tau_reference(90.0, 2.0), abs=1e-3
    )
    assert model.tau_reference(12.0, 9.0) == pytest.approx(model.tau_reference(12.0, 2.0))
    with pytest.raises(InputError, match="slope_deg"):
        model.tau(np.array([-1.0]), np.array([0.0]))
    with pytest.raises(InputError, match="roughness_m"):
        model.tau_reference(1.0, float("nan"))


def test_no_rule_fires_gives_configured_value():
    # slope sets leave a gap between 10 and 20 degrees
    data = {
        "slope": {
            "universe": [0, 90],
            "sets": {"flat": [0, 0, 5, 10], "sloped": [20, 25, 30], "steep": [30, 40, 90, 90]},
        },
        "no_fire_tau": 0.0,
    }
    m = FuzzyModel(FuzzyConfig.from_dict(data))
    assert m.tau_reference(15.0, 0.0) == 0.0
    assert m.tau(np.array([15.0]), np.array([0.0]))[0] == pytest.approx(0.0, abs=1e-9)
    assert m.tau_reference(2.0, 0.0) > 0.8


def test_config_round_trip_toml_and_json(tmp_path):
    cfg = FuzzyConfig()
    (tmp_path / "c.json").write_text(json.dumps(cfg.to_dict()))
    assert FuzzyConfig.from_file(tmp_path / "c.json") == cfg
    (tmp_path / "c.toml").write_text(
        "[slope]\nuniverse = [0, 60]\n[slope.sets]\nflat = [0, 0, 3, 8]\nsloped = [3, 8, 15]\n"
        "steep = [8, 15, 60, 60]\n"
    )
    loaded = FuzzyConfig.from_file(tmp_path / "c.toml")
    assert loaded.slope.universe == (0.0, 60.0)
    assert loaded.slope.sets[1] == ("sloped", (3.0, 8.0, 8.0, 15.0))
    assert loaded.roughness == cfg.roughness
    # a steeper model gives lower tau at 10 degrees
    assert FuzzyModel(loaded).tau_reference(10.0, 0.0) < FuzzyModel(cfg).tau_reference(10.0, 0.0)


def test_config_errors(tmp_path):
    with pytest.raises(InputError, match="bogus"):
        FuzzyConfig.from_dict({"bogus": 1})
    with pytest.raises(InputError, match=r"rules\[0\]"):
        FuzzyConfig(rules=(("flat", "flat", "great"),))
    with pytest.raises(InputError, match="non-decreasing"):
        FuzzyConfig.from_dict({"slope": {"sets": {"flat": [5, 0, 10]}}})
    bad = tmp_path / "bad.toml"
    bad.write_text("slope = [")
    with pytest.raises(InputError, match=r"bad\.toml"):
        FuzzyConfig.from_file(bad)
    with pytest.raises(InputError, match="suffix"):
        FuzzyConfig.from_file(tmp_path / "x.yaml")


def test_exact_kernel_is_a_proper_centroid():
    cfg = FuzzyConfig()
    # flat ground fires only (flat, flat) -> very_high fully: the centre of its symmetric triangle
    assert mamdani_exact(cfg, np.array([0.0]), np.array([0.0]))[0] == pytest.approx(0.9)
    assert mamdani_exact(cfg, np.array([60.0]), np.array([0.0]))[0] == pytest.approx(0.1)
    # steep ground in the medium/rough crossover clips very_low at 0.5: a symmetric set keeps 0.1
    # (defaults from docs/calibration.md: steep from 35 deg; medium and rough cross at 0.1675 m)
    assert mamdani_exact(cfg, np.array([40.0]), np.array([0.1675]))[0] == pytest.approx(0.1)
    t = build_table(cfg)
    assert t.values.shape[0] > 100 and np.all((t.values >= 0) & (t.values <= 1))


def test_mps_fuzzy_writes_the_plots(tmp_path):
    from scripts.mps import main

    assert main(["fuzzy", "--out", str(tmp_path / "f")]) == 0
    for name in ("membership_slope", "membership_roughness", "membership_tau", "tau_surface"):
        assert (tmp_path / "f" / f"{name}.png").stat().st_size > 1000
    cfg = tmp_path / "f" / "fuzzy_config.json"
    assert FuzzyConfig.from_file(cfg) == FuzzyConfig()
    assert main(["fuzzy", "--out", str(tmp_path / "g"), "--config", str(tmp_path / "none.toml")]) == 2
