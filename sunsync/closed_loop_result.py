"""What one closed-loop drive measured (`sunsync.closed_loop`): outcome, collisions,
Fig. 25's heading error, compute per navigation cycle, pose error and the path."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    reached: bool
    # why the drive ended: "goal" (the estimated pose within the arrival distance),
    # "blocked" (every arc blocked `stuck_cycles` cycles in a row), "no_progress" (the
    # watchdog), "timeout", or "ended" (the caller's hook ended the leg)
    ended_by: str
    final_distance_m: float  # true base_link to goal
    collisions: int
    bumper_stops: int
    blocked_cycles: int
    cycles: int
    mission_s: float
    driving_s: float
    distance_m: float
    heading_error_deg: float  # mean |heading - bearing to goal| over driving time (Fig. 25)
    heading_errors_deg: FloatArray  # per driving tick, for histograms
    cycle_compute_ms: FloatArray  # navigation_cycle's own work per cycle
    cycle_with_map_ms: FloatArray  # plus traversability update and paste
    stereo_ms: FloatArray  # waiting for the rendered pair + stereo matching, per frame mapped
    pose_error_m: FloatArray  # |estimated - true| base_link xy at each cycle
    path_xy_m: FloatArray  # true base_link per tick
    setup_s: float
    wall_s: float

    @property
    def realtime_factor(self) -> float:
        """Mission seconds per wall second of the loop (world construction excluded)."""
        return self.mission_s / max(self.wall_s - self.setup_s, 1e-9)

    def summary(self) -> dict[str, Any]:
        def med(a: FloatArray) -> float | None:
            return float(np.median(a)) if a.size else None

        def p95(a: FloatArray) -> float | None:
            return float(np.percentile(a, 95)) if a.size else None

        return {
            "reached": self.reached,
            "ended_by": self.ended_by,
            "final_distance_m": self.final_distance_m,
            "collisions": self.collisions,
            "bumper_stops": self.bumper_stops,
            "blocked_cycles": self.blocked_cycles,
            "cycles": self.cycles,
            "mission_s": self.mission_s,
            "driving_s": self.driving_s,
            "distance_m": self.distance_m,
            "heading_error_deg": self.heading_error_deg,
            "cycle_compute_ms_median": med(self.cycle_compute_ms),
            "cycle_compute_ms_p95": p95(self.cycle_compute_ms),
            "cycle_with_map_ms_median": med(self.cycle_with_map_ms),
            "stereo_ms_median": med(self.stereo_ms),
            "pose_error_m_median": med(self.pose_error_m),
            "pose_error_m_max": float(self.pose_error_m.max()) if self.pose_error_m.size else None,
            "setup_s": self.setup_s,
            "wall_s": self.wall_s,
            "realtime_factor": self.realtime_factor,
        }


def wrap_rad(a: FloatArray | float) -> Any:
    return np.angle(np.exp(1j * np.asarray(a)))


def heading_errors_rad(path_xy_yaw: FloatArray, goal_xy_m: tuple[float, float]) -> FloatArray:
    """|heading - bearing to the goal| per pose (N, 3), in [0, pi]."""
    p = np.asarray(path_xy_yaw, dtype=np.float64).reshape(-1, 3)
    bearing = np.arctan2(goal_xy_m[1] - p[:, 1], goal_xy_m[0] - p[:, 0])
    return np.asarray(np.abs(wrap_rad(p[:, 2] - bearing)), dtype=np.float64)
