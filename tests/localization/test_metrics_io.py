"""Trajectory files and bag topics: round trips, and errors that name the file and line."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sunsync.datasets.bags.io import BagWriter
from sunsync.datasets.errors import BagFormatError, SunsyncError
from sunsync.datasets.records import Odometry
from sunsync.localization.metrics import Trajectory
from sunsync.localization.trajectory_io import (
    read_kitti,
    read_trajectory,
    read_tum,
    write_kitti,
    write_tum,
)

ZERO36 = (0.0,) * 36


def _traj(seed: int, n: int = 30) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = 1_700_000_000_123_456_789 + np.arange(n, dtype=np.int64) * 33_333_333
    xyzw = Rotation.random(n, random_state=rng).as_quat()
    xyz = rng.normal(0.0, 20.0, (n, 3))
    return Trajectory(t, xyz, np.column_stack([xyzw[:, 3], xyzw[:, :3]]))


def _same_rotation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest angle (rad) between two stacks of quaternions (q and -q are one rotation)."""
    return float(np.max(2 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=1)), 0.0, 1.0))))


def test_kitti_round_trip(tmp_path: Path) -> None:
    traj = _traj(1)
    path = tmp_path / "poses.txt"
    write_kitti(path, traj)
    back = read_trajectory(str(path))  # sniffed: 12 fields per line
    assert back.t_ns is None  # KITTI has no stamps
    # repr() writes floats exactly; the matrix <-> quaternion trip costs a few ulp
    assert np.abs(back.positions_m - traj.positions_m).max() == 0.0
    assert _same_rotation(back.quat_wxyz, traj.quat_wxyz) <= 1e-7  # rad; arccos near 1


def test_tum_round_trip_keeps_nanosecond_stamps(tmp_path: Path) -> None:
    traj = _traj(2)
    path = tmp_path / "traj.tum"
    write_tum(path, traj)
    back = read_tum(path)
    assert back.t_ns is not None and traj.t_ns is not None
    assert np.array_equal(back.t_ns, traj.t_ns)  # decimal seconds parsed exactly
    assert np.abs(back.positions_m - traj.positions_m).max() == 0.0
    assert _same_rotation(back.quat_wxyz, traj.quat_wxyz) <= 1e-7


def test_tum_reader_skips_comments_and_normalises_quaternions(tmp_path: Path) -> None:
    f = tmp_path / "t.txt"
    f.write_text(
        "# timestamp tx ty tz qx qy qz qw\n\n1.25 1 2 3 0 0 0 2\n"
        "  # late comment\n2 4 5 6 0 0 1 1\n"
    )
    traj = read_trajectory(f"tum:{f}")
    assert traj.t_ns is not None
    assert traj.t_ns.tolist() == [1_250_000_000, 2_000_000_000]
    assert traj.positions_m.tolist() == [[1, 2, 3], [4, 5, 6]]
    assert np.allclose(traj.quat_wxyz, [[1, 0, 0, 0], [2**-0.5, 0, 0, 2**-0.5]], atol=1e-15)


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n", 2, "7 fields"),
        ("# c\n1 0 0 0 0 0 0 1\n2 0 x 0 0 0 0 1\n", 3, "not 8 finite numbers"),
        ("1 0 0 0 0 0 0 1\n2 0 nan 0 0 0 0 1\n", 2, "not 8 finite numbers"),
        ("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 0\n", 2, "quaternion"),
        ("1 0 0 0 0 0 0 1\nabc 0 0 0 0 0 0 1\n", 2, "not 8 finite numbers"),
    ],
)
def test_bad_tum_file_names_file_and_line(tmp_path: Path, text: str, line: int, what: str) -> None:
    f = tmp_path / "bad.txt"
    f.write_text(text)
    with pytest.raises(SunsyncError) as info:
        read_tum(f)
    message = str(info.value)
    assert str(f) in message
    assert f"line {line}" in message
    assert what in message
    assert "fix" in message or "write" in message  # says what to do


def test_bad_kitti_rotation_names_file_and_line(tmp_path: Path) -> None:
    f = tmp_path / "bad_kitti.txt"
    f.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n2 0 0 0 0 1 0 0 0 0 1 0\n")
    with pytest.raises(SunsyncError, match=rf"{f}, line 2: the 3x3 block is not a rotation"):
        read_kitti(f)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (None, "does not exist"),
        ("# only comments\n", "holds no poses"),
        ("1 2 3\n", "line 1: 3 fields"),
    ],
)
def test_unusable_files_say_why(tmp_path: Path, content: str | None, match: str) -> None:
    f = tmp_path / "x.txt"
    if content is not None:
        f.write_text(content)
    with pytest.raises(SunsyncError, match=match):
        read_trajectory(str(f))


def test_bag_spec_errors(tmp_path: Path, shared_data) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SunsyncError, match="bag:PATH:/topic"):
        read_trajectory("bag:run.mcap")
    with pytest.raises(BagFormatError, match="does not exist"):
        read_trajectory(f"bag:{tmp_path / 'none.mcap'}:/odom")
    bag = shared_data("bags", "nav2_turtlebot.mcap")
    with pytest.raises(
        BagFormatError, match=r"no topic /nope; pose topics in it: /amcl_pose, /odom"
    ):
        read_trajectory(f"bag:{bag}:/nope")
    with pytest.raises(BagFormatError, match="tf2_msgs/msg/TFMessage"):
        read_trajectory(f"bag:{bag}:/tf")


def test_contract_odometry_topic_reads_from_records(tmp_path: Path) -> None:
    traj = _traj(3, n=12)
    assert traj.t_ns is not None
    path = tmp_path / "gt_bag"
    with BagWriter(path) as bag:
        for k in range(len(traj)):
            rec = Odometry(
                int(traj.t_ns[k]),
                "map",
                "base_link",
                tuple(float(v) for v in traj.positions_m[k]),
                tuple(float(v) for v in traj.quat_wxyz[k]),
                (0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0),
                ZERO36,
                ZERO36,
            )
            bag.write("/ground_truth/odometry", rec)
    back = read_trajectory(f"bag:{path}:/ground_truth/odometry")
    assert back.t_ns is not None
    assert np.array_equal(back.t_ns, traj.t_ns)
    assert np.abs(back.positions_m - traj.positions_m).max() == 0.0  # float64 in CDR
    assert _same_rotation(back.quat_wxyz, traj.quat_wxyz) <= 1e-7
