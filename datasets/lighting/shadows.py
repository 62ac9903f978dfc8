"""Terrain shadows of a DEM for given Sun directions, with the body's curvature.

Two implementations of one model, so that the fast one can be checked:

- `sweep_shadows`: a numba line sweep (one pass per Sun direction, O(cells)).
- `brute_force_shadows`: the REFERENCE, a plain ray march from every cell
  centre at half-cell steps to the DEM edge, vectorised over cells.

The model (both). A cell centre p at elevation z_p is shadowed when some terrain
point o at horizontal distance d toward the Sun's azimuth stands above the ray
to the Sun, after the body's curvature lowers it by d^2 / (2 R):

    z_o - d^2 / (2 R) > z_p + d tan(e),

with e the Sun's elevation above p's local horizontal (see `compute.py` for the
per-tile directions). The Sun at or below the horizon (e <= 0) shadows every
cell. Beyond the DEM edge the terrain is what the `EdgeModel` says. Nodata cells
are no occluders and are reported shadowed (their lighting is unknown).

Why the sweep (measured here, benchmarks/lighting.py, 1001 x 1001 cells, 288
times, 2 shared cores): Open3D's `RaycastingScene.test_occlusions` on the DEM's
2 M-triangle mesh took 0.2-0.6 s per million rays (plus 2-5 s for the first
call, which builds the BVH), i.e. 60-180 s for 288 times, and it cannot apply a
receiver-relative curvature drop; this sweep takes about 30 ms per time.

The sweep. For a Sun direction with horizontal unit vector u, march along the
grid's major axis of u (one cell per step, the minor coordinate advancing by
m = |u_minor| / |u_major| <= 1), on lines one cell apart, from the Sun-side edge
of the DEM. Along a line, the along-ray distance is s = b * cell / |u_major| at
major index b. Let Z(s) = z(s) - s^2 / (2 R) (heights in the tangent frame of the
line's origin). Then for a receiver p and an occluder o at d = s_o - s_p,

    (z_o - z_p - d^2 / (2 R)) / d = (Z_o - Z_p) / d + s_p / R,

so the receiver's horizon slope is the steepest slope from (s_p, Z_p) to the
points already swept, plus s_p / R. The steepest such point lies on the upper
convex hull of those (s, Z) points (the horizon method of Dozier, Bruno &
Downey (1981), "A faster solution to the horizon problem", Computers &
Geosciences 7(2); the curvature enters through the shear above, which
preserves convex hulls). The hull is a stack kept by Andrew's monotone chain
(amortised O(1) per point); the tangent from the receiver is found by walking
from the previous receiver's tangent vertex (slopes along the hull are
unimodal).

Sampling, chosen so that the sweep agrees with the reference except at shadow
edges (tests: at most 0.5 % of cells, all at an edge):

- Line samples sit at integer major index and fractional minor position, with
  the elevation linear between the two cells across the line (held at the
  outer centres in the half-cell margin, as `Dem.elevation_at`). The line's
  entry point into the extent carries the edge value (and the "flat" edge
  model's ground).
- A cell lies between two lines; its horizon margin (slope - tan e) is
  interpolated linearly between the two lines' samples at its major index.
- Samples join the hull `NEAR_STEPS` = 3 major steps late. Closer than that,
  each cell is tested exactly as the reference does it, half-cell steps along
  its own ray with bilinear terrain; a per-cell bound on the steepest nearby
  terrain (`near_slope_bound`, per quadrant) skips that test where nothing
  near can reach the ray, which is most cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.bodies import BODY_CONSTANTS, Body
from sunsync.datasets.errors import SunsyncError
from sunsync.datasets.terrain.dem import Dem

EDGE_KINDS = ("flat", "margin")
# Lattice samples join the hull this many major steps late; closer than that,
# each cell is tested exactly as the reference does (half-cell ray steps).
NEAR_STEPS = 3
# How far (cells, per axis) the near-field samples' bilinear corners reach:
# at most ceil(2 NEAR_STEPS sqrt 2) - 1 half-cell steps.
_NEAR_MAX_SAMPLES = math.ceil(2 * NEAR_STEPS * math.sqrt(2.0)) - 1
_NEAR_REACH_CELLS = math.ceil(0.5 * _NEAR_MAX_SAMPLES)
# Bands of near samples (first, last), each with its own precomputed bound: a
# band is skipped when even its highest corner is below the ray at its start.
_NEAR_BANDS = ((1, 1), (2, 3), (4, _NEAR_MAX_SAMPLES))


class LightingError(SunsyncError):
    """Lighting inputs that cannot be used: a bad edge model, times or export request."""


@dataclass(frozen=True)
class EdgeModel:
    """The terrain beyond the DEM edge, explicitly.

    - ``"flat"``: beyond the edge the ground is flat at `elevation_m` (None: the
      DEM's minimum, so that nothing outside casts a shadow while the Sun is up).
      With curvature, flat ground beyond the edge is steepest, seen from a cell
      below it, at the edge itself, so the edge point stands for all of it.
    - ``"margin"``: nothing lies beyond the edge; the outer `margin_m` of the DEM
      occludes as usual, but the lighting of cells whose centre lies within
      `margin_m` of the DEM's outer edge is flagged unreliable
      (`LightingMaps.unreliable`), since terrain off the map may shadow them.
    """

    kind: str
    elevation_m: float | None = None
    margin_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in EDGE_KINDS:
            raise LightingError(
                f"EdgeModel.kind={self.kind!r} is not one of {EDGE_KINDS}; use EdgeModel('flat') "
                "or EdgeModel('margin', margin_m=...)"
            )
        if self.elevation_m is not None and not math.isfinite(self.elevation_m):
            raise LightingError(
                f"EdgeModel.elevation_m={self.elevation_m!r} must be finite metres or None"
            )
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0.0):
            raise LightingError(
                f"EdgeModel.margin_m={self.margin_m!r} must be a finite, non-negative distance"
            )

    def edge_elevation_m(self, dem: Dem) -> float:
        """The height of the terrain beyond the edge, or NaN where there is none."""
        if self.kind == "margin":
            return math.nan
        if self.elevation_m is not None:
            return float(self.elevation_m)
        return float(np.nanmin(dem.elevation_m))


def body_radius_m(body: Body) -> float:
    return float(BODY_CONSTANTS[body].mean_radius_m)


@numba.njit(cache=True)
def _bilinear(z: NDArray[np.float64], fi: float, fj: float) -> float:
    """Bilinear elevation at fractional (row fi, column fj), cell centres at
    integers, held at the outer centres (as `bilinear_at_indices`); NaN where a
    corner of non-zero weight is NaN. The caller keeps (fi, fj) on the grid."""
    rows, cols = z.shape
    if fi <= 0.0:
        i0, ti = 0, 0.0
    elif fi >= rows - 1:
        i0, ti = rows - 1, 0.0
    else:
        i0 = int(fi)
        ti = fi - i0
    if fj <= 0.0:
        j0, tj = 0, 0.0
    elif fj >= cols - 1:
        j0, tj = cols - 1, 0.0
    else:
        j0 = int(fj)
        tj = fj - j0
    v = z[i0, j0]
    if ti > 0.0:
        v = (1.0 - ti) * v + ti * z[i0 + 1, j0]
    if tj > 0.0:
        w = z[i0, j0 + 1]
        if ti > 0.0:
            w = (1.0 - ti) * w + ti * z[i0 + 1, j0 + 1]
        v = (1.0 - tj) * v + tj * w
    return v


@numba.njit(cache=True)
def _canonical(
    z: NDArray[np.float64],
    buffer: NDArray[np.float64],
    swap: bool,
    flip_minor: bool,
    flip_major: bool,
) -> NDArray[np.float64]:
    """A contiguous copy of z as (minor, major) with both indices increasing
    toward the Sun, in `buffer` (rows * cols)."""
    rows, cols = z.shape
    n_minor = cols if swap else rows
    n_major = rows if swap else cols
    zc = buffer[: rows * cols].reshape((n_minor, n_major))
    for a in range(n_minor):
        aa = n_minor - 1 - a if flip_minor else a
        for b in range(n_major):
            bb = n_major - 1 - b if flip_major else b
            zc[a, b] = z[bb, aa] if swap else z[aa, bb]
    return zc


@numba.njit(cache=True)
def _sweep_one(
    z: NDArray[np.float64],
    cell_m: float,
    radius_m: float,
    sun: NDArray[np.float64],
    bounds: NDArray[np.int64],
    edge_m: float,
    out: NDArray[np.bool_],
    hull_s: NDArray[np.float64],
    hull_z: NDArray[np.float64],
    prev_margin: NDArray[np.float64],
    cur_margin: NDArray[np.float64],
    buffer: NDArray[np.float64],
    near_bound: NDArray[np.float32],
    pend_s: NDArray[np.float64],
    pend_z: NDArray[np.float64],
) -> None:
    """Shadows for one Sun direction `sun` (x east, y north, z up; unit) into
    `out` (rows, cols), receivers restricted to rows [i0, i1) x cols [j0, j1)
    given by `bounds`; occluders from the whole DEM."""
    rows, cols = z.shape
    n_delay = pend_s.shape[0]
    i0, i1, j0, j1 = bounds[0], bounds[1], bounds[2], bounds[3]
    horizontal = math.hypot(sun[0], sun[1])
    if sun[2] <= 0.0:
        for i in range(i0, i1):
            for j in range(j0, j1):
                out[i, j] = True
        return
    if horizontal < 1e-12:  # the Sun at the zenith: no terrain can hide it
        for i in range(i0, i1):
            for j in range(j0, j1):
                out[i, j] = not math.isfinite(z[i, j])
        return
    tan_e = sun[2] / horizontal
    hx = sun[0] / horizontal
    hy = sun[1] / horizontal
    # Canonical frame: the Sun toward increasing major index b and minor index a.
    swap = abs(hy) > abs(hx)
    if swap:  # major axis = rows (north), minor = columns (east)
        big, small = abs(hy), abs(hx)
        flip_major, flip_minor = hy < 0.0, hx < 0.0
        n_major, n_minor = rows, cols
        lo_major, hi_major, lo_minor, hi_minor = i0, i1, j0, j1
    else:
        big, small = abs(hx), abs(hy)
        flip_major, flip_minor = hx < 0.0, hy < 0.0
        n_major, n_minor = cols, rows
        lo_major, hi_major, lo_minor, hi_minor = j0, j1, i0, i1
    zc = _canonical(z, buffer, swap, flip_minor, flip_major)
    if flip_major:
        lo_major, hi_major = n_major - hi_major, n_major - lo_major
    if flip_minor:
        lo_minor, hi_minor = n_minor - hi_minor, n_minor - lo_minor
    m = small / big
    ds = cell_m / big  # along-ray metres per major step
    inv_2r = 0.5 / radius_m
    inv_r = 1.0 / radius_m
    half = 0.5 * cell_m
    # Half-cell steps closer than two major steps (2 ds = 4 half / big).
    n_near = math.ceil(2.0 * n_delay / big - 1e-9) - 1
    has_edge = math.isfinite(edge_m)
    quadrant = 2 * (hx < 0.0) + (hy < 0.0)
    no_occluder = -1.0 - tan_e  # margin of an empty horizon (below -45 degrees)
    edge_minor = n_minor - 0.5
    # Lines q = k + m b; every region cell lies between two consecutive ones.
    k_lo = math.floor(lo_minor - 0.5 - m * (hi_major - 1)) - 1
    k_hi = math.ceil(hi_minor + 0.5 - m * lo_major) + 1
    prev_lo, prev_hi = 1, 0  # the previous line's valid major range (empty)
    for k in range(k_lo, k_hi + 1):
        cur_lo, cur_hi = 1, 0
        # Where the line enters the extent from the Sun side (major coordinate).
        if m == 0.0:
            if k >= edge_minor or k < -0.5:
                prev_lo, prev_hi = cur_lo, cur_hi
                continue
            b_edge = n_major - 0.5
        else:
            b_edge = min(n_major - 0.5, (edge_minor - k) / m)
        b_start = math.ceil(b_edge) - 1  # the first sample strictly inside
        if b_start < lo_major:
            prev_lo, prev_hi = cur_lo, cur_hi
            continue
        # The entry point: the edge model's ground there, or the DEM's edge
        # value (held across the half-cell margin, as `Dem.elevation_at`).
        s_edge = b_edge * ds
        z_edge = _bilinear(zc, k + m * b_edge, b_edge)
        if has_edge and not (z_edge >= edge_m):  # also when z_edge is NaN
            z_edge = edge_m
        top = 0
        if math.isfinite(z_edge):
            hull_s[0] = s_edge
            hull_z[0] = z_edge - s_edge * s_edge * inv_2r
            top = 1
        cur_lo, cur_hi = b_start + 1, b_start  # empty until a sample is taken
        # Samples join the hull two major steps late: the near field (closer
        # than two steps) is tested per cell below, exactly as the reference.
        for slot in range(n_delay):
            pend_z[slot] = math.nan
        finger = 0
        for b in range(b_start, lo_major - 1, -1):
            q = k + m * b
            if q < -0.5:
                break
            cur_lo = b
            slot = b % n_delay  # holds the sample n_delay steps upstream
            new_s, new_z = pend_s[slot], pend_z[slot]
            if math.isfinite(new_z):
                while top >= 2:
                    d1 = hull_s[top - 2] - new_s
                    d2 = hull_s[top - 1] - new_s
                    if (hull_z[top - 2] - new_z) * d2 >= (hull_z[top - 1] - new_z) * d1:
                        top -= 1
                    else:
                        break
                hull_s[top] = new_s
                hull_z[top] = new_z
                top += 1
            s_p = b * ds
            zq = _bilinear(zc, q, float(b))
            margin = math.nan
            z_p = math.nan
            if math.isfinite(zq):
                z_p = zq - s_p * s_p * inv_2r
                margin = no_occluder
                if top >= 1:
                    # The tangent vertex: slopes from p along the upper hull are
                    # unimodal, so walk to the peak from the previous line of
                    # sight's vertex (it moves little from cell to cell).
                    lo = min(finger, top - 1)
                    while lo + 1 < top and (hull_z[lo] - z_p) * (hull_s[lo + 1] - s_p) <= (
                        hull_z[lo + 1] - z_p
                    ) * (hull_s[lo] - s_p):
                        lo += 1
                    while lo > 0 and (hull_z[lo] - z_p) * (hull_s[lo - 1] - s_p) < (
                        hull_z[lo - 1] - z_p
                    ) * (hull_s[lo] - s_p):
                        lo -= 1
                    finger = lo
                    slope = (hull_z[lo] - z_p) / (hull_s[lo] - s_p) + s_p * inv_r
                    margin = slope - tan_e
            pend_s[slot] = s_p
            pend_z[slot] = z_p
            cur_margin[b] = margin
            if b >= hi_major:
                continue
            # Cells between the previous line (q - 1) and this one (q); and,
            # when the next line is off the grid here, the cell above this one.
            for a in (math.ceil(q - 1.0), math.ceil(q)):
                if a < lo_minor or a >= hi_minor:
                    continue
                w = a - (q - 1.0)  # 0 on the previous line, 1 on this one
                if w >= 1.0:
                    if q + 1.0 < edge_minor:
                        continue  # the next line will take this cell
                    m_lo, m_hi, w = math.nan, margin, 1.0
                else:
                    m_lo = prev_margin[b] if prev_lo <= b <= prev_hi else math.nan
                    m_hi = margin
                aa = n_minor - 1 - a if flip_minor else a
                bb = n_major - 1 - b if flip_major else b
                ii = bb if swap else aa
                jj = aa if swap else bb
                own = zc[a, b]  # = z[ii, jj], read along the line
                if not math.isfinite(own):
                    out[ii, jj] = True
                    continue
                # The horizon margin interpolated across the two lines.
                if math.isfinite(m_lo) and math.isfinite(m_hi):
                    cell_margin = (1.0 - w) * m_lo + w * m_hi
                elif math.isfinite(m_hi):
                    cell_margin = m_hi
                else:
                    cell_margin = m_lo  # NaN too when both samples are nodata
                shadowed = cell_margin > 0.0
                # The near field exactly as the reference sees it: half-cell
                # steps along the ray from the cell centre, bilinear terrain.
                if not shadowed and near_bound[quadrant, ii, jj] > tan_e:
                    for n in range(1, n_near + 1):
                        fi = ii + 0.5 * n * hy
                        fj = jj + 0.5 * n * hx
                        if not (-0.5 <= fi < rows - 0.5 and -0.5 <= fj < cols - 0.5):
                            break
                        d = half * n
                        z_near = _bilinear(z, fi, fj)
                        if z_near - d * d * inv_2r > own + d * tan_e:
                            shadowed = True
                            break
                out[ii, jj] = shadowed
        prev_lo, prev_hi = cur_lo, cur_hi
        prev_margin, cur_margin = cur_margin, prev_margin


@numba.njit(cache=True, parallel=True)
def _sweep_all(
    z: NDArray[np.float64],
    cell_m: float,
    radius_m: float,
    suns: NDArray[np.float64],
    bounds: NDArray[np.int64],
    edge_m: float,
    out: NDArray[np.bool_],
    near_bound: NDArray[np.float32],
    n_delay: int,
) -> None:
    """`suns` (T, tiles, 3), `bounds` (tiles, 4), `out` (T, rows, cols)."""
    n_times, n_tiles = suns.shape[0], suns.shape[1]
    rows, cols = z.shape
    size = max(rows, cols) + 2
    for k in numba.prange(n_times):
        hull_s = np.empty(size, dtype=np.float64)
        hull_z = np.empty(size, dtype=np.float64)
        margin_a = np.full(size, np.nan)  # never read unset (ranges); NaN to be safe
        margin_b = np.full(size, np.nan)
        buffer = np.empty(rows * cols, dtype=np.float64)
        pend_s = np.empty(n_delay, dtype=np.float64)
        pend_z = np.empty(n_delay, dtype=np.float64)
        for t in range(n_tiles):
            _sweep_one(
                z,
                cell_m,
                radius_m,
                suns[k, t],
                bounds[t],
                edge_m,
                out[k],
                hull_s,
                hull_z,
                margin_a,
                margin_b,
                buffer,
                near_bound,
                pend_s,
                pend_z,
            )


def near_slope_bound(elevation_m: NDArray[np.float64], cell_m: float) -> NDArray[np.float32]:
    """For each quadrant toward the Sun (index 2 (x < 0) + (y < 0)), shape
    (4, rows, cols) float32 rounded up: a bound on the steepest slope from a cell
    centre to the terrain the near-field test samples. Per band of half-cell
    samples n in `_NEAR_BANDS`, (the highest corner over cell offsets
    0..ceil(n_last / 2) in that quadrant - own elevation) / (n_first cell / 2),
    the largest over the bands. The near field is skipped where the bound is at
    most tan(elevation). The DEM edge is held; NaN is ignored."""
    reach = _NEAR_REACH_CELLS
    rows, cols = elevation_m.shape
    padded = np.pad(elevation_m, reach, mode="edge")
    out = np.full((4, rows, cols), -np.inf, dtype=np.float32)
    for sx in (1, -1):  # 4 quadrants x (reach + 1)^2 vectorised shifts, not cells
        for sy in (1, -1):
            quadrant = 2 * (sx < 0) + (sy < 0)
            highest = np.full((rows, cols), -np.inf)
            bound = np.full((rows, cols), -np.inf)
            for n_first, n_last in _NEAR_BANDS:
                window = min(math.ceil(0.5 * n_last), reach)
                for di in range(window + 1):
                    for dj in range(window + 1):
                        shifted = padded[
                            reach + sy * di : reach + sy * di + rows,
                            reach + sx * dj : reach + sx * dj + cols,
                        ]
                        highest = np.fmax(highest, shifted)
                with np.errstate(invalid="ignore"):
                    slope = (highest - elevation_m) / (0.5 * n_first * cell_m)
                bound = np.fmax(bound, slope)
            rounded = bound.astype(np.float32)
            out[quadrant] = np.where(
                rounded < bound, np.nextafter(rounded, np.float32(np.inf)), rounded
            )
    return out


def sweep_shadows(
    dem: Dem,
    sun_tiles_enu: NDArray[np.float64],
    tile_bounds: NDArray[np.int64],
    edge: EdgeModel,
    body: Body,
) -> NDArray[np.bool_]:
    """Shadows (T, rows, cols) by the line sweep.

    `sun_tiles_enu` (T, tiles, 3) holds the unit Sun direction of each tile in
    its grid-aligned local frame (x along the grid's columns, y along its rows,
    z the tile's local vertical); `tile_bounds` (tiles, 4) the tiles' cell
    ranges (i0, i1, j0, j1), which must cover the grid once. For a single
    direction pass shape (T, 1, 3) and bounds [[0, rows, 0, cols]].
    """
    suns = np.ascontiguousarray(sun_tiles_enu, dtype=np.float64)
    bounds = np.ascontiguousarray(tile_bounds, dtype=np.int64)
    if suns.ndim != 3 or suns.shape[2] != 3 or bounds.shape != (suns.shape[1], 4):
        raise LightingError(
            f"sun_tiles_enu must have shape (T, tiles, 3) and tile_bounds (tiles, 4); got "
            f"{suns.shape} and {bounds.shape}"
        )
    rows, cols = dem.shape
    out = np.zeros((suns.shape[0], rows, cols), dtype=np.bool_)
    z = np.ascontiguousarray(dem.elevation_m)
    _sweep_all(
        z,
        dem.cell_size_m,
        body_radius_m(body),
        suns,
        bounds,
        edge.edge_elevation_m(dem),
        out,
        near_slope_bound(z, dem.cell_size_m),
        NEAR_STEPS,
    )
    return out


def _exit_distance_m(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    ux: NDArray[np.float64],
    uy: NDArray[np.float64],
    extent: tuple[float, float, float, float],
) -> NDArray[np.float64]:
    """Distance along the horizontal unit vector (ux, uy) from (x, y) inside the
    extent to its boundary."""
    xmin, xmax, ymin, ymax = extent
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(ux > 0, (xmax - x) / ux, np.where(ux < 0, (xmin - x) / ux, np.inf))
        ty = np.where(uy > 0, (ymax - y) / uy, np.where(uy < 0, (ymin - y) / uy, np.inf))
    return np.minimum(tx, ty)


def brute_force_shadows(
    dem: Dem, sun_enu_k: NDArray[np.float64], edge: EdgeModel, body: Body
) -> NDArray[np.bool_]:
    """The REFERENCE shadow map (rows, cols) for one time: from every cell centre
    march toward the Sun at half-cell steps to the DEM edge, with the elevation
    bilinear between cell centres (`Dem.elevation_at`), testing
    z_o - d^2 / (2 R) > z_p + d tan(e); then test the edge model's terrain at
    the exit point. Vectorised over cells (numpy over all still-lit cells per
    step); a cell drops out once its ray is above the highest terrain.

    `sun_enu_k` is one unit direction (3,) for every cell, or (rows, cols, 3)
    per cell (each cell's tile direction).
    """
    rows, cols = dem.shape
    sun = np.asarray(sun_enu_k, dtype=np.float64)
    if sun.shape == (3,):
        sun = np.broadcast_to(sun, (rows, cols, 3))
    if sun.shape != (rows, cols, 3):
        raise LightingError(f"sun_enu_k must have shape (3,) or {(rows, cols, 3)}; got {sun.shape}")
    radius = body_radius_m(body)
    xx, yy = dem.cell_centres_xy_m()
    z_p = dem.elevation_m
    horizontal = np.hypot(sun[..., 0], sun[..., 1])
    up = sun[..., 2] > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        tan_e = np.where(horizontal > 1e-12, sun[..., 2] / horizontal, np.inf)
        ux = np.where(horizontal > 1e-12, sun[..., 0] / horizontal, 0.0)
        uy = np.where(horizontal > 1e-12, sun[..., 1] / horizontal, 0.0)
    shadowed = ~up | dem.nodata
    edge_m = edge.edge_elevation_m(dem)
    top_m = float(np.nanmax(dem.elevation_m))
    if math.isfinite(edge_m):
        top_m = max(top_m, edge_m)
    d_exit = _exit_distance_m(xx, yy, ux, uy, dem.extent_xy_m)
    active = np.flatnonzero((~shadowed & np.isfinite(tan_e)).ravel())
    x_a, y_a = xx.ravel()[active], yy.ravel()[active]
    ux_a, uy_a = ux.ravel()[active], uy.ravel()[active]
    z_a, t_a, exit_a = z_p.ravel()[active], tan_e.ravel()[active], d_exit.ravel()[active]
    flat = shadowed.ravel()
    step = 0.5 * dem.cell_size_m
    n = 1
    while active.size:
        d = n * step
        inside = d < exit_a
        z_o = dem.elevation_at(x_a + d * ux_a, y_a + d * uy_a)
        with np.errstate(invalid="ignore"):
            hit = inside & (z_o - d * d / (2.0 * radius) > z_a + d * t_a)
        flat[active[hit]] = True
        keep = inside & ~hit & (z_a + d * t_a < top_m)
        if math.isfinite(edge_m):
            # Rays leaving the grid now (or rising above all terrain) meet the
            # edge model's ground at the exit point.
            leaving = ~hit & ~keep
            de = exit_a[leaving]
            edge_hit = edge_m - de * de / (2.0 * radius) > z_a[leaving] + de * t_a[leaving]
            flat[active[leaving][edge_hit]] = True
        active, x_a, y_a = active[keep], x_a[keep], y_a[keep]
        ux_a, uy_a, z_a, t_a, exit_a = ux_a[keep], uy_a[keep], z_a[keep], t_a[keep], exit_a[keep]
        n += 1
    return flat.reshape(rows, cols)
