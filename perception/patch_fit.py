"""Per-patch plane fits of a point cloud on a grid, all patches at once (section 2.9.1).

Every point adds its moments (n, x, y, z, xx, xy, yy, xz, yz, zz) to its cell in one
pass (numba, the sums np.bincount would give); a patch is the k x k cells centred on a
cell, so its moments are box sums of the cell moments (an integral image). The
least-squares plane z = a x + b y + c of a patch follows in closed form from its
centred moments, and with it:

- slope: the steepest pitch or roll a vehicle on the plane could meet, atan |grad z|
  (with the heading free, both are bounded by the plane's tilt), optionally of the
  plane fitted over a larger, rover-sized patch;
- roughness: the plane fit's chi-squared residual, sum r^2, reported as the RMS
  residual sqrt(sum r^2 / (n - 3)) in metres;
- step: the discontinuity metric, the variance of the points' heights in each cell,
  reported as the largest standard deviation over the patch's cells (metres). A step
  that lies on a cell boundary leaves two flat cells: only the roughness sees it (a
  second grid shifted by half a cell saw it, but doubled the cells that noise can
  raise: benchmarks/perception's false_impassable went from 0.0007 to 0.0075);
- evenness: the fraction of the patch's cells holding at least one point;
- height: the plane's height at the cell centre (for display and the fused map).

Coordinates are grid-local metres (x along columns, y along rows, from the grid's
corner), so cell (r, c) spans [c, c + 1) x [r, r + 1) cells.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class PatchMetrics:
    """Per-cell results for the patch centred on each cell; NaN where the patch has
    fewer than the minimum points. `count` is the patch's point count."""

    count: NDArray[np.int64]
    slope_rad: FloatArray
    roughness_m: FloatArray
    step_m: FloatArray
    evenness: FloatArray
    height_m: FloatArray


@njit(cache=True)
def _cell_index(local_xyz_m: FloatArray, rows: int, cols: int, cell_m: float) -> NDArray[np.int64]:
    """Flat cell index of each point, -1 outside the grid."""
    out = np.empty(local_xyz_m.shape[0], dtype=np.int64)
    for i in range(local_xyz_m.shape[0]):
        ci = np.floor(local_xyz_m[i, 0] / cell_m)
        ri = np.floor(local_xyz_m[i, 1] / cell_m)
        inside = ci >= 0 and ci < cols and ri >= 0 and ri < rows
        out[i] = int(ri) * cols + int(ci) if inside else -1
    return out


@njit(cache=True)
def _moments(local_xyz_m: FloatArray, idx: NDArray[np.int64], size: int) -> FloatArray:
    """(10, size) sums n, x, y, z, xx, xy, yy, xz, yz, zz of the points per cell, in
    point order (as np.bincount adds them)."""
    m = np.zeros((10, size))
    for i in range(idx.shape[0]):
        k = idx[i]
        if k < 0:
            continue
        x, y, z = local_xyz_m[i, 0], local_xyz_m[i, 1], local_xyz_m[i, 2]
        m[0, k] += 1.0
        m[1, k] += x
        m[2, k] += y
        m[3, k] += z
        m[4, k] += x * x
        m[5, k] += x * y
        m[6, k] += y * y
        m[7, k] += x * z
        m[8, k] += y * z
        m[9, k] += z * z
    return m


def cell_moments(local_xyz_m: FloatArray, shape: tuple[int, int], cell_m: float) -> FloatArray:
    """(10, rows, cols) sums n, x, y, z, xx, xy, yy, xz, yz, zz of the points per
    cell; points outside the grid are dropped."""
    rows, cols = shape
    pts = np.ascontiguousarray(local_xyz_m, dtype=np.float64)
    idx = _cell_index(pts, rows, cols, cell_m)
    return _moments(pts, idx, rows * cols).reshape(10, rows, cols)


@njit(cache=True)
def _clip_mask(
    z: FloatArray,
    idx: NDArray[np.int64],
    rows: int,
    cols: int,
    clip_sigma: float,
    floor_m: float,
    min_cell_points: int,
) -> NDArray[np.bool_]:
    """Which points (inside the grid) survive one pass of sigma clipping: a point
    goes when it lies off the other points of its cell and, in a cell too sparse for a
    point to lie clip_sigma off a mean that includes it, no other point of its cell or
    the 8 around it lies within the same tolerance of its height (`_supported`)."""
    size = rows * cols
    n = np.zeros(size)
    s1 = np.zeros(size)
    s2 = np.zeros(size)
    for i in range(idx.shape[0]):
        k = idx[i]
        if k >= 0:
            n[k] += 1.0
            s1[k] += z[i]
            s2[k] += z[i] * z[i]
    # among n points one lies at most (n - 1) / sqrt(n) std off their mean: past this n
    # it can lie clip_sigma off
    dense = ((clip_sigma + np.sqrt(clip_sigma**2 + 4.0)) / 2.0) ** 2
    order = np.argsort(idx)  # the points cell by cell (outside ones first)
    start = np.searchsorted(idx[order], np.arange(size + 1))
    keep = np.zeros(idx.shape[0], dtype=np.bool_)
    for i in range(idx.shape[0]):
        k = idx[i]
        if k < 0:
            continue
        if n[k] < min_cell_points:
            keep[i] = True
            continue
        others = n[k] - 1.0
        mean = (s1[k] - z[i]) / others
        var = max((s2[k] - z[i] * z[i]) / others - mean**2, 0.0)
        tol = clip_sigma * max(np.sqrt(var), floor_m)
        keep[i] = abs(z[i] - mean) <= tol
        if not keep[i] and n[k] <= dense:
            keep[i] = _supported(z, i, k, rows, cols, order, start, tol)
    return keep


@njit(cache=True)
def _supported(
    z: FloatArray,
    i: int,
    k: int,
    rows: int,
    cols: int,
    order: NDArray[np.int64],
    start: NDArray[np.int64],
    tol: float,
) -> bool:
    """Whether another point of cell k or the 8 around it lies within tol of point i's
    height (`order` lists the points cell by cell, cell j's from start[j])."""
    r, c = k // cols, k % cols
    for rr in range(max(r - 1, 0), min(r + 2, rows)):
        for cc in range(max(c - 1, 0), min(c + 2, cols)):
            j0 = rr * cols + cc
            for q in range(start[j0], start[j0 + 1]):
                j = order[q]
                if j != i and abs(z[j] - z[i]) <= tol:
                    return True
    return False


def clipped_points(
    local_xyz_m: FloatArray,
    shape: tuple[int, int],
    cell_m: float,
    clip_sigma: float,
    floor_m: float = 0.02,
    min_cell_points: int = 3,
) -> FloatArray:
    """The points inside the grid whose height lies within `clip_sigma` standard
    deviations (at least `floor_m`) of the mean height of the other points in their
    cell: one pass of sigma clipping, which drops sparse stereo mismatches floating
    above (or sunk below) the surface before the fits; cells with fewer than
    `min_cell_points` keep all.
    Each point is tested against its cell's *other* points (the externally studentised
    residual): against statistics that include it, a point among n can lie at most
    (n - 1) / sqrt(n) standard deviations from the mean, under 2.5 for n < 9, so one
    mismatch in a sparse cell (far range at 320 x 240) was never clipped. Its cell's
    std then read as a step, and the patch's maximum spread it to 5 x 5 cells: phantom
    walls on open ground. In such a sparse cell a point off its cell's others is kept
    when another point of the 3 x 3 cells around lies as high: a mismatch is alone, a
    surface is not (a rock one cell wide shows one or two points on top among the
    ground's at 320 x 240; the test against the cell alone cut benchmarks/perception's
    recall there to 0.980). Dense cells are clipped against their others alone: there
    a cluster of mismatches would vouch for each other."""
    rows, cols = shape
    pts = np.ascontiguousarray(local_xyz_m, dtype=np.float64)
    idx = _cell_index(pts, rows, cols, cell_m)
    keep = _clip_mask(
        np.ascontiguousarray(pts[:, 2]),
        idx,
        rows,
        cols,
        clip_sigma,
        floor_m,
        min_cell_points,
    )
    return pts[keep]


@njit(cache=True)
def _box_sum_3d(a: FloatArray, k: int) -> FloatArray:
    """`box_sum` of a (C, R, W): per channel the integral image of the zero-padded grid
    (row prefix sums, then down the rows, the order np.cumsum adds in), then the
    window's four corners."""
    n_ch, rows, cols = a.shape
    h = k // 2
    s = np.zeros((rows + k, cols + k))
    out = np.empty((n_ch, rows, cols))
    for ch in range(n_ch):
        s[:, :] = 0.0
        for i in range(rows):
            acc = 0.0
            for j in range(cols + k):
                jj = j - h - 1
                if 0 <= jj < cols:
                    acc += a[ch, i, jj]
                s[i + h + 1, j] = acc
        for i in range(h + 2, rows + k):
            for j in range(cols + k):
                s[i, j] += s[i - 1, j]
        for i in range(rows):
            for j in range(cols):
                out[ch, i, j] = s[i + k, j + k] - s[i, j + k] - s[i + k, j] + s[i, j]
    return out


def box_sum(a: FloatArray, k: int) -> FloatArray:
    """Sum over the k x k window (k odd) centred on each cell of the last two axes,
    zero outside the grid."""
    arr = np.ascontiguousarray(a, dtype=np.float64)
    flat = arr.reshape(-1, *arr.shape[-2:])
    return _box_sum_3d(flat, k).reshape(arr.shape)


def _cell_std(m: FloatArray, min_cell_points: int) -> FloatArray:
    """The standard deviation of the points' heights in each cell of (10, R, W) cell
    moments; 0 in a cell of fewer than min_cell_points."""
    ok = m[0] >= min_cell_points
    nc = np.where(ok, m[0], 1.0)
    return np.where(ok, np.sqrt(np.maximum(m[9] / nc - (m[3] / nc) ** 2, 0.0)), 0.0)


class _Plane(NamedTuple):
    """Each patch's least-squares plane z = a x + b y + c about its mean point."""

    n: FloatArray  # points
    ok: NDArray[np.bool_]  # min_points (at least 3), spread both ways, not on one line
    mx: FloatArray
    my: FloatArray
    mz: FloatArray
    a: FloatArray
    b: FloatArray
    ssr: FloatArray  # sum of squared residuals


def _plane_fit(p: FloatArray, min_points: int, cell_m: float) -> _Plane:
    """The planes of the patches from their (10, R, W) moment sums, in closed form."""
    n = p[0]
    ok = n >= max(min_points, 3)
    nn = np.where(ok, n, 1.0)
    mx, my, mz = p[1] / nn, p[2] / nn, p[3] / nn
    sxx = p[4] - nn * mx * mx
    sxy = p[5] - nn * mx * my
    syy = p[6] - nn * my * my
    sxz = p[7] - nn * mx * mz
    syz = p[8] - nn * my * mz
    szz = p[9] - nn * mz * mz
    det = sxx * syy - sxy * sxy
    half_tr = 0.5 * (sxx + syy)
    lam_min = half_tr - np.sqrt(np.maximum(half_tr * half_tr - det, 0.0))
    ok &= lam_min / nn > (0.05 * cell_m) ** 2
    det = np.where(ok, det, 1.0)
    a = (syy * sxz - sxy * syz) / det
    b = (sxx * syz - sxy * sxz) / det
    ssr = np.maximum(szz - a * sxz - b * syz, 0.0)
    return _Plane(n, ok, mx, my, mz, a, b, ssr)


def patch_metrics(
    local_xyz_m: FloatArray,
    shape: tuple[int, int],
    cell_m: float,
    patch_cells: int,
    min_points: int = 10,
    min_cell_points: int = 3,
    clip_sigma: float | None = None,
    slope_patch_cells: int | None = None,
) -> PatchMetrics:
    """Plane-fit metrics for the patch of `patch_cells` x `patch_cells` cells (odd)
    centred on every cell of a `shape` grid; with `clip_sigma`, on the points that
    survive `clipped_points`. With `slope_patch_cells` (odd) the slope is that of the
    plane fitted over that larger patch (where the small one has a fit)."""
    if clip_sigma is not None:
        local_xyz_m = clipped_points(local_xyz_m, shape, cell_m, clip_sigma, 0.02, min_cell_points)
    m = cell_moments(local_xyz_m, shape, cell_m)
    n_cell = m[0]
    n, ok, mx, my, mz, a, b, ssr = _plane_fit(box_sum(m, patch_cells), min_points, cell_m)
    nn = np.where(ok, n, 1.0)
    slope = np.arctan(np.hypot(a, b))
    if slope_patch_cells is not None and slope_patch_cells != patch_cells:
        wide = _plane_fit(box_sum(m, slope_patch_cells), min_points, cell_m)
        slope = np.where(wide.ok, np.arctan(np.hypot(wide.a, wide.b)), slope)
    rows, cols = shape
    xc = (np.arange(cols) + 0.5)[None, :] * cell_m
    yc = (np.arange(rows) + 0.5)[:, None] * cell_m
    height = mz + a * (xc - mx) + b * (yc - my)
    rough = np.sqrt(ssr / np.maximum(nn - 3.0, 1.0))

    step = maximum_filter(_cell_std(m, min_cell_points), size=patch_cells, mode="constant")
    evenness = box_sum((n_cell > 0).astype(np.float64), patch_cells) / patch_cells**2

    nan = np.nan
    return PatchMetrics(
        count=n.astype(np.int64),
        slope_rad=np.where(ok, slope, nan),
        roughness_m=np.where(ok, rough, nan),
        step_m=np.where(ok, step, nan),
        evenness=evenness,
        height_m=np.where(ok, height, nan),
    )
