"""Any recorded bag in rerun: the fused and true trajectories, the plan, the
traversability maps, camera images, laser scans, battery energy, executive
status and the autonomy mode, all on one `mission` timeline (the bag's stamps).
Only the topics of `VIEWED_TOPICS` are read.

The bag is read once. Long series (odometry, battery, power) go to rerun as
columns with `send_columns`, so a 24-hour mission of ~10^5 poses loads in
seconds; images and maps are logged per message, because each is one blob.
Trajectories are also drawn whole (static), decimated to `max_path_points`, so
the 3-D view shows the full circuit at any time cursor.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from sunsync.datasets import records as rec
from sunsync.datasets.bags import read_records
from sunsync.sim.sensors import NOMINAL_BUS_V

TIMELINE = "mission"
TRAJECTORIES = {
    "/localization/odometry": ("map/trajectory/fused", (30, 120, 220)),
    "/ground_truth/odometry": ("map/trajectory/true", (240, 140, 20)),
    "/wheel_odom": ("odom/trajectory/wheel_odom", (120, 120, 120)),
}
IMAGES = {
    "/stereo/left/image_raw": "camera/left",
    "/stereo/right/image_raw": "camera/right",
    "/stereo/left/image_raw/compressed": "camera/left",
    "/stereo/right/image_raw/compressed": "camera/right",
    "/ground_truth/depth": "camera/depth_truth",
}
GRIDS = {"/traversability": "maps/traversability", "/traversability/certainty": "maps/certainty"}
MODES = tuple(rec.AutonomyMode)
SERIES_TOPICS = (
    "/power/bus_a",
    "/power/bus_b",
    "/power/telemetry",
    "/executive/status",
    "/autonomy/mode",
    "/diagnostics",
    "/scan",
    "/plan",
    "/plan/waypoints",
    "/ground_truth/rocks",
)
VIEWED_TOPICS = frozenset([*TRAJECTORIES, *IMAGES, *GRIDS, *SERIES_TOPICS])


@dataclass
class ViewSummary:
    """What was logged: entity path -> number of rows (messages or samples)."""

    bag: str
    entities: dict[str, int] = field(default_factory=dict)

    def count(self, entity: str, n: int = 1) -> None:
        """Add `n` logged rows to `entity`."""
        self.entities[entity] = self.entities.get(entity, 0) + n

    def as_dict(self) -> dict[str, Any]:
        return {
            "bag": self.bag,
            "entities": dict(sorted(self.entities.items())),
        }


def _times(t_ns: list[int]) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, timestamp=np.asarray(t_ns, dtype="datetime64[ns]"))


def _set_time(t_ns: int) -> None:
    rr.set_time(TIMELINE, timestamp=np.datetime64(t_ns, "ns"))


def _decimate(points: np.ndarray, max_points: int) -> np.ndarray:
    step = max(1, int(np.ceil(len(points) / max_points)))
    return points[::step] if step == 1 else np.vstack([points[::step], points[-1:]])


def _log_trajectory(
    entity: str, color: tuple[int, int, int], odom: list[rec.Odometry], max_points: int
) -> int:
    t_ns = [o.t_ns for o in odom]
    xyz = np.array([o.position_m for o in odom], dtype=np.float64)
    quat = np.array([o.quat_wxyz for o in odom], dtype=np.float64)
    rr.log(
        f"{entity}/path",
        rr.LineStrips3D([_decimate(xyz, max_points)], colors=[color], radii=[0.4]),
        static=True,
    )
    rr.send_columns(
        f"{entity}/rover",
        indexes=[_times(t_ns)],
        columns=rr.Transform3D.columns(
            translation=xyz, quaternion=quat[:, [1, 2, 3, 0]]
        ),  # rerun quaternions are xyzw
    )
    rr.log(f"{entity}/rover", rr.Boxes3D(half_sizes=[[1.5, 0.9, 0.5]], colors=[color]), static=True)
    return len(odom)


def _log_scalars(entity: str, t_ns: list[int], values: np.ndarray) -> None:
    rr.send_columns(entity, indexes=[_times(t_ns)], columns=rr.Scalars.columns(scalars=values))


def _log_plan(path: rec.Path | None, waypoints: rec.PlanWaypoints | None, out: ViewSummary) -> None:
    if path is not None and path.poses:
        xyz = np.array([p.position_m for p in path.poses], dtype=np.float64)
        rr.log("map/plan", rr.LineStrips3D([xyz], colors=[(60, 180, 75)], radii=[0.3]), static=True)
        out.count("map/plan")
    if waypoints is not None and waypoints.waypoints:
        wp = waypoints.waypoints
        _log_scalars(
            "battery/planned_wh", [w.t_ns for w in wp], np.array([w.energy_wh for w in wp])
        )
        out.count("battery/planned_wh", len(wp))


def _log_image(entity: str, record: Any) -> None:
    if isinstance(record, rec.CompressedImage):
        media = "image/png" if "png" in record.format.lower() else "image/jpeg"
        rr.log(entity, rr.EncodedImage(contents=record.data, media_type=media))
    elif record.encoding is rec.ImageEncoding.DEPTH_32FC1:
        rr.log(entity, rr.DepthImage(record.pixels, meter=1.0))
    elif record.encoding is rec.ImageEncoding.BGR8:
        rr.log(entity, rr.Image(record.pixels, color_model="BGR"))
    else:
        rr.log(entity, rr.Image(record.pixels))


def _log_grid(entity: str, grid: rec.OccupancyGrid) -> None:
    """A map as an image: cost or certainty 0..100 to grey, unknown (-1) blue.
    Row 0 is the grid's south edge, so the rows are flipped to put north up."""
    cells = np.flipud(np.asarray(grid.cells, dtype=np.int16))
    grey = (255 - np.clip(cells, 0, 100) * 255 // 100).astype(np.uint8)
    rgb = np.repeat(grey[..., None], 3, axis=2)
    rgb[cells < 0] = (40, 60, 140)
    rr.log(entity, rr.Image(rgb))


def _log_scan(scan: rec.LaserScan) -> None:
    ranges = np.asarray(scan.ranges_m, dtype=np.float64)
    angles = scan.angle_min_rad + scan.angle_increment_rad * np.arange(len(ranges))
    ok = np.isfinite(ranges) & (ranges >= scan.range_min_m) & (ranges <= scan.range_max_m)
    pts = np.column_stack([ranges * np.cos(angles), ranges * np.sin(angles), np.zeros(len(ranges))])
    rr.log("laser/scan", rr.Points3D(pts[ok], radii=[0.03], colors=[(220, 40, 40)]))


def _message_logger(out: ViewSummary) -> dict[type, Callable[[str, Any], None]]:
    """Loggers for the records that are logged one message at a time."""

    def image(topic: str, r: Any) -> None:
        entity = IMAGES.get(topic, f"images{topic}")
        _log_image(entity, r)
        out.count(entity)

    def grid(topic: str, r: Any) -> None:
        entity = GRIDS.get(topic, f"maps{topic}")
        _log_grid(entity, r)
        out.count(entity)

    def scan(topic: str, r: Any) -> None:
        _log_scan(r)
        out.count("laser/scan")

    def mode(topic: str, r: Any) -> None:
        rr.log("autonomy/mode", rr.TextLog(r.mode.name))
        out.count("autonomy/mode")

    def diagnostics(topic: str, r: Any) -> None:
        for status in r.statuses:
            if status.level != rec.DiagnosticLevel.OK:
                level = "WARN" if status.level == rec.DiagnosticLevel.WARN else "ERROR"
                rr.log("health/faults", rr.TextLog(f"{status.name}: {status.message}", level=level))
                out.count("health/faults")

    def rocks(topic: str, r: Any) -> None:
        centres = np.array([k.position_m for k in r.rocks], dtype=np.float64).reshape(-1, 3)
        half = np.array([[k.diameter_m / 2, k.diameter_m / 2, k.height_m / 2] for k in r.rocks])
        rr.log("map/rocks", rr.Boxes3D(centers=centres, half_sizes=half.reshape(-1, 3)))
        out.count("map/rocks")

    return {
        rec.Image: image,
        rec.CompressedImage: image,
        rec.OccupancyGrid: grid,
        rec.LaserScan: scan,
        rec.AutonomyModeState: mode,
        rec.Diagnostics: diagnostics,
        rec.RockList: rocks,
    }


def log_bag(
    bag: Path, max_path_points: int = 20_000, on_message: Callable[[int], None] | None = None
) -> ViewSummary:
    """Log every viewable topic of `bag` to the current rerun recording."""
    out = ViewSummary(str(bag))
    per_message = _message_logger(out)
    odom: dict[str, list[rec.Odometry]] = defaultdict(list)
    series: dict[str, tuple[list[int], list[float]]] = defaultdict(lambda: ([], []))
    plan_path: rec.Path | None = None
    plan_wp: rec.PlanWaypoints | None = None
    energy_wh: dict[int, float] = defaultdict(float)  # both buses, by stamp

    def sample(entity: str, t_ns: int, value: float) -> None:
        series[entity][0].append(t_ns)
        series[entity][1].append(value)

    for n, (topic, stamp_ns, record) in enumerate(read_records(bag, VIEWED_TOPICS)):
        if on_message is not None and n % 1000 == 0:
            on_message(n)
        if topic in TRAJECTORIES and isinstance(record, rec.Odometry):
            odom[topic].append(record)
        elif isinstance(record, rec.BatteryState):
            sample(f"battery/{record.bus}/voltage_v", record.t_ns, record.voltage_v)
            energy_wh[record.t_ns] += record.charge_ah * NOMINAL_BUS_V
        elif isinstance(record, rec.PowerTelemetry):
            sample("power/solar_w", record.t_ns, float(sum(record.mppt_output_w)))
            sample("power/load_w", record.t_ns, record.load_w)
        elif isinstance(record, rec.ExecutiveStatus):
            sample("executive/schedule_slack_s", record.t_ns, record.schedule_slack_s)
            sample("executive/energy_margin_wh", record.t_ns, record.energy_margin_wh)
        elif isinstance(record, rec.AutonomyModeState):
            sample("autonomy/mode_index", record.t_ns, float(MODES.index(record.mode)))
            _set_time(stamp_ns)
            per_message[rec.AutonomyModeState](topic, record)
        elif isinstance(record, rec.Path):
            plan_path = record
        elif isinstance(record, rec.PlanWaypoints):
            plan_wp = record
        elif type(record) in per_message:
            _set_time(stamp_ns)
            per_message[type(record)](topic, record)
    for topic, records in odom.items():
        entity, color = TRAJECTORIES[topic]
        out.count(entity, _log_trajectory(entity, color, records, max_path_points))
    if energy_wh:
        series["battery/actual_wh"] = (list(energy_wh), list(energy_wh.values()))
    for entity, (t_ns, values) in series.items():
        _log_scalars(entity, t_ns, np.asarray(values, dtype=np.float64))
        out.count(entity, len(t_ns))
    _log_plan(plan_path, plan_wp, out)
    return out


def display_available() -> bool:
    """Whether a viewer window can open here (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def view_bag(
    bag: Path,
    save: Path | None = None,
    spawn: bool | None = None,
    on_message: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Open `bag` in rerun: spawn the viewer when a display exists (or `spawn`
    says so), and save an .rrd when `save` is given or no viewer can open. The
    .rrd is written to a temporary name and renamed when complete."""
    spawn = display_available() if spawn is None else spawn
    if save is None and not spawn:
        save = bag.with_suffix(".rrd") if bag.is_file() else bag.parent / f"{bag.name}.rrd"
    recording = rr.RecordingStream("sunsync", recording_id=str(bag.resolve()))
    partial = None if save is None else save.with_name(f".{save.name}.partial")
    with recording:
        if spawn:
            rr.spawn(connect=True, recording=recording)
        if partial is not None:
            partial.parent.mkdir(parents=True, exist_ok=True)
            rr.save(partial, recording=recording)
        summary = log_bag(bag, on_message=on_message)
        recording.flush()
    recording.disconnect()
    if partial is not None and save is not None:
        os.replace(partial, save)
    return {**summary.as_dict(), "rrd": None if save is None else str(save), "spawned": spawn}
