"""Physics-world benchmark: the paper's field characterisation (section 3.1,
Table 4) and the simulator's speed and memory.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/sim.py [--json] [--quick]

Characterisation (terrain like the paper's: compacted soil, rocks under 20 cm):
Table 4's eight arc transitions at 0.3 m/s, four independent sets; straight drives
(dGPS track about its fitted line, several seeds); arcs of 2.5-20 m radius for one circle (radius
fitted to the dGPS track). Performance: a fixed command with the laser at 5 Hz,
with and without stereo at 1.5 Hz (320 x 240 and 640 x 480; the pair renders in a
worker process, `sim.stereo_worker`, overlapping the physics); parked (power
integration only); peak RSS and its slope over a drive across tiles.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from typing import Any

import numpy as np
from sunsync.datasets.scenarios import load_scenario

from sunsync.sim_characterise import (
    arc_radius_errors_pct,
    paper_terrain,
    steering_transitions,
    straight_track_errors_m,
)
from sunsync.sim_drive import DriveLeg, DriveOptions, run_drive


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def characterisation(quick: bool) -> dict[str, Any]:
    """Table 4 is driven as four independent sets of its eight transitions (world seeds
    1-8: each set drives its two sequences on seeds s and s + 1), as the straight
    drives use four seeds: one set's mean hangs on whether a rock knocks a front wheel
    during a transition (seed 1: one transition 8.8 deg off, the set's mean 1.31 deg)."""
    sc = load_scenario("devon-2001")
    sets = (1,) if quick else TRANSITION_SEEDS
    per_set = [steering_transitions(sc, s, leg_s=20.0) for s in sets]
    tr = [t for transitions in per_set for t in transitions]
    taus = [t.fit.time_constant_s for t in tr]
    errs = [float(np.degrees(t.steady_state_error_rad)) for t in tr]
    set_errs = [
        float(np.mean([np.degrees(t.steady_state_error_rad) for t in transitions]))
        for transitions in per_set
    ]
    seeds = (1, 2) if quick else (1, 2, 3, 4)
    straight = [float(100 * straight_track_errors_m(sc, s, 90.0).mean()) for s in seeds]
    radii = (2.5, -5.0) if quick else (2.5, -2.5, 5.0, -5.0, 10.0, -10.0, 20.0, -20.0)
    arcs = arc_radius_errors_pct(sc, 1, radii_m=radii)
    return {
        "time_constants_s": taus,
        "time_constant_s_mean": float(np.mean(taus)),
        "steady_state_errors_deg": errs,
        "steady_state_error_deg": float(np.mean(errs)),
        "steady_state_error_deg_median": float(np.median(errs)),
        "transition_seeds": list(sets),
        "steady_state_error_deg_per_set": set_errs,
        "straight_track_error_cm_per_seed": straight,
        "straight_track_error_cm_mean": float(np.mean(straight)),
        "arc_radii_m": list(radii),
        "arc_radius_errors_pct": [float(e) for e in arcs],
        "arc_radius_error_pct_mean": float(np.mean(np.abs(arcs))),
    }


TRANSITION_SEEDS = (1, 3, 5, 7)


def drive_factor(duration_s: float, stereo_px: tuple[int, int] | None) -> tuple[float, list[float]]:
    """Real-time factor of a straight drive (world built before the clock starts is
    not counted: the factor is simulated seconds per wall second of driving)."""
    sc = load_scenario("devon-2001")
    opts = DriveOptions(
        stereo_rate_hz=1.5 if stereo_px else 0.0,
        stereo_size_px=stereo_px or (320, 240),
        tiles=paper_terrain().tiles,
    )
    run_drive(sc, [DriveLeg(np.inf, 0.3, 2.0)], 5, opts)  # warm: imports, numba caches
    trace = run_drive(sc, [DriveLeg(np.inf, 0.3, duration_s)], 5, opts)
    return duration_s / (trace.wall_s - trace.setup_s), trace.stereo_ms


def parked_factor(duration_s: float) -> float:
    """Parked: no physics; the power-system truth integrated at 1 Hz."""
    from sunsync.datasets.sunlight import Ephemeris
    from sunsync.datasets.sunlight.table import SunTable
    from sunsync.sim.power_truth import PowerTruth

    sc = load_scenario("devon-2001")
    t0_ns = sc.mission.start_window_open_ns
    end_ns = t0_ns + round(duration_s * 1e9)
    sun = SunTable.build(Ephemeris(), sc.site, t0_ns, end_ns)
    truth = PowerTruth(sc, sun, t0_ns)
    t = t0_ns + np.arange(1, round(duration_s) + 1, dtype=np.int64) * 1_000_000_000
    n = len(t)
    pos = np.tile([919.0, -919.0, 15.0], (n, 1))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    zeros = np.zeros((n, 4))
    tic = time.perf_counter()
    for chunk in np.array_split(np.arange(n), max(n // 3600, 1)):  # an hour at a time
        series = truth.step(t[chunk], pos[chunk], quat[chunk], zeros[chunk], zeros[chunk])
        truth.records(series)
    return duration_s / (time.perf_counter() - tic)


def memory_slope(duration_s: float) -> dict[str, float]:
    """Peak RSS over a straight drive across tiles, and its growth per km after the
    first tile change."""
    sc = load_scenario("devon-2001")
    samples: list[tuple[float, float]] = []

    def progress(t_s: float) -> None:
        samples.append((t_s, rss_mib()))

    trace = run_drive(sc, [DriveLeg(np.inf, 0.3, duration_s)], 6, DriveOptions(), progress=progress)
    t = np.array([s[0] for s in samples])
    m = np.array([s[1] for s in samples])
    late = t > min(120.0, duration_s / 2)
    slope = float(np.polyfit(t[late] * 0.3 / 1000.0, m[late], 1)[0]) if late.sum() > 3 else 0.0
    peak = float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    worker = float(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0)
    return {
        "peak_rss_mib": peak,
        # the stereo worker processes of the drives above (the largest one's peak), and
        # the bound on a drive's total: this process's peak plus that worker's
        "peak_rss_mib_stereo_worker": worker,
        "peak_rss_mib_with_worker": peak + worker,
        "rss_slope_mib_per_km": slope,
        "memory_drive_m": duration_s * 0.3,
        "memory_drive_tiles_loaded": float(trace.tile_loads),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="fewer seeds, radii and seconds")
    args = parser.parse_args()
    result: dict[str, Any] = {}
    result.update(characterisation(args.quick))
    rtf, _ = drive_factor(60.0 if args.quick else 120.0, None)
    result["drive_realtime_factor_laser_only"] = rtf
    try:
        rtf_qvga, ms_qvga = drive_factor(30.0 if args.quick else 60.0, (320, 240))
        rtf_vga, ms_vga = drive_factor(30.0 if args.quick else 60.0, (640, 480))
        result["drive_realtime_factor"] = rtf_qvga
        result["drive_realtime_factor_vga"] = rtf_vga
        result["stereo_render_ms"] = float(np.median(ms_vga))
        result["stereo_render_ms_qvga"] = float(np.median(ms_qvga))
    except ImportError:  # no renderer in this tree
        result["drive_realtime_factor"] = rtf
        result["drive_realtime_factor_vga"] = None
        result["stereo_render_ms"] = None
    result["parked_realtime_factor"] = parked_factor(6 * 3600.0)
    result.update(memory_slope(300.0 if args.quick else 900.0))
    if args.json:
        print(json.dumps(result))
        return
    rows = [
        ("time constant, mean (s)", "3.31 +/- 25 %", result["time_constant_s_mean"]),
        ("steady-state axle error (deg)", "0.1 - 1", result["steady_state_error_deg"]),
        ("straight track error, mean (cm)", "3 - 10", result["straight_track_error_cm_mean"]),
        ("arc radius error, mean |%|", "0.3 - 3", result["arc_radius_error_pct_mean"]),
        ("drive x real time (stereo 320x240)", ">= 30", result["drive_realtime_factor"]),
        ("drive x real time (stereo 640x480)", "report", result["drive_realtime_factor_vga"]),
        ("drive x real time (laser only)", "-", result["drive_realtime_factor_laser_only"]),
        ("parked x real time", ">= 1000", result["parked_realtime_factor"]),
        ("peak RSS (MiB)", "<= 3072", result["peak_rss_mib"]),
        ("peak RSS + stereo worker's (MiB)", "<= 3072", result["peak_rss_mib_with_worker"]),
        ("RSS slope (MiB/km)", "~0", result["rss_slope_mib_per_km"]),
        ("stereo pair 640x480 (ms)", "report", result["stereo_render_ms"]),
    ]
    print(f"{'figure':38s} {'target':>14s} {'measured':>10s}")
    for name, target, value in rows:
        shown = "n/a" if value is None else f"{value:10.3g}"
        print(f"{name:38s} {target:>14s} {shown:>10s}")


if __name__ == "__main__":
    main()
