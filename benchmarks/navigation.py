"""Navigation figures of issue 7: D* speed, and fault handling at kinematic fidelity.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/navigation.py [--json] [--trials 5]
        [--changes 50] [--seed 0]

- `dstar_replan_speedup`, `dstar_initial_s`: from benchmarks/dstar.py (run as a child
  process with --changes; 1024 x 1024 cells of 0.4 m, a 400 m leg; see its docstring).
- `fault_detection_rate`: every fault kind of the injection timeline, `--trials` times
  each at a seeded random onset, injected into a kinematic drive on devon-2001; a trial
  counts when the health monitor raises the kind's fault within one monitor cycle of
  the first record that shows it, and the rover is in the fault table's mode and
  stopped-or-not as it says one cycle later. Also the median detection latency.
- `heading_error_deg_6_9`, `success_6_9`, `success_20`, `success_30`: null. They need
  obstacle courses in the physics simulator (`sunsync nav course`), which this work
  does not run; the navigation cycle is exercised in tests/navigation/test_cycle.py.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

NS = 1_000_000_000
# the topic period that carries each fault (s), and for a missing-record fault the
# rule's timeout (s): the first evidence is the next record after the onset, or the
# last record before it plus the timeout (health.py thresholds)
EVIDENCE = {
    "laser_obstacle": (0.5, None),
    "axle_limit": (0.5, None),
    "amplifier_current_limit": (0.5, None),
    "stereo_blinded": (1.0, None),
    "comm_outage": (1.0, None),
    "heartbeat_lost": (1.0, 2.5),
    "gps_dropout": (1.0, 3.0),
}


def evidence_s(kind: str, onset_s: float) -> float:
    """Mission time at which the records first show the fault."""
    period, timeout = EVIDENCE[kind]
    last = np.floor(onset_s / period + 1e-9) * period  # last record before the fault
    return float(last + (period if timeout is None else timeout))


def dstar_figures(changes: int, seed: int) -> dict[str, float]:
    script = Path(__file__).with_name("dstar.py")
    out = subprocess.run(
        [sys.executable, str(script), "--changes", str(changes), "--seed", str(seed)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out.splitlines()[0])  # type: ignore[no-any-return]


def fault_trials(trials: int, seed: int) -> dict[str, object]:
    from sunsync.datasets.injection import Fault, FaultKind, Timeline
    from sunsync.datasets.scenarios import load_scenario, load_terrain
    from sunsync.datasets.sunlight import Ephemeris
    from sunsync.datasets.sunlight.table import SunTable
    from sunsync.navigation.health import CYCLE_S
    from sunsync.planning.plan import Plan
    from sunsync.sim.kinematic import KinematicWorld

    from sunsync.onboard import Onboard, drive

    sc = load_scenario("devon-2001")
    dem = load_terrain(sc).dem
    t0 = sc.mission.start_window_open_ns + 18 * 3600 * NS
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 3600 * NS, step_s=60)
    s = np.arange(0.0, 80.01, 1.0)
    xy = np.column_stack([s, 0.2 * s])
    speed = np.full(len(s), 0.25)
    speed[-1] = 0.0
    t = t0 + np.round(s * np.hypot(1, 0.2) / 0.25 * NS).astype(np.int64)
    e = np.full(len(s), sc.rover.battery.capacity_wh)
    yaw = np.full(len(s), np.arctan(0.2))
    plan = Plan("bench", t, xy, yaw, speed, e, e * 0, e * 0, np.array([len(s) - 1]), 100.0)
    rng = np.random.default_rng(seed)
    rows = []
    for kind in FaultKind:
        for _ in range(trials):
            at_s = float(np.round(rng.uniform(20.0, 200.0), 1))  # DT_S-aligned onset
            timeline = Timeline(faults=(Fault(kind, at_s, 10.0, "navigator"),))
            world = KinematicWorld(
                sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(int(rng.integers(1 << 31))),
                timeline=timeline,
            )  # fmt: skip
            onboard = Onboard(sc, plan, None, world.frame, timeline)
            expect = {r.fault: r for r in onboard.monitor.rules}[kind.value]
            after: tuple[object, bool] | None = None
            raised_ns = None
            for chunk, _ in drive(world, onboard, t0 + 400 * NS, 10.0):
                if raised_ns is None:
                    hits = [e for e in onboard.events if e.rule.fault == kind.value and e.active]
                    raised_ns = hits[0].t_ns if hits else None
                if (
                    raised_ns is not None
                    and after is None
                    and chunk.t_end_ns >= raised_ns + CYCLE_S * NS
                ):
                    after = (onboard.autonomy.mode, onboard.autonomy.motion_allowed)
            evidence_ns = t0 + round(evidence_s(kind.value, at_s) * NS)
            latency = None if raised_ns is None else (raised_ns - evidence_ns) / NS
            mode_ok = after is not None and (
                (expect.demote_to is None or after[0] is expect.demote_to)
                and after[1] is not expect.stop
            )
            ok = latency is not None and 0.0 <= latency <= CYCLE_S + 1e-9 and mode_ok
            rows.append((kind.value, ok, latency))
    detected = [r for r in rows if r[1]]
    lat = [r[2] for r in rows if r[2] is not None]
    return {
        "fault_trials": len(rows),
        "fault_detection_rate": round(len(detected) / len(rows), 4),
        "fault_kinds": sorted({r[0] for r in rows}),
        "fault_latency_after_evidence_median_s": round(statistics.median(lat), 3) if lat else None,
        "fault_latency_after_evidence_max_s": round(max(lat), 3) if lat else None,
        "monitor_cycle_s": CYCLE_S,
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    ap.add_argument("--trials", type=int, default=5, help="injections per fault kind")
    ap.add_argument("--changes", type=int, default=50, help="D* cost changes (dstar.py)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    wall0 = time.perf_counter()
    d = dstar_figures(args.changes, args.seed)
    result: dict[str, object] = {
        "dstar_replan_speedup": d["dstar_replan_speedup"],
        "dstar_initial_s": d["dstar_initial_s"],
        "dstar_max_abs_err_vs_dijkstra": d["max_abs_err_vs_dijkstra"],
        **fault_trials(args.trials, args.seed),
        "heading_error_deg_6_9": None,  # needs physics-sim obstacle courses (not run)
        "success_6_9": None,
        "success_20": None,
        "success_30": None,
        "wall_s": None,
    }
    result["wall_s"] = round(time.perf_counter() - wall0, 1)
    if args.json:
        print(json.dumps(result))
        return
    print(f"{'figure':<42} {'value':>16}  target")
    targets = {
        "dstar_replan_speedup": ">= 20",
        "dstar_initial_s": "<= 0.5",
        "fault_detection_rate": "1.0 (within 1 cycle)",
        "heading_error_deg_6_9": "< 5 (physics sim)",
        "success_6_9": ">= 0.95 (physics sim)",
        "success_20": ">= 0.95 (physics sim)",
        "success_30": "report (physics sim)",
    }
    for key, value in result.items():
        if key == "fault_kinds":
            continue
        print(f"{key:<42} {value!s:>16}  {targets.get(key, '')}")


if __name__ == "__main__":
    main()
