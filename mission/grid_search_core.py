"""The numba pieces shared by the grid searches (:mod:`mission.astar`, :mod:`mission.jps`).

A binary heap over ``[f, g, index]`` rows that grows by doubling (:func:`push`, :func:`sift_down`),
and the octile length of a traced path of flat padded indices (:func:`octile_length`).

The heap order is smaller f first, then larger g (nearer the goal), then the
smaller flat index, so ties break the same way on every run. The helpers are inlined into the
searches that call them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

SQRT2 = math.sqrt(2.0)


@numba.njit(cache=True, inline="always")
def before(heap, a, fb, gb, ib):
    """Whether heap row ``a`` goes before (fb, gb, ib).

    Lower f first, then higher g (smaller h: nearer the goal), then the lower flat index.
    """
    fa = heap[a, 0]
    if fa != fb:
        return fa < fb
    ga = heap[a, 1]
    if ga != gb:
        return ga > gb
    return heap[a, 2] < ib


@numba.njit(cache=True, inline="always")
def sift_up(heap, pos, f, g, i):
    """Push entry (f, g, i) into the binary heap whose first free slot is ``pos``."""
    while pos > 0:
        up = (pos - 1) >> 1
        if before(heap, up, f, g, i):
            break
        heap[pos, 0] = heap[up, 0]
        heap[pos, 1] = heap[up, 1]
        heap[pos, 2] = heap[up, 2]
        pos = up
    heap[pos, 0] = f
    heap[pos, 1] = g
    heap[pos, 2] = i


@numba.njit(cache=True, inline="always")
def sift_down(heap, size):
    """Pop the root of the binary heap: move entry ``size`` (the old last one) down from the root."""
    lf, lg, li = heap[size, 0], heap[size, 1], heap[size, 2]
    pos = 0
    while True:
        child = 2 * pos + 1
        if child >= size:
            break
        if child + 1 < size and before(heap, child + 1, heap[child, 0], heap[child, 1], heap[child, 2]):
            child += 1
        if before(heap, child, lf, lg, li):
            heap[pos, 0] = heap[child, 0]
            heap[pos, 1] = heap[child, 1]
            heap[pos, 2] = heap[child, 2]
            pos = child
        else:
            break
    heap[pos, 0] = lf
    heap[pos, 1] = lg
    heap[pos, 2] = li


@numba.njit(cache=True, inline="always")
def push(heap, size, f, g, i):
    """Push (f, g, i) onto a heap of ``size`` entries, doubling its storage when full.

    Returns the heap (a new array when it grew) and its new size.
    """
    if size == heap.shape[0]:
        bigger = np.empty((2 * heap.shape[0], 3))
        bigger[:size] = heap[:size]
        heap = bigger
    sift_up(heap, size, f, g, i)
    return heap, size + 1


@numba.njit(cache=True, inline="always")
def pop_fresh(heap, size, g):
    """Pop until an entry is not stale (its g still the node's best in ``g``).

    Returns (node, its g, new size); node -1 when the heap ran empty.
    """
    while size > 0:
        cur = int(heap[0, 2])
        gcur = heap[0, 1]
        size -= 1
        if size > 0:  # pop: sift the last entry down from the root
            sift_down(heap, size)
        if not gcur > g[cur]:  # a stale entry: a better one of this node was popped before
            return cur, gcur, size
    return -1, 0.0, size


@numba.njit(cache=True)
def octile_length(cells, width):
    """Length in cells of a path of flat padded indices, one 8-connected move apart (diagonal sqrt 2)."""
    length = 0.0
    for k in range(1, cells.size):
        d = abs(cells[k] - cells[k - 1])
        length += 1.0 if (d == 1 or d == width) else SQRT2
    return length
