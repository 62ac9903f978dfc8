"""Navigation in the simulator (issue 7, paper section 3.4): seeded obstacle courses at
6.9 %, 20 % and 30 % impassable coverage, driven by the closed loop (rendered stereo,
perception, fused pose, D* with arcs, steering controller, laser bumper) in the
physics world.

Prints a table, or with --json one object:
- `heading_error_deg_6_9`: mean |heading - bearing to goal| over driving time at 6.9 %
  (target < 5 deg);
- `truth_heading_error_deg_6_9`: the same along each course's shortest way round its
  boulders, known in full and pulled taut (`course_rocks.TruthWay`), weighted by the
  ways' lengths: what the courses allow, against which the navigator's is read;
- `success_6_9`, `success_20`: goals reached with zero collisions (target >= 0.95);
- `success_30`: reported (the paper drove through 30 %);
- `drive_realtime_factor`: median mission seconds per wall second of the loop;
- `cycle_compute_ms`: median per-cycle compute, stereo excluded.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/nav_courses.py [--seeds 20] [--length-m 100]
        [--densities 0.069,0.2,0.3] [--workers 1] [--out DIR] [--truth-only] [--json]

`--truth-only` draws the courses and reports their shortest ways without driving them
(about a second a course).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sunsync.datasets.scenarios import load_scenario

from sunsync.cli import parse_stereo_size
from sunsync.closed_loop import ClosedLoopConfig
from sunsync.nav_course import CourseSpec, aggregate, make_course, run_course
from sunsync.outputs import write_json_atomic

KEYS = {0.069: "6_9", 0.2: "20", 0.3: "30"}


def _run(args: tuple[CourseSpec, int]) -> dict[str, Any]:
    return run_course(*args)


def _truth(spec: CourseSpec, seeds: int, key: str) -> dict[str, Any]:
    """The courses' shortest ways: heading error (weighted by length) and lengths."""
    scenario = load_scenario(spec.scenario)
    courses = [make_course(scenario, spec, s) for s in range(seeds)]
    way = [c.truth_path_m for c in courses]
    heading = [c.truth_heading_error_deg for c in courses]
    return {
        f"truth_heading_error_deg_{key}": sum(h * w for h, w in zip(heading, way, strict=True))
        / sum(way),
        f"truth_heading_error_deg_max_{key}": max(heading),
        f"truth_path_m_median_{key}": statistics.median(way),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--length-m", type=float, default=100.0)
    ap.add_argument("--densities", default="0.069,0.2,0.3")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="write each density's summary.json")
    ap.add_argument("--stereo-px", default="640x480", help="stereo resolution WxH")
    ap.add_argument("--truth-only", action="store_true", help="the courses' shortest ways only")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    config = ClosedLoopConfig(stereo_size_px=parse_stereo_size(a.stereo_px))
    densities = [float(d) for d in a.densities.split(",")]
    result: dict[str, Any] = {"seeds": a.seeds, "length_m": a.length_m, "stereo_px": a.stereo_px}
    rtf: list[float] = []
    compute: list[float] = []
    for d in densities:
        spec = CourseSpec(d, a.length_m, config=config)
        key = KEYS.get(round(d, 3), f"{d:g}".replace(".", "_"))
        if a.truth_only:
            result.update(_truth(spec, a.seeds, key))
            continue
        jobs = [(spec, s) for s in range(a.seeds)]
        if a.workers > 1:
            with ProcessPoolExecutor(a.workers) as pool:
                rows = list(pool.map(_run, jobs))
        else:
            rows = [_run(j) for j in jobs]
        agg = aggregate(spec, rows)
        if a.out is not None:
            write_json_atomic(a.out / f"density_{d:g}" / "summary.json", agg)
        result[f"success_{key}"] = agg["success_rate"]
        result[f"reached_{key}"] = agg["reached_rate"]
        result[f"collisions_{key}"] = agg["collisions"]
        result[f"heading_error_deg_{key}"] = agg["heading_error_deg"]
        result[f"truth_heading_error_deg_{key}"] = agg["truth_heading_error_deg"]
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
