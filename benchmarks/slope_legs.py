"""devon-2001's hardest legs at physics fidelity (issue 8): the route nodes the plan
drives from 5.93 h, over 11-13 deg slopes strewn with 10-20 cm rocks near (-845, 375),
where both 24 h runs of session 9 were boxed in at 6.0 h.

One closed loop (rendered stereo, perception, fused pose, D* with arcs, the steering
controller, the laser bumper) drives the legs in turn from (-800, 325) at the plan's
time; a leg not reached does not stop the next. Per leg: reached, distance driven,
mission seconds, blocked cycles, collisions so far. The nodes are devon-2001's plan's
(`sunsync plan --scenario devon-2001`, plan.csv, 5.93-6.17 h).

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/slope_legs.py [--stereo-px 320x240]
        [--arrive-m 8] [--legs 6] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np
from sunsync.datasets.scenarios import load_scenario
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable

from sunsync.cli import parse_stereo_size
from sunsync.closed_loop import ClosedLoop, ClosedLoopConfig

SEED = 2001  # the mission's default seed: the same rocks and ground
PLAN_START_NS = 995_500_800_000_000_000  # devon-2001's plan starts 2001-07-19T00:00Z
START_H = 5.93
START_XY_M = (-800.0, 325.0)
START_YAW_RAD = math.radians(135.0)
NODES_XY_M = (
    (-825.0, 350.0),
    (-850.0, 375.0),
    (-875.0, 400.0),
    (-900.0, 425.0),
    (-925.0, 450.0),
    (-950.0, 475.0),
)


def run(stereo_px: tuple[int, int], arrive_m: float | None, legs: int) -> dict[str, Any]:
    sc = load_scenario("devon-2001")
    t0 = PLAN_START_NS + round(START_H * 3600e9)
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 2 * 3600 * 10**9)
    config = ClosedLoopConfig(stereo_size_px=stereo_px)
    loop = ClosedLoop(sc, SEED, START_XY_M, START_YAW_RAD, NODES_XY_M[0], config, start_ns=t0)
    rows = []
    wall0 = time.perf_counter()
    try:
        for goal in NODES_XY_M[:legs]:
            loop.sun_enu = sun.at(np.array([loop.world.t_ns], dtype=np.int64)).sun_enu[0]
            res = loop.drive_to(goal, arrive_m=arrive_m)
            rows.append(
                {
                    "goal_xy_m": list(goal),
                    "reached": res.reached,
                    "distance_m": round(res.distance_m, 1),
                    "mission_s": round(res.mission_s, 1),
                    "blocked_cycles": res.blocked_cycles,
                    "collisions": int(loop.world.collision_count),
                }
            )
    finally:
        loop.close()
    return {
        "stereo_px": f"{stereo_px[0]}x{stereo_px[1]}",
        "arrive_m": arrive_m,
        "legs_reached": sum(r["reached"] for r in rows),
        "legs": rows,
        "wall_s": round(time.perf_counter() - wall0, 1),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stereo-px", default="320x240", help="stereo resolution WxH")
    ap.add_argument(
        "--arrive-m", type=float, default=8.0, help="arrival distance (the mission's WAYPOINT_M)"
    )
    ap.add_argument("--legs", type=int, default=len(NODES_XY_M))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    out = run(parse_stereo_size(a.stereo_px), a.arrive_m, a.legs)
    if a.json:
        print(json.dumps(out))
    else:
        print(f"{'goal':>18} {'reached':>8} {'m':>7} {'s':>7} {'blocked':>8} {'collisions':>10}")
        for r in out["legs"]:
            g = f"({r['goal_xy_m'][0]:.0f}, {r['goal_xy_m'][1]:.0f})"
            print(
                f"{g:>18} {r['reached']!s:>8} {r['distance_m']:7.1f} {r['mission_s']:7.1f}"
                f" {r['blocked_cycles']:8d} {r['collisions']:10d}"
            )
        print(f"{out['legs_reached']} of {len(out['legs'])} legs reached, {out['wall_s']} s wall")
    return out


if __name__ == "__main__":
    main()
