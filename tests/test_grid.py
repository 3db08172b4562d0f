"""mission/grid.py: the metres<->cells conversion, slope blocking, scenario obstacles and placements."""

from __future__ import annotations

import math

import numpy as np
import pytest
from run_scenarios import scenario_text

from mission.features import slope_map_deg
from mission.grid import (
    Grid,
    build_grid,
    cell_of,
    center_of,
    check_placements,
    segment_free,
)
from mission.maps import STYLES, make_map, random_rects, rects_to_blocked
from mission.movingai import write_map_text
from mission.scenario import parse_scenario
from models.errors import PlanningError, ScenarioError
from models.terrain import Terrain, flat

SCEN = scenario_text("grid_template")


def scenario(tmp_path=None, *, obstacles="", start="[1.0, 3.0]", task="[21.0, 15.0]", terrain_extra=""):
    text = SCEN.format(obstacles=obstacles, start=start, task=task, terrain_extra=terrain_extra)
    path = None
    if tmp_path is not None:
        path = tmp_path / "s.toml"
        path.write_text(text)
    return parse_scenario(text, path=path)


def test_cell_of_and_center_of_round_trip():
    for cell in (0.5, 1.0, 2.5):
        for r, c in [(0, 0), (3, 7), (9, 1)]:
            x, y = center_of(r, c, cell)
            assert cell_of(x, y, cell) == (r, c)
    # row follows y (north), column follows x (east)
    assert cell_of(5.2, 1.1, 1.0) == (1, 5)
    assert center_of(1, 5, 1.0) == (5.5, 1.5)


def test_cell_of_boundary_and_off_tile():
    assert cell_of(12.0, 10.0, 1.0, (10, 12)) == (9, 11)  # north-east corner -> last cell
    assert cell_of(0.0, 0.0, 1.0, (10, 12)) == (0, 0)
    with pytest.raises(PlanningError, match="off the 10x12 grid"):
        cell_of(12.01, 5.0, 1.0, (10, 12))
    with pytest.raises(PlanningError):
        cell_of(-0.01, 5.0, 1.0, (10, 12))


def test_grid_validates_cost_and_shape():
    b = np.zeros((3, 4), bool)
    with pytest.raises(PlanningError, match=">= 1"):
        Grid(b, np.full((3, 4), 0.5), 1.0)
    with pytest.raises(PlanningError, match="shape"):
        Grid(b, np.ones((4, 3)), 1.0)
    with pytest.raises(PlanningError, match="cell_size"):
        Grid(b, np.ones((3, 4)), 0.0)
    g = Grid.from_blocked(b, 2.0)
    assert g.shape == (3, 4) and g.extent_m == (8.0, 6.0) and g.uniform_cost
    assert not g.blocked.flags.writeable


def test_slope_uses_true_neighbour_distance():
    cell = 0.5
    xs = (np.arange(12) + 0.5) * cell
    for deg in (10.0, 30.0):
        h = np.tile(xs * math.tan(math.radians(deg)), (8, 1))  # a plane rising to the east
        s = slope_map_deg(h, cell)
        assert np.allclose(s, deg)  # E/W neighbours are steepest; diagonals are sqrt 2 farther
    # a single step: the diagonal neighbour sees atan(dz / (cell sqrt 2))
    h = np.zeros((3, 3))
    h[2, 2] = 1.0
    s = slope_map_deg(h, 1.0)
    assert math.isclose(s[1, 1], math.degrees(math.atan(1 / math.sqrt(2))))
    assert math.isclose(s[2, 1], 45.0)


def test_build_grid_layers(tmp_path):
    m = np.zeros((10, 12), bool)
    m[5, 0:3] = True
    (tmp_path / "m.map").write_text(write_map_text(m))
    sc = scenario(tmp_path, obstacles='cells = [[0, 11]]\nrects = [[2, 4, 3, 6]]\nmap = "m.map"')
    g = build_grid(sc, flat(10, 12, 2.0), np.random.default_rng(0))
    assert g.cell_size == 2.0 and g.shape == (10, 12)
    expected = m.copy()
    expected[0, 11] = True
    expected[2:4, 4:7] = True
    assert np.array_equal(g.blocked, expected)
    assert np.all(g.cost == 1.0)


def test_build_grid_random_fraction_is_seeded_and_spares_starts_and_tasks():
    sc = scenario(obstacles="random_fraction = 0.5")
    t = flat(10, 12, 2.0)
    g1 = build_grid(sc, t, np.random.default_rng(7))
    g2 = build_grid(sc, t, np.random.default_rng(7))
    g3 = build_grid(sc, t, np.random.default_rng(8))
    assert np.array_equal(g1.blocked, g2.blocked)
    assert not np.array_equal(g1.blocked, g3.blocked)
    assert g1.blocked.sum() == round(0.5 * 120)
    for xy in [(1.0, 3.0), (1.0, 1.0), (21.0, 15.0), (19.0, 19.0)]:  # starts and tasks
        assert not g1.blocked[g1.cell_of(*xy)]


def test_build_grid_slope_limit():
    h = np.zeros((10, 12))
    h[:, 6:] = 3.0  # a 3 m cliff between columns 5 and 6 (2 m cells: 56 degrees)
    sc = scenario(terrain_extra="max_slope_deg = 30.0")
    g = build_grid(sc, Terrain(h, 2.0), np.random.default_rng(0))
    assert g.blocked[:, 5].all() and g.blocked[:, 6].all()
    assert not g.blocked[:, :5].any() and not g.blocked[:, 7:].any()


def test_build_grid_mismatches_are_scenario_errors(tmp_path):
    sc = scenario(tmp_path)
    with pytest.raises(ScenarioError, match=r"terrain\.size"):
        build_grid(sc, flat(10, 11, 2.0), np.random.default_rng(0))
    with pytest.raises(ScenarioError, match=r"terrain\.cell_size"):
        build_grid(sc, flat(10, 12, 1.0), np.random.default_rng(0))
    (tmp_path / "small.map").write_text(write_map_text(np.zeros((4, 4), bool)))
    sc = scenario(tmp_path, obstacles='map = "small.map"')
    with pytest.raises(ScenarioError, match=r"obstacles\.map.*4x4.*10x12"):
        build_grid(sc, flat(10, 12, 2.0), np.random.default_rng(0))
    (tmp_path / "bad.map").write_text("type octile\nheight 10\nwidth 12\nmap\n" + "x" * 12 + "\n")
    sc = scenario(tmp_path, obstacles='map = "bad.map"')
    with pytest.raises(ScenarioError, match=r"s\.toml.*obstacles\.map.*bad\.map"):
        build_grid(sc, flat(10, 12, 2.0), np.random.default_rng(0))


def test_check_placements_names_the_field(tmp_path):
    t = flat(10, 12, 2.0)
    sc = scenario(tmp_path, obstacles="cells = [[1, 0]]")  # ugv1 starts at (1, 3) m -> cell (1, 0)
    g = build_grid(sc, t, np.random.default_rng(0))
    with pytest.raises(ScenarioError, match=r"agents\[0\]\.start"):
        check_placements(sc, g)
    sc = scenario(tmp_path, obstacles="cells = [[7, 10]]")  # task t0 at (21, 15) m -> cell (7, 10)
    g = build_grid(sc, t, np.random.default_rng(0))
    with pytest.raises(ScenarioError, match=r"tasks\[0\]\.position"):
        check_placements(sc, g)
    # UAV starts and UAV tasks may sit over obstacles
    sc = scenario(tmp_path, obstacles="cells = [[0, 0], [9, 9]]")
    check_placements(sc, build_grid(sc, t, np.random.default_rng(0)))


def test_segment_free_is_exact_and_refuses_corner_cuts():
    b = np.zeros((6, 6), bool)
    b[2, 1:5] = True  # a wall on row 2
    assert not segment_free(b, 1.0, 0.5, 0.5, 5.5, 5.5)
    assert segment_free(b, 1.0, 0.5, 0.5, 5.5, 1.5)
    assert segment_free(b, 1.0, 5.5, 0.5, 5.5, 5.5)  # column 5 is open
    assert not segment_free(b, 1.0, 5.5, 0.5, 3.6, 5.5)  # crosses (2, 4)
    # two blocked cells touching at a corner: the exact diagonal through it is refused
    d = np.zeros((4, 4), bool)
    d[1, 2] = d[2, 1] = True
    assert not segment_free(d, 1.0, 0.5, 0.5, 3.5, 3.5)
    assert segment_free(d, 1.0, 0.5, 0.5, 0.5, 3.5)
    # a thin wall is never jumped, even by a long segment with a shallow angle
    w = np.zeros((3, 100), bool)
    w[1, 50] = True
    assert not segment_free(w, 1.0, 0.5, 0.9, 99.5, 2.1)
    g = Grid.from_blocked(b, 2.0)  # scaled cells
    assert not g.segment_free((1.0, 1.0), (11.0, 11.0)) and g.segment_free((11.0, 1.0), (11.0, 11.0))


def test_seeded_maps():
    rng1, rng2 = np.random.default_rng(3), np.random.default_rng(3)
    assert np.array_equal(make_map("complex", rng1), make_map("complex", rng2))
    assert not make_map("empty", rng1).any()
    simple = make_map("simple", np.random.default_rng(1))
    complex_ = make_map("complex", np.random.default_rng(1))
    assert 0.02 < simple.mean() < complex_.mean() < 0.5
    rects = random_rects(np.random.default_rng(5), (100, 100), STYLES["simple"])
    assert len(rects) == STYLES["simple"].count
    assert rects_to_blocked((100, 100), rects).any()
    with pytest.raises(PlanningError, match="expected one of"):
        make_map("medium", rng1)
