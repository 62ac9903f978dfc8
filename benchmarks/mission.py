"""Issue 8's figure table for one mission: circuit length, battery start / end /
minimum against the reserve, autonomous share, collisions, ATE, wall time and x real
time, peak memory and bag size, each with its target and pass / FAIL.

    .venv/bin/python benchmarks/mission.py [--fidelity kinematic|physics]
        [--scenario devon-2001] [--seed N] [--inject T.toml] [--duration-h H]
        [--max-legs N] [--out DIR] [--json]
    .venv/bin/python benchmarks/mission.py --summary DIR/summary.json [--json]

Runs the real mission (`sunsync.mission.run_mission`, planning included) once in this
process; wall time is measured around it (imports excluded), peak memory is the
summary's `peak_rss_bytes` (the process and its stereo worker). `--duration-h` /
`--max-legs` run a physics slice (the wall-time target then scales with the slice's
mission time). `--summary FILE` tabulates a mission run earlier, with the wall time
its summary gives: a 24 h physics run takes hours, so run `sunsync mission run
--fidelity physics --out DIR` and then `--summary DIR/summary.json`. With `--json` it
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
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def run(args: argparse.Namespace, out_dir: Path) -> dict[str, Any]:
    from sunsync.datasets.injection import load_timeline

    from sunsync.mission import Fidelity, run_mission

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
    return tabulate(summary, wall_s, timeline)


def tabulate(summary: dict[str, Any], wall_s: float, timeline: Any = None) -> dict[str, Any]:
    """The table for `summary` (with `timeline`'s replanning rows), and the summary."""
    from sunsync.mission_targets import figure_rows

    peak = summary.get("peak_rss_bytes")  # the mission's own process and stereo worker
    rows = figure_rows(summary, wall_s, peak)
    if timeline is not None:
        rows += replan_rows(summary, bool(timeline.delays), bool(timeline.operator))
    return {
        "benchmark": "mission",
        "scenario": summary["scenario"],
        "fidelity": summary["fidelity"],
        "seed": summary["seed"],
        "wall_s": round(wall_s, 2),
        "peak_rss_bytes": peak,
        "rows": [r.as_dict() for r in rows],
        "all_passed": all(r.passed is not False for r in rows),
        "summary": summary,
    }


def read_summary(path: Path) -> dict[str, Any]:
    """A mission's summary.json, for the table of a run made earlier (its own wall_s)."""
    from sunsync.datasets.errors import SunsyncError

    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise SunsyncError(f"{path}: cannot read a mission summary ({exc})") from None
    missing = [k for k in ("scenario", "fidelity", "wall_s", "distance_m") if k not in summary]
    if missing:
        raise SunsyncError(
            f"{path}: field {missing[0]} missing; pass the summary.json of `sunsync mission run`"
        )
    return summary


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
    ap.add_argument(
        "--summary",
        type=Path,
        default=None,
        help="tabulate this mission's summary.json instead of running one (a physics run "
        "takes hours: `sunsync mission run --fidelity physics --out DIR` first)",
    )
    args = ap.parse_args()
    from sunsync.datasets.errors import SunsyncError

    from sunsync.mission_targets import FigureRow, format_rows

    try:
        if args.summary is not None:
            summary = read_summary(args.summary)
            table = tabulate(summary, float(summary["wall_s"]))
        elif args.out is not None:
            table = run(args, args.out)
        else:
            with tempfile.TemporaryDirectory() as d:
                table = run(args, Path(d) / "mission")
    except SunsyncError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    if args.json:
        print(json.dumps(table, indent=2))
        return
    s = table["summary"]
    print(
        f"{s['scenario']} ({s['fidelity']}, seed {s['seed']}): {s['duration_s'] / 3600:.2f} h "
        f"of mission time, {table['wall_s']:.1f} s wall; stages (s): {s['stage_wall_s']}\n"
    )
    print(format_rows([FigureRow(**r) for r in table["rows"]]))


if __name__ == "__main__":
    main()
