"""A multi-point turn out of a pocket: a search over (x, y, heading) with forward and
reverse arcs, for when the navigation cycle's one-arc look-ahead keeps failing.

D*'s cost-to-goal is a point's and ignores heading. A rover that has driven into a
wedge between walls narrower than its 2.5 m turning circle finds every forward arc
blocked; one reverse (`navigation.cycle.best_reverse`) frees an arc, and that arc,
the only free one, leads back into the wedge. The rover rocked there until its
watchdog ended the drive (20 % courses 1 and 4, `sunsync nav course`). Getting out
takes several reverse and forward arcs in a row that no single cycle's scoring
prices: a heading-aware search does (a Hybrid A*-style lattice, Dolgov et al. 2008,
searched breadth-first here since its primitives are few and short).

The search expands every pose of its frontier by each primitive at once: forward or
reverse, straight or turning at `MANEUVER_RADII_M`, `step_m` long. A pose is kept
when it is the cheapest so far in its (cell, heading bin, direction) bin and that bin
has not been expanded yet, and the search stops after `max_segments` rounds or when
no bin improves. The cost of a way
is its swept cost (as `navigation.arcs` sweeps an arc: metres x cell cost, so walls'
clearance costs count), reverse arcs weighted by `reverse_weight`, plus
`switch_cost` per change of direction (a stop and a start). It ends at a pose from
which the navigation cycle would drive on toward the goal: among the poses whose
heading is within `aligned_rad` of the direction D* descends from their cell and
whose straight `lookahead_m` is free, the `candidates` cheapest (way plus D*
cost-to-goal) are scored as the cycle scores its arcs (`navigation.cycle.arc_scores`:
arc, best continuation, D* cost-to-goal), and a pose counts when its best arc leaves
a way on and ends nearer the goal by D*; the least of the way's cost plus that
score wins. Ending where D*'s cost-to-goal alone is least, the rover faced down D*'s
way with no arc that followed it, and the cycle sent it back into the pocket, the one
place its arcs could reach (20 % course 1). Only seen ground counts as free for the
turn itself (unseen cells are walls here): the rover backs blind, its laser looks
forward only. Off the map, as on the cycle's arcs, the body may overhang, but
base_link stays on it (a rover stopped at the grid's edge, facing out, has its rear
off the map: 20 % course 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.navigation.arcs import MIN_RADIUS_M, ArcSet, Footprint, LocalMap, arc_costs_from
from sunsync.navigation.cycle import LOOKAHEAD_M, arc_scores, cost_to_goal_at
from sunsync.navigation.dstar import DStarLite

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MANEUVER_RADII_M = (MIN_RADIUS_M, 5.0)  # and straight (assumed: tightest and a gentler)
HEADING_BINS = 16  # 22.5 deg, about what a 1 m arc at 2.5 m turns (0.4 rad)


@dataclass(frozen=True)
class Segment:
    """Drive `length_m` along curvature `curvature_1pm` (base_link's path, + left),
    forward or in reverse."""

    curvature_1pm: float
    length_m: float
    reverse: bool


@dataclass(frozen=True)
class Maneuver:
    """A turn's segments, and the pose they end at when driven exactly."""

    segments: list[Segment]
    end_xy_yaw: tuple[float, float, float]


@dataclass(frozen=True)
class ManeuverParams:
    step_m: float = 1.0  # each primitive's length (assumed)
    max_segments: int = 24  # rounds of the search: 24 m of manoeuvring at most (assumed)
    window_m: float = 8.0  # how far from the start pose it may go (assumed)
    reverse_weight: float = 1.5  # a metre backed costs this many driven (assumed)
    switch_cost: float = 2.0  # per change of direction, cost x m (assumed: a stop and start)
    # per 1/m of curvature change, cost x m (as `cycle.SWITCH_COST`): the passive axle
    # swings only as the rover drives, over metres, so a turn of many short different
    # arcs was not driven as planned (1.4 m and 0.27 rad off after 8 m, 20 % course 4)
    steer_cost: float = 2.0
    aligned_rad: float = math.radians(90.0)  # heading within this of D*'s descent (assumed)
    lookahead_m: float = LOOKAHEAD_M  # free straight ahead at the end: one minimum radius
    candidates: int = 256  # ends scored as the cycle scores them, the cheapest first (assumed)
    # the end must lead on from headings this far either side too: the turn is driven
    # open loop, and course 4's ended 0.27 rad off its plan (assumed)
    heading_margin_rad: float = 0.2


def plan_maneuver(
    local: LocalMap,
    seen: NDArray[np.bool_],
    dstar: DStarLite,
    pose_xy_yaw: tuple[float, float, float],
    arcs: ArcSet,
    footprint: Footprint,
    params: ManeuverParams | None = None,
) -> Maneuver | None:
    """The cheapest multi-point turn from the pose to one facing down D*'s way with
    free ground ahead (module docstring), as segments merged where the same
    primitive repeats; None when no such pose is reachable over seen, passable ground.
    `seen` is the cells' certainty > 0, on `local`'s grid; `dstar` plans on that grid."""
    p = ManeuverParams() if params is None else params
    eff = local.effective_cost()  # as the cycle will see it
    cost = np.where(seen, eff, np.inf)  # seen ground only
    grid = LocalMap(cost, np.ones(cost.shape), local.origin_xy_m, local.cell_m, local.c_min)
    k = np.concatenate(
        [[0.0], 1.0 / np.asarray(MANEUVER_RADII_M), -1.0 / np.asarray(MANEUVER_RADII_M)]
    )
    prims = ArcSet(k, np.full(k.size, p.step_m))
    backs = ArcSet(-k, np.full(k.size, p.step_m))  # reversing along k: forward from yaw + pi
    x0, y0, yaw0 = pose_xy_yaw
    half = round(p.window_m / local.cell_m)
    side = 2 * half + 1
    c0 = math.floor((x0 - local.origin_xy_m[0]) / local.cell_m) - half
    r0 = math.floor((y0 - local.origin_xy_m[1]) / local.cell_m) - half
    n_bins = side * side * HEADING_BINS * 2
    best = np.full(n_bins, np.inf)
    pose = np.zeros((n_bins, 3))
    parent = np.full(n_bins, -1, dtype=np.int64)
    prim = np.full(n_bins, -1, dtype=np.int64)  # index into prims, + k.size when reverse
    # a bin once expanded keeps its pose: its children were swept from it, so the way
    # replayed from the start is the way checked (re-improved, it was not)
    expanded = np.zeros(n_bins, dtype=np.bool_)

    def bins(xyz: FloatArray, rev: NDArray[np.bool_]) -> tuple[IntArray, NDArray[np.bool_]]:
        c = np.floor((xyz[:, 0] - local.origin_xy_m[0]) / local.cell_m).astype(np.int64) - c0
        r = np.floor((xyz[:, 1] - local.origin_xy_m[1]) / local.cell_m).astype(np.int64) - r0
        h = np.floor(np.mod(xyz[:, 2], 2 * math.pi) / (2 * math.pi) * HEADING_BINS)
        h = np.minimum(h.astype(np.int64), HEADING_BINS - 1)
        inside = (r >= 0) & (r < side) & (c >= 0) & (c < side)
        # base_link stays on the map (the body may overhang it, as on the cycle's arcs)
        _, _, on_map = local.cells(xyz[:, :2])
        return ((r * side + c) * HEADING_BINS + h) * 2 + rev, inside & on_map

    start_bin, _ = bins(np.array([[x0, y0, yaw0]]), np.array([False]))
    # the start counts as arrived forward: a first reverse costs a switch, as from a stop
    best[start_bin] = 0.0
    pose[start_bin] = (x0, y0, yaw0)
    frontier = start_bin
    n_k = k.size
    for _ in range(p.max_segments):
        if frontier.size == 0:
            break
        expanded[frontier] = True
        here = pose[frontier]
        was_rev = (frontier % 2).astype(np.bool_)
        fwd_cost, fwd_end = arc_costs_from(grid, here, prims, footprint, effective=cost)
        flipped = here + np.array([0.0, 0.0, math.pi])
        back_cost, back_end = arc_costs_from(grid, flipped, backs, footprint, effective=cost)
        back_end = back_end - np.array([0.0, 0.0, math.pi])
        g = best[frontier][:, None]
        # the curvature the axle is at: the arriving primitive's (straight at the start)
        k_was = np.where(prim[frontier] >= 0, k[prim[frontier] % n_k], 0.0)[:, None]
        steer = p.steer_cost * np.abs(k[None, :] - k_was)
        step = np.concatenate(
            [
                fwd_cost + steer + np.where(was_rev, p.switch_cost, 0.0)[:, None],
                p.reverse_weight * back_cost
                + steer
                + np.where(was_rev, 0.0, p.switch_cost)[:, None],
            ],
            axis=1,
        )
        total = (g + step).ravel()
        ends = np.concatenate([fwd_end, back_end], axis=1).reshape(-1, 3)
        rev = np.repeat(np.arange(2 * n_k)[None, :] >= n_k, frontier.size, axis=0).ravel()
        b, inside = bins(ends, rev)
        ok = inside & np.isfinite(total)
        b, total, ends = b[ok], total[ok], ends[ok]
        src = np.repeat(frontier, 2 * n_k)[ok]
        which = np.tile(np.arange(2 * n_k), frontier.size)[ok]
        # the cheapest arrival per bin, and only where it beats the bin's best so far
        order = np.lexsort((total, b))
        first = np.ones(order.size, dtype=np.bool_)
        first[1:] = b[order][1:] != b[order][:-1]
        keep = order[first]
        keep = keep[(total[keep] < best[b[keep]]) & ~expanded[b[keep]]]
        best[b[keep]] = total[keep]
        pose[b[keep]] = ends[keep]
        parent[b[keep]] = src[keep]
        prim[b[keep]] = which[keep]
        frontier = b[keep]
    reached = np.flatnonzero(np.isfinite(best) & (parent >= 0))
    if reached.size == 0:
        return None
    ends = _candidate_ends(local, eff, dstar, pose[reached], footprint, p)
    ok = np.isfinite(ends)
    if not np.any(ok):
        return None
    reached, ends = reached[ok], ends[ok]
    order = np.argsort(best[reached] + ends, kind="stable")[: p.candidates]
    reached = reached[order]
    here = cost_to_goal_at(local, dstar, pose[reached][:, :2])
    score = best[reached].copy()
    rows = np.arange(len(reached))
    for turn in (0.0, -p.heading_margin_rad, p.heading_margin_rad):
        poses = pose[reached] + np.array([0.0, 0.0, turn])
        _, to_goal, via = arc_scores(local, eff, dstar, poses, arcs, footprint, p.lookahead_m)
        choice = np.argmin(via, axis=1)
        # the cycle would take an arc that leaves a way on and brings it nearer by D*
        onward = np.isfinite(via[rows, choice]) & (to_goal[rows, choice] < here)
        score = np.where(onward, score + (via[rows, choice] if turn == 0.0 else 0.0), np.inf)
    i = int(np.argmin(score))
    if not np.isfinite(score[i]):
        return None
    chain = []
    node = int(reached[i])
    while parent[node] >= 0:
        chain.append(int(prim[node]))
        node = int(parent[node])
    x, y, yaw = (float(v) for v in pose[reached[i]])
    return Maneuver(_merged(chain[::-1], k, p.step_m), (x, y, yaw))


def _candidate_ends(
    local: LocalMap,
    eff: FloatArray,
    dstar: DStarLite,
    poses: FloatArray,
    footprint: Footprint,
    p: ManeuverParams,
) -> FloatArray:
    """D*'s cost-to-goal at each pose that may end a turn: its heading within
    `aligned_rad` of the direction D* descends from its cell, its straight
    `lookahead_m` free (on `local`, whose effective cost is `eff`, as the cycle will see
    it); inf for the others."""
    r, c, inside = local.cells(poses[:, :2])
    here = dstar.costs_to_goal(r, c)
    down = dstar.next_cells(r, c)  # D*'s own next cell
    bearing = np.arctan2(down[:, 0] - r, down[:, 1] - c).astype(np.float64)
    off = np.abs(np.angle(np.exp(1j * (poses[:, 2] - bearing))))
    ahead, _ = arc_costs_from(
        local, poses, ArcSet(np.zeros(1), np.array([p.lookahead_m])), footprint, effective=eff
    )
    good = inside & (down[:, 0] >= 0) & (off <= p.aligned_rad) & np.isfinite(ahead[:, 0])
    return np.where(good, here, np.inf)


def _merged(chain: list[int], k: FloatArray, step_m: float) -> list[Segment]:
    """Primitive indices (reverse ones offset by len(k)) as segments, runs merged."""
    out: list[Segment] = []
    for j in chain:
        reverse = j >= k.size
        curvature = float(k[j % k.size])
        last = out[-1] if out else None
        if last is not None and last.reverse == reverse and last.curvature_1pm == curvature:
            out[-1] = Segment(curvature, last.length_m + step_m, reverse)
        else:
            out.append(Segment(curvature, step_m, reverse))
    return out
