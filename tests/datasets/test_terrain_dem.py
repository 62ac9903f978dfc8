"""The Dem type: grid convention, lookup, bilinear sampling, validation, and
the local CRS."""

from __future__ import annotations

import numpy as np
import pyproj
import pytest
from sunsync.datasets.bodies import BODY_CONSTANTS, Body
from sunsync.datasets.errors import DemError
from sunsync.datasets.terrain import Dem, crop, horn_gradient, local_crs

HAUGHTON = (75.38, -89.68)  # Haughton crater, Devon Island (approximate)


def _dem(z: np.ndarray, cell: float = 2.0, origin: tuple[float, float] = (-10.0, 4.0)) -> Dem:
    return Dem(
        elevation_m=z,
        cell_size_m=cell,
        origin_xy_m=origin,
        crs_wkt=local_crs(Body.EARTH, *HAUGHTON).to_wkt(),
        nodata=np.isnan(z),
    )


def test_bilinear_is_exact_on_a_plane() -> None:
    rng = np.random.default_rng(7)
    a, b, c = 0.37, -1.25, 812.0
    dem = _dem(np.zeros((9, 12)))
    xx, yy = dem.cell_centres_xy_m()
    dem = _dem(a * xx + b * yy + c)
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    half = 0.5 * dem.cell_size_m
    # Random points between the outer cell centres (where bilinear is defined).
    x = rng.uniform(xmin + half, xmax - half, 500)
    y = rng.uniform(ymin + half, ymax - half, 500)
    # 1e-9 m: float64 round-off on values ~1e3.
    np.testing.assert_allclose(dem.elevation_at(x, y), a * x + b * y + c, rtol=0, atol=1e-9)
    # At the cell centres it returns the cells.
    np.testing.assert_allclose(dem.elevation_at(xx, yy), dem.elevation_m, rtol=0, atol=1e-9)


def test_elevation_at_outside_nodata_and_margin() -> None:
    z = np.arange(20.0).reshape(4, 5)
    z[2, 3] = np.nan
    dem = _dem(z)
    x0, y0 = dem.origin_xy_m
    assert np.isnan(dem.elevation_at(x0 - 5.0, y0))  # west of the extent
    assert np.isnan(dem.elevation_at(np.nan, y0))
    # Next to the nodata cell: any interpolation touching it is NaN ...
    assert np.isnan(dem.elevation_at(x0 + 2.5 * 2.0, y0 + 1.5 * 2.0))
    # ... but its neighbour's own centre is still its value (zero weight on the NaN).
    assert dem.elevation_at(x0 + 2 * 2.0, y0 + 2 * 2.0) == z[2, 2]
    # In the half-cell margin the edge value is held.
    assert dem.elevation_at(x0 - 0.9, y0 - 0.9) == z[0, 0]
    assert dem.nodata[2, 3] and dem.nodata.sum() == 1


def test_cell_of_and_centres_round_trip() -> None:
    rng = np.random.default_rng(11)
    dem = _dem(rng.normal(size=(6, 9)), cell=2.5, origin=(-12.5, -7.5))
    xx, yy = dem.cell_centres_xy_m()
    i, j = dem.cell_of(xx, yy)
    rows, cols = np.indices(dem.shape)
    np.testing.assert_array_equal(i, rows)
    np.testing.assert_array_equal(j, cols)
    assert i.dtype == np.intp
    # Any point within a cell (inside its edges) maps to that cell.
    dx, dy = rng.uniform(-1.24, 1.24, size=(2, *dem.shape))
    i2, j2 = dem.cell_of(xx + dx, yy + dy)
    np.testing.assert_array_equal(i2, rows)
    np.testing.assert_array_equal(j2, cols)
    assert dem.contains(xx + dx, yy + dy).all()
    # Row index increases north: a point further north has a larger i.
    assert dem.cell_of(0.0, 5.0)[0] > dem.cell_of(0.0, -5.0)[0]
    with pytest.raises(ValueError, match="finite"):
        dem.cell_of(np.nan, 0.0)


def test_extent_and_contains() -> None:
    dem = _dem(np.zeros((3, 4)), cell=10.0, origin=(100.0, -20.0))
    assert dem.shape == (3, 4)
    assert dem.extent_xy_m == (95.0, 135.0, -25.0, 5.0)
    inside = dem.contains([95.0, 134.99, 135.0, 100.0, np.nan], [-25.0, 4.99, 0.0, 5.0, 0.0])
    np.testing.assert_array_equal(inside, [True, True, False, False, False])


def test_row0_is_south_orientation() -> None:
    # A DEM rising to the north: elevation = its own y coordinate.
    dem = _dem(np.zeros((5, 6)))
    _, yy = dem.cell_centres_xy_m()
    rising = _dem(yy.copy())
    assert rising.elevation_m[-1, 0] > rising.elevation_m[0, 0]  # last row is north
    _, dzdy = horn_gradient(rising.elevation_m, rising.cell_size_m)
    np.testing.assert_allclose(dzdy[1:-1, 1:-1], 1.0, atol=1e-12)
    assert rising.elevation_at(0.0, 8.0) > rising.elevation_at(0.0, 6.0)


def test_validation_and_immutability() -> None:
    crs = local_crs(Body.EARTH, *HAUGHTON).to_wkt()
    z = np.ones((3, 3))
    with pytest.raises(DemError, match="all nodata"):
        Dem(np.full((3, 3), np.nan), 1.0, (0.0, 0.0), crs, np.ones((3, 3), bool))
    with pytest.raises(DemError, match="shape"):
        Dem(z, 1.0, (0.0, 0.0), crs, np.zeros((2, 3), bool))
    with pytest.raises(DemError, match="cell_size_m"):
        Dem(z, 0.0, (0.0, 0.0), crs, np.zeros((3, 3), bool))
    with pytest.raises(DemError, match="2-D"):
        Dem(np.ones(3), 1.0, (0.0, 0.0), crs, np.zeros(3, bool))
    mask = np.zeros((3, 3), bool)
    mask[0, 0] = True
    dem = Dem(z, 1.0, (0.0, 0.0), crs, mask)
    assert np.isnan(dem.elevation_m[0, 0])  # NaN under the mask
    assert z[0, 0] == 1.0  # the caller's array was copied, not changed
    with pytest.raises(ValueError):
        dem.elevation_m[1, 1] = 5.0  # read-only


@pytest.mark.parametrize("body", list(Body))
def test_local_crs_is_aeqd_centred_at_the_origin(body: Body) -> None:
    lat, lon = HAUGHTON
    crs = local_crs(body, lat, lon)
    assert crs.is_projected
    assert crs.coordinate_operation.method_name.lower().startswith("azimuthal equidistant")
    to_local = pyproj.Transformer.from_crs(crs.geodetic_crs, crs, always_xy=True)
    x, y = to_local.transform(lon, lat)
    assert abs(x) < 1e-6 and abs(y) < 1e-6  # the origin is (0, 0), 1 um
    # 1 km due north is +y, x = 0: grid north is true north at the origin.
    geod = crs.get_geod()
    assert geod is not None
    lon_n, lat_n, _ = geod.fwd(lon, lat, 0.0, 1000.0)
    xn, yn = to_local.transform(lon_n, lat_n)
    assert abs(xn) < 1e-6 and abs(yn - 1000.0) < 1e-6  # AEQD: distances from the centre are true
    if body is Body.MOON:
        assert crs.ellipsoid.semi_major_metre == BODY_CONSTANTS[Body.MOON].mean_radius_m
        assert crs.ellipsoid.semi_minor_metre == BODY_CONSTANTS[Body.MOON].mean_radius_m
    else:
        assert crs.ellipsoid.semi_major_metre == 6378137.0  # WGS84


def test_local_crs_rejects_bad_latitude() -> None:
    with pytest.raises(DemError, match="latitude"):
        local_crs(Body.EARTH, 91.0, 0.0)


def test_crop_around_the_origin() -> None:
    rng = np.random.default_rng(5)
    dem = _dem(rng.normal(size=(40, 30)), cell=10.0, origin=(-150.0, -220.0))
    cropped = crop(dem, 100.0)
    assert cropped.shape == (11, 11)  # centres -50, -40, ..., 50 in x and y
    assert cropped.origin_xy_m == (-50.0, -50.0)
    xx, yy = cropped.cell_centres_xy_m()
    # The same values at the same map coordinates.
    np.testing.assert_array_equal(cropped.elevation_m, dem.elevation_at(xx, yy))
    assert cropped.crs_wkt == dem.crs_wkt
    with pytest.raises(DemError, match="misses the DEM"):
        crop(_dem(np.zeros((3, 3)), cell=1.0, origin=(100.0, 100.0)), 10.0)
