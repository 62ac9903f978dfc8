"""A mission at physics fidelity (issue 8): the plan run in the pybullet world with the
whole robot in the loop.

The mission executive (`navigation.executive`, section 2.7.1) hands out the plan's
route nodes one at a time; each leg to a node is driven by the navigation cycle of
`sunsync.closed_loop` (rendered stereo through perception, the laser bumper, the
GTSAM-fused pose, D* with arcs, the steering controller) in one world that persists
across legs. The robot's other processes are `sunsync.onboard`'s, wired as at
kinematic fidelity: at every navigation cycle (1.5 Hz) the records since the last go
through the pose tracker, the executive, the health monitor, sliding autonomy and the
scripted operator. A leg ends when the estimated pose is near enough the node
(ARRIVAL_MARGIN_M inside the executive's arrival distance, or WAYPOINT_M of a node the
plan drives straight through; the rover then stands one dGPS fix period, so that the
executive sees it there), when the executive moves on, when the rover passed the node
within PASS_M and is leaving it (the next leg skips it), on a replan (late,
or short of energy: the next leg follows the new plan), at a delay, or after
HOLD_PHYSICS_S stopped by a fault or a mode. An early arrival waits until the plan
leaves the node. A route node not reached in MAX_LEG_TRIES legs in a row is given up
and the next leg drives beyond it: TEMPEST's nodes are the centres of 25 m DEM cells, and
one can lie where the rover-scale ground is impassable (the 24 h run of session 8 stood
at 11.6 h before a node on a gully floor whose walls the navigator saw steeper than
15 deg). A goal not reached so ends the mission as stuck, where the paper's rover would
call its operator.

The faults that wait for an operator are answered by the field operator
(`navigation.operator.FieldOperator`, the paper's operations team): it asks for
autonomous mode again after its response time and, for the axle limit switch, first
swings the axle back in monitored teleoperation. The wheel speeds it sets are applied
in the world (`ClosedLoop.teleop`), one navigation cycle's time per step, until it
stops them.

The world publishes what the kinematic world does, from its own truth: the sensors
(`sim.physics_sensors`, through the closed loop), the power buses and telemetry
(`sim.power_truth`: the Sun and flux from the ephemeris at mission time, panel
shadows cast against the tiles' terrain and rocks and, beyond them, the lighting
maps' terrain shadows, locomotion from the wheel torques), `/hardware/status` (the
true axle limit switch and the motor currents of the drive power), `/link`
(`sim.comm`, line of sight to the base camp) and the processes' heartbeats on
`/diagnostics`, which carry the stereo mapper's measured valid-pixel fraction. The
injection timeline applies as at kinematic fidelity: `datasets.injection.apply_faults`
on every record before the robot sees it (so an injected dGPS drop-out also starves
the fuser, and an injected laser obstacle stops the rover through its own bumper),
and a delay holds the rover in place.

Parked (waiting, charging, held, or stopped by a fault past `HOLD_PHYSICS_S`): no
physics, only the clock and power integration, in steps of up to `PARK_STEP_S`; the
sensors keep publishing the held state at their rates, so that the monitor's record
ages stay fresh, and a rover stopped by a fault looks with its cameras every
LOOK_EVERY_S (a stereo_blinded fault clears when imagery returns). The summary's
localization error is the live fused pose the navigator used, against the true
base_link at the same stamps (unaligned, `map`). Not modelled: the low-voltage
disconnect of an emptied battery (the kinematic world's brown-out).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from sunsync.closed_loop import ClosedLoop, ClosedLoopConfig, LegControl
from sunsync.datasets.bags import BagWriter, Storage
from sunsync.datasets.bags.profiles import RecordingProfile
from sunsync.datasets.injection import Timeline, apply_faults
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem
from sunsync.heap import heap_trimmer
from sunsync.localization.fusion import FusedTrajectory
from sunsync.localization.live_pose import yaw_of
from sunsync.localization.metrics import ate_rmse_m
from sunsync.mission_data import MissionData
from sunsync.navigation.executive import Replanner, Route
from sunsync.navigation.operator import FieldOperator
from sunsync.onboard import Onboard
from sunsync.physics_status import status_records, whole_second_samples
from sunsync.plan_run import PlanningContext
from sunsync.planning.plan import Plan
from sunsync.sim.comm import CommLink, CommLinkConfig
from sunsync.sim.kinematic import TruthLog
from sunsync.sim.physics_sensors import hold_index
from sunsync.sim.physics_world import PHYSICS_DT_S, WorldState
from sunsync.sim.power_truth import PowerSeries, PowerTruth

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]

PARK_STEP_S = 60.0  # mission time per parked step while all is well
HOLD_PHYSICS_S = 20.0  # stopped this long by a fault or a mode: park instead of stepping
MOVING_MPS = 0.05  # true ground speed above this counts as driving
MAX_LEG_TRIES = 3  # a node not reached after this many legs in a row is given up
# A node the rover came this close to and is leaving again counts as passed, and the
# next leg drives to the node after it (the kinematic follower's PASS_M, widened: an
# arc of at least 2.5 m radius cannot always touch a point, and circling back to it
# would cost the schedule more than the few metres do; assumed)
PASS_M = 6.0
LEAVING_M = 1.0  # farther than the closest approach by this much: leaving
# A route node the plan drives straight through (neither a goal nor a stop) is reached
# within WAYPOINT_M: TEMPEST's nodes are the centres of 25 m DEM cells, so the plan does
# not hold the rover to a node closer than about half a cell. Touching each one cost
# the 24 h runs of session 9 the mission: devon-2001's node (-850, 375) lies beside a
# patch steeper than 15 deg, and every leg to it ended stuck 6-7 m short, rocking
# between a reverse and a forward arc (assumed: a third of a cell)
WAYPOINT_M = 8.0
# A leg to a goal or a stop ends this far inside the executive's arrival distance: the
# fused pose and the executive's track (the latest dGPS fix and odometry since) differ
# by the localization error (p95 7.8 cm over session 12's 24 h run; assumed: 6x that)
ARRIVAL_MARGIN_M = 0.5
LOOK_EVERY_S = 30.0  # a rover parked by a fault looks with its cameras this often
# Freed C heap is handed back to the OS this often (mission time; see `heap_trimmer`)
TRIM_EVERY_S = 60.0
# Before a charge the rover turns its fixed panel to the plan's charge heading (TEMPEST
# parks "facing the candidate heading whose panel normal is closest to the Sun"; the
# kinematic world sets that yaw outright). Hyperion cannot turn on the spot, so it
# drives through the navigator to a point ORIENT_M along that heading beyond where a
# turn of ORIENT_RADIUS_M toward it would end, and arrives facing about that way.
# Assumed: a wait of at least ORIENT_MIN_WAIT_S and a heading ORIENT_TOL_RAD or more
# off; ORIENT_TRIES legs at most at one charge node in each ORIENT_EVERY_S of its charge
# (the Sun moves ~15 deg an hour), so that a rover that cannot line up does not circle.
# Without it the rover charged facing wherever it arrived: the 24 h run of session 7
# parked at 4-8 W for hours where the plan charged at ~250 W, and emptied the battery.
# A point 6 m out along the heading alone was reached mid-turn, still 130 deg off.
# Only a plan's "charge" turns: TEMPEST's one-step Wait counts the diffuse light only and
# keeps the heading the rover arrived with (a plan without actions has waits only). When
# TEMPEST's Waits also faced the Sun, devon-2001's plan made 24 of its 32 stops in one or
# two 2 min steps; the 24 h runs of session 8 spent 40-60 s of each on the turn.
# ORIENT_MIN_WAIT_S: a turn of ~40 s at ~100 W over the parked load, then 50 s at
# ~200 W facing the Sun, still gains.
ORIENT_M = 6.0
ORIENT_RADIUS_M = 3.5  # one radius of the arc set above the 2.5 m minimum
ORIENT_MIN_WAIT_S = 90.0
ORIENT_TOL_RAD = math.radians(25.0)
ORIENT_EVERY_S = 1800.0
ORIENT_TRIES = 2
NS_PER_S = 1_000_000_000
# A mission's cameras: 320 x 240 meets the perception figures (BENCHMARKS.md) and drives
# about 2.4x faster than the paper's 640 x 480, with noisier maps; the 24 h runs of
# BENCHMARKS.md use it
MISSION_STEREO_PX = (320, 240)


@dataclass(frozen=True)
class Limits:
    """Where a mission slice stops early (benchmarks and tests): after `max_legs`
    driven legs, or `duration_s` of mission time after the plan's start."""

    max_legs: int | None = None
    duration_s: float | None = None


@dataclass
class _Profile:
    """Wall seconds by stage (the closed loop's stereo and map work, the robot's
    other processes, parking) and mission seconds driven."""

    drive_wall_s: float = 0.0
    drive_mission_s: float = 0.0
    stereo_s: float = 0.0
    nav_cycle_s: float = 0.0
    world_records_s: float = 0.0
    park_wall_s: float = 0.0
    park_mission_s: float = 0.0
    heap_trim_s: float = 0.0

    def table(self, onboard_s: float) -> dict[str, float]:
        """Wall seconds per driven mission second, by stage."""
        per = 1.0 / max(self.drive_mission_s, 1e-9)
        rest = self.drive_wall_s - self.stereo_s - self.nav_cycle_s - self.world_records_s
        return {
            "drive_realtime_factor": round(self.drive_mission_s / max(self.drive_wall_s, 1e-9), 2),
            "stereo_s_per_s": round(self.stereo_s * per, 4),
            "navigation_map_s_per_s": round(self.nav_cycle_s * per, 4),
            "power_status_s_per_s": round(self.world_records_s * per, 4),
            "physics_sensors_onboard_s_per_s": round(max(rest, 0.0) * per, 4),
            "onboard_s_total": round(onboard_s, 2),
            "park_realtime_factor": round(self.park_mission_s / max(self.park_wall_s, 1e-9), 1),
            "heap_trim_s_total": round(self.heap_trim_s, 2),
        }


@dataclass
class _Estimates:
    """The live fused pose at each navigation cycle, and the truth at its stamp."""

    t_ns: list[int] = field(default_factory=list)
    position_m: list[FloatArray] = field(default_factory=list)
    quat_wxyz: list[FloatArray] = field(default_factory=list)
    truth_m: list[FloatArray] = field(default_factory=list)


@dataclass(frozen=True)
class PhysicsRun:
    truth: TruthLog
    fused: FusedTrajectory
    ate_m: float
    collisions: int
    reached_final_goal: bool
    outcome: str  # completed, stuck, time_limit, slice
    legs: list[dict[str, Any]]
    leg_targets: tuple[tuple[int, tuple[float, float]], ...]  # (from t_ns, goal xy)
    profile: dict[str, float]

    def summary(self) -> dict[str, Any]:
        """The physics run's own summary fields (beside `sunsync.mission._summary`'s)."""
        return {
            "reached_final_goal": self.reached_final_goal,
            "outcome": self.outcome,
            "legs_driven": len(self.legs),
            "legs_reached": sum(1 for leg in self.legs if leg["reached"]),
            "localization_keyframes": len(self.fused.t_ns),
            "physics_profile": self.profile,
            "legs": self.legs,
        }


def orientation_target(
    xy_m: tuple[float, float], yaw_rad: float, turn_rad: float
) -> tuple[float, float]:
    """Where an orientation leg drives: the end of a turn of `turn_rad` (left +) on
    ORIENT_RADIUS_M from the pose, then ORIENT_M on along the new heading."""
    k = math.copysign(1.0 / ORIENT_RADIUS_M, turn_rad)
    end = yaw_rad + turn_rad
    x = xy_m[0] + (math.sin(end) - math.sin(yaw_rad)) / k + ORIENT_M * math.cos(end)
    y = xy_m[1] + (math.cos(yaw_rad) - math.cos(end)) / k + ORIENT_M * math.sin(end)
    return x, y


def leg_arrival_m(route: Route, node: int, target: tuple[float, float]) -> float | None:
    """WAYPOINT_M when `target` is a route node after `node` that the plan drives
    straight through; None (the closed loop's goal radius) for a goal, a stop or a
    point off the route."""
    ahead = np.flatnonzero(np.all(np.isclose(route.xy_m, target), axis=1))
    ahead = ahead[ahead > node]
    if ahead.size == 0:
        return None
    k = int(ahead[0])
    through = route.leave_ns[k] == route.arrive_ns[k] and k not in route.goal_node
    return WAYPOINT_M if through else None


class PhysicsMission:
    """One mission's plan in one physics world; `run` drives it to the end."""

    def __init__(
        self,
        scenario: Scenario,
        dem: Dem,
        plan: Plan,
        sun: SunTable,
        lighting: LightingMaps | None,
        onboard: Onboard,
        timeline: Timeline,
        bag: BagWriter,
        seed: int,
        config: ClosedLoopConfig,
    ) -> None:
        self.scenario = scenario
        self.dem = dem
        self.plan = plan
        self.sun = sun
        self.lighting = lighting
        self.onboard = onboard
        self.timeline = timeline
        self.bag = bag
        self.start_ns = plan.start_ns
        first, _ = onboard.executive.target(plan.start_ns)
        start = (float(plan.xy_m[0, 0]), float(plan.xy_m[0, 1]))
        self.loop = ClosedLoop(
            scenario,
            seed,
            start,
            _start_heading(plan),
            first,
            config,
            bag=bag,
            start_ns=plan.start_ns,
        )
        self.loop.collect = True
        self.loop.record_filter = self._apply_faults
        self.power = PowerTruth(scenario, sun, self.loop.world.t_ns)
        self.comm = CommLink(CommLinkConfig.at_start(scenario), dem, scenario.site.body)
        self.truth = TruthLog()
        self.estimates = _Estimates()
        self.profile = _Profile()
        self.last_status_ns = self.loop.world.t_ns
        self.new_plan = False  # set by a replan, read by the leg in progress
        self.end_reason: str | None = None  # why the hook ended the leg in progress
        self.orienting = False  # the leg in progress turns the panel for a charge
        self.oriented_ns: int | None = None  # when this ORIENT_EVERY_S window began
        self.oriented_at: tuple[float, float] | None = None  # at which charge node
        self.orient_tries = 0  # orientation legs in it
        self.leg_targets: list[tuple[int, tuple[float, float]]] = []  # (from t_ns, goal)
        self.closest_m = math.inf  # the estimated pose's closest approach to the leg's goal
        self.passed: set[tuple[float, float]] = set()  # nodes passed, not touched
        self.on_progress: Callable[[float, float], None] | None = None
        self.held_since_ns: int | None = None
        self.stop_ns: int | None = None
        self.trim_heap = heap_trimmer()
        self.trimmed_ns = self.loop.world.t_ns
        self._set_sun(self.loop.world.t_ns)

    def _set_sun(self, t_ns: int) -> None:
        """The Sun the cameras see: the ephemeris at mission time (not a course's)."""
        self.loop.sun_enu = self.sun.at(np.array([t_ns], dtype=np.int64)).sun_enu[0]

    @property
    def leg_target(self) -> tuple[float, float] | None:
        """The goal of the leg in progress (or the last one driven)."""
        return self.leg_targets[-1][1] if self.leg_targets else None

    # --- time and faults --------------------------------------------------------------

    def mission_s(self, t_ns: int | None = None) -> float:
        return ((self.loop.world.t_ns if t_ns is None else t_ns) - self.start_ns) / NS_PER_S

    def _apply_faults(self, records: Records) -> Records:
        return apply_faults(records, self.timeline.faults_at(self.mission_s()))

    # --- the loop -----------------------------------------------------------------------

    def run(
        self,
        until_ns: int,
        limits: Limits,
        on_progress: Callable[[float, float], None] | None = None,
    ) -> PhysicsRun:
        ex = self.onboard.executive
        if limits.duration_s is not None:
            until_ns = min(until_ns, self.start_ns + round(limits.duration_s * NS_PER_S))
        self.stop_ns = until_ns
        self.on_progress = on_progress
        legs: list[dict[str, Any]] = []
        tries: dict[tuple[float, float], int] = {}
        outcome = "time_limit"
        while self.loop.world.t_ns < until_ns:
            t = self.loop.world.t_ns
            self._progress()
            if ex.node >= len(ex.route.xy_m) - 1:
                outcome = "completed"
                break
            if limits.max_legs is not None and len(legs) >= limits.max_legs:
                outcome = "slice"
                break
            if self.onboard.teleop_wheels_radps is not None:
                self._teleop(until_ns)
                continue
            if self.timeline.held_at(self.mission_s()) or not self.onboard.autonomy.motion_allowed:
                self._park(until_ns, until_ns)
                continue
            target, hold_ns = ex.target(t)
            if hold_ns is not None and hold_ns > t:
                stretch_ns = min(hold_ns, t + round(ORIENT_EVERY_S * NS_PER_S))
                if (hold_ns - t) / NS_PER_S >= ORIENT_MIN_WAIT_S and self._orient(
                    t, stretch_ns, target
                ):
                    continue
                self._park(min(stretch_ns, until_ns), until_ns)
                continue
            target = self._beyond_passed(target)
            legs.append(self._leg(target, leg_arrival_m(ex.route, ex.node, target)))
            if legs[-1]["ended_by"] == "goal":
                self._settle(until_ns)
            key = (round(target[0], 1), round(target[1], 1))
            # a leg that could not drive at all counts as a try too (no endless loop)
            failed = legs[-1]["ended_by"] == "stuck" or self.loop.world.t_ns == t
            tries = {key: tries.get(key, 0) + 1} if failed else {}
            if tries.get(key, 0) >= MAX_LEG_TRIES:
                if self._give_up(target):
                    outcome = "stuck"
                    break
                legs[-1]["node_skipped"] = True
                tries = {}
        self._flush()
        return self._result(outcome, legs)

    def _leg(self, target: tuple[float, float], arrive_m: float | None = None) -> dict[str, Any]:
        """Drive one leg with the closed loop (to within `arrive_m` of `target`; None:
        its goal radius); the robot's processes run at its cycles."""
        self.bag.driving = True
        self.new_plan = False
        self.end_reason = None
        self.leg_targets.append((self.loop.world.t_ns, target))
        self.closest_m = math.inf
        wall0, t0 = time.perf_counter(), self.loop.world.t_ns
        res = self.loop.drive_to(target, hook=self._hook, arrive_m=arrive_m)
        if res.reached and self.end_reason is None:
            # the fused pose is within the arrival distance while the executive's
            # dGPS track is not yet: the node is done, the next leg goes beyond it
            self.passed.add(target)
        p = self.profile
        p.drive_wall_s += time.perf_counter() - wall0
        p.drive_mission_s += (self.loop.world.t_ns - t0) / NS_PER_S
        p.stereo_s += float(res.stereo_ms.sum()) / 1e3
        p.nav_cycle_s += float(res.cycle_with_map_ms.sum()) / 1e3
        return {
            "target_xy_m": [round(target[0], 2), round(target[1], 2)],
            "reached": res.reached or self.end_reason in ("waypoint", "wait", "passed"),
            "ended_by": self.end_reason or ("goal" if res.reached else "stuck"),
            "node_skipped": False,
            "mission_s": round(res.mission_s, 1),
            "distance_m": round(res.distance_m, 2),
            "bumper_stops": res.bumper_stops,
            "blocked_cycles": res.blocked_cycles,
            "wall_s": round(res.wall_s, 2),
        }

    def _settle(self, stop_ns: int) -> None:
        """Stand one dGPS fix period where the leg stopped, so that the executive sees
        the rover there. A leg ends on the fused pose at a navigation cycle (1.5 Hz),
        while the executive's track moves on at each fix (`PoseTracker`; 1 Hz on
        Hyperion): its last look at a leg to the final node could be from 3.1 m out,
        and a rover that stopped there shows it nothing new (the 24 h run of session
        12 stood at home, and its three zero-length legs there ended it as stuck)."""
        period_ns = round(NS_PER_S / self.scenario.sensors.gnss_rate_hz)
        self._park(self.loop.world.t_ns + period_ns, stop_ns)

    def _give_up(self, target: tuple[float, float]) -> bool:
        """After MAX_LEG_TRIES failed legs to `target`: a goal ends the mission (True);
        an intermediate route node is passed, so that the next leg drives beyond it."""
        route = self.onboard.executive.route
        goals = route.xy_m[route.goal_node]
        if bool(np.any(np.all(np.isclose(goals, target), axis=1))):
            return True
        self.passed.add(target)
        return False

    def _orient(self, t_ns: int, stretch_ns: int, node_xy: tuple[float, float]) -> bool:
        """Drive an orientation leg when the panel is off the plan's charge heading at the
        middle of the wait's stretch from t_ns to stretch_ns (at most ORIENT_EVERY_S), at
        most ORIENT_TRIES at the charge node `node_xy` in each ORIENT_EVERY_S; whether it
        drove."""
        T = self.loop.estimated_T_map_base()
        window = (
            self.oriented_ns is not None
            and self.oriented_at == node_xy
            and t_ns - self.oriented_ns < ORIENT_EVERY_S * NS_PER_S
        )
        if T is None or (window and self.orient_tries >= ORIENT_TRIES):
            return False
        plan = self.onboard.executive.plan
        k = max(int(hold_index(plan.t_ns, np.array([(t_ns + stretch_ns) // 2]))[0]), 0)
        if plan.actions[k] != "charge":
            return False
        want = float(plan.yaw_rad[k])
        yaw = yaw_of(T)
        off = math.remainder(want - yaw, math.tau)
        if abs(off) < ORIENT_TOL_RAD:
            return False
        if not window:
            self.oriented_ns, self.oriented_at, self.orient_tries = t_ns, node_xy, 0
        self.orient_tries += 1
        x, y = orientation_target((float(T[0, 3]), float(T[1, 3])), yaw, off)
        self.orienting = True
        try:
            self._leg((x, y))
        finally:
            self.orienting = False
        return True

    def _hook(self, states: list[WorldState], records: Records) -> LegControl:
        """The robot's processes at one navigation cycle; whether to drive on."""
        if not states:
            return LegControl.DRIVE
        s = states[-1]
        self._log_estimate(s)
        self._step_world_records(states, records)
        self._release_heap(s.t_ns)
        self._set_sun(s.t_ns)
        if self.new_plan:
            return self._end("new_plan")
        target, hold_ns = self.onboard.executive.target(s.t_ns)
        waiting = hold_ns is not None and hold_ns > s.t_ns
        if self.orienting:
            if not waiting:
                return self._end("waypoint")  # the charge is over: on to the next node
        elif waiting:
            return self._end("wait")  # arrived early: the plan leaves this node later
        elif self._beyond_passed(target) != self.leg_target:
            return self._end("waypoint")  # the executive has moved on to the next node
        elif self._passing():
            return self._end("passed")
        if self.timeline.held_at(self.mission_s()):
            return self._end("delay")
        if self.stop_ns is not None and s.t_ns >= self.stop_ns:
            return self._end("time_limit")
        if self.onboard.teleop_wheels_radps is not None:
            return self._end("teleop")
        if self.onboard.autonomy.motion_allowed:
            self.held_since_ns = None
            return LegControl.DRIVE
        if self.held_since_ns is None:
            self.held_since_ns = s.t_ns
        held_s = (s.t_ns - self.held_since_ns) / NS_PER_S
        return self._end("stopped") if held_s >= HOLD_PHYSICS_S else LegControl.HOLD

    def _passing(self) -> bool:
        """The rover came within PASS_M of the leg's goal and is leaving it: passed."""
        T = self.loop.estimated_T_map_base()
        if T is None or self.leg_target is None:
            return False
        d = math.dist((float(T[0, 3]), float(T[1, 3])), self.leg_target)
        self.closest_m = min(self.closest_m, d)
        if self.closest_m < PASS_M and d > self.closest_m + LEAVING_M:
            self.passed.add(self.leg_target)
            return True
        return False

    def _beyond_passed(self, target: tuple[float, float]) -> tuple[float, float]:
        """The executive's target, or the route node after it when it was passed."""
        route = self.onboard.executive.route
        k = self.onboard.executive.node + 1
        while target in self.passed and k + 1 < len(route.xy_m):
            k += 1
            target = (float(route.xy_m[k, 0]), float(route.xy_m[k, 1]))
        return target

    def _release_heap(self, t_ns: int) -> None:
        """The freed C heap back to the OS every TRIM_EVERY_S (`heap_trimmer`)."""
        if self.trim_heap is None or t_ns - self.trimmed_ns < TRIM_EVERY_S * NS_PER_S:
            return
        wall0 = time.perf_counter()
        self.trim_heap()
        self.trimmed_ns = t_ns
        self.profile.heap_trim_s += time.perf_counter() - wall0

    def _end(self, reason: str) -> LegControl:
        self.end_reason = reason
        return LegControl.END

    def _progress(self) -> None:
        if self.on_progress is not None:
            expected_s = (self.plan.end_ns - self.plan.start_ns) / NS_PER_S
            self.on_progress(min(self.mission_s(), expected_s), expected_s)

    def _park(self, until_ns: int, stop_ns: int) -> None:
        """Stand still until `until_ns`, or sooner when the robot may drive again (a
        fault cleared, an operator's promotion) or a replan arrives."""
        self.bag.driving = False
        self.new_plan = False
        wall0, t0 = time.perf_counter(), self.loop.world.t_ns
        wait_for_motion = not self.onboard.autonomy.motion_allowed or self.timeline.held_at(
            self.mission_s()
        )
        last_look_ns = t0
        while self.loop.world.t_ns < min(until_ns, stop_ns):
            t = self.loop.world.t_ns
            injecting = bool(self.timeline.faults_at(self.mission_s()))
            step_s = self.onboard.step_s(injecting, t, PARK_STEP_S)
            ahead = [b for b in self.timeline.boundaries_s() if b > self.mission_s() + 1e-9]
            if ahead:
                step_s = min(step_s, ahead[0] - self.mission_s())
            step_s = min(step_s, (min(until_ns, stop_ns) - t) / NS_PER_S)
            step_s = max(round(step_s / PHYSICS_DT_S), 1) * PHYSICS_DT_S
            held, records = self.loop.park(step_s)
            stopped = not self.onboard.autonomy.motion_allowed
            if stopped and held.t_ns - last_look_ns >= LOOK_EVERY_S * NS_PER_S:
                self.loop.look()  # so that a stereo_blinded fault can clear
                last_look_ns = held.t_ns
            self._step_world_records([held], records, parked_from_ns=t)
            self._log_estimate(held)
            self._release_heap(held.t_ns)
            self._set_sun(held.t_ns)
            self._progress()
            if self.new_plan or self.onboard.teleop_wheels_radps is not None:
                break
            free = self.onboard.autonomy.motion_allowed and not self.timeline.held_at(
                self.mission_s()
            )
            if wait_for_motion and free:
                break
        self.held_since_ns = None
        self.profile.park_wall_s += time.perf_counter() - wall0
        self.profile.park_mission_s += (self.loop.world.t_ns - t0) / NS_PER_S

    def _teleop(self, stop_ns: int) -> None:
        """The operator's wheel speeds in the world, one navigation cycle's time per
        step, until the operator stops them (or the mission's end)."""
        self.bag.driving = True
        wall0, t0 = time.perf_counter(), self.loop.world.t_ns
        while self.loop.world.t_ns < stop_ns:
            wheels = self.onboard.teleop_wheels_radps
            if wheels is None:
                break
            states, records = self.loop.teleop(np.array(wheels), 1.0 / self.loop.cfg.cycle_hz)
            self._step_world_records(states, records)
            self._log_estimate(states[-1])
            self._release_heap(states[-1].t_ns)
            self._set_sun(states[-1].t_ns)
            self._progress()
        self.loop.world.set_wheel_speeds(np.zeros(4))
        self.profile.drive_wall_s += time.perf_counter() - wall0
        self.profile.drive_mission_s += (self.loop.world.t_ns - t0) / NS_PER_S

    def _flush(self) -> None:
        """The last records the closed loop published, through the robot."""
        rest = self.loop.take_outbox()
        if rest:
            out = self.onboard.process(rest, self.loop.world.t_ns)
            self._write(out.records)

    # --- the world's other records ----------------------------------------------------

    def _step_world_records(
        self, states: list[WorldState], records: Records, parked_from_ns: int | None = None
    ) -> None:
        """Power, hardware status, link and heartbeats for the time the states cover
        (while parked, the one held state from `parked_from_ns` on), faults applied;
        then everything through the robot's processes."""
        wall0 = time.perf_counter()
        t_end = states[-1].t_ns
        t_from = self.last_status_ns
        parked = parked_from_ns is not None
        grid, pos, quat, effort, speed = whole_second_samples(states, t_from, parked)
        out: Records = []
        if grid.size:
            series = self._power(grid, pos, quat, effort, speed)
            out += self.power.records(series)
            out += self.comm.records(grid, pos)
            self._log_truth(grid, pos, quat, series, parked, states)
        out += status_records(
            t_from,
            t_end,
            states,
            self.scenario.rover.locomotion.drive_efficiency,
            self.loop.command.speed_mps == 0.0,
            self.loop.stereo_valid_fraction,
        )
        self.last_status_ns = t_end
        out = self._apply_faults(out)
        self._write(out)
        if not parked:  # the driving profile's share (parking is timed apart)
            self.profile.world_records_s += time.perf_counter() - wall0
        result = self.onboard.process([*records, *out], t_end)
        self._write(result.records)
        if result.new_plan is not None:
            self.new_plan = True

    def _power(
        self,
        t_ns: NDArray[np.int64],
        position_m: FloatArray,
        quat_wxyz: FloatArray,
        effort_nm: FloatArray,
        wheel_radps: FloatArray,
    ) -> PowerSeries:
        """The buses' truth, with near shadows from the tiles' scene (held by the
        stereo worker) and far ones from the lighting maps where they cover."""
        far = None
        if self.lighting is not None:
            covered = (t_ns >= self.lighting.t_ns[0]) & (t_ns <= self.lighting.t_ns[-1])
            far = covered & self.lighting.shadowed_at(self.dem, t_ns, position_m[:, :2])
        return self.power.step(
            t_ns, position_m, quat_wxyz, effort_nm, wheel_radps, self.loop.camera, far
        )

    def _write(self, records: Records) -> None:
        for topic, record in records:
            self.bag.write(topic, record)

    # --- logs ---------------------------------------------------------------------------

    def _log_truth(
        self,
        t_ns: NDArray[np.int64],
        position_m: FloatArray,
        quat_wxyz: FloatArray,
        series: PowerSeries,
        parked: bool,
        states: list[WorldState],
    ) -> None:
        """The world's truth at 1 Hz for the report and the summary."""
        log = self.truth
        yaw = Rotation.from_quat(quat_wxyz, scalar_first=True).as_euler("ZYX")[:, 0]
        if parked:
            speed = np.zeros(len(t_ns))
        else:
            whole = [x for x in states if x.t_ns % NS_PER_S == 0]
            v = np.array([np.hypot(*x.linear_velocity_mps[:2]) for x in whole])
            speed = np.where(v > MOVING_MPS, v, 0.0)
        log.t_ns.append(t_ns)
        log.xyz_m.append(position_m)
        log.yaw_rad.append(yaw)
        log.speed_mps.append(speed)
        log.energy_wh.append(series.energy_wh.sum(axis=1))
        log.solar_w.append(series.array_w.sum(axis=1))
        log.load_w.append(series.load_w)
        log.sun_enu.append(self.sun.at(t_ns).sun_enu)

    def _log_estimate(self, s: WorldState) -> None:
        T = self.loop.estimated_T_map_base()
        if T is None:
            return
        e = self.estimates
        e.t_ns.append(s.t_ns)
        e.position_m.append(T[:3, 3].copy())
        e.quat_wxyz.append(Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True))
        e.truth_m.append(np.asarray(s.position_m, dtype=np.float64).copy())

    def _result(self, outcome: str, legs: list[dict[str, Any]]) -> PhysicsRun:
        e = self.estimates
        t = np.array(e.t_ns, dtype=np.int64)
        xyz = np.array(e.position_m).reshape(-1, 3)
        fused = FusedTrajectory(
            t, xyz, np.array(e.quat_wxyz).reshape(-1, 4), np.full((len(t), 3), np.nan)
        )
        ate = ate_rmse_m(t, xyz, t, np.array(e.truth_m).reshape(-1, 3)) if t.size else math.nan
        ex = self.onboard.executive
        return PhysicsRun(
            truth=self.truth,
            fused=fused,
            ate_m=ate,
            collisions=int(self.loop.world.collision_count),
            reached_final_goal=bool(ex.node >= len(ex.route.xy_m) - 1),
            outcome=outcome,
            legs=legs,
            leg_targets=tuple(self.leg_targets),
            profile=self.profile.table(self.onboard.process_s),
        )

    def close(self) -> None:
        self.loop.close()


def _start_heading(plan: Plan) -> float:
    """The plan's first driven heading (ENU yaw)."""
    d = np.diff(plan.xy_m, axis=0)
    moving = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) > 1e-6)
    if moving.size == 0:
        return float(plan.yaw_rad[0])
    dx, dy = d[int(moving[0])]
    return float(math.atan2(dy, dx))


@dataclass(frozen=True)
class PhysicsInputs:
    """What `sunsync.mission.run_mission` hands over once the plan is made."""

    scenario: Scenario
    ctx: PlanningContext
    plan: Plan
    replanner: Replanner | None
    timeline: Timeline
    operator_channel: Path | None
    seed: int
    until_ns: int  # the mission is stopped at this time at the latest
    record: RecordingProfile
    stereo_size_px: tuple[int, int] | None = None  # None: MISSION_STEREO_PX


def run_physics_mission(
    inputs: PhysicsInputs,
    out_dir: Path,
    bag_path: Path,
    limits: Limits,
    on_progress: Callable[[float, float], None] | None,
    lap: Callable[[str], None],
) -> tuple[MissionData, PhysicsRun, Path]:
    """Drive the plan in the physics world, recording one bag; then the report. Returns
    the mission's data (for `sunsync.mission._summary`), the run and the report path."""
    from sunsync.report import write_report  # deferred: matplotlib is slow to import

    sc, ctx, plan = inputs.scenario, inputs.ctx, inputs.plan
    sun = SunTable.build(Ephemeris(), sc.site, plan.start_ns, inputs.until_ns)
    onboard = Onboard(
        sc,
        plan,
        inputs.replanner,
        ctx.frame,
        inputs.timeline,
        inputs.operator_channel,
        field_operator=FieldOperator(sc.rover.geometry),
    )
    with BagWriter(bag_path, Storage.MCAP, inputs.record) as bag:
        bag.write("/plan", plan.path_record())
        bag.write("/plan/waypoints", plan.waypoints_record())
        bag.write("/autonomy/mode", onboard.autonomy.changes[0].record())
        config = ClosedLoopConfig(
            # a leg's goal region: inside the executive's arrival distance, so that
            # where the fused pose ends a leg the executive's dGPS track is there too
            goal_radius_m=onboard.executive.config.arrive_m - ARRIVAL_MARGIN_M,
            stereo_size_px=inputs.stereo_size_px or MISSION_STEREO_PX,
        )
        mission = PhysicsMission(
            sc, ctx.dem, plan, sun, ctx.lighting, onboard, inputs.timeline, bag, inputs.seed,
            config,
        )  # fmt: skip
        lap("world_setup")
        try:
            run = mission.run(inputs.until_ns, limits, on_progress)
        finally:
            mission.close()
    lap("world")
    data = MissionData.of(
        sc,
        ctx.dem,
        ctx.lighting,
        run.truth,
        run.fused,
        run.ate_m,
        onboard,
        inputs.timeline,
        collisions=run.collisions,
        leg_targets=run.leg_targets,
    )
    report_path = write_report(out_dir, data)
    lap("report")
    return data, run, report_path
