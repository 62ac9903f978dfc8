"""Lighting maps of a 1000 x 1000 DEM at 288 times (24 h at 5 min).

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/lighting.py [--cells 1001] [--times 288]
        [--repeat 3] [--brute-times 2] [--open3d]

A seeded synthetic polar terrain (5 m cells, so 1001 x 1001 over 5 km: one Sun
direction, 0.045 deg) at Haughton Crater (75.38 N) on 2001-07-19. Reports:

- compile_s: the first call (numba compile, or loading numba's on-disk cache,
  plus kernel load), apart; run with NUMBA_CACHE_DIR set to an empty folder
  to time a cold compile;
- lighting_s: `compute_lighting` end to end (ephemeris, tiles, sweep, normals),
  median of `--repeat` warm runs; shadow_sweep_s: the shadow sweep alone;
- brute_force_s_per_time: `brute_force_shadows` on `--brute-times` of the
  times, spread over the day, and brute_force_s_scaled = that x times (the
  reference is too slow to run at every time; the sample is said in the JSON);
- speedup: brute_force_s_scaled / shadow_sweep_s; and agreement on the sample;
- peak_rss_mb: resource.getrusage's maximum resident set size;
- with --open3d, the measured alternative: Open3D RaycastingScene occlusion
  rays from every cell centre (no curvature), per time and scaled.

The machine is shared (2 cores, other engineers' jobs): timings are noisy.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time

import numpy as np


def _open3d_per_time_s(dem, sun_enu: np.ndarray) -> tuple[float, float]:
    """(first call s, median warm s) of occlusion rays from every cell centre."""
    import open3d as o3d

    rows, cols = dem.shape
    xx, yy = dem.cell_centres_xy_m()
    vertices = np.stack([xx.ravel(), yy.ravel(), dem.elevation_m.ravel()], axis=1)
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.uint32)
    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(vertices.astype(np.float32))
    mesh.triangle.indices = o3d.core.Tensor(faces)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(mesh)
    lifted = vertices + np.array([0.0, 0.0, 0.01])  # off the surface by 1 cm
    times = []
    for k in range(4):
        rays = np.concatenate(
            [lifted, np.broadcast_to(sun_enu[k * 7 % len(sun_enu)], lifted.shape)], axis=1
        ).astype(np.float32)
        t = time.perf_counter()
        scene.test_occlusions(o3d.core.Tensor(rays)).numpy()
        times.append(time.perf_counter() - t)
    return times[0], statistics.median(times[1:])


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--cells", type=int, default=1001, help="cells per side (odd)")
    ap.add_argument("--times", type=int, default=288)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--brute-times", type=int, default=2)
    ap.add_argument("--open3d", action="store_true", help="also time Open3D raycasting")
    ap.add_argument(
        "--t0-unix-s",
        type=int,
        default=995_500_800,
        help="first time, Unix seconds (default 2001-07-19T00:00Z; 999_302_400 is "
        "2001-09-01, a low Sun at Haughton)",
    )
    ap.add_argument(
        "--body", choices=["earth", "moon"], default="earth", help="moon: 4 x 4 tiles over 5 km"
    )
    args = ap.parse_args()

    import numba
    from sunsync.datasets.bodies import Body
    from sunsync.datasets.lighting import (
        EdgeModel,
        brute_force_shadows,
        compute_lighting,
        sun_tiles,
        sweep_shadows,
    )
    from sunsync.datasets.sunlight import Ephemeris, Site
    from sunsync.datasets.terrain import SyntheticTerrainSpec, synthetic_polar_terrain

    cell_m = 5.0
    spec = SyntheticTerrainSpec(size_m=(args.cells - 1) * cell_m, cell_size_m=cell_m)
    if args.body == "earth":
        site = Site(Body.EARTH, 75.38, -89.68, 200.0)
    else:
        site = Site(Body.MOON, -89.45, 222.7, 0.0)  # near Shackleton's rim (assumed spot)
    dem = synthetic_polar_terrain(
        spec, np.random.default_rng(2001), site.body, site.latitude_deg, site.longitude_deg
    ).dem
    t0_ns = args.t0_unix_s * 1_000_000_000
    t_ns = t0_ns + np.arange(args.times, dtype=np.int64) * 300 * 1_000_000_000
    eph = Ephemeris()
    edge = EdgeModel("flat")

    t = time.perf_counter()
    compute_lighting(dem, site, t_ns[:2], eph, edge)
    compile_s = time.perf_counter() - t

    lighting_s, sweep_s = [], []
    maps = None
    for _ in range(args.repeat):
        maps = None  # free the previous run's 288 MB before the next
        t = time.perf_counter()
        maps = compute_lighting(dem, site, t_ns, eph, edge)
        lighting_s.append(time.perf_counter() - t)
    assert maps is not None
    # Peak so far: interpreter and libraries, kernels, and two maps at most
    # (one run's result being built while the previous is referenced).
    rss_after_lighting_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    tiles = sun_tiles(dem, site, t_ns, eph)
    for _ in range(args.repeat):
        t = time.perf_counter()
        del_me = sweep_shadows(dem, tiles.directions, tiles.bounds, edge, site.body)
        sweep_s.append(time.perf_counter() - t)
        del del_me

    sample = np.linspace(0, args.times - 1, args.brute_times).round().astype(int)
    brute_s, differ = [], []
    for k in sample:
        t = time.perf_counter()
        per_cell = np.empty((*dem.shape, 3))
        for (i0, i1, j0, j1), sun in zip(tiles.bounds, tiles.directions[k], strict=True):
            per_cell[i0:i1, j0:j1] = sun
        reference = brute_force_shadows(dem, per_cell, edge, site.body)
        brute_s.append(time.perf_counter() - t)
        differ.append(float(np.mean(reference != maps.shadowed[k])))
    brute_per_time = statistics.mean(brute_s)
    sweep_med = statistics.median(sweep_s)
    result: dict[str, object] = {
        "benchmark": "lighting",
        "body": args.body,
        "dem_cells": list(dem.shape),
        "cell_size_m": cell_m,
        "times": args.times,
        "t0_unix_s": args.t0_unix_s,
        "tiles": tiles.n_tiles,
        "numba_threads": numba.get_num_threads(),
        "repeat": args.repeat,
        "compile_s": round(compile_s, 2),
        "lighting_s_median": round(statistics.median(lighting_s), 2),
        "lighting_s_runs": [round(v, 2) for v in lighting_s],
        "shadow_sweep_s_median": round(sweep_med, 2),
        "brute_force_sample_times": [int(k) for k in sample],
        "brute_force_s_per_time": round(brute_per_time, 2),
        "brute_force_s_scaled": round(brute_per_time * args.times, 1),
        "brute_force_note": f"timed on {len(sample)} of {args.times} times, scaled by {args.times}",
        "speedup_vs_brute_force": round(brute_per_time * args.times / sweep_med, 1),
        "cells_differing_from_brute_force": [round(v, 5) for v in differ],
        "shadowed_fraction": round(float(maps.shadowed.mean()), 4),
        "peak_rss_mb_after_lighting_runs": round(rss_after_lighting_mb, 1),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "peak_rss_note": "whole process (ru_maxrss), incl. the brute force and Open3D runs",
        "target": "lighting_s <= 30 and speedup >= 50",
        "machine_note": "2 shared cores, other jobs running: timings are noisy",
    }
    if args.open3d:
        first, warm = _open3d_per_time_s(dem, tiles.sun_enu)
        result["open3d_first_call_s"] = round(first, 2)
        result["open3d_s_per_time"] = round(warm, 3)
        result["open3d_s_scaled"] = round(warm * args.times, 1)
    print(json.dumps(result, indent=2))
    print(f"\n{'what':<34}{'value':>14}")
    for name in (
        "compile_s",
        "lighting_s_median",
        "shadow_sweep_s_median",
        "brute_force_s_per_time",
        "brute_force_s_scaled",
        "speedup_vs_brute_force",
        "peak_rss_mb_after_lighting_runs",
        "peak_rss_mb",
        "open3d_s_per_time",
        "open3d_s_scaled",
    ):
        if name in result:
            print(f"{name:<34}{result[name]!s:>14}")


if __name__ == "__main__":
    main()
