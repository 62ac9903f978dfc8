"""Batch pose fusion in a GTSAM factor graph: GNSS positions and wheel
odometry over Pose3 keyframes, solved with Levenberg-Marquardt.

Keyframes fall on odometry stamps: one every 1 / keyframe_rate_hz while the
rover moves, and one heartbeat every `heartbeat_s` while it is parked, so a
long wait adds almost nothing to the graph. Between consecutive keyframes the
odometry's relative motion is a BetweenFactorPose3 whose noise grows with the
distance driven; each GNSS fix near a keyframe is a GPSFactor with a Huber
robust model, so a multipath outlier cannot drag the trajectory.

Wheel odometry is planar: it says little about z, roll or pitch, which the
factor bounds only by what terrain allows (a climb of 0.3 m per metre); GNSS
fixes z, and a weak attitude factor keeps each keyframe's roll and pitch within
terrain slopes (about 9 degrees, 1-sigma) until the tilt factor replaces it.
`sensor_set.fuse` is the general entry point (tilt, heading, IMU, bags);
`online.OnlineFuser` is its iSAM2 counterpart. This module keeps the mission's
GNSS-and-odometry batch and the pieces both share.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import gtsam
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, Odometry
from sunsync.localization.keyframes import select_keyframes_all
from sunsync.localization.marginals import marginals_at

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FusionConfig:
    """Fusion parameters; every one is *assumed* (the paper gives none) unless noted."""

    keyframe_rate_hz: float = 2.0  # while moving: 15 cm apart at 0.3 m/s (see keyframes.py)
    heartbeat_s: float = 60.0  # while parked
    moving_speed_mps: float = 0.02  # slower than this counts as parked
    odom_translation_fraction: float = 0.03  # 1-sigma error per metre driven
    odom_yaw_rad_per_m: float = 0.002  # heading drift per metre driven
    odom_yaw_fraction: float = (
        0.03  # heading error per radian turned (wheel slip, turns on the spot)
    )
    odom_floor_m: float = 0.002  # noise floor of one step
    odom_vertical_fraction: float = 0.3  # climb per metre driven: slopes up to ~17 deg
    odom_tilt_change_rad: float = 0.05  # roll/pitch change between keyframes
    odom_velocity_floor_mps: float = 0.02  # a wheel speed is never better than this
    ground_tilt_sigma_rad: float = 0.15  # a ground vehicle's roll and pitch stay near terrain slope
    gnss_floor_m: float = 0.01  # never trust a fix more than this, whatever it claims
    gnss_default_sigma_m: float = 5.0  # a fix without covariance: a stand-alone receiver
    gnss_association_s: float = 0.05  # a measurement within this of a keyframe is attached to it
    # the fixes rejected in a row after which the gate's next rejection re-anchors the
    # pose instead (graph.GnssLockout): two, so that a lone bad fix is still rejected and
    # a wedged or slipping rover's pose is back on its fixes within two (assumed; the
    # simulated dGPS and Devon Island's, as the paper reports it, have no bursts of bad
    # fixes)
    gnss_lockout_fixes: int = 2
    huber_k: float = 1.345
    heading_floor_rad: float = 1e-3  # dual-antenna heading: never better than 0.06 deg
    tilt_floor_rad: float = 1e-3
    imu_orientation_floor_rad: float = 2e-3
    unmodelled_speed_mps: float = 1.0  # bound on motion no sensor measures, per second
    unmodelled_turn_radps: float = 0.5
    gravity_mps2: float = 9.80665  # set the body's for the Moon or Mars
    # Per sample, at the IMU's rate. A driving rover's accelerometer sees vibration: on
    # robot_localization's test2.bag its forward reading differs from the differentiated
    # wheel speed by 0.95 m/s^2 rms (after 0.1 s smoothing), far above the 0.005 its
    # covariance claims, so the floor is 1 m/s^2; the gyro's likewise.
    imu_accel_noise_floor_mps2: float = 1.0
    imu_gyro_noise_floor_radps: float = 0.02
    imu_accel_bias_walk_mps2: float = 1e-3  # per sqrt(s)
    imu_gyro_bias_walk_radps: float = 1e-4
    imu_accel_bias_prior_mps2: float = 0.1
    imu_gyro_bias_prior_radps: float = 0.01
    vo_translation_fraction: float = 0.01  # stereo VO: 1-sigma per metre between keyframes
    vo_rotation_rad_per_m: float = 0.002
    vo_floor_m: float = 0.001
    vo_floor_rad: float = 0.001
    initial_yaw_baseline_m: float = 2.0  # GNSS track used for the first yaw (no heading)
    initial_velocity_window_s: float = 2.0  # GNSS track used for the first velocity (no odometry)
    min_samples: int = 10  # fewer samples than this in every motion stream: too little to fuse
    min_span_s: float = 1.0
    # Levenberg-Marquardt stops when an iteration lowers the cost by less than this
    # fraction. GTSAM's default, 1e-5, let the 24-hour devon-2001 mission (27 541 keyframes,
    # 82 580 factors) run 33 iterations, 29 of them trading ~1 of a cost of 26 000 back and
    # forth as fixes crossed the Huber threshold; at 1e-4 it stops after 4, the poses within
    # 6 mm (0.4 mm rms) of the 33-iteration result and the ATE the same to 0.01 mm.
    lm_relative_error_tol: float = 1e-4  # fuse_batch and batch.fuse_streams


@dataclass(frozen=True)
class FusedTrajectory:
    """base_link in the world frame `frame_id` at the keyframes.

    `fuse_batch` (the mission) works in `map`. `sensor_set.fuse` works in a world
    whose origin is the first fused position and whose axes are those of the absolute
    orientation sensor when one is fused (IMU orientation or GNSS heading; ENU), of
    ENU when GNSS positions are fused, else of the first pose; `origin_enu_m` is
    then where that origin lies in the GNSS ENU frame (None without GNSS).
    `pose_covariance` holds (N, 6, 6) marginal covariances in ROS order (x y z rx ry
    rz, world axes) at the keyframes that were asked for, NaN elsewhere."""

    t_ns: NDArray[np.int64]
    position_m: FloatArray  # (N, 3) in the world frame
    quat_wxyz: FloatArray  # (N, 4)
    position_sigma_m: FloatArray  # (N, 3) marginal 1-sigma, world axes (NaN if not asked for)
    frame_id: str = "map"
    pose_covariance: FloatArray | None = None
    origin_enu_m: tuple[float, float, float] | None = None

    @property
    def final_position_m(self) -> tuple[float, float, float]:
        """The last keyframe's position in the world frame."""
        x, y, z = (float(v) for v in self.position_m[-1])
        return (x, y, z)

    def records(self) -> list[Odometry]:
        out = []
        for k in range(len(self.t_ns)):
            if self.pose_covariance is not None and np.all(np.isfinite(self.pose_covariance[k])):
                cov = self.pose_covariance[k]
            else:  # -1 on the diagonal: not computed at this keyframe
                cov = np.zeros((6, 6))
                sigma = self.position_sigma_m[k]
                cov[0, 0], cov[1, 1], cov[2, 2] = np.where(np.isfinite(sigma), sigma**2, -1.0)
                cov[3, 3] = cov[4, 4] = cov[5, 5] = -1.0  # orientation covariance not computed
            out.append(
                Odometry(
                    int(self.t_ns[k]),
                    self.frame_id,
                    "base_link",
                    tuple(float(v) for v in self.position_m[k]),  # type: ignore[arg-type]
                    tuple(float(v) for v in self.quat_wxyz[k]),  # type: ignore[arg-type]
                    (0.0, 0.0, 0.0),
                    (0.0, 0.0, 0.0),
                    tuple(float(v) for v in cov.ravel()),
                    (0.0,) * 36,
                )
            )
        return out


@dataclass(frozen=True)
class OdometryTrack:
    """Planar wheel odometry as arrays: what fusion reads of /wheel_odom."""

    t_ns: NDArray[np.int64]
    xy_m: FloatArray  # (N, 2) in odom
    yaw_rad: FloatArray

    @classmethod
    def of(cls, odom: Sequence[Odometry]) -> OdometryTrack:
        t = np.array([o.t_ns for o in odom], dtype=np.int64)
        xy = np.array([o.position_m[:2] for o in odom], dtype=np.float64).reshape(-1, 2)
        q = np.array([o.quat_wxyz for o in odom], dtype=np.float64).reshape(-1, 4)
        yaw = np.arctan2(
            2 * (q[:, 0] * q[:, 3] + q[:, 1] * q[:, 2]), 1 - 2 * (q[:, 2] ** 2 + q[:, 3] ** 2)
        )
        return cls(t, xy, yaw)

    @classmethod
    def concat(cls, tracks: Sequence[OdometryTrack]) -> OdometryTrack:
        if not tracks:
            return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0))
        return cls(
            np.concatenate([k.t_ns for k in tracks]),
            np.concatenate([k.xy_m for k in tracks]),
            np.concatenate([k.yaw_rad for k in tracks]),
        )


@dataclass(frozen=True)
class GnssTrack:
    """GNSS fixes as arrays: what fusion reads of /gnss/fix."""

    t_ns: NDArray[np.int64]
    lla: FloatArray  # (N, 3) latitude deg, longitude deg, altitude m
    variance_m2: FloatArray  # (N, 3) the covariance's diagonal (east, north, up)

    @classmethod
    def of(cls, gnss: Sequence[GnssFix]) -> GnssTrack:
        t = np.array([g.t_ns for g in gnss], dtype=np.int64)
        lla = np.array(
            [(g.latitude_deg, g.longitude_deg, g.altitude_m) for g in gnss], dtype=np.float64
        ).reshape(-1, 3)
        cov = np.array([g.position_covariance_m2 for g in gnss], dtype=np.float64)
        return cls(t, lla, cov.reshape(-1, 9)[:, [0, 4, 8]])

    @classmethod
    def concat(cls, tracks: Sequence[GnssTrack]) -> GnssTrack:
        if not tracks:
            return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 3)))
        return cls(
            np.concatenate([k.t_ns for k in tracks]),
            np.concatenate([k.lla for k in tracks]),
            np.concatenate([k.variance_m2 for k in tracks]),
        )


def select_keyframes(
    t_ns: NDArray[np.int64],
    xy_m: FloatArray,
    config: FusionConfig,
    anchor_t_ns: NDArray[np.int64] | None = None,
) -> NDArray[np.intp]:
    """Indices of odometry samples that become keyframes: one per period (1 /
    keyframe_rate_hz moving, heartbeat_s parked). A sample within
    gnss_association_s of an anchor stamp (a GNSS fix) is preferred, so that fixes land
    on keyframes; when no anchored sample comes within half a period more (a GNSS
    drop-out), an odometry-only keyframe is taken."""
    step = np.hypot(*np.diff(xy_m, axis=0).T)
    dt = np.diff(t_ns) / 1e9
    speed = np.concatenate([[0.0], step / np.maximum(dt, 1e-9)])
    anchored = np.zeros(len(t_ns), dtype=np.bool_)
    if anchor_t_ns is not None and len(anchor_t_ns):
        gap = _nearest_gap_ns(np.asarray(anchor_t_ns, dtype=np.int64), t_ns)
        anchored = gap <= config.gnss_association_s * 1e9
    return select_keyframes_all(
        np.ascontiguousarray(t_ns, dtype=np.int64),
        speed,
        anchored,
        config.moving_speed_mps,
        int(1e9 / config.keyframe_rate_hz),
        int(config.heartbeat_s * 1e9),
    )


def _nearest_gap_ns(
    sorted_t_ns: NDArray[np.int64], query_ns: NDArray[np.int64]
) -> NDArray[np.int64]:
    """|query - nearest stamp in sorted_t_ns| for each query."""
    hi = np.clip(np.searchsorted(sorted_t_ns, query_ns), 1, len(sorted_t_ns) - 1)
    lo = hi - 1
    return np.minimum(np.abs(sorted_t_ns[lo] - query_ns), np.abs(sorted_t_ns[hi] - query_ns))


def fuse_batch(
    gnss: Sequence[GnssFix],
    odom: Sequence[Odometry],
    frame: EnuFrame,
    config: FusionConfig | None = None,
) -> FusedTrajectory:
    """The smoothed trajectory of base_link in `map` at the keyframes. The mission's
    GNSS comes at 1 Hz and keyframes are anchored on fixes, so by default this keeps
    keyframes at 1 Hz. (`sensor_set.fuse` is the general entry point.)"""
    return fuse_tracks(GnssTrack.of(gnss), OdometryTrack.of(odom), frame, config)


def fuse_tracks(
    gnss: GnssTrack,
    odom: OdometryTrack,
    frame: EnuFrame,
    config: FusionConfig | None = None,
) -> FusedTrajectory:
    """`fuse_batch` on the streams as arrays (a mission gathers them chunk by chunk
    rather than keep a day of records)."""
    cfg = config or FusionConfig(keyframe_rate_hz=1.0)
    if len(odom.t_ns) < 2 or len(gnss.t_ns) < 2:
        raise ValueError("fusion needs at least two odometry messages and two GNSS fixes")
    t, xy, yaw = odom.t_ns, odom.xy_m, odom.yaw_rad
    g_t = gnss.t_ns
    keys = select_keyframes(t, xy, cfg, anchor_t_ns=np.sort(g_t))
    kt, kxy, kyaw = t[keys], xy[keys], yaw[keys]

    g_enu = frame.to_enu(gnss.lla[:, 0], gnss.lla[:, 1], gnss.lla[:, 2])
    g_sigma = np.sqrt(np.maximum(gnss.variance_m2, cfg.gnss_floor_m**2))

    # Initial values: positions from GNSS interpolated at the keyframes (odometry drifts
    # over hours); headings from odometry turned by the one rotation that best maps its
    # track onto the GNSS track.
    g_at_k = np.column_stack([np.interp(kt, g_t, g_enu[:, c]) for c in range(3)])
    offset = yaw_offset_rad(kxy, g_at_k[:, :2])
    init_xy = g_at_k[:, :2]
    init_yaw = gnss_corrected_yaw(kyaw + offset, g_at_k[:, :2])

    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    for k in range(len(keys)):
        values.insert(
            k,
            gtsam.Pose3(
                gtsam.Rot3.Ypr(init_yaw[k], 0.0, 0.0),
                gtsam.Point3(init_xy[k, 0], init_xy[k, 1], g_at_k[k, 2]),
            ),
        )
    # A weak prior pins the gauge; GNSS does the real anchoring.
    graph.add(
        gtsam.PriorFactorPose3(
            0,
            values.atPose3(0),
            gtsam.noiseModel.Diagonal.Sigmas(np.array([1.0, 1.0, np.pi, 10.0, 10.0, 10.0])),
        )
    )
    # Roll and pitch only: base_link's up axis near the map's (2-DoF attitude factor).
    up = gtsam.Unit3(np.array([0.0, 0.0, 1.0]))
    tilt = gtsam.noiseModel.Isotropic.Sigma(2, cfg.ground_tilt_sigma_rad)
    for k in range(len(keys)):
        graph.add(gtsam.AttitudeFactorPose3(k, up, tilt, up))
    for k in range(1, len(keys)):
        a = gtsam.Pose3(
            gtsam.Rot3.Yaw(kyaw[k - 1]), gtsam.Point3(kxy[k - 1, 0], kxy[k - 1, 1], 0.0)
        )
        b = gtsam.Pose3(gtsam.Rot3.Yaw(kyaw[k]), gtsam.Point3(kxy[k, 0], kxy[k, 1], 0.0))
        dist = float(np.hypot(*(kxy[k] - kxy[k - 1])))
        sig_t = max(cfg.odom_translation_fraction * dist, cfg.odom_floor_m)
        turned = abs(float(np.angle(np.exp(1j * (kyaw[k] - kyaw[k - 1])))))
        sig_yaw = max(cfg.odom_yaw_rad_per_m * dist, cfg.odom_yaw_fraction * turned, 1e-4)
        sig_z = max(cfg.odom_vertical_fraction * dist, cfg.odom_floor_m)
        sig_tilt = cfg.odom_tilt_change_rad
        sigmas = np.array([sig_tilt, sig_tilt, sig_yaw, sig_t, sig_t, sig_z])
        graph.add(
            gtsam.BetweenFactorPose3(
                k - 1, k, a.between(b), gtsam.noiseModel.Diagonal.Sigmas(sigmas)
            )
        )

    huber = gtsam.noiseModel.mEstimator.Huber.Create(cfg.huber_k)
    nearest = np.clip(np.searchsorted(kt, g_t), 1, len(kt) - 1)
    nearest = np.where(
        np.abs(kt[nearest - 1] - g_t) < np.abs(kt[nearest] - g_t), nearest - 1, nearest
    )
    attached = np.abs(kt[nearest] - g_t) <= cfg.gnss_association_s * 1e9
    if np.count_nonzero(attached) < 2:
        raise ValueError(
            f"only {np.count_nonzero(attached)} GNSS fixes fall within "
            f"{cfg.gnss_association_s} s of an odometry stamp; check both share one clock"
        )
    for i in np.flatnonzero(attached):
        noise = gtsam.noiseModel.Robust.Create(huber, gtsam.noiseModel.Diagonal.Sigmas(g_sigma[i]))
        graph.add(gtsam.GPSFactor(int(nearest[i]), gtsam.Point3(*g_enu[i]), noise))

    result = gtsam.LevenbergMarquardtOptimizer(graph, values, lm_params(cfg)).optimize()
    marginals = marginals_at(graph, result)
    pos = np.empty((len(keys), 3))
    rot = np.empty((len(keys), 3, 3))
    sigma = np.empty((len(keys), 3))
    for k in range(len(keys)):
        pose = result.atPose3(k)
        pos[k] = pose.translation()
        rot[k] = pose.rotation().matrix()
        # Pose3 tangent is (rotation, translation) in the body frame; rotate to map axes.
        cov_body = marginals.marginalCovariance(k)[3:, 3:]
        sigma[k] = np.sqrt(np.diag(rot[k] @ cov_body @ rot[k].T))
    quat = Rotation.from_matrix(rot).as_quat(scalar_first=True)
    return FusedTrajectory(kt, pos, quat, sigma)


def lm_params(config: FusionConfig, max_iterations: int = 100) -> gtsam.LevenbergMarquardtParams:
    """GTSAM's Levenberg-Marquardt parameters with the config's stopping tolerance."""
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(config.lm_relative_error_tol)
    params.setMaxIterations(max_iterations)
    return params


def gnss_corrected_yaw(
    odom_yaw: FloatArray, gnss_xy: FloatArray, min_step_m: float = 0.5
) -> FloatArray:
    """Odometry heading with its drift taken out: where the GNSS track moves at least
    `min_step_m` between neighbouring keyframes its course fixes the heading, and the
    correction is interpolated through stops and turns on the spot."""
    d = gnss_xy[2:] - gnss_xy[:-2]
    moving = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) >= 2 * min_step_m) + 1
    if moving.size < 2:
        return odom_yaw
    course = np.arctan2(d[moving - 1, 1], d[moving - 1, 0])
    corr = np.unwrap(np.angle(np.exp(1j * (course - odom_yaw[moving]))))
    return np.asarray(odom_yaw + np.interp(np.arange(len(odom_yaw)), moving, corr))


def yaw_offset_rad(odom_xy: FloatArray, gnss_xy: FloatArray) -> float:
    """The rotation that best maps odometry displacements onto GNSS displacements
    (2-D Procrustes on the centred tracks)."""
    a = odom_xy - odom_xy.mean(axis=0)
    b = gnss_xy - gnss_xy.mean(axis=0)
    cross = np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    dot = np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    return float(np.arctan2(cross, dot))
