"""sunsync.datasets.sunlight against references it did not write:

- Earth: NREL's SPA as implemented by pvlib;
- Moon orientation: the SPICE-computed fixtures that lunarsky ships;
- Moon Sun direction: an independent SPICE (spiceypy) computation from the
  same kernels (the implementation uses skyfield's planetary-constants frames).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from numpy.typing import NDArray
from sunsync.datasets.bodies import BODY_CONSTANTS, Body
from sunsync.datasets.errors import EphemerisError
from sunsync.datasets.sunlight import (
    Ephemeris,
    Irradiance,
    Site,
    SunPosition,
    clear_sky_irradiance,
    sun_direction_enu,
    top_of_atmosphere_flux_w_m2,
)
from sunsync.datasets.sunlight.ephemeris import (
    _leapseconds_kernel_path,
    _lunar_kernel_paths,
    _skyfield_de421_path,
)

ARCSECOND_DEG = 1.0 / 3600.0
AU_KM = 149_597_870.7  # IAU 2012 Resolution B2

# Haughton Crater, Devon Island (the Hyperion 2001 field site).
HAUGHTON = Site(Body.EARTH, latitude_deg=75.36, longitude_deg=-89.68)
LUNAR_SOUTH_POLE = Site(Body.MOON, latitude_deg=-89.9, longitude_deg=0.0)
SHACKLETON_RIM = Site(Body.MOON, latitude_deg=-89.67, longitude_deg=129.2)


def stamps_ns(times: pd.DatetimeIndex) -> NDArray[np.int64]:
    return np.asarray(times.as_unit("ns").asi8, dtype=np.int64)


def wrap_deg(angle_deg: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle difference folded into [-180, 180)."""
    return np.asarray((angle_deg + 180.0) % 360.0 - 180.0, dtype=np.float64)


@pytest.fixture(scope="module")
def ephemeris() -> Ephemeris:
    return Ephemeris()


# --- 1. Earth against pvlib's SPA ---------------------------------------------


def test_earth_matches_pvlib_spa_at_haughton(ephemeris: Ephemeris) -> None:
    import pvlib

    times = pd.date_range("2001-07-19", "2001-07-20", freq="10min", tz="UTC", inclusive="left")
    ours = ephemeris.sun_position(HAUGHTON, stamps_ns(times))
    # TT - UT1 on 2001-07-19: 32.184 s + (TAI - UTC = 32 s) - (UT1 - UTC = -0.026 s,
    # IERS Bulletin B) = 64.21 s.
    spa = pvlib.solarposition.spa_python(
        times, HAUGHTON.latitude_deg, HAUGHTON.longitude_deg, altitude=0.0, delta_t=64.21
    )
    elevation_deg = np.degrees(ours.elevation_rad)
    azimuth_deg = np.degrees(ours.azimuth_rad)
    # SPA claims +/-0.0003 deg (Reda & Andreas 2008); 0.01 deg (36") is the brief's
    # bound and still 30x tighter than a 1-minute timing error at this latitude.
    # Measured here: 0.4" in elevation, 0.8" in azimuth.
    np.testing.assert_array_less(
        np.abs(elevation_deg - spa["elevation"].to_numpy()), 0.01
    )  # geometric, not apparent_elevation
    np.testing.assert_array_less(np.abs(wrap_deg(azimuth_deg - spa["azimuth"].to_numpy())), 0.01)
    # Midnight Sun at 75 N in July: the Sun circles between ~6 and ~35 deg
    # (90 - 75.36 +/- declination 20.7 deg).
    assert 4.0 <= elevation_deg.min() <= 8.0
    assert 33.0 <= elevation_deg.max() <= 37.0
    assert np.all(ours.distance_au > 1.0) and np.all(ours.distance_au < 1.02)  # near aphelion


def test_vectorised_call_equals_one_time_at_a_time(ephemeris: Ephemeris) -> None:
    rng = np.random.default_rng(20010719)
    start = np.datetime64("2001-07-01T00:00:00", "ns").astype(np.int64)
    t_ns = start + rng.integers(0, 30 * 86_400 * 10**9, size=6, dtype=np.int64)
    for site in (HAUGHTON, SHACKLETON_RIM):
        together = ephemeris.sun_position(site, t_ns)
        for i, t in enumerate(t_ns):
            alone = ephemeris.sun_position(site, np.array([t], dtype=np.int64))
            # Same equations, one time vs many: only float round-off (1e-9 rad
            # is 0.2 mas).
            assert alone.elevation_rad.shape == (1,)
            assert abs(alone.elevation_rad[0] - together.elevation_rad[i]) < 1e-9
            assert abs(alone.azimuth_rad[0] - together.azimuth_rad[i]) < 1e-9
            assert abs(alone.distance_au[0] - together.distance_au[i]) < 1e-12


@pytest.mark.parametrize(
    "iso", ["2001-07-19T12:34:56.789", "2016-12-31T23:59:59", "2017-01-01T00:00:00"]
)
def test_unix_ns_maps_to_the_utc_calendar(ephemeris: Ephemeris, iso: str) -> None:
    # Either side of the 2016-12-31 leap second; the obvious reference is
    # skyfield's own calendar-date constructor.
    t_ns = np.array([np.datetime64(iso, "ns").astype(np.int64)])
    ours = ephemeris._time(t_ns)
    stamp = pd.Timestamp(iso)
    second = stamp.second + stamp.microsecond / 1e6
    timescale = ephemeris._loaded().timescale
    reference = timescale.utc(stamp.year, stamp.month, stamp.day, stamp.hour, stamp.minute, second)
    assert abs(ours.tt[0] - reference.tt) * 86_400.0 < 1e-6  # 1 us


def test_kernels_load_lazily_and_once() -> None:
    ephemeris = Ephemeris()
    assert ephemeris._kernels is None  # nothing read at construction
    t_ns = np.array([np.datetime64("2001-07-19T18:00", "ns").astype(np.int64)])
    ephemeris.sun_position(HAUGHTON, t_ns)
    loaded = ephemeris._kernels
    assert loaded is not None
    ephemeris.sun_position(LUNAR_SOUTH_POLE, t_ns)
    assert ephemeris._kernels is loaded


def test_sun_direction_enu_axes() -> None:
    position = SunPosition(
        azimuth_rad=np.array([0.0, np.pi / 2, np.pi, 1.0]),
        elevation_rad=np.array([0.0, 0.0, 0.0, np.pi / 2]),
        distance_au=np.ones(4),
    )
    enu = sun_direction_enu(position)
    expected = np.array([[0, 1, 0], [1, 0, 0], [0, -1, 0], [0, 0, 1]], dtype=float)
    np.testing.assert_allclose(enu, expected, atol=1e-15)
    rng = np.random.default_rng(7)
    random = SunPosition(
        azimuth_rad=rng.uniform(0, 2 * np.pi, 50),
        elevation_rad=rng.uniform(-np.pi / 2, np.pi / 2, 50),
        distance_au=np.ones(50),
    )
    vectors = sun_direction_enu(random)
    np.testing.assert_allclose(np.linalg.norm(vectors, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.arcsin(vectors[:, 2]), random.elevation_rad, atol=1e-12)


# --- 2. Moon orientation against lunarsky's SPICE fixtures ---------------------


def lunarsky_fixtures() -> Path:
    spec = importlib.util.find_spec("lunarsky")
    assert spec is not None and spec.submodule_search_locations
    path = Path(next(iter(spec.submodule_search_locations))) / "tests" / "data"
    path = path / "spice_fixtures.npz"
    if not path.is_file():
        pytest.skip(f"{path} is absent from this lunarsky install")
    return path


def rotation_angle_arcsec(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle of the rotation a @ b.T, from its antisymmetric part (accurate
    for small angles, unlike arccos of the trace)."""
    d = np.einsum("nij,nkj->nik", a, b)
    axis = np.stack([d[:, 2, 1] - d[:, 1, 2], d[:, 0, 2] - d[:, 2, 0], d[:, 1, 0] - d[:, 0, 1]])
    return np.asarray(np.degrees(np.arcsin(np.linalg.norm(axis, axis=0) / 2.0)) * 3600.0)


def test_j2000_to_moon_me_matches_spice_fixtures(ephemeris: Ephemeris) -> None:
    # The fixtures are pxform('J2000', 'MOON_ME', et) from SPICE with the same
    # DE421 lunar kernels, at 11 epochs 1970-2040 (how lunarsky's
    # test_j2000_to_moon_me uses them).
    fixtures = np.load(lunarsky_fixtures())
    ets = fixtures["ets"]
    expected = fixtures["j2000_to_me"]
    ours = ephemeris._j2000_to_moon_me(ets)
    assert ours.shape == expected.shape == (len(ets), 3, 3)
    # Both evaluate the same Chebyshev angles; skyfield's single float64 TDB
    # Julian date resolves ~40 us, through which the Moon turns 2.7e-6 rad/s x
    # 4e-5 s = 2e-5 arcsec. 1e-3 arcsec (5 nrad, 9 mm on the lunar surface)
    # leaves room for round-off; a wrong PA->ME angle (~100") or a frame
    # mix-up fails by orders of magnitude. Measured here: < 1e-5 arcsec.
    assert rotation_angle_arcsec(ours, expected).max() < 1e-3
    np.testing.assert_allclose(ours, expected, rtol=0, atol=1e-9)


# --- 3. Moon Sun direction against an independent SPICE computation -----------


@pytest.fixture(scope="module")
def spice() -> Iterator[object]:
    spiceypy = pytest.importorskip("spiceypy")
    kernels = [_skyfield_de421_path(), *_lunar_kernel_paths(), _leapseconds_kernel_path()]
    for kernel in kernels:
        spiceypy.furnsh(str(kernel))
    yield spiceypy
    for kernel in kernels:
        spiceypy.unload(str(kernel))


def spice_sun_az_el_km(
    spiceypy: object, site: Site, times: pd.DatetimeIndex
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Slow, obvious reference: one SPICE call per time, the site a fixed
    point in MOON_ME on the BODY_CONSTANTS sphere, light time and stellar
    aberration corrected, then projected on the site's local east/north/up."""
    sp = spiceypy
    radius_km = BODY_CONSTANTS[Body.MOON].mean_radius_m / 1000.0 + site.elevation_m / 1000.0
    lat, lon = np.radians(site.latitude_deg), np.radians(site.longitude_deg)
    up = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    east = np.array([-np.sin(lon), np.cos(lon), 0.0])
    north = np.cross(up, east)
    az, el, dist = [], [], []
    for stamp in times:
        et = sp.str2et(stamp.strftime("%Y-%m-%d %H:%M:%S UTC"))  # type: ignore[attr-defined]
        state, _ = sp.spkcpo(  # type: ignore[attr-defined]
            "SUN", et, "MOON_ME", "OBSERVER", "LT+S", radius_km * up, "MOON", "MOON_ME"
        )
        vector = np.asarray(state[:3])
        distance = float(np.linalg.norm(vector))
        unit = vector / distance
        el.append(np.arcsin(unit @ up))
        az.append(np.arctan2(unit @ east, unit @ north) % (2 * np.pi))
        dist.append(distance)
    return np.array(az), np.array(el), np.array(dist)


@pytest.mark.parametrize("site", [LUNAR_SOUTH_POLE, SHACKLETON_RIM], ids=["pole", "shackleton"])
def test_moon_sun_matches_spice(ephemeris: Ephemeris, spice: object, site: Site) -> None:
    times = pd.date_range("2024-03-01", periods=30 * 24, freq="1h", tz="UTC")
    ours = ephemeris.sun_position(site, stamps_ns(times))
    az, el, dist_km = spice_sun_az_el_km(spice, site, times)
    # 0.01 deg: the brief's bound; the Sun's disc is 0.27 deg across. Both
    # libraries read the same kernels, so they should agree far better
    # (measured: < 1e-4 arcsec).
    np.testing.assert_array_less(np.abs(np.degrees(ours.elevation_rad - el)), 0.01)
    away_from_zenith = np.abs(el) < np.radians(80.0)  # azimuth is ill-defined at the zenith
    assert away_from_zenith.all()  # at the pole the Sun stays near the horizon
    np.testing.assert_array_less(
        np.abs(wrap_deg(np.degrees(ours.azimuth_rad - az))[away_from_zenith]), 0.01
    )
    # Distance: 1 km of 1.5e8 km, far above round-off, far below a wrong body.
    np.testing.assert_array_less(np.abs(ours.distance_au * AU_KM - dist_km), 1.0)
    # Polar light: the Sun grazes the horizon (within ~1.6 deg, the lunar
    # obliquity to the ecliptic plus the pole offset) and goes all round the sky.
    assert np.abs(np.degrees(ours.elevation_rad)).max() < 2.5
    assert np.ptp(np.degrees(ours.azimuth_rad)) > 300.0


# --- 4. Flux --------------------------------------------------------------------


def test_top_of_atmosphere_inverse_square(ephemeris: Ephemeris) -> None:
    assert top_of_atmosphere_flux_w_m2(1.0) == pytest.approx(1361.0, abs=1e-12)
    assert top_of_atmosphere_flux_w_m2(1.0, solar_constant_w_m2=1367.0) == pytest.approx(1367.0)
    rng = np.random.default_rng(1361)
    d = rng.uniform(0.3, 5.0, 100)
    np.testing.assert_allclose(top_of_atmosphere_flux_w_m2(d) * d**2, 1361.0, rtol=1e-14)
    # Perihelion/aphelion over a year from the ephemeris: (1.01671 / 0.98329)^2
    # = 1.0691 (Astronomical Almanac, e = 0.0167); 0.002 covers the site's
    # offset from the geocentre (4e-5 AU) and hourly sampling.
    times = pd.date_range("2024-01-01", "2025-01-01", freq="1h", tz="UTC", inclusive="left")
    distance = ephemeris.sun_position(HAUGHTON, stamps_ns(times)).distance_au
    flux = top_of_atmosphere_flux_w_m2(distance)
    assert flux.max() / flux.min() == pytest.approx(1.0691, abs=0.002)
    assert times[int(np.argmin(distance))].month == 1  # perihelion in early January
    assert times[int(np.argmax(distance))].month == 7


def haughton_day(ephemeris: Ephemeris, day: str) -> tuple[NDArray[np.int64], SunPosition]:
    times = pd.date_range(day, periods=24 * 6, freq="10min", tz="UTC")
    t_ns = stamps_ns(times)
    return t_ns, ephemeris.sun_position(HAUGHTON, t_ns)


def test_earth_clear_sky_plausible_in_july(ephemeris: Ephemeris) -> None:
    t_ns, position = haughton_day(ephemeris, "2001-07-19")
    sky = clear_sky_irradiance(HAUGHTON, t_ns, position)
    noon = int(np.argmax(position.elevation_rad))  # ~18:00 UTC at 89.68 W
    # Clear sky, Sun at 35 deg, dry Arctic air: a few hundred to ~900 W/m^2
    # (Ineichen 2006 reports clear-sky DNI of 800-950 at air mass ~1.7).
    assert 500.0 <= sky.direct_normal_w_m2[noon] <= 1000.0
    assert 0.0 < sky.diffuse_horizontal_w_m2[noon] < sky.direct_normal_w_m2[noon]
    assert np.all(sky.direct_normal_w_m2 < top_of_atmosphere_flux_w_m2(position.distance_au))
    # More haze, less beam.
    hazy = clear_sky_irradiance(HAUGHTON, t_ns, position, linke_turbidity=6.0)
    clear = clear_sky_irradiance(HAUGHTON, t_ns, position, linke_turbidity=2.0)
    assert np.all(hazy.direct_normal_w_m2 < clear.direct_normal_w_m2)


def test_earth_clear_sky_zero_in_polar_night(ephemeris: Ephemeris) -> None:
    t_ns, position = haughton_day(ephemeris, "2001-12-21")
    assert np.all(position.elevation_rad < 0.0)  # 75 N at the winter solstice
    sky = clear_sky_irradiance(HAUGHTON, t_ns, position)
    np.testing.assert_array_equal(sky.direct_normal_w_m2, 0.0)
    np.testing.assert_array_equal(sky.diffuse_horizontal_w_m2, 0.0)


def test_moon_flux_is_airless(ephemeris: Ephemeris) -> None:
    times = pd.date_range("2024-03-01", periods=30 * 24, freq="1h", tz="UTC")
    t_ns = stamps_ns(times)
    position = ephemeris.sun_position(SHACKLETON_RIM, t_ns)
    up = position.elevation_rad > 0.0
    assert up.any() and (~up).any()  # the rim sees day and night this month
    sky = clear_sky_irradiance(SHACKLETON_RIM, t_ns, position)
    toa = top_of_atmosphere_flux_w_m2(position.distance_au)
    np.testing.assert_array_equal(sky.direct_normal_w_m2[up], toa[up])
    np.testing.assert_array_equal(sky.direct_normal_w_m2[~up], 0.0)
    np.testing.assert_array_equal(sky.diffuse_horizontal_w_m2, 0.0)


@pytest.mark.parametrize("site", [HAUGHTON, SHACKLETON_RIM], ids=["earth", "moon"])
def test_scale_multiplies_both_components(ephemeris: Ephemeris, site: Site) -> None:
    # A day when both sites see the Sun (all day on the rim, part of it at Haughton).
    times = pd.date_range("2024-03-08", periods=48, freq="30min", tz="UTC")
    t_ns = stamps_ns(times)
    position = ephemeris.sun_position(site, t_ns)
    base = clear_sky_irradiance(site, t_ns, position)
    scaled = clear_sky_irradiance(site, t_ns, position, scale=1.25)
    assert isinstance(scaled, Irradiance)
    assert base.direct_normal_w_m2.max() > 0.0
    np.testing.assert_allclose(scaled.direct_normal_w_m2, 1.25 * base.direct_normal_w_m2)
    np.testing.assert_allclose(scaled.diffuse_horizontal_w_m2, 1.25 * base.diffuse_horizontal_w_m2)


# --- 5. Bad input ---------------------------------------------------------------


def test_unknown_body_raises(ephemeris: Ephemeris) -> None:
    mars = Site("mars", 18.4, 77.5)  # type: ignore[arg-type]
    t_ns = np.array([0], dtype=np.int64)
    with pytest.raises(EphemerisError, match="mars"):
        ephemeris.sun_position(mars, t_ns)
    position = SunPosition(np.zeros(1), np.ones(1), np.ones(1))
    with pytest.raises(EphemerisError, match="mars"):
        clear_sky_irradiance(mars, t_ns, position)


@pytest.mark.parametrize("site", [HAUGHTON, LUNAR_SOUTH_POLE], ids=["earth", "moon"])
@pytest.mark.parametrize("when", ["1700-01-01", "2200-06-01"])
def test_time_outside_de421_raises(ephemeris: Ephemeris, site: Site, when: str) -> None:
    t_ns = np.array(
        [
            np.datetime64("2001-07-19", "ns").astype(np.int64),
            np.datetime64(when, "ns").astype(np.int64),
        ]
    )
    with pytest.raises(EphemerisError, match=r"de421\.bsp.*1899") as info:
        ephemeris.sun_position(site, t_ns)
    assert when[:4] in str(info.value)  # names the offending time


def test_time_outside_lunar_orientation_raises(ephemeris: Ephemeris) -> None:
    # 2052 is inside de421 (to 2053) but past the lunar PCK (to 2050).
    t_ns = np.array([np.datetime64("2052-01-01", "ns").astype(np.int64)])
    ephemeris.sun_position(HAUGHTON, t_ns)  # fine on Earth
    with pytest.raises(EphemerisError, match=r"moon_pa_de421_1900-2050\.bpc.*2050"):
        ephemeris.sun_position(LUNAR_SOUTH_POLE, t_ns)


def test_bad_latitude_and_time_type_raise(ephemeris: Ephemeris) -> None:
    with pytest.raises(EphemerisError, match="latitude_deg=95"):
        ephemeris.sun_position(Site(Body.EARTH, 95.0, 0.0), np.array([0], dtype=np.int64))
    with pytest.raises(EphemerisError, match="integer nanoseconds"):
        ephemeris.sun_position(HAUGHTON, np.array([1.5e18]))
    with pytest.raises(EphemerisError, match="shape"):
        clear_sky_irradiance(
            HAUGHTON, np.zeros(3, dtype=np.int64), SunPosition(np.zeros(2), np.ones(2), np.ones(2))
        )
