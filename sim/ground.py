"""Rover-scale ground: a scenario DEM window refined to ~0.15 m cells with seeded
fractal detail.

The coarse DEM (25 m cells at Devon, section 3.5) carries the landscape; the
detail is fractional Brownian motion (fBm): a sum of octaves of lattice value
noise, octave k with wavelength `longest_wavelength_m / 2^k` and amplitude
proportional to wavelength^H (Hurst exponent H). The noise is a pure function
of (x, y, seed): each lattice node's value is a hash of its integer map
coordinates and the seed, so any window of the world refines to the same
heights, and tiles cut from neighbouring windows abut exactly.

Default amplitude, *assumed* for "compacted fine soil" on slightly sloped ground
(section 3.1.1): 6 cm standard deviation overall, dominated by its 16 m and 8 m
octaves (gentle swells), with about 1 cm of relief left at wavelengths under a
metre (wheel-scale bumps). Rocks are separate bodies (`sim.rocks`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.terrain import Dem
from sunsync.datasets.terrain.dem import bilinear_at_indices

FloatArray = NDArray[np.float64]

_MASK64 = np.uint64(0xFFFFFFFFFFFFFFFF)


@dataclass(frozen=True)
class GroundDetail:
    """fBm detail parameters (see the module docstring for the defaults)."""

    sigma_m: float = 0.06  # standard deviation of the summed detail (assumed)
    hurst: float = 0.8  # amplitude ~ wavelength^H; 0.8 is typical of natural soil surfaces
    longest_wavelength_m: float = 16.0
    octaves: int = 7  # 16 m down to 0.25 m, just above two 0.15 m cells


def _hash_unit(i: NDArray[np.int64], j: NDArray[np.int64], salt: int) -> FloatArray:
    """Uniform values in [-1, 1) from integer lattice coordinates and a salt
    (SplitMix64 finaliser, wrapping uint64 arithmetic)."""
    with np.errstate(over="ignore"):
        z = (
            i.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
            + j.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
            + np.uint64(salt & 0xFFFFFFFFFFFFFFFF)
        ) & _MASK64
        z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _MASK64
        z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _MASK64
        z = z ^ (z >> np.uint64(31))
    return np.asarray((z >> np.uint64(11)).astype(np.float64) / 2.0**52 - 1.0)


def value_noise(x_m: FloatArray, y_m: FloatArray, wavelength_m: float, salt: int) -> FloatArray:
    """Lattice value noise with smoothstep interpolation; lattice spacing
    `wavelength_m`; values in [-1, 1]; a pure function of position and salt."""
    u = np.asarray(x_m) / wavelength_m
    v = np.asarray(y_m) / wavelength_m
    i0 = np.floor(u).astype(np.int64)
    j0 = np.floor(v).astype(np.int64)
    fu = u - i0
    fv = v - j0
    su = fu * fu * (3.0 - 2.0 * fu)
    sv = fv * fv * (3.0 - 2.0 * fv)
    a = _hash_unit(i0, j0, salt)
    b = _hash_unit(i0 + 1, j0, salt)
    c = _hash_unit(i0, j0 + 1, salt)
    d = _hash_unit(i0 + 1, j0 + 1, salt)
    return np.asarray(a + (b - a) * su + (c - a) * sv + (a - b - c + d) * su * sv)


def fbm_m(x_m: FloatArray, y_m: FloatArray, seed: int, detail: GroundDetail) -> FloatArray:
    """fBm height detail (m) at map points, zero mean, standard deviation about
    `detail.sigma_m`."""
    wavelengths = detail.longest_wavelength_m / 2.0 ** np.arange(detail.octaves)
    weights = wavelengths**detail.hurst
    # Smoothstep value noise on [-1, 1] has a standard deviation of about 0.36 per octave.
    scale = detail.sigma_m / (0.36 * np.sqrt(np.sum(weights**2)))
    total = np.zeros(np.broadcast(np.asarray(x_m), np.asarray(y_m)).shape)
    for k, (wl, w) in enumerate(zip(wavelengths, weights, strict=True)):  # a few octaves
        total += w * value_noise(x_m, y_m, float(wl), seed * 1_000_003 + k)
    return np.asarray(total * scale)


def refine_ground(
    dem: Dem,
    origin_xy_m: tuple[float, float],
    shape: tuple[int, int],
    cell_size_m: float,
    seed: int,
    detail: GroundDetail | None = None,
) -> Dem:
    """The ground on a fine grid: `shape` (rows, cols) cells of `cell_size_m`,
    cell (0, 0) centred at `origin_xy_m` (row 0 south, as `Dem`), heights
    bilinear from the coarse `dem` plus seeded fBm detail. Points outside the
    coarse DEM hold its edge value (the world does not end at the DEM)."""
    detail = GroundDetail() if detail is None else detail
    rows, cols = shape
    x = origin_xy_m[0] + np.arange(cols) * cell_size_m
    y = origin_xy_m[1] + np.arange(rows) * cell_size_m
    xx, yy = np.meshgrid(x, y, indexing="xy")
    fi = (yy - dem.origin_xy_m[1]) / dem.cell_size_m
    fj = (xx - dem.origin_xy_m[0]) / dem.cell_size_m
    r, c = dem.shape
    coarse = bilinear_at_indices(
        dem.elevation_m, np.clip(fi, 0.0, r - 1.0), np.clip(fj, 0.0, c - 1.0)
    )
    coarse = np.where(np.isfinite(coarse), coarse, np.nanmean(dem.elevation_m))
    return Dem(
        elevation_m=coarse + fbm_m(xx, yy, seed, detail),
        cell_size_m=cell_size_m,
        origin_xy_m=origin_xy_m,
        crs_wkt=dem.crs_wkt,
        nodata=np.zeros(shape, dtype=np.bool_),
    )
