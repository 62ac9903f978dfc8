"""A mission plan: a time-sampled route with speeds and predicted energy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.records import Path, PlanWaypoint, PlanWaypoints, PoseStamped

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Plan:
    planner: str
    t_ns: NDArray[np.int64]  # (N,) sample times
    xy_m: FloatArray  # (N, 2) in map
    yaw_rad: FloatArray  # (N,) heading of travel
    speed_mps: FloatArray  # (N,) commanded speed from each sample on
    energy_wh: FloatArray  # (N,) predicted battery energy
    solar_w: FloatArray  # (N,) predicted panel output
    load_w: FloatArray  # (N,) predicted load
    goal_sample: NDArray[np.int64]  # sample index at which each goal is reached
    reserve_wh: float
    # per sample: "drive", "charge" or "wait"; None means drive where speed > 0, else wait
    action: NDArray[np.str_] | None = None
    # per sample: least battery with which the rest of the plan stays feasible (TEMPEST)
    required_wh: FloatArray | None = None
    # the battery the plan keeps above reserve_wh (TEMPEST's reserve_margin_wh): its floor
    margin_wh: float = 0.0

    @property
    def actions(self) -> NDArray[np.str_]:
        if self.action is not None:
            return self.action
        return np.where(self.speed_mps > 0, "drive", "wait")

    @property
    def start_ns(self) -> int:
        return int(self.t_ns[0])

    @property
    def end_ns(self) -> int:
        return int(self.t_ns[-1])

    @property
    def distance_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.xy_m, axis=0).T)))

    @property
    def floor_wh(self) -> float:
        """The least battery the plan was planned to keep: the reserve plus its margin."""
        return self.reserve_wh + self.margin_wh

    @property
    def meets_reserve(self) -> bool:
        return bool(self.energy_wh.min() >= self.reserve_wh)

    def waypoints_record(self) -> PlanWaypoints:
        """The goals with their scheduled times, speeds and predicted energies."""
        idx = np.concatenate([[0], self.goal_sample])
        return PlanWaypoints(
            t_ns=self.start_ns,
            frame_id="map",
            waypoints=tuple(
                PlanWaypoint(
                    t_ns=int(self.t_ns[i]),
                    x_m=float(self.xy_m[i, 0]),
                    y_m=float(self.xy_m[i, 1]),
                    speed_mps=float(self.speed_mps[i]),
                    energy_wh=float(self.energy_wh[i]),
                    action=str(self.actions[i]),
                )
                for i in idx
            ),
        )

    def path_record(self, every: int = 12) -> Path:
        """The route for viewers, decimated to every `every`-th sample."""
        idx = np.unique(np.concatenate([np.arange(0, len(self.t_ns), every), [len(self.t_ns) - 1]]))
        half = self.yaw_rad[idx] / 2.0
        return Path(
            t_ns=self.start_ns,
            frame_id="map",
            poses=tuple(
                PoseStamped(
                    t_ns=int(self.t_ns[i]),
                    frame_id="map",
                    position_m=(float(self.xy_m[i, 0]), float(self.xy_m[i, 1]), 0.0),
                    quat_wxyz=(float(np.cos(h)), 0.0, 0.0, float(np.sin(h))),
                )
                for i, h in zip(idx, half, strict=True)
            ),
        )
