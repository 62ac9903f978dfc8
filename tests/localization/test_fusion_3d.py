"""3-D fusion of wheel odometry, dGPS with a 60 s drop-out, dual-antenna heading and
tilt on a synthetic drive over rolling terrain (loc_synthetic), batch and online."""

import numpy as np
import pytest
from loc_synthetic import FRAME, drive
from scipy.spatial.transform import Rotation
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import FusionError
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, ImuSample, Odometry
from sunsync.localization.fusion import FusionConfig
from sunsync.localization.graph import KeyframeGraph
from sunsync.localization.metrics import associate
from sunsync.localization.online import OnlineFuser
from sunsync.localization.sensor_set import Extrinsic, SensorSet, fuse
from sunsync.localization.streams import Streams

DROPOUT_S = (100.0, 160.0)


@pytest.fixture(scope="module")
def run():  # type: ignore[no-untyped-def]
    return drive(3, duration_s=240.0, dropouts_s=(DROPOUT_S,))


def _errors(fused, d):  # type: ignore[no-untyped-def]
    i, j = associate(fused.t_ns, d.t_ns)
    origin = np.array(fused.origin_enu_m or (0.0, 0.0, 0.0))
    pos_err = np.linalg.norm(fused.position_m[i] + origin - d.position_m[j], axis=1)
    yaw_e = Rotation.from_quat(fused.quat_wxyz[i], scalar_first=True).as_euler("ZYX")[:, 0]
    yaw_t = d.rotation[j].as_euler("ZYX")[:, 0]
    return pos_err, np.angle(np.exp(1j * (yaw_e - yaw_t))), i


def test_dgps_heading_tilt_reach_centimetres_and_tenths_of_degrees(run) -> None:  # type: ignore[no-untyped-def]
    d = run
    fused = fuse(
        SensorSet(odometry=d.odometry, gnss=d.gnss, heading=d.heading, tilt=d.tilt, enu_frame=FRAME)
    )
    pos_err, yaw_err, _ = _errors(fused, d)
    # 2 cm dGPS at 5 Hz with 1 %-scale odometry through a 60 s gap (18 m driven): the
    # issue's 5 cm ATE and 0.5 deg heading targets
    assert np.sqrt(np.mean(pos_err**2)) < 0.05
    assert np.degrees(np.sqrt(np.mean(yaw_err**2))) < 0.5
    # the world frame: origin at the first position, ENU axes (GNSS and heading fused)
    assert np.allclose(fused.position_m[0], 0.0)
    assert fused.frame_id == "odom"


def test_dropout_grows_covariance_and_odometry_alone_drifts(run) -> None:  # type: ignore[no-untyped-def]
    d = run
    fused = fuse(
        SensorSet(odometry=d.odometry, gnss=d.gnss, heading=d.heading, tilt=d.tilt, enu_frame=FRAME)
    )
    t_s = (fused.t_ns - fused.t_ns[0]) / 1e9
    before = fused.position_sigma_m[(t_s > 80) & (t_s < 95), 0].max()
    middle = fused.position_sigma_m[(t_s > 125) & (t_s < 135), 0].min()
    assert middle > 2 * before  # smoothed sigma peaks mid-gap, away from both ends
    alone = fuse(SensorSet(odometry=d.odometry, tilt=d.tilt))
    _, j = associate(alone.t_ns, d.t_ns)
    drift = np.linalg.norm(alone.position_m[-1] - (d.position_m[j[-1]] - d.position_m[0]))
    assert drift > 0.3  # 1 % scale error over 72 m, plus yaw noise


def test_online_agrees_with_batch_and_does_not_jump_when_gps_returns(run) -> None:  # type: ignore[no-untyped-def]
    d = run
    sensors = SensorSet(
        odometry=d.odometry, gnss=d.gnss, heading=d.heading, tilt=d.tilt, enu_frame=FRAME
    )
    batch = fuse(sensors, covariance_t_ns=[])
    online = OnlineFuser(enu_frame=FRAME)
    records = sorted([*d.odometry, *d.gnss, *d.heading, *d.tilt], key=lambda r: r.t_ns)
    latest = {}
    for r in records:
        online.add(r)
        if isinstance(r, Odometry):
            est = online.update()
            if est is not None:
                latest[est.t_ns] = est
    smoothed = online.trajectory()
    common, a, b = np.intersect1d(smoothed.t_ns, batch.t_ns, return_indices=True)
    assert len(common) > 0.95 * len(batch.t_ns)
    gap = np.linalg.norm(smoothed.position_m[a] - batch.position_m[b], axis=1)
    # same factors, iSAM2 relinearising above 1 cm of change: within 1 cm of LM but where
    # the fixes return after the 60 s drop-out and move its 120 odometry-only keyframes
    # at once, each relinearised only past that 1 cm (measured: 1.7 cm there, 0.35 cm
    # elsewhere)
    drop = (common - d.t_ns[0]) / 1e9 > DROPOUT_S[0]
    drop &= (common - d.t_ns[0]) / 1e9 < DROPOUT_S[1] + 5.0
    assert gap[~drop].max() < 0.01
    assert gap[drop].max() < 0.02
    # the first keyframe after the drop-out: the filtered estimate moves to the fix by no
    # more than the predicted 1-sigma times 4 (a jump is what the measurement supports)
    t_ret = min(t for t in latest if (t - d.t_ns[0]) / 1e9 > DROPOUT_S[1] + 0.5)
    t_before = max(t for t in latest if t < t_ret)
    step = np.linalg.norm(np.subtract(latest[t_ret].position_m, latest[t_before].position_m))
    sigma_before = np.sqrt(np.trace(latest[t_before].covariance[:3, :3]))
    assert step < 0.3 * 0.5 + 4 * sigma_before  # 0.5 s at 0.3 m/s plus the uncertainty


def test_gnss_outlier_is_gated(run) -> None:  # type: ignore[no-untyped-def]
    d = run
    gnss = list(d.gnss)
    bad = gnss[300]
    enu = FRAME.to_enu(bad.latitude_deg, bad.longitude_deg, bad.altitude_m)
    lat, lon, alt = FRAME.to_geodetic(enu + np.array([0.0, 30.0, 0.0]))
    gnss[300] = GnssFix(
        bad.t_ns, "gnss", float(lat), float(lon), float(alt), bad.position_covariance_m2
    )
    online = OnlineFuser(enu_frame=FRAME)
    for r in sorted([*d.odometry[:4000], *gnss[:500], *d.tilt[:2000]], key=lambda r: r.t_ns):
        online.add(r)
        if isinstance(r, Odometry):
            online.update()
    last = online.latest()
    assert last is not None and last.gnss_rejected >= 1
    fused = fuse(SensorSet(odometry=d.odometry, gnss=gnss, tilt=d.tilt, enu_frame=FRAME))
    pos_err, _, _ = _errors(fused, d)
    assert pos_err.max() < 0.1  # gated (and Huber-robust): no dent of metres


def test_zero_and_missing_covariances_do_not_break_the_solve(run) -> None:  # type: ignore[no-untyped-def]
    """A zero covariance would make GTSAM throw IndeterminantLinearSystem; -1 means
    'not provided'. Both are floored/defaulted."""
    d = run
    zero = (0.0,) * 9
    gnss = [
        GnssFix(g.t_ns, g.frame_id, g.latitude_deg, g.longitude_deg, g.altitude_m, zero)
        for g in d.gnss[:200]
    ]
    odom = [
        Odometry(
            o.t_ns,
            o.frame_id,
            o.child_frame_id,
            o.position_m,
            o.quat_wxyz,
            o.linear_velocity_mps,
            o.angular_velocity_radps,
            o.pose_covariance,
            (0.0,) * 36,
        )
        for o in d.odometry[:800]
    ]
    missing = (-1.0,) + (0.0,) * 8
    imu = [
        ImuSample(
            o.t_ns, "base_link", None, missing, (0.0, 0.0, 0.0), missing, (0.0, 0.0, 9.8), missing
        )
        for o in odom[::4]
    ]
    fused = fuse(
        SensorSet(
            odometry=odom, gnss=gnss, imu=imu, imu_use=frozenset({"orientation"}), enu_frame=FRAME
        )
    )
    assert np.all(np.isfinite(fused.position_m))
    assert np.all(np.isfinite(fused.position_sigma_m))
    pos_err, _, _ = _errors(fused, d)
    assert np.sqrt(np.mean(pos_err**2)) < 0.05


def test_gnss_antenna_lever_arm(run) -> None:  # type: ignore[no-untyped-def]
    """Fixes of an antenna 1 m above base_link: fusion removes the lever arm."""
    d = run
    lever = np.array([0.2, 0.0, 1.0])
    antenna = d.position_m + d.rotation.apply(lever)
    idx = np.searchsorted(d.t_ns, [g.t_ns for g in d.gnss])
    lat, lon, alt = FRAME.to_geodetic(antenna[idx])
    gnss = [
        GnssFix(g.t_ns, "gnss", float(a), float(o), float(h), g.position_covariance_m2)
        for g, a, o, h in zip(d.gnss, lat, lon, alt, strict=True)
    ]
    sensors = SensorSet(
        odometry=d.odometry,
        gnss=gnss,
        heading=d.heading,
        tilt=d.tilt,
        extrinsics={"gnss": Extrinsic(xyz_m=tuple(lever))},
        enu_frame=FRAME,
    )
    pos_err, _, _ = _errors(fuse(sensors, covariance_t_ns=[]), d)
    assert np.sqrt(np.mean(pos_err**2)) < 0.03  # noise-free fixes: the lever arm is all


def test_too_little_data_is_a_fusion_error() -> None:
    missing = (-1.0,) + (0.0,) * 8
    imu = [
        ImuSample(t, "imu", None, missing, (0.0, 0.0, 0.0), missing, (0.0, 0.0, 9.8), missing)
        for t in (1, 2)
    ]
    fix = [GnssFix(t, "gnss", 47.0, 8.5, 400.0, (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)) for t in (1, 2)]
    with pytest.raises(FusionError, match="too little data to fuse"):
        fuse(
            SensorSet(
                imu=imu, imu_use=frozenset({"angular_velocity", "linear_acceleration"}), gnss=fix
            )
        )
    with pytest.raises(FusionError, match="too little data to fuse"):
        fuse(SensorSet())


def test_near_the_pole_with_the_enu_origin_at_the_first_fix() -> None:
    """At 89.99 N longitudes converge (a degree is 19 m east-west); the ECEF route to ENU
    has no singularity, so fusion is as good as anywhere. `enu_frame` None puts the ENU
    origin at the first fix; truth is compared in that frame."""
    polar = EnuFrame(Body.EARTH, 89.99, 30.0, 5.0)
    d = drive(11, duration_s=120.0, frame=polar)
    fused = fuse(SensorSet(odometry=d.odometry, gnss=d.gnss, heading=d.heading, tilt=d.tilt))
    g0 = d.gnss[0]
    first = EnuFrame(Body.EARTH, g0.latitude_deg, g0.longitude_deg, g0.altitude_m)
    truth = first.to_enu(*polar.to_geodetic(d.position_m))
    i, j = associate(fused.t_ns, d.t_ns)
    err = np.linalg.norm(fused.position_m[i] + np.array(fused.origin_enu_m) - truth[j], axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.05  # as at Devon Island: 2 cm dGPS


def test_gnss_without_heading_finds_the_first_yaw() -> None:
    """Odometry, GNSS and tilt, no heading, starting towards the south-west: the GNSS
    track's first 2 m give the first yaw, so LM starts near the answer."""
    d = drive(12, duration_s=120.0, yaw0_rad=-2.5)
    sensors = SensorSet(odometry=d.odometry, gnss=d.gnss, tilt=d.tilt, enu_frame=FRAME)
    graph = KeyframeGraph(Streams.of(sensors), FusionConfig(), np.array([d.t_ns[0]]))
    # 2 cm fixes over 2 m: the course is good to about a degree
    assert graph.initial_yaw_from_gnss() == pytest.approx(-2.5, abs=np.radians(3.0))
    fused = fuse(sensors)
    pos_err, yaw_err, _ = _errors(fused, d)
    assert np.sqrt(np.mean(pos_err**2)) < 0.05
    assert np.degrees(np.sqrt(np.mean(yaw_err**2))) < 2.0  # course from 2 cm fixes


def test_an_enu_origin_far_away_and_a_late_first_fix() -> None:
    """The ENU origin 8 km away (a map origin given by the topic map, as on the Jacksboro
    mission) and no fix for the first 10 s: the first keyframe starts on the GNSS track,
    not at the ENU origin. Started there, its weak prior sat 8 km (800 sigma) from the
    fixes, and LM bent the start of the track towards it."""
    d = drive(13, duration_s=120.0)
    lat, lon, alt = (float(v[0]) for v in FRAME.to_geodetic(np.array([[8000.0, 1300.0, 0.0]])))
    far = EnuFrame(Body.EARTH, lat, lon, alt)
    late = [g for g in d.gnss if g.t_ns >= d.t_ns[0] + 10_000_000_000]
    fused = fuse(SensorSet(odometry=d.odometry, gnss=late, tilt=d.tilt, enu_frame=far))
    truth = far.to_enu(*FRAME.to_geodetic(d.position_m))
    i, j = associate(fused.t_ns, d.t_ns)
    err = np.linalg.norm(fused.position_m[i] + np.array(fused.origin_enu_m) - truth[j], axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.05  # 2 cm dGPS, as in the other tests
    # the first 10 s ride on odometry (3 % of 3 m) back from the first fix: 0.1 m; the
    # start guessed at the ENU origin left it 0.34 m off
    assert err[0] < 0.1


def test_imu_and_gnss_of_a_moving_rig_without_odometry() -> None:
    """A rig already moving at 2 m/s when the recording starts, with an IMU
    (preintegration) and GNSS but no odometry: the keyframes follow the fixes. The first
    velocity comes from the GNSS track (with fixes of unknown covariance, weighed at 5 m,
    a zero-velocity prior held tilt_laser.bag's track back: tests/cli/test_bags_process)."""
    d = drive(14, duration_s=60.0, speed_mps=2.0, gnss_sigma_m=0.5)
    dt_s = 0.05
    acc_world = np.gradient(np.gradient(d.position_m, dt_s, axis=0), dt_s, axis=0)
    acc_body = d.rotation.inv().apply(acc_world + np.array([0.0, 0.0, 9.80665]))
    w = d.rotation[1:] * d.rotation[:-1].inv()
    w_body = d.rotation.inv().apply(np.vstack([w.as_rotvec() / dt_s, w.as_rotvec()[-1:] / dt_s]))
    unknown = (-1.0,) + (0.0,) * 8
    imu = [
        ImuSample(
            int(t),
            "base_link",
            None,
            unknown,
            tuple(w_body[k]),
            (1e-6, 0, 0, 0, 1e-6, 0, 0, 0, 1e-6),
            tuple(acc_body[k]),
            (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4),
        )
        for k, t in enumerate(d.t_ns)
    ]
    sensors = SensorSet(
        imu=imu,
        imu_use=frozenset({"angular_velocity", "linear_acceleration"}),
        gnss=d.gnss,
        tilt=d.tilt,
        enu_frame=FRAME,
    )
    fused = fuse(sensors, covariance_t_ns=[])
    i, j = associate(fused.t_ns, d.t_ns)
    err = np.linalg.norm(
        fused.position_m[i] + np.array(fused.origin_enu_m) - d.position_m[j], axis=1
    )
    # 0.5 m fixes (1-sigma) at 5 Hz, 2 Hz keyframes: within the fixes' own sigma, start
    # included (a zero first velocity drags the start back: 2 m/s against the track)
    assert np.sqrt(np.mean(err**2)) < 0.5
    assert err[0] < 0.5
