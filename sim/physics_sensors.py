"""Sensor models of the physics world, from the true state that pybullet reports at
each physics step: dGPS fixes with drop-outs, dual-antenna heading and pitch, tilt,
IMU, and integer encoder ticks with the axle's yaw and roll in `/joint_states`.

Hyperion's hardware (sections 2.5, 2.9): a Novatel Beeline carrier-phase dGPS with two
antennae ("accurate heading, pitch and location ... but subject to drop-out"), a
Crossbow CXTILT02E tilt/roll sensor, 2048-count motor encoders behind 80:1 harmonic
drives (section 2.1), and "inertial sensing" with no model named. The defaults come
from the scenario's sensor parameters; what the paper does not give is *assumed* and
says so below.

Each sensor samples on its own grid (stamps that are multiples of its period) from the
latest physics sample at or before the stamp (zero-order hold: at most one physics
step, ~4 ms, late). Each sensor draws its noise from its own child of the seeded
generator, and drop-outs come from their own stream, so the records do not depend on
how the caller chunks time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.bodies import BODY_CONSTANTS
from sunsync.datasets.errors import SensorConfigError
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, ImuSample, JointStates
from sunsync.datasets.scenarios import Scenario
from sunsync.sim.sensors import GNSS_FRAME, JOINTS, encoder_ticks, gnss_fixes, tilt_records

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]

NO_FIX = -1  # NavSatStatus.STATUS_NO_FIX
COVARIANCE_TYPE_UNKNOWN = 0


@dataclass(frozen=True)
class Dropouts:
    """When a receiver has no solution: scheduled windows [start, end) in UTC ns, plus
    random outages whose starts are a Poisson process (mean gap `mean_interval_s`) and
    whose lengths are exponential (mean `mean_duration_s`). Zero interval: none."""

    scheduled_ns: tuple[tuple[int, int], ...] = ()
    mean_interval_s: float = 0.0
    mean_duration_s: float = 0.0

    def __post_init__(self) -> None:
        for a, b in self.scheduled_ns:
            if b <= a:
                raise SensorConfigError(
                    f"drop-out window ({a}, {b}) ends before it starts; give (start_ns, end_ns)"
                )
        if self.mean_interval_s < 0.0 or self.mean_duration_s < 0.0:
            raise SensorConfigError(
                f"drop-out means must be >= 0 s, got interval {self.mean_interval_s} and "
                f"duration {self.mean_duration_s}"
            )


@dataclass
class DropoutState:
    """Random outages drawn so far (lazily, in time order) and where the next starts."""

    rng: np.random.Generator
    next_start_ns: int
    windows_ns: list[tuple[int, int]] = field(default_factory=list)


def dropout_mask(
    t_ns: NDArray[np.int64], config: Dropouts, state: DropoutState
) -> NDArray[np.bool_]:
    """True where the receiver is out at each stamp (scheduled or random)."""
    t = np.asarray(t_ns, dtype=np.int64)
    out = np.zeros(t.shape, dtype=bool)
    for a, b in config.scheduled_ns:
        out |= (t >= a) & (t < b)
    if config.mean_interval_s > 0.0 and t.size:
        while state.next_start_ns <= int(t.max()):  # one iteration per outage, not per sample
            length_ns = round(state.rng.exponential(config.mean_duration_s) * 1e9)
            state.windows_ns.append((state.next_start_ns, state.next_start_ns + length_ns))
            gap_ns = round(state.rng.exponential(config.mean_interval_s) * 1e9)
            state.next_start_ns += length_ns + max(gap_ns, 1)
        state.windows_ns = [w for w in state.windows_ns if w[1] > int(t.min())]
        for a, b in state.windows_ns:
            out |= (t >= a) & (t < b)
    return out


@dataclass(frozen=True)
class PhysicsSensorConfig:
    """Rates (Hz) and noise of the physics world's sensors."""

    gnss_rate_hz: float
    gnss_sigma_m: float
    gnss_antenna_xyz_m: tuple[float, float, float]  # in base_link
    heading_sigma_rad: float
    heading_pitch_sigma_rad: float
    gnss_dropouts: Dropouts
    tilt_rate_hz: float
    tilt_sigma_rad: float
    imu_rate_hz: float
    gyro_sigma_radps: float  # white noise per sample
    gyro_bias_sigma_radps: float  # turn-on bias, drawn once
    accel_sigma_mps2: float
    accel_bias_sigma_mps2: float
    joint_rate_hz: float
    ticks_per_wheel_rev: float
    axle_angle_sigma_rad: float
    gravity_mps2: float

    def __post_init__(self) -> None:
        for name in ("gnss_rate_hz", "tilt_rate_hz", "imu_rate_hz", "joint_rate_hz"):
            rate = getattr(self, name)
            if not (rate > 0.0 and abs(1e9 / rate - round(1e9 / rate)) < 1e-6):
                raise SensorConfigError(
                    f"PhysicsSensorConfig.{name}={rate} must be positive with a whole number "
                    f"of nanoseconds per period (e.g. 1, 5, 50, 100 Hz)"
                )

    @classmethod
    def from_scenario(cls, scenario: Scenario, **overrides: object) -> PhysicsSensorConfig:
        """The paper's hardware through the scenario's sensor parameters; keyword
        arguments replace single fields (e.g. `gnss_dropouts=Dropouts(...)`)."""
        s = scenario.sensors
        defaults = cls(
            gnss_rate_hz=s.gnss_rate_hz,
            gnss_sigma_m=s.gnss_sigma_m,  # section 3.1.1: under 5 cm
            gnss_antenna_xyz_m=(0.0, 0.0, 0.0),  # the fix is of base_link (assumed)
            # Beeline-class dual antenna: ~0.2 deg heading, twice that in pitch (assumed)
            heading_sigma_rad=float(np.deg2rad(0.2)),
            heading_pitch_sigma_rad=float(np.deg2rad(0.4)),
            # "subject to drop-out" (section 2.9): a ~20 s outage every ~10 min (assumed)
            gnss_dropouts=Dropouts((), 600.0, 20.0),
            tilt_rate_hz=s.tilt_rate_hz,
            tilt_sigma_rad=s.tilt_sigma_rad,
            # no IMU model is named: a MEMS-grade unit at 50 Hz (assumed)
            imu_rate_hz=50.0,
            gyro_sigma_radps=float(np.deg2rad(0.1)),
            gyro_bias_sigma_radps=float(np.deg2rad(0.05)),
            accel_sigma_mps2=0.02,
            accel_bias_sigma_mps2=0.02,
            joint_rate_hz=s.odometry_rate_hz,
            ticks_per_wheel_rev=scenario.rover.drive.ticks_per_wheel_rev,
            axle_angle_sigma_rad=s.axle_angle_sigma_rad,
            gravity_mps2=BODY_CONSTANTS[scenario.site.body].gravity_mps2,
        )
        return dataclasses.replace(defaults, **overrides)  # type: ignore[arg-type]


@dataclass(frozen=True)
class PhysicsTruth:
    """The true state at consecutive physics steps (N samples)."""

    t_ns: NDArray[np.int64]
    position_m: FloatArray  # (N, 3) base_link in map
    quat_wxyz: FloatArray  # (N, 4) R_map_base
    angular_velocity_radps: FloatArray  # (N, 3) in base_link
    linear_acceleration_mps2: FloatArray  # (N, 3) of base_link's origin, in map
    wheel_angle_rad: FloatArray  # (N, 4) cumulative, WHEEL_ORDER
    wheel_effort_nm: FloatArray  # (N, 4) motor torque at the wheel
    axle_yaw_rad: FloatArray  # (N,)
    axle_roll_rad: FloatArray  # (N,)


class StateSample(Protocol):
    """One physics step's true state, as `sim.physics_world.WorldState` gives it
    (velocities in map, pybullet's convention); read-only, so frozen dataclasses fit."""

    @property
    def t_ns(self) -> int: ...
    @property
    def position_m(self) -> FloatArray: ...
    @property
    def quat_wxyz(self) -> FloatArray: ...
    @property
    def linear_velocity_mps(self) -> FloatArray: ...
    @property
    def angular_velocity_radps(self) -> FloatArray: ...
    @property
    def wheel_angle_rad(self) -> FloatArray: ...
    @property
    def wheel_torque_nm(self) -> FloatArray: ...
    @property
    def axle_yaw_rad(self) -> float: ...
    @property
    def axle_roll_rad(self) -> float: ...


def truth_from_states(
    states: Sequence[StateSample], previous: StateSample | None = None
) -> PhysicsTruth:
    """Stack physics steps into a `PhysicsTruth`: the body rate turned into base_link
    axes, the acceleration as the backward difference of the map velocity (from
    `previous`, the last step of the chunk before; zero for the very first step)."""
    t = np.array([s.t_ns for s in states], dtype=np.int64)
    q = np.array([s.quat_wxyz for s in states], dtype=np.float64)
    v = np.array([s.linear_velocity_mps for s in states], dtype=np.float64)
    w_map = np.array([s.angular_velocity_radps for s in states], dtype=np.float64)
    if previous is None:
        t_prev = np.concatenate([t[:1] - 1, t[:-1]])
        v_prev = np.concatenate([v[:1], v[:-1]])
    else:
        t_prev = np.concatenate([[previous.t_ns], t[:-1]])
        v_prev = np.concatenate([np.asarray(previous.linear_velocity_mps)[None, :], v[:-1]])
    accel = (v - v_prev) / ((t - t_prev) / 1e9)[:, None]
    return PhysicsTruth(
        t,
        np.array([s.position_m for s in states], dtype=np.float64),
        q,
        Rotation.from_quat(q, scalar_first=True).inv().apply(w_map),
        accel,
        np.array([s.wheel_angle_rad for s in states], dtype=np.float64),
        np.array([s.wheel_torque_nm for s in states], dtype=np.float64),
        np.array([s.axle_yaw_rad for s in states], dtype=np.float64),
        np.array([s.axle_roll_rad for s in states], dtype=np.float64),
    )


@dataclass
class PhysicsSensorState:
    """What the sensors carry between chunks."""

    last_t_ns: int  # stamps up to here have been published
    last_ticks: NDArray[np.int64] | None  # encoder counts at the last joint sample
    gnss_dropouts: DropoutState
    gyro_bias_radps: FloatArray
    accel_bias_mps2: FloatArray


def sample_grid(t0_ns: int, t_ns: NDArray[np.int64], rate_hz: float) -> NDArray[np.int64]:
    """Stamps that are multiples of the period, after t0_ns and within the samples."""
    period = round(1e9 / rate_hz)
    first = max(t0_ns + 1, int(t_ns[0]))
    start = -(-first // period) * period
    return np.arange(start, int(t_ns[-1]) + 1, period, dtype=np.int64)


def hold_index(truth_t_ns: NDArray[np.int64], t_ns: NDArray[np.int64]) -> NDArray[np.intp]:
    """Index of the latest truth sample at or before each stamp."""
    return np.searchsorted(truth_t_ns, t_ns, side="right") - 1


def _cov3(variance: FloatArray | float) -> tuple[float, ...]:
    v = np.broadcast_to(np.asarray(variance, dtype=np.float64), (3,))
    return tuple(float(x) for x in np.diag(v).ravel())


class PhysicsSensors:
    """The physics world's sensors; `records` turns a chunk of truth into messages."""

    def __init__(
        self,
        config: PhysicsSensorConfig,
        frame: EnuFrame,
        rng: np.random.Generator,
        start_ns: int,
    ) -> None:
        self.config = config
        self.frame = frame
        self._gnss, self._heading, self._tilt, self._imu, self._joint, drop, bias = rng.spawn(7)
        first_gap = round(drop.exponential(max(config.gnss_dropouts.mean_interval_s, 1e-9)) * 1e9)
        self.state = PhysicsSensorState(
            last_t_ns=start_ns - 1,
            last_ticks=None,
            gnss_dropouts=DropoutState(drop, start_ns + first_gap),
            gyro_bias_radps=config.gyro_bias_sigma_radps * bias.standard_normal(3),
            accel_bias_mps2=config.accel_bias_sigma_mps2 * bias.standard_normal(3),
        )
        self.ticks_per_rad = config.ticks_per_wheel_rev / (2.0 * np.pi)

    def records(self, truth: PhysicsTruth) -> Records:
        """Every sensor's records for stamps in (last published, truth.t_ns[-1]]."""
        if truth.t_ns.size == 0:
            return []
        t0 = self.state.last_t_ns
        out = self._gnss_records(truth, t0)
        out += self._tilt_records(truth, t0)
        out += self._imu_records(truth, t0)
        out += self._joint_records(truth, t0)
        self.state.last_t_ns = int(truth.t_ns[-1])
        return out

    def _gnss_records(self, truth: PhysicsTruth, t0: int) -> Records:
        c = self.config
        t = sample_grid(t0, truth.t_ns, c.gnss_rate_hz)
        if t.size == 0:
            return []
        i = hold_index(truth.t_ns, t)
        rot = Rotation.from_quat(truth.quat_wxyz[i], scalar_first=True)
        antenna = truth.position_m[i] + rot.apply(np.asarray(c.gnss_antenna_xyz_m))
        out = gnss_fixes(t, antenna, c.gnss_sigma_m, self.frame, self._gnss)
        out_mask = dropout_mask(t, c.gnss_dropouts, self.state.gnss_dropouts)
        nan = float("nan")
        for k in np.flatnonzero(out_mask):  # the receiver reports no fix, as NavSatFix does
            out[k] = (
                "/gnss/fix",
                GnssFix(
                    int(t[k]),
                    GNSS_FRAME,
                    nan,
                    nan,
                    nan,
                    (0.0,) * 9,
                    COVARIANCE_TYPE_UNKNOWN,
                    NO_FIX,
                ),
            )
        yaw, pitch, _ = rot.as_euler("ZYX").T
        noise = self._heading.standard_normal((t.size, 2))
        yaw_m = np.angle(np.exp(1j * (yaw + c.heading_sigma_rad * noise[:, 0])))
        pitch_m = pitch + c.heading_pitch_sigma_rad * noise[:, 1]
        out += [
            (
                "/gnss/heading",
                GnssHeading(
                    int(t[k]),
                    "base_link",
                    float(yaw_m[k]),
                    float(pitch_m[k]),
                    c.heading_sigma_rad**2,
                    c.heading_pitch_sigma_rad**2,
                ),
            )
            for k in np.flatnonzero(~out_mask)
        ]
        return out

    def _tilt_records(self, truth: PhysicsTruth, t0: int) -> Records:
        c = self.config
        t = sample_grid(t0, truth.t_ns, c.tilt_rate_hz)
        if t.size == 0:
            return []
        i = hold_index(truth.t_ns, t)
        _, pitch, roll = Rotation.from_quat(truth.quat_wxyz[i], scalar_first=True).as_euler("ZYX").T
        return tilt_records(t, roll, pitch, c.tilt_sigma_rad, self._tilt)

    def _imu_records(self, truth: PhysicsTruth, t0: int) -> Records:
        """Gyro: body rate plus bias and noise. Accelerometer: specific force in body
        axes, R^T (a - g) with g = (0, 0, -g) in map, so at rest it reads +g up."""
        c = self.config
        t = sample_grid(t0, truth.t_ns, c.imu_rate_hz)
        if t.size == 0:
            return []
        i = hold_index(truth.t_ns, t)
        rot = Rotation.from_quat(truth.quat_wxyz[i], scalar_first=True)
        specific = truth.linear_acceleration_mps2[i] + np.array([0.0, 0.0, c.gravity_mps2])
        noise = self._imu.standard_normal((t.size, 6))
        gyro = truth.angular_velocity_radps[i] + self.state.gyro_bias_radps
        gyro = gyro + c.gyro_sigma_radps * noise[:, :3]
        accel = rot.inv().apply(specific) + self.state.accel_bias_mps2
        accel = accel + c.accel_sigma_mps2 * noise[:, 3:]
        no_orientation = (-1.0,) + (0.0,) * 8
        gyro_cov = _cov3(c.gyro_sigma_radps**2)
        accel_cov = _cov3(c.accel_sigma_mps2**2)
        return [
            (
                "/imu/data",
                ImuSample(
                    int(t[k]),
                    "base_link",
                    None,
                    no_orientation,
                    (float(gyro[k, 0]), float(gyro[k, 1]), float(gyro[k, 2])),
                    gyro_cov,
                    (float(accel[k, 0]), float(accel[k, 1]), float(accel[k, 2])),
                    accel_cov,
                ),
            )
            for k in range(t.size)
        ]

    def _joint_records(self, truth: PhysicsTruth, t0: int) -> Records:
        """Wheel positions from integer ticks, velocities from the tick difference over
        the period (as the on-board controller), efforts as reported; axle yaw and roll
        from their joint encoders with noise."""
        c = self.config
        t = sample_grid(t0, truth.t_ns, c.joint_rate_hz)
        if t.size == 0:
            return []
        i = hold_index(truth.t_ns, t)
        ticks = encoder_ticks(truth.wheel_angle_rad[i], self.ticks_per_rad)
        last = self.state.last_ticks
        first = ticks[:1] if last is None else last[None, :]
        dticks = np.diff(np.vstack([first, ticks]), axis=0)
        self.state.last_ticks = ticks[-1].copy()
        velocity = dticks / self.ticks_per_rad * c.joint_rate_hz
        axle = self._joint.standard_normal((t.size, 2)) * c.axle_angle_sigma_rad
        yaw = truth.axle_yaw_rad[i] + axle[:, 0]
        roll = truth.axle_roll_rad[i] + axle[:, 1]
        effort = truth.wheel_effort_nm[i]
        return [
            (
                "/joint_states",
                JointStates(
                    int(t[k]),
                    JOINTS,
                    (
                        *(float(v) for v in ticks[k] / self.ticks_per_rad),
                        float(yaw[k]),
                        float(roll[k]),
                    ),
                    (*(float(v) for v in velocity[k]), 0.0, 0.0),
                    (*(float(v) for v in effort[k]), 0.0, 0.0),
                ),
            )
            for k in range(t.size)
        ]
