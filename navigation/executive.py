"""The Mission Executive (paper section 2.7.1): it hands the plan's waypoints to the
Navigator on schedule, waits at early arrivals, tracks the schedule slack and the
energy margin against the plan, and, "if the time to reach the goal jeopardizes
Sun-synchrony", asks the planner for a new plan from the current state (section 4:
"run-time replanning with TEMPEST"): when late, short of energy, or so short that
the deficit carried through the rest of the plan would take the battery below the
plan's floor (the reserve plus the margin it was planned with). An unreachable goal
becomes a fault.

Progress is the rover's projection onto the plan's route, which only moves forward.
At a point of the route the plan's *latest* time there is the deadline: the slack is
that minus now (negative: behind), so an on-time rover waiting through a planned
charge has the rest of the charge as slack. Until the plan leaves a node the rover counts
as at it: a rover that cannot turn on the spot drives a few metres to face the Sun for a
charge, often along the next segment, and progress there would compare its battery with
the plan's after the charge (the 24 h physics run of session 8: a 50 Wh "deficit" 16 min
into a charge, and a needless replan).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import InfeasiblePlan
from sunsync.datasets.records import DiagnosticLevel, ExecutiveStatus
from sunsync.navigation.health import FaultEvent, FaultRule, Recovery
from sunsync.planning.plan import Plan

FloatArray = NDArray[np.float64]
NS_PER_S = 1_000_000_000
LOOP_TOLERANCE_M = 2.0  # route segments this much farther than the nearest still count

#: Replanner: (position_xy_m, t_ns, battery_wh, next_goal_index) -> a plan from there;
#: raises InfeasiblePlan when no plan reaches the goals.
Replanner = Callable[[tuple[float, float], int, float, int], Plan]

#: The fault an unreachable goal raises (not a monitored variable: the executive raises it).
#: The operator is told; the rover drives on along its current plan (stopping would
#: leave the fixed panel off the Sun and drain the battery) and the executive retries
#: the replan every min_replan_interval_s, clearing the fault itself when one is found.
GOAL_UNREACHABLE = FaultRule(
    "goal_unreachable",
    "goal_index",
    math.nan,
    True,
    DiagnosticLevel.ERROR,
    False,
    None,
    Recovery.AUTO,
    "signal the operator; drive on the current plan; retry the replan",
)


@dataclass(frozen=True)
class ExecutiveConfig:
    """Replanning thresholds (assumed: the paper gives none)."""

    # 30 min behind (the Sun has moved about 7 deg), 105 Wh short (30 % of devon-2001's
    # battery): above what following the plan at kinematic fidelity shows (measured on
    # devon-2001: at worst 7 min behind and 38 Wh short of the plan's prediction)
    lateness_s: float = 1800.0
    energy_deficit_wh: float = 105.0
    min_replan_interval_s: float = 1800.0  # do not replan again sooner (a held rover)
    arrive_m: float = 3.0  # a route node within this distance counts as reached
    # not moved this far for held_after_s while the plan drives: the rover is held (a
    # fault, an operator, a delay) and a replan would be stale before it could be used
    moved_m: float = 0.5
    held_after_s: float = 60.0
    # also replan when the energy deficit now, carried through the rest of the plan,
    # would take the battery this far below the plan's floor (the reserve plus the plan's
    # margin) at its lowest point ahead (assumed: battery_margin_wh's 25 Wh, the slack a
    # replan keeps anyway; at 0 devon-2001's kinematic run replanned for a 1.3 Wh
    # deficit). TEMPEST plans down to its floor, so the fixed deficit above was only
    # reached with the battery already on it, where no replan is tried (the 24 h physics
    # run of session 6: late into terrain shadow from 05:30, the battery went from 175 Wh
    # to empty with no replan). Counted from the bare reserve, a 50 Wh planning margin
    # put the trigger at a 75 Wh deficit: the 24 h physics run of session 10 went 41-63 Wh
    # short from 6.5 to 8.2 h and 11 Wh under the reserve with no replan
    reserve_guard_wh: float = 25.0
    # that trigger may replan this soon after a replan that succeeded: a new plan already
    # that far short lost 50 Wh (the guard and battery_margin_wh) against its own
    # prediction within minutes, and waiting out min_replan_interval_s on it took the
    # 24 h physics run of session 7 from 35 Wh short to 98 Wh short and under the
    # reserve, where no replan is tried (assumed: 5 min, a few plan steps)
    short_replan_interval_s: float = 300.0
    # replan as if the battery held this much less than measured (assumed): the world's
    # true power differs from the planner's prediction, and a replan from a drained
    # battery plans to the reserve exactly; without the margin no plan, then with none
    battery_margin_wh: float = 25.0


@dataclass(frozen=True)
class Route:
    """A plan reduced to the places it drives between: node m is reached at arrive_ns[m]
    and left at leave_ns[m] (later when the plan waits or charges there)."""

    xy_m: FloatArray  # (M, 2)
    arrive_ns: NDArray[np.int64]
    leave_ns: NDArray[np.int64]
    arrive_wh: FloatArray  # plan energy on reaching the node
    leave_wh: FloatArray  # plan energy on leaving it (after its charge)
    goal_node: NDArray[np.int64]  # node index of each goal
    plan_t_ns: NDArray[np.int64]  # the plan's samples, for energy during a wait
    plan_wh: FloatArray

    @classmethod
    def of(cls, plan: Plan) -> Route:
        # a sample begins a new node when the plan drove to it; samples after a speed-0
        # sample are a wait at the first one's place, even where the plan's position steps
        # between a goal and its cell's centre (as the world's follower also stays put)
        moved = np.concatenate([[True], plan.speed_mps[:-1] > 0.0])
        first = np.flatnonzero(moved)
        last = np.concatenate([first[1:] - 1, [len(plan.t_ns) - 1]])
        node_of_sample = np.cumsum(moved) - 1
        return cls(
            plan.xy_m[first],
            plan.t_ns[first],
            plan.t_ns[last],
            plan.energy_wh[first],
            plan.energy_wh[last],
            node_of_sample[plan.goal_sample],
            plan.t_ns,
            plan.energy_wh,
        )

    def locate(
        self, xy: tuple[float, float], from_node: int, window: int = 64
    ) -> tuple[int, float]:
        """(segment m, fraction f) of the nearest point on segments m..m+window from
        `from_node`; a node within arrive distance counts as reached (f = 0 there)."""
        m0 = min(from_node, len(self.xy_m) - 1)
        m1 = min(m0 + window, len(self.xy_m) - 1)
        if m1 == m0:
            return m0, 0.0
        a, b = self.xy_m[m0:m1], self.xy_m[m0 + 1 : m1 + 1]
        d = b - a
        p = np.asarray(xy, dtype=np.float64)
        f = np.clip(
            np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1
        )
        dist = np.hypot(*(a + f[:, None] * d - p).T)
        # the earliest segment about as near as the nearest: a route that loops back
        # past a place must not make progress jump to its later visit
        k = int(np.flatnonzero(dist <= dist.min() + LOOP_TOLERANCE_M)[0])
        return m0 + k, float(f[k])

    def deadline_ns(self, m: int, f: float) -> float:
        """The plan's latest time at fraction f of segment m."""
        if m >= len(self.xy_m) - 1:
            return float(self.leave_ns[-1])
        t0, t1 = float(self.leave_ns[m]), float(self.arrive_ns[m + 1])
        return t0 + f * (t1 - t0) if f < 1.0 else float(self.leave_ns[m + 1])

    def energy_at(self, m: int, f: float, t_ns: int) -> float:
        """The plan's energy at fraction f of segment m; at a node (f = 0) the plan's
        energy at time t_ns within the node's wait, so a charge is compared as it goes."""
        if f == 0.0 or m >= len(self.xy_m) - 1:
            m = min(m, len(self.xy_m) - 1)
            t = min(max(t_ns, int(self.arrive_ns[m])), int(self.leave_ns[m]))
            return float(np.interp(t, self.plan_t_ns, self.plan_wh))
        return float(self.leave_wh[m] + f * (self.arrive_wh[m + 1] - self.leave_wh[m]))


@dataclass(frozen=True)
class ExecutiveUpdate:
    status: ExecutiveStatus
    new_plan: Plan | None  # a replan to follow from now on
    fault: FaultEvent | None  # goal unreachable raised or cleared


class MissionExecutive:
    """Runs one mission's plan, replanning past the configured lateness or deficit."""

    def __init__(
        self, plan: Plan, replanner: Replanner | None, config: ExecutiveConfig = ExecutiveConfig()
    ) -> None:
        self.plan = plan
        self.route = Route.of(plan)
        self.replanner = replanner
        self.config = config
        self.node = 0
        self.goals_done = 0  # goals of the original plan already reached
        self.replans = 0
        self.replan_log: list[dict[str, float | int | str]] = []
        self._last_replan_ns: int | None = None
        self._unreachable = False
        self._goal_offset = 0  # goals before the current plan's first (after a replan)
        self._moved_xy: tuple[float, float] | None = None  # where the rover last moved
        self._moved_ns = 0

    @property
    def goal_index(self) -> int:
        """Index (in the mission's goal list) of the goal being driven to."""
        return self.goals_done

    def target(self, t_ns: int) -> tuple[tuple[float, float], int | None]:
        """The waypoint to drive toward, and when the plan departs the current node
        (None while driving): an early arrival waits until then."""
        m = min(self.node + 1, len(self.route.xy_m) - 1)
        hold = (
            int(self.route.leave_ns[self.node]) if t_ns < self.route.leave_ns[self.node] else None
        )
        xy = self.route.xy_m[self.node if hold is not None else m]
        return (float(xy[0]), float(xy[1])), hold

    def update(
        self, t_ns: int, position_xy_m: tuple[float, float], battery_wh: float, may_replan: bool
    ) -> ExecutiveUpdate:
        """Track progress, slack and margin at time t_ns; replan when late or short of
        energy, once the rover is free to drive on a new plan: `may_replan` (its mode and
        faults other than goal_unreachable allow driving) and not held in place."""
        r, cfg = self.route, self.config
        # from the leg into the current node too: a node counts as reached up to
        # arrive_m short of it, and from the node on, a later leg that retraces the
        # approach lay nearer (session 15's 24 h run jumped 5.4 h ahead so)
        m, f = r.locate(position_xy_m, max(self.node - 1, 0))
        if m + 1 < len(r.xy_m) and math.dist(position_xy_m, r.xy_m[m + 1]) < cfg.arrive_m:
            m, f = m + 1, 0.0
        self.node = max(self.node, m)
        # while the plan waits at the node, so does progress (see the docstring)
        driving_planned = t_ns >= r.leave_ns[self.node]
        f = f if m == self.node and driving_planned else 0.0
        done_now = int(np.searchsorted(r.goal_node, self.node, side="right"))
        self.goals_done = max(self.goals_done, self._goal_offset + done_now)
        slack_s = (r.deadline_ns(self.node, f) - t_ns) / NS_PER_S
        margin_wh = battery_wh - r.energy_at(self.node, f, t_ns)
        new_plan, fault = None, None
        if self._moved_xy is None or math.dist(self._moved_xy, position_xy_m) > cfg.moved_m:
            self._moved_xy, self._moved_ns = position_xy_m, t_ns
        held = driving_planned and (t_ns - self._moved_ns) / NS_PER_S > cfg.held_after_s
        short = self._lowest_ahead_wh(t_ns) + margin_wh < self.plan.floor_wh - cfg.reserve_guard_wh
        late = slack_s < -cfg.lateness_s or margin_wh < -cfg.energy_deficit_wh or short
        late = late or self._unreachable  # keep trying
        held = held and not self._unreachable  # stopped by its own fault, not held
        interval_s = (
            cfg.short_replan_interval_s
            if short and not self._unreachable
            else cfg.min_replan_interval_s
        )
        spaced = (
            self._last_replan_ns is None or (t_ns - self._last_replan_ns) / NS_PER_S >= interval_s
        )
        remaining = self.goals_done < self._goal_count
        # TEMPEST plans only from at least the reserve: below it, drive on and wait
        above = battery_wh > self.plan.reserve_wh
        ready = late and spaced and may_replan and not held and remaining and above
        if ready and self.replanner is not None:
            self._last_replan_ns = t_ns
            try:
                new_plan = self._replan(position_xy_m, t_ns, battery_wh)
            except InfeasiblePlan as exc:
                self.replan_log.append({"t_ns": t_ns, "result": f"infeasible: {exc}"})
                if not self._unreachable:
                    self._unreachable = True
                    fault = FaultEvent(t_ns, GOAL_UNREACHABLE, True)
            else:
                self._adopt(new_plan, t_ns, slack_s, margin_wh)
                if self._unreachable:
                    self._unreachable = False
                    fault = FaultEvent(t_ns, GOAL_UNREACHABLE, False)
        status = ExecutiveStatus(
            t_ns, self.goals_done, float(slack_s), float(margin_wh), self.replans
        )
        return ExecutiveUpdate(status, new_plan, fault)

    def _lowest_ahead_wh(self, t_ns: int) -> float:
        """The plan's lowest energy from t_ns to its end."""
        r = self.route
        ahead = r.plan_wh[r.plan_t_ns >= t_ns]
        return float(ahead.min()) if ahead.size else float(r.plan_wh[-1])

    @property
    def _goal_count(self) -> int:
        return self._goal_offset + len(self.route.goal_node)

    def _replan(self, xy: tuple[float, float], t_ns: int, battery_wh: float) -> Plan:
        assert self.replanner is not None
        cautious = battery_wh - self.config.battery_margin_wh
        if cautious > self.plan.reserve_wh:
            try:
                return self.replanner(xy, t_ns, cautious, self.goals_done)
            except InfeasiblePlan:
                pass
        return self.replanner(xy, t_ns, battery_wh, self.goals_done)

    def _adopt(self, plan: Plan, t_ns: int, slack_s: float, margin_wh: float) -> None:
        self._goal_offset = self.goals_done
        self.plan = plan
        self.route = Route.of(plan)
        self.node = 0
        self.replans += 1
        self.replan_log.append(
            {
                "t_ns": t_ns,
                "result": "replanned",
                "slack_s": round(slack_s, 1),
                "energy_margin_wh": round(margin_wh, 2),
                "new_end_ns": plan.end_ns,
            }
        )


class PoseTracker:
    """The executive's position in `map`: the latest dGPS fix, and during a drop-out the
    wheel odometry since it (section 2.9.2: "subject to drop-out"), rotated into `map`
    by the heading offset between fix and odometry tracks."""

    def __init__(self, min_baseline_m: float = 5.0) -> None:
        self.min_baseline_m = min_baseline_m
        self._fix: tuple[FloatArray, FloatArray] | None = None  # (map xy, odom xy) at a fix
        self._anchor: tuple[FloatArray, FloatArray] | None = None  # an older pair
        self._yaw_offset_rad = 0.0
        self._odom: FloatArray | None = None

    def on_fix(self, map_xy: FloatArray, odom_xy: FloatArray | None) -> None:
        odom = self._odom if odom_xy is None else odom_xy
        if odom is None:
            odom = np.zeros(2)
        pair = (np.asarray(map_xy, dtype=np.float64), np.asarray(odom, dtype=np.float64))
        if self._anchor is None:
            self._anchor = pair
        else:
            dm, do = pair[0] - self._anchor[0], pair[1] - self._anchor[1]
            if np.hypot(*dm) >= self.min_baseline_m and np.hypot(*do) >= self.min_baseline_m:
                self._yaw_offset_rad = math.atan2(dm[1], dm[0]) - math.atan2(do[1], do[0])
                self._anchor = pair
        self._fix = pair

    def on_odometry(self, odom_xy: FloatArray) -> None:
        self._odom = np.asarray(odom_xy, dtype=np.float64)

    def position(self) -> tuple[float, float] | None:
        if self._fix is None:
            return None
        map_xy, odom_at_fix = self._fix
        if self._odom is None:
            return float(map_xy[0]), float(map_xy[1])
        c, s = math.cos(self._yaw_offset_rad), math.sin(self._yaw_offset_rad)
        dx, dy = self._odom - odom_at_fix
        return float(map_xy[0] + c * dx - s * dy), float(map_xy[1] + s * dx + c * dy)
