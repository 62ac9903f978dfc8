"""A parked rover's 2 mm odometry steps after a keyframe whose position is known only
to metres must not break the online fuser. Replaying session 13's 24-hour bag from
inside a parked stretch, where the odometry was 0.2-0.6 s off the 1 Hz fixes (beyond
`gnss_association_s`), left the first keyframe with its 10 m start prior alone; the
next keyframe's parked odometry (2 mm) made iSAM2's Cholesky throw
IndeterminantLinearSystem. The fuser factorizes by QR (`localization.online`)."""

import numpy as np
import pytest
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, Odometry, Tilt
from sunsync.datasets.scenarios import load_scenario
from sunsync.localization.online import OnlineFuser
from sunsync.localization.sensor_set import Extrinsic
from sunsync.localization.wheel_odometry import twist_covariances

from sunsync.sim_drive import GNSS_ANTENNA_M

T0 = 995_500_000_000_000_000
SIGMA_M = 0.02  # dGPS 1-sigma
ODOMETRY_PHASE_NS = 400_000_000  # odometry and tilt 0.4 s after each fix
PARKED_S = 200  # keyframes at 0.4 s, 90.4 s and 180.4 s


@pytest.mark.parametrize("lag_s", [None, 120.0])
def test_parked_odometry_after_an_unanchored_first_keyframe(lag_s: float | None) -> None:
    scenario = load_scenario("devon-2001")
    site = scenario.site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    fuser = OnlineFuser(
        enu_frame=frame, extrinsics={"gnss": Extrinsic(GNSS_ANTENNA_M)}, lag_s=lag_s
    )
    # the slip model's covariance at rest: what the simulator's wheel odometry reports
    cov = tuple(float(v) for v in twist_covariances([0.0], scenario.rover.geometry)[0].ravel())
    lat, lon, alt = (float(np.ravel(v)[0]) for v in frame.to_geodetic(np.array(GNSS_ANTENNA_M)))
    var = SIGMA_M**2
    z3 = (0.0, 0.0, 0.0)
    est = None
    for s in range(PARKED_S):
        t_ns = T0 + s * 1_000_000_000
        fuser.add(GnssFix(t_ns, "gnss", lat, lon, alt, (var, 0, 0, 0, var, 0, 0, 0, var)))
        fuser.add(GnssHeading(t_ns, "gnss", 0.0, 0.0, 1e-4, 1e-4))
        t_odo = t_ns + ODOMETRY_PHASE_NS
        fuser.add(Tilt(t_odo, "tilt", 0.0, 0.0, 1e-6))
        fuser.add(
            Odometry(t_odo, "odom", "base_link", z3, (1.0, 0, 0, 0), z3, z3, (0.0,) * 36, cov)
        )
        est = fuser.update()
    assert est is not None and est.keyframes >= 3
    # base_link stands at the ENU origin: within 4 sigma of the fixes
    assert np.linalg.norm(est.position_m) < 4 * SIGMA_M
