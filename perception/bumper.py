"""The laser virtual bumper (section 2.9): the pessimistic safeguard behind optimistic
stereo. Any laser return inside the stopping envelope of the current arc stops the
rover; the health monitor consumes the `BumperEvent`.

The envelope is the rover's width (plus a margin) swept along the commanded arc, from
the laser, over the stopping distance v t_react + v^2 / (2 a) plus the front overhang
and a margin. The arc is taken through the laser's origin along its x axis (the laser
sits on the steered front axle, section 2.2, so it looks along the driven path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import PerceptionConfigError
from sunsync.datasets.records import BumperEvent, LaserScan

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BumperParams:
    half_width_m: float = 0.9  # section 2.1: 1.8 m wide
    margin_m: float = 0.3  # assumed: lateral and longitudinal clearance
    front_overhang_m: float = 0.3  # assumed: body ahead of the front axle's laser
    deceleration_mps2: float = 0.5  # assumed braking of a 0.3 m/s rover
    reaction_time_s: float = 0.5  # assumed: one scan plus command latency
    min_beams: int = 1  # returns needed to stop (1: fully pessimistic)

    def __post_init__(self) -> None:
        for name in ("half_width_m", "deceleration_mps2"):
            if not getattr(self, name) > 0:
                raise PerceptionConfigError(
                    f"bumper parameter '{name}' = {getattr(self, name)!r}: use a positive value"
                )
        for name in ("margin_m", "front_overhang_m", "reaction_time_s"):
            if getattr(self, name) < 0:
                raise PerceptionConfigError(
                    f"bumper parameter '{name}' = {getattr(self, name)!r}: use a value >= 0"
                )
        if self.min_beams < 1:
            raise PerceptionConfigError(f"bumper parameter 'min_beams' = {self.min_beams}: >= 1")


def stopping_distance_m(speed_mps: float, p: BumperParams) -> float:
    """Travel during the reaction time plus braking, v t + v^2 / (2 a)."""
    v = abs(speed_mps)
    return v * p.reaction_time_s + v * v / (2.0 * p.deceleration_mps2)


def envelope_length_m(speed_mps: float, p: BumperParams) -> float:
    return stopping_distance_m(speed_mps, p) + p.front_overhang_m + p.margin_m


def in_swept_arc(
    x_m: FloatArray, y_m: FloatArray, curvature_1pm: float, length_m: float, half_width_m: float
) -> NDArray[np.bool_]:
    """Whether each point lies within half_width_m of the arc of `curvature_1pm`
    (positive left) that starts at the origin along +x, up to arc length `length_m`."""
    if abs(curvature_1pm) < 1e-9:
        return (x_m >= 0.0) & (x_m <= length_m) & (np.abs(y_m) <= half_width_m)
    radius = 1.0 / curvature_1pm
    rho = np.hypot(x_m, y_m - radius)
    sgn = math.copysign(1.0, curvature_1pm)
    swept = np.mod(sgn * (np.arctan2(y_m - radius, x_m) + sgn * math.pi / 2), 2 * math.pi)
    # points just behind the start read as almost a full turn; the rover body ends there
    return (np.abs(rho - abs(radius)) <= half_width_m) & (abs(radius) * swept <= length_m)


def bumper_event(
    scan: LaserScan, speed_mps: float, yaw_rate_radps: float, p: BumperParams
) -> BumperEvent:
    """Stop if at least `min_beams` valid returns fall inside the envelope of the arc
    (curvature = yaw rate / speed); the event names the nearest such return. Reversing
    (speed < 0) is outside the forward laser's view: no stop, no obstacle."""
    r = np.asarray(scan.ranges_m, dtype=np.float64)
    angles = scan.angle_min_rad + scan.angle_increment_rad * np.arange(r.size)
    ok = np.isfinite(r) & (r >= scan.range_min_m) & (r <= scan.range_max_m)
    if speed_mps < 0 or not ok.any():
        return BumperEvent(scan.t_ns, scan.frame_id, False, None, None)
    curvature = yaw_rate_radps / speed_mps if abs(speed_mps) > 1e-6 else 0.0
    r, angles = r[ok], angles[ok]
    inside = in_swept_arc(
        r * np.cos(angles),
        r * np.sin(angles),
        curvature,
        envelope_length_m(speed_mps, p),
        p.half_width_m + p.margin_m,
    )
    if not inside.any():
        return BumperEvent(scan.t_ns, scan.frame_id, False, None, None)
    i = int(np.argmin(np.where(inside, r, np.inf)))
    stop = int(inside.sum()) >= p.min_beams
    return BumperEvent(scan.t_ns, scan.frame_id, stop, float(r[i]), float(angles[i]))
