"""A slow, plain reference for TEMPEST on tiny instances: Bellman recursion over an
explicit dictionary of every state (goal, cell, step) of the discretised problem,
with energies from the shared power equations (`EnergyModel.power`, one vectorised
call per instance) rather than TEMPEST's split tables.

It implements the problem as `sunsync.planning.tempest` defines it (the moves, the
occupied cell of each drive step, the forced goal transition, the corridors, the
operator constraints, the lexicographic objective), written again from that
definition without its code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.path import Path as MplPath
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.rover import panel_cos_incidence
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.sunlight.table import SunSample, SunTable
from sunsync.datasets.terrain import Dem, horn_slope_rad
from sunsync.datasets.terrain.attitude import TerrainSlopes
from sunsync.planning.energy import EnergyModel

NEIGHBOURS = [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)]


@dataclass(frozen=True)
class ReferenceAnswer:
    feasible: bool
    required_initial_wh: float
    peak_required_wh: float
    start_step: int
    states: int


def _lex_better(a: tuple[float, float], b: tuple[float, float], tol: float) -> bool:
    if a[0] < b[0] - tol:
        return True
    return a[0] <= b[0] + tol and a[1] < b[1] - tol


def reference_search(
    scenario: Scenario, dem: Dem, sun: SunTable, lighting: LightingMaps, config: object
) -> ReferenceAnswer:
    cfg = config
    dt = float(cfg.dt_s)  # type: ignore[attr-defined]
    m = scenario.mission
    bat = scenario.rover.battery
    rows, cols = dem.shape
    cell = dem.cell_size_m
    W = max(1, math.ceil(m.start_window_s / dt - 1e-9))
    K = W - 1 + math.ceil(cfg.max_duration_s / dt - 1e-9)  # type: ignore[attr-defined]
    times = [m.start_window_open_ns + round(k * dt * 1e9) for k in range(K + 1)]

    # passable cells
    slope = np.nan_to_num(horn_slope_rad(dem.elevation_m, cell), nan=0.0)
    centre = {
        (i, j): (dem.origin_xy_m[0] + j * cell, dem.origin_xy_m[1] + i * cell)
        for i in range(rows)
        for j in range(cols)
    }
    polys = [MplPath(np.asarray(p)) for p in cfg.exclusion_polygons_xy_m]  # type: ignore[attr-defined]
    passable = {}
    for ij, xy in centre.items():
        ok = slope[ij] <= m.max_slope_rad and not dem.nodata[ij]
        ok = ok and not any(p.contains_point(xy) for p in polys)
        passable[ij] = bool(ok)

    def cell_of(xy: tuple[float, float]) -> tuple[int, int]:
        return (
            math.floor((xy[1] - dem.origin_xy_m[1]) / cell + 0.5),
            math.floor((xy[0] - dem.origin_xy_m[0]) / cell + 0.5),
        )

    def dist_to_segment(
        p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]
    ) -> float:
        ax, ay = b[0] - a[0], b[1] - a[1]
        L2 = ax * ax + ay * ay
        u = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / L2))
        return math.hypot(p[0] - a[0] - u * ax, p[1] - a[1] - u * ay)

    points = [m.start_xy_m, *m.goals_xy_m]
    G = len(m.goals_xy_m)
    corridor = []
    for g in range(G):
        a, b = points[g], points[g + 1]
        members = set()
        for ij, xy in centre.items():
            near = dist_to_segment(xy, a, b) <= cfg.corridor_m  # type: ignore[attr-defined]
            if (near or ij in (cell_of(a), cell_of(b))) and passable[ij]:
                members.add(ij)
        corridor.append(members)

    # energies of every step, from the shared power equations
    model = EnergyModel.predicted(scenario)
    slopes = TerrainSlopes.of(dem)
    steps_of = [
        cfg.diagonal_steps if (di and dj) else cfg.straight_steps  # type: ignore[attr-defined]
        for di, dj in NEIGHBOURS
    ]
    H = cfg.charge_headings  # type: ignore[attr-defined]
    heading = [2 * math.pi * h / H for h in range(H)]
    cells_list = sorted(centre)
    s = sun.at(np.array(times))
    # shadow in force at each step: nearest lighting map
    lt = np.asarray(lighting.t_ns)
    # ties of the nearest map go to the earlier one
    light_k = [int(np.flatnonzero(np.abs(lt - t) == np.abs(lt - t).min())[0]) for t in times]
    lit = {
        (k, ij): not bool(lighting.shadowed[light_k[k], ij[0], ij[1]])
        for k in range(K + 1)
        for ij in cells_list
    }

    drive_keys, drive_yaw, drive_speed, drive_along, drive_across = [], [], [], [], []
    for ij in cells_list:
        x, y = centre[ij]
        for d, (di, dj) in enumerate(NEIGHBOURS):
            yaw = math.atan2(di, dj)
            along, across = slopes.along_across_rad(x + dj * cell / 2, y + di * cell / 2, yaw)
            for jdx, n in enumerate(steps_of[d]):
                drive_keys.append((ij, d, jdx))
                drive_yaw.append(yaw)
                drive_speed.append(math.hypot(di, dj) * cell / (n * dt))
                drive_along.append(float(along))
                drive_across.append(float(across))
    charge_keys, charge_yaw, charge_along, charge_across = [], [], [], []
    for ij in cells_list:
        x, y = centre[ij]
        for h in range(H):
            along, across = slopes.along_across_rad(x, y, heading[h])
            charge_keys.append((ij, h))
            charge_yaw.append(heading[h])
            charge_along.append(float(along))
            charge_across.append(float(across))

    def net_wh(yaw: list, speed: list, along: list, across: list) -> np.ndarray:
        """(K+1, actions, 2): battery-side energy of one step, shadowed [0] or lit [1]."""
        out = np.zeros((K + 1, len(yaw), 2))
        for lit_flag in (0, 1):
            dni = s.direct_normal_w_m2[:, None] * lit_flag
            sample = SunSample(
                np.broadcast_to(s.sun_enu[:, None, :], (K + 1, len(yaw), 3)),
                np.broadcast_to(dni, (K + 1, len(yaw))),
                np.broadcast_to(s.diffuse_horizontal_w_m2[:, None], (K + 1, len(yaw))),
            )
            bw = model.power(sample, yaw, speed, along, across).battery_w
            out[:, :, lit_flag] = bw * dt / 3600.0
        return out

    drive_wh = net_wh(drive_yaw, drive_speed, drive_along, drive_across)
    charge_wh = net_wh(charge_yaw, [0.0] * len(charge_yaw), charge_along, charge_across)
    drive_index = {key: i for i, key in enumerate(drive_keys)}
    charge_index = {key: i for i, key in enumerate(charge_keys)}
    elev = model.rover.geometry.panel_normal_elevation_rad
    cos_h = panel_cos_incidence(
        s.sun_enu[:, None, :],
        np.array(charge_yaw)[None, :],
        -np.array(charge_along)[None, :],
        np.array(charge_across)[None, :],
        elev,
    )  # (K+1, cells * H)
    best_heading = {}
    for c, ij in enumerate(cells_list):
        block = cos_h[:, c * H : (c + 1) * H]
        for k in range(K + 1):
            best_heading[(k, ij)] = int(np.argmax(block[k]))

    min_el = cfg.min_sun_elevation_deg  # type: ignore[attr-defined]
    sun_ok = [
        min_el is None or math.degrees(math.asin(min(1.0, s.sun_enu[k, 2]))) >= min_el
        for k in range(K + 1)
    ]
    reserve, cap = bat.reserve_wh, bat.capacity_wh
    tol = cfg.tie_tolerance_wh  # type: ignore[attr-defined]
    final = cap if cfg.final_min_wh is None else cfg.final_min_wh  # type: ignore[attr-defined]

    def back(r: float, de: float) -> float:
        if r > cap:
            return math.inf
        r = r - de * bat.charge_efficiency if de > 0 else r - de / bat.discharge_efficiency
        r = max(r, reserve)
        return math.inf if r > cap else r

    INF = (math.inf, math.inf)
    value: dict[tuple[int, tuple[int, int], int], tuple[float, float]] = {}
    avoid = cfg.avoid_shadow  # type: ignore[attr-defined]
    m_steps = cfg.charge_steps  # type: ignore[attr-defined]
    for k in range(K, -1, -1):
        for g in range(G - 1, -1, -1):
            goal = cell_of(points[g + 1])
            for ij in corridor[g]:
                if ij == goal:
                    if g == G - 1:
                        r = max(final, reserve)
                        value[(g, ij, k)] = (r, r)
                    else:
                        value[(g, ij, k)] = value.get((g + 1, ij, k), INF)
                    continue
                best = INF
                # drives
                for d, (di, dj) in enumerate(NEIGHBOURS):
                    to = (ij[0] + di, ij[1] + dj)
                    if to not in corridor[g]:
                        continue
                    for jdx, n in enumerate(steps_of[d]):
                        if k + n > K:
                            continue
                        r, p = value[(g, to, k + n)]
                        for i in reversed(range(n)):
                            t = k + i
                            here = ij if 2 * i + 1 < n else to
                            if (avoid and not lit[(t, here)]) or not sun_ok[t]:
                                r = math.inf
                                break
                            de = drive_wh[t, drive_index[(ij, d, jdx)], int(lit[(t, here)])]
                            r = back(r, de)
                            p = max(p, r)
                        if r < math.inf and _lex_better((r, p), best, tol):
                            best = (r, p)
                # charge, then wait (a wait does not turn to the Sun: diffuse light only)
                for length in (m_steps, 1):
                    if k + length > K:
                        continue
                    r, p = value[(g, ij, k + length)]
                    h = best_heading[(k + length // 2, ij)]
                    for i in reversed(range(length)):
                        t = k + i
                        if avoid and not lit[(t, ij)]:
                            r = math.inf
                            break
                        sunlit = int(lit[(t, ij)]) if length == m_steps else 0
                        r = back(r, charge_wh[t, charge_index[(ij, h)], sunlit])
                        p = max(p, r)
                    if r < math.inf and _lex_better((r, p), best, tol):
                        best = (r, p)
                value[(g, ij, k)] = best

    start = cell_of(m.start_xy_m)
    best, best_k = INF, -1
    for k0 in range(W):
        v = value.get((0, start, k0), INF)
        if v[0] < math.inf and _lex_better(v, best, tol):
            best, best_k = v, k0
    return ReferenceAnswer(best_k >= 0, best[0], best[1], best_k, len(value))
