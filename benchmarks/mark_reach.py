"""How far the navigator's impassable marks reach past the boulders (issue 7's 20 %
failures): the course grid after a driven obstacle course, against the course's true
rocks that a wheel may not touch.

The navigator grows its walls by a fixed `closed_loop.cspace_growth_m`: the half-width
plus the clearance, less the patch's reach, which the marks are counted on to cover.
Marks that reach less than that past a boulder let the body touch it; marks that reach
more close gaps the rover fits through. This prints, per course and over all, the
fraction of the grid's seen cells (certainty at least `impassable_certainty`) that are
marked impassable, by distance band from the nearest boulder's bounding disc (band 0:
under a disc; then one 0.25 m cell per band, centre to centre).

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/mark_reach.py [--density-fraction 0.2]
        [--seeds 0,4,7] [--length-m 100] [--workers 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from scipy.ndimage import distance_transform_edt
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.sim.rocks import Rocks

from sunsync.closed_loop import ClosedLoop, ClosedLoopConfig, cspace_growth_m
from sunsync.course_rocks import covered_raster
from sunsync.nav_course import CourseSpec, make_course, world_boulders

BANDS = 7  # under a disc, then six cells out (1.5 m)


def reach(spec: CourseSpec, seed: int) -> dict[str, Any]:
    """Drive course `seed`; count the grid's seen and marked cells per distance band."""
    scenario = load_scenario(spec.scenario)
    course = make_course(scenario, spec, seed)
    cfg = spec.config
    loop = ClosedLoop(scenario, seed, course.start_xy_m, 0.0, course.goal_xy_m, cfg, course.rocks)
    try:
        result = loop.run()
        grid = loop.grid
        cell = grid.cell_m
        size = (grid.shape[1] * cell, grid.shape[0] * cell)
        dem = load_terrain(scenario).dem
        own = world_boulders(dem, spec, seed, course.start_xy_m, grid.origin_xy_m, size)
        boulders = Rocks.concatenate([course.rocks, own])
        under = covered_raster(boulders, grid.origin_xy_m, size, cell)
        band = np.rint(distance_transform_edt(~under, sampling=cell) / cell)
        band = np.minimum(band, BANDS).astype(np.int64)  # the last band: farther
        seen = grid.certainty >= cfg.impassable_certainty
        marked = (np.isinf(grid.cost) & seen) | grid.laser_blocked
        return {
            "seed": seed,
            "reached": result.reached,
            "collisions": result.collisions,
            "seen": np.bincount(band[seen], minlength=BANDS + 1).tolist(),
            "marked": np.bincount(band[seen & marked], minlength=BANDS + 1).tolist(),
        }
    finally:
        loop.close()


def _run(args: tuple[CourseSpec, int]) -> dict[str, Any]:
    return reach(*args)


def fractions(rows: list[dict[str, Any]]) -> list[float | None]:
    seen = np.sum([r["seen"] for r in rows], axis=0)
    marked = np.sum([r["marked"] for r in rows], axis=0)
    return [float(m / s) if s else None for m, s in zip(marked, seen, strict=True)]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density-fraction", type=float, default=0.2)
    ap.add_argument("--seeds", default="0,4,7", help="comma-separated course seeds")
    ap.add_argument("--length-m", type=float, default=100.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    cfg = ClosedLoopConfig()
    spec = CourseSpec(a.density_fraction, a.length_m, config=cfg)
    jobs = [(spec, int(s)) for s in a.seeds.split(",")]
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as pool:
            rows = list(pool.map(_run, jobs))
    else:
        rows = [_run(j) for j in jobs]
    cell = cfg.traversability.cell_m
    scenario = load_scenario(spec.scenario)
    out: dict[str, Any] = {
        "density_fraction": a.density_fraction,
        "band_m": [round(k * cell, 3) for k in range(BANDS)] + [f">{(BANDS - 1) * cell:g}"],
        "patch_reach_m": cfg.traversability.patch_reach_m,
        "wall_growth_m": cspace_growth_m(scenario, cfg),
        "marked_fraction": fractions(rows),
        "courses": [dict(r, marked_fraction=fractions([r])) for r in rows],
    }
    if a.json:
        print(json.dumps(out))
    else:
        print(f"patch reach {out['patch_reach_m']} m, walls grown {out['wall_growth_m']:.2f} m")
        head = "".join(f"{b!s:>7}" for b in out["band_m"])
        print(f"{'course':>8} {head}")
        for r in [*out["courses"], {"seed": "all", "marked_fraction": out["marked_fraction"]}]:
            text = "".join(
                f"{'-':>7}" if f is None or math.isnan(f) else f"{f:7.2f}"
                for f in r["marked_fraction"]
            )
            print(f"{r['seed']!s:>8} {text}")
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
