"""The topic map: which topic of a recorded bag carries which sensor, how fusion
uses it, and where the sensor sits on the rover (TOML, `sunsync bags process
--topics`).

```toml
base_frame = "base_link"   # optional: the body frame poses are fused for

[sensors.imu]
topic = "/imu/data"
use = ["orientation", "angular_velocity", "linear_acceleration"]
# optional; when absent, /tf_static from the bag is used. R = Rz(yaw) Ry(pitch) Rx(roll)
T_base_sensor = { xyz_m = [0.10, 0.0, 0.30], rpy_rad = [0.0, 0.0, 1.5707963] }

[sensors.odometry]
topic = "/jackal_velocity_controller/odom"
use = ["twist"]            # or ["pose", "twist"]

[sensors.gnss]             # optional, like every sensor (at least one is needed)
topic = "/fix"
# optional: the geodetic origin of the ENU frame fixes are fused in (default: the
# first fix). Give the ground truth's map origin to fuse in the map's axes.
enu_origin = { latitude_deg = 75.36, longitude_deg = -89.68, altitude_m = 200.0 }

[sensors.heading]          # optional: dual-antenna heading, sensor_msgs/Imu
topic = "/gnss/heading"

[sensors.tilt]             # optional: roll and pitch, sensor_msgs/Imu
topic = "/tilt"

[ground_truth]             # optional: metrics against it
topic = "/ground_truth/odometry"
align = "se3"              # none | se3 | sim3 | posyaw (default se3)
max_diff_s = 0.01          # association, as evo's --t_max_diff (default 0.01)
```

Every sensor table takes `topic` (required) and `T_base_sensor` (optional);
`imu` and `odometry` also take `use` (defaults: all three IMU fields;
["twist"]); `gnss` also takes `enu_origin` (WGS84). ENU tangent planes a
distance d apart differ by a rotation of about d / 6371 km (a tilt) plus the
meridian convergence (a yaw): a trajectory fused in ENU at the first fix, with a
ground truth in a map whose origin is kilometres away, compares with it only
after a full SE(3) alignment, or in the map's own axes through `enu_origin`.
Unknown keys are errors: a misspelt key must not silently drop a
sensor. `parse_topic_map` raises TopicMapError naming the file, the field, the
value and the fix.
"""

from __future__ import annotations

import hashlib
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from sunsync.datasets.bags.convert import quat_from_rpy
from sunsync.datasets.errors import TopicMapError
from sunsync.localization.alignment import Alignment
from sunsync.localization.metrics import MAX_DIFF_S
from sunsync.localization.sensor_set import IMU_USES, ODOMETRY_USES, SENSOR_KEYS, Extrinsic

#: The ROS type each sensor's topic must carry.
SENSOR_ROS_TYPES: Final = {
    "imu": "sensor_msgs/msg/Imu",
    "odometry": "nav_msgs/msg/Odometry",
    "gnss": "sensor_msgs/msg/NavSatFix",
    "heading": "sensor_msgs/msg/Imu",
    "tilt": "sensor_msgs/msg/Imu",
}
_USE_CHOICES: Final = {"imu": IMU_USES, "odometry": ODOMETRY_USES}
_USE_DEFAULTS: Final = {"imu": IMU_USES, "odometry": frozenset({"twist"})}
_ODOMETRY_FORMS: Final = (frozenset({"twist"}), frozenset({"pose", "twist"}))
_TOP_KEYS: Final = frozenset({"base_frame", "sensors", "ground_truth"})
_GT_KEYS: Final = frozenset({"topic", "align", "max_diff_s"})
_T_KEYS: Final = frozenset({"xyz_m", "rpy_rad"})
_ORIGIN_KEYS: Final = ("latitude_deg", "longitude_deg", "altitude_m")


@dataclass(frozen=True)
class SensorTopic:
    """One mapped sensor: its topic, what of it is fused, its pose in the base
    frame (None: look it up in the bag's /tf_static) and, for GNSS, the WGS84
    origin (latitude_deg, longitude_deg, altitude_m) of the ENU frame fixes are
    fused in (None: the first fix)."""

    topic: str
    use: frozenset[str] = frozenset()
    T_base_sensor: Extrinsic | None = None
    enu_origin: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class GroundTruthTopic:
    """The reference trajectory's topic and how the fused one is compared with it."""

    topic: str
    align: Alignment = Alignment.SE3
    max_diff_s: float = MAX_DIFF_S


@dataclass(frozen=True)
class TopicMap:
    """A parsed topic map. `sha256` is the file's content hash (the batch
    manifest's key: a changed map re-processes every bag)."""

    source: str
    sha256: str
    sensors: Mapping[str, SensorTopic]
    base_frame: str = "base_link"
    ground_truth: GroundTruthTopic | None = None


def _fail(source: str, where: str, problem: str, fix: str) -> TopicMapError:
    return TopicMapError(f"{source}: {where} {problem}; {fix}")


def _unknown_keys(
    source: str, where: str, table: Mapping[str, Any], allowed: frozenset[str]
) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise _fail(
            source,
            where,
            f"has unknown key(s) {', '.join(map(repr, extra))}",
            f"the keys it takes are {', '.join(sorted(allowed))}",
        )


def _table(source: str, where: str, value: object) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(source, where, f"is {value!r}, not a table", f"write it as [{where}]")
    return value


def _topic(source: str, where: str, table: Mapping[str, Any]) -> str:
    topic = table.get("topic")
    if not isinstance(topic, str) or not topic.startswith("/"):
        raise _fail(
            source,
            f"{where}.topic",
            f"is {topic!r}",
            'give the bag topic as a string starting with "/", e.g. topic = "/imu/data"',
        )
    return topic


def _vector3(source: str, where: str, value: object) -> tuple[float, float, float]:
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        or not all(math.isfinite(float(v)) for v in value)
    ):
        raise _fail(
            source, where, f"is {value!r}", "write three finite numbers, e.g. [0.0, 0.0, 0.0]"
        )
    return float(value[0]), float(value[1]), float(value[2])


def _extrinsic(source: str, where: str, value: object) -> Extrinsic:
    table = _table(source, where, value)
    _unknown_keys(source, where, table, _T_KEYS)
    xyz = _vector3(source, f"{where}.xyz_m", table.get("xyz_m", [0.0, 0.0, 0.0]))
    roll, pitch, yaw = _vector3(source, f"{where}.rpy_rad", table.get("rpy_rad", [0.0, 0.0, 0.0]))
    return Extrinsic(xyz, quat_from_rpy(roll, pitch, yaw))


def _enu_origin(source: str, where: str, value: object) -> tuple[float, float, float]:
    table = _table(source, where, value)
    _unknown_keys(source, where, table, frozenset(_ORIGIN_KEYS))
    raw = [table.get(k, 0.0 if k == "altitude_m" else None) for k in _ORIGIN_KEYS]
    lat, lon, alt = _vector3(source, where, raw)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 360.0):
        raise _fail(
            source,
            where,
            f"is latitude {lat} deg, longitude {lon} deg",
            "give WGS84 degrees: latitude in [-90, 90], longitude in [-180, 360]",
        )
    return lat, lon, alt


def _use(source: str, where: str, name: str, table: Mapping[str, Any]) -> frozenset[str]:
    if name not in _USE_CHOICES:
        return frozenset()
    raw = table.get("use")
    if raw is None:
        return _USE_DEFAULTS[name]
    choices = _USE_CHOICES[name]
    if not isinstance(raw, list) or not raw or not all(isinstance(u, str) for u in raw):
        raise _fail(
            source, f"{where}.use", f"is {raw!r}", f"give a list of {', '.join(sorted(choices))}"
        )
    use = frozenset(raw)
    bad = sorted(use - choices)
    if bad:
        raise _fail(
            source,
            f"{where}.use",
            f"names {', '.join(map(repr, bad))}",
            f"choose from {', '.join(sorted(choices))}",
        )
    if name == "odometry" and use not in _ODOMETRY_FORMS:
        raise _fail(
            source,
            f"{where}.use",
            f"is {sorted(use)}",
            'write ["twist"] (velocities) or ["pose", "twist"] (pose deltas)',
        )
    return use


def _sensor(source: str, name: str, value: object) -> SensorTopic:
    where = f"sensors.{name}"
    table = _table(source, where, value)
    allowed = {"topic", "T_base_sensor"} | ({"use"} if name in _USE_CHOICES else set())
    allowed |= {"enu_origin"} if name == "gnss" else set()
    _unknown_keys(source, where, table, frozenset(allowed))
    extrinsic = table.get("T_base_sensor")
    origin = table.get("enu_origin")
    return SensorTopic(
        topic=_topic(source, where, table),
        use=_use(source, where, name, table),
        T_base_sensor=None
        if extrinsic is None
        else _extrinsic(source, f"{where}.T_base_sensor", extrinsic),
        enu_origin=None if origin is None else _enu_origin(source, f"{where}.enu_origin", origin),
    )


def _ground_truth(source: str, value: object) -> GroundTruthTopic:
    table = _table(source, "ground_truth", value)
    _unknown_keys(source, "ground_truth", table, _GT_KEYS)
    align_text = table.get("align", Alignment.SE3.value)
    try:
        align = Alignment(align_text)
    except ValueError:
        choices = ", ".join(a.value for a in Alignment)
        raise _fail(
            source, "ground_truth.align", f"is {align_text!r}", f"choose {choices}"
        ) from None
    max_diff = table.get("max_diff_s", MAX_DIFF_S)
    if isinstance(max_diff, bool) or not isinstance(max_diff, int | float) or not max_diff > 0:
        raise _fail(
            source,
            "ground_truth.max_diff_s",
            f"is {max_diff!r}",
            "give a positive number of seconds, e.g. 0.01",
        )
    return GroundTruthTopic(_topic(source, "ground_truth", table), align, float(max_diff))


def topic_map_from_text(text: str, source: str = "<topic map>") -> TopicMap:
    """Parse and validate a topic map's TOML text; `source` names it in errors."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TopicMapError(f"{source} is not valid TOML ({exc}); fix the syntax there") from None
    _unknown_keys(source, "the top level", doc, _TOP_KEYS)
    sensors_table = _table(source, "sensors", doc.get("sensors", {}))
    _unknown_keys(source, "[sensors]", sensors_table, SENSOR_KEYS)
    sensors = {name: _sensor(source, name, sensors_table[name]) for name in sorted(sensors_table)}
    if not sensors:
        raise _fail(
            source,
            "[sensors]",
            "maps no sensor",
            f"add at least one of {', '.join(f'[sensors.{k}]' for k in sorted(SENSOR_KEYS))}",
        )
    base_frame = doc.get("base_frame", "base_link")
    if not isinstance(base_frame, str) or not base_frame.strip("/"):
        raise _fail(
            source, "base_frame", f"is {base_frame!r}", 'give a frame name, e.g. "base_link"'
        )
    gt = doc.get("ground_truth")
    return TopicMap(
        source=source,
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
        sensors=sensors,
        base_frame=base_frame.strip("/"),
        ground_truth=None if gt is None else _ground_truth(source, gt),
    )


def parse_topic_map(path: str | os.PathLike[str]) -> TopicMap:
    """Read and validate the topic map file at `path`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TopicMapError(
            f"topic map {p} does not exist; pass --topics with a TOML file (see README, "
            "'Topic maps', or examples/topics/)"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TopicMapError(f"cannot read topic map {p}: {exc}; check the file") from None
    return topic_map_from_text(text, str(p))
