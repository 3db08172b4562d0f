import math

import numpy as np
import pytest

from mission.ga import (
    GAConfig,
    LocalProblem,
    bit_string_affinity,
    bits_to_int,
    closest_point_on_polyline,
    gray_decode,
    gray_encode,
    int_to_bits,
    run_ga,
    thesis_example,
)
from mission.ga_walk import WalkConfig, astar_planner, walk
from models.errors import InputError
from models.terrain import procedural


def test_gray_code_round_trip_and_adjacency():
    n = np.arange(1024)
    g = gray_encode(n)
    assert np.array_equal(gray_decode(g), n)
    diff = g[1:] ^ g[:-1]
    assert np.all(diff & (diff - 1) == 0) and np.all(diff > 0)  # one bit changes per step
    assert np.array_equal(bits_to_int(int_to_bits(n, 10)), n)


def test_thesis_parameters_and_decoding():
    cfg = GAConfig()
    assert cfg.n_pop == 36 and cfg.length == 18
    assert cfg.p_mutation == pytest.approx(0.01466, abs=1e-5)
    assert cfg.resolution[0] == pytest.approx(0.00196, abs=1e-5)
    assert cfg.resolution[1] == pytest.approx(0.00614, abs=1e-5)
    lo = np.zeros((1, 18), np.uint8)
    hi_gray = np.concatenate([int_to_bits(gray_encode(255), 8), int_to_bits(gray_encode(1023), 10)])
    x = cfg.decode(np.vstack([lo, hi_gray[None]]))
    assert np.allclose(x[0], [0.5, 0.0]) and np.allclose(x[1], [1.0, 2 * math.pi])


def test_affinity():
    assert bit_string_affinity(np.zeros((4, 6))) == 1.0
    assert bit_string_affinity(np.array([[0, 1], [1, 0]])) == 0.5


def test_closest_point_on_polyline():
    path = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
    q = closest_point_on_polyline(np.array([[2.0, 1.0], [5.0, 2.0], [-1.0, -1.0]]), path)
    assert np.allclose(q, [[2.0, 0.0], [4.0, 2.0], [0.0, 0.0]])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_step_example_near_brute_force_optimum(seed):
    rng = np.random.default_rng(seed)
    prob = thesis_example(rng)
    res = run_ga(prob, GAConfig(), rng)
    assert res.converged and res.affinity >= 0.9
    r, th = np.meshgrid(np.linspace(0.5, 1, 256), np.linspace(0, 2 * np.pi, 1024))
    best = prob(np.stack([r.ravel(), th.ravel()], axis=1)).min()
    assert res.value <= best + 0.05
    assert 0.5 <= res.x[0] <= 1.0 and 0.0 <= res.x[1] <= 2 * math.pi
    assert res.value == pytest.approx(prob(np.array([res.x]))[0])


def test_same_seed_same_answer():
    a = run_ga(thesis_example(np.random.default_rng(5)), GAConfig(), np.random.default_rng(9))
    b = run_ga(thesis_example(np.random.default_rng(5)), GAConfig(), np.random.default_rng(9))
    assert a == b


def test_penalty_keeps_search_points_away_from_obstacles():
    # the path runs straight through an obstacle one metre ahead
    prob = LocalProblem(
        position=(0.0, 0.0),
        path_xy=np.array([[0.0, 0.0], [5.0, 0.0]]),
        sector_tau=np.ones(8),
        obstacles=np.array([[1.2, 0.0]]),
        epsilon=0.8,
    )
    res = run_ga(prob, GAConfig(), np.random.default_rng(0))
    assert prob.constraint(np.array([res.x]))[0] <= 0.05
    free = LocalProblem(prob.position, prob.path_xy, prob.sector_tau)
    res_free = run_ga(free, GAConfig(), np.random.default_rng(0))
    assert min(abs(res_free.x[1]), abs(res_free.x[1] - 2 * math.pi)) < 0.05  # straight along the path


def test_weights_trade_risk_against_path_distance():
    rng = np.random.default_rng(3)
    prob = thesis_example(rng)
    risk_first = LocalProblem(**{**prob.__dict__, "weights": (1.0, 0.0)})
    path_first = LocalProblem(**{**prob.__dict__, "weights": (0.0, 1.0)})
    a = run_ga(risk_first, GAConfig(), np.random.default_rng(1))
    b = run_ga(path_first, GAConfig(), np.random.default_rng(1))
    pa, pb = prob.objectives(np.array([a.x])), prob.objectives(np.array([b.x]))
    assert pa[0][0] <= pb[0][0] + 1e-9 and pb[1][0] <= pa[1][0] + 1e-9


def test_bad_config():
    with pytest.raises(InputError, match="bits"):
        GAConfig(bits=(8,), lower=(0.0, 0.0), upper=(1.0, 1.0))
    with pytest.raises(InputError, match="crossover"):
        GAConfig(crossover=1.5)


def test_multi_step_walk_reaches_goals_on_a_tiny_tile():
    rng = np.random.default_rng(11)
    t = procedural(24, 24, 1.0, rng=rng, relief_m=3.0)
    reached = 0
    for start, goal in [((2.5, 2.5), (20.5, 19.5)), ((21.5, 3.5), (3.5, 20.5))]:
        res = walk(
            t.height, 1.0, start, goal, planner=astar_planner(1.0), rng=rng, config=WalkConfig(max_steps=400)
        )
        reached += res.reached
        assert res.steps <= 400 and len(res.trajectory) >= 2
        steps = np.diff(np.array(res.trajectory), axis=0)
        assert np.all(np.hypot(steps[:, 0], steps[:, 1]) <= 1.0 + 1e-9)
    assert reached == 2


def _walk_1m(height, start_xy, goal_xy, blocked, *, seed: int, **kw):
    """:func:`walk` on 1 m cells with the exact A* estimator and ``default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    return walk(height, 1.0, start_xy, goal_xy, planner=astar_planner(1.0), rng=rng, blocked=blocked, **kw)


def test_walk_refuses_blocked_start():
    blocked = np.zeros((10, 10), bool)
    blocked[1, 1] = True
    with pytest.raises(InputError, match="start_xy"):
        _walk_1m(np.zeros((10, 10)), (1.5, 1.5), (8.5, 8.5), blocked, seed=0)


def test_walk_goes_around_a_wall_and_never_enters_blocked_cells():
    h = np.zeros((20, 20))
    blocked = np.zeros((20, 20), bool)
    blocked[10, 0:16] = True  # a wall with a gap at the east end
    res = _walk_1m(h, (3.5, 3.5), (3.5, 16.5), blocked, seed=4, config=WalkConfig(max_steps=300))
    assert res.reached
    cells = np.floor(np.array(res.trajectory)).astype(int)
    assert not blocked[cells[:, 1], cells[:, 0]].any()
    assert np.array(res.trajectory)[:, 0].max() > 15.0  # it went through the gap
