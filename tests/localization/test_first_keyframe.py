"""The fuser's first keyframe when no fix lies within `gnss_association_s` of it: its
position comes from the dGPS track, which is the antenna's, so the antenna's lever arm
must come off (left on, the first live pose of session 13's 24-hour physics bag,
replayed, sat 1.63 m high: devon-2001's antenna height)."""

import numpy as np
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, Odometry
from sunsync.datasets.scenarios import load_scenario
from sunsync.localization.online import OnlineFuser
from sunsync.localization.sensor_set import Extrinsic

from sunsync.sim_drive import GNSS_ANTENNA_M

T0 = 995_500_000_000_000_000
SIGMA_M = 0.02  # dGPS 1-sigma


def test_an_unanchored_first_keyframe_sits_at_the_base_not_the_antenna() -> None:
    site = load_scenario("devon-2001").site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    fuser = OnlineFuser(enu_frame=frame, extrinsics={"gnss": Extrinsic(GNSS_ANTENNA_M)})
    var = SIGMA_M**2
    lat, lon, alt = (float(np.ravel(v)[0]) for v in frame.to_geodetic(np.array(GNSS_ANTENNA_M)))
    fuser.add(GnssFix(T0, "gnss", lat, lon, alt, (var, 0, 0, 0, var, 0, 0, 0, var)))
    cov = tuple(np.diag([1e-4] * 6).ravel())
    first = None
    for k in range(1, 6):  # standing at the ENU origin; odometry 0.2 s after the fix on
        t_ns = T0 + k * 200_000_000
        z3 = (0.0, 0.0, 0.0)
        fuser.add(Odometry(t_ns, "odom", "base_link", z3, (1.0, 0, 0, 0), z3, z3, cov, cov))
        est = fuser.update()
        first = first or est
    assert first is not None and first.keyframes == 1
    # base_link stands at the origin; the fix is 1.6 m above it. Within 4 sigma of the fix
    assert np.linalg.norm(first.position_m) < 4 * SIGMA_M
