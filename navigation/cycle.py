"""One navigation cycle (paper Table 3, steps 1-9), at 1.5 Hz of mission time:

1. the robot's pose from the state estimator (an argument);
2-3. range data turned into the traversability map (perception's cost and
     certainty arrays: an argument); its changed cells go to D* as a batch;
4. the pose advanced along the current command by the cycle's own latency;
5. the cost of each steering arc swept over the map (`arcs`);
6. D*'s cost-to-goal from each arc's end;
7. the arc of least total, looking one arc further: from each arc's end the
   continuations (straight and `CONTINUATION_RADII_M` each way, `lookahead_m` long)
   are swept too, and an arc is scored by its own cost plus its best continuation's
   cost and D* cost-to-goal. An arc with no free continuation does not "leave a way
   on" and counts only when no arc does (then by its own end's cost-to-goal).
   Assumed rule: D*'s cost-to-goal is a point's and ignores heading, so with the
   cost-to-goal of the arc's end alone the rover took short arcs that ended facing a
   wall it could not turn away from on its 2.5 m minimum radius, and circled. One
   more arc prices the turn that the end heading still needs.
   A change of side (left to right or back) from the command being executed costs
   `switch_cost` per 1/m of curvature change (assumed hysteresis: with an obstacle
   straight ahead the two ways round cost about the same, and without it the choice
   flipped each cycle, so that the rover weaved into the obstacle). Changes on one
   side, or to or from straight, are free: charged too, they held a slight curve
   until the heading was ~13 deg off before straightening paid, and the rover
   weaved on open ground;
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
from sunsync.navigation.arcs import (
    ArcSet,
    Footprint,
    LocalMap,
    arc_costs_from,
    arc_poses,
    total_costs,
)
from sunsync.navigation.dstar import DStarLite

FloatArray = NDArray[np.float64]
CYCLE_HZ = 1.5  # section 2.9.1
LOOKAHEAD_M = 2.5  # an arc's continuation that must be free: one minimum radius (assumed)
CONTINUATION_RADII_M = (2.5, 5.0, 10.0, 20.0)  # and straight (assumed: a coarse fan)
SWITCH_COST = 2.0  # cost x m per 1/m of curvature change: 1.6 m of free terrain for +-2.5 m
# reverse arcs, and straight (assumed: the tightest arc, which turns the heading most
# per metre backed, and a gentler one)
REVERSE_RADII_M = (2.5, 5.0)


@dataclass(frozen=True)
class Pose2D:
    t_ns: int
    x_m: float
    y_m: float
    yaw_rad: float


@dataclass(frozen=True)
class Reverse:
    """Back up `length_m` along curvature `curvature_1pm` (base_link's path, + left;
    commanded as speed -v and yaw rate -v x curvature)."""

    curvature_1pm: float
    length_m: float


@dataclass(frozen=True)
class CycleResult:
    command: CmdArc  # speed 0 when every arc is blocked
    arc_index: int  # -1 when blocked
    totals: FloatArray  # (n_arcs,) arc + cost-to-goal (+ switch cost)
    arc_cost: FloatArray
    cost_to_goal: FloatArray
    via_way_on: FloatArray  # arc + best continuation + its cost-to-goal (+ switch); inf: none
    predicted_pose: Pose2D  # step 4
    duration_s: float  # how long the command holds: one cycle
    compute_s: float


def sync_dstar(dstar: DStarLite, local: LocalMap, effective: FloatArray | None = None) -> int:
    """Steps 2-3 into D*: the map's effective costs (`effective`, when the caller has
    them) replace D*'s where they differ (one batch); returns how many cells changed."""
    eff = local.effective_cost() if effective is None else effective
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
    eff = local.effective_cost()
    sync_dstar(dstar, local, eff)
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
    cost, to_goal, via = (
        a[0]
        for a in arc_scores(
            local, eff, dstar, np.array([[x, y, yaw]]), arcs, footprint, lookahead_m
        )
    )
    switch = np.zeros(len(arcs))
    if current is not None and current.speed_mps > 0:
        k_now = current.yaw_rate_radps / current.speed_mps
        opposite = arcs.curvature_1pm * k_now < 0.0
        switch = np.where(opposite, switch_cost * np.abs(arcs.curvature_1pm - k_now), 0.0)
    totals = total_costs(cost, to_goal) + switch
    via = via + switch
    choice = via if np.any(np.isfinite(via)) else totals
    best = int(np.argmin(choice))
    duration_s = 1.0 / CYCLE_HZ
    if not np.isfinite(choice[best]):
        cmd = CmdArc(predicted.t_ns, "base_link", 0.0, 0.0)
        best = -1
    else:
        k = float(arcs.curvature_1pm[best])
        cmd = CmdArc(predicted.t_ns, "base_link", speed_mps, speed_mps * k)
    return CycleResult(
        cmd, best, totals, cost, to_goal, via, predicted, duration_s, time.perf_counter() - t0
    )


def continuations(lookahead_m: float) -> ArcSet:
    """The fan swept from each arc's end: straight and each continuation radius."""
    return ArcSet.default(CONTINUATION_RADII_M, (lookahead_m,))


def _costs_to_goal(
    local: LocalMap, dstar: DStarLite, ends: FloatArray, cost: FloatArray
) -> FloatArray:
    """D*'s cost-to-goal at each end pose (..., 3) whose arc is free and on the map,
    interpolated between cell centres (`interpolated_cost_to_goal`)."""
    _, _, inside = local.cells(ends[..., :2])
    out = np.full(cost.shape, np.inf)
    ok = inside & np.isfinite(cost)
    if np.any(ok):
        out[ok] = cost_to_goal_at(local, dstar, ends[ok][:, :2])
    return out


def cost_to_goal_at(local: LocalMap, dstar: DStarLite, xy_m: FloatArray) -> FloatArray:
    """D*'s cost-to-goal at points (N, 2) as the arcs' ends are priced: interpolated
    between cell centres, with open ground's cost made Euclidean (`_metrication`)."""
    return interpolated_cost_to_goal(local, dstar, xy_m) + _metrication(local, dstar, xy_m)


def _metrication(local: LocalMap, dstar: DStarLite, xy_m: FloatArray) -> FloatArray:
    """c_min x (straight-line - octile distance) from points to the goal cell's centre:
    added to D*'s 8-connected cost-to-goal it makes open ground's cost Euclidean.
    Assumed rule: the octile cost of open ground prices a metre off the goal's row,
    column or diagonal at sqrt(2) - 1 metres, so arcs heading up to atan(0.41) = 22 deg
    toward those lines scored best and the rover steered off the bearing to the goal
    (9.6 deg mean heading error on obstacle-free courses)."""
    gr, gc = dstar.goal
    d = np.abs(
        xy_m - (np.array([gc + 0.5, gr + 0.5]) * local.cell_m + np.asarray(local.origin_xy_m))
    )
    lo, hi = d.min(axis=1), d.max(axis=1)
    octile = hi + (math.sqrt(2.0) - 1.0) * lo
    return np.asarray(dstar.c_min * (np.hypot(d[:, 0], d[:, 1]) - octile), dtype=np.float64)


def interpolated_cost_to_goal(local: LocalMap, dstar: DStarLite, xy_m: FloatArray) -> FloatArray:
    """D*'s cost-to-goal at points (N, 2), bilinear between the four nearest cell
    centres; a neighbour that cannot reach the goal (inf) drops out and the others'
    weights are renormalised. Assumed rule: a cell's value taken at whatever point of
    the cell an arc ends quantises it by up to a cell (0.25 m of cost), more than
    near-straight 1.5 m arcs differ by, so their choice was quantisation noise and the
    rover weaved."""
    rows, cols = local.cost.shape
    u = (xy_m[:, 0] - local.origin_xy_m[0]) / local.cell_m - 0.5
    v = (xy_m[:, 1] - local.origin_xy_m[1]) / local.cell_m - 0.5
    c0, r0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = u - c0, v - r0
    r = np.clip(np.stack([r0, r0, r0 + 1, r0 + 1], axis=1), 0, rows - 1)
    c = np.clip(np.stack([c0, c0 + 1, c0, c0 + 1], axis=1), 0, cols - 1)
    w = np.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], axis=1)
    g = dstar.costs_to_goal(r.ravel(), c.ravel()).reshape(r.shape)
    finite = np.isfinite(g)
    w = np.where(finite, w, 0.0)
    total = w.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (w * np.where(finite, g, 0.0)).sum(axis=1) / total
    return np.where(total > 0, out, np.inf)


def _best_continuation(
    local: LocalMap,
    eff: FloatArray,
    dstar: DStarLite,
    ends: FloatArray,
    to_goal: FloatArray,
    footprint: Footprint,
    lookahead_m: float,
) -> FloatArray:
    """Per arc: the least continuation cost plus cost-to-goal from the continuation's
    end; inf for an arc that is blocked, ends off the map (`to_goal` inf) or leaves no
    way on."""
    fan = continuations(lookahead_m)
    free = np.isfinite(to_goal)
    out = np.full(to_goal.shape, np.inf)
    if not np.any(free):
        return out
    c2, ends2 = arc_costs_from(local, ends[free], fan, footprint, effective=eff)
    ahead = c2 + _costs_to_goal(local, dstar, ends2, c2)
    out[free] = ahead.min(axis=1)
    return out


def best_reverse(
    local: LocalMap,
    dstar: DStarLite,
    pose: Pose2D,
    arcs: ArcSet,
    footprint: Footprint,
    max_m: float,
    step_m: float = 0.5,
    lookahead_m: float = LOOKAHEAD_M,
    radii_m: tuple[float, ...] = REVERSE_RADII_M,
) -> Reverse | None:
    """The reverse to make when every arc is blocked: straight back or along an arc of
    `radii_m` either way, `step_m` to `max_m` long and free under the footprint, after
    which the best forward arc scores least as `navigation_cycle` scores it (its own
    cost, its best continuation's and that one's D* cost-to-goal), with the reverse's
    own swept cost added. None when no reverse leaves a way on.

    A rover that met a wall head-on in a pocket narrower than its turning circle gets
    out by a three-point turn: reversing on an arc turns its heading, and the forward
    arc after turns it on. A straight reverse alone cannot turn it, and from the
    shortest one that freed some arc the rover drove back into the pocket and rocked
    there (20 % course 3, `sunsync nav course`)."""
    n = math.floor(max_m / step_m + 1e-9)
    if n < 1:
        return None
    candidates = ArcSet.default(radii_m, tuple(step_m * np.arange(1, n + 1)))
    kk, ll = candidates.curvature_1pm, candidates.length_m
    eff = local.effective_cost()
    # backing along curvature k is driving forward from the opposite heading along -k
    back = np.array([[pose.x_m, pose.y_m, pose.yaw_rad + math.pi]])
    cost, ends = arc_costs_from(local, back, ArcSet(-kk, ll), footprint, effective=eff)
    cost, ends = cost[0], ends[0]
    free = np.flatnonzero(np.isfinite(cost))
    if free.size == 0:
        return None
    stops = ends[free] - np.array([0.0, 0.0, math.pi])
    _, _, via = arc_scores(local, eff, dstar, stops, arcs, footprint, lookahead_m)
    score = cost[free] + via.min(axis=1)
    best = int(np.argmin(score))
    if not np.isfinite(score[best]):
        return None
    return Reverse(float(kk[free[best]]), float(ll[free[best]]))


def arc_scores(
    local: LocalMap,
    eff: FloatArray,
    dstar: DStarLite,
    poses: FloatArray,
    arcs: ArcSet,
    footprint: Footprint,
    lookahead_m: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per pose (N, 3) and arc: the arc's swept cost, D*'s cost-to-goal from its end,
    and the arc's cost plus its best continuation's cost and cost-to-goal (`via`; inf
    where it leaves no way on, and everywhere when `lookahead_m` is 0), each (N, n_arcs)."""
    cost, ends = arc_costs_from(local, poses, arcs, footprint, effective=eff)
    to_goal = _costs_to_goal(local, dstar, ends, cost)
    via = np.full(cost.shape, np.inf)
    if lookahead_m > 0:
        via = cost + _best_continuation(local, eff, dstar, ends, to_goal, footprint, lookahead_m)
    return cost, to_goal, via


def rear_clear(local: LocalMap, pose: Pose2D, footprint: Footprint, length_m: float) -> bool:
    """Whether a straight reverse of `length_m` keeps the footprint's rear edge on
    passable cells: the cells the reverse enters. Those under the rover now are not
    read again, so that a rover stopped with its nose in a freshly grown wall (a laser
    return ahead) can still back out of it."""
    rear = Footprint(0.0, footprint.width_m, footprint.length_m / 2 - footprint.center_x_m)
    back = ArcSet(np.zeros(1), np.array([length_m]))
    cost, _ = arc_costs_from(
        local, np.array([[pose.x_m, pose.y_m, pose.yaw_rad + math.pi]]), back, rear
    )
    return bool(np.isfinite(cost[0, 0]))
