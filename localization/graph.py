"""The factors of each keyframe, shared by batch (Levenberg-Marquardt) and online
(iSAM2) fusion, so that both solve the same problem.

Variables: the pose X(k) of base_link in the world at keyframe k (always
Pose3, 3-D), and with IMU preintegration its world velocity V(k) and the IMU
bias B(k). Factors added at keyframe k:
- motion from k-1: wheel odometry (twist integration or pose delta,
  BetweenFactorPose3), IMU preintegration (CombinedImuFactor, plus the body
  velocity the odometry measures), or, with neither, a random walk bounded by
  `unmodelled_speed_mps`;
- dGPS: GPSFactor (GPSFactorArm for an antenna offset) with a Huber model,
  gated on the Mahalanobis distance to the prediction; after a lockout (`GnssLockout`)
  a fix the gate rejects re-anchors the keyframe instead;
- dual-antenna heading and pitch: AttitudeFactorPose3 on the antenna baseline
  (2-DoF: yaw and pitch, roll unobserved);
- tilt roll and pitch: AttitudeFactorPose3 on the up axis (2-DoF);
- IMU orientation: PoseRotationPrior3D (3-DoF absolute attitude);
- with no attitude source at all, a weak level-ground attitude factor.
Each absolute measurement is the one nearest the keyframe stamp within
`gnss_association_s`.

`KeyframeGraph` is built for a run of keyframe stamps and precomputes, with
numpy over the whole run, what each keyframe needs (odometry deltas and their
noise, the associated measurements and their floored sigmas); the per-keyframe
calls then only make GTSAM objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp
from sunsync.localization.fusion import FusionConfig
from sunsync.localization.motion import (
    UNKNOWN_VARIANCE,
    OdometryNoise,
    delta_sigmas,
    integrate_segments,
    pieces,
)
from sunsync.localization.noise import CHI2_999, diagonal, huber, mahalanobis2, safe_sigmas
from sunsync.localization.streams import Streams, matrix_of, nearest_within

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
UP = np.array([0.0, 0.0, 1.0])


def X(k: int) -> int:
    return int(gtsam.symbol("x", k))


def V(k: int) -> int:
    return int(gtsam.symbol("v", k))


def B(k: int) -> int:
    return int(gtsam.symbol("b", k))


@dataclass
class KeyframeFactors:
    """What one keyframe adds: factors, initial values for its new variables, and
    what the GNSS gate did."""

    graph: gtsam.NonlinearFactorGraph = field(default_factory=gtsam.NonlinearFactorGraph)
    values: gtsam.Values = field(default_factory=gtsam.Values)
    gnss_rejected: int = 0
    gnss_sigma_m: FloatArray | None = None  # the attached fix's floored 1-sigma per axis
    predicted_position_cov: FloatArray | None = None  # 3 x 3, world axes


@dataclass
class GnssLockout:
    """When the GNSS gate stops doubting the receiver and doubts the dead reckoning.

    The gate rejects a fix beyond the chi-square 99.9 % bound of the predicted
    position. That guards the pose against a bad fix, and shuts it out of every good
    one once the dead reckoning itself has gone wrong beyond its covariance: wheels that
    turn while the rover stands wedged, or slip through a drop-out. In issue 8's 24-hour
    physics run (session 13, 12.0 h) the rover stood wedged for 2 minutes while its
    wheel odometry read up to 0.08 m/s; the fixes (3 cm) were rejected, and the pose
    drifted 1.5 m from them. So after `fixes - 1` rejected fixes in a row, the next one
    the gate rejects re-anchors its keyframe (`KeyframeGraph.next(reanchor=True)`):
    the fix is taken and that step's motion factors are loosened to the unmodelled
    bounds. A lone bad fix is still rejected."""

    fixes: int
    rejected_in_a_row: int = 0

    @property
    def reanchor(self) -> bool:
        """Whether a fix the gate rejects at the next keyframe re-anchors it."""
        return self.rejected_in_a_row + 1 >= self.fixes

    def saw(self, factors: KeyframeFactors) -> None:
        """Counts a keyframe's fix: rejected, or taken (a keyframe without one counts
        neither way, so a drop-out does not end a lockout)."""
        if factors.gnss_rejected:
            self.rejected_in_a_row += 1
        elif factors.gnss_sigma_m is not None:
            self.rejected_in_a_row = 0


def pose_covariance_world(rotation: FloatArray, cov_tangent: FloatArray) -> FloatArray:
    """GTSAM's Pose3 covariance (body tangent, rotation first) to ROS order (x y z rx ry
    rz) in world axes, as nav_msgs/Odometry carries it."""
    j = np.zeros((6, 6))
    j[:3, 3:] = rotation
    j[3:, :3] = rotation
    return np.asarray(j @ cov_tangent @ j.T, dtype=np.float64)


def quat_wxyz(rotation: gtsam.Rot3) -> FloatArray:
    """(w, x, y, z) of a Rot3 (Eigen's coefficients are x, y, z, w)."""
    x, y, z, w = rotation.toQuaternion().coeffs()  # type: ignore[attr-defined]
    return np.array([w, x, y, z], dtype=np.float64)


def skew(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class KeyframeGraph:
    """Factors for the keyframes at `key_t_ns`, whose first is global keyframe `k0`."""

    def __init__(
        self, streams: Streams, config: FusionConfig, key_t_ns: IntArray, k0: int = 0
    ) -> None:
        self.s = streams
        self.cfg = config
        self.kt = np.asarray(key_t_ns, dtype=np.int64)
        self.k0 = k0
        ext = streams.extrinsics
        self.gnss_lever_m = np.asarray(ext["gnss"].xyz_m, dtype=np.float64)
        self.heading_axis = matrix_of(ext["heading"])[:, 0]
        self.r_base_imu = matrix_of(ext["imu"])
        self.has_abs_yaw = streams.imu_orientation or len(streams.heading.t_ns) > 0
        self.has_tilt = (
            streams.imu_orientation or len(streams.tilt.t_ns) > 0 or streams.imu_preintegration
        )
        self.has_gnss = len(streams.gnss.t_ns) > 0
        self.has_odometry = len(streams.odometry.t_ns) > 1
        self.imu_params = self._imu_params() if streams.imu_preintegration else None
        self._associate()
        if self.has_odometry:
            self._odometry_deltas()
        self._visual_deltas()

    # --- precomputation -------------------------------------------------------------

    def _associate(self) -> None:
        s, cfg = self.s, self.cfg
        tol = int(cfg.gnss_association_s * 1e9)
        self.gnss_at = nearest_within(s.gnss.t_ns, self.kt, tol)
        self.gnss_sigma = safe_sigmas(
            s.gnss.variance_m2, cfg.gnss_floor_m, cfg.gnss_default_sigma_m
        )
        self.heading_at = nearest_within(s.heading.t_ns, self.kt, tol)
        self.tilt_at = nearest_within(s.tilt.t_ns, self.kt, tol)
        # world up in the tilt sensor's axes, R_ws^T e_z with R_ws = Ry(pitch) Rx(roll)
        roll, pitch = s.tilt.roll_rad, s.tilt.pitch_rad
        up_sensor = np.column_stack(
            [-np.sin(pitch), np.sin(roll) * np.cos(pitch), np.cos(roll) * np.cos(pitch)]
        )
        self.tilt_up_base = up_sensor @ matrix_of(s.extrinsics["tilt"]).T
        h = s.heading
        self.heading_ref, self.heading_cov3 = heading_directions(
            h.yaw_rad,
            h.pitch_rad,
            safe_sigmas(h.yaw_variance_rad2, cfg.heading_floor_rad, 3.0, 3.0),
            safe_sigmas(h.pitch_variance_rad2, cfg.heading_floor_rad, 3.0, 3.0),
        )
        self.tilt_sigma = safe_sigmas(
            s.tilt.variance_rad2, cfg.tilt_floor_rad, cfg.tilt_floor_rad, 3.0
        )
        self.imu_at = np.full(len(self.kt), -1, dtype=np.intp)
        if s.imu_orientation:
            valid = np.flatnonzero(np.isfinite(s.imu.quat_wxyz[:, 0]))
            near = nearest_within(s.imu.t_ns[valid], self.kt, tol)
            self.imu_at = np.where(near >= 0, valid[np.maximum(near, 0)], -1)
            q = np.where(np.isfinite(s.imu.quat_wxyz), s.imu.quat_wxyz, [1.0, 0.0, 0.0, 0.0])
            self.imu_rot = Rotation.from_quat(q, scalar_first=True).as_matrix().reshape(-1, 3, 3)
            self.imu_rot_sigma = safe_sigmas(
                s.imu.orientation_variance,
                cfg.imu_orientation_floor_rad,
                cfg.imu_orientation_floor_rad,
                unknown_sigma=3.0,
            )

    def _odometry_deltas(self) -> None:
        """Every interval's odometry delta and its 1-sigma (motion.py)."""
        o, cfg = self.s.odometry, self.cfg
        w = o.angular_velocity_radps
        var = o.twist_variance.copy()
        if self.s.imu_gyro:
            w = self._gyro_at_odometry()
            g = safe_sigmas(
                np.nanmedian(self.s.imu.angular_velocity_variance, axis=0),
                cfg.imu_gyro_noise_floor_radps,
                cfg.imu_gyro_noise_floor_radps,
            )
            var[:, 3:] = g**2 + cfg.imu_gyro_bias_prior_radps**2
        rots, trans, dist, var_dt2, var_max = integrate_segments(
            o.t_ns,
            np.ascontiguousarray(o.velocity_mps),
            np.ascontiguousarray(w),
            np.ascontiguousarray(var),
            self.kt,
        )
        if self.s.odometry_pose:
            end = np.clip(np.searchsorted(o.t_ns, self.kt, side="left"), 0, len(o.t_ns) - 1)
            r_w = Rotation.from_quat(o.quat_wxyz[end], scalar_first=True).as_matrix()
            rots = np.einsum("nji,njk->nik", r_w[:-1], r_w[1:])
            d = o.position_m[end[1:]] - o.position_m[end[:-1]]
            trans = np.einsum("nji,nj->ni", r_w[:-1], d)
            dist = np.linalg.norm(trans, axis=1)
        unknown = var_max >= UNKNOWN_VARIANCE
        var_dt2 = np.where(unknown, 0.0, var_dt2)
        cos_turn = np.clip((np.trace(rots, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        noise = OdometryNoise(
            cfg.odom_translation_fraction,
            cfg.odom_yaw_rad_per_m,
            cfg.odom_yaw_fraction,
            cfg.odom_vertical_fraction,
            cfg.odom_tilt_change_rad,
            cfg.odom_floor_m,
        )
        self.odom_rot, self.odom_trans = rots, trans
        self.odom_sigma = delta_sigmas(noise, dist, np.arccos(cos_turn), var_dt2, unknown)

    def _visual_deltas(self) -> None:
        """VO poses interpolated at the keyframes (lerp, slerp) and their deltas, for the
        intervals inside the VO's span; `vo_ok[j]` marks interval j-1 -> j."""
        vo, cfg = self.s.visual, self.cfg
        n = len(self.kt)
        self.vo_ok = np.zeros(max(n - 1, 0), dtype=bool)
        if len(vo.t_ns) < 2 or n < 2:
            return
        inside = (self.kt >= vo.t_ns[0]) & (self.kt <= vo.t_ns[-1])
        t = np.clip(self.kt, vo.t_ns[0], vo.t_ns[-1])
        rel = (t - vo.t_ns[0]) / 1e9
        rel_vo = (vo.t_ns - vo.t_ns[0]) / 1e9
        rots = Slerp(rel_vo, Rotation.from_quat(vo.quat_wxyz, scalar_first=True))(rel).as_matrix()
        pos = np.column_stack([np.interp(rel, rel_vo, vo.position_m[:, c]) for c in range(3)])
        self.vo_rot = np.einsum("nji,njk->nik", rots[:-1], rots[1:])
        self.vo_trans = np.einsum("nji,nj->ni", rots[:-1], pos[1:] - pos[:-1])
        dist = np.linalg.norm(self.vo_trans, axis=1)
        lin = np.hypot(cfg.vo_translation_fraction * dist, cfg.vo_floor_m)
        ang = np.hypot(cfg.vo_rotation_rad_per_m * dist, cfg.vo_floor_rad)
        self.vo_sigma = np.column_stack([ang, ang, ang, lin, lin, lin])
        self.vo_ok = inside[:-1] & inside[1:]

    def _gyro_at_odometry(self) -> FloatArray:
        """IMU rates in base_link axes at the middle of each odometry sample's hold."""
        o, imu = self.s.odometry, self.s.imu
        w_base = imu.angular_velocity_radps @ self.r_base_imu.T
        t_imu = (imu.t_ns - imu.t_ns[0]) / 1e9
        mid = (np.append((o.t_ns[:-1] + o.t_ns[1:]) / 2, o.t_ns[-1]) - imu.t_ns[0]) / 1e9
        return np.column_stack([np.interp(mid, t_imu, w_base[:, c]) for c in range(3)])

    # --- prior -------------------------------------------------------------------------

    def first(self) -> KeyframeFactors:
        """The first keyframe: its initial pose and a prior fixing the gauge the world frame
        leaves free (position without GNSS; yaw without an absolute yaw source)."""
        out = KeyframeFactors()
        k = self.k0
        yaw_free = self.has_abs_yaw or self.has_gnss  # GNSS positions fix ENU axes
        yaw0 = self.initial_yaw_from_gnss() if self.has_gnss and not self.has_abs_yaw else 0.0
        antenna = self.start_position()
        rot = self.absolute_pose(0, gtsam.Pose3(gtsam.Rot3.Yaw(yaw0), antenna)).rotation()
        base = antenna - rot.matrix() @ self.gnss_lever_m
        pose = self.absolute_pose(0, gtsam.Pose3(rot, base))
        out.values.insert(X(k), pose)
        pos_sigma = 10.0 if self.has_gnss else 1e-3
        yaw_sigma = 3.0 if yaw_free else 1e-3
        tilt_sigma = 0.5 if self.has_tilt else 1e-3
        sigmas = np.array([tilt_sigma, tilt_sigma, yaw_sigma, pos_sigma, pos_sigma, pos_sigma])
        out.graph.add(gtsam.PriorFactorPose3(X(k), pose, diagonal(sigmas)))
        if self.imu_params is not None:
            v0, v_sigma = self.initial_velocity(pose.rotation().matrix())
            out.values.insert(V(k), v0)
            out.values.insert(B(k), gtsam.imuBias.ConstantBias())
            out.graph.add(gtsam.PriorFactorVector(V(k), v0, diagonal(v_sigma)))
            b_sig = np.array(
                [self.cfg.imu_accel_bias_prior_mps2] * 3 + [self.cfg.imu_gyro_bias_prior_radps] * 3
            )
            out.graph.add(
                gtsam.PriorFactorConstantBias(B(k), gtsam.imuBias.ConstantBias(), diagonal(b_sig))
            )
        self._absolute(out, 0, pose, None)
        return out

    def start_position(self) -> FloatArray:
        """The first keyframe's antenna position guess: the world origin without GNSS;
        with GNSS, the track interpolated at its stamp (its nearer end outside it), so
        that a first keyframe without a fix of its own still starts where the fixes are
        (`first` takes the antenna's lever arm off: left on, the first live pose of
        session 13's physics bag replayed sat 1.63 m high, the antenna's height). The ENU
        origin may lie kilometres away (a map origin from the topic map): a guess and a
        weak prior there sat hundreds of sigma from the fixes and bent the track."""
        g = self.s.gnss
        if not self.has_gnss:
            return np.zeros(3)
        t = float(self.kt[0])
        return np.array([np.interp(t, g.t_ns, g.enu_m[:, c]) for c in range(3)])

    def initial_velocity(self, r_world_base: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The first keyframe's world velocity and its 1-sigma per axis, for IMU
        preintegration: the odometry's body velocity turned into the world; without
        odometry, the least-squares slope of the GNSS track over its first
        `initial_velocity_window_s` (a rig that is already moving when the recording
        starts: a zero-velocity prior would hold the whole track back); with neither,
        at rest within `unmodelled_speed_mps`."""
        cfg = self.cfg
        if self.has_odometry:
            return self.world_velocity(int(self.kt[0]), r_world_base), np.full(3, 0.05)
        g = self.s.gnss
        t_s = (g.t_ns - self.kt[0]) / 1e9
        near = np.flatnonzero(
            (t_s >= -cfg.gnss_association_s) & (t_s <= cfg.initial_velocity_window_s)
        )
        spread_s2 = float(np.sum((t_s[near] - t_s[near].mean()) ** 2)) if near.size > 2 else 0.0
        if spread_s2 <= 0.0:
            return np.zeros(3), np.full(3, cfg.unmodelled_speed_mps)
        dt = t_s[near] - t_s[near].mean()
        slope = dt @ (g.enu_m[near] - g.enu_m[near].mean(axis=0)) / spread_s2
        sigma = np.median(self.gnss_sigma[near], axis=0) / np.sqrt(spread_s2)
        return np.asarray(slope, dtype=np.float64), np.maximum(sigma, cfg.odom_velocity_floor_mps)

    def initial_yaw_from_gnss(self) -> float:
        """The first keyframe's yaw when only GNSS positions fix it: the direction of the
        GNSS track over its first `initial_yaw_baseline_m`, less the direction the odometry
        drove meanwhile in its own first frame (0 without odometry or that much motion)."""
        g, o = self.s.gnss, self.s.odometry
        away = np.flatnonzero(
            np.linalg.norm(g.enu_m - g.enu_m[0], axis=1) >= self.cfg.initial_yaw_baseline_m
        )
        if not self.has_odometry or away.size == 0:
            return 0.0
        t1 = int(g.t_ns[away[0]])
        if self.s.odometry_pose:
            i0, i1 = np.clip(np.searchsorted(o.t_ns, [int(self.kt[0]), t1]), 0, len(o.t_ns) - 1)
            r0 = gtsam.Rot3.Quaternion(*o.quat_wxyz[i0]).matrix()
            drove = r0.T @ (o.position_m[i1] - o.position_m[i0])
        else:
            keys = np.array([int(self.kt[0]), t1], dtype=np.int64)
            _, trans, _, _, _ = integrate_segments(
                o.t_ns,
                np.ascontiguousarray(o.velocity_mps),
                np.ascontiguousarray(o.angular_velocity_radps),
                np.ascontiguousarray(o.twist_variance),
                keys,
            )
            drove = trans[0]
        track = g.enu_m[away[0]] - g.enu_m[0]
        return float(np.arctan2(track[1], track[0]) - np.arctan2(drove[1], drove[0]))

    # --- one keyframe -----------------------------------------------------------------

    def next(
        self, j: int, prev: gtsam.Values, prev_cov_tangent: FloatArray, reanchor: bool = False
    ) -> KeyframeFactors:
        """Keyframe j of this run (global k0 + j): the motion factor from j-1 (whose
        estimate is in `prev` and whose 6 x 6 covariance, Pose3 tangent, is
        `prev_cov_tangent`) and the absolute factors, with a predicted initial value.
        The GNSS gate compares a fix with the predicted position and its covariance: the
        previous position's, its heading error swung over the step (R [d]x P_rot [d]x^T
        R^T), and the motion's. With `reanchor` (`GnssLockout`) a fix the gate rejects is
        taken, and the step's odometry and visual-odometry factors are loosened to the
        unmodelled bounds instead (IMU preintegration is not)."""
        out = KeyframeFactors()
        k = self.k0 + j
        pose_prev = prev.atPose3(X(k - 1))
        delta, motion_var = self._motion(out, j, k, prev)
        r = pose_prev.rotation().matrix()
        dx = skew(np.asarray(delta.translation(), dtype=np.float64))
        swing = r @ dx @ prev_cov_tangent[:3, :3] @ dx.T @ r.T
        pred_cov = r @ prev_cov_tangent[3:, 3:] @ r.T + swing + motion_var
        predicted = pose_prev.compose(delta)
        gate: FloatArray | None = pred_cov
        if reanchor and self._gnss_gated(j, predicted, pred_cov):
            out = KeyframeFactors()
            self._motion(out, j, k, prev, loose=True)
            gate = None
        out.values.insert(X(k), self.absolute_pose(j, predicted))
        self._absolute(out, j, predicted, gate)
        out.predicted_position_cov = pred_cov
        return out

    def _unmodelled_sigmas(self, j: int) -> FloatArray:
        """Pose3 tangent sigmas of the motion no sensor measured from j-1 to j."""
        dt = (self.kt[j] - self.kt[j - 1]) / 1e9
        turn, move = self.cfg.unmodelled_turn_radps * dt, self.cfg.unmodelled_speed_mps * dt
        return np.maximum(np.array([turn] * 3 + [move] * 3), 1e-3)

    def _motion(
        self, out: KeyframeFactors, j: int, k: int, prev: gtsam.Values, loose: bool = False
    ) -> tuple[gtsam.Pose3, FloatArray]:
        """Adds the motion factor(s), `loose` to no tighter than the unmodelled bounds;
        returns the predicted delta and its translation variance in world axes (for the
        GNSS gate)."""
        r_prev = prev.atPose3(X(k - 1)).rotation().matrix()
        floor = self._unmodelled_sigmas(j) if loose else 0.0
        if self.has_odometry:
            delta = gtsam.Pose3(gtsam.Rot3(self.odom_rot[j - 1]), self.odom_trans[j - 1])
            sigmas = np.maximum(self.odom_sigma[j - 1], floor)
            out.graph.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), delta, diagonal(sigmas)))
        else:
            delta = gtsam.Pose3()
            sigmas = self._unmodelled_sigmas(j)
            if self.imu_params is None:
                out.graph.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), delta, diagonal(sigmas)))
        if self.vo_ok.size and self.vo_ok[j - 1]:
            vo = gtsam.Pose3(gtsam.Rot3(self.vo_rot[j - 1]), self.vo_trans[j - 1])
            vo_sigmas = np.maximum(self.vo_sigma[j - 1], floor)
            out.graph.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), vo, diagonal(vo_sigmas)))
            if not self.has_odometry:
                delta, sigmas = vo, self.vo_sigma[j - 1]
        if self.imu_params is not None:
            delta = self._imu(out, j, k, prev, delta, self.imu_params)
        var_world = r_prev @ np.diag(sigmas[3:] ** 2) @ r_prev.T
        return delta, var_world

    # --- IMU --------------------------------------------------------------------------

    def _imu_params(self) -> gtsam.PreintegrationCombinedParams:
        cfg, imu = self.cfg, self.s.imu
        p = gtsam.PreintegrationCombinedParams.MakeSharedU(cfg.gravity_mps2)
        acc = safe_sigmas(
            np.nanmedian(imu.linear_acceleration_variance, axis=0),
            cfg.imu_accel_noise_floor_mps2,
            cfg.imu_accel_noise_floor_mps2,
        )
        gyr = safe_sigmas(
            np.nanmedian(imu.angular_velocity_variance, axis=0),
            cfg.imu_gyro_noise_floor_radps,
            cfg.imu_gyro_noise_floor_radps,
        )
        # message variances are per sample; preintegration wants continuous-time densities
        span_s = max((int(imu.t_ns[-1]) - int(imu.t_ns[0])) / 1e9, 1e-3)
        rate_hz = max(len(imu.t_ns) - 1, 1) / span_s
        p.setAccelerometerCovariance(np.diag(acc**2 / rate_hz))
        p.setGyroscopeCovariance(np.diag(gyr**2 / rate_hz))
        p.setIntegrationCovariance(np.eye(3) * 1e-8)
        p.setBiasAccCovariance(np.eye(3) * cfg.imu_accel_bias_walk_mps2**2)
        p.setBiasOmegaCovariance(np.eye(3) * cfg.imu_gyro_bias_walk_radps**2)
        ext = self.s.extrinsics["imu"]
        p.setBodyPSensor(gtsam.Pose3(gtsam.Rot3(self.r_base_imu), gtsam.Point3(*ext.xyz_m)))
        return p

    def _imu(
        self,
        out: KeyframeFactors,
        j: int,
        k: int,
        prev: gtsam.Values,
        odom_delta: gtsam.Pose3,
        params: gtsam.PreintegrationCombinedParams,
    ) -> gtsam.Pose3:
        imu = self.s.imu
        bias = prev.atConstantBias(B(k - 1))
        pim = gtsam.PreintegratedCombinedMeasurements(params, bias)
        idx, dt = pieces(imu.t_ns, int(self.kt[j - 1]), int(self.kt[j]))
        acc, gyr = imu.linear_acceleration_mps2, imu.angular_velocity_radps
        for i, d in zip(idx, dt, strict=True):
            if d > 0.0:
                pim.integrateMeasurement(acc[i], gyr[i], d)
        out.graph.add(gtsam.CombinedImuFactor(X(k - 1), V(k - 1), X(k), V(k), B(k - 1), B(k), pim))
        pose_prev = prev.atPose3(X(k - 1))
        nav = pim.predict(gtsam.NavState(pose_prev, prev.atVector(V(k - 1))), bias)
        delta = odom_delta if self.has_odometry else pose_prev.between(nav.pose())
        if self.has_odometry:
            r_k = pose_prev.compose(delta).rotation().matrix()
            out.values.insert(V(k), self.world_velocity(int(self.kt[j]), r_k))
        else:
            out.values.insert(V(k), nav.velocity())
        out.values.insert(B(k), bias)
        if self.has_odometry and not self.s.odometry_pose:
            self._body_velocity(out, k, int(self.kt[j]))
        return delta

    def _body_velocity(self, out: KeyframeFactors, k: int, t_ns: int) -> None:
        """The odometry's body velocity at keyframe k: R_k^T v_k = v_body (CustomFactor;
        Jacobians [R^T v]x for a right rotation perturbation and R^T for v)."""
        o = self.s.odometry
        i = int(np.clip(np.searchsorted(o.t_ns, t_ns, side="right") - 1, 0, len(o.t_ns) - 1))
        measured = o.velocity_mps[i].copy()
        var = o.twist_variance[i, :3]
        floor = self.cfg.odom_velocity_floor_mps
        sig = np.where(
            var >= UNKNOWN_VARIANCE, self.cfg.unmodelled_speed_mps, safe_sigmas(var, floor, floor)
        )

        def error(
            this: gtsam.CustomFactor, values: gtsam.Values, jac: list[FloatArray] | None
        ) -> FloatArray:
            pose = values.atPose3(this.keys()[0])
            vel = values.atVector(this.keys()[1])
            r = pose.rotation().matrix()
            body = r.T @ vel
            if jac is not None:
                jac[0] = np.hstack([skew(body), np.zeros((3, 3))])
                jac[1] = r.T
            return np.asarray(body - measured, dtype=np.float64)

        out.graph.add(gtsam.CustomFactor(diagonal(sig), [X(k), V(k)], error))

    def world_velocity(self, t_ns: int, r_world_base: FloatArray) -> FloatArray:
        o = self.s.odometry
        if not self.has_odometry:
            return np.zeros(3)
        i = int(np.clip(np.searchsorted(o.t_ns, t_ns, side="right") - 1, 0, len(o.t_ns) - 1))
        return np.asarray(r_world_base @ o.velocity_mps[i], dtype=np.float64)

    # --- absolute factors ---------------------------------------------------------------

    def absolute_pose(self, j: int, guess: gtsam.Pose3) -> gtsam.Pose3:
        """`guess` with what absolute sensors at keyframe j say: IMU orientation, heading
        yaw, tilt roll/pitch, GNSS position (antenna lever arm removed)."""
        s = self.s
        i = int(self.imu_at[j])
        if i >= 0:
            rot = gtsam.Rot3(self.imu_rot[i])
        else:
            yaw, pitch, roll = guess.rotation().ypr()
            h, t = int(self.heading_at[j]), int(self.tilt_at[j])
            if h >= 0:
                yaw = s.heading.yaw_rad[h]
            if t >= 0:
                pitch, roll = s.tilt.pitch_rad[t], s.tilt.roll_rad[t]
            rot = gtsam.Rot3.Ypr(yaw, pitch, roll)
        pos = np.asarray(guess.translation(), dtype=np.float64)
        g = int(self.gnss_at[j])
        if g >= 0:
            pos = s.gnss.enu_m[g] - rot.matrix() @ self.gnss_lever_m
        return gtsam.Pose3(rot, pos)

    def _gnss_gated(self, j: int, predicted: gtsam.Pose3, pred_cov: FloatArray) -> bool:
        """Whether keyframe j has a fix and the gate rejects it: farther from the
        predicted antenna than the chi-square 99.9 % bound of the fix's and the
        prediction's covariance."""
        g = int(self.gnss_at[j])
        if g < 0:
            return False
        sig = self.gnss_sigma[g]
        antenna = np.asarray(predicted.transformFrom(self.gnss_lever_m), dtype=np.float64)
        residual = self.s.gnss.enu_m[g] - antenna
        return bool(mahalanobis2(residual, np.diag(sig**2) + pred_cov) > CHI2_999[3])

    def _absolute(
        self, out: KeyframeFactors, j: int, predicted: gtsam.Pose3, pred_cov: FloatArray | None
    ) -> None:
        """Adds the absolute factors; the fix through the gate unless `pred_cov` is None."""
        s, cfg = self.s, self.cfg
        k = self.k0 + j
        g = int(self.gnss_at[j])
        if g >= 0:
            sig = self.gnss_sigma[g]
            if pred_cov is not None and self._gnss_gated(j, predicted, pred_cov):
                out.gnss_rejected += 1
            else:
                model = huber(diagonal(sig), cfg.huber_k)
                if np.any(self.gnss_lever_m != 0.0):
                    out.graph.add(
                        gtsam.GPSFactorArm(X(k), s.gnss.enu_m[g], self.gnss_lever_m, model)
                    )
                else:
                    out.graph.add(gtsam.GPSFactor(X(k), s.gnss.enu_m[g], model))
                out.gnss_sigma_m = sig
        h = int(self.heading_at[j])
        if h >= 0:
            out.graph.add(self._heading_factor(k, h))
        t = int(self.tilt_at[j])
        if t >= 0:
            out.graph.add(
                gtsam.AttitudeFactorPose3(
                    X(k),
                    gtsam.Unit3(UP),
                    gtsam.noiseModel.Isotropic.Sigma(2, float(self.tilt_sigma[t])),
                    gtsam.Unit3(self.tilt_up_base[t]),
                )
            )
        i = int(self.imu_at[j])
        if i >= 0:
            out.graph.add(
                gtsam.PoseRotationPrior3D(
                    X(k), gtsam.Rot3(self.imu_rot[i]), diagonal(self.imu_rot_sigma[i])
                )
            )
        if not self.has_tilt:
            level = gtsam.noiseModel.Isotropic.Sigma(2, cfg.ground_tilt_sigma_rad)
            out.graph.add(gtsam.AttitudeFactorPose3(X(k), gtsam.Unit3(UP), level, gtsam.Unit3(UP)))

    def _heading_factor(self, k: int, h: int) -> gtsam.NonlinearFactor:
        ref, cov3 = self.heading_ref[h], self.heading_cov3[h]
        unit = gtsam.Unit3(ref)
        basis = unit.basis()
        cov2 = basis.T @ cov3 @ basis + np.eye(2) * 1e-12
        return gtsam.AttitudeFactorPose3(
            X(k), unit, gtsam.noiseModel.Gaussian.Covariance(cov2), gtsam.Unit3(self.heading_axis)
        )


def heading_directions(
    yaw_rad: FloatArray,
    pitch_rad: FloatArray,
    sigma_yaw_rad: FloatArray,
    sigma_pitch_rad: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The antenna baseline's world directions (N, 3) for yaw and pitch (R = Rz(yaw)
    Ry(pitch) applied to x), and their 3 x 3 covariances (N, 3, 3): the yaw error (scaled
    by cos pitch) along the horizontal normal plus the pitch error along the vertical one.
    Projected on a Unit3 tangent basis this is the 2-DoF attitude factor's covariance."""
    cy, sy, cp, sp = np.cos(yaw_rad), np.sin(yaw_rad), np.cos(pitch_rad), np.sin(pitch_rad)
    ref = np.column_stack([cy * cp, sy * cp, -sp])
    horizontal = np.column_stack([-sy, cy, np.zeros_like(cy)])
    vertical = np.column_stack([-cy * sp, -sy * sp, -cp])
    a = (sigma_yaw_rad * cp)[:, None, None] * horizontal[:, :, None] * horizontal[:, None, :]
    a = a * (sigma_yaw_rad * cp)[:, None, None]
    b = (sigma_pitch_rad**2)[:, None, None] * vertical[:, :, None] * vertical[:, None, :]
    return ref, a + b
