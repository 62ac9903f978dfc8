"""Perception figures: cycle time, and accuracy on simulator renders with exact depth.

    benchmarks/perception.py [--json] [--frames N] [--figure PATH]

- `cycle_ms_vga`, `cycle_ms_qvga`: stereo (rectify, SGBM, filters, reprojection, map
  transform, Open3D voxel cloud) plus one traversability update, median wall time over
  frames, one core (cv2.setNumThreads(1), OMP_NUM_THREADS=1). Targets 66 ms and 20 ms.
  `cycle_cpu_ms_*` is the same cycle's process CPU time (what it costs the core when
  other processes share the machine; `load_average_1min` says how busy it was).
- On `sim.camera` renders (640 x 480, the paper's 60 deg / 20 cm pair, 30 deg down,
  1.5 m up; the same figures at 320 x 240 carry the suffix `_qvga`) of a benchmark
  terrain of hills (0-25 deg) and scattered rocks and boulders (`sim.rocks`), one
  fresh map per frame, over *visible* patches (centre in the left image, 1-7 m
  horizontal distance from the camera, not occluded in the true depth image):
  - `recall_impassable`: patches whose truth is impassable (a rock >= 30 cm inside
    the patch, or a true slope >= 17 deg) marked impassable (target >= 0.99);
  - `false_impassable`: clearly passable truth (obstacles <= 15 cm, slope <= 12 deg)
    marked impassable (target <= 0.05);
  - `slope_rmse_deg`: estimated vs true patch slope (the same plane fit on the true
    ground, rocks excluded) on visible patches with no rock over 5 cm (target 1.5);
  - `range_error_7m_m`: RMS z-depth error of pixels whose true depth is 6.75-7.25 m
    (the paper: about 15 cm resolution at 7 m).
- `--figure`: a PNG of the traversability map over the left stereo view (Fig. 12).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy/open3d load: one core

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.ndimage import maximum_filter

SUN_ENU = np.array([-0.6, -0.5, 0.35])  # low Sun behind-left of the view (no blinding)


@dataclass(frozen=True, eq=False)
class Scene:
    dem: object
    rocks: object
    world: object  # sim.raycast.WorldScene


def bench_dem(rng: np.random.Generator, size_m: float = 48.0, cell_m: float = 0.1) -> object:
    """Hills and ramps whose slopes span 0 to ~25 deg, plus the simulator's small-scale
    ground detail left out (so the true patch slope is the hills')."""
    from sunsync.datasets.bodies import Body
    from sunsync.datasets.terrain import Dem, local_crs

    n = round(size_m / cell_m) + 1
    ax = np.arange(n) * cell_m - size_m / 2
    xx, yy = np.meshgrid(ax, ax)
    z = np.zeros_like(xx)
    for _ in range(10):
        cx, cy = rng.uniform(-size_m / 2, size_m / 2, 2)
        sigma = rng.uniform(2.0, 5.0)
        z += (
            rng.uniform(-1.0, 1.0)
            * sigma
            * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * sigma**2))
        )
    crs = local_crs(Body.EARTH, 75.4, -89.7).to_wkt()
    return Dem(z, cell_m, (-size_m / 2, -size_m / 2), crs, np.zeros(z.shape, bool))


def build_scene(seed: int) -> Scene:
    from sunsync.sim.raycast import WorldScene, rock_meshes
    from sunsync.sim.rocks import scatter_rocks

    rng = np.random.default_rng(seed)
    dem = bench_dem(rng)
    rocks = scatter_rocks(
        dem, rng, 0.25, boulder_fraction=0.12, keep_clear_xy_m=(0.0, 0.0), keep_clear_radius_m=1.0
    )
    return Scene(dem, rocks, WorldScene.build(dem, rock_meshes(rocks)))


def camera_pose(scene: Scene, x_m: float, y_m: float, yaw_rad: float, rig: object) -> np.ndarray:
    """T_map_left: the front axle level at the ground's height + 0.33 m, yawed."""
    from sunsync.sim.camera import T_mast_cameras

    z = float(scene.dem.elevation_at(np.array([x_m]), np.array([y_m]))[0]) + 0.33
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    T_axle = np.eye(4)
    T_axle[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T_axle[:3, 3] = [x_m, y_m, z]
    return T_axle @ T_mast_cameras(rig)[0]


def frame_poses(n: int, rng: np.random.Generator) -> list[tuple[float, float, float]]:
    return [
        (float(rng.uniform(-12, 12)), float(rng.uniform(-12, 12)), float(rng.uniform(0, 2 * np.pi)))
        for _ in range(n)
    ]


def truth_grids(scene: Scene, grid: object) -> tuple[np.ndarray, np.ndarray]:
    """Per grid cell, for the patch centred on it: true slope (rad; the slope patch's
    plane fit on the true ground, 5 cm samples), true obstacle height (m; the highest rock
    surface above the ground inside the patch, by vertical rays)."""
    from sunsync.perception.patch_fit import patch_metrics

    p = grid.params
    step = 0.05
    n = round(grid.shape[0] * p.cell_m / step)
    ax = (np.arange(n) + 0.5) * step
    lx, ly = (a.ravel() for a in np.meshgrid(ax, ax))
    x, y = lx + grid.origin_xy_m[0], ly + grid.origin_xy_m[1]
    ground = scene.dem.elevation_at(x, y)
    ok = np.isfinite(ground)
    truth = patch_metrics(
        np.column_stack([lx[ok], ly[ok], ground[ok]]),
        grid.shape,
        p.cell_m,
        p.patch_cells,
        slope_patch_cells=p.slope_patch_cells,
    )
    origins = np.column_stack([x, y, np.full_like(x, 50.0)])
    hits = scene.world.cast(origins, np.array([0.0, 0.0, -1.0]))
    top = 50.0 - hits.t
    obstacle = np.where(ok & np.isfinite(top), np.maximum(top - ground, 0.0), 0.0)
    ci = np.floor(lx / p.cell_m).astype(int)
    ri = np.floor(ly / p.cell_m).astype(int)
    cell_max = np.zeros(grid.shape)
    np.maximum.at(cell_max, (ri, ci), obstacle)
    patch_max = maximum_filter(cell_max, size=p.patch_cells, mode="constant")
    return truth.slope_rad, patch_max


def _project(
    pts: np.ndarray, T_map_left: np.ndarray, rig: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, z-depth, in-image) of map points in the left camera."""
    cam = (pts - T_map_left[:3, 3]) @ T_map_left[:3, :3]
    z = cam[:, 2]
    f = rig.fx_px
    cx, cy = rig.principal_point_px
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.rint(cx + f * cam[:, 0] / z)
        v = np.rint(cy + f * cam[:, 1] / z)
    inside = (z > 0.1) & (u >= 0) & (u < rig.width_px) & (v >= 0) & (v < rig.height_px)
    return u, v, z, inside


def visible_patches(
    grid: object, T_map_left: np.ndarray, rig: object, depth: np.ndarray, scene: Scene
) -> np.ndarray:
    """Patches inside the left camera's view (centre and four corners, on the true
    ground, project into the image), whose centre lies 1-7 m horizontally from the
    camera and is not occluded in the true depth image."""
    xx, yy = grid.cell_centres_xy_m()
    half = 0.5 * grid.params.patch_cells * grid.params.cell_m
    inside = np.ones(xx.size, bool)
    for dx, dy in ((-half, -half), (-half, half), (half, -half), (half, half), (0.0, 0.0)):
        x, y = xx.ravel() + dx, yy.ravel() + dy
        g = scene.dem.elevation_at(x, y)
        u, v, z, ok = _project(np.column_stack([x, y, g]), T_map_left, rig)
        inside &= ok & np.isfinite(g)
    horiz = np.hypot(xx.ravel() - T_map_left[0, 3], yy.ravel() - T_map_left[1, 3])
    inside &= (horiz >= 1.0) & (horiz <= 7.0)
    seen = np.zeros(xx.size, bool)
    i = np.flatnonzero(inside)
    d_true = depth[v[i].astype(int), u[i].astype(int)]
    seen[i] = np.abs(d_true - z[i]) < 0.05 + 0.01 * z[i]  # not hidden behind a rock
    return seen.reshape(grid.shape)


def run(frames: int, seed: int, figure: Path | None) -> dict:
    import open3d as o3d  # noqa: F401  (import cost outside the timed cycle)
    from sunsync.perception.stereo import StereoPipeline, stereo_rig
    from sunsync.perception.stereo_params import StereoParams
    from sunsync.perception.traversability import TraversabilityMap, TraversabilityParams
    from sunsync.sim.camera import StereoRenderer, StereoRig, camera_infos
    from sunsync.sim.texture import ProceduralTexture

    cv2.setNumThreads(1)
    scene = build_scene(seed)
    rng = np.random.default_rng(seed + 1)
    poses = frame_poses(frames, rng)
    tparams = TraversabilityParams()
    params = StereoParams()
    out: dict = {"scene": "sim.camera renders of the benchmark terrain (hills + sim.rocks)"}
    best: tuple[int, tuple | None] = (-1, None)  # the figure's frame: most impassable cells
    for label, (w, h) in (("vga", (640, 480)), ("qvga", (320, 240))):
        counts = {"imp": 0, "imp_hit": 0, "pas": 0, "pas_false": 0}
        slope_err: list[np.ndarray] = []
        range_err: list[np.ndarray] = []
        rig = StereoRig(width_px=w, height_px=h)
        renderer = StereoRenderer(
            scene.world,
            rig,
            ProceduralTexture.seeded(np.random.default_rng(seed + 2)),
            np.random.default_rng(seed + 3),
        )
        pipeline = StereoPipeline(stereo_rig(*camera_infos(rig, 0)), params)
        times, cpu = [], []
        for k, (x, y, yaw) in enumerate(poses):
            T = camera_pose(scene, x, y, yaw, rig)
            frame = renderer.render(k, T, SUN_ENU, with_depth=True)
            grid = TraversabilityMap(tparams, (x, y))
            t0, c0 = time.perf_counter(), time.process_time()
            result = pipeline.process(frame.left, frame.right, T)
            grid.update(result.points_map_m)
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
            depth = frame.depth.pixels
            rng = result.range_m
            near7 = np.isfinite(depth) & (np.abs(depth - 7.0) <= 0.25) & np.isfinite(rng)
            range_err.append((rng - depth)[near7])
            slope_t, obst_t = truth_grids(scene, grid)
            vis = visible_patches(grid, T, rig, depth, scene) & (grid.certainty > 0)
            imp_t = vis & ((obst_t >= 0.30) | (slope_t >= math.radians(17.0)))
            pas_t = vis & (obst_t <= 0.15) & (slope_t <= math.radians(12.0))
            counts["imp"] += int(imp_t.sum())
            counts["imp_hit"] += int((imp_t & grid.impassable).sum())
            counts["pas"] += int(pas_t.sum())
            counts["pas_false"] += int((pas_t & grid.impassable).sum())
            flat = vis & (obst_t <= 0.05) & np.isfinite(slope_t)
            slope_err.append(np.degrees(grid.slope_rad[flat] - slope_t[flat]))
            n_imp = int((grid.impassable & (grid.certainty > 0)).sum())
            if figure is not None and label == "vga" and n_imp > best[0]:
                best = (n_imp, (frame.left.pixels, result, grid, pipeline, T))
        out[f"cycle_ms_{label}"] = statistics.median(times)
        out[f"cycle_cpu_ms_{label}"] = statistics.median(cpu)
        se, re = np.concatenate(slope_err), np.concatenate(range_err)
        suffix = "" if label == "vga" else f"_{label}"  # the issue's keys are 640 x 480's
        out.update(
            {
                f"recall_impassable{suffix}": counts["imp_hit"] / counts["imp"]
                if counts["imp"]
                else None,
                f"false_impassable{suffix}": counts["pas_false"] / counts["pas"]
                if counts["pas"]
                else None,
                f"slope_rmse_deg{suffix}": float(np.sqrt(np.mean(se**2))) if se.size else None,
                f"range_error_7m_m{suffix}": float(np.sqrt(np.mean(re**2))) if re.size else None,
                f"impassable_patches{suffix}": counts["imp"],
                f"passable_patches{suffix}": counts["pas"],
                f"slope_patches{suffix}": int(se.size),
                f"range_pixels_7m{suffix}": int(re.size),
            }
        )
    if figure is not None and best[1] is not None:
        write_figure(figure, *best[1])
    out.update(frames=frames, load_average_1min=os.getloadavg()[0])
    return out


def write_figure(
    path: Path, left: np.ndarray, result: object, grid: object, pipeline: object, T: np.ndarray
) -> None:
    """Left view with each valid pixel tinted by its cell's class, beside the grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from sunsync.perception.stereo import points_from_disparity, to_map

    colours = np.array([[0.5, 0.5, 0.5], [0.3, 0.7, 0.3], [0.95, 0.75, 0.2], [0.85, 0.15, 0.15]])
    classes = grid.classes()
    pts, idx = points_from_disparity(result.disparity_px, pipeline.rig)
    pm = to_map(pts, T, pipeline.rig)
    c = np.floor((pm[:, 0] - grid.origin_xy_m[0]) / grid.params.cell_m).astype(int)
    r = np.floor((pm[:, 1] - grid.origin_xy_m[1]) / grid.params.cell_m).astype(int)
    ok = (c >= 0) & (c < grid.shape[1]) & (r >= 0) & (r < grid.shape[0])
    rgb = np.repeat(left[..., None] / 255.0, 3, axis=2).reshape(-1, 3)
    cls = classes[r[ok], c[ok]]
    rgb[idx[ok]] = 0.45 * rgb[idx[ok]] + 0.55 * colours[cls]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5), dpi=110)
    a1.imshow(rgb.reshape(*left.shape, 3))
    a1.set_title("left camera, pixels tinted by their patch's class")
    a1.axis("off")
    ext = (
        grid.origin_xy_m[0],
        grid.origin_xy_m[0] + grid.shape[1] * grid.params.cell_m,
        grid.origin_xy_m[1],
        grid.origin_xy_m[1] + grid.shape[0] * grid.params.cell_m,
    )
    a2.imshow(
        classes,
        origin="lower",
        extent=ext,
        cmap=ListedColormap(colours),
        vmin=0,
        vmax=3,
        interpolation="nearest",
    )
    rows, cols = np.nonzero(grid.certainty > 0)
    if len(rows):  # zoom on the seen part of the rolling grid
        cell, (ox, oy) = grid.params.cell_m, grid.origin_xy_m
        a2.set_xlim(
            ox + cell * (min(cols.min(), c0 := (T[0, 3] - ox) / cell) - 4),
            ox + cell * (max(cols.max(), c0) + 5),
        )
        a2.set_ylim(
            oy + cell * (min(rows.min(), r0 := (T[1, 3] - oy) / cell) - 4),
            oy + cell * (max(rows.max(), r0) + 5),
        )
    a2.plot(T[0, 3], T[1, 3], "k^", label="camera")
    a2.legend(loc="upper right")
    a2.set_title("traversability map (grey unseen, green easy, yellow moderate, red impassable)")
    a2.set_xlabel("map x (m)")
    a2.set_ylabel("map y (m)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--figure", type=Path, default=None, help="write the Fig. 12-style PNG here")
    args = ap.parse_args()
    out = run(args.frames, args.seed, args.figure)
    if args.json:
        print(json.dumps(out))
        return
    rows = [
        ("cycle_ms_vga", "<= 66"),
        ("cycle_ms_qvga", "<= 20"),
        ("cycle_cpu_ms_vga", "(CPU time)"),
        ("cycle_cpu_ms_qvga", "(CPU time)"),
        ("recall_impassable", ">= 0.99"),
        ("false_impassable", "<= 0.05"),
        ("slope_rmse_deg", "<= 1.5"),
        ("range_error_7m_m", "report (paper ~0.15)"),
        ("recall_impassable_qvga", ">= 0.99 (320 x 240)"),
        ("false_impassable_qvga", "<= 0.05 (320 x 240)"),
        ("slope_rmse_deg_qvga", "<= 1.5 (320 x 240)"),
        ("range_error_7m_m_qvga", "report (320 x 240)"),
    ]
    print(
        out["scene"],
        f"({out['frames']} frames, load average {out['load_average_1min']:.1f})",
        file=sys.stderr,
    )
    for key, target in rows:
        v = out[key]
        print(f"{key:20} {'null' if v is None else f'{v:.4f}':>10}   target {target}")
    print(
        f"patches: {out['impassable_patches']} impassable, {out['passable_patches']} passable, "
        f"{out['slope_patches']} for slope; {out['range_pixels_7m']} pixels at 7 m"
    )


if __name__ == "__main__":
    main()
