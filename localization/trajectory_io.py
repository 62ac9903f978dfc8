"""Reading and writing trajectories: TUM and KITTI text files, and bag topics.

- TUM: one pose per line, `timestamp tx ty tz qx qy qz qw` (seconds, metres,
  quaternion x y z w); blank lines and lines starting with '#' are skipped.
- KITTI: one pose per line, the 12 numbers of the 3x4 matrix [R | t]
  row-major; no stamps, so KITTI trajectories are associated by index.
- Bag: `bag:PATH:/topic`, a topic of nav_msgs/Odometry,
  geometry_msgs/PoseStamped or geometry_msgs/PoseWithCovarianceStamped in a ROS 1
  or ROS 2 bag; the stamp is the message header's (as evo reads bags).

`read_trajectory(spec)` chooses by the spec: `bag:...`, `tum:PATH`,
`kitti:PATH`, or a text file whose first pose line has 8 (TUM) or 12 (KITTI)
numbers.
"""

from __future__ import annotations

import os
import tempfile
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import BagFormatError, SunsyncError
from sunsync.localization.alignment import matrix_to_quat, quat_to_matrix
from sunsync.localization.metrics import Trajectory

_TUM_FIELDS: Final = 8
_KITTI_FIELDS: Final = 12
_POSE_TYPES: Final = (
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
)
_SPEC_HELP: Final = (
    "give a TUM or KITTI text file (optionally as tum:PATH or kitti:PATH) or bag:PATH:/topic"
)


def _pose_lines(path: Path) -> list[tuple[int, list[str]]]:
    """(1-based line number, fields) of every non-blank, non-comment line."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SunsyncError(f"trajectory file {path} does not exist; {_SPEC_HELP}") from None
    except (OSError, UnicodeDecodeError) as exc:
        msg = f"cannot read trajectory file {path}: {exc}; {_SPEC_HELP}"
        raise SunsyncError(msg) from None
    rows = [
        (n, line.split())
        for n, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows:
        raise SunsyncError(f"trajectory file {path} holds no poses; {_SPEC_HELP}")
    return rows


def _numbers(
    path: Path, rows: list[tuple[int, list[str]]], width: int, layout: str
) -> NDArray[np.float64]:
    """The rows as an (N, width) float array; errors name the first bad line."""
    for n, fields in rows:
        if len(fields) != width:
            msg = (
                f"{path}, line {n}: {len(fields)} fields where a {layout} pose line has "
                f"{width}; fix or comment out ('#') that line"
            )
            raise SunsyncError(msg)
    try:
        values = np.array([fields for _, fields in rows], dtype=np.float64)
    except ValueError:  # a field that is not a number: find the first such line
        bad = next(k for k, (_, fields) in enumerate(rows) if not _finite_numbers(fields))
    else:
        finite = np.all(np.isfinite(values), axis=1)
        if finite.all():
            return values
        bad = int(np.argmin(finite))
    n, fields = rows[bad]
    msg = (
        f"{path}, line {n}: {' '.join(fields)!r} is not {width} finite numbers "
        f"({layout}); fix or comment out ('#') that line"
    )
    raise SunsyncError(msg)


def _finite_numbers(fields: list[str]) -> bool:
    try:
        return bool(np.all(np.isfinite([float(f) for f in fields])))
    except ValueError:
        return False


def _stamp_ns(path: Path, n: int, text: str) -> int:
    """Seconds as written (decimal, any precision) to integer nanoseconds, exactly."""
    try:
        value = Decimal(text)
    except InvalidOperation:
        value = Decimal("nan")
    if not value.is_finite():
        msg = f"{path}, line {n}: timestamp {text!r} is not a number of seconds; fix that line"
        raise SunsyncError(msg)
    return int((value * 1_000_000_000).to_integral_value())


def read_tum(path: str | os.PathLike[str]) -> Trajectory:
    """A TUM trajectory file (`timestamp tx ty tz qx qy qz qw` per line)."""
    p = Path(path)
    rows = _pose_lines(p)
    layout = "TUM (timestamp tx ty tz qx qy qz qw)"
    values = _numbers(p, rows, _TUM_FIELDS, layout)
    t_ns = np.array([_stamp_ns(p, n, f[0]) for n, f in rows], dtype=np.int64)
    quat_xyzw = values[:, 4:8]
    norm = np.linalg.norm(quat_xyzw, axis=1)
    if np.any(norm < 1e-9):
        n = rows[int(np.argmax(norm < 1e-9))][0]
        msg = f"{p}, line {n}: the quaternion qx qy qz qw is zero; write a unit quaternion"
        raise SunsyncError(msg)
    quat_wxyz = np.concatenate([quat_xyzw[:, 3:], quat_xyzw[:, :3]], axis=1)
    return Trajectory(t_ns, values[:, 1:4], quat_wxyz)


def read_kitti(path: str | os.PathLike[str]) -> Trajectory:
    """A KITTI pose file (3x4 [R | t] row-major per line); no stamps."""
    p = Path(path)
    rows = _pose_lines(p)
    values = _numbers(p, rows, _KITTI_FIELDS, "KITTI (3x4 matrix, row-major)")
    mats = values.reshape(-1, 3, 4)
    rot = mats[:, :, :3]
    # A rotation block must be orthonormal with det +1 (to the file's precision).
    err = np.abs(np.einsum("nij,nkj->nik", rot, rot) - np.eye(3)).max(axis=(1, 2))
    bad = (err > 1e-3) | (np.linalg.det(rot) < 0.0)
    if bad.any():
        n = rows[int(np.argmax(bad))][0]
        msg = (
            f"{p}, line {n}: the 3x3 block is not a rotation (R R^T deviates from I by "
            f"{err[int(np.argmax(bad))]:.3g}); write the pose as a rotation and translation"
        )
        raise SunsyncError(msg)
    return Trajectory(None, mats[:, :, 3], matrix_to_quat(rot))


def _write_text_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_kitti(path: str | os.PathLike[str], traj: Trajectory) -> None:
    """Write `traj` as a KITTI pose file (atomically); stamps are dropped."""
    mats = np.concatenate([quat_to_matrix(traj.quat_wxyz), traj.positions_m[:, :, None]], axis=2)
    lines = [" ".join(repr(float(v)) for v in row) for row in mats.reshape(-1, 12)]
    _write_text_atomic(Path(path), "\n".join(lines) + "\n")


def write_tum(path: str | os.PathLike[str], traj: Trajectory) -> None:
    """Write `traj` as a TUM file (atomically), stamps with 9 decimals."""
    if traj.t_ns is None:
        raise SunsyncError(f"cannot write {path} as TUM: the trajectory has no stamps")
    q = traj.quat_wxyz
    cols = np.concatenate([traj.positions_m, q[:, 1:], q[:, :1]], axis=1)
    lines = [
        f"{t // 1_000_000_000}.{t % 1_000_000_000:09d} " + " ".join(repr(float(v)) for v in row)
        for t, row in zip(traj.t_ns.tolist(), cols, strict=True)
    ]
    _write_text_atomic(Path(path), "# timestamp tx ty tz qx qy qz qw\n" + "\n".join(lines) + "\n")


def _pose_of(msg: Any) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """(header stamp ns, xyz, wxyz) of a pose-carrying record or rosbags message."""
    if hasattr(msg, "position_m") and hasattr(msg, "quat_wxyz"):  # a sunsync record
        return int(msg.t_ns), tuple(msg.position_m), tuple(msg.quat_wxyz)
    stamp = msg.header.stamp
    pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
    p, o = pose.position, pose.orientation
    return (
        int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        (p.x, p.y, p.z),
        (o.w, o.x, o.y, o.z),
    )


def read_bag_topic(path: str | os.PathLike[str], topic: str) -> Trajectory:
    """The poses on `topic` of a bag, stamped by their message headers."""
    from contextlib import closing

    from sunsync.datasets.bags.io import open_reader, read_records

    with closing(open_reader(path)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    if topic not in types:
        listed = ", ".join(t for t, ty in sorted(types.items()) if ty in _POSE_TYPES) or "none"
        msg = f"bag {path} has no topic {topic}; pose topics in it: {listed}"
        raise BagFormatError(msg)
    if types[topic] not in _POSE_TYPES:
        msg = (
            f"topic {topic} in bag {path} is {types[topic]}; a trajectory topic must be "
            f"one of {', '.join(_POSE_TYPES)}"
        )
        raise BagFormatError(msg)
    poses = [_pose_of(m) for _, _, m in read_records(path, [topic])]
    if not poses:
        raise BagFormatError(f"topic {topic} in bag {path} has no messages; pick another topic")
    t_ns = np.array([p[0] for p in poses], dtype=np.int64)
    xyz = np.array([p[1] for p in poses], dtype=np.float64)
    wxyz = np.array([p[2] for p in poses], dtype=np.float64)
    if np.any(np.linalg.norm(wxyz, axis=1) < 1e-9):
        k = int(np.argmax(np.linalg.norm(wxyz, axis=1) < 1e-9))
        msg = f"topic {topic} in bag {path}: message {k} at {t_ns[k]} ns has a zero quaternion"
        raise BagFormatError(msg)
    return Trajectory(t_ns, xyz, wxyz)


def read_trajectory(spec: str) -> Trajectory:
    """A trajectory from `bag:PATH:/topic`, `tum:PATH`, `kitti:PATH` or a text file
    (TUM or KITTI, told apart by the number of fields on the first pose line)."""
    if spec.startswith("bag:"):
        path, sep, topic = spec[4:].rpartition(":")
        if not sep or not path or not topic.startswith("/"):
            msg = f"{spec!r} is not bag:PATH:/topic; write e.g. bag:run.mcap:/odom"
            raise SunsyncError(msg)
        return read_bag_topic(path, topic)
    if spec.startswith("tum:"):
        return read_tum(spec[4:])
    if spec.startswith("kitti:"):
        return read_kitti(spec[6:])
    p = Path(spec)
    n, fields = _pose_lines(p)[0]
    if len(fields) == _TUM_FIELDS:
        return read_tum(p)
    if len(fields) == _KITTI_FIELDS:
        return read_kitti(p)
    msg = (
        f"{p}, line {n}: {len(fields)} fields, neither TUM ({_TUM_FIELDS}) nor KITTI "
        f"({_KITTI_FIELDS}); {_SPEC_HELP}"
    )
    raise SunsyncError(msg)
