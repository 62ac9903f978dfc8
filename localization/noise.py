"""Noise models from message covariances, made safe for GTSAM.

A message may carry a zero covariance ("perfect", which makes GTSAM throw
IndeterminantLinearSystem when nothing else constrains the variable, and makes
any other factor irrelevant), -1 in element 0 ("not provided", as the ROS
message documentation says) or a huge variance ("this axis is unknown", as
robot_localization's bags and our orientation-only Imu messages do). Every
covariance therefore passes through `safe_sigmas`: a variance below the floor
is raised to it, a missing or non-finite one takes the sensor's default, and an
unknown axis is capped at `unknown_sigma`, so that the factor still says
nothing useful about it but the linear system stays well conditioned.
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: chi-square 99.9 % quantiles by degrees of freedom: the Mahalanobis gate.
CHI2_999 = {1: 10.83, 2: 13.82, 3: 16.27, 6: 22.46}


def safe_sigmas(
    variances: ArrayLike,
    floor_sigma: ArrayLike,
    default_sigma: ArrayLike,
    unknown_sigma: float = 1e3,
) -> FloatArray:
    """1-sigma per axis from variances: floored, defaulted when missing (negative or
    NaN), and capped at `unknown_sigma`."""
    var = np.asarray(variances, dtype=np.float64)
    floor = np.broadcast_to(np.asarray(floor_sigma, dtype=np.float64), var.shape)
    default = np.broadcast_to(np.asarray(default_sigma, dtype=np.float64), var.shape)
    missing = ~np.isfinite(var) | (var < 0.0)
    sigma = np.sqrt(np.where(missing, default**2, var))
    return np.asarray(np.clip(np.maximum(sigma, floor), 0.0, unknown_sigma), dtype=np.float64)


def covariance_diagonals(rows: Sequence[Sequence[float]], size: int) -> FloatArray:
    """The diagonals (N, size) of row-major `size` x `size` covariances (ROS message
    arrays); a row whose element 0 is -1 ("not provided") becomes all -1."""
    if len(rows) == 0:
        return np.zeros((0, size))
    c = np.asarray(rows, dtype=np.float64).reshape(len(rows), size * size)
    d = c[:, :: size + 1].copy()
    d[c[:, 0] == -1.0] = -1.0
    return d


def diagonal(sigmas: ArrayLike) -> gtsam.noiseModel.Diagonal:
    return gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=np.float64))


def huber(model: gtsam.noiseModel.Base, k: float) -> gtsam.noiseModel.Robust:
    """A Huber M-estimator around `model`: quadratic within k sigma, linear beyond, so
    that one multipath fix cannot drag the trajectory."""
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), model)


def mahalanobis2(residual: ArrayLike, covariance: ArrayLike) -> float:
    """r^T C^-1 r, the squared Mahalanobis distance used to gate measurements (3 x 3
    by the adjugate, the hot path of the GNSS gate; other sizes by a solve)."""
    r = np.asarray(residual, dtype=np.float64)
    c = np.asarray(covariance, dtype=np.float64)
    if r.shape != (3,):
        return float(r @ np.linalg.solve(c, r))
    a, b, cc = c[0].tolist()
    _, e, f = c[1].tolist()
    i = float(c[2, 2])
    adj = (
        e * i - f * f,
        cc * f - b * i,
        b * f - cc * e,
        a * i - cc * cc,
        b * cc - a * f,
        a * e - b * b,
    )
    det = a * adj[0] + b * adj[1] + cc * adj[2]
    x, y, z = r.tolist()
    quad = (
        adj[0] * x * x
        + adj[3] * y * y
        + adj[5] * z * z
        + 2 * (adj[1] * x * y + adj[2] * x * z + adj[4] * y * z)
    )
    return float(quad / det)
