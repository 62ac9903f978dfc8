"""A picture of the physics world's laser: one planar scan seen from above, over
the true heightmap and the rocks near the rover (rocks are physics bodies
within 6 m of the rover, so that is the area shown).

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/laser_figure.py --out docs/laser_scan.png
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle
from sunsync.datasets.scenarios import load_scenario
from sunsync.sim.physics_world import PhysicsWorld
from sunsync.sim.tiles import TileSpec

from sunsync.outputs import write_bytes_atomic

VIEW_M = 7.0  # half-width of the picture around the rover


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/laser_scan.png"))
    ap.add_argument("--scenario", default="devon-2001")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument(
        "--boulder-fraction", type=float, default=0.05, help="more boulders than the default, "
        "so that the picture shows the scanner seeing them"
    )  # fmt: skip
    args = ap.parse_args()
    scenario = load_scenario(args.scenario)
    tiles = dataclasses.replace(TileSpec(), boulder_fraction=args.boulder_fraction)
    world = PhysicsWorld(scenario, args.seed, tiles=tiles, start_yaw_rad=np.radians(30.0))
    try:
        scan = world.laser_scan()
        angles, origin, dirs = world.laser_rays()
        x0, y0 = world.state().position_m[:2]
        ground = world.heightmap((float(x0), float(y0)), 2 * VIEW_M)
        rocks = world.rocks.subset(world.rocks.within((x0, y0), VIEW_M * 1.5))
    finally:
        world.close()
    ranges = np.asarray(scan.ranges_m, dtype=np.float64)
    hit = np.isfinite(ranges)
    points = origin + ranges[hit, None] * dirs[hit]

    fig, ax = plt.subplots(figsize=(7, 6.2), dpi=110)
    h = ground.elevation_m
    gx0, gy0 = ground.origin_xy_m
    extent = (
        gx0,
        gx0 + h.shape[1] * ground.cell_size_m,
        gy0,
        gy0 + h.shape[0] * ground.cell_size_m,
    )
    im = ax.imshow(h, origin="lower", extent=extent, cmap="gray", alpha=0.8)
    fig.colorbar(im, ax=ax, label="true ground height (m)", shrink=0.8)
    for (cx, cy, _), r, top in zip(rocks.centres_m, rocks.radii_m, rocks.heights_m, strict=True):
        colour = "tab:red" if top > 0.2 else "tab:orange"
        ax.add_patch(Circle((cx, cy), r, fill=False, color=colour, lw=1.2))
    ax.scatter(points[:, 0], points[:, 1], s=6, c="tab:blue", label="laser returns")
    ax.plot([origin[0]], [origin[1]], "k^", ms=9, label="laser (on the front axle)")
    ax.plot([], [], color="tab:red", label="rocks taller than 20 cm")
    ax.plot([], [], color="tab:orange", label="rocks under 20 cm")
    ax.set_xlim(x0 - VIEW_M, x0 + VIEW_M)
    ax.set_ylim(y0 - VIEW_M, y0 + VIEW_M)
    ax.set_aspect("equal")
    ax.set_xlabel("map x (m)")
    ax.set_ylabel("map y (m)")
    ax.set_title(
        f"{args.scenario}: one {np.degrees(angles[-1] - angles[0]):.0f} deg scan, "
        f"{hit.sum()} of {len(ranges)} beams return"
    )
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    write_bytes_atomic(args.out, buf.getvalue())
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
