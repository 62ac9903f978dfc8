"""From-scratch Dijkstra on the D* grid graph (same edges as `dstar`), compiled
with numba: the baseline that D* replanning is measured against.

A binary heap of (distance, cell) pairs with lazy deletion (a cell may be
pushed several times; stale pops are skipped).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
SQRT2 = math.sqrt(2.0)


@njit(cache=True)
def _push(hd: FloatArray, hv: NDArray[np.int64], n: int, d: float, v: int) -> int:
    i = n
    while i > 0:
        p = (i - 1) >> 1
        if hd[p] <= d:
            break
        hd[i] = hd[p]
        hv[i] = hv[p]
        i = p
    hd[i] = d
    hv[i] = v
    return n + 1


@njit(cache=True)
def _pop(hd: FloatArray, hv: NDArray[np.int64], n: int) -> int:
    n -= 1
    d, v = hd[n], hv[n]
    i = 0
    while True:
        m = 2 * i + 1
        if m >= n:
            break
        if m + 1 < n and hd[m + 1] < hd[m]:
            m += 1
        if hd[m] >= d:
            break
        hd[i] = hd[m]
        hv[i] = hv[m]
        i = m
    hd[i] = d
    hv[i] = v
    return n


@njit(cache=True)
def _dijkstra(cost: FloatArray, goal: int, stop: int, cell_m: float) -> FloatArray:
    rows, cols = cost.shape
    flat = cost.ravel()
    n = rows * cols
    dist = np.full(n, np.inf)
    done = np.zeros(n, dtype=np.bool_)
    cap = 8 * n + 1
    hd = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    dist[goal] = 0.0
    size = _push(hd, hv, 0, 0.0, goal)
    while size > 0:
        d, u = hd[0], hv[0]
        size = _pop(hd, hv, size)
        if done[u]:
            continue
        done[u] = True
        if u == stop:
            break
        cu = flat[u]
        if cu == np.inf:
            continue
        r, c = u // cols, u % cols
        for dr in range(-1, 2):
            rr = r + dr
            if rr < 0 or rr >= rows:
                continue
            for dc in range(-1, 2):
                cc = c + dc
                if (dr == 0 and dc == 0) or cc < 0 or cc >= cols:
                    continue
                v = rr * cols + cc
                cv = flat[v]
                if cv == np.inf or done[v]:
                    continue
                if dr != 0 and dc != 0:
                    if flat[rr * cols + c] == np.inf or flat[r * cols + cc] == np.inf:
                        continue
                    w = cell_m * SQRT2 * (0.5 * (cu + cv))
                else:
                    w = cell_m * (0.5 * (cu + cv))
                nd = d + w
                if nd < dist[v]:
                    dist[v] = nd
                    size = _push(hd, hv, size, nd, v)
    return dist.reshape(rows, cols)


def dijkstra_to_goal(
    cost: FloatArray,
    goal: tuple[int, int],
    cell_size_m: float,
    stop_at: tuple[int, int] | None = None,
) -> FloatArray:
    """Least cost from each cell to ``goal`` (inf where unreachable). With ``stop_at``
    the search ends once that cell is final; only cells settled by then are exact."""
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    cols = cost.shape[1]
    stop = -1 if stop_at is None else stop_at[0] * cols + stop_at[1]
    return _dijkstra(cost, goal[0] * cols + goal[1], stop, float(cell_size_m))
