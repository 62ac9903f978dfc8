"""TEMPEST on devon-2001: the full plan over the 24-h start window and all 16 goals,
replanning from a mid-circuit state, the comparison with the baseline planner from
the same start time, and how states and memory grow with cell size, dt and corridor.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/tempest.py [--repeat 3] [--no-growth]

Lighting: a hand-built all-lit LightingMaps (no terrain shadows), Sun table every
60 s over the window plus max_duration_s. numba compile time (the first call, on a
tiny instance; near zero once the on-disk cache is warm) is reported apart from the
warm medians. The machine is shared (2 cores, several users): timings are noisy.

Baseline "required initial energy" is computed with TEMPEST's own rules over the
baseline's 5-s steps: the inverse battery step from max(final_min, reserve) at the
end, inf if more than the capacity is needed anywhere.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import statistics
import time

import numpy as np


def _all_lit(shape: tuple[int, int], t0: int, t1: int):  # type: ignore[no-untyped-def]
    from sunsync.datasets.lighting import LightingMaps

    return LightingMaps(
        np.array([t0, t1], dtype=np.int64),
        np.tile([0.0, 0.0, 1.0], (2, 1)),
        np.zeros((2, *shape), dtype=bool),
        np.tile(np.array([0, 0, 1], dtype=np.float32), (*shape, 1)),
    )


def _required_chain(de_wh, r_end, bat):  # type: ignore[no-untyped-def]
    r = r_end
    for d in de_wh[::-1]:
        if r > bat.capacity_wh:
            return math.inf
        r = r - d * bat.charge_efficiency if d > 0 else r - d / bat.discharge_efficiency
        r = max(r, bat.reserve_wh)
    return r if r <= bat.capacity_wh else math.inf


def _steps_for(cell_m: float, dt_s: float, vmax: float) -> tuple[tuple[int, int], tuple[int, int]]:
    s = math.ceil(cell_m / (vmax * dt_s) - 1e-9)
    d = math.ceil(cell_m * math.sqrt(2) / (vmax * dt_s) - 1e-9)
    return (s, s + 1), (d, d + 1)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-growth", action="store_true")
    ap.add_argument("--off-m", type=float, default=250.0, help="off-track replan offset east")
    args = ap.parse_args()
    from sunsync.datasets.scenarios import load_scenario, load_terrain
    from sunsync.datasets.sunlight import Ephemeris
    from sunsync.datasets.sunlight.table import SunTable
    from sunsync.datasets.terrain import Dem
    from sunsync.planning import tempest as tp
    from sunsync.planning.baseline import plan_baseline

    sc = load_scenario("devon-2001")
    dem = load_terrain(sc).dem
    m = sc.mission
    cfg = tp.TempestConfig()
    t0 = m.start_window_open_ns
    t1 = t0 + int((m.start_window_s + cfg.max_duration_s + 7200) * 1e9)
    sun = SunTable.build(Ephemeris(), sc.site, t0, t1, step_s=60.0)
    light = _all_lit(dem.shape, t0, t1)

    # compile: a tiny instance first
    tic = time.perf_counter()
    tiny = dataclasses.replace(
        sc,
        mission=dataclasses.replace(m, goals_xy_m=(m.goals_xy_m[-1],), start_window_s=60.0),
    )
    with contextlib.suppress(tp.InfeasiblePlan):  # only the compilation matters here
        tp.plan_tempest(tiny, dem, sun, light, dataclasses.replace(cfg, max_duration_s=3600.0))
    compile_s = time.perf_counter() - tic

    runs, res = [], None
    for _ in range(args.repeat):
        tic = time.perf_counter()
        res = tp.plan_tempest(sc, dem, sun, light, cfg)
        runs.append(time.perf_counter() - tic)
    assert res is not None
    plan = res.plan
    # replan from mid-circuit: in the corridor (table lookup) and 300 m off it
    s = int(np.flatnonzero(res.action_start)[np.sum(res.action_start) // 2])
    g = int(np.searchsorted(plan.goal_sample, s, side="right"))
    state = (tuple(plan.xy_m[s]), int(plan.t_ns[s]), float(plan.energy_wh[s]), g)
    replan_in, replan_off = [], []
    for _ in range(max(args.repeat, 3)):
        tic = time.perf_counter()
        again = tp.replan(res, *state)
        replan_in.append(time.perf_counter() - tic)
        off_xy = (state[0][0] + args.off_m, state[0][1])
        tic = time.perf_counter()
        try:
            off = tp.replan(res, off_xy, state[1], state[2], g)
            off_ok = True
        except tp.InfeasiblePlan:
            off_ok = False
        replan_off.append(time.perf_counter() - tic)

    # the baseline from the same start time
    bat, conv = sc.rover.battery, sc.predicted.power_conversion_efficiency
    same = dataclasses.replace(
        sc, mission=dataclasses.replace(m, start_window_open_ns=plan.start_ns, start_window_s=1.0)
    )
    base = plan_baseline(same, dem, sun)
    base_de = (base.solar_w * conv - base.load_w) * 5.0 / 3600.0
    terminal = max(
        bat.capacity_wh if cfg.final_min_wh is None else cfg.final_min_wh, bat.reserve_wh
    )
    base_required = _required_chain(base_de, terminal, bat)
    base_required_reserve = _required_chain(base_de, bat.reserve_wh, bat)

    growth = []
    if not args.no_growth:
        vmax = sc.rover.max_speed_mps
        coarse = Dem(
            dem.elevation_m[::2, ::2],
            dem.cell_size_m * 2,
            dem.origin_xy_m,
            dem.crs_wkt,
            dem.nodata[::2, ::2],
        )
        for label, d, dt_s, corridor in (
            ("25 m, dt 60 s, corridor 200 m", dem, 60.0, 200.0),
            ("25 m, dt 120 s, corridor 200 m", dem, 120.0, 200.0),
            ("25 m, dt 300 s, corridor 200 m", dem, 300.0, 200.0),
            ("50 m, dt 120 s, corridor 200 m", coarse, 120.0, 200.0),
            ("25 m, dt 120 s, corridor 100 m", dem, 120.0, 100.0),
            ("25 m, dt 120 s, corridor 400 m", dem, 120.0, 400.0),
        ):
            st, di = _steps_for(d.cell_size_m, dt_s, vmax)
            c = dataclasses.replace(
                cfg,
                dt_s=dt_s,
                straight_steps=st,
                diagonal_steps=di,
                corridor_m=corridor,
                charge_steps=max(1, round(600 / dt_s)),
            )
            lit = _all_lit(d.shape, t0, t1)
            tic = time.perf_counter()
            tab = tp.solve(tp.prepare(sc, d, sun, lit, c))
            el = time.perf_counter() - tic
            growth.append(
                {
                    "case": label,
                    "dem_cells": int(d.shape[0] * d.shape[1]),
                    "corridor_cells": int(sum(leg.n_cells for leg in tab.legs)),
                    "steps": tab.horizon_steps + 1,
                    "states": int(sum(leg.states_expanded for leg in tab.legs)),
                    "memory_mb": round(tab.memory_bytes / 1e6, 1),
                    "prepare_solve_s": round(el, 2),
                }
            )

    out = {
        "scenario": "devon-2001",
        "compile_s": round(compile_s, 2),
        "plan_s_median": round(statistics.median(runs), 2),
        "plan_s_runs": [round(r, 2) for r in runs],
        "states_expanded": res.states_expanded,
        "table_memory_mb": round(res.tables.memory_bytes / 1e6, 1),
        "start_utc_offset_h": round((plan.start_ns - t0) / 3.6e12, 3),
        "duration_h": round((plan.end_ns - plan.start_ns) / 3.6e12, 2),
        "distance_m": round(plan.distance_m, 0),
        "required_initial_wh": round(res.required_initial_wh, 3),
        "peak_required_wh": round(res.peak_required_wh, 3),
        "battery_start_wh": round(float(plan.energy_wh[0]), 3),
        "battery_end_wh": round(float(plan.energy_wh[-1]), 3),
        "battery_min_wh": round(float(plan.energy_wh.min()), 3),
        "reserve_wh": bat.reserve_wh,
        "drive_fraction": round(float(np.mean(res.plan.actions == "drive")), 3),
        **_stops(res.plan.actions[:-1], res.tables.config.dt_s),
        "replan_in_corridor_s_median": round(statistics.median(replan_in), 4),
        "replan_in_corridor_required_wh": round(again.required_initial_wh, 3),
        "replan_in_corridor_expected_wh": round(float(res.plan.required_wh[s]), 3),
        "replan_off_corridor_s_median": round(statistics.median(replan_off), 4),
        "replan_off_corridor_feasible": off_ok,
        "replan_off_corridor_states": off.states_expanded if off_ok else None,
        "baseline_required_initial_wh": base_required,
        "baseline_required_initial_wh_final_min_reserve": base_required_reserve,
        "baseline_battery_min_wh": round(float(min(base.energy_wh.min(), bat.capacity_wh)), 3),
        "baseline_battery_end_wh": round(float(base.energy_wh[-1]), 3),
        "baseline_duration_h": round((base.end_ns - base.start_ns) / 3.6e12, 2),
        "growth": growth,
    }
    print(json.dumps(out))
    print()
    w = max(len(k) for k in out if k != "growth")
    for k, v in out.items():
        if k != "growth":
            print(f"{k:<{w}}  {v}")
    if growth:
        print()
        print(
            f"{'case':<32} {'DEM cells':>9} {'corr.cells':>10} {'steps':>6} {'states':>11} "
            f"{'MB':>7} {'s':>6}"
        )
        for r in growth:
            print(
                f"{r['case']:<32} {r['dem_cells']:>9} {r['corridor_cells']:>10} {r['steps']:>6} "
                f"{r['states']:>11} {r['memory_mb']:>7} {r['prepare_solve_s']:>6}"
            )


def _stops(actions: np.ndarray, dt_s: float) -> dict[str, object]:
    """The plan's stops (runs of charge and wait samples between drives): how many, how
    many last at most two steps, and their median length in minutes."""
    stay = np.concatenate([[False], actions != "drive", [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(stay))
    steps = edges[1::2] - edges[0::2]
    return {
        "stops": len(steps),
        "stops_of_two_steps_or_less": int(np.sum(steps <= 2)),
        "stop_median_min": round(float(np.median(steps)) * dt_s / 60.0, 1) if len(steps) else None,
        "wait_steps": int(np.sum(actions == "wait")),
    }


if __name__ == "__main__":
    main()
