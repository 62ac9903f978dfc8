"""Procedural surface albedo for the camera renderer: seeded multi-scale value noise
(fBm) evaluated at the 3-D hit point in map coordinates, so that both cameras of the
pair, and every frame, see the same texture on the same patch of ground (what stereo
matching needs), and rock faces are textured whatever their orientation.

The octaves span the pixel footprint of the stereo pair at its working range (about
7 mm at 4 m for 640 x 480 and 60 deg) up to metres, so that SGBM finds structure at
every range and the ground shows the mottling of compacted soil and gravel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Octave wavelengths (m) and weights: fine grit to metre-scale patches (*assumed*).
DEFAULT_WAVELENGTHS_M = (0.015, 0.035, 0.08, 0.2, 0.6, 2.0)
DEFAULT_WEIGHTS = (0.8, 1.0, 1.0, 0.8, 0.6, 0.5)


@njit(cache=True, fastmath=True)
def _lattice(perm: NDArray[np.int64], lattice: FloatArray, i: int, j: int, k: int) -> float:
    """The value at lattice point (i, j, k): lattice[perm[perm[i] + j] + k] (indices mod
    256), lattice = perm / 255 (a float table: no int-to-float conversion per corner)."""
    return lattice[(perm[(perm[i & 255] + j) & 255] + k) & 255]


@njit(cache=True, fastmath=True)
def _smooth(t: float) -> float:
    return t * t * (3.0 - 2.0 * t)


@njit(cache=True, fastmath=True)
def fbm_at(
    x_m: float,
    y_m: float,
    z_m: float,
    perm: NDArray[np.int64],
    lattice: FloatArray,
    inv_wavelength: FloatArray,
    weight: FloatArray,
    footprint_m: float,
) -> float:
    """Weighted mean of trilinear value-noise octaves at one point, stretched to [0, 1]
    (a sum of octaves clusters around 0.5, spread ~0.13 for six: it is scaled by 1/0.26
    so that the albedo uses its whole range).

    Octaves finer than the pixel's `footprint_m` would alias (and differ between the two
    views), so an octave fades out from two footprints per wavelength down to one and is
    skipped below; 0 keeps every octave. Compiled with fastmath (reassociation, no
    NaN/inf inputs: hit points are finite): 1.4x faster, equal to strict evaluation to
    ~1e-12."""
    acc = 0.0
    total = 0.0
    for o in range(inv_wavelength.shape[0]):
        fade = min(max(1.0 / (inv_wavelength[o] * footprint_m + 1e-12) - 1.0, 0.0), 1.0)
        if fade == 0.0:
            continue
        # each octave shifted by an irrational offset so lattices do not line up
        x = x_m * inv_wavelength[o] + 17.31 * o
        y = y_m * inv_wavelength[o] + 41.77 * o
        z = z_m * inv_wavelength[o] + 73.13 * o
        i0, j0, k0 = int(np.floor(x)), int(np.floor(y)), int(np.floor(z))
        fx, fy, fz = _smooth(x - i0), _smooth(y - j0), _smooth(z - k0)
        c00 = (
            _lattice(perm, lattice, i0, j0, k0) * (1 - fx)
            + _lattice(perm, lattice, i0 + 1, j0, k0) * fx
        )
        c10 = (
            _lattice(perm, lattice, i0, j0 + 1, k0) * (1 - fx)
            + _lattice(perm, lattice, i0 + 1, j0 + 1, k0) * fx
        )
        c01 = (
            _lattice(perm, lattice, i0, j0, k0 + 1) * (1 - fx)
            + _lattice(perm, lattice, i0 + 1, j0, k0 + 1) * fx
        )
        c11 = (
            _lattice(perm, lattice, i0, j0 + 1, k0 + 1) * (1 - fx)
            + _lattice(perm, lattice, i0 + 1, j0 + 1, k0 + 1) * fx
        )
        c0 = c00 * (1 - fy) + c10 * fy
        c1 = c01 * (1 - fy) + c11 * fy
        acc += fade * weight[o] * (c0 * (1 - fz) + c1 * fz)
        total += fade * weight[o]
    if total == 0.0:  # every octave below the footprint: the mean albedo
        return 0.5
    return min(max(0.5 + (acc / total - 0.5) / 0.26, 0.0), 1.0)


@njit(cache=True)
def _fbm(
    points_m: FloatArray,
    perm: NDArray[np.int64],
    lattice: FloatArray,
    inv_wavelength: FloatArray,
    weight: FloatArray,
) -> FloatArray:
    out = np.empty(points_m.shape[0])
    for p in range(points_m.shape[0]):
        out[p] = fbm_at(
            points_m[p, 0],
            points_m[p, 1],
            points_m[p, 2],
            perm,
            lattice,
            inv_wavelength,
            weight,
            0.0,
        )
    return out


@dataclass(frozen=True, eq=False)
class ProceduralTexture:
    """Seeded fBm albedo. `albedo` maps points to [low, high] reflectance."""

    perm: NDArray[np.int64]
    wavelengths_m: tuple[float, ...] = DEFAULT_WAVELENGTHS_M
    weights: tuple[float, ...] = DEFAULT_WEIGHTS
    low: float = 0.25
    high: float = 0.75
    inv_wavelength: FloatArray = field(init=False, repr=False)
    weight: FloatArray = field(init=False, repr=False)
    lattice: FloatArray = field(init=False, repr=False)  # perm / 255, the lattice values

    def __post_init__(self) -> None:
        inv = 1.0 / np.asarray(self.wavelengths_m, dtype=np.float64)
        object.__setattr__(self, "inv_wavelength", inv)
        object.__setattr__(self, "lattice", np.asarray(self.perm, dtype=np.float64) / 255.0)
        object.__setattr__(self, "weight", np.asarray(self.weights, dtype=np.float64))

    @classmethod
    def seeded(cls, rng: np.random.Generator) -> ProceduralTexture:
        return cls(rng.permutation(256).astype(np.int64))

    def noise(self, points_m: FloatArray) -> FloatArray:
        """fBm in [0, 1] at points (..., 3)."""
        pts = np.asarray(points_m, dtype=np.float64)
        flat = np.ascontiguousarray(pts.reshape(-1, 3))
        out = _fbm(flat, self.perm, self.lattice, self.inv_wavelength, self.weight)
        return out.reshape(pts.shape[:-1])

    def albedo(self, points_m: FloatArray) -> FloatArray:
        return self.low + (self.high - self.low) * self.noise(points_m)
