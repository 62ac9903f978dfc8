"""The TEMPEST issue's figures in one report: lighting (benchmarks/lighting.py) and
planning and replanning on devon-2001 (benchmarks/tempest.py), each run in its own
process so that peak memory is measured per part.

    .venv/bin/python benchmarks/planning.py [--json] [--repeat 3]

Prints the combined JSON object (with --json, only that), then a table. Medians of
`--repeat` warm runs; compile times are reported apart by the two scripts.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent


def _run(script: str, *args: str) -> dict[str, Any]:
    out = subprocess.run(
        [sys.executable, str(HERE / script), *args], check=True, capture_output=True, text=True
    ).stdout
    decoder = json.JSONDecoder()
    start = out.index("{")
    payload, _ = decoder.raw_decode(out[start:])
    return dict(payload)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    light = _run("lighting.py", "--repeat", str(args.repeat))
    plan = _run("tempest.py", "--repeat", str(args.repeat))
    result = {
        "benchmark": "planning",
        "lighting_s": light["lighting_s_median"],
        "lighting_speedup_vs_bruteforce": light["speedup_vs_brute_force"],
        "lighting_brute_force_note": light["brute_force_note"],
        "lighting_compile_s": light["compile_s"],
        "plan_s": plan["plan_s_median"],
        "replan_s": plan["replan_in_corridor_s_median"],
        "replan_off_corridor_s": plan["replan_off_corridor_s_median"],
        "plan_compile_s": plan["compile_s"],
        "states_expanded": plan["states_expanded"],
        "peak_rss_mib": {"lighting": light["peak_rss_mb"], "planning": plan.get("peak_rss_mb")},
        "battery_start_wh": plan["battery_start_wh"],
        "battery_end_wh": plan["battery_end_wh"],
        "battery_min_wh": plan["battery_min_wh"],
        "reserve_wh": plan["reserve_wh"],
        "baseline_required_initial_wh": plan["baseline_required_initial_wh"],
        "growth": plan.get("growth"),
        "parts": {"lighting": light, "tempest": plan},
    }
    print(json.dumps(result, indent=None if args.json else 2))
    if args.json:
        return
    print(f"\n{'figure':<34}{'measured':>14}  target")
    rows = [
        ("lighting_s (1001^2 x 288)", result["lighting_s"], "<= 30 s"),
        ("lighting speedup vs brute force", result["lighting_speedup_vs_bruteforce"], ">= 50x"),
        ("plan_s (devon-2001, 24 h window)", result["plan_s"], "<= 10 s"),
        ("replan_s (mid-circuit)", result["replan_s"], "<= 1 s"),
        (
            "battery end / start (Wh)",
            f"{result['battery_end_wh']:.0f}/{result['battery_start_wh']:.0f}",
            "end >= start",
        ),
        (
            "battery min / reserve (Wh)",
            f"{result['battery_min_wh']:.0f}/{result['reserve_wh']:.0f}",
            "min > reserve",
        ),
    ]
    for name, value, target in rows:
        print(f"{name:<34}{value!s:>14}  {target}")


if __name__ == "__main__":
    main()
