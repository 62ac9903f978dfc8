"""Batch GTSAM fusion of GNSS and wheel odometry on a synthetic drive, and ATE."""

import dataclasses

import numpy as np
import pytest
from sunsync.datasets.bodies import Body
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, Odometry
from sunsync.localization.fusion import (
    FusionConfig,
    GnssTrack,
    OdometryTrack,
    fuse_batch,
    fuse_tracks,
    select_keyframes,
)
from sunsync.localization.metrics import associate, ate_rmse_m

FRAME = EnuFrame(Body.EARTH, 75.36, -89.68, 200.0)
ZERO36 = (0.0,) * 36


def _drive(seed: int, park_s: float = 0.0, gnss_phase: int = 0):  # type: ignore[no-untyped-def]
    """A 400 m drive on a 100 m radius arc at 0.25 m/s, 10 Hz odometry with a 1 % scale
    error and heading drift, 1 Hz GNSS with 3 cm noise; optionally parked mid-way."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    t_drive = np.arange(0, 1600.0, dt)
    t = t_drive.copy()
    speed = np.full(t.shape, 0.25)
    if park_s:
        park = (t > 800.0) & (t < 800.0 + park_s)
        speed[park] = 0.0
    s = np.cumsum(speed * dt)
    yaw = s / 100.0
    x, y = 100.0 * np.sin(yaw), 100.0 * (1 - np.cos(yaw))
    t_ns = (1_000_000_000_000 + np.round(t * 1e9)).astype(np.int64)
    # odometry: integrate noisy increments in odom (starts at origin, heading 0)
    ds = speed * dt * 1.01
    dyaw = ds / 100.0 + rng.normal(0, 2e-5, t.shape)
    oyaw = np.cumsum(dyaw)
    ox, oy = np.cumsum(ds * np.cos(oyaw)), np.cumsum(ds * np.sin(oyaw))
    odom = [
        Odometry(
            int(t_ns[k]),
            "odom",
            "base_link",
            (float(ox[k]), float(oy[k]), 0.0),
            (float(np.cos(oyaw[k] / 2)), 0.0, 0.0, float(np.sin(oyaw[k] / 2))),
            (0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0),
            ZERO36,
            ZERO36,
        )
        for k in range(len(t))
    ]
    g = np.arange(gnss_phase, len(t), 10)
    enu = np.column_stack([x[g], y[g], np.zeros(g.size)]) + rng.normal(0, 0.03, (g.size, 3))
    lat, lon, alt = FRAME.to_geodetic(enu)
    var = 0.03**2
    gnss = [
        GnssFix(
            int(t_ns[k]), "gnss", float(a), float(o), float(h), (var, 0, 0, 0, var, 0, 0, 0, var)
        )
        for k, a, o, h in zip(g, lat, lon, alt, strict=True)
    ]
    return t_ns, np.column_stack([x, y, np.zeros_like(x)]), odom, gnss


def test_fused_trajectory_beats_gnss_noise_and_odometry() -> None:
    t_ns, truth, odom, gnss = _drive(seed=5)
    fused = fuse_batch(gnss, odom, FRAME)
    ate = ate_rmse_m(fused.t_ns, fused.position_m, t_ns, truth)
    # GNSS alone is 3 cm per axis (~5 cm in 3-D); odometry adds 1 %/m scale error
    # (4 m over the drive). Fusion must be at least as good as a single fix.
    assert ate < 0.05
    # marginal sigmas are of the order of the GNSS noise, not of odometry drift
    assert np.all(fused.position_sigma_m[:, :2] < 0.05)
    assert np.all(fused.position_sigma_m[:, :2] > 0.002)


def test_fixes_attach_when_odometry_starts_between_fixes() -> None:
    """Odometry at 10 Hz, GNSS at 1 Hz 0.3 s out of phase with the first odometry stamp:
    keyframes must fall on the fixes, or fusion has nothing to anchor it."""
    t_ns, truth, odom, gnss = _drive(seed=8, gnss_phase=3)
    fused = fuse_batch(gnss, odom, FRAME)
    assert ate_rmse_m(fused.t_ns, fused.position_m, t_ns, truth) < 0.05


def test_gnss_outlier_is_held_by_the_robust_model() -> None:
    t_ns, truth, odom, gnss = _drive(seed=6)
    bad = gnss[200]
    # a 30 m multipath jump north
    enu = FRAME.to_enu(bad.latitude_deg, bad.longitude_deg, bad.altitude_m)
    lat, lon, alt = FRAME.to_geodetic(enu + np.array([0.0, 30.0, 0.0]))
    gnss[200] = GnssFix(
        bad.t_ns, bad.frame_id, float(lat), float(lon), float(alt), bad.position_covariance_m2
    )
    fused = fuse_batch(gnss, odom, FRAME)
    i, j = associate(fused.t_ns, t_ns)
    err = np.linalg.norm(fused.position_m[i] - truth[j], axis=1)
    assert err.max() < 0.5  # Huber keeps a 30 m outlier to decimetres


def test_keyframes_at_1hz_moving_and_heartbeat_parked() -> None:
    t_ns, _, odom, _ = _drive(seed=1, park_s=600.0)
    xy = np.array([o.position_m[:2] for o in odom])
    keys = select_keyframes(t_ns, xy, FusionConfig(keyframe_rate_hz=1.0), anchor_t_ns=t_ns[::10])
    dt = np.diff(t_ns[keys]) / 1e9
    # 1600 s of which 600 parked: ~1000 moving keyframes plus ~10 heartbeats
    assert 990 <= keys.size <= 1030
    assert np.max(dt) == pytest.approx(60.0, abs=0.2)
    assert np.median(dt) == pytest.approx(1.0, abs=1e-6)


def test_association_follows_evo_max_diff() -> None:
    est = np.array([0, 1_000_000_000, 2_020_000_000], dtype=np.int64)
    ref = np.array([5_000_000, 1_009_000_000, 2_000_000_000], dtype=np.int64)
    i, j = associate(est, ref)
    assert list(i) == [0, 1] and list(j) == [0, 1]  # the third is 20 ms away: dropped


def test_tracks_gathered_chunk_by_chunk_fuse_as_the_records() -> None:
    """A mission keeps the streams as arrays per chunk (`fuse_tracks`) instead of a day
    of records (`fuse_batch`); the result must be the same, bit for bit."""
    _, _, odom, gnss = _drive(seed=4, park_s=300.0)
    whole = fuse_batch(gnss, odom, FRAME)
    odom_chunks = [OdometryTrack.of(odom[k : k + 600]) for k in range(0, len(odom), 600)]
    gnss_chunks = [GnssTrack.of(gnss[k : k + 60]) for k in range(0, len(gnss), 60)]
    chunked = fuse_tracks(GnssTrack.concat(gnss_chunks), OdometryTrack.concat(odom_chunks), FRAME)
    np.testing.assert_array_equal(chunked.t_ns, whole.t_ns)
    np.testing.assert_array_equal(chunked.position_m, whole.position_m)
    np.testing.assert_array_equal(chunked.position_sigma_m, whole.position_sigma_m)


def test_the_stopping_tolerance_costs_no_measurable_accuracy() -> None:
    """LM stops at a relative cost decrease of 1e-4 (FusionConfig): against running it to
    1e-9 the poses move by well under a millimetre on this drive (a GNSS fix is 3 cm)."""
    t_ns, truth, odom, gnss = _drive(seed=5, park_s=300.0)
    cfg = FusionConfig(keyframe_rate_hz=1.0)
    tight = fuse_batch(gnss, odom, FRAME, dataclasses.replace(cfg, lm_relative_error_tol=1e-9))
    default = fuse_batch(gnss, odom, FRAME, cfg)
    moved_m = np.linalg.norm(default.position_m - tight.position_m, axis=1)
    assert moved_m.max() < 1e-3  # 1 mm: a thirtieth of the GNSS noise
    ate_tight = ate_rmse_m(tight.t_ns, tight.position_m, t_ns, truth)
    ate = ate_rmse_m(default.t_ns, default.position_m, t_ns, truth)
    assert abs(ate - ate_tight) < 1e-4  # 0.1 mm
