"""Render Hyperion's stereo pair over rocky synthetic polar terrain and time it.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/render_stereo.py [--out pair.png]
        [--repeat 5] [--json]

The world: `synthetic_polar_terrain` (Devon-like relief, 5 m cells) refined by
`sim.ground` to 0.15 m cells over a 60 m window (about 320k triangles), with
`sim.rocks` scattered at 0.5 rocks/m^2 and 1 % boulders. The rover stands at the
window's centre; the Sun is 15 deg high, to the side, as in the polar summer.

Prints the median time of one stereo pair (both images, Sun shading with shadow rays,
texture, no depth) at 320 x 240 and 640 x 480, wall and process CPU, and how it
scales: with pixels at a fixed scene, and with triangles at a fixed resolution (terrain
cells 0.6, 0.3, 0.15 m). The first render (numba compile of the texture, Embree BVH
warm-up) is reported apart. The same pairs rendered with one primary and one shadow
ray per pixel (`ray_reuse=False`, the reference) are timed in the same run, and the
two renders compared: pixels whose depth differs by more than 1 mm, and whose grey
level differs by more than 2 DN.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np
from sunsync.datasets.bodies import Body
from sunsync.datasets.terrain import SyntheticTerrainSpec, synthetic_polar_terrain
from sunsync.sim.camera import StereoRenderer, StereoRig, T_mast_cameras
from sunsync.sim.ground import refine_ground
from sunsync.sim.raycast import WorldScene, rock_meshes
from sunsync.sim.rocks import scatter_rocks
from sunsync.sim.texture import ProceduralTexture

WINDOW_M = 60.0
SUN_ELEVATION_DEG = 15.0
SUN_AZIMUTH_DEG = 120.0  # counter-clockwise from east (ENU)
ROVER_YAW_DEG = 80.0


def _world(cell_m: float, seed: int) -> tuple[WorldScene, float]:
    """Scene and the ground height at the centre for one terrain resolution."""
    rng = np.random.default_rng(seed)
    coarse = synthetic_polar_terrain(
        SyntheticTerrainSpec(
            size_m=500.0,
            cell_size_m=5.0,
            relief_m=6.0,
            n_gullies=0,
            boulder_density_per_km2=0.0,
            promontory_height_m=0.0,
        ),
        rng,
        Body.EARTH,
        75.36,
        -89.68,
    ).dem
    n = round(WINDOW_M / cell_m) + 1
    ground = refine_ground(coarse, (-WINDOW_M / 2, -WINDOW_M / 2), (n, n), cell_m, seed)
    rocks = scatter_rocks(
        ground,
        np.random.default_rng(seed + 1),
        0.5,
        boulder_fraction=0.01,
        keep_clear_xy_m=(0.0, 0.0),
        keep_clear_radius_m=1.5,
    )
    scene = WorldScene.build(ground, rock_meshes(rocks))
    return scene, float(ground.elevation_at(0.0, 0.0))


def _left_pose(rig: StereoRig, z_ground_m: float) -> np.ndarray:
    """Left optical frame in map for the front axle at the centre, axle height 0.33 m."""
    yaw = np.deg2rad(ROVER_YAW_DEG)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0, 0, 1]]
    T[:3, 3] = (0.0, 0.0, z_ground_m + 0.33)
    return T @ T_mast_cameras(rig)[0]


def _sun() -> np.ndarray:
    el, az = np.deg2rad(SUN_ELEVATION_DEG), np.deg2rad(SUN_AZIMUTH_DEG)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _renderer(scene: WorldScene, rig: StereoRig, ray_reuse: bool = True) -> StereoRenderer:
    return StereoRenderer(
        scene,
        rig,
        ProceduralTexture.seeded(np.random.default_rng(3)),
        np.random.default_rng(4),
        ray_reuse=ray_reuse,
    )


def _time_pair(
    scene: WorldScene, z0: float, w: int, h: int, repeat: int, ray_reuse: bool = True
) -> tuple[float, float, float, object]:
    """(first wall ms, median wall ms, median process CPU ms, last frame) of one pair."""
    rig = StereoRig(width_px=w, height_px=h)
    r = _renderer(scene, rig, ray_reuse)
    T = _left_pose(rig, z0)
    t = time.perf_counter()
    frame = r.render(0, T, _sun())
    first = time.perf_counter() - t
    times, cpu = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        frame = r.render(0, T, _sun())
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return first * 1e3, statistics.median(times) * 1e3, statistics.median(cpu) * 1e3, frame


def _sgbm_check(frame, rig: StereoRig) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """(valid fraction, median |disparity error| px) of OpenCV SGBM on the rendered
    pair against fx B / depth of the exact depth image, outside SGBM's left margin."""
    import cv2

    n_disp = 16 * int(np.ceil(rig.fx_px * rig.baseline_m / 1.0 / 16))  # down to 1 m
    sgbm = cv2.StereoSGBM_create(0, n_disp, 7, P1=8 * 49, P2=32 * 49, uniquenessRatio=5)
    disp = sgbm.compute(frame.left.pixels, frame.right.pixels).astype(np.float64) / 16.0
    truth = rig.fx_px * rig.baseline_m / frame.depth.pixels.astype(np.float64)
    usable = np.isfinite(truth) & (np.arange(rig.width_px)[None, :] >= n_disp)
    valid = usable & (disp > 0)
    return float(valid.sum() / usable.sum()), float(np.median(np.abs(disp - truth)[valid]))


def _agreement(frame, ref) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """(fraction of seen pixels whose depth differs by > 1 mm, fraction of pixels of
    both images whose grey level differs by > 2 DN) between two renders of one pair."""
    d, d_ref = frame.depth.pixels, ref.depth.pixels
    seen = np.isfinite(d_ref)
    depth_off = np.isfinite(d) != seen
    depth_off[seen] |= np.abs(d[seen] - d_ref[seen]) > 1e-3
    dn = [
        np.abs(a.pixels.astype(int) - b.pixels.astype(int))
        for a, b in ((frame.left, ref.left), (frame.right, ref.right))
    ]
    return float(depth_off.mean()), float(np.mean(np.concatenate(dn) > 2))


def _figure(frame, depth, out: Path) -> None:  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 3.9), constrained_layout=True)
    axes[0].imshow(frame.left.pixels, cmap="gray", vmin=0, vmax=255)
    axes[0].set_title("left (mono8)")
    axes[1].imshow(frame.right.pixels, cmap="gray", vmin=0, vmax=255)
    axes[1].set_title("right, 20 cm to the right")
    im = axes[2].imshow(np.where(np.isfinite(depth), depth, np.nan), cmap="viridis", vmax=15)
    axes[2].set_title("/ground_truth/depth (m)")
    fig.colorbar(im, ax=axes[2], shrink=0.8)
    for a in axes:
        a.set_axis_off()
    fig.suptitle(
        f"Hyperion stereo pair, 640 x 480, 60 deg, pitched 30 deg down, 1.5 m up; "
        f"Sun {SUN_ELEVATION_DEG:.0f} deg high"
    )
    tmp = out.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=90)
    tmp.replace(out)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", type=Path, default=None, help="PNG of the 640 x 480 pair")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=2001)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    t = time.perf_counter()
    scene, z0 = _world(0.15, args.seed)
    build_s = time.perf_counter() - t
    first_qvga, qvga_ms, qvga_cpu_ms, _ = _time_pair(scene, z0, 320, 240, args.repeat)
    first_vga, vga_ms, vga_cpu_ms, frame = _time_pair(scene, z0, 640, 480, args.repeat)
    by_triangles = []
    for cell in (0.6, 0.3):
        sc, z = _world(cell, args.seed)
        _, wall_ms, cpu_ms, _ = _time_pair(sc, z, 320, 240, args.repeat)
        by_triangles.append((sc.n_triangles, wall_ms, cpu_ms))
    by_triangles.append((scene.n_triangles, qvga_ms, qvga_cpu_ms))
    _, ref_qvga_ms, ref_qvga_cpu_ms, _ = _time_pair(scene, z0, 320, 240, args.repeat, False)
    _, ref_vga_ms, ref_vga_cpu_ms, _ = _time_pair(scene, z0, 640, 480, args.repeat, False)
    rig = StereoRig()
    full = _renderer(scene, rig).render(0, _left_pose(rig, z0), _sun(), with_depth=True)
    ref = _renderer(scene, rig, False).render(0, _left_pose(rig, z0), _sun(), with_depth=True)
    depth_off, dn_off = _agreement(full, ref)
    sgbm_valid, sgbm_err_px = _sgbm_check(full, rig)
    if args.out is not None:
        _figure(full, full.depth.pixels if full.depth else None, args.out)
    result = {
        "stereo_render_ms": qvga_ms,
        "stereo_render_ms_vga": vga_ms,
        "stereo_render_cpu_ms": qvga_cpu_ms,
        "stereo_render_cpu_ms_vga": vga_cpu_ms,
        "reference_render_ms": ref_qvga_ms,
        "reference_render_ms_vga": ref_vga_ms,
        "reference_render_cpu_ms": ref_qvga_cpu_ms,
        "reference_render_cpu_ms_vga": ref_vga_cpu_ms,
        "depth_off_1mm_fraction_vga": depth_off,
        "grey_off_2dn_fraction_vga": dn_off,
        "load_average_1min": os.getloadavg()[0],
        "first_render_ms": first_qvga,
        "first_render_ms_vga": first_vga,
        "triangles": scene.n_triangles,
        "pixels": 320 * 240,
        "pixels_vga": 640 * 480,
        "scene_build_s": build_s,
        "ms_by_triangles_qvga": [[n, ms] for n, ms, _ in sorted(by_triangles)],
        "cpu_ms_by_triangles_qvga": [[n, cpu] for n, _, cpu in sorted(by_triangles)],
        "ms_per_megapixel_pair": vga_ms / (640 * 480 / 1e6),
        "blinded": frame.blinded,
        "sgbm_valid_fraction_vga": sgbm_valid,
        "sgbm_median_abs_error_px_vga": sgbm_err_px,
    }
    if args.json:
        print(json.dumps(result))
        return
    print(
        f"scene: {scene.n_triangles} triangles (terrain 0.15 m cells + rocks), "
        f"built in {build_s:.2f} s"
    )
    print(f"load average (1 min) {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(
        f"{'resolution':>12} {'pair ms (median)':>17} {'CPU ms':>8} {'first ms':>9} "
        f"{'reference ms':>13} {'CPU ms':>8} {'CPU ratio':>10}"
    )
    for name, ms, cpu, first, r_ms, r_cpu in (
        ("320 x 240", qvga_ms, qvga_cpu_ms, first_qvga, ref_qvga_ms, ref_qvga_cpu_ms),
        ("640 x 480", vga_ms, vga_cpu_ms, first_vga, ref_vga_ms, ref_vga_cpu_ms),
    ):
        print(
            f"{name:>12} {ms:17.1f} {cpu:8.1f} {first:9.1f} {r_ms:13.1f} {r_cpu:8.1f} "
            f"{r_cpu / cpu:9.2f}x"
        )
    print(
        f"reference: one primary and one shadow ray per pixel; against it, 640 x 480: "
        f"{100 * depth_off:.3f} % of pixels off by > 1 mm in depth, {100 * dn_off:.3f} % "
        f"by > 2 DN"
    )
    print(f"pixels x4 -> time x{vga_ms / qvga_ms:.2f}")
    print(f"{'triangles':>12} {'pair ms at 320 x 240':>21} {'CPU ms':>8}")
    for n, ms, cpu in sorted(by_triangles):
        print(f"{n:12d} {ms:21.1f} {cpu:8.1f}")
    print(
        f"OpenCV SGBM on the 640 x 480 pair: {100 * sgbm_valid:.1f} % valid, median "
        f"|disparity - fx B / depth| = {sgbm_err_px:.2f} px"
    )
    if args.out is not None:
        print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
