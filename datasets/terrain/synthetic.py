"""Synthetic polar-desert terrain in the manner of Hyperion's Haughton Crater
site: gently sloping ground with impassable stream gullies at low density, a
rocky promontory to the north-west and sparse boulders (paper sections 2.9.1
and 3.5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import ScenarioError
from sunsync.datasets.terrain.dem import Dem, local_crs

# Spectral exponent of the relief: power ~ 1 / f^beta. Natural topography
# sits near beta = 2 (Brownian); above it the surface gets smoother at short
# scales. *Assumed* 2.6 with a roll-off below _RELIEF_MIN_WAVELENGTH_M, so the
# open ground stays gentle at any cell size.
_RELIEF_BETA = 2.6
_RELIEF_MIN_WAVELENGTH_M = 150.0

# Promontory roughness: a rougher field (beta 1.6, down to 40 m wavelength),
# standard deviation this fraction of the promontory height. *Assumed*.
_PROMONTORY_BETA = 1.6
_PROMONTORY_MIN_WAVELENGTH_M = 40.0
_PROMONTORY_ROUGHNESS = 0.12

# Gully plan form. Meander wavelength of 10-14 channel widths and amplitude
# of a few widths, after Leopold & Wolman (1960, "River meanders", GSA Bull.
# 71); lengths of 30-60 % of the map. Floor: the middle half of the width;
# walls: a half-cosine over the outer quarters. *Assumed*.
_MEANDER_WAVELENGTH_WIDTHS = (10.0, 14.0)
_MEANDER_AMPLITUDE_WIDTHS = (1.5, 3.0)
_GULLY_LENGTH_FRACTION = (0.3, 0.6)
_GULLY_HEADING_SPREAD_DEG = 25.0
_GULLY_FLOOR_FRACTION = 0.5
# The rover starts at the map origin: gullies keep this fraction of the map
# size clear around it (tried up to _GULLY_ATTEMPTS times each).
_GULLY_CLEAR_RADIUS_FRACTION = 0.1
_GULLY_ATTEMPTS = 200
# ... and lie on the map for at least this fraction of their length.
_GULLY_ON_MAP_FRACTION = 0.9

# Boulder diameters: a truncated power law N(>D) ~ D^-2 over the spec's
# range, many small rocks and few large ones. *Assumed* (cumulative rock
# size-frequency power laws of exponent 1.5-3 are typical of rocky plains).
_BOULDER_POWER = 2.0


@dataclass(frozen=True)
class SyntheticTerrainSpec:
    """Parameters of `synthetic_polar_terrain`. Lengths in metres, angles in
    degrees; `relief_m` is the peak-to-peak height of the fractal relief."""

    size_m: float = 5000.0
    cell_size_m: float = 25.0
    relief_m: float = 40.0
    regional_slope_deg: float = 1.0
    n_gullies: int = 3
    gully_depth_m: float = 6.0
    gully_width_m: float = 40.0
    promontory_xy_m: tuple[float, float] = (-1500.0, 1500.0)
    promontory_height_m: float = 35.0
    promontory_radius_m: float = 400.0
    boulder_density_per_km2: float = 200.0
    boulder_diameter_range_m: tuple[float, float] = (0.5, 2.5)

    def __post_init__(self) -> None:
        positive = {
            "size_m": self.size_m,
            "cell_size_m": self.cell_size_m,
            "gully_width_m": self.gully_width_m,
            "promontory_radius_m": self.promontory_radius_m,
        }
        non_negative = {
            "relief_m": self.relief_m,
            "gully_depth_m": self.gully_depth_m,
            "promontory_height_m": self.promontory_height_m,
            "boulder_density_per_km2": self.boulder_density_per_km2,
        }
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0.0):
                raise ScenarioError(f"SyntheticTerrainSpec.{name}={value!r} must be positive")
        for name, value in non_negative.items():
            if not (np.isfinite(value) and value >= 0.0):
                raise ScenarioError(f"SyntheticTerrainSpec.{name}={value!r} must be >= 0")
        if not 0.0 <= self.regional_slope_deg < 45.0:
            raise ScenarioError(
                f"SyntheticTerrainSpec.regional_slope_deg={self.regional_slope_deg!r} "
                f"must be in [0, 45)"
            )
        if self.n_gullies < 0:
            raise ScenarioError(f"SyntheticTerrainSpec.n_gullies={self.n_gullies!r} must be >= 0")
        if self.size_m < 3.0 * self.cell_size_m:
            raise ScenarioError(
                f"SyntheticTerrainSpec.size_m={self.size_m!r} must be at least three cells "
                f"(cell_size_m={self.cell_size_m!r})"
            )
        low, high = self.boulder_diameter_range_m
        if not (0.0 < low <= high and np.isfinite(high)):
            raise ScenarioError(
                f"SyntheticTerrainSpec.boulder_diameter_range_m={self.boulder_diameter_range_m!r} "
                f"must be (min, max) with 0 < min <= max"
            )


@dataclass(frozen=True, eq=False)
class SyntheticTerrain:
    """A synthetic DEM and the boulders on it (too small for its cells)."""

    dem: Dem
    boulders_xyd_m: NDArray[np.float64]  # (N, 3): x_m, y_m, diameter_m, in map


def _spectral_field(
    rng: np.random.Generator, n: int, cell_m: float, beta: float, min_wavelength_m: float
) -> NDArray[np.float64]:
    """Zero-mean, unit-std periodic 1/f^beta noise on an n x n grid (numpy FFT),
    with a Gaussian roll-off at min_wavelength_m and no power below 1/(n cell)."""
    white = rng.standard_normal((n, n))
    ky = np.fft.fftfreq(n, d=cell_m)[:, None]
    kx = np.fft.rfftfreq(n, d=cell_m)[None, :]
    k = np.hypot(kx, ky)
    k_min = 1.0 / (n * cell_m)
    amplitude = np.where(
        k > 0.0,
        np.maximum(k, k_min) ** (-beta / 2.0) * np.exp(-((k * min_wavelength_m) ** 2)),
        0.0,
    )
    field = np.fft.irfft2(np.fft.rfft2(white) * amplitude, s=(n, n))
    std = float(field.std())
    return field / std if std > 0.0 else field


def _gully_profile_cell_mean(
    distance_m: NDArray[np.float64], width_m: float, cell_m: float
) -> NDArray[np.float64]:
    """Depth fraction (0..1) of the gully cross-section averaged over one cell
    width across it: a flat floor of half the width, half-cosine walls. The
    cell average keeps a gully's volume when it is narrower than the cells."""
    half = 0.5 * width_m
    floor = _GULLY_FLOOR_FRACTION * half
    wall = half - floor

    def primitive(t: NDArray[np.float64]) -> NDArray[np.float64]:
        # Antiderivative of the (even) profile, odd in t.
        a = np.abs(t)
        inner = np.minimum(a, floor)
        s = np.clip(a - floor, 0.0, wall)
        walls = 0.5 * s + 0.5 * wall / np.pi * np.sin(np.pi * s / wall)
        return np.sign(t) * (inner + walls)

    h = 0.5 * cell_m
    return (primitive(distance_m + h) - primitive(distance_m - h)) / cell_m


def _gully_centreline(
    rng: np.random.Generator,
    spec: SyntheticTerrainSpec,
    downhill_rad: float,
    step_m: float,
) -> NDArray[np.float64]:
    """(M, 2) points along one meandering gully, kept clear of the origin and
    mostly on the map (the last attempt is taken if none qualifies)."""
    half_size = 0.5 * spec.size_m
    clear_m = _GULLY_CLEAR_RADIUS_FRACTION * spec.size_m
    points = np.empty((0, 2))
    for _ in range(_GULLY_ATTEMPTS):
        length = rng.uniform(*_GULLY_LENGTH_FRACTION) * spec.size_m
        heading = downhill_rad + np.deg2rad(rng.normal(0.0, _GULLY_HEADING_SPREAD_DEG))
        start = rng.uniform(-0.9 * half_size, 0.9 * half_size, size=2)
        wavelength = rng.uniform(*_MEANDER_WAVELENGTH_WIDTHS) * spec.gully_width_m
        amplitude = rng.uniform(*_MEANDER_AMPLITUDE_WIDTHS) * spec.gully_width_m
        phase, wander_phase = rng.uniform(0.0, 2.0 * np.pi, size=2)
        s = np.arange(0.0, length + step_m, step_m)
        # A meander plus a slow wander at three meander wavelengths.
        lateral = amplitude * np.sin(2.0 * np.pi * s / wavelength + phase) + (
            amplitude * np.sin(2.0 * np.pi * s / (3.0 * wavelength) + wander_phase)
        )
        along = np.array([np.sin(heading), np.cos(heading)])  # azimuth: x east, y north
        across = np.array([along[1], -along[0]])
        points = start + s[:, None] * along + lateral[:, None] * across
        clear = np.min(np.hypot(points[:, 0], points[:, 1])) > clear_m + spec.gully_width_m
        on_map = np.mean(np.all(np.abs(points) < half_size, axis=1)) >= _GULLY_ON_MAP_FRACTION
        if clear and on_map:
            return points
    return points


def synthetic_polar_terrain(
    spec: SyntheticTerrainSpec,
    rng: np.random.Generator,
    body: Body,
    origin_lat_deg: float,
    origin_lon_deg: float,
) -> SyntheticTerrain:
    """A seeded synthetic polar terrain centred on the map origin.

    The grid has an odd number n = 2 round(size / (2 cell)) + 1 of cells per
    side, so the map origin (0, 0) is the centre of the middle cell and the
    extent is n * cell_size_m. Each layer draws from its own child of `rng`
    (`rng.spawn`), so the same seed gives the same arrays bit for bit, and
    changing one layer's parameters (say n_gullies) leaves the others alone:

    1. spectral 1/f^beta relief (numpy FFT, periodic), scaled to `relief_m`
       peak to peak;
    2. a regional tilt of `regional_slope_deg` toward a random azimuth;
    3. `n_gullies` meandering gullies running roughly downhill, `gully_width_m`
       wide and `gully_depth_m` deep with steep walls, kept off the origin;
    4. a raised, rough promontory (cosine-squared dome plus rough noise);
    5. boulders: a Poisson number at `boulder_density_per_km2` over the extent,
       uniform positions, power-law diameters in the spec's range.

    Gully walls exceed 15 degrees only where the cells resolve them: Horn's
    slope spans two cells, so a gully of depth d shows at most
    atan(d / (2 cell)) (6.8 degrees for 6 m at 25 m cells); use cells of
    about a tenth of the gully width to see the walls as steep.
    """
    cell = float(spec.cell_size_m)
    n = 2 * round(spec.size_m / (2.0 * cell)) + 1
    half_n = n // 2
    coords = (np.arange(n, dtype=np.float64) - half_n) * cell
    x, y = np.meshgrid(coords, coords, indexing="xy")
    relief_rng, tilt_rng, gully_rng, promontory_rng, boulder_rng = rng.spawn(5)

    # 1. Fractal relief.
    relief = _spectral_field(relief_rng, n, cell, _RELIEF_BETA, _RELIEF_MIN_WAVELENGTH_M)
    span = float(relief.max() - relief.min())
    z = relief * (spec.relief_m / span) if span > 0.0 else relief
    z = z - z.mean()

    # 2. Regional tilt, down toward azimuth `downhill` (clockwise from north).
    downhill = float(tilt_rng.uniform(0.0, 2.0 * np.pi))
    z = z - np.tan(np.deg2rad(spec.regional_slope_deg)) * (
        x * np.sin(downhill) + y * np.cos(downhill)
    )

    # 3. Gullies, carved below the surface around them.
    if spec.n_gullies > 0 and spec.gully_depth_m > 0.0:
        step = 0.25 * min(cell, spec.gully_width_m)
        lines = [_gully_centreline(gully_rng, spec, downhill, step) for _ in range(spec.n_gullies)]
        tree = cKDTree(np.concatenate(lines))
        reach = 0.5 * spec.gully_width_m + cell
        distance, _ = tree.query(
            np.column_stack([x.ravel(), y.ravel()]), distance_upper_bound=reach
        )
        distance = np.where(np.isfinite(distance), distance, 2.0 * reach).reshape(n, n)
        z = z - spec.gully_depth_m * _gully_profile_cell_mean(distance, spec.gully_width_m, cell)

    # 4. Promontory.
    px, py = spec.promontory_xy_m
    r = np.hypot(x - px, y - py) / spec.promontory_radius_m
    dome = np.where(r < 1.0, np.cos(0.5 * np.pi * np.minimum(r, 1.0)) ** 2, 0.0)
    rough = _spectral_field(promontory_rng, n, cell, _PROMONTORY_BETA, _PROMONTORY_MIN_WAVELENGTH_M)
    z = z + spec.promontory_height_m * dome * (1.0 + _PROMONTORY_ROUGHNESS * rough)

    # 5. Boulders.
    extent_m = n * cell
    lo = -(half_n + 0.5) * cell
    count = int(boulder_rng.poisson(spec.boulder_density_per_km2 * (extent_m / 1000.0) ** 2))
    xy = boulder_rng.uniform(lo, lo + extent_m, size=(count, 2))
    d_min, d_max = spec.boulder_diameter_range_m
    u = boulder_rng.uniform(0.0, 1.0, size=count)
    a = _BOULDER_POWER
    diameters = (d_min**-a - u * (d_min**-a - d_max**-a)) ** (-1.0 / a)
    boulders = np.column_stack([xy, diameters]) if count else np.empty((0, 3))

    dem = Dem(
        elevation_m=z,
        cell_size_m=cell,
        origin_xy_m=(-half_n * cell, -half_n * cell),
        crs_wkt=local_crs(body, origin_lat_deg, origin_lon_deg).to_wkt(),
        nodata=np.zeros((n, n), dtype=np.bool_),
    )
    return SyntheticTerrain(dem=dem, boulders_xyd_m=boulders)
