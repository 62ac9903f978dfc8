"""Stereo: SGBM disparity on an exactly shifted texture, OpenCV's own reprojection as
the reference for 3-D points, rectification paths, the range window, map transform."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest
from sunsync.datasets.errors import PerceptionConfigError, StereoConfigError
from sunsync.datasets.records import CameraInfo, Image, ImageEncoding
from sunsync.perception.stereo import (
    DisparityMatcher,
    StereoPipeline,
    grey,
    points_from_disparity,
    stereo_rig,
    to_map,
    voxel_cloud,
)
from sunsync.perception.stereo_params import StereoParams

W, H, F, B = 320, 240, 277.0, 0.2


def infos(
    distortion: tuple[float, ...] = (0.0,) * 5, tx: float = -F * B
) -> tuple[CameraInfo, CameraInfo]:
    k = (F, 0.0, 159.5, 0.0, F, 119.5, 0.0, 0.0, 1.0)
    r = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    p_l = (F, 0.0, 159.5, 0.0, 0.0, F, 119.5, 0.0, 0.0, 0.0, 1.0, 0.0)
    p_r = (F, 0.0, 159.5, tx, 0.0, F, 119.5, 0.0, 0.0, 0.0, 1.0, 0.0)
    left = CameraInfo(0, "left", W, H, "plumb_bob", distortion, k, r, p_l)
    right = CameraInfo(0, "right", W, H, "plumb_bob", distortion, k, r, p_r)
    return left, right


def shifted_pair(disparity_px: float, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A textured left image and the right image it gives at one constant disparity:
    right(x) = left(x + d), sampled bilinearly."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.random((H, W + 64)).astype(np.float32), (0, 0), 1.2)
    tex = (255 * (tex - tex.min()) / np.ptp(tex)).astype(np.uint8)
    left = np.ascontiguousarray(tex[:, :W])
    xs, ys = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    right = cv2.remap(tex, xs + np.float32(disparity_px), ys, cv2.INTER_LINEAR)
    return left, right


def test_constant_disparity_recovered_subpixel() -> None:
    left, right = shifted_pair(12.5)
    disp = DisparityMatcher(StereoParams(), 64).compute(left, right)
    inner = disp[10:-10, 80:-10]
    valid = np.isfinite(inner)
    assert valid.mean() > 0.9
    # SGBM's parabolic sub-pixel fit on a bilinear shift: well inside 0.25 px
    assert abs(float(np.median(inner[valid])) - 12.5) < 0.25


def test_left_border_matching_adds_pixels_whose_match_is_visible() -> None:
    left, right = shifted_pair(12.0)
    padded = DisparityMatcher(StereoParams(), 64).compute(left, right)
    plain_params = replace(
        StereoParams(), filters=replace(StereoParams().filters, match_left_border=False)
    )
    plain = DisparityMatcher(plain_params, 64).compute(left, right)
    # without padding SGBM leaves the first 64 columns empty; with it, columns >= d match
    assert np.isfinite(plain[:, :60]).mean() == 0.0
    assert np.isfinite(padded[20:-20, 20:60]).mean() > 0.9
    assert not np.isfinite(padded[:, :10]).any()  # the match would be off the right image


def test_points_match_opencv_reprojection() -> None:
    left_info, right_info = infos()
    rig = stereo_rig(left_info, right_info)
    rng = np.random.default_rng(0)
    disp = rng.uniform(5.0, 60.0, (H, W)).astype(np.float32)
    disp[rng.random((H, W)) < 0.2] = np.nan
    pts, idx = points_from_disparity(disp, rig)
    k = np.array(left_info.k).reshape(3, 3)
    *_, q, _, _ = cv2.stereoRectify(
        k, np.zeros(5), k, np.zeros(5), (W, H), np.eye(3), np.array([[-B], [0.0], [0.0]])
    )
    ref = cv2.reprojectImageTo3D(np.nan_to_num(disp), q).reshape(-1, 3)[idx]
    assert len(pts) == np.isfinite(disp).sum()
    # float32 reprojection in OpenCV: agree to 1e-5 relative (micrometres at metres)
    np.testing.assert_allclose(pts, ref, rtol=1e-5, atol=1e-6)


def test_rectification_paths() -> None:
    assert stereo_rig(*infos()).maps is None  # already rectified: no remap
    rig = stereo_rig(*infos(distortion=(-0.2, 0.05, 0.0, 0.0, 0.0)))
    assert rig.maps is not None
    assert rig.baseline_m == pytest.approx(B)
    # explicit extrinsic: a small toe-in; stereoRectify keeps the baseline length
    rot = cv2.Rodrigues(np.array([0.0, math.radians(1.0), 0.0]))[0]
    rig2 = stereo_rig(*infos(), right_from_left=(rot, np.array([-B, 0.0, 0.0])))
    assert rig2.maps is not None
    assert rig2.baseline_m == pytest.approx(B, rel=1e-6)
    with pytest.raises(StereoConfigError, match="baseline"):
        stereo_rig(*infos(tx=0.0))


def test_pipeline_range_window_and_map_transform() -> None:
    left, right = shifted_pair(12.5)
    rig = stereo_rig(*infos())
    z_true = F * B / 12.5  # 4.43 m
    yaw = math.radians(30.0)
    T = np.eye(4)
    T[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
    T[:3, 3] = [10.0, -2.0, 1.5]
    frame = StereoPipeline(rig, StereoParams()).process(
        Image(0, "left", ImageEncoding.MONO8, left),
        Image(0, "right", ImageEncoding.MONO8, right),
        T,
    )
    assert frame.valid_fraction > 0.7
    assert abs(float(np.nanmedian(frame.range_m)) - z_true) < 0.1  # 0.25 px at 4.4 m
    # every point lies on the plane z_cam = z_true, i.e. 4.43 m along the map's rotated axis
    along = (frame.points_map_m - T[:3, 3]) @ T[:3, 2]
    assert abs(float(np.median(along)) - z_true) < 0.1
    # a 5 m minimum range searches 16 disparities only: the 4.4 m surface is out of reach
    # and what SGBM still matches there is mostly rejected by the filters
    near = replace(StereoParams(), filters=replace(StereoParams().filters, min_range_m=5.0))
    assert np.isfinite(StereoPipeline(rig, near).disparity(left, right)).mean() < 0.1


def test_far_limit_keeps_the_range_step_of_the_vga_pair_at_12_m() -> None:
    from sunsync.sim.camera import StereoRig, camera_infos

    # r^2 / (f B) = 1.3 m per pixel of disparity: 640 x 480 (f = 554.3 px, B = 0.2 m)
    # reaches 12.0 m (sqrt(1.3 x 110.9) = 12.004, capped by max_range_m); 320 x 240 has
    # half the focal length and so 1 / sqrt(2) of the reach
    far = {
        w: StereoPipeline(
            stereo_rig(*camera_infos(StereoRig(width_px=w, height_px=h), 0)), StereoParams()
        ).far_m
        for w, h in ((640, 480), (320, 240))
    }
    assert far[640] == 12.0
    assert abs(far[320] - math.sqrt(1.3 * 277.13 * 0.2)) < 0.01  # 8.49 m


def test_to_map_and_voxel_cloud() -> None:
    rig = stereo_rig(*infos())
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    pts = np.array([[0.0, 0.0, 5.0], [0.01, 0.0, 5.0], [1.0, 0.0, 5.0]])
    np.testing.assert_allclose(to_map(pts, T, rig)[0], [1.0, 2.0, 8.0])
    cloud = voxel_cloud(to_map(pts, T, rig), 0.05)
    assert cloud.point.positions.shape[0] == 2  # the two close points share a voxel


def test_voxel_means_match_open3d() -> None:
    import open3d as o3d
    from scipy.spatial import cKDTree
    from sunsync.perception.stereo import voxel_means

    pts = np.random.default_rng(9).uniform(-3.0, 3.0, (3000, 3))
    ref = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts)).voxel_down_sample(0.5)
    ref_pts = ref.point.positions.numpy()
    ours = voxel_means(pts, 0.5)
    assert len(ours) == len(ref_pts)
    # the same voxels and the same means, to rounding (measured ~4e-7 m)
    assert cKDTree(ours).query(ref_pts)[0].max() < 1e-5


def test_voxel_means_against_a_dictionary_of_voxels() -> None:
    """Runs of points in one voxel (as neighbouring pixels give) and scattered ones:
    one mean per voxel, ordered by voxel (x, then y, then z index)."""
    from sunsync.perception.stereo import voxel_means

    rng = np.random.default_rng(5)
    pts = np.repeat(rng.uniform(-2.0, 2.0, (300, 3)), 4, axis=0)
    pts += rng.uniform(-0.01, 0.01, pts.shape)
    pts = np.concatenate([pts, pts[::-7] + 0.003])  # revisits voxels out of order
    groups: dict[tuple[int, ...], list[np.ndarray]] = {}
    for p in pts:
        groups.setdefault(tuple(np.floor(p / 0.1).astype(int)), []).append(p)
    slow = np.array([np.mean(groups[k], axis=0) for k in sorted(groups)])
    # the same sums in another order: float64 rounding, ~1e-16 m
    np.testing.assert_allclose(voxel_means(pts, 0.1), slow, atol=1e-12)


def test_strided_points_against_a_pixel_loop() -> None:
    rig = stereo_rig(*infos())
    disp = np.random.default_rng(6).uniform(1.0, 60.0, (H, W)).astype(np.float32)
    disp[np.random.default_rng(7).random((H, W)) < 0.4] = np.nan
    pts, idx = points_from_disparity(disp, rig, stride_px=3)
    slow = [
        (r * W + c, (c - rig.cx_px) * z / F, (r - rig.cy_px) * z / F, z)
        for r in range(0, H, 3)
        for c in range(0, W, 3)
        if np.isfinite(disp[r, c])
        for z in [F * B / float(disp[r, c])]
    ]
    assert idx.tolist() == [s[0] for s in slow]
    np.testing.assert_allclose(pts, np.array([s[1:] for s in slow]), rtol=1e-12)


def test_grey_rejects_wrong_size_and_encoding() -> None:
    rig = stereo_rig(*infos())
    with pytest.raises(PerceptionConfigError, match="camera_info says"):
        grey(Image(0, "left", ImageEncoding.MONO8, np.zeros((10, 10), np.uint8)), rig)
    with pytest.raises(PerceptionConfigError, match="32FC1"):
        grey(Image(0, "left", ImageEncoding.DEPTH_32FC1, np.zeros((H, W), np.float32)), rig)
    rgb = np.zeros((H, W, 3), np.uint8)
    assert grey(Image(0, "left", ImageEncoding.RGB8, rgb), rig).shape == (H, W)
