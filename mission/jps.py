"""Jump point search (Harabor & Grastien 2011) on the padded flat grid, without corner cutting.

The unit-cost kernel behind :func:`mission.astar.astar`: the same heap order, octile heuristic and
optimal lengths as plain A*, but only jump points (the goal, or a cell with a forced neighbour)
enter the open list, which is several times faster on room and maze maps. Runs in numba.
"""

from __future__ import annotations

import numba
import numpy as np

from mission.grid_search_core import SQRT2, octile_length, pop_fresh, push


@numba.njit(cache=True, inline="always")
def _jump_straight(blocked, n, o, p1, p2, goal):
    """Jump from cell ``n`` along straight offset ``o``; ``p1``/``p2`` are the perpendicular offsets.

    Returns the first jump point (the goal, or a cell with a forced neighbour: a free side cell
    whose cell behind is blocked) or -1 when a blocked cell ends the ray.
    """
    while True:
        if blocked[n]:
            return -1
        if n == goal:
            return n
        if (not blocked[n + p1] and blocked[n + p1 - o]) or (not blocked[n + p2] and blocked[n + p2 - o]):
            return n
        n += o


@numba.njit(cache=True)
def _jump_diagonal(blocked, n, ox, oy, width, goal):
    """Jump from cell ``n`` diagonally (column offset ``ox``, row offset ``oy``); -1 if none."""
    while True:
        if blocked[n]:
            return -1
        if n == goal:
            return n
        if (
            _jump_straight(blocked, n + ox, ox, width, -width, goal) >= 0
            or _jump_straight(blocked, n + oy, oy, 1, -1, goal) >= 0
        ):
            return n
        if blocked[n + ox] or blocked[n + oy]:  # the next diagonal step would cut a corner
            return -1
        n += ox + oy


@numba.njit(cache=True, inline="always")
def _add(cand_r, cand_c, m, dr, dc, ok):
    """Append the direction (dr, dc) to the ``m`` candidates when ``ok``; returns the new count."""
    if ok:
        cand_r[m] = dr
        cand_c[m] = dc
        return m + 1
    return m


@numba.njit(cache=True, inline="always")
def _straight_successors(blocked, width, cur, dr, dc, cand_r, cand_c, m):
    """Successors of ``cur`` reached by the straight move (dr, dc), appended to the ``m`` candidates.

    The cell ahead, then the diagonals past a free side (only when ahead is free: no corner cutting),
    then the two sides; returns the new count.
    """
    sr = 1 if dr == 0 else 0  # the side axis: rows for a move along a row, columns otherwise
    sc = 1 - sr
    nxt = not blocked[cur + dr * width + dc]
    pos = not blocked[cur + sr * width + sc]
    neg = not blocked[cur - sr * width - sc]
    m = _add(cand_r, cand_c, m, dr, dc, nxt)
    m = _add(cand_r, cand_c, m, dr + sr, dc + sc, nxt and pos)
    m = _add(cand_r, cand_c, m, dr - sr, dc - sc, nxt and neg)
    m = _add(cand_r, cand_c, m, sr, sc, pos)
    return _add(cand_r, cand_c, m, -sr, -sc, neg)


@numba.njit(cache=True)
def jps(blocked, width, start, goal):
    """Jump point search (Harabor & Grastien 2011) for unit-cost grids without corner cutting.

    Same heap order, octile heuristic and result lengths as :func:`mission.astar._search`; it expands
    only jump points. Returns (g, parent) over jump points: parent chains are straight or diagonal segments.
    """
    n = blocked.size
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int32)
    heap = np.empty((4096, 3))
    gr = goal // width
    gc = goal % width
    k2 = SQRT2 - 1.0
    cand_r = np.empty(8, dtype=np.int64)
    cand_c = np.empty(8, dtype=np.int64)
    g[start] = 0.0
    dr0 = abs(start // width - gr)
    dc0 = abs(start % width - gc)
    heap, size = push(heap, 0, max(dr0, dc0) + k2 * min(dr0, dc0), 0.0, start)
    while True:
        cur, gcur, size = pop_fresh(heap, size, g)
        if cur < 0 or cur == goal:
            break
        cr = cur // width
        cc = cur % width
        # candidate directions (d_row, d_col), pruned by the direction we arrived from
        m = 0
        par = parent[cur]
        if par < 0:
            for dr in (1, 0, -1):
                for dc in (-1, 0, 1):
                    if dr == 0 and dc == 0:
                        continue
                    if blocked[cur + dr * width + dc]:
                        continue
                    if dr != 0 and dc != 0 and (blocked[cur + dr * width] or blocked[cur + dc]):
                        continue
                    cand_r[m] = dr
                    cand_c[m] = dc
                    m += 1
        else:
            pr = par // width
            pc = par - pr * width
            dr = (cr > pr) - (cr < pr)
            dc = (cc > pc) - (cc < pc)
            if dr != 0 and dc != 0:
                free_r = not blocked[cur + dr * width]
                free_c = not blocked[cur + dc]
                m = _add(cand_r, cand_c, m, dr, 0, free_r)
                m = _add(cand_r, cand_c, m, 0, dc, free_c)
                m = _add(cand_r, cand_c, m, dr, dc, free_r and free_c)
            else:
                m = _straight_successors(blocked, width, cur, dr, dc, cand_r, cand_c, m)
        for k in range(m):
            dr = cand_r[k]
            dc = cand_c[k]
            step = dr * width + dc
            if dr != 0 and dc != 0:
                jp = _jump_diagonal(blocked, cur + step, dc, dr * width, width, goal)
            elif dc != 0:
                jp = _jump_straight(blocked, cur + step, step, width, -width, goal)
            else:
                jp = _jump_straight(blocked, cur + step, step, 1, -1, goal)
            if jp < 0:
                continue
            jr = jp // width
            jc = jp - jr * width
            ar = abs(jr - cr)
            ac = abs(jc - cc)
            ng = gcur + (max(ar, ac) + k2 * min(ar, ac))
            if ng < g[jp]:
                g[jp] = ng
                parent[jp] = cur
                hr = abs(jr - gr)
                hc = abs(jc - gc)
                fv = ng + (max(hr, hc) + k2 * min(hr, hc))
                heap, size = push(heap, size, fv, ng, jp)
    return g, parent


@numba.njit(cache=True)
def trace_jumps(parent, goal, width):
    """Every cell from start to goal along the jump-point chain, and the octile length."""
    count = 1
    cur = goal
    while parent[cur] >= 0:
        p = parent[cur]
        count += max(abs(cur // width - p // width), abs(cur % width - p % width))
        cur = p
    out = np.empty(count, dtype=np.int64)
    k = count - 1
    cur = goal
    out[k] = cur
    while parent[cur] >= 0:
        p = parent[cur]
        dr = (cur // width > p // width) - (cur // width < p // width)
        dc = (cur % width > p % width) - (cur % width < p % width)
        step = dr * width + dc
        x = cur
        while x != p:
            x -= step
            k -= 1
            out[k] = x
        cur = p
    return out, octile_length(out, width)
