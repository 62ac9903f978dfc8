"""Hyperion as described: parameters, Fig. 7 articulated-axle kinematics, the
body-fixed panel, and the power equations as pure functions.

Sign conventions: a positive axle angle, curvature or yaw rate turns left
(counter-clockwise seen from above, REP-103). Wheel order is always
(front_left, front_right, rear_left, rear_right). Angular rates are rad/s
(Fig. 7 writes wheel speeds in revolutions per second; code does not).

The simulator composes these functions with a scenario's *true* environment,
the planner with its *predicted* one: the equations are shared, the
parameters are not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RoverGeometry:
    axle_separation_m: float  # L of Fig. 7: rear axle to steering pivot
    track_width_m: float  # B of Fig. 7
    wheel_radius_m: float
    max_axle_angle_rad: float  # the yaw joint's limit switch
    panel_normal_elevation_rad: float  # normal 90 deg left of travel, this far above horizontal


@dataclass(frozen=True)
class DriveTrain:
    encoder_counts_per_motor_rev: int
    quadrature_factor: int
    gear_ratio: float  # harmonic drive
    chain_ratio: float

    @property
    def ticks_per_wheel_rev(self) -> float:
        return (
            self.encoder_counts_per_motor_rev
            * self.quadrature_factor
            * self.gear_ratio
            * self.chain_ratio
        )


@dataclass(frozen=True)
class PanelParams:
    area_m2: float
    efficiency: float


@dataclass(frozen=True)
class LocomotionParams:
    """The rover's drive; the terrain's rolling resistance is the environment's."""

    cross_slope_coefficient: float  # extra resistance per unit sin(cross slope)
    drive_efficiency: float  # wheel power / electrical power
    idle_drive_w: float  # amplifiers and controllers while the wheels turn


@dataclass(frozen=True)
class BatteryParams:
    capacity_wh: float
    charge_efficiency: float
    discharge_efficiency: float
    reserve_wh: float


@dataclass(frozen=True)
class RoverParams:
    mass_kg: float
    geometry: RoverGeometry
    drive: DriveTrain
    panel: PanelParams
    locomotion: LocomotionParams
    battery: BatteryParams
    continuous_load_w: float
    nominal_speed_mps: float
    max_speed_mps: float


# --- Fig. 7 kinematics ---------------------------------------------------


def _arc_shape(axle_angle_rad: ArrayLike) -> FloatArray:
    """sqrt(cos^2 + sin^2 / 4): R_back / R_robot = cos / this, R_steer / R_robot = 1 / this.
    Written without the radii themselves, so a straight axle (infinite radius) is exact."""
    theta = np.asarray(axle_angle_rad, dtype=np.float64)
    return np.sqrt(np.cos(theta) ** 2 + np.sin(theta) ** 2 / 4.0)


def robot_curvature_1pm(axle_angle_rad: ArrayLike, axle_separation_m: float) -> FloatArray:
    """1 / R_robot (signed, 1/m) for an axle angle: Fig. 7 with
    R_steer = L / sin(theta), R_back = sqrt(R_steer^2 - L^2), R_robot = sqrt(R_back^2 + (L/2)^2)."""
    theta = np.asarray(axle_angle_rad, dtype=np.float64)
    return np.sin(theta) / (axle_separation_m * _arc_shape(theta))


def axle_angle_for_curvature(curvature_1pm: ArrayLike, axle_separation_m: float) -> FloatArray:
    """Inverse of `robot_curvature_1pm`: the axle angle that traces R_robot = 1 / curvature.
    Table 4 (section 3.1.2): 10 m is 0.198 rad, 2.5 m is 0.718 rad."""
    k = np.asarray(curvature_1pm, dtype=np.float64)
    half = k * axle_separation_m / 2.0
    if np.any(np.abs(half) >= 1.0):
        raise ValueError(
            f"curvature {k} is tighter than the geometry allows (R_robot must exceed L/2 = "
            f"{axle_separation_m / 2} m)"
        )
    return np.arctan(k * axle_separation_m / np.sqrt(1.0 - half**2))


def wheel_speeds_radps(
    speed_mps: ArrayLike,
    desired_axle_angle_rad: ArrayLike,
    actual_axle_angle_rad: ArrayLike,
    geometry: RoverGeometry,
) -> FloatArray:
    """Fig. 7: the four wheel speeds (rad/s) for robot speed v_d on the arc of the desired
    axle angle. Front wheels follow the desired angle (which servos the free axle toward
    it); rear wheels follow the actual angle, so the rigid rear axle does not fight the
    chassis. Returns shape (..., 4): front_left, front_right, rear_left, rear_right."""
    v = np.asarray(speed_mps, dtype=np.float64)
    td = np.asarray(desired_axle_angle_rad, dtype=np.float64)
    ta = np.asarray(actual_axle_angle_rad, dtype=np.float64)
    half_b = geometry.track_width_m / 2.0
    L = geometry.axle_separation_m
    kd = robot_curvature_1pm(td, L)
    ka = robot_curvature_1pm(ta, L)
    front = 1.0 / _arc_shape(td)  # R_steer(theta_d) / R_robot(theta_d)
    rear = np.cos(ta) / _arc_shape(ta)  # R_back(theta_a) / R_robot(theta_a)
    ratios = np.stack(
        [front - half_b * kd, front + half_b * kd, rear - half_b * ka, rear + half_b * ka],
        axis=-1,
    )
    return np.asarray(v[..., None] * ratios / geometry.wheel_radius_m, dtype=np.float64)


def body_twist(
    wheel_speeds: ArrayLike, actual_axle_angle_rad: ArrayLike, geometry: RoverGeometry
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Odometry: wheel speeds (rad/s, FL FR RL RR) to the base_link twist (vx, vy, yaw
    rate). The rigid rear axle gives the speed of its centre and, through its wheel
    difference, the yaw rate; base_link sits L/2 ahead of it, so it slides sideways at
    yaw_rate * L/2 (the instantaneous centre is on the rear axle line). On an arc this is
    Fig. 7 inverted: the rear speeds were set from the actual axle angle, which the tests
    check. `actual_axle_angle_rad` is not needed for the rear-axle solution; it is kept for
    the front-axle cross-check the steering controller will add.
    """
    w = np.asarray(wheel_speeds, dtype=np.float64)
    L = geometry.axle_separation_m
    r = geometry.wheel_radius_m
    rear_centre_mps = r * (w[..., 2] + w[..., 3]) / 2.0
    # The rear axle is rigid and its wheels do not slip sideways, so its wheel
    # difference is the yaw rate for any motion, arcs and turns on the spot alike; on
    # an arc it equals speed x robot_curvature_1pm(actual axle angle) (Fig. 7).
    yaw_rate = r * (w[..., 3] - w[..., 2]) / geometry.track_width_m
    return rear_centre_mps, yaw_rate * L / 2.0, yaw_rate


# --- panel ----------------------------------------------------------------


def panel_normal_body(elevation_rad: float) -> FloatArray:
    """The panel normal in base_link: 90 deg left of the driving direction, tilted up by
    `elevation_rad` (21 deg on Hyperion, section 2.4; pvlib would call the surface tilt 69 deg)."""
    return np.array([0.0, np.cos(elevation_rad), np.sin(elevation_rad)])


def rotation_map_base(yaw_rad: ArrayLike, pitch_rad: ArrayLike, roll_rad: ArrayLike) -> FloatArray:
    """R_map_base for ZYX (yaw, pitch, roll) angles; shape (..., 3, 3)."""
    y, p, r = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (yaw_rad, pitch_rad, roll_rad))
    )
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    row0 = np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], axis=-1)
    row1 = np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], axis=-1)
    row2 = np.stack([-sp, cp * sr, cp * cr], axis=-1)
    return np.stack([row0, row1, row2], axis=-2)


def panel_cos_incidence(
    sun_enu: ArrayLike,
    yaw_rad: ArrayLike,
    pitch_rad: ArrayLike,
    roll_rad: ArrayLike,
    elevation_rad: float,
) -> FloatArray:
    """Cosine of the angle between the Sun and the panel normal (negative: Sun behind)."""
    normal = rotation_map_base(yaw_rad, pitch_rad, roll_rad) @ panel_normal_body(elevation_rad)
    return np.asarray(np.sum(normal * np.asarray(sun_enu), axis=-1), dtype=np.float64)


def sun_panel_azimuth_rad(sun_enu: ArrayLike, yaw_rad: ArrayLike) -> FloatArray:
    """Fig. 26's pointing angle: between the horizontal projections of the Sun vector and
    the panel normal (90 deg left of travel), in (-pi, pi]. Zero is ideal; positive means the
    Sun is forward of the normal, negative aft (section 3.5)."""
    sun = np.asarray(sun_enu, dtype=np.float64)
    normal_az = np.asarray(yaw_rad, dtype=np.float64) + np.pi / 2
    d = normal_az - np.arctan2(sun[..., 1], sun[..., 0])
    return np.asarray(np.pi - np.mod(np.pi - d, 2 * np.pi), dtype=np.float64)


# --- power ----------------------------------------------------------------


def solar_power_w(
    flux_w_m2: ArrayLike, area_m2: float, efficiency: float, cos_incidence: ArrayLike
) -> FloatArray:
    """Panel output: area x efficiency x flux x cos(incidence), nothing from behind.
    Section 2.4: 3.45 m2 at 12.8 % gives 220 W at 500 W/m2 normal incidence."""
    return np.asarray(
        area_m2 * efficiency * np.asarray(flux_w_m2) * np.clip(cos_incidence, 0.0, None),
        dtype=np.float64,
    )


def locomotion_power_w(
    speed_mps: ArrayLike,
    slope_along_rad: ArrayLike,
    slope_across_rad: ArrayLike,
    mass_kg: float,
    gravity_mps2: float,
    rolling_resistance: float,
    params: LocomotionParams,
) -> FloatArray:
    """Electrical drive power at a speed on a slope (positive `slope_along_rad` climbs).
    Rolling resistance plus grade resistance plus a cross-slope term, through the drive
    efficiency; no regeneration downhill (the wheel term floors at zero); the idle drive
    load only while moving. Zero when parked."""
    v = np.abs(np.asarray(speed_mps, dtype=np.float64))
    along = np.asarray(slope_along_rad, dtype=np.float64)
    across = np.asarray(slope_across_rad, dtype=np.float64)
    weight_n = mass_kg * gravity_mps2
    resist_n = weight_n * (
        rolling_resistance * np.cos(along)
        + np.sin(along)
        + params.cross_slope_coefficient * np.abs(np.sin(across))
    )
    wheel_w = np.clip(resist_n * v, 0.0, None)
    moving = v > 0.0
    return np.asarray(
        np.where(moving, params.idle_drive_w + wheel_w / params.drive_efficiency, 0.0),
        dtype=np.float64,
    )


def battery_step_wh(
    energy_wh: float, net_power_w: float, dt_s: float, params: BatteryParams
) -> float:
    """One step of the battery: a surplus charges through the charge efficiency, a deficit
    discharges through the discharge efficiency; clipped to [0, capacity]. (Whether the
    energy is below reserve is the caller's question.)"""
    return float(
        _battery_step(
            energy_wh,
            net_power_w,
            dt_s,
            params.capacity_wh,
            params.charge_efficiency,
            params.discharge_efficiency,
        )
    )


def integrate_battery_wh(
    energy0_wh: float, net_power_w: ArrayLike, dt_s: ArrayLike, params: BatteryParams
) -> FloatArray:
    """`battery_step_wh` applied along a series: energy after each step, shape of net_power_w."""
    p = np.ascontiguousarray(net_power_w, dtype=np.float64)
    dt = np.ascontiguousarray(np.broadcast_to(dt_s, p.shape), dtype=np.float64)
    return _integrate_battery(
        float(energy0_wh),
        p,
        dt,
        params.capacity_wh,
        params.charge_efficiency,
        params.discharge_efficiency,
    )


@njit(cache=True)
def _battery_step(e: float, p: float, dt: float, cap: float, eta_c: float, eta_d: float) -> float:
    de = p * dt / 3600.0
    e = e + (de * eta_c if de > 0.0 else de / eta_d)
    return min(max(e, 0.0), cap)


@njit(cache=True)
def _integrate_battery(
    e0: float, p: FloatArray, dt: FloatArray, cap: float, eta_c: float, eta_d: float
) -> FloatArray:
    out = np.empty_like(p)
    e = e0
    for k in range(p.shape[0]):
        e = _battery_step(e, p[k], dt[k], cap, eta_c, eta_d)
        out[k] = e
    return out


@dataclass(frozen=True)
class PowerBalance:
    """Power flows along a trajectory, W, each shaped like the inputs."""

    solar_w: FloatArray  # panel output (direct + diffuse)
    locomotion_w: FloatArray
    load_w: FloatArray  # continuous + locomotion
    battery_w: FloatArray  # into the battery: converted solar minus load


def power_balance(
    rover: RoverParams,
    *,
    flux_scale: float,
    rolling_resistance: float,
    conversion_efficiency: float,
    gravity_mps2: float,
    sun_enu: ArrayLike,
    direct_normal_w_m2: ArrayLike,
    diffuse_horizontal_w_m2: ArrayLike,
    yaw_rad: ArrayLike,
    pitch_rad: ArrayLike,
    roll_rad: ArrayLike,
    speed_mps: ArrayLike,
    slope_along_rad: ArrayLike,
    slope_across_rad: ArrayLike,
) -> PowerBalance:
    """The rover's power balance from the Sun, its attitude and its motion. The planner
    calls it with a scenario's predicted environment, the simulator with the true one.
    Diffuse light reaches the panel through the isotropic-sky view factor
    (1 + cos tilt) / 2 of its nominal tilt (90 deg minus the normal's elevation)."""
    geom = rover.geometry
    cos_i = panel_cos_incidence(
        sun_enu, yaw_rad, pitch_rad, roll_rad, geom.panel_normal_elevation_rad
    )
    tilt = np.pi / 2 - geom.panel_normal_elevation_rad
    view = (1.0 + np.cos(tilt)) / 2.0
    dni = flux_scale * np.asarray(direct_normal_w_m2, dtype=np.float64)
    dhi = flux_scale * np.asarray(diffuse_horizontal_w_m2, dtype=np.float64)
    solar = solar_power_w(dni, rover.panel.area_m2, rover.panel.efficiency, cos_i) + solar_power_w(
        dhi * view, rover.panel.area_m2, rover.panel.efficiency, np.ones_like(cos_i)
    )
    loco = locomotion_power_w(
        speed_mps,
        slope_along_rad,
        slope_across_rad,
        rover.mass_kg,
        gravity_mps2,
        rolling_resistance,
        rover.locomotion,
    )
    load = rover.continuous_load_w + loco
    return PowerBalance(solar, loco, load, solar * conversion_efficiency - load)
