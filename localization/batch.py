"""Batch fusion of a SensorSet: keyframes over the whole recording, every
keyframe's factors (graph.KeyframeGraph), one Levenberg-Marquardt solve, and
marginal covariances at the keyframes asked for.

The result is expressed in the world frame `sensor_set` documents: origin at
the first fused position, axes of the absolute orientation sensor (or ENU with
GNSS, or the first pose's).
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.errors import FusionError
from sunsync.localization.fusion import FusedTrajectory, FusionConfig, lm_params
from sunsync.localization.graph import GnssLockout, KeyframeGraph, X, pose_covariance_world
from sunsync.localization.keyframes import select_keyframes_all
from sunsync.localization.marginals import marginals_at
from sunsync.localization.streams import Streams, nearest_within

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def candidates(streams: Streams) -> tuple[IntArray, FloatArray, str]:
    """Keyframe candidate stamps, the speed at each, and the stream they come from: the
    odometry, else the IMU (preintegration), else GNSS fixes."""
    o = streams.odometry
    if len(o.t_ns) > 1:
        if streams.odometry_pose:
            step = np.linalg.norm(np.diff(o.position_m, axis=0), axis=1)
            dt = np.maximum(np.diff(o.t_ns) / 1e9, 1e-9)
            speed = np.concatenate([[0.0], step / dt])
        else:
            speed = np.linalg.norm(o.velocity_mps, axis=1)
        return o.t_ns, speed, "odometry"
    if len(streams.visual.t_ns) > 1:
        v = streams.visual
        step = np.linalg.norm(np.diff(v.position_m, axis=0), axis=1)
        dt = np.maximum(np.diff(v.t_ns) / 1e9, 1e-9)
        return v.t_ns, np.concatenate([[0.0], step / dt]), "visual odometry"
    if streams.imu_preintegration:
        t = streams.imu.t_ns
        return t, np.full(len(t), np.inf), "IMU"
    g = streams.gnss
    if len(g.t_ns) > 1:
        step = np.linalg.norm(np.diff(g.enu_m, axis=0), axis=1)
        dt = np.maximum(np.diff(g.t_ns) / 1e9, 1e-9)
        return g.t_ns, np.concatenate([[np.inf], step / dt]), "GNSS"
    return np.zeros(0, dtype=np.int64), np.zeros(0), "none"


def check_enough(streams: Streams, config: FusionConfig) -> tuple[IntArray, FloatArray]:
    """The candidates, or FusionError saying what was found and what fusion needs."""
    t, speed, source = candidates(streams)
    span_s = (int(t[-1]) - int(t[0])) / 1e9 if len(t) else 0.0
    if len(t) < config.min_samples or span_s < config.min_span_s:
        found = (
            f"odometry {len(streams.odometry.t_ns)} messages, IMU {len(streams.imu.t_ns)} "
            f"(preintegration {'on' if streams.imu_preintegration else 'off'}), GNSS "
            f"{len(streams.gnss.t_ns)} fixes; the densest motion source ({source}) has "
            f"{len(t)} samples over {span_s:.2f} s"
        )
        raise FusionError(
            f"too little data to fuse: {found}; fusion needs at least {config.min_samples} "
            f"odometry, IMU (angular_velocity and linear_acceleration) or GNSS samples over "
            f"{config.min_span_s} s: map those topics or use a longer recording"
        )
    return t, speed


def keyframe_stamps(streams: Streams, config: FusionConfig) -> IntArray:
    t, speed = check_enough(streams, config)
    assoc_ns = int(config.gnss_association_s * 1e9)
    # without GNSS every candidate is as good as any other
    anchored = (
        nearest_within(streams.gnss.t_ns, t, assoc_ns) >= 0
        if len(streams.gnss.t_ns)
        else np.ones(len(t), dtype=np.bool_)
    )
    keys = select_keyframes_all(
        t,
        speed,
        anchored,
        config.moving_speed_mps,
        int(1e9 / config.keyframe_rate_hz),
        int(config.heartbeat_s * 1e9),
    )
    return np.asarray(t[keys], dtype=np.int64)


def build_graph(
    streams: Streams, config: FusionConfig, keyframe_t_ns: IntArray
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values, int]:
    """Every keyframe's factors and the predicted initial values; also the number of
    GNSS fixes the gate rejected. The gate's previous-pose covariance is tracked
    roughly: a fix resets the position variance to the fix's, motion adds to it."""
    builder = KeyframeGraph(streams, config, keyframe_t_ns)
    first = builder.first()
    graph, values = first.graph, first.values
    rot_var = (config.heading_floor_rad * 10) ** 2 if builder.has_abs_yaw else 4.0
    tilt_var = config.odom_tilt_change_rad**2
    pos_var = 100.0 if builder.has_gnss else 0.0
    if first.gnss_sigma_m is not None:
        pos_var = float(np.max(first.gnss_sigma_m) ** 2)
    rejected = 0
    lockout = GnssLockout(config.gnss_lockout_fixes)
    for k in range(1, len(keyframe_t_ns)):
        cov = np.diag([tilt_var, tilt_var, rot_var, pos_var, pos_var, pos_var])
        f = builder.next(k, values, cov, lockout.reanchor)
        lockout.saw(f)
        graph.push_back(f.graph)
        values.insert(f.values)
        rejected += f.gnss_rejected
        if f.gnss_sigma_m is not None:
            pos_var = float(np.max(f.gnss_sigma_m) ** 2)
        elif f.predicted_position_cov is not None:
            pos_var = float(np.max(np.diag(f.predicted_position_cov)))
    return graph, values, rejected


def fuse_streams(
    streams: Streams,
    config: FusionConfig,
    covariance_t_ns: Sequence[int] | None = None,
) -> FusedTrajectory:
    """Batch LM over all keyframes. Covariances are computed at the keyframes nearest
    `covariance_t_ns` (None: every keyframe; an empty sequence: none)."""
    kt = keyframe_stamps(streams, config)
    graph, values, _ = build_graph(streams, config, kt)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, lm_params(config, 50)).optimize()
    return extract(result, kt, streams, graph, covariance_t_ns)


def extract(
    result: gtsam.Values,
    kt: IntArray,
    streams: Streams,
    graph: gtsam.NonlinearFactorGraph,
    covariance_t_ns: Sequence[int] | None,
) -> FusedTrajectory:
    """Poses and requested covariances, shifted so the first position is the origin."""
    n = len(kt)
    pos = np.array([result.atPose3(X(k)).translation() for k in range(n)], dtype=np.float64)
    rot = np.array([result.atPose3(X(k)).rotation().matrix() for k in range(n)])
    cov = np.full((n, 6, 6), np.nan)
    if covariance_t_ns is None:
        wanted = np.arange(n)
    else:
        q = np.asarray(covariance_t_ns, dtype=np.int64)
        wanted = np.unique(np.clip(np.searchsorted(kt, q), 0, n - 1)) if len(q) else q
    if len(wanted):
        marginals = marginals_at(graph, result)
        for k in wanted:
            cov[k] = pose_covariance_world(rot[k], marginals.marginalCovariance(X(int(k))))
    sigma = np.sqrt(np.diagonal(cov[:, :3, :3], axis1=1, axis2=2))
    origin = pos[0].copy()
    has_gnss = len(streams.gnss.t_ns) > 0
    return FusedTrajectory(
        kt,
        pos - origin,
        Rotation.from_matrix(rot).as_quat(scalar_first=True),
        sigma,
        frame_id="odom",
        pose_covariance=cov,
        origin_enu_m=(float(origin[0]), float(origin[1]), float(origin[2])) if has_gnss else None,
    )
