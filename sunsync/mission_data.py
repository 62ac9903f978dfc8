"""What a mission's report and summary are computed from, at either fidelity: the
world's truth log, the plans the rover followed, the fused trajectory and what the
robot's own side (executive, health monitor, sliding autonomy, operator) logged.

The kinematic and the physics missions both build one with `MissionData.of` after
the drive, so that every figure and every summary number has one source.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sunsync.datasets.injection import Timeline
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.terrain import Dem
from sunsync.localization.fusion import FusedTrajectory
from sunsync.navigation.autonomy import ModeChange
from sunsync.onboard import Onboard
from sunsync.planning.plan import Plan
from sunsync.sim.kinematic import TruthLog


@dataclass(frozen=True, eq=False)
class MissionData:
    scenario: Scenario
    dem: Dem
    lighting: LightingMaps  # the planner's lighting maps (Fig. 17's background)
    plans: tuple[tuple[int, Plan], ...]  # (from t_ns, plan followed from then), in time order
    truth: TruthLog
    fused: FusedTrajectory
    ate_m: float
    mode_changes: tuple[ModeChange, ...]
    fault_episodes: tuple[dict[str, Any], ...]  # Onboard.fault_episodes(): t_start_ns, t_end_ns
    replan_log: tuple[dict[str, Any], ...]  # the executive's: t_ns, result, ...
    operator_t_ns: tuple[int, ...]  # operator commands received
    timeline: Timeline  # what was injected
    onboard_summary: dict[str, Any]  # Onboard.summary(truth)
    collisions: int | None = None  # None: the world has no contact model (kinematic)
    # physics: (from t_ns, goal xy) of each leg the navigator drove; None: kinematic
    leg_targets: tuple[tuple[int, tuple[float, float]], ...] | None = None

    @classmethod
    def of(
        cls,
        scenario: Scenario,
        dem: Dem,
        lighting: LightingMaps,
        truth: TruthLog,
        fused: FusedTrajectory,
        ate_m: float,
        onboard: Onboard,
        timeline: Timeline,
        collisions: int | None = None,
        leg_targets: tuple[tuple[int, tuple[float, float]], ...] | None = None,
    ) -> MissionData:
        return cls(
            scenario,
            dem,
            lighting,
            tuple(onboard.plans),
            truth,
            fused,
            ate_m,
            tuple(onboard.autonomy.changes),
            tuple(onboard.fault_episodes()),
            tuple(onboard.executive.replan_log),
            tuple(c.t_ns for c in onboard.commands),
            timeline,
            onboard.summary(truth),
            collisions,
            leg_targets,
        )

    @property
    def plan(self) -> Plan:
        """The mission's plan, as made before the start."""
        return self.plans[0][1]

    @property
    def start_ns(self) -> int:
        return self.plan.start_ns
