"""Rotations as unit quaternions and closed-form trajectory alignment.

Quaternions are `(w, x, y, z)` (`quat_wxyz`), Hamilton convention, as in
`sunsync.datasets.records`. Every function works on stacks of them, shape
(N, 4), vectorised; there is no Python loop over poses.

Alignment is least squares on corresponding positions, in closed form:
- SE(3) and Sim(3): Umeyama, "Least-squares estimation of transformation
  parameters between two point patterns", IEEE TPAMI 13(4), 1991, eqs. (34)-(42).
- 4-DoF (position + yaw): the same problem with the rotation restricted to the
  z axis. Rotation about z leaves z unchanged, so the rotation angle is the 2-D
  Procrustes solution on the x-y parts, theta = atan2(C_yx - C_xy, C_xx + C_yy)
  with C the cross-covariance of the centred x-y positions (reference times
  source), and the translation is mean(dst) - R mean(src), as in Umeyama.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import SunsyncError

Array = NDArray[np.float64]


class Alignment(enum.Enum):
    """How the estimate is aligned onto the reference before APE."""

    NONE = "none"
    SE3 = "se3"  # rotation + translation (evo --align)
    SIM3 = "sim3"  # rotation + translation + scale (evo --align --correct_scale)
    POSYAW = "posyaw"  # translation + rotation about z (4 DoF, gravity-aligned odometry)


@dataclass(frozen=True)
class SimTransform:
    """x -> scale * rotation @ x + translation_m (T_ref_est for an alignment)."""

    rotation: Array  # (3, 3), proper rotation
    translation_m: Array  # (3,)
    scale: float = 1.0

    @staticmethod
    def identity() -> SimTransform:
        return SimTransform(np.eye(3), np.zeros(3), 1.0)

    def apply_positions(self, positions_m: Array) -> Array:
        """Transform (N, 3) positions."""
        return self.scale * (np.asarray(positions_m) @ self.rotation.T) + self.translation_m

    def apply_quats(self, quat_wxyz: Array) -> Array:
        """Rotate (N, 4) orientations: q' = q_rotation * q."""
        q_rot = matrix_to_quat(self.rotation[None])[0]
        return quat_multiply(np.broadcast_to(q_rot, np.shape(quat_wxyz)), quat_wxyz)

    def as_dict(self) -> dict[str, object]:
        return {
            "rotation": self.rotation.tolist(),
            "translation_m": self.translation_m.tolist(),
            "scale": float(self.scale),
        }


# --- quaternions -------------------------------------------------------------


def quat_normalize(quat_wxyz: Array) -> Array:
    """Unit quaternions, each row divided by its norm."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_conjugate(quat_wxyz: Array) -> Array:
    q = np.asarray(quat_wxyz, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_multiply(a_wxyz: Array, b_wxyz: Array) -> Array:
    """Hamilton product a * b, row by row."""
    a = np.asarray(a_wxyz, dtype=np.float64)
    b = np.asarray(b_wxyz, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_to_matrix(quat_wxyz: Array) -> Array:
    """(N, 3, 3) rotation matrices of (N, 4) quaternions (normalised first)."""
    w, x, y, z = np.moveaxis(quat_normalize(quat_wxyz), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(rotation: Array) -> Array:
    """(N, 4) unit quaternions, w >= 0, of (N, 3, 3) rotation matrices."""
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(np.asarray(rotation, dtype=np.float64)).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    return np.where(q[:, :1] < 0.0, -q, q)


def quat_rotate(quat_wxyz: Array, v: Array) -> Array:
    """Rotate (N, 3) vectors by (N, 4) quaternions: R(q) v (q normalised first)."""
    return np.einsum("nij,nj->ni", quat_to_matrix(quat_wxyz), np.asarray(v, dtype=np.float64))


def quat_angle_rad(quat_wxyz: Array) -> Array:
    """Rotation angle in [0, pi] of each quaternion; 2 atan2(|v|, |w|) stays accurate
    near 0 and pi, where arccos of the trace loses digits."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def yaw_rotation(yaw_rad: float) -> Array:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --- alignment ---------------------------------------------------------------


def _check_pairs(src: Array, dst: Array, minimum: int) -> tuple[Array, Array]:
    x = np.asarray(src, dtype=np.float64)
    y = np.asarray(dst, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3:
        msg = f"alignment needs two (N, 3) position arrays of equal shape, got {x.shape}, {y.shape}"
        raise SunsyncError(msg)
    if x.shape[0] < minimum:
        msg = (
            f"alignment needs at least {minimum} associated poses, got {x.shape[0]}; "
            "check the time association (--max-diff) or align on more poses"
        )
        raise SunsyncError(msg)
    return x, y


def umeyama(src_m: Array, dst_m: Array, *, with_scale: bool = False) -> SimTransform:
    """The similarity (or rigid motion) minimising sum ||dst - (s R src + t)||^2.

    Umeyama 1991: mu_x, mu_y the means, sigma_x^2 = mean ||x - mu_x||^2,
    Sigma_xy = mean (y - mu_y)(x - mu_x)^T = U D V^T, S = diag(1, 1, -1) when
    det(U) det(V) < 0 (a reflection would fit better) else I, R = U S V^T,
    c = tr(D S) / sigma_x^2, t = mu_y - c R mu_x."""
    x, y = _check_pairs(src_m, dst_m, 3)
    mu_x, mu_y = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mu_x, y - mu_y
    sigma_xy = yc.T @ xc / x.shape[0]
    u, d, vt = np.linalg.svd(sigma_xy)
    s = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        s[2] = -1.0
    rotation = (u * s) @ vt
    if with_scale:
        var_x = float(np.mean(np.sum(xc**2, axis=1)))
        if var_x <= 0.0:
            msg = "Sim(3) alignment needs estimate positions that are not all the same point"
            raise SunsyncError(msg)
        scale = float(np.sum(d * s) / var_x)
    else:
        scale = 1.0
    return SimTransform(rotation, mu_y - scale * rotation @ mu_x, scale)


def umeyama_yaw(src_m: Array, dst_m: Array) -> SimTransform:
    """The rotation about z plus translation minimising sum ||dst - (R_z src + t)||^2."""
    x, y = _check_pairs(src_m, dst_m, 2)
    mu_x, mu_y = x.mean(axis=0), y.mean(axis=0)
    c = (y[:, :2] - mu_y[:2]).T @ (x[:, :2] - mu_x[:2])
    rotation = yaw_rotation(float(np.arctan2(c[1, 0] - c[0, 1], c[0, 0] + c[1, 1])))
    return SimTransform(rotation, mu_y - rotation @ mu_x, 1.0)


def fit_alignment(src_m: Array, dst_m: Array, alignment: Alignment) -> SimTransform:
    """The transform of `alignment` that maps src (estimate) onto dst (reference)."""
    if alignment is Alignment.NONE:
        return SimTransform.identity()
    if alignment is Alignment.POSYAW:
        return umeyama_yaw(src_m, dst_m)
    return umeyama(src_m, dst_m, with_scale=alignment is Alignment.SIM3)
