"""The direct CDR packer (`bags.cdr`) against rosbags' own serializer on the rosbags
message `convert.to_ros` builds (the slow, obvious path it replaces): byte for byte, on
seeded random records of every covered type, including empty strings and sequences,
non-ASCII frame ids, NaN and odd string lengths (each shifts the alignment after it)."""

from __future__ import annotations

import string
from pathlib import Path

import numpy as np
import pytest
from sunsync.datasets import records as rec
from sunsync.datasets.bags import BagWriter, read_records
from sunsync.datasets.bags.cdr import CdrEncoder
from sunsync.datasets.bags.contract import make_typestore
from sunsync.datasets.bags.convert import ros_type_of, to_ros
from sunsync.datasets.bags.profiles import PROFILES
from sunsync.datasets.errors import BagFormatError

TYPESTORE = make_typestore()


def _reference(record: object) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(to_ros(record, TYPESTORE), ros_type_of(type(record))))


def _text(rng: np.random.Generator, max_len: int = 9) -> str:
    alphabet = string.ascii_letters + "_/é"  # é: two UTF-8 bytes
    return "".join(rng.choice(list(alphabet), int(rng.integers(0, max_len + 1))))


def _floats(rng: np.random.Generator, n: int) -> tuple[float, ...]:
    values = rng.normal(0.0, 100.0, n)
    values[rng.random(n) < 0.1] = np.nan
    return tuple(values.tolist())


def _stamp(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1)) * 1_000_000_000 + int(rng.integers(0, 10**9))


def _records(rng: np.random.Generator) -> list[object]:
    """One record of each covered type, its strings and sequences of random length."""
    t = _stamp(rng)
    q = tuple(rng.normal(size=4).tolist())
    temps = tuple((_text(rng), float(v)) for v in rng.normal(20, 5, int(rng.integers(0, 4))))
    n_joints = int(rng.integers(0, 7))
    return [
        rec.Clock(t),
        rec.TfMessage(
            tuple(
                rec.TransformStamped(
                    _stamp(rng), _text(rng), _text(rng), _floats(rng, 3), _floats(rng, 4)
                )
                for _ in range(int(rng.integers(0, 4)))
            )
        ),
        rec.GnssFix(
            t,
            _text(rng),
            *_floats(rng, 3),
            _floats(rng, 9),
            int(rng.integers(0, 4)),
            int(rng.integers(-1, 3)),
        ),
        rec.Tilt(t, _text(rng), *rng.normal(0, 0.2, 2).tolist(), float(rng.random())),
        rec.JointStates(
            t,
            tuple(_text(rng) for _ in range(n_joints)),
            _floats(rng, n_joints),
            _floats(rng, int(rng.integers(0, 7))),
            _floats(rng, int(rng.integers(0, 3))),
        ),
        rec.Odometry(
            t,
            _text(rng),
            _text(rng),
            _floats(rng, 3),
            q,  # type: ignore[arg-type]
            _floats(rng, 3),  # type: ignore[arg-type]
            _floats(rng, 3),  # type: ignore[arg-type]
            _floats(rng, 36),
            _floats(rng, 36),
        ),
        rec.BatteryState(t, _text(rng), *rng.normal(10, 5, 5).tolist()),
        rec.PowerTelemetry(t, _floats(rng, 2), _floats(rng, 2), *_floats(rng, 2)),  # type: ignore[arg-type]
        rec.HardwareStatus(
            t,
            bool(rng.random() < 0.5),
            tuple(bool(b) for b in rng.random(4) < 0.5),  # type: ignore[arg-type]
            _floats(rng, 4),  # type: ignore[arg-type]
            temps,
        ),
        rec.BumperEvent(
            t,
            _text(rng),
            bool(rng.random() < 0.5),
            None if rng.random() < 0.5 else float(rng.random()),
            None if rng.random() < 0.5 else float(rng.normal()),
        ),
        rec.ExecutiveStatus(t, int(rng.integers(-1, 20)), *_floats(rng, 2), int(rng.integers(9))),
        rec.LinkState(t, bool(rng.random() < 0.5)),
        rec.AutonomyModeState(t, list(rec.AutonomyMode)[int(rng.integers(len(rec.AutonomyMode)))]),
        rec.Diagnostics(
            t,
            tuple(
                rec.DiagnosticStatus(
                    _text(rng),
                    int(rng.integers(0, 4)),
                    _text(rng),
                    _text(rng),
                    tuple((_text(rng), _text(rng)) for _ in range(int(rng.integers(0, 3)))),
                )
                for _ in range(int(rng.integers(0, 4)))
            ),
        ),
    ]


def test_every_covered_type_is_packed_as_rosbags_serialises_it() -> None:
    rng = np.random.default_rng(8)
    encoder = CdrEncoder()
    seen: set[type] = set()
    for _ in range(200):
        for record in _records(rng):
            assert encoder.encode(record) == _reference(record), record
            seen.add(type(record))
    assert all(encoder.covers(t) for t in seen)
    assert len(seen) == 14  # every type the encoder packs is exercised


def test_kinematic_mission_records_match_rosbags() -> None:
    """The records exactly as the kinematic world makes them (its float types, frame ids)."""
    from sunsync.sim.kinematic import PROCESSES

    t = 1_000_000_000_123
    statuses = tuple(
        rec.DiagnosticStatus(p, 0, "ok", "hyperion", (("heartbeat_ns", str(t)),)) for p in PROCESSES
    )
    records = [
        rec.Diagnostics(t, statuses),
        rec.HardwareStatus(t, False, (True,) * 4, (np.float64(1.5),) * 4, ()),  # type: ignore[arg-type]
        rec.BumperEvent(t, "front_axle", False, None, None),
        rec.Odometry(
            t,
            "odom",
            "base_link",
            (1.0, 2.0, 0.0),
            (1.0, 0.0, 0.0, 0.0),
            (0.3, 0.0, 0.0),
            (0.0, 0.0, 0.01),
            (0.0,) * 36,
            (0.0,) * 36,
        ),
    ]
    encoder = CdrEncoder()
    for record in records:
        assert encoder.encode(record) == _reference(record)


def test_uncovered_types_are_left_to_the_general_path() -> None:
    encoder = CdrEncoder()
    grid = rec.OccupancyGrid(0, "map", 0.5, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                             np.zeros((2, 3), dtype=np.int8))  # fmt: skip
    assert not encoder.covers(rec.OccupancyGrid)
    assert encoder.encode(grid) is None


def test_a_value_that_does_not_fit_still_gets_the_general_error(tmp_path: Path) -> None:
    """A wrong-sized covariance fails in the packer; the writer then takes the general
    path, whose BagFormatError names the field (the packer must not write garbage)."""
    bad = rec.Odometry(1, "odom", "base_link", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                       (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0,) * 35, (0.0,) * 36)  # fmt: skip
    with pytest.raises(ValueError):
        CdrEncoder().encode(bad)
    with (
        BagWriter(tmp_path / "bag", profile=PROFILES["full"]) as bag,
        pytest.raises(BagFormatError, match="pose_covariance"),
    ):
        bag.write("/wheel_odom", bad)
    with BagWriter(tmp_path / "bag2", profile=PROFILES["full"]) as bag:
        huge = rec.ExecutiveStatus(1, 2**40, 0.0, 0.0, 0)  # goal_index is an int32
        with pytest.raises(BagFormatError, match="ExecutiveStatus"):
            bag.write("/executive/status", huge)


# Records that do not come back as they went (float32 fields, roll/pitch through a
# quaternion, a bearing without a range); their bytes are compared above.
LOSSY = {rec.BatteryState, rec.Tilt, rec.BumperEvent}


def test_packed_bags_read_back_as_the_records(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    topic_of = {
        rec.Clock: "/clock",
        rec.TfMessage: "/tf",
        rec.GnssFix: "/gnss/fix",
        rec.Tilt: "/tilt",
        rec.JointStates: "/joint_states",
        rec.Odometry: "/wheel_odom",
        rec.BatteryState: "/power/bus_a",
        rec.PowerTelemetry: "/power/telemetry",
        rec.HardwareStatus: "/hardware/status",
        rec.BumperEvent: "/bumper",
        rec.ExecutiveStatus: "/executive/status",
        rec.LinkState: "/link",
        rec.AutonomyModeState: "/autonomy/mode",
        rec.Diagnostics: "/diagnostics",
    }
    written = []
    with BagWriter(tmp_path / "bag", profile=PROFILES["full"]) as bag:
        for k in range(3):
            for r in _records(rng):
                if isinstance(r, rec.TfMessage) and not r.transforms:
                    continue  # no stamp to write it at
                if type(r) in LOSSY:
                    continue
                stamped = r if isinstance(r, rec.TfMessage) else _restamp(r, k)
                bag.write(topic_of[type(r)], stamped)
                written.append(stamped)
    read = [r for _, _, r in read_records(tmp_path / "bag")]
    assert sorted(map(repr, read)) == sorted(map(repr, written))


def _restamp(record: object, k: int) -> object:
    import dataclasses

    return dataclasses.replace(record, t_ns=k * 1_000_000_000)  # type: ignore[type-var]
