"""D* Lite on a Moving AI benchmark: found versus optimal length, row by row.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/movingai.py MAP SCEN [--limit N]

Unit cell costs (passable ``.`` ``G`` ``S``; everything else impassable),
8-connected, diagonals sqrt 2, no corner cutting, as the published optimal
lengths assume. Each row gets a fresh planner (goal and start from the row):
``ms`` is construction + cost_to_goal(start) + path(), warm (numba compile is
done first on a tiny grid and reported apart in the summary). ``found`` is the
length of the extracted path (inf if none).

Prints one JSON line per row {"id", "optimal", "found", "ms"}, then
{"summary": true, "rows", "max_abs_err", "median_ms", ...}, then a table.
Works for any .map / .scen pair, including GPPC's ``x.map.scen`` naming.
The machine is shared: timings are noisy.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("map", type=Path, help="the .map file")
    ap.add_argument("scen", type=Path, help="its .scen file")
    ap.add_argument("--limit", type=int, default=None, help="only the first N rows")
    args = ap.parse_args()
    from sunsync.datasets.errors import InfeasiblePlan
    from sunsync.datasets.movingai import read_map, read_scen
    from sunsync.navigation.dstar import DStarLite, path_cost

    t = time.perf_counter()
    warm = DStarLite(np.ones((4, 4)), (0, 0), (3, 3), cell_size_m=1.0, c_min=1.0)
    warm.cost_to_goal((3, 3))
    warm.path()
    compile_s = time.perf_counter() - t

    cost = np.where(read_map(args.map), 1.0, np.inf)
    rows = read_scen(args.scen)[: args.limit]
    errors, times_ms = [], []
    for sc in rows:
        t = time.perf_counter()
        ds = DStarLite(cost, sc.goal, sc.start, cell_size_m=1.0, c_min=1.0)
        ds.cost_to_goal(sc.start)
        try:
            cells = ds.path()
        except InfeasiblePlan:  # no path: reported as inf, the error shows it
            cells = None
        ms = 1e3 * (time.perf_counter() - t)
        found = math.inf if cells is None else path_cost(cost, cells, 1.0)
        errors.append(abs(found - sc.optimal_length))
        times_ms.append(ms)
        print(
            json.dumps(
                {"id": sc.index, "optimal": sc.optimal_length, "found": found, "ms": round(ms, 3)}
            )
        )
    summary = {
        "summary": True,
        "map": args.map.name,
        "rows": len(rows),
        "max_abs_err": max(errors, default=0.0),
        "median_ms": round(statistics.median(times_ms), 3) if times_ms else None,
        "max_ms": round(max(times_ms), 3) if times_ms else None,
        "compile_s": round(compile_s, 3),
        "grid": list(cost.shape),
    }
    print(json.dumps(summary))
    print()
    print(f"{'map':<24} {'rows':>6} {'max_abs_err':>12} {'median_ms':>10} {'max_ms':>9}")
    print(
        f"{args.map.name:<24} {summary['rows']:>6} {summary['max_abs_err']:>12.3g} "
        f"{summary['median_ms']!s:>10} {summary['max_ms']!s:>9}"
    )


if __name__ == "__main__":
    main()
