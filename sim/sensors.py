"""Sensor models of the kinematic world: integer encoder ticks and axle angle
(as `/joint_states`), the vehicle controller's wheel odometry, dGPS, tilt,
ground truth and the power buses, with seeded noise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import (
    BatteryState,
    Clock,
    GnssFix,
    JointStates,
    Odometry,
    PowerTelemetry,
    Quat,
    TfMessage,
    Tilt,
    TransformStamped,
    Vec3,
)
from sunsync.datasets.rover import PowerBalance, body_twist
from sunsync.datasets.scenarios import Scenario

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]

NOMINAL_BUS_V = 24.0  # section 2.4: two battery buses at a nominal 24 V
EMPTY_BUS_V, FULL_BUS_V = 23.0, 25.6  # lead-acid gel rest voltage span (assumed)
WHEELS = ("front_left_wheel", "front_right_wheel", "rear_left_wheel", "rear_right_wheel")
JOINTS = (*WHEELS, "axle_yaw", "axle_roll")
GNSS_FRAME = "gnss"  # the antenna; base_link -> gnss is in the physics bags' /tf_static
ZERO_COV36 = (0.0,) * 36


@dataclass(frozen=True)
class TrueMotion:
    """The rover's true state at every integration step of a chunk."""

    t_ns: NDArray[np.int64]
    dt_s: float  # integration step
    x_m: FloatArray
    y_m: FloatArray
    z_m: FloatArray
    yaw_rad: FloatArray
    pitch_rad: FloatArray
    roll_rad: FloatArray
    slope_along_rad: FloatArray
    slope_across_rad: FloatArray
    axle_rad: FloatArray
    speed_mps: FloatArray
    yaw_rate_radps: FloatArray
    wheel_radps: FloatArray  # (N, 4) no-slip wheel speeds


@dataclass
class SensorState:
    """What the sensors carry from one chunk to the next."""

    wheel_angle_rad: FloatArray  # true cumulative wheel rotation, 4
    last_ticks: NDArray[np.int64]  # encoder count at the last odometry sample
    odom_xy_yaw: FloatArray  # on-board dead reckoning in `odom`

    @classmethod
    def start(cls) -> SensorState:
        """At power-up: wheels at zero ticks, `odom` coincident with base_link (REP-105)."""
        return cls(np.zeros(4), np.zeros(4, dtype=np.int64), np.zeros(3))


def quat_from_rpy(roll: FloatArray, pitch: FloatArray, yaw: FloatArray) -> FloatArray:
    """(w, x, y, z) for ZYX (yaw, pitch, roll) angles, shape (N, 4)."""
    angles = np.column_stack([yaw, pitch, roll])
    return np.asarray(Rotation.from_euler("ZYX", angles).as_quat(scalar_first=True))


def on_period(t_ns: NDArray[np.int64], rate_hz: float) -> NDArray[np.intp]:
    """Indices of the samples that fall on a sensor's period (stamps multiple of it)."""
    period = round(1e9 / rate_hz)
    return np.flatnonzero(t_ns % period == 0)


def encoder_ticks(wheel_angle_rad: FloatArray, ticks_per_rad: float) -> NDArray[np.int64]:
    """Integer encoder counts of cumulative wheel angles (the count below the angle)."""
    return np.floor(np.asarray(wheel_angle_rad) * ticks_per_rad).astype(np.int64)


def gnss_fixes(
    t_ns: NDArray[np.int64],
    enu_m: FloatArray,
    sigma_m: float,
    frame: EnuFrame,
    rng: np.random.Generator,
) -> Records:
    """`/gnss/fix` records: true antenna positions in map (N, 3) plus white noise of
    `sigma_m` per axis, as geodetic fixes with that covariance."""
    enu = enu_m + sigma_m * rng.standard_normal(enu_m.shape)
    lat, lon, alt = frame.to_geodetic(enu)
    var = sigma_m**2
    cov = (var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var)
    columns = (np.asarray(c).reshape(-1).tolist() for c in (t_ns, lat, lon, alt))
    return [
        ("/gnss/fix", GnssFix(int(t), GNSS_FRAME, a, o, h, cov))
        for t, a, o, h in zip(*columns, strict=True)
    ]


def tilt_records(
    t_ns: NDArray[np.int64],
    roll_rad: FloatArray,
    pitch_rad: FloatArray,
    sigma_rad: float,
    rng: np.random.Generator,
) -> Records:
    """`/tilt` records: true roll and pitch plus white noise of `sigma_rad`."""
    noise = sigma_rad * rng.standard_normal((len(t_ns), 2))
    roll = (np.asarray(roll_rad) + noise[:, 0]).tolist()
    pitch = (np.asarray(pitch_rad) + noise[:, 1]).tolist()
    var = sigma_rad**2
    return [
        ("/tilt", Tilt(int(t), "base_link", r, p, var))
        for t, r, p in zip(np.asarray(t_ns).tolist(), roll, pitch, strict=True)
    ]


def battery_state(
    t_ns: int, bus: str, energy_wh: float, capacity_wh: float, battery_w: float
) -> BatteryState:
    """One bus's `BatteryState`: voltage follows its state of charge over the lead-acid
    span, current is its power into the battery at that voltage."""
    soc = energy_wh / capacity_wh
    volts = EMPTY_BUS_V + (FULL_BUS_V - EMPTY_BUS_V) * soc
    return BatteryState(
        t_ns,
        bus,
        volts,
        battery_w / volts,
        energy_wh / NOMINAL_BUS_V,
        capacity_wh / NOMINAL_BUS_V,
        soc,
    )


class SensorModel:
    def __init__(self, scenario: Scenario, frame: EnuFrame, rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.frame = frame
        self.rng = rng
        self.ticks_per_rad = scenario.rover.drive.ticks_per_wheel_rev / (2 * np.pi)

    def records(self, m: TrueMotion, state: SensorState) -> Records:
        out: Records = []
        out += self._odometry(m, state)
        out += self._gnss(m)
        out += self._tilt(m)
        out += [("/clock", Clock(t)) for t in m.t_ns[on_period(m.t_ns, 1.0)].tolist()]
        return out

    def _odometry(self, m: TrueMotion, state: SensorState) -> Records:
        sc = self.scenario
        geom = sc.rover.geometry
        slip = 1.0 + sc.sensors.wheel_slip_sigma * self.rng.standard_normal(m.wheel_radps.shape)
        angle = state.wheel_angle_rad + np.cumsum(m.wheel_radps * slip * m.dt_s, axis=0)
        state.wheel_angle_rad = angle[-1].copy()
        idx = on_period(m.t_ns, sc.sensors.odometry_rate_hz)
        if idx.size == 0:
            return []
        t = m.t_ns[idx]
        ticks = encoder_ticks(angle[idx], self.ticks_per_rad)
        period_s = 1.0 / sc.sensors.odometry_rate_hz
        dticks = np.diff(np.vstack([state.last_ticks, ticks]), axis=0)
        state.last_ticks = ticks[-1].copy()
        wheel_meas = dticks / self.ticks_per_rad / period_s
        axle_meas = m.axle_rad[idx] + sc.sensors.axle_angle_sigma_rad * self.rng.standard_normal(
            idx.size
        )
        vx, vy, wz = body_twist(wheel_meas, axle_meas, geom)
        # dead reckoning in `odom`, midpoint heading
        yaw0 = state.odom_xy_yaw[2]
        yaw = yaw0 + np.cumsum(wz * period_s)
        mid = yaw - wz * period_s / 2
        x = state.odom_xy_yaw[0] + np.cumsum((vx * np.cos(mid) - vy * np.sin(mid)) * period_s)
        y = state.odom_xy_yaw[1] + np.cumsum((vx * np.sin(mid) + vy * np.cos(mid)) * period_s)
        state.odom_xy_yaw = np.array([x[-1], y[-1], yaw[-1]])

        var_v = (sc.sensors.wheel_slip_sigma * np.maximum(np.abs(vx), 0.01)) ** 2
        twist_cov = np.zeros((idx.size, 36))
        twist_cov[:, [0, 7]] = var_v[:, None]
        twist_cov[:, [14, 21, 28]] = 1e6
        twist_cov[:, 35] = var_v / 4.0
        q_odom = quat_from_rpy(np.zeros_like(yaw), np.zeros_like(yaw), yaw)
        q_true = quat_from_rpy(m.roll_rad[idx], m.pitch_rad[idx], m.yaw_rad[idx])
        half = m.axle_rad[idx] / 2
        pivot = geom.axle_separation_m / 2  # base_link is halfway between rear axle and pivot
        zeros = np.zeros(idx.size)
        # the columns as Python floats, then one record per sample
        t_list = t.tolist()
        odom_xyz = _vec3s(x, y, zeros)
        q_odom_l = _quats(q_odom)
        true_xyz = _vec3s(m.x_m[idx], m.y_m[idx], m.z_m[idx])
        q_true_l = _quats(q_true)
        true_lin = _vec3s(m.speed_mps[idx], zeros, zeros)
        true_ang = _vec3s(zeros, zeros, m.yaw_rate_radps[idx])
        odom_lin = _vec3s(vx, vy, zeros)
        odom_ang = _vec3s(zeros, zeros, wz)
        twist_l = [tuple(c) for c in twist_cov.tolist()]
        positions = _rows(*(ticks / self.ticks_per_rad).T, axle_meas, zeros)
        velocities = _rows(*wheel_meas.T, zeros, zeros)
        axle_q = _quats(np.column_stack([np.cos(half), zeros, zeros, np.sin(half)]))
        out: Records = []
        for k, tk in enumerate(t_list):  # one record per sample: bag writing is per message
            out.append(
                (
                    "/wheel_odom",
                    Odometry(
                        tk,
                        "odom",
                        "base_link",
                        odom_xyz[k],
                        q_odom_l[k],
                        odom_lin[k],
                        odom_ang[k],
                        ZERO_COV36,
                        twist_l[k],
                    ),
                )
            )
            out.append(
                (
                    "/ground_truth/odometry",
                    Odometry(
                        tk,
                        "map",
                        "base_link",
                        true_xyz[k],
                        q_true_l[k],
                        true_lin[k],
                        true_ang[k],
                        ZERO_COV36,
                        ZERO_COV36,
                    ),
                )
            )
            out.append(("/joint_states", JointStates(tk, JOINTS, positions[k], velocities[k], ())))
            out.append(
                (
                    "/tf",
                    TfMessage(
                        (
                            TransformStamped(tk, "odom", "base_link", odom_xyz[k], q_odom_l[k]),
                            TransformStamped(
                                tk, "base_link", "front_axle", (pivot, 0.0, 0.0), axle_q[k]
                            ),
                        )
                    ),
                )
            )
        return out

    def _gnss(self, m: TrueMotion) -> Records:
        s = self.scenario.sensors
        idx = on_period(m.t_ns, s.gnss_rate_hz)
        if idx.size == 0:
            return []
        enu = np.column_stack([m.x_m[idx], m.y_m[idx], m.z_m[idx]])
        return gnss_fixes(m.t_ns[idx], enu, s.gnss_sigma_m, self.frame, self.rng)

    def _tilt(self, m: TrueMotion) -> Records:
        s = self.scenario.sensors
        idx = on_period(m.t_ns, s.tilt_rate_hz)
        return tilt_records(
            m.t_ns[idx], m.roll_rad[idx], m.pitch_rad[idx], s.tilt_sigma_rad, self.rng
        )

    def power_records(
        self, t_ns: NDArray[np.int64], bal: PowerBalance, energy_wh: FloatArray
    ) -> Records:
        """Both buses share the battery energy equally; voltage follows state of charge."""
        sc = self.scenario
        cap_wh = sc.rover.battery.capacity_wh
        eta = sc.true.power_conversion_efficiency
        out: Records = []
        columns = (np.asarray(c).tolist() for c in (t_ns, energy_wh, bal.battery_w, bal.solar_w))
        loads = (np.asarray(bal.load_w).tolist(), np.asarray(bal.locomotion_w).tolist())
        for t, e, b, solar, load, loco in zip(*columns, *loads, strict=True):
            for bus in ("bus_a", "bus_b"):
                out.append((f"/power/{bus}", battery_state(t, bus, e / 2, cap_wh / 2, b / 2)))
            half = solar / 2
            telemetry = PowerTelemetry(t, (half, half), (half * eta, half * eta), load, loco)
            out.append(("/power/telemetry", telemetry))
        return out


def _rows(*columns: FloatArray) -> list[tuple[float, ...]]:
    """Row tuples of Python floats from equal-length columns."""
    return list(zip(*(np.asarray(c, dtype=np.float64).tolist() for c in columns), strict=True))


def _vec3s(x: FloatArray, y: FloatArray, z: FloatArray) -> list[Vec3]:
    return list(zip(x.tolist(), y.tolist(), z.tolist(), strict=True))


def _quats(q_wxyz: FloatArray) -> list[Quat]:
    """(N, 4) quaternions as (w, x, y, z) tuples of Python floats."""
    w, x, y, z = q_wxyz.T.tolist()
    return list(zip(w, x, y, z, strict=True))
