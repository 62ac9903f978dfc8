"""The numbers behind the mission report's figures (issue 8), from `MissionData`, so
that each figure and its summary.json field come from one computation.

Angles are weighted by driving time: a truth sample stands for the time to the next
one, a plan sample for the time to its successor, as the paper's histograms give
"percentage of the traverse" (Figs. 25 and 26).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.rover import sun_panel_azimuth_rad
from sunsync.mission_data import MissionData
from sunsync.navigation.executive import LOOP_TOLERANCE_M, ExecutiveConfig, Route
from sunsync.planning.plan import Plan
from sunsync.sim.kinematic import TruthLog

FloatArray = NDArray[np.float64]
ANGLE_BINS_DEG = np.arange(-180.0, 181.0, 10.0)  # Figs. 25 and 26: 10-degree bins
WITHIN_DEG = 15.0  # section 2.7: within 15 deg of the Sun the panel gets 90 % of the energy
# Route segments searched ahead of the last one. Route.locate's default (64) lets a
# rover off the route (a U-turn at a replan's start) jump to a later leg of a route that
# doubles back near it, and at 1 Hz it is asked at many more places than the executive
# is (seen on devon-2001 with the 3 h delay); the navigator is handed one waypoint at a
# time, so the current and the next segment are enough.
LOCATE_WINDOW = 2
# a bearing to a target closer than this is the rover arriving, not steering (assumed:
# twice the kinematic follower's 0.5 m arrival distance)
BEARING_MIN_M = 1.0


@dataclass(frozen=True)
class Weighted:
    """Samples of a quantity with the driving time (s) each stands for."""

    value: FloatArray
    weight_s: FloatArray

    def percent_per_bin(self, edges: FloatArray = ANGLE_BINS_DEG) -> FloatArray:
        hist, _ = np.histogram(self.value, bins=edges, weights=self.weight_s)
        total = float(self.weight_s.sum())
        return np.asarray(100.0 * hist / total if total > 0 else hist, dtype=np.float64)

    def fraction(self, mask: NDArray[np.bool_]) -> float | None:
        total = float(self.weight_s.sum())
        return float(self.weight_s[mask].sum() / total) if total > 0 else None

    def mean(self) -> float | None:
        total = float(self.weight_s.sum())
        return float(np.sum(self.value * self.weight_s) / total) if total > 0 else None

    def quantile(self, q: float) -> float | None:
        """Weighted quantile (the value below which a share q of the time lies)."""
        if self.weight_s.sum() <= 0:
            return None
        order = np.argsort(self.value)
        cum = np.cumsum(self.weight_s[order])
        return float(self.value[order][np.searchsorted(cum, q * cum[-1])])


def truth_weights_s(truth: TruthLog) -> FloatArray:
    """Seconds each truth sample stands for: the gap to the next (the last: the median)."""
    t = truth.array("t_ns").astype(np.int64)
    gaps = np.diff(t) / 1e9
    last = float(np.median(gaps)) if gaps.size else 0.0
    return np.concatenate([gaps, [last]])


def driving_mask(truth: TruthLog) -> NDArray[np.bool_]:
    return np.asarray(truth.array("speed_mps") > 0, dtype=bool)


def sun_enu_at(lighting: LightingMaps, t_ns: NDArray[np.int64]) -> FloatArray:
    """The Sun direction at t_ns, interpolated between the lighting maps' times (5 min
    apart: the direction turns 1.25 deg between them, a chord error far below a bin)."""
    t = np.asarray(t_ns, dtype=np.float64)
    lt = lighting.t_ns.astype(np.float64)
    sun = np.stack([np.interp(t, lt, lighting.sun_enu[:, c]) for c in range(3)], axis=-1)
    return np.asarray(sun / np.linalg.norm(sun, axis=-1, keepdims=True), dtype=np.float64)


def plan_periods(data: MissionData) -> list[tuple[Plan, int, int]]:
    """(plan, from_ns, to_ns): each plan over the time it was the one followed, the
    last until the truth log ends (a mission stopped early followed no more of it)."""
    end_ns = int(data.truth.array("t_ns")[-1]) + 1
    ends = [t for t, _ in data.plans[1:]] + [end_ns]
    return [(p, t0, t1) for (t0, p), t1 in zip(data.plans, ends, strict=True)]


def plan_at(data: MissionData, t_ns: int) -> Plan:
    """The plan being followed at t_ns (before the start: the mission's plan)."""
    starts = np.array([t for t, _ in data.plans], dtype=np.int64)
    return data.plans[max(int(np.searchsorted(starts, t_ns, side="right")) - 1, 0)][1]


def executed_pointing_deg(truth: TruthLog) -> Weighted:
    """Fig. 26(b): the signed Sun-to-panel azimuth (+ Sun forward of the normal, - aft)
    over driving time, from the true heading and Sun."""
    drive = driving_mask(truth)
    angle = np.degrees(sun_panel_azimuth_rad(np.concatenate(truth.sun_enu), truth.array("yaw_rad")))
    return Weighted(angle[drive], truth_weights_s(truth)[drive])


def planned_pointing_deg(data: MissionData) -> Weighted:
    """Fig. 26(a): the same angle on the plan's driving segments, each weighted by its
    duration, over the time each plan was followed (after a replan: the new plan's)."""
    values, weights = [], []
    for plan, t0, t1 in plan_periods(data):
        a = np.clip(plan.t_ns[:-1], t0, t1)
        b = np.clip(plan.t_ns[1:], t0, t1)
        seg = (plan.speed_mps[:-1] > 0) & (b > a)
        mid = (a[seg] + b[seg]) // 2
        sun = sun_enu_at(data.lighting, mid)
        values.append(np.degrees(sun_panel_azimuth_rad(sun, plan.yaw_rad[:-1][seg])))
        weights.append((b[seg] - a[seg]) / 1e9)
    return Weighted(np.concatenate(values), np.concatenate(weights))


@njit(cache=True)
def _route_targets(
    nodes_xy: FloatArray,
    pos_xy: FloatArray,
    window: int,
    tolerance_m: float,
    arrive_m: float,
) -> NDArray[np.int64]:
    """The executive's target node for each position in turn: the node after the one
    reached, with progress only forward along the route, as MissionExecutive.update
    with Route.locate over `window` segments (the earliest segment within
    `tolerance_m` of the nearest)."""
    n_nodes = nodes_xy.shape[0]
    out = np.empty(pos_xy.shape[0], dtype=np.int64)
    node = 0
    for k in range(pos_xy.shape[0]):
        px, py = pos_xy[k, 0], pos_xy[k, 1]
        m0 = min(node, n_nodes - 1)
        m1 = min(m0 + window, n_nodes - 1)
        m = m0
        if m1 > m0:
            dist = np.empty(m1 - m0)
            for s in range(m0, m1):
                ax, ay = nodes_xy[s, 0], nodes_xy[s, 1]
                dx, dy = nodes_xy[s + 1, 0] - ax, nodes_xy[s + 1, 1] - ay
                f = ((px - ax) * dx + (py - ay) * dy) / max(dx * dx + dy * dy, 1e-12)
                f = min(max(f, 0.0), 1.0)
                dist[s - m0] = np.hypot(ax + f * dx - px, ay + f * dy - py)
            best = dist.min()
            for s in range(m1 - m0):
                if dist[s] <= best + tolerance_m:
                    m = m0 + s
                    break
        ahead = min(m + 1, n_nodes - 1)
        if ahead > m and np.hypot(nodes_xy[ahead, 0] - px, nodes_xy[ahead, 1] - py) < arrive_m:
            m = ahead
        node = max(node, m)
        out[k] = min(node + 1, n_nodes - 1)
    return out


def heading_errors_deg(data: MissionData) -> Weighted:
    """Fig. 25: heading minus the bearing to the current target, signed, over driving
    time. At physics fidelity the target is the goal of the leg the navigator was
    driving (`leg_targets`: past a node it came near, the node after it); otherwise
    the executive's (the next node of the plan being followed), placed from the true
    position as the executive would with a perfect pose."""
    t = data.truth.array("t_ns").astype(np.int64)
    xy = np.concatenate(data.truth.xyz_m)[:, :2]
    yaw = data.truth.array("yaw_rad")
    if data.leg_targets is not None:
        target = _leg_targets_at(data.leg_targets, t)
    else:
        target = _executive_targets_at(data, t, xy)
    d = target - xy
    with np.errstate(invalid="ignore"):  # NaN: no target yet
        ok = driving_mask(data.truth) & (np.hypot(d[:, 0], d[:, 1]) > BEARING_MIN_M)
    err = np.angle(np.exp(1j * (yaw - np.arctan2(d[:, 1], d[:, 0]))))
    return Weighted(np.degrees(err[ok]), truth_weights_s(data.truth)[ok])


def _leg_targets_at(
    targets: tuple[tuple[int, tuple[float, float]], ...], t: NDArray[np.int64]
) -> FloatArray:
    """(N, 2): the goal of the leg in force at each stamp; NaN before the first leg."""
    out = np.full((t.size, 2), np.nan)
    if not targets:
        return out
    t_from = np.array([t0 for t0, _ in targets], dtype=np.int64)
    goal = np.array([g for _, g in targets], dtype=np.float64).reshape(-1, 2)
    k = np.searchsorted(t_from, t, side="right") - 1
    out[k >= 0] = goal[k[k >= 0]]
    return out


def _executive_targets_at(data: MissionData, t: NDArray[np.int64], xy: FloatArray) -> FloatArray:
    """(N, 2): the executive's target node at each true position, plan by plan; NaN
    outside every plan's period."""
    out = np.full((t.size, 2), np.nan)
    arrive_m = ExecutiveConfig().arrive_m
    for plan, t0, t1 in plan_periods(data):
        sel = np.flatnonzero((t >= t0) & (t < t1))
        if sel.size == 0:
            continue
        nodes = np.ascontiguousarray(Route.of(plan).xy_m, dtype=np.float64)
        pos = np.ascontiguousarray(xy[sel], dtype=np.float64)
        out[sel] = nodes[_route_targets(nodes, pos, LOCATE_WINDOW, LOOP_TOLERANCE_M, arrive_m)]
    return out


def localization_errors_m(data: MissionData) -> tuple[NDArray[np.int64], FloatArray]:
    """|fused - true| position (3-D, `map`) at each keyframe within the truth log: the
    truth interpolated linearly to the keyframe's stamp (the log is 1 Hz; keyframes
    follow the sensors, at 1.5 Hz navigation cycles at physics fidelity)."""
    t = data.truth.array("t_ns").astype(np.int64)
    ft = np.asarray(data.fused.t_ns, dtype=np.int64)
    inside = (ft >= t[0]) & (ft <= t[-1])
    xyz = np.concatenate(data.truth.xyz_m)
    rel = (ft[inside] - t[0]).astype(np.float64)
    grid = (t - t[0]).astype(np.float64)
    truth_at = np.column_stack([np.interp(rel, grid, xyz[:, c]) for c in range(3)])
    err = np.linalg.norm(np.asarray(data.fused.position_m)[inside] - truth_at, axis=1)
    return ft[inside], np.asarray(err, dtype=np.float64)


def goal_reached_ns(data: MissionData) -> NDArray[np.int64]:
    """When the true path first came within reach of each goal, in order (-1: never).
    Reach is the executive's arrival distance beyond the farthest the plan's own goal
    samples lie from their goals (the planner's cell centres)."""
    goals = np.asarray(data.scenario.mission.goals_xy_m, dtype=np.float64)
    plan = data.plan
    offset = np.hypot(*(plan.xy_m[plan.goal_sample] - goals).T).max()
    reach_m = offset + ExecutiveConfig().arrive_m
    t = data.truth.array("t_ns").astype(np.int64)
    xy = np.concatenate(data.truth.xyz_m)[:, :2]
    out = np.full(len(goals), -1, dtype=np.int64)
    k = 0
    for g, goal in enumerate(goals):  # a handful of goals: one vector search each
        near = np.flatnonzero(np.hypot(*(xy[k:] - goal).T) <= reach_m)
        if near.size == 0:
            break
        k += int(near[0])
        out[g] = t[k]
    return out


def distance_m(xy_m: FloatArray) -> FloatArray:
    """Cumulative horizontal distance along a path."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy_m[:, :2], axis=0).T))])


def plan_means_w(plan: Plan) -> tuple[float, float]:
    """The plan's predicted time-mean panel output and load."""
    dt = np.diff(plan.t_ns) / 1e9
    total = max(float(dt.sum()), 1e-9)
    return float(plan.solar_w[:-1] @ dt / total), float(plan.load_w[:-1] @ dt / total)


def _r(x: float | None, nd: int) -> float | None:
    return None if x is None else round(x, nd)


def angle_summary(w: Weighted) -> dict[str, Any]:
    """Mean signed, mean |.|, share within 15 deg, and the 10-degree histogram."""
    absw = Weighted(np.abs(w.value), w.weight_s)
    return {
        "mean_deg": _r(w.mean(), 2),
        "mean_abs_deg": _r(absw.mean(), 2),
        "median_abs_deg": _r(absw.quantile(0.5), 2),
        "p95_abs_deg": _r(absw.quantile(0.95), 2),
        "within_15deg_fraction": _r(w.fraction(np.abs(w.value) <= WITHIN_DEG), 4),
        "driving_s": round(float(w.weight_s.sum()), 1),
        "histogram": {
            "edges_deg": ANGLE_BINS_DEG.tolist(),
            "percent": [round(float(p), 3) for p in w.percent_per_bin()],
        },
    }


def figures_summary(data: MissionData) -> dict[str, Any]:
    """summary.json's report fields (README: the `mission run` summary table)."""
    _, loc_err = localization_errors_m(data)
    reached = goal_reached_ns(data)
    return {
        "pointing": {
            "planned": angle_summary(planned_pointing_deg(data)),
            "executed": angle_summary(executed_pointing_deg(data.truth)),
        },
        "heading_error": angle_summary(heading_errors_deg(data)),
        "localization_error_m": {
            "median": round(float(np.median(loc_err)), 4) if loc_err.size else None,
            "p95": round(float(np.percentile(loc_err, 95)), 4) if loc_err.size else None,
            "max": round(float(loc_err.max()), 4) if loc_err.size else None,
        },
        "goals_reached": int(np.count_nonzero(reached >= 0)),
        "goals_total": len(reached),
    }
