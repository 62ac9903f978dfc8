"""Wheel odometry from encoder ticks and the axle angle (`/joint_states`), through
`datasets.rover`'s Fig. 7 kinematics: the odometry twist records fusion uses.

Wheel speeds are the differences of consecutive wheel positions (integer ticks,
so quantised) over the stamp difference; `rover.body_twist` turns them and the
measured axle angle into base_link's (vx, vy, yaw rate). The twist covariance
is the slip model: `slip_fraction` of the speed, never below
`speed_floor_mps`; z, roll and pitch rates are marked unknown (1e6), as the
vehicle controller's `/wheel_odom` does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sunsync.datasets.errors import FusionError
from sunsync.datasets.records import JointStates, Odometry
from sunsync.datasets.rover import RoverGeometry, body_twist

WHEEL_JOINTS = ("front_left_wheel", "front_right_wheel", "rear_left_wheel", "rear_right_wheel")
AXLE_JOINT = "axle_yaw"
UNKNOWN = 1e6
FloatArray = NDArray[np.float64]


def odometry_from_joint_states(
    states: Sequence[JointStates],
    geometry: RoverGeometry,
    slip_fraction: float = 0.02,
    speed_floor_mps: float = 0.005,
    wheel_joints: tuple[str, str, str, str] = WHEEL_JOINTS,
    axle_joint: str = AXLE_JOINT,
) -> list[Odometry]:
    """One Odometry (twist only, in base_link) per JointStates after the first."""
    if len(states) < 2:
        return []
    names = list(states[0].names)
    missing = [n for n in (*wheel_joints, axle_joint) if n not in names]
    if missing:
        raise FusionError(
            f"/joint_states lacks joints {missing} (it has {names}); name the wheel and axle "
            "joints of this rover"
        )
    cols = [names.index(n) for n in (*wheel_joints, axle_joint)]
    t = np.array([s.t_ns for s in states], dtype=np.int64)
    pos = np.array([s.positions for s in states], dtype=np.float64)[:, cols]
    dt = np.diff(t) / 1e9
    wheel_radps = np.diff(pos[:, :4], axis=0) / np.maximum(dt, 1e-9)[:, None]
    vx, vy, wz = body_twist(wheel_radps, pos[1:, 4], geometry)
    cov = twist_covariances(vx, geometry, slip_fraction, speed_floor_mps)
    out = []
    for k in range(len(vx)):  # one record per message, as the bag carries them
        out.append(
            Odometry(
                int(t[k + 1]),
                "odom",
                "base_link",
                (0.0, 0.0, 0.0),
                (1.0, 0.0, 0.0, 0.0),
                (float(vx[k]), float(vy[k]), 0.0),
                (0.0, 0.0, float(wz[k])),
                (0.0,) * 36,
                tuple(float(v) for v in cov[k].ravel()),
            )
        )
    return out


def twist_covariances(
    vx_mps: ArrayLike,
    geometry: RoverGeometry,
    slip_fraction: float = 0.02,
    speed_floor_mps: float = 0.005,
) -> FloatArray:
    """The slip model's twist covariances (N, 6, 6) for forward speeds `vx_mps`: vx and
    vy `slip_fraction` of the speed (never below `speed_floor_mps`), the yaw rate that
    over half the track width, and z, roll and pitch rates unknown. Wheels on the ground
    measure none of those three: a zero there told fusion the rover never pitches
    between keyframes (the 24 h physics run of session 10 lagged 15 deg of true pitch
    change by a minute over a ditch, 1.4 m high in z)."""
    var_v = np.maximum(slip_fraction * np.abs(np.atleast_1d(vx_mps)), speed_floor_mps) ** 2
    var_w = var_v / (geometry.track_width_m / 2) ** 2
    diag = np.column_stack([var_v, var_v, *np.full((3, len(var_v)), UNKNOWN), var_w])
    return np.einsum("ni,ij->nij", diag, np.eye(6))
