"""The DEM raster type on the `map` frame's local grid, and that grid's CRS."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyproj
from numpy.typing import ArrayLike, NDArray
from pyproj.crs import GeographicCRS, ProjectedCRS
from pyproj.crs.datum import CustomDatum, CustomEllipsoid
from sunsync.datasets.bodies import BODY_CONSTANTS, Body
from sunsync.datasets.errors import DemError


def local_crs(body: Body, latitude_deg: float, longitude_deg: float) -> pyproj.CRS:
    """The `map` frame's horizontal CRS: azimuthal equidistant (AEQD) centred at
    (latitude_deg, longitude_deg), metres, x east, y true north at the centre.

    Earth is on the WGS84 ellipsoid; the Moon on a sphere of
    `BODY_CONSTANTS[Body.MOON].mean_radius_m` (IAU mean radius, 1737.4 km).
    """
    if not (np.isfinite(latitude_deg) and -90.0 <= latitude_deg <= 90.0):
        raise DemError(f"origin latitude_deg={latitude_deg!r} is not in [-90, 90]")
    if not (np.isfinite(longitude_deg) and -360.0 <= longitude_deg <= 360.0):
        raise DemError(f"origin longitude_deg={longitude_deg!r} is not in [-360, 360]")
    # PROJ's `aeqd` (EPSG method 1125, geodesic on the ellipsoid). pyproj's
    # AzimuthalEquidistantConversion is EPSG 9832 "Modified Azimuthal
    # Equidistant", a short-range approximation, so it is not used.
    conversion = pyproj.CRS.from_proj4(
        f"+proj=aeqd +lat_0={float(latitude_deg)!r} +lon_0={float(longitude_deg)!r} "
        "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
    ).coordinate_operation
    if body is Body.EARTH:
        geographic = GeographicCRS(name="WGS 84", datum="WGS84")
    elif body is Body.MOON:
        radius_m = BODY_CONSTANTS[Body.MOON].mean_radius_m
        geographic = GeographicCRS(
            name="Moon (sphere)",
            datum=CustomDatum(
                name="Moon mean sphere",
                ellipsoid=CustomEllipsoid(name="Moon mean sphere", radius=radius_m),
            ),
        )
    else:  # pragma: no cover - Body has two members today
        raise DemError(f"no local CRS for body {body!r}; supported: EARTH, MOON")
    return pyproj.CRS(
        ProjectedCRS(
            conversion=conversion,
            geodetic_crs=geographic,
            name=f"sunsync map AEQD {body.value} {latitude_deg:.8f} {longitude_deg:.8f}",
        ).to_wkt()
    )


def _xy(x_m: ArrayLike, y_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    x, y = np.broadcast_arrays(np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64))
    return x, y


@dataclass(frozen=True, eq=False)
class Dem:
    """A digital elevation model on the `map` frame's local grid.

    Grid convention (every subsystem relies on it):

    - The grid is the local AEQD CRS `crs_wkt` (see `local_crs`) centred at the
      scenario origin: x east, y true north, so grid north is true north there.
      The map origin (0, 0) is the CRS centre.
    - `elevation_m[i, j]` is the cell whose centre is at
      x = origin_xy_m[0] + j * cell_size_m, y = origin_xy_m[1] + i * cell_size_m.
      **Row 0 is the south edge**; rows increase northward (the ROS
      OccupancyGrid convention) and columns increase eastward. GeoTIFFs
      (north-up, row 0 north) are flipped on load and on export.
    - Elevations are metres above whatever vertical datum the source used; the
      grid is planar (body curvature is handled by the lighting code).

    `nodata` is True where there is no elevation; `elevation_m` is NaN exactly
    there. On construction the arrays are copied (float64 and bool), made
    read-only, `nodata` becomes the union of the given mask and the NaN
    elevations, and elevation is set to NaN under it.
    """

    elevation_m: NDArray[np.float64]
    cell_size_m: float
    origin_xy_m: tuple[float, float]
    crs_wkt: str
    nodata: NDArray[np.bool_]

    def __post_init__(self) -> None:
        elevation = np.array(self.elevation_m, dtype=np.float64, copy=True)
        nodata = np.array(self.nodata, dtype=np.bool_, copy=True)
        if elevation.ndim != 2 or elevation.size == 0:
            raise DemError(
                f"Dem elevation_m must be a non-empty 2-D array (rows, cols); got shape "
                f"{elevation.shape}"
            )
        if nodata.shape != elevation.shape:
            raise DemError(
                f"Dem nodata has shape {nodata.shape} but elevation_m has shape "
                f"{elevation.shape}; they must match"
            )
        cell = float(self.cell_size_m)
        if not (np.isfinite(cell) and cell > 0.0):
            raise DemError(f"Dem cell_size_m={self.cell_size_m!r} must be a positive finite number")
        if len(self.origin_xy_m) != 2 or not np.all(np.isfinite(self.origin_xy_m)):
            raise DemError(f"Dem origin_xy_m={self.origin_xy_m!r} must be two finite metres (x, y)")
        if not isinstance(self.crs_wkt, str) or not self.crs_wkt.strip():
            raise DemError("Dem crs_wkt is empty; pass local_crs(...).to_wkt()")
        nodata |= ~np.isfinite(elevation)
        if nodata.all():
            raise DemError(f"Dem of shape {elevation.shape} is all nodata; nothing to use")
        elevation[nodata] = np.nan
        elevation.setflags(write=False)
        nodata.setflags(write=False)
        object.__setattr__(self, "elevation_m", elevation)
        object.__setattr__(self, "nodata", nodata)
        object.__setattr__(self, "cell_size_m", cell)
        object.__setattr__(
            self, "origin_xy_m", (float(self.origin_xy_m[0]), float(self.origin_xy_m[1]))
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        rows, cols = self.elevation_m.shape
        return int(rows), int(cols)

    @property
    def extent_xy_m(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the cell *edges*, in map metres."""
        rows, cols = self.shape
        half = 0.5 * self.cell_size_m
        x0, y0 = self.origin_xy_m
        return (
            x0 - half,
            x0 + (cols - 1) * self.cell_size_m + half,
            y0 - half,
            y0 + (rows - 1) * self.cell_size_m + half,
        )

    def cell_centres_xy_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(x, y) meshgrids of cell centres, each of shape (rows, cols)."""
        rows, cols = self.shape
        x = self.origin_xy_m[0] + np.arange(cols, dtype=np.float64) * self.cell_size_m
        y = self.origin_xy_m[1] + np.arange(rows, dtype=np.float64) * self.cell_size_m
        xx, yy = np.meshgrid(x, y, indexing="xy")
        return xx, yy

    def cell_of(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """(i, j) of the cell containing each point (nearest cell centre).

        Indices are not clipped: a point outside the grid gets an index
        outside [0, rows) x [0, cols); mask with `contains` first. Non-finite
        coordinates raise ValueError.
        """
        x, y = _xy(x_m, y_m)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ValueError("Dem.cell_of: coordinates must be finite (got NaN or inf)")
        j = np.floor((x - self.origin_xy_m[0]) / self.cell_size_m + 0.5).astype(np.intp)
        i = np.floor((y - self.origin_xy_m[1]) / self.cell_size_m + 0.5).astype(np.intp)
        return i, j

    def contains(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.bool_]:
        """True where the point lies inside the grid's extent (cell edges,
        half-open [min, max)), nodata or not. NaN coordinates are outside."""
        x, y = _xy(x_m, y_m)
        xmin, xmax, ymin, ymax = self.extent_xy_m
        with np.errstate(invalid="ignore"):
            inside = (x >= xmin) & (x < xmax) & (y >= ymin) & (y < ymax)
        return np.asarray(inside, dtype=np.bool_)

    def elevation_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        """Bilinear elevation between cell centres, vectorised.

        NaN outside the extent (`contains` False) and where a corner with
        non-zero weight is nodata. In the half-cell margin between the outer
        cell centres and the extent's edge the coordinate is clamped to the
        outer centres (the edge value is held).
        """
        x, y = _xy(x_m, y_m)
        fj = (x - self.origin_xy_m[0]) / self.cell_size_m
        fi = (y - self.origin_xy_m[1]) / self.cell_size_m
        return bilinear_at_indices(self.elevation_m, fi, fj)


def bilinear_at_indices(
    grid: NDArray[np.float64], fi: ArrayLike, fj: ArrayLike
) -> NDArray[np.float64]:
    """Bilinear interpolation of `grid` at fractional (row, column) indices,
    cell centres at integers, vectorised.

    NaN where the point is outside the cells (index < -0.5 or >= n - 0.5, or
    NaN) and where a corner with non-zero weight is NaN. Within half a cell of
    the outer edge the index is clamped to the outer centres.
    """
    fi_a, fj_a = _xy(fi, fj)
    rows, cols = grid.shape
    with np.errstate(invalid="ignore"):
        inside = (fi_a >= -0.5) & (fi_a < rows - 0.5) & (fj_a >= -0.5) & (fj_a < cols - 0.5)
    ci = np.clip(np.where(inside, fi_a, 0.0), 0.0, rows - 1.0)
    cj = np.clip(np.where(inside, fj_a, 0.0), 0.0, cols - 1.0)
    i0 = np.minimum(np.floor(ci).astype(np.intp), max(rows - 2, 0))
    j0 = np.minimum(np.floor(cj).astype(np.intp), max(cols - 2, 0))
    i1 = np.minimum(i0 + 1, rows - 1)
    j1 = np.minimum(j0 + 1, cols - 1)
    ti = ci - i0
    tj = cj - j0
    total = np.zeros(ci.shape, dtype=np.float64)
    for ii, jj, w in (
        (i0, j0, (1.0 - ti) * (1.0 - tj)),
        (i0, j1, (1.0 - ti) * tj),
        (i1, j0, ti * (1.0 - tj)),
        (i1, j1, ti * tj),
    ):
        # A corner with zero weight must not poison the sum with its NaN.
        total += np.where(w > 0.0, w * grid[ii, jj], 0.0)
    return np.where(inside, total, np.nan)


def crop(dem: Dem, size_m: float, centre_xy_m: tuple[float, float] = (0.0, 0.0)) -> Dem:
    """The square of side `size_m` centred on `centre_xy_m` (default the map origin):
    the cells whose centres lie within +/- size_m / 2 of it in x and in y.

    Raises DemError if the square misses the DEM or holds only nodata.
    """
    half = 0.5 * float(size_m)
    if not (np.isfinite(half) and half > 0.0):
        raise DemError(f"crop size_m={size_m!r} must be a positive finite number")
    rows, cols = dem.shape
    x0 = dem.origin_xy_m[0] - centre_xy_m[0]
    y0 = dem.origin_xy_m[1] - centre_xy_m[1]
    c = dem.cell_size_m
    # Centre k is at origin + k c; keep -half <= centre <= half (1e-9 cell of slack).
    j0 = max(int(np.ceil((-half - x0) / c - 1e-9)), 0)
    j1 = min(int(np.floor((half - x0) / c + 1e-9)), cols - 1)
    i0 = max(int(np.ceil((-half - y0) / c - 1e-9)), 0)
    i1 = min(int(np.floor((half - y0) / c + 1e-9)), rows - 1)
    if j1 < j0 or i1 < i0:
        raise DemError(
            f"crop of {size_m} m around {centre_xy_m} m misses the DEM (extent "
            f"{dem.extent_xy_m}); check the scenario origin"
        )
    window = (slice(i0, i1 + 1), slice(j0, j1 + 1))
    if dem.nodata[window].all():
        raise DemError(f"crop of {size_m} m around {centre_xy_m} m holds only nodata")
    return Dem(
        elevation_m=dem.elevation_m[window],
        cell_size_m=c,
        origin_xy_m=(dem.origin_xy_m[0] + j0 * c, dem.origin_xy_m[1] + i0 * c),
        crs_wkt=dem.crs_wkt,
        nodata=dem.nodata[window],
    )
