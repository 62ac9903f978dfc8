"""A synthetic 3-D drive over rolling terrain with exactly consistent truth, and
seeded noisy sensors: wheel-odometry twist, dGPS with drop-outs, dual-antenna
heading, tilt. The body follows the surface, so odometry, tilt and GNSS agree
in 3-D; truth velocities come from differentiating the true poses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from sunsync.datasets.bodies import Body
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, Odometry, Tilt

FRAME = EnuFrame(Body.EARTH, 75.36, -89.68, 200.0)  # Devon Island
T0_NS = 1_000_000_000_000_000_000


@dataclass(frozen=True)
class Drive:
    t_ns: np.ndarray
    position_m: np.ndarray  # (N, 3) ENU of FRAME
    rotation: Rotation
    odometry: list[Odometry]
    gnss: list[GnssFix]
    heading: list[GnssHeading]
    tilt: list[Tilt]


def _cov36(diag: tuple[float, ...]) -> tuple[float, ...]:
    c = np.zeros((6, 6))
    c[np.diag_indices(6)] = diag
    return tuple(float(v) for v in c.ravel())


def _terrain(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 1.5 * np.sin(x / 25.0) * np.cos(y / 30.0)


def drive(
    seed: int,
    duration_s: float = 300.0,
    speed_mps: float = 0.3,
    gnss_sigma_m: float = 0.02,
    heading_sigma_rad: float = np.radians(0.2),
    tilt_sigma_rad: float = np.radians(0.1),
    dropouts_s: tuple[tuple[float, float], ...] = (),
    odom_scale: float = 1.01,
    odom_rate_hz: float = 20.0,
    frame: EnuFrame = FRAME,
    yaw0_rad: float = 0.0,
) -> Drive:
    rng = np.random.default_rng(seed)
    dt = 1.0 / odom_rate_hz
    t = np.arange(0.0, duration_s, dt)
    s = speed_mps * t
    yaw = yaw0_rad + 0.8 * np.sin(s / 30.0) + s / 60.0
    x = np.cumsum(speed_mps * dt * np.cos(yaw))
    y = np.cumsum(speed_mps * dt * np.sin(yaw))
    z = _terrain(x, y)
    eps = 1e-3
    gx = (_terrain(x + eps, y) - _terrain(x - eps, y)) / (2 * eps)
    gy = (_terrain(x, y + eps) - _terrain(x, y - eps)) / (2 * eps)
    along = gx * np.cos(yaw) + gy * np.sin(yaw)
    across = -gx * np.sin(yaw) + gy * np.cos(yaw)
    pitch = -np.arctan(along)  # nose up on a climb is negative pitch (REP-103)
    roll = np.arctan(across * np.cos(pitch))
    rot = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]))
    pos = np.column_stack([x, y, z])
    t_ns = (T0_NS + np.round(t * 1e9)).astype(np.int64)

    # body twist from the true poses (central differences)
    v_world = np.gradient(pos, dt, axis=0)
    v_body = rot.inv().apply(v_world)
    r_next = rot[1:] * rot[:-1].inv()
    w_world = np.vstack([r_next.as_rotvec() / dt, (r_next.as_rotvec() / dt)[-1:]])
    w_body = rot.inv().apply(w_world)
    vx = v_body[:, 0] * odom_scale + rng.normal(0.0, 0.005, len(t))
    wz = w_body[:, 2] + rng.normal(0.0, 0.002, len(t))
    tw = _cov36((0.005**2, 0.005**2, 1e6, 1e6, 1e6, 0.002**2))
    odometry = [
        Odometry(
            int(t_ns[k]),
            "odom",
            "base_link",
            (0.0, 0.0, 0.0),
            (1.0, 0.0, 0.0, 0.0),
            (float(vx[k]), 0.0, 0.0),
            (0.0, 0.0, float(wz[k])),
            (0.0,) * 36,
            tw,
        )
        for k in range(len(t))
    ]
    out = np.zeros(len(t), dtype=bool)
    for a, b in dropouts_s:
        out |= (t >= a) & (t < b)
    g = np.flatnonzero((np.arange(len(t)) % round(odom_rate_hz / 5) == 0) & ~out)
    enu = pos[g] + rng.normal(0.0, gnss_sigma_m, (g.size, 3))
    lat, lon, alt = frame.to_geodetic(enu)
    var = gnss_sigma_m**2
    gnss = [
        GnssFix(
            int(t_ns[k]), "gnss", float(a), float(o), float(h), (var, 0, 0, 0, var, 0, 0, 0, var)
        )
        for k, a, o, h in zip(g, lat, lon, alt, strict=True)
    ]
    h = np.flatnonzero((np.arange(len(t)) % round(odom_rate_hz / 5) == 0) & ~out)
    heading = [
        GnssHeading(
            int(t_ns[k]),
            "gnss",
            float(yaw[k] + rng.normal(0.0, heading_sigma_rad)),
            float(pitch[k] + rng.normal(0.0, 2 * heading_sigma_rad)),
            heading_sigma_rad**2,
            (2 * heading_sigma_rad) ** 2,
        )
        for k in h
    ]
    ti = np.flatnonzero(np.arange(len(t)) % round(odom_rate_hz / 10) == 0)
    tilt = [
        Tilt(
            int(t_ns[k]),
            "base_link",
            float(roll[k] + rng.normal(0.0, tilt_sigma_rad)),
            float(pitch[k] + rng.normal(0.0, tilt_sigma_rad)),
            tilt_sigma_rad**2,
        )
        for k in ti
    ]
    return Drive(t_ns, pos, rot, odometry, gnss, heading, tilt)
