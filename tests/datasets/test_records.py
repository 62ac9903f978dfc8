"""Records: frozen, arrays read-only, equality that works for numpy fields."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sunsync.datasets import records as r
from sunsync.datasets.bags import TOPICS


def _depth(values: np.ndarray) -> r.Image:
    return r.Image(5, "cam", r.ImageEncoding.DEPTH_32FC1, values)


def test_records_are_frozen() -> None:
    fix = r.GnssFix(1, "gnss", 75.4, -89.8, 10.0, (1.0,) * 9)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fix.altitude_m = 11.0  # type: ignore[misc]
    assert fix.covariance_type == 3  # NavSatFix.COVARIANCE_TYPE_KNOWN
    assert fix.status == 2  # NavSatStatus.STATUS_GBAS_FIX


def test_array_fields_are_read_only_views_without_touching_the_caller() -> None:
    pixels = np.zeros((2, 3), dtype=np.uint8)
    image = r.Image(1, "cam", r.ImageEncoding.MONO8, pixels)
    assert not image.pixels.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        image.pixels[0, 0] = 1
    assert pixels.flags.writeable  # the caller's array keeps its flags
    assert np.shares_memory(image.pixels, pixels)  # no copy


def test_array_equality_compares_values_dtype_and_shape() -> None:
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 10, size=(3, 4)).astype(np.float32)
    a[1, 1] = np.nan  # invalid depth
    assert _depth(a) == _depth(a.copy())  # NaN equals NaN here
    b = a.copy()
    b[2, 3] += 1.0
    assert _depth(a) != _depth(b)
    assert _depth(a) != _depth(a.astype(np.float64))
    assert _depth(a) != _depth(a.reshape(4, 3))
    assert _depth(a) != r.Image(6, "cam", r.ImageEncoding.DEPTH_32FC1, a)


def test_array_records_are_unhashable_plain_records_hashable() -> None:
    grid = r.OccupancyGrid(
        1, "odom", 0.2, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), np.zeros((2, 2), np.int8)
    )
    with pytest.raises(TypeError):
        hash(grid)
    status = r.DiagnosticStatus("n", r.DiagnosticLevel.WARN, "m", "h", (("k", "v"),))
    assert hash(status) == hash(r.DiagnosticStatus("n", 1, "m", "h", (("k", "v"),)))


def test_laser_scan_arrays_become_float32() -> None:
    scan = r.LaserScan(1, "laser", -1.0, 1.0, 0.5, 0.0, 0.1, 0.1, 30.0, [1.0, 2.0, np.inf], [])
    assert scan.ranges_m.dtype == np.float32
    assert scan.intensities.shape == (0,)


def test_every_contract_record_type_is_listed() -> None:
    assert {spec.record_type for spec in TOPICS.values()} == set(r.TOPIC_RECORD_TYPES)
    for cls in r.TOPIC_RECORD_TYPES:
        assert dataclasses.is_dataclass(cls)
        assert cls.__dataclass_params__.frozen  # type: ignore[attr-defined]


def test_core_records_keep_the_agreed_field_names() -> None:
    """Mission code written elsewhere relies on these exact names and order."""

    def names(cls: type) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    assert names(r.ImuSample) == [
        "t_ns",
        "frame_id",
        "quat_wxyz",
        "orientation_covariance",
        "angular_velocity_radps",
        "angular_velocity_covariance",
        "linear_acceleration_mps2",
        "linear_acceleration_covariance",
    ]
    assert names(r.Odometry) == [
        "t_ns",
        "frame_id",
        "child_frame_id",
        "position_m",
        "quat_wxyz",
        "linear_velocity_mps",
        "angular_velocity_radps",
        "pose_covariance",
        "twist_covariance",
    ]
    assert names(r.BatteryState) == [
        "t_ns",
        "bus",
        "voltage_v",
        "current_a",
        "charge_ah",
        "capacity_ah",
        "percentage",
    ]
    assert names(r.PlanWaypoint) == ["t_ns", "x_m", "y_m", "speed_mps", "energy_wh", "action"]
    assert names(r.DiagnosticStatus) == ["name", "level", "message", "hardware_id", "values"]
    assert [m.value for m in r.AutonomyMode] == [
        "autonomous",
        "safeguarded_teleop",
        "monitored_teleop",
    ]
