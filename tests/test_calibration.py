import math

import numpy as np
import pytest

from mission.calibration import (
    RouteFeatures,
    best_threshold,
    breaks_of,
    config_from_breaks,
    confusion,
    roc_auc,
    roc_curve,
    route_cells,
    route_features,
    route_score,
    route_scores,
    tilted_plane_ok,
    tune,
)
from mission.fuzzy import FuzzyModel
from mission.fuzzy_config import FuzzyConfig
from mission.traversability import tau_maps
from models.errors import InputError
from models.terrain import procedural

PLACEHOLDER = (5.0, 12.0, 18.0, 25.0, 0.03, 0.08, 0.15, 0.25)


def test_auc_on_hand_made_scores():
    assert roc_auc([0.9, 0.8, 0.2, 0.1], [True, True, False, False]) == 1.0
    assert roc_auc([0.1, 0.2, 0.8, 0.9], [True, True, False, False]) == 0.0
    assert roc_auc([0.5, 0.5, 0.5], [True, False, True]) == 0.5
    # 4 positive-negative pairs: (0.35 > 0.1), (0.35 < 0.4), (0.8 > 0.1), (0.8 > 0.4) -> 3/4
    assert roc_auc([0.1, 0.4, 0.35, 0.8], [False, False, True, True]) == pytest.approx(0.75)
    # a tie between classes counts half: pairs (0.5 vs 0.5) = .5, (0.5 vs 0.2) = 1 -> 0.75
    assert roc_auc([0.5, 0.5, 0.2], [True, False, False]) == pytest.approx(0.75)
    assert math.isnan(roc_auc([0.1, 0.2], [True, True]))


def test_auc_matches_pairwise_definition(rng):
    s = rng.integers(0, 10, 60) / 10.0  # many ties
    y = rng.random(60) < 0.4
    pos, neg = s[y], s[~y]
    pairs = (pos[:, None] > neg[None, :]) + 0.5 * (pos[:, None] == neg[None, :])
    assert roc_auc(s, y) == pytest.approx(pairs.mean())


def test_confusion_and_threshold():
    s = [0.9, 0.7, 0.6, 0.3, 0.2, 0.65]
    y = [True, True, True, False, False, False]
    c = confusion(s, y, 0.5)
    assert (c.tp, c.fp, c.tn, c.fn) == (3, 1, 2, 0)
    assert c.accuracy == pytest.approx(5 / 6)
    assert c.tpr == 1.0 and c.fpr == pytest.approx(1 / 3)
    t = best_threshold([0.9, 0.8, 0.4, 0.1], [True, True, False, False])
    assert 0.4 < t <= 0.8
    c = confusion([0.9, 0.8, 0.4, 0.1], [True, True, False, False], t)
    assert c.fp == 0 and c.fn == 0
    with pytest.raises(InputError):
        confusion([0.1, float("nan")], [True, False], 0.5)


def test_roc_curve_runs_from_origin_to_corner():
    fpr, tpr, thr = roc_curve([0.9, 0.8, 0.4, 0.1, 0.5], [True, False, True, False, False])
    assert (fpr[0], tpr[0]) == (0.0, 0.0) and (fpr[-1], tpr[-1]) == (1.0, 1.0)
    assert np.all(np.diff(fpr) >= 0) and np.all(np.diff(tpr) >= 0)
    assert np.all(np.diff(thr) < 0)
    assert np.trapezoid(tpr, fpr) == pytest.approx(roc_auc([0.9, 0.8, 0.4, 0.1, 0.5], [1, 0, 1, 0, 0]))


def test_route_cells_follow_the_line():
    cells = route_cells((10, 10), 1.0, (1.5, 4.5), (7.5, 4.5))
    assert cells.tolist() == [[4, c] for c in range(1, 8)]
    diag = route_cells((10, 10), 0.5, (0.25, 0.25), (2.25, 2.25))
    assert diag[0].tolist() == [0, 0] and diag[-1].tolist() == [4, 4]
    assert np.all(np.abs(np.diff(diag, axis=0)).sum(axis=1) >= 1)
    with pytest.raises(InputError, match="goal"):
        route_cells((10, 10), 1.0, (1.0, 1.0), (11.0, 1.0))


def test_route_features_on_a_plane():
    _, xx = (np.mgrid[0:12, 0:12] + 0.5) * 1.0
    h = math.tan(math.radians(20.0)) * xx
    f = route_features(h, 1.0, (2.0, 6.0), (10.0, 6.0))
    assert np.allclose(f.slope_deg, 20.0)
    assert np.allclose(f.roughness_m, math.sqrt(2 / 3) * math.tan(math.radians(20.0)))


def test_route_scores_aggregate():
    cfg = FuzzyConfig()
    f = RouteFeatures(np.array([2.0, 15.0, 30.0]), np.array([0.01, 0.05, 0.1]))
    lo, mean = route_score(cfg, f, "min"), route_score(cfg, f, "mean")
    assert lo < mean
    many = route_scores(cfg, [f, RouteFeatures(np.array([1.0]), np.array([0.0]))], "min")
    assert many[0] == pytest.approx(lo) and many[1] > 0.85
    with pytest.raises(InputError, match="how"):
        route_scores(cfg, [f], "median")


def test_breaks_round_trip_and_contract():
    before = config_from_breaks(PLACEHOLDER)
    assert np.allclose(breaks_of(before), PLACEHOLDER)
    assert dict(before.slope.sets)["steep"] == (18.0, 25.0, 90.0, 90.0)
    assert tilted_plane_ok(before)
    assert tilted_plane_ok(FuzzyConfig())
    # steep only from 41 deg: a 40 deg plane still scores "sloped", so the contract fails
    assert not tilted_plane_ok(config_from_breaks((5.0, 12.0, 41.0, 45.0, 0.03, 0.08, 0.15, 0.25)))
    with pytest.raises(InputError):
        config_from_breaks((1.0, 2.0, 3.0))


def test_tune_separates_what_the_placeholder_ties(rng):
    # successes up to 30 deg and failures from 32 deg: the placeholder scores all of them "steep" (tied)
    slopes = np.concatenate([rng.uniform(26, 30, 20), rng.uniform(32, 38, 20)])
    feats = [RouteFeatures(np.array([3.0, s]), np.array([0.02, 0.05])) for s in slopes]
    labels = np.arange(40) < 20
    before = config_from_breaks(PLACEHOLDER)
    auc_before = roc_auc(route_scores(before, feats), labels)
    res = tune(feats, labels, rng=np.random.default_rng(0), base=before, n_random=60, n_rounds=1)
    assert auc_before < 0.6
    assert res.auc > 0.95
    assert roc_auc(route_scores(res.config, feats), labels) == pytest.approx(res.auc)
    assert tilted_plane_ok(res.config)
    with pytest.raises(InputError, match="labels"):
        tune(feats, np.ones(40, dtype=bool), rng=np.random.default_rng(0))


def test_tuned_defaults_score_flat_above_steep():
    model = FuzzyModel()
    bumps = procedural(16, 16, 1.0, rng=np.random.default_rng(5), relief_m=0.3).height
    _, xx = (np.mgrid[0:16, 0:16] + 0.5) * 1.0
    flat_tau = tau_maps(bumps, 1.0, model).tau[1:-1, 1:-1]
    steep = bumps + math.tan(math.radians(38.0)) * xx
    steep_tau = tau_maps(steep, 1.0, model).tau[1:-1, 1:-1]
    assert flat_tau.mean() > steep_tau.mean() + 0.3
    assert steep_tau.mean() < 0.25
