"""The robot's side of a kinematic-fidelity mission (issue 8: "the executive, health
monitor, replanning and fault injection run"): each batch of world records goes
through the pose tracker, the mission executive, the health monitor, sliding
autonomy and the operator, in that order, and comes back as the records the robot
publishes, a possible new plan, and whether the rover may drive. At physics fidelity a
field operator (`navigation.operator.FieldOperator`) also answers the faults that wait
for one, and the wheel speeds it sets in monitored teleoperation are
`teleop_wheels_radps` for the world to apply.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sunsync.datasets.errors import InfeasiblePlan
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.injection import Timeline
from sunsync.datasets.records import (
    AutonomyMode,
    BatteryState,
    GnssFix,
    Odometry,
    OperatorCommand,
)
from sunsync.datasets.scenarios import Scenario
from sunsync.navigation.autonomy import ModeChange, Refusal, SlidingAutonomy, mode_fractions
from sunsync.navigation.executive import (
    GOAL_UNREACHABLE,
    ExecutiveConfig,
    MissionExecutive,
    PoseTracker,
    Replanner,
)
from sunsync.navigation.health import (
    CYCLE_S,
    NOMINAL_BUS_V,
    FaultEvent,
    HealthMonitor,
    diagnostics_record,
    fault_rules,
)
from sunsync.navigation.operator import FieldOperator, JsonLinesChannel, ScriptedOperator
from sunsync.outputs import iso_utc
from sunsync.plan_run import PlanningContext
from sunsync.planning.plan import Plan
from sunsync.planning.tempest import (
    TempestConfig,
    TempestResult,
    plan_tempest,
    prepare,
    replan,
    solve,
)
from sunsync.sim.kinematic import Chunk, KinematicWorld, TruthLog

Records = list[tuple[str, object]]
TILT_MARGIN_RAD = math.radians(5.0)  # rover tilt over the plan's 15 deg cells (assumed margin)


@dataclass(frozen=True)
class OnboardOutput:
    records: Records  # what the robot publishes for this batch
    new_plan: Plan | None


class Onboard:
    """Everything on board except the navigation cycle (kinematic fidelity)."""

    def __init__(
        self,
        scenario: Scenario,
        plan: Plan,
        replanner: Replanner | None,
        frame: EnuFrame,
        timeline: Timeline,
        operator_channel: Path | None = None,
        config: ExecutiveConfig | None = None,
        field_operator: FieldOperator | None = None,
    ) -> None:
        start = plan.start_ns
        config = config or ExecutiveConfig()
        rules = fault_rules(
            reserve_wh=scenario.rover.battery.reserve_wh,
            max_tilt_rad=scenario.mission.max_slope_rad + TILT_MARGIN_RAD,
            lateness_s=config.lateness_s,
            energy_deficit_wh=config.energy_deficit_wh,
        )
        self.frame = frame
        self.monitor = HealthMonitor(rules, start)
        self.autonomy = SlidingAutonomy(start)
        self.executive = MissionExecutive(plan, replanner, config)
        self.operator = ScriptedOperator(timeline.operator, start)
        self.channel = JsonLinesChannel(operator_channel) if operator_channel else None
        self.field = field_operator
        self._wheels_radps: tuple[float, float, float, float] | None = None
        self.pose = PoseTracker()
        self.events: list[FaultEvent] = []
        self.refusals: list[Refusal] = []
        self.commands: list[OperatorCommand] = []
        self.plans: list[tuple[int, Plan]] = [(start, plan)]  # each plan followed, from when
        self.process_s = 0.0  # wall time spent on board (for the stage timings)

    def step_s(self, injecting: bool, t_ns: int, default_s: float) -> float:
        """How far the world may run before the robot looks again: one monitor cycle
        while a fault is injected or one that stops the rover is active, else
        `default_s`; never past the next scripted operator command."""
        fine = injecting or any(r.stop for r in self.monitor.active_faults())
        step = CYCLE_S if fine else default_s
        for due in (self.operator.next_ns(), self.field.next_ns() if self.field else None):
            if due is not None and due > t_ns:
                step = min(step, (due - t_ns) / 1e9)
        return step

    @property
    def teleop_wheels_radps(self) -> tuple[float, float, float, float] | None:
        """The operator's wheel speeds (FL FR RL RR) while in monitored teleoperation
        and not all zero; else None (the rover is the navigator's, or stands). Any other
        mode clears them (`_process`)."""
        w = self._wheels_radps
        return w if w is not None and any(w) else None

    def _may_replan(self) -> bool:
        """Free to drive but for the executive's own goal_unreachable stop."""
        a = self.autonomy
        others = [r for f, r in a.active.items() if r.stop and f != GOAL_UNREACHABLE.fault]
        return a.mode is AutonomyMode.AUTONOMOUS and not others

    def _track(self, records: Records) -> float | None:
        """Feed the pose tracker; the battery energy (Wh) of the latest bus records."""
        # a receiver without a solution publishes NaN with status -1 (NavSatFix)
        fixes = [r for t, r in records if t == "/gnss/fix" and r.status >= 0]  # type: ignore[attr-defined]
        odom = [r for t, r in records if t == "/wheel_odom"]
        if fixes:
            fix: GnssFix = fixes[-1]  # type: ignore[assignment]
            enu = self.frame.to_enu(fix.latitude_deg, fix.longitude_deg, fix.altitude_m)
            at_fix = [o for o in odom if o.t_ns <= fix.t_ns]  # type: ignore[attr-defined]
            o_xy = np.array(at_fix[-1].position_m[:2]) if at_fix else None  # type: ignore[attr-defined]
            self.pose.on_fix(np.asarray(enu).reshape(-1)[:2], o_xy)
        if odom:
            last: Odometry = odom[-1]  # type: ignore[assignment]
            self.pose.on_odometry(np.array(last.position_m[:2]))
        buses = {r.bus: r for t, r in records if isinstance(r, BatteryState)}
        if len(buses) < 2:
            return None
        return sum(b.charge_ah for b in buses.values()) * NOMINAL_BUS_V

    def process(self, records: Records, t_ns: int) -> OnboardOutput:
        """One batch of world records ending at t_ns."""
        wall0 = time.perf_counter()
        out = self._process(records, t_ns)
        self.process_s += time.perf_counter() - wall0
        return out

    def _process(self, records: Records, t_ns: int) -> OnboardOutput:
        out: Records = []
        battery_wh = self._track(records)
        xy = self.pose.position()
        new_plan = None
        events: list[FaultEvent] = []
        if xy is not None and battery_wh is not None:
            upd = self.executive.update(t_ns, xy, battery_wh, self._may_replan())
            out.append(("/executive/status", upd.status))
            new_plan = upd.new_plan
            if upd.fault is not None:
                events.append(upd.fault)
            if new_plan is not None:
                self.plans.append((t_ns, new_plan))
                out += [
                    ("/plan", new_plan.path_record()),
                    ("/plan/waypoints", new_plan.waypoints_record()),
                ]
        batch = self.monitor.process([*records, *out], t_ns)
        events = sorted([*batch.events, *events], key=lambda e: e.t_ns)
        for e in events:
            self.events.append(e)
            change = self.autonomy.on_fault(e)
            if change is not None:
                out.append(("/autonomy/mode", change.record()))
        if events:
            active = tuple(self.autonomy.active.values())
            out.append(("/diagnostics", diagnostics_record(events[-1].t_ns, active)))
        commands = self.operator.poll(t_ns)
        if self.channel is not None:
            commands += self.channel.poll(t_ns)
        if self.field is not None:
            commands += self.field.poll(t_ns, records, self.autonomy)
        for c in commands:
            self.commands.append(c)
            out.append(("/operator/command", c))
            if c.wheel_speeds_radps is not None:
                self._wheels_radps = c.wheel_speeds_radps
            if c.requested_mode is None:
                continue
            res = self.autonomy.request(c.t_ns, c.requested_mode)
            if isinstance(res, ModeChange):
                out.append(("/autonomy/mode", res.record()))
            elif isinstance(res, Refusal):
                self.refusals.append(res)
        if self.autonomy.mode is not AutonomyMode.MONITORED_TELEOP:
            self._wheels_radps = None  # wheel speeds set by hand end with the mode
        return OnboardOutput(out, new_plan)

    def fault_episodes(self) -> list[dict[str, Any]]:
        """Each fault raised, when, and when it cleared (None: still active); the times
        also as `t_start_ns`, `t_end_ns` for the report's timeline."""
        open_: dict[str, dict[str, Any]] = {}
        done: list[dict[str, Any]] = []
        for e in self.events:
            if e.active:
                open_[e.rule.fault] = {
                    "fault": e.rule.fault,
                    "level": e.rule.level.name,
                    "start_utc": iso_utc(e.t_ns),
                    "end_utc": None,
                    "t_start_ns": e.t_ns,
                    "t_end_ns": None,
                }
            elif e.rule.fault in open_:
                ep = open_.pop(e.rule.fault)
                ep["end_utc"] = iso_utc(e.t_ns)
                ep["t_end_ns"] = e.t_ns
                done.append(ep)
        return sorted([*done, *open_.values()], key=lambda ep: ep["t_start_ns"])

    def summary(self, truth: TruthLog) -> dict[str, Any]:
        t = truth.array("t_ns").astype(np.int64)
        driving = truth.array("speed_mps") > 0
        ex = self.executive
        return {
            "autonomy_fraction": mode_fractions(self.autonomy.changes, t, driving),
            "replans": ex.replans,
            "faults": [
                {k: v for k, v in ep.items() if not k.startswith("t_")}
                for ep in self.fault_episodes()
            ],
            "mode_changes": [
                {"utc": iso_utc(c.t_ns), "mode": c.mode.value, "reason": c.reason}
                for c in self.autonomy.changes
            ],
            "operator_commands": len(self.commands),
            "operator_refusals": len(self.refusals),
            "replan_log": [
                {**{k: v for k, v in r.items() if k != "t_ns"}, "utc": iso_utc(int(r["t_ns"]))}
                for r in ex.replan_log
            ],
        }


def bounded_replanner(
    ctx: PlanningContext, plan: Plan, config: TempestConfig, result: TempestResult | None
) -> Replanner:
    """TEMPEST replanning whose new plan must end within `plan`'s duration from now (a
    fresh search over that shorter horizon); when none does, the replan over the full
    horizon (`planning.tempest.replan` on the original search's `result`; for a plan
    read from a file, None, the full search is run once, when first needed). The full
    horizon alone settles the reserve-clip ties by charging to its end (the TEMPEST
    docstring on finish_early), which would bring the rover home a day late. A plan that
    cannot keep `config.reserve_margin_wh` above the reserve is planned to the reserve
    itself (the same search without the margin)."""
    duration_ns = plan.end_ns - plan.start_ns
    full: list[TempestResult] = [] if result is None else [result]
    sc = ctx.scenario
    m = sc.mission

    def bounded(xy: tuple[float, float], t_ns: int, battery_wh: float, goal: int) -> Plan:
        bound_s = (t_ns + duration_ns - m.start_window_open_ns) / 1e9
        if bound_s < m.start_window_s + config.max_duration_s:
            short = dataclasses.replace(
                sc, mission=dataclasses.replace(m, start_window_s=config.dt_s)
            )
            cfg = dataclasses.replace(config, max_duration_s=bound_s)
            try:
                tab = solve(prepare(short, ctx.dem, ctx.sun, ctx.lighting, cfg))
                return replan(tab, xy, t_ns, battery_wh, goal).plan
            except InfeasiblePlan:
                pass
        if not full:
            full.append(plan_tempest(sc, ctx.dem, ctx.sun, ctx.lighting, config))
        return replan(full[0], xy, t_ns, battery_wh, goal).plan

    if config.reserve_margin_wh == 0.0:
        return bounded
    to_reserve = bounded_replanner(
        ctx, plan, dataclasses.replace(config, reserve_margin_wh=0.0), None
    )

    def replanner(xy: tuple[float, float], t_ns: int, battery_wh: float, goal: int) -> Plan:
        try:
            return bounded(xy, t_ns, battery_wh, goal)
        except InfeasiblePlan:
            return to_reserve(xy, t_ns, battery_wh, goal)

    return replanner


def drive(
    world: KinematicWorld, onboard: Onboard, until_ns: int, chunk_s: float
) -> Iterator[tuple[Chunk, OnboardOutput]]:
    """The kinematic mission loop: step the world, let the robot see its records, apply
    the robot's stop and new plans to the world. The harness steps finely while a fault
    is injected, so that the rover's reaction takes effect within one monitor cycle."""
    while not world.done and world.t_ns < until_ns:
        injecting = bool(world.timeline.faults_at((world.t_ns - world.start_ns) / 1e9))
        step_s = onboard.step_s(injecting, world.t_ns, chunk_s)
        chunk = world.step(min(step_s, (until_ns - world.t_ns) / 1e9))
        out = onboard.process(chunk.records, chunk.t_end_ns)
        world.stopped = not onboard.autonomy.motion_allowed
        if out.new_plan is not None:
            p = out.new_plan
            world.follow(p.xy_m, p.speed_mps, p.t_ns, p.yaw_rad)
        yield chunk, out
