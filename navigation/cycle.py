"""One navigation cycle (paper Table 3, steps 1-9), at 1.5 Hz of mission time:

1. the robot's pose from the state estimator (an argument);
2-3. range data turned into the traversability map (perception's cost and
     certainty arrays: an argument); its changed cells go to D* as a batch;
4. the pose advanced along the current command by the cycle's own latency;
5. the cost of each steering arc swept over the map (`arcs`);
6. D*'s cost-to-goal from each arc's end;
7. the arc of least total, among the arcs that leave a way on: an arc whose
   continuation on the same curvature for `lookahead_m` is also free (assumed rule:
   D*'s cost-to-goal is a point's and ignores heading, so without it the rover took
   short arcs that ended facing a wall it could not turn away from on its 2.5 m
   minimum radius). Only when no arc leaves a way on does any free arc count.
   A change of curvature from the command being executed costs `switch_cost` per
   1/m (assumed hysteresis: with an obstacle straight ahead the two ways round cost
   about the same, and without it the choice flipped each cycle, so that the rover
   weaved into the obstacle);
8. its radius, speed and duration to the controller, as a `CmdArc` (v, v / R);
9. repeat: the caller calls again.

Stereo itself is outside the cycle (the map arrives ready), so `compute_s` is the
cycle's own work, as issue 7 asks.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.records import CmdArc
from sunsync.navigation.arcs import ArcSet, Footprint, LocalMap, arc_costs, arc_poses, total_costs
from sunsync.navigation.dstar import DStarLite

FloatArray = NDArray[np.float64]
CYCLE_HZ = 1.5  # section 2.9.1
LOOKAHEAD_M = 2.5  # an arc's continuation that must be free: one minimum radius (assumed)
SWITCH_COST = 2.0  # cost x m per 1/m of curvature change: 1.6 m of free terrain for +-2.5 m


@dataclass(frozen=True)
class Pose2D:
    t_ns: int
    x_m: float
    y_m: float
    yaw_rad: float


@dataclass(frozen=True)
class CycleResult:
    command: CmdArc  # speed 0 when every arc is blocked
    arc_index: int  # -1 when blocked
    totals: FloatArray  # (n_arcs,) arc + cost-to-goal
    arc_cost: FloatArray
    cost_to_goal: FloatArray
    predicted_pose: Pose2D  # step 4
    duration_s: float  # how long the command holds: one cycle
    compute_s: float


def sync_dstar(dstar: DStarLite, local: LocalMap) -> int:
    """Steps 2-3 into D*: the map's effective costs replace D*'s where they differ
    (one batch); returns how many cells changed."""
    eff = local.effective_cost()
    changed = np.flatnonzero(eff.ravel() != dstar.costs.ravel())
    if changed.size == 0:
        return 0
    rows, cols = np.divmod(changed, eff.shape[1])
    return dstar.update_cells(rows, cols, eff.ravel()[changed])


def navigation_cycle(
    pose: Pose2D,
    local: LocalMap,
    dstar: DStarLite,
    arcs: ArcSet,
    footprint: Footprint,
    speed_mps: float,
    current: CmdArc | None = None,
    latency_s: float | None = None,
    lookahead_m: float = LOOKAHEAD_M,
    switch_cost: float = SWITCH_COST,
) -> CycleResult:
    """Table 3 once. `dstar` plans on the same grid as `local` toward the goal; it is
    updated in place (map changes, moving start). `current` is the command being
    executed, along which the pose is advanced by `latency_s` (default: this cycle's
    measured compute time)."""
    t0 = time.perf_counter()
    sync_dstar(dstar, local)
    lat = latency_s
    if lat is None:
        lat = time.perf_counter() - t0
    x, y, yaw = pose.x_m, pose.y_m, pose.yaw_rad
    if current is not None and current.speed_mps > 0 and lat > 0:
        one = ArcSet(
            np.array([current.yaw_rate_radps / current.speed_mps]),
            np.array([current.speed_mps * lat]),
        )
        x, y, yaw = (float(v) for v in arc_poses(x, y, yaw, one, 1)[0, -1])
    predicted = Pose2D(pose.t_ns + round(lat * 1e9), x, y, yaw)
    r, c, _ = local.cells(np.array([x, y]))
    dstar.move_start((int(r), int(c)))
    cost, ends = arc_costs(local, x, y, yaw, arcs, footprint)
    er, ec, inside = local.cells(ends[:, :2])
    to_goal = np.full(len(arcs), np.inf)
    ok = inside & np.isfinite(cost)
    if np.any(ok):
        to_goal[ok] = dstar.costs_to_goal(er[ok], ec[ok])
    totals = total_costs(cost, to_goal)
    if current is not None and current.speed_mps > 0:
        totals = totals + switch_cost * np.abs(
            arcs.curvature_1pm - current.yaw_rate_radps / current.speed_mps
        )
    choice = totals
    if lookahead_m > 0:
        longer = ArcSet(arcs.curvature_1pm, arcs.length_m + lookahead_m)
        way_on = np.isfinite(arc_costs(local, x, y, yaw, longer, footprint)[0])
        if np.any(way_on & np.isfinite(totals)):
            choice = np.where(way_on, totals, np.inf)
    best = int(np.argmin(choice))
    duration_s = 1.0 / CYCLE_HZ
    if not np.isfinite(totals[best]):
        cmd = CmdArc(predicted.t_ns, "base_link", 0.0, 0.0)
        best = -1
    else:
        k = float(arcs.curvature_1pm[best])
        cmd = CmdArc(predicted.t_ns, "base_link", speed_mps, speed_mps * k)
    return CycleResult(
        cmd, best, totals, cost, to_goal, predicted, duration_s, time.perf_counter() - t0
    )


def reverse_for_way_on(
    local: LocalMap,
    pose: Pose2D,
    arcs: ArcSet,
    footprint: Footprint,
    max_m: float,
    step_m: float = 0.5,
    lookahead_m: float = LOOKAHEAD_M,
) -> float | None:
    """The shortest straight reverse, in steps of `step_m` up to `max_m`, after which
    some arc leaves a way on (its continuation for `lookahead_m` free, as in
    `navigation_cycle`), or None. The reverse itself must be free under the footprint.
    A rover boxed in by walls it met head-on backs out just far enough to turn."""
    n = math.floor(max_m / step_m + 1e-9)
    back_yaw = pose.yaw_rad + math.pi
    longer = ArcSet(arcs.curvature_1pm, arcs.length_m + lookahead_m)
    for i in range(1, n + 1):  # a handful of candidate stops, each a vectorised sweep
        reverse = ArcSet(np.zeros(1), np.array([i * step_m]))
        cost, end = arc_costs(local, pose.x_m, pose.y_m, back_yaw, reverse, footprint)
        if not np.isfinite(cost[0]):
            return None
        x, y = float(end[0, 0]), float(end[0, 1])
        if np.any(np.isfinite(arc_costs(local, x, y, pose.yaw_rad, longer, footprint)[0])):
            return i * step_m
    return None
