"""A 2-D polyline route (metres) and its progress tracker, shared by the UGV and UAV followers.

Progress is an arc length ``s`` (m, from the first point), never a segment index. Each
``RouteProgress.update`` looks for the closest route point only *forward* of the last progress and no
further than the distance the robot moved since the last update plus ``margin_m``: a robot moves
continuously, so its progress can only slide along the route by about as much as it moved. Progress
therefore follows the route as given: the shared leg of an out-and-back, the crossing of a figure-eight
and a loop that repeats are each taken in their turn, never by whichever pass happens to be nearest.

A vertex that turns by ``stop_turn_rad`` or more (a reversal: the route doubles back on itself) and the
last point are *stops*: progress does not move past a stop until the robot has reached it (within
``stop_radius_m``, or past it along its incoming leg within ``pass_radius_m``); the speed profile
(``corner_fractions``) brakes to zero there and ``horizon_s`` tells a follower's lookahead not to look
around it. Every vertex is *passed* in order when progress moves past it; ``passed`` records each with
its sim time and the robot's closest approach, so a test can check that every waypoint was visited.

API: ``TrackingConfig`` (frozen), ``Route(points_xy, tracking=TrackingConfig())`` with ``progress``
(its ``RouteProgress``), ``point_at(s)``, ``tangent_at(s)``, ``lookahead_point(s, look)``,
``corner_fractions(rule, v_max, lateral_accel)``, ``speed_limit_scaled(s, v_max, decel, fractions,
end_decel)``, ``length_m``, ``end``, ``end_dir``, ``points``, ``cum``, ``turn``, ``stops``, ``vertex_of``;
``RouteProgress.update(x, y, time_s) -> (Projection, cross_track_m)``, ``s``, ``next_vertex``,
``horizon_s``, ``finished``, ``passed`` (``Passage`` records); ``corner_rule(min_fraction)``.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

_PAST = 1e-6  # m: progress is put this far past a stop when the robot reaches it


@lru_cache(maxsize=32)
def corner_rule(min_fraction: float):
    """Corner speed as a fraction of the top speed for a turn (rad): ``cos(turn)``, at least ``min_fraction``.

    The same function object for the same argument, so ``Route.corner_fractions`` caches its table.
    """

    def fraction(turn: float) -> float:
        return max(min_fraction, math.cos(min(turn, math.pi / 2)))

    return fraction


@dataclass(frozen=True)
class TrackingConfig:
    """How progress is tracked along a route (metres, radians); see the module docstring."""

    margin_m: float = 0.5  # forward search reach beyond the distance moved since the last update
    stop_turn_rad: float = math.radians(120.0)  # a vertex turning this much or more is a stop (reversal)
    stop_radius_m: float = 0.2  # a stop is reached within this distance ...
    pass_radius_m: float = 0.3  # ... or once past it along its incoming leg, within this distance


class Projection(NamedTuple):
    """Progress point: segment index, arc length s (m), point (x, y), distance from the robot (m)."""

    seg: int
    s: float
    x: float
    y: float
    distance: float


class Passage(NamedTuple):
    """A vertex passed: its index in ``Route.points``, sim time (s), the robot's closest approach (m)."""

    vertex: int
    time_s: float
    closest_m: float


class Route:
    """Polyline of at least one point; consecutive duplicate points are dropped (``vertex_of`` maps)."""

    def __init__(self, points_xy: np.ndarray, tracking: TrackingConfig | None = None) -> None:
        pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        keep = [0]
        self.vertex_of = [0]  # input index -> index in ``points``
        for i in range(1, len(pts)):
            if np.hypot(*(pts[i] - pts[keep[-1]])) > 1e-9:
                keep.append(i)
            self.vertex_of.append(len(keep) - 1)
        self.points = pts[keep]
        if len(self.points) == 1:  # a single point: a zero-length segment onto itself
            self.points = np.vstack([self.points, self.points])
            self.vertex_of[-1] = 1
        d = np.diff(self.points, axis=0)
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.seg_dir = d / np.maximum(self.seg_len, 1e-12)[:, None]
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length_m = float(self.cum[-1])
        # turn angle at each interior vertex (radians, 0 = straight on, pi = straight back)
        self.turn = np.zeros(len(self.points))
        for i in range(1, len(self.points) - 1):
            a, b = self.seg_dir[i - 1], self.seg_dir[i]
            self.turn[i] = math.acos(max(-1.0, min(1.0, float(a @ b))))
        self.n_segments = len(self.seg_len)
        self.tracking = tracking or TrackingConfig()
        last = len(self.points) - 1
        self.stops = [i for i in range(1, last) if self.turn[i] >= self.tracking.stop_turn_rad] + [last]
        self._is_stop = [False] * len(self.points)
        for i in self.stops:
            self._is_stop[i] = True
        self._plist = self.points.tolist()
        self._cum = self.cum.tolist()  # plain floats: scalar look-ups at 50 Hz are faster than numpy
        self._len = self.seg_len.tolist()
        self._dir = self.seg_dir.tolist()
        self._turn = self.turn.tolist()
        # per segment (ax, ay, dx, dy, 1 / length^2 or 0) for the 50 Hz closest-point search
        self._segs = [
            (a[0], a[1], b[0] - a[0], b[1] - a[1], 0.0 if ll <= 0.0 else 1.0 / ll)
            for a, b in zip(self._plist[:-1], self._plist[1:], strict=True)
            for ll in ((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2,)
        ]
        self.end: tuple[float, float] = (self._plist[-1][0], self._plist[-1][1])  # last point, metres
        self.end_dir: tuple[float, float] = (self._dir[-1][0], self._dir[-1][1])  # last segment direction
        self.progress = RouteProgress(self)

    def corner_fractions(
        self, fraction, v_max: float | None = None, lateral_accel: float | None = None
    ) -> list[float]:
        """``fraction(turn_rad)`` at every vertex (index as ``points``; 0 at stops), once per route and rule.

        With ``v_max`` (m/s) and ``lateral_accel`` (m/s^2) each is also capped at
        ``sqrt(lateral_accel * r) / v_max``, ``r`` the radius of the arc that turns the corner between
        the midpoints of its two legs (a densely sampled curve is as sharp as its vertices are close).
        ``fraction`` must be a pure function of the turn angle; results are cached by the arguments.
        """
        cache = self.__dict__.setdefault("_fractions", {})
        key = (fraction, v_max, lateral_accel)
        out = cache.get(key)
        if out is None:
            out = [float(fraction(t)) for t in self._turn]
            if v_max is not None and lateral_accel is not None:
                for i in range(1, len(out) - 1):
                    half = 0.5 * min(self._len[i - 1], self._len[i])
                    tan_half = math.tan(0.5 * self._turn[i])
                    if tan_half > 1e-9:
                        out[i] = min(out[i], math.sqrt(lateral_accel * half / tan_half) / v_max)
            for i in self.stops:
                out[i] = 0.0
            cache[key] = out
        return out

    def speed_limit_scaled(
        self, s: float, v_max: float, decel: float, fractions: list[float], end_decel: float | None = None
    ) -> float:
        """Speed (m/s) allowed at arc length ``s`` (m).

        Braking with constant deceleration ``decel`` (m/s^2) to each vertex's corner speed
        ``fractions[i] * v_max``, and to 0 at each stop and the last point (with ``end_decel`` when
        given); only vertices ahead of ``s`` and within braking reach count.
        """
        v = v_max
        end_decel = decel if end_decel is None else end_decel
        reach = v_max * v_max / (2.0 * (decel if decel < end_decel else end_decel))
        cum, stop = self._cum, self._is_stop
        last = len(cum) - 1
        first = bisect_right(cum, s - 1e-9)
        for i in range(first if first > 1 else 1, last + 1):
            d = cum[i] - s
            if d > reach:
                break
            if d < 0.0:
                d = 0.0
            if stop[i]:
                lim = math.sqrt(2.0 * end_decel * d)
            else:
                vc = fractions[i] * v_max
                lim = math.sqrt(vc * vc + 2.0 * decel * d)
            if lim < v:
                v = lim
        return v

    def _seg_of(self, s: float) -> int:
        i, last = bisect_right(self._cum, s) - 1, self.n_segments - 1
        return last if last < i else i  # min() without the call (50 Hz path)

    def point_at(self, s: float) -> tuple[float, float]:
        """Route point at arc length ``s`` (clamped to the route)."""
        s = 0.0 if s < 0.0 else s  # max(s, 0.0), min(., length) without the calls
        if s > self.length_m:
            s = self.length_m
        cum = self._cum
        i, last = bisect_right(cum, s) - 1, self.n_segments - 1
        if i > last:
            i = last
        t = s - cum[i]
        (ax, ay), (dx, dy) = self._plist[i], self._dir[i]
        return ax + t * dx, ay + t * dy

    def lookahead_point(self, s: float, look: float) -> tuple[float, float]:
        """Route point ``look`` metres past ``s``, but never around the next stop not yet reached."""
        ahead, horizon = s + look, self.progress.horizon_s
        return self.point_at(horizon if horizon < ahead else ahead)

    def tangent_at(self, s: float) -> tuple[float, float]:
        """Unit direction of the route at arc length ``s``."""
        dx, dy = self._dir[self._seg_of(min(max(s, 0.0), self.length_m))]
        return dx, dy


class RouteProgress:
    """Arc-length progress of one robot along one ``Route`` (see the module docstring)."""

    def __init__(self, route: Route) -> None:
        self.route = route
        self.s = 0.0  # m along the route
        self.seg = 0
        self.next_vertex = 1  # the first vertex not yet passed (vertex 0, the start, is passed first)
        self.passed: list[Passage] = []
        self.finished = False  # the last point has been reached
        self._stop = 0  # index into route.stops of the next stop
        self._horizon = self._stop_s()  # arc length of that stop (``horizon_s``), kept as _stop moves
        self._last = route._plist[0]  # where the robot was at the last update (the route's start)
        self._closest = math.inf  # closest approach (m) to ``next_vertex`` so far

    @property
    def horizon_s(self) -> float:
        """Arc length (m) of the next stop not yet reached (the last point once finished)."""
        return self._horizon

    def _stop_s(self) -> float:
        r = self.route
        return r._cum[r.stops[self._stop]] if self._stop < len(r.stops) else r.length_m

    def update(self, x: float, y: float, time_s: float) -> tuple[Projection, float]:
        """Advance progress to the robot at (x, y) m, sim time ``time_s``.

        Returns the progress point and the cross-track error (m: distance to the route within
        ``margin_m`` behind the progress point and up to the end of the search window).
        """
        r, cfg = self.route, self.route.tracking
        if not self.passed:
            self.passed.append(Passage(0, time_s, math.hypot(x - r._plist[0][0], y - r._plist[0][1])))
        lx, ly = self._last
        self._last = (x, y)
        s0 = self.s
        s_hi = s0 + math.hypot(x - lx, y - ly) + cfg.margin_m
        if self._horizon < s_hi:  # min(., horizon) and max(0, .) without the calls (50 Hz path)
            s_hi = self._horizon
        s_lo = s0 - cfg.margin_m
        s_lo = s_lo if s_lo > 0.0 else 0.0
        cum, segs, lens = r._cum, r._segs, r._len
        best = None
        cross = math.inf
        hypot = math.hypot
        for i in range(r._seg_of(s_lo), r.n_segments):
            a = cum[i]
            if a > s_hi:
                break
            ax, ay, dx, dy, inv = segs[i]
            ll = lens[i]
            t = ((x - ax) * dx + (y - ay) * dy) * inv
            # the whole part of the segment near the progress point (cross-track) ...
            lo = (s_lo - a) / ll if ll > 0.0 and s_lo > a else 0.0
            hi = (s_hi - a) / ll if ll > 0.0 and s_hi < cum[i + 1] else 1.0
            tc = lo if t < lo else hi if t > hi else t
            dist = hypot(x - ax - tc * dx, y - ay - tc * dy)
            if dist < cross:
                cross = dist
            # ... and its part ahead of the last progress (the progress search)
            if cum[i + 1] < s0:
                continue
            lo = (s0 - a) / ll if ll > 0.0 and s0 > a else 0.0
            tf = lo if t < lo else hi if t > hi else t
            px, py = ax + tf * dx, ay + tf * dy
            dist = hypot(x - px, y - py)
            if best is None or dist < best[0] - 1e-9:  # ties: the earlier point
                best = (dist, i, a + tf * ll, px, py)
        dist, i, s, px, py = best  # type: ignore[misc]
        self.s, self.seg = (s0 if s0 > s else s), i
        self._pass_vertices(x, y, time_s)
        return Projection(self.seg, self.s, px, py, dist), cross

    def _pass_vertices(self, x: float, y: float, time_s: float) -> None:
        r, cfg = self.route, self.route.tracking
        last = len(r._plist) - 1
        while self.next_vertex <= last:
            k = self.next_vertex
            vx, vy = r._plist[k]
            d = math.hypot(x - vx, y - vy)
            if d < self._closest:
                self._closest = d
            stop = self._stop < len(r.stops) and r.stops[self._stop] == k
            if stop:
                ix, iy = r._dir[k - 1]
                past = (x - vx) * ix + (y - vy) * iy >= 0.0
                if not (d <= cfg.stop_radius_m or (past and d <= cfg.pass_radius_m)):
                    return
                self._stop += 1
                self._horizon = self._stop_s()
                self.s = max(self.s, min(r._cum[k] + _PAST, r.length_m))
                self.seg = r._seg_of(self.s)
                if k == last:
                    self.finished = True
            elif r._cum[k] > self.s:
                return
            self.passed.append(Passage(k, time_s, self._closest))
            self.next_vertex += 1
            self._closest = math.inf
