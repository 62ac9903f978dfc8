"""The baseline planner: a least-cost route through the goals over the DEM's
slope, driven at nominal speed from a start time, with the predicted battery.

It is TEMPEST's comparator: it never waits, never charges and ignores
shadows; it only chooses, among start times in the window, the one that keeps
the predicted battery highest (ties go to the earliest, as in section 3.5).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from skimage.graph import MCP_Geometric
from sunsync.datasets.errors import InfeasiblePlan
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem, horn_slope_rad
from sunsync.datasets.terrain.attitude import TerrainSlopes
from sunsync.planning.energy import EnergyModel
from sunsync.planning.plan import Plan

FloatArray = NDArray[np.float64]

SAMPLE_S = 5.0  # plan sample period: 1.25 m at 0.25 m/s
SMOOTH_M = 60.0  # window of the moving average that rounds the grid route's corners
SLOPE_WEIGHT = 4.0  # cost multiplier at the maximum slope, relative to flat ground


def slope_cost(dem: Dem, max_slope_rad: float) -> FloatArray:
    """Per-cell traversal cost: 1 on flat ground rising to 1 + SLOPE_WEIGHT at the
    slope limit; inf beyond it and on nodata."""
    slope = horn_slope_rad(dem.elevation_m, dem.cell_size_m)
    slope = np.where(np.isnan(slope), 0.0, slope)  # border: judged by the interior
    cost = 1.0 + SLOPE_WEIGHT * (slope / max_slope_rad) ** 2
    cost[(slope > max_slope_rad) | dem.nodata] = np.inf
    return cost


def route_xy_m(dem: Dem, cost: FloatArray, waypoints_xy_m: FloatArray) -> list[FloatArray]:
    """Least-cost 8-connected routes between successive waypoints, one polyline per leg,
    each from exactly one waypoint to the next."""
    inside = dem.contains(waypoints_xy_m[:, 0], waypoints_xy_m[:, 1])
    if not np.all(inside):
        bad = waypoints_xy_m[~inside][0]
        raise InfeasiblePlan(f"waypoint ({bad[0]:.0f}, {bad[1]:.0f}) m lies outside the DEM")
    rows, cols = dem.cell_of(waypoints_xy_m[:, 0], waypoints_xy_m[:, 1])
    legs = []
    for k in range(len(waypoints_xy_m) - 1):
        a, b = (int(rows[k]), int(cols[k])), (int(rows[k + 1]), int(cols[k + 1]))
        for end, xy in ((a, waypoints_xy_m[k]), (b, waypoints_xy_m[k + 1])):
            if not np.isfinite(cost[end]):
                raise InfeasiblePlan(
                    f"waypoint ({xy[0]:.0f}, {xy[1]:.0f}) m sits on impassable terrain "
                    "(slope above the limit or no data); move it"
                )
        mcp = MCP_Geometric(cost, fully_connected=True)
        cumulative, _ = mcp.find_costs([a], [b])
        if not np.isfinite(cumulative[b]):
            raise InfeasiblePlan(
                f"no route from goal {k} to goal {k + 1} within the slope limit; "
                "move a goal or raise max_slope_deg"
            )
        cells = np.array(mcp.traceback(b), dtype=np.intp)
        xs, ys = dem.cell_centres_xy_m()
        line = np.column_stack([xs[cells[:, 0], cells[:, 1]], ys[cells[:, 0], cells[:, 1]]])
        line[0], line[-1] = waypoints_xy_m[k], waypoints_xy_m[k + 1]
        legs.append(line)
    return legs


def _resample(line: FloatArray, step_m: float) -> FloatArray:
    seg = np.hypot(*np.diff(line, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / step_m)), 1)
    q = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(q, s, line[:, 0]), np.interp(q, s, line[:, 1])])


def _smooth(line: FloatArray, window: int) -> FloatArray:
    """Moving average with the ends held, so each leg still starts and ends on its goals."""
    if window < 3 or len(line) <= window:
        return line
    kernel = np.ones(window) / window
    pad = window // 2
    padded = np.pad(line, ((pad, pad), (0, 0)), mode="edge")
    out = np.column_stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(2)])
    out = out[: len(line)]
    out[0], out[-1] = line[0], line[-1]
    return out


def plan_baseline(
    scenario: Scenario,
    dem: Dem,
    sun: SunTable,
    candidate_step_s: float = 1800.0,
    start_ns: int | None = None,
    lighting: LightingMaps | None = None,
) -> Plan:
    """Route through the goals, then the start time in the window (every
    `candidate_step_s`) whose predicted battery minimum is highest; or, with
    `start_ns`, that start. With `lighting`, terrain shadows remove the direct beam."""
    m = scenario.mission
    speed = scenario.rover.nominal_speed_mps
    waypoints = np.array([m.start_xy_m, *m.goals_xy_m], dtype=np.float64)
    legs = route_xy_m(dem, slope_cost(dem, m.max_slope_rad), waypoints)
    step_m = speed * SAMPLE_S
    window = round(SMOOTH_M / step_m) | 1
    pieces = [_smooth(_resample(leg, step_m), window) for leg in legs]
    goal_index = np.cumsum([len(p) - 1 for p in pieces])
    xy = np.concatenate([pieces[0]] + [p[1:] for p in pieces[1:]])
    # Drive at constant speed along the polyline, sampled every SAMPLE_S seconds.
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(np.ceil(s[-1] / step_m)) + 1
    q = np.minimum(np.arange(n) * step_m, s[-1])
    goal_s = s[goal_index]
    xy = np.column_stack([np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])])
    goal_sample = np.searchsorted(q, goal_s - 1e-9)
    d = np.diff(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    yaw = np.concatenate([yaw, yaw[-1:]])
    speeds = np.full(n, speed)
    speeds[-1] = 0.0
    along, across = TerrainSlopes.of(dem).along_across_rad(xy[:, 0], xy[:, 1], yaw)

    model = EnergyModel.predicted(scenario)
    offsets_ns = np.round(np.arange(n) * SAMPLE_S * 1e9).astype(np.int64)
    if start_ns is None:
        starts = m.start_window_open_ns + np.round(
            np.arange(0.0, m.start_window_s, candidate_step_s) * 1e9
        ).astype(np.int64)
    else:
        starts = np.array([start_ns], dtype=np.int64)
    times = starts[:, None] + offsets_ns[None, :]  # (candidates, samples)
    light = sun.at(times)
    if lighting is not None:
        light = light.shadowed(lighting.shadowed_at(dem, times, xy))
    power = model.power(light, yaw, speeds, along, across)
    energies = np.stack([model.battery_wh(p, SAMPLE_S) for p in power.battery_w])
    # Highest minimum energy; among ties (say, every candidate runs flat) the highest mean;
    # then the earliest, as TEMPEST breaks ties (section 3.5). lexsort's last key is primary.
    order = np.lexsort(
        (
            np.arange(len(starts)),
            -np.round(energies.mean(axis=1), 6),
            -np.round(energies.min(axis=1), 6),
        )
    )
    best = int(order[0])
    return Plan(
        planner="baseline",
        t_ns=times[best],
        xy_m=xy,
        yaw_rad=yaw,
        speed_mps=speeds,
        energy_wh=energies[best],
        solar_w=power.solar_w[best],
        load_w=power.load_w[best],
        goal_sample=goal_sample.astype(np.int64),
        reserve_wh=scenario.rover.battery.reserve_wh,
    )
