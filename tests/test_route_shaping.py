"""mission/route_shaping.py: grid routes made drivable (loops and staircases out, no weaker cell)."""

from __future__ import annotations

import math

import numpy as np

from mission.route_shaping import drivable_route, polyline_cells


def _centres(cells):
    return [(c + 0.5, r + 0.5) for r, c in cells]


def _turns_deg(pts):
    out = []
    for a, b, c in zip(pts, pts[1:], pts[2:], strict=False):
        h1 = math.atan2(b[1] - a[1], b[0] - a[0])
        h2 = math.atan2(c[1] - b[1], c[0] - b[0])
        out.append(abs(math.degrees((h2 - h1 + math.pi) % (2 * math.pi) - math.pi)))
    return out


def _staircase(n):
    cells = [(0, 0)]
    for _ in range(n):
        r, c = cells[-1]
        cells += [(r, c + 1), (r + 1, c + 1)]
    return cells


def test_a_staircase_on_uniform_ground_becomes_one_straight_leg():
    tau = np.full((8, 8), 0.8)
    pts = _centres(_staircase(6))
    out = drivable_route(pts, tau, 1.0)
    assert out[0] == pts[0] and out[-1] == pts[-1]
    assert len(out) == 2  # no turn left
    assert max(_turns_deg(pts)) == 90.0


def test_a_shortcut_never_crosses_a_weaker_or_blocked_cell():
    tau = np.full((8, 8), 0.8)
    tau[3:, :3] = 0.1  # a weak block inside the staircase's corner
    pts = _centres([(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3), (3, 3), (4, 3), (5, 3), (6, 3)])
    out = drivable_route(pts, tau, 1.0)
    cells = polyline_cells(out, 1.0, tau.shape)
    assert min(tau[r, c] for r, c in cells) >= 0.8  # the planned route's weakest cell
    blocked = np.zeros((8, 8), dtype=bool)
    blocked[1, 1] = True
    straight = drivable_route(
        _centres([(0, 0), (0, 1), (0, 2), (1, 2), (2, 2)]), np.full((8, 8), 0.8), 1.0, blocked=blocked
    )
    assert (1, 1) not in polyline_cells(straight, 1.0, (8, 8))
    # the same route with tau_min above the ground's tau: nothing may be shortcut
    assert len(drivable_route(pts, tau, 1.0, tau_min=0.9)) == len(pts)


def test_an_oscillation_is_cut_out_and_the_end_is_kept():
    a, b = (5.2, 3.1), (5.7, 3.3)
    pts = [(1.0, 1.0), (3.0, 2.0), a, b, a, b, a, b, (5.0, 5.0), (5.0, 7.0)]
    out = drivable_route(pts, np.full((10, 10), 0.7), 1.0)
    assert out[0] == pts[0] and out[-1] == pts[-1]
    assert max(_turns_deg(out), default=0.0) < 120.0  # no reversal left
    assert len(out) <= 4


def test_short_routes_and_route_cells():
    assert drivable_route([(0.5, 0.5), (3.5, 0.5)], np.ones((4, 4)), 1.0) == [(0.5, 0.5), (3.5, 0.5)]
    assert polyline_cells([(0.5, 0.5), (2.5, 0.5), (2.5, 2.5)], 1.0, (4, 4)) == [
        (0, 0),
        (0, 1),
        (0, 2),
        (1, 2),
        (2, 2),
    ]
