"""Issue 8's figure table for one mission: circuit length, battery start / end /
minimum against the reserve, autonomous share, collisions, ATE, wall time and x real
time, peak memory and bag size, each with its target and pass / FAIL.

    .venv/bin/python benchmarks/mission.py [--fidelity kinematic|physics]
        [--scenario devon-2001] [--seed N] [--inject T.toml] [--duration-h H]
        [--max-legs N] [--out DIR] [--json]

Runs the real mission (`sunsync.mission.run_mission`, planning included) once in this
process; wall time is measured around it (imports excluded), peak memory is this
process's maximum resident set. `--duration-h` / `--max-legs` run a physics slice
(the wall-time target then scales with the slice's mission time). With `--json` it
prints one JSON object: the rows, and the mission's summary.json.

With an injected timeline the table also checks issue 8's replanning figures: the
executive replanned (>= 1 replan after a delay), no operator command, and the driven
distance against the plans' (info). The second experiment with its 3-hour delay:

    .venv/bin/python benchmarks/mission.py --scenario devon-2001-long \
        --inject examples/inject/delay-3h.toml
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def run(args: argparse.Namespace, out_dir: Path) -> dict[str, Any]:
    from sunsync.datasets.injection import load_timeline

    from sunsync.mission import Fidelity, run_mission
    from sunsync.mission_targets import figure_rows

    timeline = load_timeline(args.inject) if args.inject else None
    extra: dict[str, Any] = {}
    if args.duration_h is not None:
        extra["duration_h"] = args.duration_h
    if args.max_legs is not None:
        extra["max_legs"] = args.max_legs
    t0 = time.perf_counter()
    summary = run_mission(
        args.scenario,
        out_dir,
        Fidelity(args.fidelity),
        seed=args.seed,
        timeline=timeline,
        **extra,
    ).summary
    wall_s = time.perf_counter() - t0
    peak_rss_bytes = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    rows = figure_rows(summary, wall_s, peak_rss_bytes)
    if timeline is not None:
        rows += replan_rows(summary, bool(timeline.delays), bool(timeline.operator))
    return {
        "benchmark": "mission",
        "scenario": args.scenario,
        "fidelity": args.fidelity,
        "seed": summary["seed"],
        "wall_s": round(wall_s, 2),
        "peak_rss_bytes": peak_rss_bytes,
        "rows": [r.as_dict() for r in rows],
        "all_passed": all(r.passed is not False for r in rows),
        "summary": summary,
    }


def replan_rows(summary: dict[str, Any], delayed: bool, scripted: bool) -> list[Any]:
    """Issue 8's "replanned automatically" figures for a run with an injected timeline
    (`delayed`: it holds the rover; `scripted`: it scripts operator commands)."""
    from sunsync.mission_targets import FigureRow

    s = summary
    driven_m = float(s["distance_m"])
    planned_m = float(s["plan"]["distance_m"])  # the first plan's whole circuit
    return [
        FigureRow(
            "replans",
            s["replans"],
            "",
            ">= 1 (a delay was injected)" if delayed else "(info: no delay injected)",
            bool(s["replans"] >= 1) if delayed else None,
        ),
        FigureRow(
            "operator commands",
            s["operator_commands"],
            "",
            "(info: the timeline scripts the operator)" if scripted else "0 (nobody acted)",
            None if scripted else bool(s["operator_commands"] == 0),
        ),
        FigureRow(
            "distance driven / first plan's",
            round(driven_m / planned_m, 3) if planned_m > 0 else None,
            "",
            f"(info: first plan {planned_m:.0f} m; a replan changes the route)",
            None,
        ),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--fidelity", default="kinematic", choices=["kinematic", "physics"])
    ap.add_argument("--scenario", default="devon-2001")
    ap.add_argument("--seed", type=int, default=None, help="default: the scenario's")
    ap.add_argument("--inject", type=Path, default=None, help="a fault/delay timeline TOML")
    ap.add_argument("--duration-h", type=float, default=None, help="physics: stop after H h")
    ap.add_argument("--max-legs", type=int, default=None, help="physics: stop after N legs")
    ap.add_argument("--out", type=Path, default=None, help="keep the outputs here (new dir)")
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    args = ap.parse_args()
    from sunsync.datasets.errors import SunsyncError

    from sunsync.mission_targets import FigureRow, format_rows

    try:
        if args.out is not None:
            result = run(args, args.out)
        else:
            with tempfile.TemporaryDirectory() as d:
                result = run(args, Path(d) / "mission")
    except SunsyncError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    if args.json:
        print(json.dumps(result, indent=2))
        return
    s = result["summary"]
    print(
        f"{s['scenario']} ({s['fidelity']}, seed {s['seed']}): {s['duration_s'] / 3600:.2f} h "
        f"of mission time, {result['wall_s']:.1f} s wall; stages (s): {s['stage_wall_s']}\n"
    )
    print(format_rows([FigureRow(**r) for r in result["rows"]]))


if __name__ == "__main__":
    main()
