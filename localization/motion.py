"""Relative motion between keyframes from wheel odometry: twist integration
(or pose deltas) and the noise of the result.

A twist sample holds from its stamp to the next (zero-order hold, as a wheel
controller publishes). The rotation integrates the odometry's angular velocity,
or the IMU gyro when it is fused (3-D: roll and pitch rates too); the
translation integrates the body velocity turned by that rotation, so a climb
appears as the pitch the attitude sensors give the keyframes.

Noise: wheel odometry errors are dominated by slip and scale, so the 1-sigma
translation error grows with the distance driven (`odom_translation_fraction`)
and the yaw error with distance and with the angle turned (skid steering); the
message's own twist covariance adds its white-noise share. Axes the message
marks unknown (variance of 1e3 or more, as robot_localization's bags and our
`/wheel_odom` do for z) take `odom_vertical_fraction` of the distance, a bound
terrain allows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

UNKNOWN_VARIANCE = 1e3  # a message variance this large means "not measured"


@njit(cache=True)
def _rodrigues(rv: FloatArray) -> FloatArray:
    theta = np.sqrt(rv[0] ** 2 + rv[1] ** 2 + rv[2] ** 2)
    k = np.zeros((3, 3))
    k[0, 1], k[0, 2], k[1, 0] = -rv[2], rv[1], rv[2]
    k[1, 2], k[2, 0], k[2, 1] = -rv[0], -rv[1], rv[0]
    if theta < 1e-12:
        return np.eye(3) + k
    a = np.sin(theta) / theta
    b = (1.0 - np.cos(theta)) / theta**2
    return np.eye(3) + a * k + b * (k @ k)


def pieces(t_ns: IntArray, t0_ns: int, t1_ns: int) -> tuple[NDArray[np.intp], FloatArray]:
    """Indices of the samples active within [t0, t1] and each one's duration there
    (sample i holds from t_i to t_{i+1}; the last one holds to t1)."""
    a = max(int(np.searchsorted(t_ns, t0_ns, side="right")) - 1, 0)
    b = int(np.searchsorted(t_ns, t1_ns, side="left"))
    idx = np.arange(a, max(b, a + 1))
    start = np.maximum(t_ns[idx], t0_ns)
    end = np.append(t_ns[idx[1:]], t1_ns)
    end = np.minimum(end, t1_ns)
    return idx, np.maximum(end - start, 0).astype(np.float64) / 1e9


@njit(cache=True)
def integrate_segments(
    t_ns: IntArray,
    velocity_mps: FloatArray,
    angular_velocity_radps: FloatArray,
    variance: FloatArray,
    key_t_ns: IntArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Twist integration over every keyframe interval [key_t[j-1], key_t[j]] at once, over
    the pieces of `pieces`; each piece moves on the chord at its mid-rotation (second
    order in the turn). Returns per interval: R (M-1, 3, 3), p (M-1, 3), distance driven,
    sum(var dt^2) per twist axis (M-1, 6) and the largest variance per axis (M-1, 6),
    which flags axes the message does not measure."""
    m = key_t_ns.shape[0] - 1
    rots = np.zeros((max(m, 0), 3, 3))
    trans = np.zeros((max(m, 0), 3))
    dist = np.zeros(max(m, 0))
    var_dt2 = np.zeros((max(m, 0), 6))
    var_max = np.zeros((max(m, 0), 6))
    n = t_ns.shape[0]
    i = 0
    for j in range(m):
        a, b = key_t_ns[j], key_t_ns[j + 1]
        while i + 1 < n and t_ns[i + 1] <= a:
            i += 1
        r = np.eye(3)
        p = np.zeros(3)
        k = i
        while k < n:
            start = max(t_ns[k], a)
            end = b if k + 1 >= n else min(t_ns[k + 1], b)
            if end > start:
                dt = (end - start) / 1e9
                half = _rodrigues(angular_velocity_radps[k] * (0.5 * dt))
                p = p + (r @ half) @ (velocity_mps[k] * dt)
                r = r @ _rodrigues(angular_velocity_radps[k] * dt)
                dist[j] += np.sqrt(np.sum(velocity_mps[k] ** 2)) * dt
                var_dt2[j] += variance[k] * dt * dt
                var_max[j] = np.maximum(var_max[j], variance[k])
            if k + 1 >= n or t_ns[k + 1] >= b:
                break
            k += 1
        rots[j] = r
        trans[j] = p
    return rots, trans, dist, var_dt2, var_max


@dataclass(frozen=True)
class OdometryNoise:
    """Odometry error growth; see the module docstring."""

    translation_fraction: float = 0.03  # 1-sigma per metre driven
    yaw_rad_per_m: float = 0.002
    yaw_fraction: float = 0.03  # per radian turned
    unknown_fraction: float = 0.3  # unmeasured translation axes: slopes up to ~17 deg
    tilt_change_rad: float = 0.05  # unmeasured roll/pitch change between keyframes
    floor_m: float = 0.002
    floor_rad: float = 1e-4


def delta_sigmas(
    noise: OdometryNoise,
    distance_m: FloatArray,
    turned_rad: FloatArray,
    twist_var_dt2: FloatArray,
    unknown: NDArray[np.bool_],
) -> FloatArray:
    """1-sigma of keyframe-to-keyframe odometry deltas, (M, 6) in GTSAM's Pose3 tangent
    order (rx ry rz x y z). `twist_var_dt2` is sum(var_i dt_i^2) per twist axis (vx vy vz
    wx wy wz), (M, 6); `unknown` flags twist axes the message does not measure (its
    variances are then left out of `twist_var_dt2` by the caller)."""
    d = np.asarray(distance_m, dtype=np.float64)[:, None]
    trans = np.hypot(noise.translation_fraction * d, noise.floor_m)
    yaw = np.maximum(
        np.maximum(noise.yaw_rad_per_m * d, noise.yaw_fraction * np.asarray(turned_rad)[:, None]),
        noise.floor_rad,
    )
    lin = np.sqrt(trans**2 + twist_var_dt2[:, :3])
    lin = np.where(unknown[:, :3], np.hypot(noise.unknown_fraction * d, trans), lin)
    base = np.concatenate([np.full((len(d), 2), noise.floor_rad), yaw], axis=1)
    rot = np.sqrt(base**2 + twist_var_dt2[:, 3:])
    rot = np.where(unknown[:, 3:], noise.tilt_change_rad, rot)
    return np.concatenate([rot, lin], axis=1)
