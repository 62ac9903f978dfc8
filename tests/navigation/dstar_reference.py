"""A plain, separately written reference for the D* tests: Dijkstra with heapq
from the goal over the same 8-connected edge definition (step length times the
mean of the two cell costs; no edge into or out of an impassable cell; a
diagonal needs both side cells passable)."""

from __future__ import annotations

import heapq
import math

import numpy as np

MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def neighbours(cost: np.ndarray, r: int, c: int, cell_size_m: float):
    """Yield ((row, col), edge cost) of every edge leaving (r, c)."""
    rows, cols = cost.shape
    if math.isinf(cost[r, c]):
        return
    for dr, dc in MOVES:
        rr, cc = r + dr, c + dc
        if not (0 <= rr < rows and 0 <= cc < cols) or math.isinf(cost[rr, cc]):
            continue
        if dr and dc:
            if math.isinf(cost[rr, c]) or math.isinf(cost[r, cc]):
                continue
            step = cell_size_m * math.sqrt(2.0)
        else:
            step = cell_size_m
        yield (rr, cc), step * (float(cost[r, c]) + float(cost[rr, cc])) / 2.0


def dijkstra_to_goal(cost: np.ndarray, goal: tuple[int, int], cell_size_m: float) -> np.ndarray:
    """Least cost from every cell to goal (inf where unreachable); 0 at the goal."""
    dist = np.full(cost.shape, math.inf)
    dist[goal] = 0.0
    heap = [(0.0, goal)]
    done = set()
    while heap:
        d, cell = heapq.heappop(heap)
        if cell in done:
            continue
        done.add(cell)
        for nb, w in neighbours(cost, cell[0], cell[1], cell_size_m):
            nd = d + w  # edges are symmetric, so distance-to-goal grows the same way
            if nd < dist[nb]:
                dist[nb] = nd
                heapq.heappush(heap, (nd, nb))
    return dist
