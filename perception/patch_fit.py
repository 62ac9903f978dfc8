"""Per-patch plane fits of a point cloud on a grid, all patches at once (section 2.9.1).

Every point adds its moments (n, x, y, z, xx, xy, yy, xz, yz, zz) to its cell with
np.bincount; a patch is the k x k cells centred on a cell, so its moments are box sums
of the cell moments (an integral image). The least-squares plane z = a x + b y + c of
a patch follows in closed form from its centred moments, and with it:

- slope: the steepest pitch or roll a vehicle on the plane could meet, atan |grad z|
  (with the heading free, both are bounded by the plane's tilt);
- roughness: the plane fit's chi-squared residual, sum r^2, reported as the RMS
  residual sqrt(sum r^2 / (n - 3)) in metres;
- step: the discontinuity metric, the variance of the points' heights in each cell,
  reported as the largest standard deviation over the patch's cells (metres);
- evenness: the fraction of the patch's cells holding at least one point;
- height: the plane's height at the cell centre (for display and the fused map).

Coordinates are grid-local metres (x along columns, y along rows, from the grid's
corner), so cell (r, c) spans [c, c + 1) x [r, r + 1) cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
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


def cell_moments(local_xyz_m: FloatArray, shape: tuple[int, int], cell_m: float) -> FloatArray:
    """(10, rows, cols) sums n, x, y, z, xx, xy, yy, xz, yz, zz of the points per
    cell; points outside the grid are dropped."""
    rows, cols = shape
    x, y, z = local_xyz_m[:, 0], local_xyz_m[:, 1], local_xyz_m[:, 2]
    ci = np.floor(x / cell_m).astype(np.int64)
    ri = np.floor(y / cell_m).astype(np.int64)
    inside = (ci >= 0) & (ci < cols) & (ri >= 0) & (ri < rows)
    idx = ri[inside] * cols + ci[inside]
    x, y, z = x[inside], y[inside], z[inside]
    weights = (None, x, y, z, x * x, x * y, y * y, x * z, y * z, z * z)
    size = rows * cols
    return np.stack(
        [np.bincount(idx, weights=w, minlength=size).astype(np.float64) for w in weights]
    ).reshape(10, rows, cols)


def clipped_points(
    local_xyz_m: FloatArray,
    shape: tuple[int, int],
    cell_m: float,
    clip_sigma: float,
    floor_m: float = 0.02,
    min_cell_points: int = 3,
) -> FloatArray:
    """The points inside the grid whose height lies within `clip_sigma` standard
    deviations (at least `floor_m`) of their cell's mean height: one pass of sigma
    clipping, which drops sparse stereo mismatches floating above (or sunk below) the
    surface before the fits; cells with fewer than `min_cell_points` keep all."""
    rows, cols = shape
    ci = np.floor(local_xyz_m[:, 0] / cell_m).astype(np.int64)
    ri = np.floor(local_xyz_m[:, 1] / cell_m).astype(np.int64)
    inside = (ci >= 0) & (ci < cols) & (ri >= 0) & (ri < rows)
    pts = local_xyz_m[inside]
    idx = ri[inside] * cols + ci[inside]
    z = pts[:, 2]
    n = np.bincount(idx, minlength=rows * cols).astype(np.float64)
    nn = np.maximum(n, 1.0)
    mean = np.bincount(idx, weights=z, minlength=rows * cols) / nn
    var = np.maximum(np.bincount(idx, weights=z * z, minlength=rows * cols) / nn - mean**2, 0.0)
    tol = clip_sigma * np.maximum(np.sqrt(var), floor_m)
    keep = (n[idx] < min_cell_points) | (np.abs(z - mean[idx]) <= tol[idx])
    return pts[keep]


def box_sum(a: FloatArray, k: int) -> FloatArray:
    """Sum over the k x k window (k odd) centred on each cell of the last two axes,
    zero outside the grid."""
    h = k // 2
    pad = [(0, 0)] * (a.ndim - 2) + [(h + 1, h), (h + 1, h)]
    s = np.pad(a, pad).cumsum(axis=-1).cumsum(axis=-2)
    return s[..., k:, k:] - s[..., :-k, k:] - s[..., k:, :-k] + s[..., :-k, :-k]


def patch_metrics(
    local_xyz_m: FloatArray,
    shape: tuple[int, int],
    cell_m: float,
    patch_cells: int,
    min_points: int = 10,
    min_cell_points: int = 3,
    clip_sigma: float | None = None,
) -> PatchMetrics:
    """Plane-fit metrics for the patch of `patch_cells` x `patch_cells` cells (odd)
    centred on every cell of a `shape` grid; with `clip_sigma`, on the points that
    survive `clipped_points`."""
    if clip_sigma is not None:
        local_xyz_m = clipped_points(local_xyz_m, shape, cell_m, clip_sigma, 0.02, min_cell_points)
    m = cell_moments(local_xyz_m, shape, cell_m)
    n_cell = m[0]
    p = box_sum(m, patch_cells)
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
    ok &= lam_min / nn > (0.05 * cell_m) ** 2  # spread both ways, not all on one line
    det = np.where(ok, det, 1.0)
    a = (syy * sxz - sxy * syz) / det
    b = (sxx * syz - sxy * sxz) / det
    ssr = np.maximum(szz - a * sxz - b * syz, 0.0)
    slope = np.arctan(np.hypot(a, b))
    rows, cols = shape
    xc = (np.arange(cols) + 0.5)[None, :] * cell_m
    yc = (np.arange(rows) + 0.5)[:, None] * cell_m
    height = mz + a * (xc - mx) + b * (yc - my)
    rough = np.sqrt(ssr / np.maximum(nn - 3.0, 1.0))

    cell_ok = n_cell >= min_cell_points
    nc = np.where(cell_ok, n_cell, 1.0)
    cell_var = np.maximum(m[9] / nc - (m[3] / nc) ** 2, 0.0)
    cell_std = np.where(cell_ok, np.sqrt(cell_var), 0.0)
    step = maximum_filter(cell_std, size=patch_cells, mode="constant", cval=0.0)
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
