"""The vectorised patch fits against a slow per-patch loop with numpy's lstsq."""

from __future__ import annotations

import numpy as np
import pytest
from sunsync.perception.patch_fit import box_sum, clipped_points, patch_metrics

CELL_M = 0.25


def _cell_stds(pts: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Per cell: the height std of its points (0 under 3 points)."""
    rows, cols = shape
    ci = np.floor(pts[:, 0] / CELL_M).astype(int)
    ri = np.floor(pts[:, 1] / CELL_M).astype(int)
    out = np.zeros(shape)
    for r in range(rows):
        for c in range(cols):
            z = pts[(ri == r) & (ci == c), 2]
            out[r, c] = np.std(z) if len(z) >= 3 else 0.0
    return out


def slow_patch_metrics(
    pts: np.ndarray, shape: tuple[int, int], k: int, min_points: int, k_slope: int | None
) -> dict:
    """Per patch: gather its points, fit z = a x + b y + c with lstsq, report slope (of
    the fit over the k_slope patch when given), RMS residual, and the largest per-cell
    height std over the patch (cells with >= 3 points)."""
    rows, cols = shape
    stds = _cell_stds(pts, shape)
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < cols * CELL_M)
    inside &= (pts[:, 1] >= 0) & (pts[:, 1] < rows * CELL_M)
    pts = pts[inside]
    ci = np.floor(pts[:, 0] / CELL_M).astype(int)
    ri = np.floor(pts[:, 1] / CELL_M).astype(int)
    out = {k_: np.full(shape, np.nan) for k_ in ("slope", "rough", "step", "even", "height")}

    def fit(r: int, c: int, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        h = size // 2
        win = (np.abs(ri - r) <= h) & (np.abs(ci - c) <= h)
        p = pts[win]
        if len(p) < min_points:
            return None
        a_mat = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
        coef, *_ = np.linalg.lstsq(a_mat, p[:, 2], rcond=None)
        return coef, p[:, 2] - a_mat @ coef, win

    h = k // 2
    for r in range(rows):
        for c in range(cols):
            win = (np.abs(ri - r) <= h) & (np.abs(ci - c) <= h)
            cells = {(a, b) for a, b in zip(ri[win], ci[win], strict=True)}
            out["even"][r, c] = len(cells) / k**2
            small = fit(r, c, k)
            if small is None:
                continue
            coef, res, _ = small
            wide = fit(r, c, k_slope) if k_slope is not None else None
            grad = (wide[0] if wide is not None else coef)[:2]
            out["slope"][r, c] = np.arctan(np.hypot(*grad))
            out["height"][r, c] = coef @ [(c + 0.5) * CELL_M, (r + 0.5) * CELL_M, 1.0]
            out["rough"][r, c] = np.sqrt(np.sum(res**2) / (len(res) - 3))
            r0, c0 = max(r - h, 0), max(c - h, 0)
            out["step"][r, c] = stds[r0 : r + h + 1, c0 : c + h + 1].max()
    return out


@pytest.mark.parametrize(("k", "k_slope"), [(1, None), (3, None), (5, None), (3, 5)])
def test_vectorised_fit_matches_slow_reference(k: int, k_slope: int | None) -> None:
    rng = np.random.default_rng(7)
    shape = (6, 8)
    n = 600
    x = rng.uniform(-0.1, shape[1] * CELL_M + 0.1, n)  # some points fall off the grid
    y = rng.uniform(-0.1, shape[0] * CELL_M + 0.1, n)
    z = 0.3 * x - 0.1 * y + 0.05 * rng.standard_normal(n) + 0.2 * (x > 1.0)
    pts = np.column_stack([x, y, z])
    fast = patch_metrics(
        pts, shape, CELL_M, k, min_points=5, min_cell_points=3, slope_patch_cells=k_slope
    )
    slow = slow_patch_metrics(pts, shape, k, min_points=5, k_slope=k_slope)
    # closed-form normal equations vs lstsq in float64: agreement to ~1e-9
    np.testing.assert_allclose(fast.slope_rad, slow["slope"], atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(fast.roughness_m, slow["rough"], atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(fast.step_m, slow["step"], atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(fast.evenness, slow["even"], atol=1e-12)
    np.testing.assert_allclose(fast.height_m, slow["height"], atol=1e-9, equal_nan=True)


def test_box_sum_against_loop() -> None:
    rng = np.random.default_rng(1)
    a = rng.random((5, 7))
    got = box_sum(a, 3)
    padded = np.pad(a, 1)
    ref = np.array([[padded[r : r + 3, c : c + 3].sum() for c in range(7)] for r in range(5)])
    np.testing.assert_allclose(got, ref, atol=1e-12)


def test_collinear_points_give_no_fit() -> None:
    x = np.linspace(0.01, 0.99, 50)
    pts = np.column_stack([x, np.full_like(x, 0.1), 0.2 * x])  # all on one line
    m = patch_metrics(pts, (4, 4), CELL_M, 3, min_points=5)
    assert np.isnan(m.slope_rad).all()


def test_patch_slope_agrees_with_horn_on_a_smooth_dem() -> None:
    """The plane fit over a patch of DEM cell centres against GDAL-style Horn slope
    (datasets.terrain, checked against GDAL) on a smooth surface."""
    from sunsync.datasets.terrain import horn_slope_rad

    cell = 0.25
    n = 40
    ax = (np.arange(n) + 0.5) * cell
    xx, yy = np.meshgrid(ax, ax)
    z = 0.15 * xx - 0.08 * yy + 0.3 * np.sin(xx / 3.0) * np.cos(yy / 4.0)
    horn = horn_slope_rad(z, cell)
    pts = np.column_stack([xx.ravel(), yy.ravel(), z.ravel()])
    fit = patch_metrics(pts, (n, n), cell, 3, min_points=9, min_cell_points=1)
    inner = (slice(2, -2), slice(2, -2))
    # both are 3 x 3 stencils of a surface with curvature ~0.03 /m: well under 0.1 deg apart
    diff = np.degrees(np.abs(fit.slope_rad[inner] - horn[inner]))
    assert diff.max() < 0.1


def test_sigma_clipping_against_a_per_cell_loop() -> None:
    rng = np.random.default_rng(11)
    shape = (4, 5)
    n = 400
    x = rng.uniform(-0.2, shape[1] * CELL_M + 0.2, n)
    y = rng.uniform(-0.2, shape[0] * CELL_M + 0.2, n)
    z = 0.02 * rng.standard_normal(n)
    z[::37] += 0.5  # floating mismatches
    pts = np.column_stack([x, y, z])
    kept = clipped_points(pts, shape, CELL_M, 2.5, 0.02, 3)
    ci, ri = np.floor(x / CELL_M).astype(int), np.floor(y / CELL_M).astype(int)
    slow = []
    for i in range(n):
        if not (0 <= ci[i] < shape[1] and 0 <= ri[i] < shape[0]):
            continue
        same = (ci == ci[i]) & (ri == ri[i])
        others = z[same & (np.arange(n) != i)]
        tol = 2.5 * max(others.std(), 0.02)
        block = (np.abs(ci - ci[i]) <= 1) & (np.abs(ri - ri[i]) <= 1) & (np.arange(n) != i)
        block &= (ci >= 0) & (ci < shape[1]) & (ri >= 0) & (ri < shape[0])
        # a cell of 9 or more points could already clip one point 2.5 std off
        supported = same.sum() < 9 and np.any(np.abs(z[block] - z[i]) <= tol)
        if same.sum() < 3 or abs(z[i] - others.mean()) <= tol or supported:
            slow.append(pts[i])
    # same points in the same order; the std by E[z^2] - E[z]^2 vs numpy's two-pass
    # differs by ~1e-17 m, far from any point's distance to the clipping threshold
    np.testing.assert_array_equal(kept, np.array(slow))
    assert len(kept) < n - 20  # the mismatches and the off-grid points went


def test_one_mismatch_in_a_sparse_cell_is_clipped() -> None:
    # four points on the ground and one 15 cm above: against statistics that include it
    # the mismatch lies 2.0 std from the mean (at most (n - 1) / sqrt(n) for n = 5) and
    # survived 2.5-sigma clipping; against the other four (std 5 mm) it is 30 std off
    z = np.array([0.0, 0.01, -0.005, 0.005, 0.15])
    pts = np.column_stack([np.full(5, 0.1), np.full(5, 0.1), z])
    kept = clipped_points(pts, (1, 1), CELL_M, 2.5, 0.02, 3)
    np.testing.assert_array_equal(kept[:, 2], z[:4])


def test_a_two_level_cell_keeps_both_levels() -> None:
    # a rock's edge across a cell: half the points on the ground, half 20 cm up. Each
    # point's others spread ~0.1 m, so none is clipped and the cell's std reads the step
    z = np.array([0.0, 0.005, -0.005, 0.2, 0.205, 0.195])
    pts = np.column_stack([np.full(6, 0.1), np.full(6, 0.1), z])
    kept = clipped_points(pts, (1, 1), CELL_M, 2.5, 0.02, 3)
    assert len(kept) == 6
