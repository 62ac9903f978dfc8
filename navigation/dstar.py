"""D* Lite on an 8-connected grid of real-valued cell costs: the Navigator's
cost-to-goal (paper section 2.9.1, Table 3 step 6).

The algorithm is the optimised D* Lite of Koenig & Likhachev, "D* Lite",
AAAI 2002 (Fig. 4 of the paper), searching backward from the goal, with the
key modifier k_m for a moving start. The hot loops are numba functions over
plain arrays; `DStarLite` is a small class that holds them.

Graph
-----
Vertices are the cells of a ``(rows, cols)`` cost grid. A cell cost is either
``+inf`` (impassable) or a finite number ``>= c_min > 0``; unseen cells should be
given ``c_min`` (the optimism of section 2.9). Each cell links to its 8
neighbours; the edge between cells ``a`` and ``b`` costs

    step_m * (cost[a] + cost[b]) / 2,   step_m = cell_size_m or cell_size_m * sqrt(2),

and is absent (``inf``) when either end is impassable, or, for a diagonal step,
when either of the two side cells is impassable (no corner cutting). Edges are
symmetric, so predecessors and successors coincide. ``g*(s)`` is the least
cost of a path from ``s`` to the goal (``inf`` if there is none); the goal has
``g* = 0`` even when its own cell is impassable (it is the path's end, no edge
is used), and every other impassable cell has ``g* = inf``.

Heuristic: ``h(a, b) = (1 - 1e-9) * c_min * cell_size_m * octile(a, b)`` with
``octile = max(|dr|, |dc|) + (sqrt 2 - 1) min(|dr|, |dc|)``. Every edge costs at
least ``c_min`` times its step length and octile is the shortest 8-connected
step length between two cells, so ``h`` is admissible and consistent
(``h(a, c) <= h(a, b) + h(b, c)`` and ``h(a, b) <= c(a, b)`` for neighbours). The
factor ``1 - 1e-9`` keeps both inequalities strict by far more than the
floating-point rounding of the sums involved (1e-16 relative), so the exact-
arithmetic argument below survives rounding.

State and invariants
--------------------
Per vertex ``g`` and ``rhs``; a binary heap ``U`` with a stored key per queued
vertex. ``key(s) = [min(g, rhs) + h(s_start, s) + k_m, min(g, rhs)]``, compared
lexicographically. Between operations:

(I1) ``rhs(goal) = 0`` and ``rhs(s) = min_{s'} c(s, s') + g(s')`` for every other
     ``s`` (the one-step look-ahead).
(I2) ``U`` holds exactly the locally inconsistent vertices (``g != rhs``).
(I3) Each stored key is a lower bound of the vertex's true key. It equals the
     true key when stored; later the start may move from ``s_last`` to
     ``s_start``, and ``k_m`` grows by ``h(s_last, s_start)``, which by the
     triangle inequality is at least ``h(s_last, s) - h(s_start, s)``.

``move_start`` only changes ``s_start`` and ``k_m`` (I1-I3 hold). ``update_cells``
writes the new costs, then recomputes ``rhs`` by (I1) and re-queues (I2) every
cell in the 3 x 3 block around each changed cell: those are all the vertices
whose edges involve the cell, either as an end or as a diagonal's side cell.
An expansion (one iteration of ComputeShortestPath) keeps I1-I3: an
overconsistent ``u`` gets ``g = rhs`` and lowers its neighbours' ``rhs`` by
``min``; an underconsistent ``u`` gets ``g = inf`` and each neighbour whose
``rhs`` was attained through ``u`` is recomputed in full; a vertex popped with a
stale key is re-queued with its true key.

Termination condition for a query of cell ``q`` (``cost_to_goal``, ``path``)
-----------------------------------------------------------------------------
Expand until ``g(q) == rhs(q)`` and ``key(q) <= TopKey(U)`` (or ``U`` is empty).
Then ``g(q) = g*(q)``.

Why. Let ``K`` be the least true key over the inconsistent vertices; by (I3)
``TopKey <= K``, so ``key(q) <= K``, and ``q`` is consistent.

* ``g(q) > g*(q)`` is impossible. Take an optimal path ``q = s_0 .. s_n = goal`` and
  the last ``s_i`` on it with ``g(s_i) > g*(s_i)`` (one exists: ``q``). By (I1)
  ``rhs(s_i) <= c(s_i, s_i+1) + g(s_i+1) <= g*(s_i) < g(s_i)`` (for the goal,
  ``rhs = 0 = g*``), so ``s_i`` is inconsistent (hence not ``q``), and its key's
  first part is at most ``g*(s_i) + h(s_start, s_i) + k_m <= g*(q) + h(s_start, q)
  + k_m`` (consistency of ``h`` along the optimal path) ``< key(q)[0]``: a contradiction
  with ``key(q) <= K``.
* ``g(q) < g*(q)`` is impossible. Then ``rhs(q) = g(q)`` is attained through a
  neighbour ``t_1`` with ``g(t_1) = g(q) - c(q, t_1) < g*(t_1)``; while ``t_j`` is
  consistent repeat from it. ``g`` drops by ``>= c_min * cell_size_m`` per step and
  stays ``>= 0`` (and the goal, ``g* = 0``, cannot have ``g < g*``), so the chain
  ends at an inconsistent ``t_m`` (``m >= 1``) whose key is ``<= [g(t_m) + h(s_start,
  t_m) + k_m, g(t_m)]``, and ``g(t_m) + h(s_start, t_m) <= g(q) + h(s_start, q)``
  (the chain costs at least ``h(q, t_m)``) while ``g(t_m) < g(q)``: its key is
  lexicographically below ``key(q)``, a contradiction again.

Path extraction from a ``q`` that meets the condition steps to the neighbour
``s'`` minimising ``c(q, s') + g(s')``; that minimum is ``rhs(q) = g(q)``, so
``g(s') < g(q)`` and ``key(s') < key(q) <= K`` (same two inequalities). Hence
``s'`` is consistent (an inconsistent one would have a key ``>= K``) and meets the
condition too; by induction the greedy walk follows exact ``g`` values strictly
downhill to the goal, and its cost is ``g*(q)``. No second search is needed.

For an unreachable ``q`` (``g* = inf``), ``key(q) = [inf, inf]``: the search runs
until every inconsistent vertex has been handled, and then ``g(q) = inf``.

Termination of a query: between two key checks each vertex is expanded at most
twice (once overconsistent, after which its ``g`` is final for this query,
once underconsistent, after which it can only become overconsistent) and
re-queued for a stale key at most once, as in LPA* (Koenig, Likhachev & Furcy,
AIJ 2004, Theorems 1-3); the queue is finite, so the loop ends.

Equality with Dijkstra: Dijkstra from the goal over the same edges computes
``g*`` (non-negative weights), and the above shows each answer is ``g*``; the
tests check it to 1e-9 over seeded random update sequences.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from sunsync.datasets.errors import InfeasiblePlan, SunsyncError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Int32Array = NDArray[np.int32]  # heap slots and vertex ids: half the memory traffic

SQRT2 = math.sqrt(2.0)
HEURISTIC_SHRINK = 1.0 - 1e-9  # strict consistency margin against rounding (module docstring)

# indices into _State.fpar / _State.ipar
_CELL_M, _HSCALE, _KM = 0, 1, 2
_ROWS, _COLS, _GOAL, _START, _EXPANSIONS, _START_R, _START_C = 0, 1, 2, 3, 4, 5, 6


class CostGridError(SunsyncError):
    """A cost grid, cell or parameter that D* cannot use."""


class _State(NamedTuple):
    cost: FloatArray  # (N,) cell costs, inf = impassable
    g: FloatArray
    rhs: FloatArray
    hpos: Int32Array  # heap slot of a vertex, -1 when not queued
    heap: Int32Array  # vertex ids, heap[0] has the least key
    k1: FloatArray  # stored key of heap[i], kept beside it for cache-friendly sifting
    k2: FloatArray
    hsize: IntArray  # (1,) number of queued vertices
    fpar: FloatArray  # cell size m, heuristic scale, k_m
    ipar: IntArray  # rows, cols, goal id, start id, expansions, start row, start col


# ---------------------------------------------------------------- heap ----
# An indexed binary heap: heap[i] is a vertex, (k1[i], k2[i]) its stored key,
# hpos[v] its slot or -1. The arrays are passed one by one (not in the state
# tuple): numba then keeps them in registers without reference counting.


@njit(cache=True)
def _less(a1: float, a2: float, b1: float, b2: float) -> bool:
    return a1 < b1 or (a1 == b1 and a2 < b2)


@njit(cache=True)
def _sift_up(heap: Int32Array, hpos: Int32Array, k1: FloatArray, k2: FloatArray, i: int) -> None:
    v, a, b = heap[i], k1[i], k2[i]
    while i > 0:
        p = (i - 1) >> 1
        if not _less(a, b, k1[p], k2[p]):
            break
        heap[i] = heap[p]
        k1[i] = k1[p]
        k2[i] = k2[p]
        hpos[heap[i]] = i
        i = p
    heap[i] = v
    k1[i] = a
    k2[i] = b
    hpos[v] = i


@njit(cache=True)
def _sift_down(
    heap: Int32Array, hpos: Int32Array, k1: FloatArray, k2: FloatArray, n: int, i: int
) -> None:
    v, a, b = heap[i], k1[i], k2[i]
    while True:
        m = 2 * i + 1
        if m >= n:
            break
        if m + 1 < n and _less(k1[m + 1], k2[m + 1], k1[m], k2[m]):
            m += 1
        if not _less(k1[m], k2[m], a, b):
            break
        heap[i] = heap[m]
        k1[i] = k1[m]
        k2[i] = k2[m]
        hpos[heap[i]] = i
        i = m
    heap[i] = v
    k1[i] = a
    k2[i] = b
    hpos[v] = i


@njit(cache=True)
def _queue_set(
    heap: Int32Array,
    hpos: Int32Array,
    k1: FloatArray,
    k2: FloatArray,
    hsize: IntArray,
    v: int,
    a: float,
    b: float,
) -> None:
    """Insert v with key [a, b], or change its key if it is queued."""
    i = hpos[v]
    if i < 0:
        i = hsize[0]
        hsize[0] = i + 1
        heap[i] = v
        k1[i] = a
        k2[i] = b
        _sift_up(heap, hpos, k1, k2, i)
    else:
        up = _less(a, b, k1[i], k2[i])
        k1[i] = a
        k2[i] = b
        if up:
            _sift_up(heap, hpos, k1, k2, i)
        else:
            _sift_down(heap, hpos, k1, k2, hsize[0], i)


@njit(cache=True)
def _queue_remove(
    heap: Int32Array, hpos: Int32Array, k1: FloatArray, k2: FloatArray, hsize: IntArray, v: int
) -> None:
    i = hpos[v]
    n = hsize[0] - 1
    hsize[0] = n
    hpos[v] = -1
    if i != n:
        heap[i] = heap[n]
        k1[i] = k1[n]
        k2[i] = k2[n]
        hpos[heap[i]] = i
        if i > 0 and _less(k1[i], k2[i], k1[(i - 1) >> 1], k2[(i - 1) >> 1]):
            _sift_up(heap, hpos, k1, k2, i)
        else:
            _sift_down(heap, hpos, k1, k2, n, i)


# --------------------------------------------------------------- graph ----


@njit(cache=True)
def _octile(dr: int, dc: int) -> float:
    dr, dc = abs(dr), abs(dc)
    return max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)


@njit(cache=True)
def _edge(cost: FloatArray, cols: int, cell_m: float, r: int, c: int, dr: int, dc: int) -> float:
    """Cost of the step from (r, c) to (r + dr, c + dc), both inside the grid."""
    a = cost[r * cols + c]
    b = cost[(r + dr) * cols + c + dc]
    if a == np.inf or b == np.inf:
        return np.inf
    if dr != 0 and dc != 0:
        if cost[(r + dr) * cols + c] == np.inf or cost[r * cols + c + dc] == np.inf:
            return np.inf  # no corner cutting
        return cell_m * SQRT2 * (0.5 * (a + b))
    return cell_m * (0.5 * (a + b))


@njit(cache=True)
def _best_neighbour(
    cost: FloatArray, g: FloatArray, rows: int, cols: int, cell_m: float, v: int
) -> tuple[float, int]:
    """min over neighbours s' of c(v, s') + g(s'), and the first s' attaining it (-1: none)."""
    r, c = v // cols, v % cols
    best = np.inf
    arg = -1
    for dr in range(-1, 2):
        rr = r + dr
        if rr < 0 or rr >= rows:
            continue
        for dc in range(-1, 2):
            cc = c + dc
            if (dr == 0 and dc == 0) or cc < 0 or cc >= cols:
                continue
            e = _edge(cost, cols, cell_m, r, c, dr, dc)
            if e < np.inf:
                t = e + g[rr * cols + cc]
                if t < best:
                    best = t
                    arg = rr * cols + cc
    return best, arg


# -------------------------------------------------------------- search ----


@njit(cache=True)
def _expand_until(
    cost: FloatArray,
    g: FloatArray,
    rhs: FloatArray,
    hpos: Int32Array,
    heap: Int32Array,
    k1: FloatArray,
    k2: FloatArray,
    hsize: IntArray,
    fpar: FloatArray,
    ipar: IntArray,
    q: int,
) -> None:
    """ComputeShortestPath until q is consistent and key(q) <= TopKey (module docstring)."""
    rows, cols, goal = ipar[_ROWS], ipar[_COLS], ipar[_GOAL]
    sr, sc = ipar[_START_R], ipar[_START_C]
    cell_m, hscale, km = fpar[_CELL_M], fpar[_HSCALE], fpar[_KM]
    qr, qc = q // cols, q % cols
    expansions = 0
    while hsize[0] > 0:
        if g[q] == rhs[q]:  # key(q) = [min(g, rhs) + h(s_start, q) + k_m, min(g, rhs)]
            q2 = min(g[q], rhs[q])
            q1 = q2 + hscale * _octile(qr - sr, qc - sc) + km
            if not _less(k1[0], k2[0], q1, q2):
                break
        u = heap[0]
        r, c = u // cols, u % cols
        n2 = min(g[u], rhs[u])
        n1 = n2 + hscale * _octile(r - sr, c - sc) + km
        if _less(k1[0], k2[0], n1, n2):  # stale key after a start move: re-queue
            _queue_set(heap, hpos, k1, k2, hsize, u, n1, n2)
            continue
        expansions += 1
        if g[u] > rhs[u]:  # overconsistent: g becomes final
            g[u] = rhs[u]
            _queue_remove(heap, hpos, k1, k2, hsize, u)
            for dr in range(-1, 2):
                rr = r + dr
                if rr < 0 or rr >= rows:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if (dr == 0 and dc == 0) or cc < 0 or cc >= cols:
                        continue
                    s = rr * cols + cc
                    if s == goal:
                        continue
                    e = _edge(cost, cols, cell_m, rr, cc, -dr, -dc)
                    if e < np.inf:
                        t = e + g[u]
                        if t < rhs[s]:
                            rhs[s] = t
                            if g[s] != t:  # UpdateVertex(s)
                                m = min(g[s], t)
                                a = m + hscale * _octile(rr - sr, cc - sc) + km
                                _queue_set(heap, hpos, k1, k2, hsize, s, a, m)
                            elif hpos[s] >= 0:
                                _queue_remove(heap, hpos, k1, k2, hsize, s)
        else:  # underconsistent: raise g to inf, repair the look-aheads that used u
            g_old = g[u]
            g[u] = np.inf
            for dr in range(-1, 2):
                rr = r + dr
                if rr < 0 or rr >= rows:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if (dr == 0 and dc == 0) or cc < 0 or cc >= cols:
                        continue
                    s = rr * cols + cc
                    if s == goal:
                        continue
                    e = _edge(cost, cols, cell_m, rr, cc, -dr, -dc)
                    if e < np.inf and rhs[s] == e + g_old:
                        rhs[s] = _best_neighbour(cost, g, rows, cols, cell_m, s)[0]
                        _update_vertex(g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar, s, rr, cc)
            _update_vertex(g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar, u, r, c)
    ipar[_EXPANSIONS] += expansions


@njit(cache=True)
def _update_vertex(
    g: FloatArray,
    rhs: FloatArray,
    hpos: Int32Array,
    heap: Int32Array,
    k1: FloatArray,
    k2: FloatArray,
    hsize: IntArray,
    fpar: FloatArray,
    ipar: IntArray,
    v: int,
    r: int,
    c: int,
) -> None:
    """Queue v = (r, c) with its true key if inconsistent, else take it out (I2)."""
    if g[v] != rhs[v]:
        m = min(g[v], rhs[v])
        h = fpar[_HSCALE] * _octile(r - ipar[_START_R], c - ipar[_START_C])
        _queue_set(heap, hpos, k1, k2, hsize, v, m + h + fpar[_KM], m)
    elif hpos[v] >= 0:
        _queue_remove(heap, hpos, k1, k2, hsize, v)


@njit(cache=True)
def _costs_to_goal(st: _State, cells: IntArray, out: FloatArray) -> None:
    cost, g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar = st
    for i in range(cells.shape[0]):
        _expand_until(cost, g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar, cells[i])
        out[i] = g[cells[i]]


@njit(cache=True)
def _next_cells(st: _State, cells: IntArray, out: IntArray) -> None:
    """The cell each of `cells` steps to on its least-cost path (-1: none)."""
    cost, g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar = st
    rows, cols, goal, cell_m = ipar[_ROWS], ipar[_COLS], ipar[_GOAL], fpar[_CELL_M]
    for i in range(cells.shape[0]):
        q = cells[i]
        _expand_until(cost, g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar, q)
        if g[q] == np.inf or q == goal:
            out[i] = -1
        else:
            out[i] = _best_neighbour(cost, g, rows, cols, cell_m, q)[1]


@njit(cache=True)
def _path(st: _State, q: int, out: IntArray) -> int:
    """Fill out with the cells from q to the goal; return their number (0: no path)."""
    cost, g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar = st
    _expand_until(cost, g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar, q)
    if g[q] == np.inf:
        return 0
    rows, cols, goal, cell_m = ipar[_ROWS], ipar[_COLS], ipar[_GOAL], fpar[_CELL_M]
    v = q
    n = 0
    out[n] = v
    n += 1
    while v != goal:
        v = _best_neighbour(cost, g, rows, cols, cell_m, v)[1]
        if v < 0 or n >= out.shape[0]:  # cannot happen under I1-I3 (module docstring)
            return -1
        out[n] = v
        n += 1
    return n


@njit(cache=True)
def _update_cells(st: _State, cells: IntArray, new_cost: FloatArray) -> int:
    """Write the new costs, then restore I1/I2 around every changed cell."""
    cost, g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar = st
    rows, cols, goal, cell_m = ipar[_ROWS], ipar[_COLS], ipar[_GOAL], fpar[_CELL_M]
    changed = np.zeros(cells.shape[0], dtype=np.bool_)
    n_changed = 0
    for i in range(cells.shape[0]):
        v = cells[i]
        if cost[v] != new_cost[i]:
            cost[v] = new_cost[i]
            changed[i] = True
            n_changed += 1
    for i in range(cells.shape[0]):
        if not changed[i]:
            continue
        r, c = cells[i] // cols, cells[i] % cols
        for rr in range(max(r - 1, 0), min(r + 2, rows)):
            for cc in range(max(c - 1, 0), min(c + 2, cols)):
                s = rr * cols + cc
                if s != goal:
                    rhs[s] = _best_neighbour(cost, g, rows, cols, cell_m, s)[0]
                    _update_vertex(g, rhs, hpos, heap, k1, k2, hsize, fpar, ipar, s, rr, cc)
    return n_changed


# ------------------------------------------------------------ the class ----


def _check_costs(cost: FloatArray, c_min: float, what: str) -> None:
    bad = np.isnan(cost) | (cost < c_min)
    if np.any(bad):
        idx = np.argwhere(bad)[0]
        raise CostGridError(
            f"{what}: cell {tuple(int(i) for i in idx)} has cost {float(cost[tuple(idx)])}; "
            f"costs must be >= c_min = {c_min} (free terrain; unseen cells too) or +inf "
            "(impassable)"
        )


class DStarLite:
    """Incremental least-cost paths to one goal cell on a cost grid.

    Cells are ``(row, col)``. Costs are per metre of travel, relative to free
    terrain (``c_min``); a cost-to-goal is in the same units times metres.
    ``cost_to_goal`` and ``path`` answer exactly (equal to Dijkstra from
    scratch) for any cell, after any sequence of ``move_start`` and
    ``update_cells``; the search is focused on the current start, so queries
    near it are cheapest. See the module docstring for the proof.
    """

    def __init__(
        self,
        cost: ArrayLike,
        goal: tuple[int, int],
        start: tuple[int, int],
        *,
        cell_size_m: float,
        c_min: float,
    ) -> None:
        grid = np.array(cost, dtype=np.float64)
        if grid.ndim != 2 or grid.size == 0:
            raise CostGridError(
                f"cost grid has shape {grid.shape}; pass a non-empty 2-D array (rows, cols)"
            )
        for name, value in (("cell_size_m", cell_size_m), ("c_min", c_min)):
            if not (math.isfinite(value) and value > 0.0):
                raise CostGridError(f"{name} = {value!r}; it must be finite and positive")
        _check_costs(grid, c_min, "cost grid")
        rows, cols = grid.shape
        n = rows * cols
        if n >= 2**31:
            raise CostGridError(
                f"cost grid of {rows} x {cols} cells is too large (at most 2**31 - 1 cells); "
                "plan on a coarser or cropped grid"
            )
        self._shape = (rows, cols)
        self._c_min = float(c_min)
        self._cell_size_m = float(cell_size_m)
        goal_id = self._cell_id(goal, "goal")
        start_id = self._cell_id(start, "start")
        self._st = _State(
            cost=grid.ravel(),
            g=np.full(n, np.inf),
            rhs=np.full(n, np.inf),
            k1=np.zeros(n),
            k2=np.zeros(n),
            hpos=np.full(n, -1, dtype=np.int32),
            heap=np.zeros(n, dtype=np.int32),
            hsize=np.zeros(1, dtype=np.int64),
            fpar=np.array([cell_size_m, HEURISTIC_SHRINK * c_min * cell_size_m, 0.0]),
            ipar=np.array(
                [rows, cols, goal_id, start_id, 0, *divmod(start_id, cols)], dtype=np.int64
            ),
        )
        self._path_buf: IntArray | None = None
        st = self._st
        st.rhs[goal_id] = 0.0
        gr, gc = divmod(goal_id, cols)
        _update_vertex(*st[1:], goal_id, gr, gc)  # g, rhs, heap arrays, fpar, ipar

    # -- cells
    def _cell_id(self, cell: tuple[int, int], what: str) -> int:
        rows, cols = self._shape
        r, c = int(cell[0]), int(cell[1])
        if not (0 <= r < rows and 0 <= c < cols):
            raise CostGridError(
                f"{what} cell ({r}, {c}) lies outside the {rows} x {cols} grid; "
                "pass (row, col) with 0 <= row < rows and 0 <= col < cols"
            )
        return r * cols + c

    def _cell_ids(self, rows_: ArrayLike, cols_: ArrayLike, what: str) -> IntArray:
        r = np.asarray(rows_, dtype=np.int64).ravel()
        c = np.asarray(cols_, dtype=np.int64).ravel()
        if r.shape != c.shape:
            raise CostGridError(f"{what}: {r.size} rows but {c.size} cols; pass equal lengths")
        rows, cols = self._shape
        outside = (r < 0) | (r >= rows) | (c < 0) | (c >= cols)
        if np.any(outside):
            k = int(np.argmax(outside))
            raise CostGridError(
                f"{what}: cell ({r[k]}, {c[k]}) lies outside the {rows} x {cols} grid"
            )
        return r * cols + c

    @property
    def shape(self) -> tuple[int, int]:
        return self._shape

    @property
    def goal(self) -> tuple[int, int]:
        return divmod(int(self._st.ipar[_GOAL]), self._shape[1])

    @property
    def start(self) -> tuple[int, int]:
        return divmod(int(self._st.ipar[_START]), self._shape[1])

    @property
    def cell_size_m(self) -> float:
        return self._cell_size_m

    @property
    def c_min(self) -> float:
        """Cost of free (and of unseen) terrain: the least cost a cell may have."""
        return self._c_min

    @property
    def km(self) -> float:
        """The key modifier: the heuristic distance the start has moved so far."""
        return float(self._st.fpar[_KM])

    @property
    def expansions(self) -> int:
        """Vertices expanded since construction (a measure of search work)."""
        return int(self._st.ipar[_EXPANSIONS])

    @property
    def costs(self) -> FloatArray:
        """A copy of the current cost grid."""
        return self._st.cost.reshape(self._shape).copy()

    # -- updates
    def move_start(self, cell: tuple[int, int]) -> None:
        """The robot is now at ``cell``: k_m grows by h(old start, new start)."""
        new = self._cell_id(cell, "start")
        st = self._st
        old_r, old_c = divmod(int(st.ipar[_START]), self._shape[1])
        new_r, new_c = divmod(new, self._shape[1])
        st.fpar[_KM] += st.fpar[_HSCALE] * _octile(new_r - old_r, new_c - old_c)
        st.ipar[_START] = new
        st.ipar[_START_R], st.ipar[_START_C] = divmod(new, self._shape[1])

    def update_cells(self, rows: ArrayLike, cols: ArrayLike, new_costs: ArrayLike) -> int:
        """Set a batch of cell costs (``inf`` = impassable); returns how many changed.

        Repairs only the bookkeeping around the changed cells; the search
        itself runs lazily at the next query.
        """
        ids = self._cell_ids(rows, cols, "update_cells")
        values = np.broadcast_to(np.asarray(new_costs, dtype=np.float64), ids.shape).copy()
        _check_costs(values, self._c_min, "update_cells new_costs")
        return int(_update_cells(self._st, ids, values))

    # -- queries
    def cost_to_goal(self, cell: tuple[int, int]) -> float:
        """Exact least cost from ``cell`` to the goal (``inf`` if unreachable)."""
        out = np.empty(1)
        _costs_to_goal(self._st, np.array([self._cell_id(cell, "query")]), out)
        return float(out[0])

    def costs_to_goal(self, rows: ArrayLike, cols: ArrayLike) -> FloatArray:
        """``cost_to_goal`` of many cells at once (for example the ends of steering arcs)."""
        ids = self._cell_ids(rows, cols, "costs_to_goal")
        out = np.empty(ids.shape[0])
        _costs_to_goal(self._st, ids, out)
        return out

    def next_cells(self, rows: ArrayLike, cols: ArrayLike) -> IntArray:
        """The (row, col) each cell steps to on its least-cost path, ``(N, 2)``; (-1, -1)
        where there is none (the goal, or a cell that cannot reach it)."""
        ids = self._cell_ids(rows, cols, "next_cells")
        out = np.empty(ids.shape[0], dtype=np.int64)
        _next_cells(self._st, ids, out)
        nxt = np.stack(np.divmod(out, self._shape[1]), axis=1)
        return np.where(out[:, None] >= 0, nxt, -1)

    def path(self, start: tuple[int, int] | None = None) -> IntArray:
        """Least-cost cells ``(K, 2)`` as (row, col) from ``start`` (default: the current
        start) to the goal, both included.

        Raises `InfeasiblePlan` when the goal cannot be reached from ``start``.
        """
        q = int(self._st.ipar[_START]) if start is None else self._cell_id(start, "path start")
        if self._path_buf is None:
            self._path_buf = np.empty(self._st.cost.shape[0], dtype=np.int64)
        n = int(_path(self._st, q, self._path_buf))
        if n == 0:
            r, c = divmod(q, self._shape[1])
            raise InfeasiblePlan(
                f"no path from cell ({r}, {c}) to the goal {self.goal}: impassable cells "
                "(cost inf) cut it off; check the cost grid or choose another goal"
            )
        if n < 0:
            raise AssertionError("D* path extraction broke its invariants (a bug)")
        ids = self._path_buf[:n]
        return np.stack(np.divmod(ids, self._shape[1]), axis=1)


def path_cost(cost: FloatArray, cells: IntArray, cell_size_m: float) -> float:
    """Cost of a cell path under the D* edge definition (step length x mean cell
    cost); ``inf`` if any step is not an 8-connected move or cuts a corner."""
    cells = np.asarray(cells, dtype=np.int64)
    if cells.shape[0] < 2:
        return 0.0
    d = np.diff(cells, axis=0)
    if np.any(np.abs(d) > 1) or np.any(np.all(d == 0, axis=1)):
        return math.inf
    a = cost[cells[:-1, 0], cells[:-1, 1]]
    b = cost[cells[1:, 0], cells[1:, 1]]
    diag = (d[:, 0] != 0) & (d[:, 1] != 0)
    side1 = cost[cells[:-1, 0] + d[:, 0], cells[:-1, 1]]
    side2 = cost[cells[:-1, 0], cells[:-1, 1] + d[:, 1]]
    blocked = diag & (np.isinf(side1) | np.isinf(side2))
    if np.any(blocked):
        return math.inf
    step_m = np.where(diag, cell_size_m * SQRT2, cell_size_m)
    return float(np.sum(step_m * 0.5 * (a + b)))
