"""ENU conversion: round trips everywhere including at the pole, and metric sanity."""

import numpy as np
import pytest
from sunsync.datasets.bodies import Body
from sunsync.datasets.geodesy import EnuFrame


@pytest.mark.parametrize("lat", [75.36, 89.99, -89.9, 0.0])
@pytest.mark.parametrize("body", [Body.EARTH, Body.MOON])
def test_round_trip_within_a_millimetre(lat: float, body: Body) -> None:
    frame = EnuFrame(body, lat, -89.68, 200.0)
    rng = np.random.default_rng(11)
    enu = rng.uniform(-3000, 3000, (200, 3)) * np.array([1, 1, 0.02])
    back = frame.to_enu(*frame.to_geodetic(enu))
    np.testing.assert_allclose(back, enu, atol=1e-3)  # 1 mm: far below dGPS noise (section 3.1.1)


def test_north_is_north_and_a_degree_of_latitude_is_111_km() -> None:
    frame = EnuFrame(Body.EARTH, 75.36, -89.68, 0.0)
    e, n, u = frame.to_enu(np.array([75.37]), np.array([-89.68]), np.array([0.0]))[0]
    # 0.01 deg of latitude at 75 N on WGS84 is 1116 m (meridian arc); to 1 m
    assert n == pytest.approx(1116.0, abs=1.0)
    assert abs(e) < 1e-6
    assert u < 0  # the Earth curves away: about 0.1 m over 1.1 km
