"""GPS-denied fusion with stereo VO on the simulator's rendered stereo pair.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/localization_vo.py [--seed 1]
        [--segment-s 120] [--json]

The kinematic world drives benchmarks/localization.py's loop; over its first
`--segment-s` seconds (the first, straight leg), the stereo pair is rendered at
2 Hz (the keyframe rate) by `sim.camera.StereoRenderer` over a `sim.raycast`
scene: devon-2001's DEM refined to 0.15 m cells (`sim.ground`) with rocks
(`sim.rocks`), as benchmarks/render_stereo.py builds one, from the true
base_link pose and the mast's extrinsics. `localization.stereo_vo` tracks the
pair; its poses join wheel odometry and tilt (`SensorSet.visual_odometry`).
Reported: the final position error in % of the distance driven, with VO and
without it (odometry + tilt alone), over the same segment.

Rendering costs ~0.2 s a pair here, so VO covers a segment, not the 1 km loop
(6600 pairs); the loop's `gps_denied_final_error_pct` stays odometry + tilt.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

SEGMENT_S = 120.0
FRAME_HZ = 2.0
WIDTH_PX, HEIGHT_PX = 320, 240
CELL_M = 0.15
SUN_ELEVATION_DEG, SUN_AZIMUTH_DEG = 20.0, 150.0  # behind and to the left of an eastward drive


def _sun() -> np.ndarray:
    el, az = np.deg2rad(SUN_ELEVATION_DEG), np.deg2rad(SUN_AZIMUTH_DEG)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _matrix(position_m: Any, quat_wxyz: Any) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat(quat_wxyz, scalar_first=True).as_matrix()
    t[:3, 3] = position_m
    return t


def _scene(dem: Any, xy_m: np.ndarray, seed: int) -> Any:
    """Refined ground and rocks around the segment's track (10 m to each side, 25 m
    beyond its ends: the cameras see about 10 m ahead)."""
    from sunsync.sim.ground import refine_ground
    from sunsync.sim.raycast import WorldScene, rock_meshes
    from sunsync.sim.rocks import scatter_rocks

    lo = xy_m.min(axis=0) - np.array([10.0, 12.0])
    hi = xy_m.max(axis=0) + np.array([25.0, 12.0])
    cols, rows = np.ceil((hi - lo) / CELL_M).astype(int) + 1
    ground = refine_ground(dem, (float(lo[0]), float(lo[1])), (int(rows), int(cols)), CELL_M, seed)
    rocks = scatter_rocks(ground, np.random.default_rng(seed + 1), 0.3, boulder_fraction=0.0)
    return WorldScene.build(ground, rock_meshes(rocks))


def measure_vo_segment(tr: Any, odom: list[Any], seed: int, segment_s: float = SEGMENT_S) -> dict:
    """Final error (% of distance) over the first `segment_s` of a Traverse (benchmarks/
    localization.py's), odometry + tilt with and without rendered-stereo VO."""
    from sunsync.datasets.scenarios import load_scenario, load_terrain
    from sunsync.localization.sensor_set import Extrinsic, SensorSet, fuse
    from sunsync.localization.stereo_vo import StereoCalibration, StereoVO, vo_odometry
    from sunsync.sim.camera import StereoRenderer, StereoRig, T_mast_cameras, camera_infos
    from sunsync.sim.texture import ProceduralTexture

    t0 = odom[0].t_ns
    end = t0 + int(segment_s * 1e9)
    truth = [o for o in tr.truth if t0 <= o.t_ns <= end]
    gt_t = np.array([o.t_ns for o in truth], dtype=np.int64)
    step_ns = int(1e9 / FRAME_HZ)
    frames = np.flatnonzero((gt_t - gt_t[0]) % step_ns == 0)
    sc = load_scenario("devon-2001")
    gt_xy = np.array([o.position_m[:2] for o in truth])
    start = time.perf_counter()
    scene = _scene(load_terrain(sc).dem, gt_xy, seed)
    build_s = time.perf_counter() - start

    rig = StereoRig(width_px=WIDTH_PX, height_px=HEIGHT_PX)
    renderer = StereoRenderer(
        scene,
        rig,
        ProceduralTexture.seeded(np.random.default_rng(seed + 2)),
        np.random.default_rng(seed + 3),
    )
    # the mast on front_axle, the steering pivot half the axle separation ahead of
    # base_link; on the straight leg the axle stays at zero yaw (a rigid mount)
    t_base_axle = np.eye(4)
    t_base_axle[0, 3] = sc.rover.geometry.axle_separation_m / 2
    t_base_left = t_base_axle @ T_mast_cameras(rig)[0]
    vo = StereoVO(StereoCalibration.of(*camera_infos(rig, 0)))
    sun = _sun()
    start = time.perf_counter()
    render_s = 0.0
    for i in frames:
        t_map_left = _matrix(truth[i].position_m, truth[i].quat_wxyz) @ t_base_left
        r = time.perf_counter()
        pair = renderer.render(int(gt_t[i]), t_map_left, sun)
        render_s += time.perf_counter() - r
        vo.add(pair.left.pixels, pair.right.pixels)
    vo_s = time.perf_counter() - start - render_s
    q = Rotation.from_matrix(t_base_left[:3, :3]).as_quat(scalar_first=True)
    camera = Extrinsic(
        (float(t_base_left[0, 3]), float(t_base_left[1, 3]), float(t_base_left[2, 3])),
        (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
    )
    visual = vo_odometry(gt_t[frames].tolist(), vo.poses, camera)
    seg_odom = [o for o in odom if o.t_ns <= end]
    seg_tilt = [s for s in tr.tilt if t0 <= s.t_ns <= end]
    with_vo = fuse(
        SensorSet(odometry=seg_odom, tilt=seg_tilt, visual_odometry=visual), covariance_t_ns=[]
    )
    alone = fuse(SensorSet(odometry=seg_odom, tilt=seg_tilt), covariance_t_ns=[])
    distance = float(np.sum(np.linalg.norm(np.diff([o.position_m for o in truth], axis=0), axis=1)))
    err_vo, err_alone = (_final_error_m(f, truth) for f in (with_vo, alone))
    return {
        "vo_segment_s": segment_s,
        "vo_segment_distance_m": distance,
        "vo_frames": len(frames),
        "gps_denied_final_error_pct_vo": 100.0 * err_vo / distance,
        "gps_denied_final_error_pct_segment_odometry": 100.0 * err_alone / distance,
        "vo_alone_final_error_pct": 100.0 * _vo_final_error_m(visual, truth) / distance,
        "vo_scene_build_s": build_s,
        "vo_render_ms_per_pair": 1e3 * render_s / len(frames),
        "vo_track_ms_per_pair": 1e3 * vo_s / len(frames),
    }


def _final_error_m(fused: Any, truth: list[Any]) -> float:
    """The last keyframe's error, truth expressed in the first pose's level frame (the
    fused world without GNSS: tilt levels it, the first yaw turns it)."""
    gt_t = np.array([o.t_ns for o in truth], dtype=np.int64)
    j = int(np.argmin(np.abs(gt_t - fused.t_ns[-1])))
    r0 = Rotation.from_euler(
        "Z", Rotation.from_quat(truth[0].quat_wxyz, scalar_first=True).as_euler("ZYX")[0]
    )
    ref = r0.inv().apply(np.subtract(truth[j].position_m, truth[0].position_m))
    return float(np.linalg.norm(fused.position_m[-1] - ref))


def _vo_final_error_m(visual: list[Any], truth: list[Any]) -> float:
    """VO's own last pose against the truth, both in the first base_link frame."""
    first = _matrix(truth[0].position_m, truth[0].quat_wxyz)
    gt_t = np.array([o.t_ns for o in truth], dtype=np.int64)
    j = int(np.argmin(np.abs(gt_t - visual[-1].t_ns)))
    ref = np.linalg.inv(first) @ _matrix(truth[j].position_m, truth[j].quat_wxyz)
    return float(np.linalg.norm(np.asarray(visual[-1].position_m) - ref[:3, 3]))


def main() -> None:
    import sys
    from pathlib import Path

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--segment-s", type=float, default=SEGMENT_S)
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sunsync.localization.wheel_odometry import odometry_from_joint_states

    from localization import simulate  # type: ignore[import-not-found]

    tr = simulate(args.seed)
    odom = odometry_from_joint_states(tr.joints, tr.geometry)
    result = measure_vo_segment(tr, odom, args.seed, args.segment_s)
    if args.json:
        print(json.dumps(result))
        return
    for key, value in result.items():
        print(f"{key:48} {value:>10.4g}")


if __name__ == "__main__":
    main()
