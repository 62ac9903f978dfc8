"""D* Lite on a 400 m leg: initial plan time, and replanning after local cost
changes against a from-scratch Dijkstra.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/dstar.py [--changes 50] [--repeat 5] [--seed 0]

Grid: 1024 x 1024 cells of 0.4 m, a seeded random cost field (smooth terrain
cost 1..4 from Gaussian-filtered noise, plus impassable rocks of 0.4-2 m radius
on about 4 % of the area), start and goal 1000 cells (400 m) apart.

- Initial plan: construct, cost_to_goal(start) and path(); median of --repeat
  warm runs, wall and process CPU time (CPU time is less disturbed when other
  jobs share the cores). numba compile time (first call, empty cache or not) is reported apart.
- Replanning: the start advances 4 m along the current path, then every cell
  within 5 m of a path cell 5-20 m ahead changes (a rock appears, or the
  terrain gets costlier or cheaper); time update_cells + cost_to_goal(start),
  against sunsync.navigation.grid_dijkstra (numba, binary heap, from the goal,
  stopping as soon as the start is settled: the fastest from-scratch answer).
  Median over --changes changes; every D* answer is checked against Dijkstra's.

The machine is shared (2 cores, several users): timings are noisy.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

CELL_M = 0.4
SIZE = 1024


def cost_field(rng: np.random.Generator) -> np.ndarray:
    from scipy.ndimage import gaussian_filter

    noise = gaussian_filter(rng.normal(size=(SIZE, SIZE)), sigma=12.0)
    noise = (noise - noise.min()) / (noise.max() - noise.min())
    cost = 1.0 + 3.0 * noise
    n_rocks = int(0.04 * SIZE * SIZE / (np.pi * 2.5**2))
    centres = rng.integers(0, SIZE, (n_rocks, 2))
    radii = rng.uniform(1.0, 5.0, n_rocks)  # cells: 0.4 m to 2 m
    yy, xx = np.mgrid[-5:6, -5:6]
    for (r, c), rad in zip(centres, radii, strict=True):
        m = yy**2 + xx**2 <= rad**2
        rr, cc = (yy[m] + r).clip(0, SIZE - 1), (xx[m] + c).clip(0, SIZE - 1)
        cost[rr, cc] = np.inf
    return cost


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--changes", type=int, default=50)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from sunsync.navigation.dstar import DStarLite
    from sunsync.navigation.grid_dijkstra import dijkstra_to_goal

    t = time.perf_counter()
    tiny = np.ones((8, 8))
    d = DStarLite(tiny, (0, 7), (7, 0), cell_size_m=1.0, c_min=1.0)
    d.cost_to_goal((7, 0))
    d.path()
    d.update_cells([3], [3], [np.inf])
    d.move_start((6, 1))
    d.cost_to_goal((6, 1))
    dijkstra_to_goal(tiny, (0, 7), 1.0, stop_at=(7, 0))
    compile_s = time.perf_counter() - t

    rng = np.random.default_rng(args.seed)
    cost = cost_field(rng)
    start, goal = (512, 12), (512, 1012)
    for r, c in (start, goal):
        cost[r - 6 : r + 7, c - 6 : c + 7] = np.minimum(cost[r - 6 : r + 7, c - 6 : c + 7], 4.0)

    initial_s, initial_cpu_s = [], []
    for _ in range(args.repeat):
        t, t_cpu = time.perf_counter(), time.process_time()
        ds = DStarLite(cost, goal, start, cell_size_m=CELL_M, c_min=1.0)
        g0 = ds.cost_to_goal(start)
        path = ds.path()
        initial_s.append(time.perf_counter() - t)
        initial_cpu_s.append(time.process_time() - t_cpu)
    initial_expansions = ds.expansions
    t = time.perf_counter()
    dist = dijkstra_to_goal(cost, goal, CELL_M, stop_at=start)
    dijkstra_initial_s = time.perf_counter() - t
    assert abs(dist[start] - g0) <= 1e-9 * g0

    cost = cost.copy()
    yy, xx = np.mgrid[-13:14, -13:14]
    disc = (yy**2 + xx**2) * CELL_M**2 <= 5.0**2
    replan_s, dijkstra_s, replan_exp, errors = [], [], [], []
    here = 0
    for _ in range(args.changes):
        here = max(min(here + 10, len(path) - 60), 0)  # 4 m (10 cells) along the current path
        start = (int(path[here, 0]), int(path[here, 1]))
        ds.move_start(start)
        ahead = path[min(here + int(rng.integers(12, 51)), len(path) - 1)]  # 5-20 m ahead
        rr = (yy[disc] + ahead[0]).clip(0, SIZE - 1)
        cc = (xx[disc] + ahead[1]).clip(0, SIZE - 1)
        keep = (np.abs(rr - start[0]) > 2) | (np.abs(cc - start[1]) > 2)  # not on the robot
        rr, cc = rr[keep], cc[keep]
        kind = rng.integers(3)
        if kind == 0:
            new = np.full(rr.size, np.inf)
        else:
            new = np.maximum(cost[rr, cc] * (3.0 if kind == 1 else 0.5), 1.0)
            new[np.isinf(cost[rr, cc])] = 1.0 + 3.0 * rng.random(np.isinf(cost[rr, cc]).sum())
        cost[rr, cc] = new
        e0 = ds.expansions
        t = time.perf_counter()
        ds.update_cells(rr, cc, new)
        g = ds.cost_to_goal(start)
        replan_s.append(time.perf_counter() - t)
        replan_exp.append(ds.expansions - e0)
        path = ds.path()
        here = 0
        t = time.perf_counter()
        ref = dijkstra_to_goal(cost, goal, CELL_M, stop_at=start)[start]
        dijkstra_s.append(time.perf_counter() - t)
        errors.append(abs(g - ref))

    med_replan = statistics.median(replan_s)
    med_dij = statistics.median(dijkstra_s)
    result = {
        "grid": f"{SIZE}x{SIZE} cells of {CELL_M} m",
        "leg_m": 1000 * CELL_M,
        "compile_s": round(compile_s, 3),
        "dstar_initial_s": round(statistics.median(initial_s), 4),
        "dstar_initial_cpu_s": round(statistics.median(initial_cpu_s), 4),
        "dstar_initial_runs": len(initial_s),
        "dstar_initial_expansions": initial_expansions,
        "dijkstra_initial_s": round(dijkstra_initial_s, 4),
        "changes": args.changes,
        "change_radius_m": 5.0,
        "dstar_replan_median_s": round(med_replan, 5),
        "dstar_replan_median_expansions": int(statistics.median(replan_exp)),
        "dijkstra_from_scratch_median_s": round(med_dij, 4),
        "dijkstra": "numba binary-heap Dijkstra from the goal, stopped when the start settles",
        "dstar_replan_speedup": round(med_dij / med_replan, 1),
        "max_abs_err_vs_dijkstra": float(max(errors)),
    }
    print(json.dumps(result))
    print()
    print(f"{'quantity':<40} {'value':>14}")
    for key in (
        "compile_s",
        "dstar_initial_s",
        "dstar_initial_cpu_s",
        "dijkstra_initial_s",
        "dstar_replan_median_s",
        "dijkstra_from_scratch_median_s",
        "dstar_replan_speedup",
        "dstar_replan_median_expansions",
        "max_abs_err_vs_dijkstra",
    ):
        print(f"{key:<40} {result[key]!s:>14}")


if __name__ == "__main__":
    main()
