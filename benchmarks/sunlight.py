"""Throughput of Sun positions and clear-sky flux, per body.

    .venv/bin/python benchmarks/sunlight.py [--times 90000] [--repeat 5]

One vectorised call per repeat at Haughton Crater (Earth) and a lunar south-pole
site (Moon), after a warm-up call that loads the kernels (reported apart).
Prints JSON, then a table of medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--times", type=int, default=90_000, help="times per call (a day at 1 s)")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    from sunsync.datasets.bodies import Body
    from sunsync.datasets.sunlight import Ephemeris, Site, clear_sky_irradiance

    t0_ns = 995_500_800 * 1_000_000_000  # 2001-07-19T00:00Z
    t_ns = t0_ns + np.arange(args.times, dtype=np.int64) * 1_000_000_000
    sites = {
        "earth": Site(Body.EARTH, 75.36, -89.68, 200.0),
        "moon": Site(Body.MOON, -89.9, 0.0, 0.0),
    }
    result: dict[str, dict[str, float]] = {}
    for name, site in sites.items():
        eph = Ephemeris()
        t = time.perf_counter()
        eph.sun_position(site, t_ns[:10])
        load_s = time.perf_counter() - t
        pos_s, flux_s = [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            pos = eph.sun_position(site, t_ns)
            pos_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            clear_sky_irradiance(site, t_ns, pos)
            flux_s.append(time.perf_counter() - t)
        med = statistics.median(pos_s)
        result[name] = {
            "kernel_load_s": round(load_s, 3),
            "sun_position_s": round(med, 3),
            "sun_position_us_per_time": round(med / args.times * 1e6, 2),
            "clear_sky_s": round(statistics.median(flux_s), 3),
        }
    print(
        json.dumps(
            {"benchmark": "sunlight", "times": args.times, "repeat": args.repeat, "median": result},
            indent=2,
        )
    )
    print(f"\n{'body':<8}{'load s':>10}{'position s':>12}{'us/time':>10}{'flux s':>10}")
    for name, r in result.items():
        print(
            f"{name:<8}{r['kernel_load_s']:>10.3f}{r['sun_position_s']:>12.3f}"
            f"{r['sun_position_us_per_time']:>10.2f}{r['clear_sky_s']:>10.3f}"
        )


if __name__ == "__main__":
    main()
