"""Wall time of a kinematic mission, by stage, and the size of its bag.

    .venv/bin/python benchmarks/mission_kinematic.py [--scenario devon-2001] [--repeat 3]
        [--planner tempest|baseline]

Runs the real mission (`sunsync.mission.run_mission`) `--repeat` times in one
process and reads the stage timings it records in summary.json. The first run
also pays numba's compile (or cache load) and the imports; it is reported
apart, and the figures are medians of the others.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scenario", default="devon-2001")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--planner", default="tempest", choices=["tempest", "baseline"])
    args = ap.parse_args()
    from sunsync.mission import Planner, run_mission

    runs = []
    for k in range(args.repeat):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            s = run_mission(args.scenario, Path(d), planner=Planner(args.planner)).summary
            runs.append(
                {
                    "total_s": time.perf_counter() - t0,
                    **s["stage_wall_s"],
                    "bag_mb": s["bag_bytes"] / 1e6,
                    "mission_h": s["duration_s"] / 3600,
                }
            )
        print(f"run {k + 1}/{args.repeat}: {runs[-1]['total_s']:.1f} s", flush=True)
    warm = runs[1:] or runs
    result = {
        "benchmark": "mission_kinematic",
        "scenario": args.scenario,
        "planner": args.planner,
        "repeat": args.repeat,
        "first_run_total_s": round(runs[0]["total_s"], 2),
        "median_warm": {k: round(statistics.median(r[k] for r in warm), 3) for k in runs[0]},
    }
    print(json.dumps(result, indent=2))
    print(f"\n{'figure':<14}{'median (warm)':>16}")
    for k, v in result["median_warm"].items():
        print(f"{k:<14}{v:>16.3f}")


if __name__ == "__main__":
    main()
