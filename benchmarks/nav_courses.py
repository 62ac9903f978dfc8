"""Navigation in the simulator (issue 7, paper section 3.4): seeded obstacle courses at
6.9 %, 20 % and 30 % impassable coverage, driven by the closed loop (rendered stereo,
perception, fused pose, D* with arcs, steering controller, laser bumper) in the
physics world.

Prints a table, or with --json one object:
- `heading_error_deg_6_9`: mean |heading - bearing to goal| over driving time at 6.9 %
  (target < 5 deg);
- `success_6_9`, `success_20`: goals reached with zero collisions (target >= 0.95);
- `success_30`: reported (the paper drove through 30 %);
- `drive_realtime_factor`: median mission seconds per wall second of the loop;
- `cycle_compute_ms`: median per-cycle compute, stereo excluded.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/nav_courses.py [--seeds 20] [--length-m 100]
        [--densities 0.069,0.2,0.3] [--workers 1] [--out DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sunsync.cli import parse_stereo_size
from sunsync.closed_loop import ClosedLoopConfig
from sunsync.nav_course import CourseSpec, aggregate, run_course
from sunsync.outputs import write_json_atomic

KEYS = {0.069: "6_9", 0.2: "20", 0.3: "30"}


def _run(args: tuple[CourseSpec, int]) -> dict[str, Any]:
    return run_course(*args)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--length-m", type=float, default=100.0)
    ap.add_argument("--densities", default="0.069,0.2,0.3")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="write each density's summary.json")
    ap.add_argument("--stereo-px", default="640x480", help="stereo resolution WxH")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    config = ClosedLoopConfig(stereo_size_px=parse_stereo_size(a.stereo_px))
    densities = [float(d) for d in a.densities.split(",")]
    result: dict[str, Any] = {"seeds": a.seeds, "length_m": a.length_m, "stereo_px": a.stereo_px}
    rtf: list[float] = []
    compute: list[float] = []
    for d in densities:
        spec = CourseSpec(d, a.length_m, config=config)
        jobs = [(spec, s) for s in range(a.seeds)]
        if a.workers > 1:
            with ProcessPoolExecutor(a.workers) as pool:
                rows = list(pool.map(_run, jobs))
        else:
            rows = [_run(j) for j in jobs]
        agg = aggregate(spec, rows)
        if a.out is not None:
            write_json_atomic(a.out / f"density_{d:g}" / "summary.json", agg)
        key = KEYS.get(round(d, 3), f"{d:g}".replace(".", "_"))
        result[f"success_{key}"] = agg["success_rate"]
        result[f"reached_{key}"] = agg["reached_rate"]
        result[f"collisions_{key}"] = agg["collisions"]
        result[f"heading_error_deg_{key}"] = agg["heading_error_deg"]
        result[f"covered_fraction_{key}"] = agg["covered_fraction_mean"]
        result[f"errors_{key}"] = agg["errors"]
        rtf += [r["realtime_factor"] for r in rows if "error" not in r]
        compute += [r["cycle_compute_ms_median"] for r in rows if r.get("cycle_compute_ms_median")]
    result["drive_realtime_factor"] = statistics.median(rtf) if rtf else None
    result["cycle_compute_ms"] = statistics.median(compute) if compute else None
    if a.json:
        print(json.dumps(result))
    else:
        print(f"{'figure':32s} {'measured':>10s}  target")
        targets = {
            "heading_error_deg_6_9": "< 5",
            "success_6_9": ">= 0.95",
            "success_20": ">= 0.95",
            "success_30": "report",
        }
        for k, v in result.items():
            text = "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))
            print(f"{k:32s} {text:>10s}  {targets.get(k, '')}")
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
