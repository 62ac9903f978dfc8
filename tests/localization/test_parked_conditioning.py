"""A parked rover's 2 mm odometry steps after a keyframe whose position is known only
to metres must not break the online fuser. Replaying session 14's 24-hour bag from
inside a parked stretch, where the odometry was 0.2-0.6 s off the 1 Hz fixes (beyond
`gnss_association_s`), left the first keyframe with its 10 m start prior alone; the
next keyframe's parked odometry (2 mm) made iSAM2's Cholesky throw
IndeterminantLinearSystem. The online fuser factorizes by QR (`localization.online`);
batch fusion's marginals fall back to QR when Cholesky fails (`localization.marginals`)."""

import gtsam
import numpy as np
import pytest
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, Odometry, Tilt
from sunsync.datasets.scenarios import load_scenario
from sunsync.localization.graph import X
from sunsync.localization.marginals import marginals_at
from sunsync.localization.online import OnlineFuser
from sunsync.localization.sensor_set import Extrinsic, SensorSet, fuse
from sunsync.localization.wheel_odometry import twist_covariances

from sunsync.sim_drive import GNSS_ANTENNA_M

T0 = 995_500_000_000_000_000
SIGMA_M = 0.02  # dGPS 1-sigma
ODOMETRY_PHASE_NS = 400_000_000  # odometry and tilt 0.4 s after each fix
PARKED_S = 200  # keyframes at 0.4 s, 90.4 s and 180.4 s


def _frame() -> EnuFrame:
    site = load_scenario("devon-2001").site
    return EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)


def _parked_records(frame: EnuFrame) -> list[list[object]]:
    """Per second: a fix and a heading on the second, tilt and wheel odometry 0.4 s
    later; base_link stands at the ENU origin."""
    # the slip model's covariance at rest: what the simulator's wheel odometry reports
    geometry = load_scenario("devon-2001").rover.geometry
    cov = tuple(float(v) for v in twist_covariances([0.0], geometry)[0].ravel())
    lat, lon, alt = (float(np.ravel(v)[0]) for v in frame.to_geodetic(np.array(GNSS_ANTENNA_M)))
    var = SIGMA_M**2
    z3 = (0.0, 0.0, 0.0)
    out: list[list[object]] = []
    for s in range(PARKED_S):
        t_ns = T0 + s * 1_000_000_000
        t_odo = t_ns + ODOMETRY_PHASE_NS
        out.append(
            [
                GnssFix(t_ns, "gnss", lat, lon, alt, (var, 0, 0, 0, var, 0, 0, 0, var)),
                GnssHeading(t_ns, "gnss", 0.0, 0.0, 1e-4, 1e-4),
                Tilt(t_odo, "tilt", 0.0, 0.0, 1e-6),
                Odometry(t_odo, "odom", "base_link", z3, (1.0, 0, 0, 0), z3, z3, (0.0,) * 36, cov),
            ]
        )
    return out


@pytest.mark.parametrize("lag_s", [None, 120.0])
def test_parked_odometry_after_an_unanchored_first_keyframe(lag_s: float | None) -> None:
    frame = _frame()
    fuser = OnlineFuser(
        enu_frame=frame, extrinsics={"gnss": Extrinsic(GNSS_ANTENNA_M)}, lag_s=lag_s
    )
    est = None
    for second in _parked_records(frame):
        for record in second:
            fuser.add(record)  # type: ignore[arg-type]
        est = fuser.update()
    assert est is not None and est.keyframes >= 3
    # base_link stands at the ENU origin: within 4 sigma of the fixes
    assert np.linalg.norm(est.position_m) < 4 * SIGMA_M


def test_batch_fusion_of_the_parked_stretch_has_covariances() -> None:
    frame = _frame()
    records = [r for second in _parked_records(frame) for r in second]
    sensors = SensorSet(
        odometry=[r for r in records if isinstance(r, Odometry)],
        gnss=[r for r in records if isinstance(r, GnssFix)],
        heading=[r for r in records if isinstance(r, GnssHeading)],
        tilt=[r for r in records if isinstance(r, Tilt)],
        extrinsics={"gnss": Extrinsic(GNSS_ANTENNA_M)},
        enu_frame=frame,
    )
    fused = fuse(sensors)
    assert len(fused.t_ns) >= 3
    assert np.all(np.isfinite(fused.position_sigma_m))
    # the rover never moves: every keyframe within 1 mm of the first
    assert np.max(np.abs(fused.position_m)) < 1e-3


def test_marginals_by_qr_equal_a_dense_reference() -> None:
    """Three parked steps (2 mm) after a pose known to 10 m: Cholesky throws, and the
    QR fallback's covariances equal the dense least-squares ones, inv(R) inv(R)^T of
    the whitened Jacobian's QR."""
    start = gtsam.Pose3(gtsam.Rot3(), np.array([352.3, -818.9, 11.3]))
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    prior = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.5, 0.5, 3.0, 10.0, 10.0, 10.0]))
    graph.add(gtsam.PriorFactorPose3(X(0), start, prior))
    values.insert(X(0), start)
    step = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.2, 0.2, 0.2, 0.047, 0.047, 0.002]))
    for k in range(1, 4):
        delta = gtsam.Pose3(gtsam.Rot3.Yaw(0.01), np.zeros(3))
        graph.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), delta, step))
        values.insert(X(k), values.atPose3(X(k - 1)).compose(delta))
    with pytest.raises(RuntimeError, match="Indeterminate"):
        gtsam.Marginals(graph, values)  # the case the fallback is for
    ordering = gtsam.Ordering()
    for k in range(4):
        ordering.push_back(X(k))
    a, _ = graph.linearize(values).jacobian(ordering)
    r_inv = np.linalg.inv(np.linalg.qr(a)[1])
    dense = r_inv @ r_inv.T
    got = marginals_at(graph, values)
    for k in range(4):
        block = dense[6 * k : 6 * k + 6, 6 * k : 6 * k + 6]
        # 1e-6 m^2 (and rad^2) of variances near 100 m^2: round-off, not a model change
        np.testing.assert_allclose(got.marginalCovariance(X(k)), block, rtol=0, atol=1e-6)
