"""Physics-world sensors: exact encoder ticks, gravity in the accelerometer, dGPS
noise and drop-outs, heading, tilt, and independence from how time is chunked."""

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sunsync.datasets.bags import PROFILES, BagWriter, read_records
from sunsync.datasets.errors import SensorConfigError
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, ImuSample, JointStates, Tilt
from sunsync.datasets.scenarios import Scenario, load_scenario
from sunsync.sim.physics_sensors import (
    Dropouts,
    PhysicsSensorConfig,
    PhysicsSensors,
    PhysicsTruth,
    truth_from_states,
)

T0 = 995_500_800 * 1_000_000_000  # 2001-07-19T00:00:00Z
STEP_NS = 5_000_000  # a 200 Hz physics step


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario("devon-2001")


def _frame(sc: Scenario) -> EnuFrame:
    s = sc.site
    return EnuFrame(s.body, s.latitude_deg, s.longitude_deg, s.elevation_m)


def _truth(
    n: int,
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
    speed_mps: float = 0.0,
    wheel_radps: list[float] | None = None,
) -> PhysicsTruth:
    """Steady motion along the heading at 200 Hz, wheels at constant speeds."""
    t = T0 + STEP_NS * np.arange(n, dtype=np.int64)
    s = (t - T0) / 1e9
    yaw = rpy[2]
    pos = np.column_stack([speed_mps * s * np.cos(yaw), speed_mps * s * np.sin(yaw), 0 * s])
    q = Rotation.from_euler("ZYX", [rpy[2], rpy[1], rpy[0]]).as_quat(scalar_first=True)
    w = np.zeros(4) if wheel_radps is None else np.asarray(wheel_radps, float)
    return PhysicsTruth(
        t,
        pos,
        np.tile(q, (n, 1)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        s[:, None] * w[None, :],
        np.full((n, 4), 3.0),
        np.full(n, 0.1),
        np.full(n, -0.05),
    )


def _of(records: list[tuple[str, object]], kind: type) -> list[Any]:
    return [r for _, r in records if isinstance(r, kind)]


def test_encoder_ticks_are_the_exact_integer_counts_of_the_wheel_angle(scenario: Scenario) -> None:
    cfg = PhysicsSensorConfig.from_scenario(scenario)
    # 2048 counts x 4 (quadrature) x 80:1 x chain 1.0 per wheel revolution (section 2.1)
    assert cfg.ticks_per_wheel_rev == 2048 * 4 * 80 * 1.0
    truth = _truth(2001, wheel_radps=[0.9, 0.8, 0.7, -0.6])
    sensors = PhysicsSensors(cfg, _frame(scenario), np.random.default_rng(1), T0)
    joints = _of(sensors.records(truth), JointStates)
    assert len(joints) == 51  # 10 s at 5 Hz, both ends included
    tpr = cfg.ticks_per_wheel_rev / (2 * np.pi)
    for js in joints:
        k = (js.t_ns - T0) // STEP_NS
        ticks = np.rint(np.array(js.positions[:4]) * tpr).astype(np.int64)
        assert np.array_equal(ticks, np.floor(truth.wheel_angle_rad[k] * tpr).astype(np.int64))
    # velocity from tick differences: within one count per period of the truth
    v = np.array([js.velocities[:4] for js in joints[1:]])
    assert np.all(np.abs(v - [0.9, 0.8, 0.7, -0.6]) <= 5.0 / tpr + 1e-12)
    # axle yaw and roll with the scenario's 0.2 deg encoder noise
    yaw = np.array([js.positions[4] for js in joints])
    assert abs(yaw.mean() - 0.1) < 4 * cfg.axle_angle_sigma_rad / np.sqrt(len(yaw))
    assert joints[0].names[-2:] == ("axle_yaw", "axle_roll")
    assert joints[0].efforts[:4] == (3.0, 3.0, 3.0, 3.0)


def test_imu_at_rest_reads_gravity_in_the_body_frame(scenario: Scenario) -> None:
    cfg = PhysicsSensorConfig.from_scenario(scenario)
    roll, pitch = 0.1, -0.2
    sensors = PhysicsSensors(cfg, _frame(scenario), np.random.default_rng(2), T0)
    imu = _of(sensors.records(_truth(4001, (roll, pitch, 0.7))), ImuSample)
    assert len(imu) == 20 * 50 + 1  # 50 Hz
    acc = np.array([s.linear_acceleration_mps2 for s in imu])
    g = cfg.gravity_mps2
    # specific force at rest is +g along map up, seen in body axes
    expected = g * np.array(
        [-np.sin(pitch), np.cos(pitch) * np.sin(roll), np.cos(pitch) * np.cos(roll)]
    )
    # mean of 1001 samples: noise averages to 0.02 / 32 m/s^2; the turn-on bias is 0.02 m/s^2
    # sigma per axis, so 5 sigma of bias bounds it
    np.testing.assert_allclose(acc.mean(axis=0), expected, atol=5 * cfg.accel_bias_sigma_mps2)
    assert np.linalg.norm(acc.mean(axis=0)) == pytest.approx(g, abs=0.15)
    gyro = np.array([s.angular_velocity_radps for s in imu])
    assert np.all(np.abs(gyro.mean(axis=0)) < 5 * cfg.gyro_bias_sigma_radps)
    assert imu[0].quat_wxyz is None and imu[0].orientation_covariance[0] == -1.0


def test_gnss_noise_is_a_few_cm_and_heading_and_tilt_follow_the_pose(scenario: Scenario) -> None:
    cfg = PhysicsSensorConfig.from_scenario(scenario, gnss_dropouts=Dropouts())
    frame = _frame(scenario)
    yaw = 2.5
    truth = _truth(60001, (0.03, 0.05, yaw), speed_mps=0.3)  # 300 s at 0.3 m/s
    recs = PhysicsSensors(cfg, frame, np.random.default_rng(3), T0).records(truth)
    fixes = _of(recs, GnssFix)
    assert len(fixes) == 301
    enu = frame.to_enu(
        *np.array([(f.latitude_deg, f.longitude_deg, f.altitude_m) for f in fixes]).T
    )
    k = (np.array([f.t_ns for f in fixes]) - T0) // STEP_NS
    err = enu - truth.position_m[k]
    # 3 cm sigma per axis (section 3.1.1: under 5 cm): the sample sigma of 301 is within 15 %
    assert err.std(axis=0) == pytest.approx([0.03] * 3, rel=0.15)
    assert fixes[0].position_covariance_m2[0] == pytest.approx(0.03**2)
    heading = _of(recs, GnssHeading)
    assert len(heading) == 301
    d_yaw = np.angle(np.exp(1j * (np.array([h.yaw_rad for h in heading]) - yaw)))
    assert np.std(d_yaw) == pytest.approx(cfg.heading_sigma_rad, rel=0.15)
    tilt = _of(recs, Tilt)
    assert np.mean([t.roll_rad for t in tilt]) == pytest.approx(
        0.03, abs=4 * cfg.tilt_sigma_rad / 17
    )
    assert np.mean([t.pitch_rad for t in tilt]) == pytest.approx(
        0.05, abs=4 * cfg.tilt_sigma_rad / 17
    )


def test_dropouts_scheduled_and_random_remove_fixes_and_heading(scenario: Scenario) -> None:
    window = (T0 + 100 * 10**9, T0 + 130 * 10**9)
    drop = Dropouts((window,), mean_interval_s=60.0, mean_duration_s=10.0)
    cfg = PhysicsSensorConfig.from_scenario(scenario, gnss_dropouts=drop)
    recs = PhysicsSensors(cfg, _frame(scenario), np.random.default_rng(4), T0).records(
        _truth(120001)
    )
    fixes = _of(recs, GnssFix)
    out = np.array([f.status == -1 for f in fixes])
    t = np.array([f.t_ns for f in fixes])
    in_window = (t >= window[0]) & (t < window[1])
    assert out[in_window].all()  # scheduled: exactly 30 s without a fix
    assert all(np.isnan(f.latitude_deg) for f, o in zip(fixes, out, strict=True) if o)
    random_out = out & ~in_window
    # random: ~10 s out of every ~70 s, so ~14 % of 570 s outside the window; seeded
    assert 0.03 < random_out.sum() / (~in_window).sum() < 0.35
    heading_t = {h.t_ns for h in _of(recs, GnssHeading)}
    assert heading_t == set(t[~out].tolist())  # the receiver gives no heading either


def test_records_do_not_depend_on_how_time_is_chunked(scenario: Scenario) -> None:
    cfg = PhysicsSensorConfig.from_scenario(scenario, gnss_dropouts=Dropouts((), 5.0, 2.0))
    truth = _truth(6001, (0.02, -0.01, 1.0), speed_mps=0.25, wheel_radps=[1, 1, 1, 1])
    whole = PhysicsSensors(cfg, _frame(scenario), np.random.default_rng(5), T0).records(truth)
    parts = PhysicsSensors(cfg, _frame(scenario), np.random.default_rng(5), T0)
    chunked = []
    for a, b in ((0, 1000), (1000, 1001), (1001, 4567), (4567, 6001)):
        chunked += parts.records(
            dataclasses.replace(
                truth,
                **{f.name: getattr(truth, f.name)[a:b] for f in dataclasses.fields(truth)},
            )
        )
    key = lambda r: (r[0], r[1].t_ns)  # noqa: E731
    a_sorted, b_sorted = sorted(whole, key=key), sorted(chunked, key=key)
    assert len(a_sorted) == len(b_sorted)
    for (ta, ra), (tb, rb) in zip(a_sorted, b_sorted, strict=True):
        assert ta == tb and repr(ra) == repr(rb)  # repr: NaN fixes compare equal


@dataclasses.dataclass(frozen=True)
class _State:
    t_ns: int
    position_m: np.ndarray
    quat_wxyz: np.ndarray
    linear_velocity_mps: np.ndarray
    angular_velocity_radps: np.ndarray
    wheel_angle_rad: np.ndarray
    wheel_torque_nm: np.ndarray
    axle_yaw_rad: float
    axle_roll_rad: float


def test_truth_from_world_states_turns_rates_into_body_axes_and_differences_velocity() -> None:
    """A body rolled 90 deg turning about map z turns about its own y axis (R^T w);
    speeding up at 0.5 m/s^2 reads 0.5 m/s^2 from the second step on."""
    q = Rotation.from_euler("ZYX", [0.3, 0.0, np.pi / 2]).as_quat(scalar_first=True)
    states = [
        _State(
            T0 + k * STEP_NS,
            np.zeros(3),
            q,
            np.array([0.5 * k * STEP_NS / 1e9, 0, 0]),
            np.array([0.0, 0.0, 0.2]),
            np.zeros(4),
            np.zeros(4),
            0.0,
            0.0,
        )
        for k in range(10)
    ]
    truth = truth_from_states(states)
    expected = Rotation.from_quat(q, scalar_first=True).inv().apply([0.0, 0.0, 0.2])
    np.testing.assert_allclose(truth.angular_velocity_radps, np.tile(expected, (10, 1)), atol=1e-12)
    assert abs(expected[1]) == pytest.approx(0.2)  # rolled 90 deg: map z is along body y
    np.testing.assert_allclose(truth.linear_acceleration_mps2[1:, 0], 0.5, rtol=1e-9)
    assert truth.linear_acceleration_mps2[0, 0] == 0.0  # no step before the first
    tail = truth_from_states(states[4:], previous=states[3])
    np.testing.assert_array_equal(tail.linear_acceleration_mps2, truth.linear_acceleration_mps2[4:])


def test_sensor_records_round_trip_through_a_bag(scenario: Scenario, tmp_path: Path) -> None:
    drop = Dropouts(((T0 + 2 * 10**9, T0 + 4 * 10**9),))
    cfg = PhysicsSensorConfig.from_scenario(scenario, gnss_dropouts=drop)
    recs = PhysicsSensors(cfg, _frame(scenario), np.random.default_rng(6), T0).records(
        _truth(1201, (0.01, 0.02, 0.3), 0.2, [0.5, 0.5, 0.5, 0.5])
    )
    recs.sort(key=lambda r: r[1].t_ns)
    with BagWriter(tmp_path / "bag", profile=PROFILES["full"]) as bag:
        for topic, rec in recs:
            bag.write(topic, rec)
    back = list(read_records(tmp_path / "bag"))
    assert sorted({t for t, _, _ in back}) == sorted({t for t, _ in recs})
    assert len(back) == len(recs)
    no_fix = [r for t, _, r in back if t == "/gnss/fix" and r.status == -1]
    assert len(no_fix) == 2  # the stamps at 2 s and 3 s of the scheduled drop-out
    imu = [r for t, _, r in back if t == "/imu/data"]
    assert imu[0].quat_wxyz is None
    joints = [r for t, _, r in back if t == "/joint_states"]
    assert joints == [r for t, r in recs if t == "/joint_states"]


def test_bad_configurations_are_refused_with_the_field_named(scenario: Scenario) -> None:
    with pytest.raises(SensorConfigError, match="ends before it starts"):
        Dropouts(((T0 + 10, T0),))
    with pytest.raises(SensorConfigError, match="imu_rate_hz"):
        PhysicsSensorConfig.from_scenario(scenario, imu_rate_hz=0.0)
    with pytest.raises(SensorConfigError, match="whole number of nanoseconds"):
        PhysicsSensorConfig.from_scenario(scenario, imu_rate_hz=3e8)
