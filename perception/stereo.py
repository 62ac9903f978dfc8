"""Stereo ranging: rectify a calibrated pair, OpenCV SGBM disparity, filters, 3-D points
in `map`, and an Open3D (tensor API) voxel-downsampled cloud (section 2.9: Hyperion's
Stereo Mapper).

Rectification follows ROS image_proc: a CameraInfo pair already holds the rectifying
rotation R and the rectified projection P, so the maps come from
cv2.initUndistortRectifyMap(K, D, R, P); with an explicit right-from-left extrinsic
cv2.stereoRectify computes R and P first. A pair that is already rectified (no
distortion, R = I, K = P[:, :3]) skips remapping.

Disparity d = x_left - x_right (pixels); range Z = f B / (d + doffs), doffs = cx_right
- cx_left of the rectified cameras (0 for ROS pairs; Middlebury's `doffs`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d
from numba import njit
from numpy.typing import NDArray
from sunsync.datasets.errors import PerceptionConfigError, StereoConfigError
from sunsync.datasets.records import CameraInfo, Image, ImageEncoding
from sunsync.perception.stereo_params import StereoParams, derived_num_disparities

FloatArray = NDArray[np.float64]
_INVALID = -1.0  # cv2 marks unmatched pixels with (min_disparity - 1) * 16


@dataclass(frozen=True)
class StereoRig:
    """A rectified stereo geometry: intrinsics of the rectified left camera, baseline,
    the left rectifying rotation (rectified <- camera) and the remap tables (None when
    the pair arrives rectified)."""

    width_px: int
    height_px: int
    focal_px: float
    focal_y_px: float
    cx_px: float
    cy_px: float
    baseline_m: float
    doffs_px: float
    rect_from_camera: FloatArray  # (3, 3)
    maps: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both grey images remapped into the rectified pair (no copy on the fast path)."""
        if self.maps is None:
            return left, right
        lx, ly, rx, ry = self.maps
        return (
            cv2.remap(left, lx, ly, cv2.INTER_LINEAR),
            cv2.remap(right, rx, ry, cv2.INTER_LINEAR),
        )

    def range_m(self, disparity_px: np.ndarray) -> np.ndarray:
        """Z along the optical axis for each disparity (inf where d + doffs <= 0)."""
        den = disparity_px + self.doffs_px
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(den > 0, self.focal_px * self.baseline_m / den, np.inf)

    def disparity_for_range_px(self, range_m: float) -> float:
        return self.focal_px * self.baseline_m / range_m - self.doffs_px


def _mat(values: tuple[float, ...], rows: int, cols: int, what: str) -> FloatArray:
    if len(values) != rows * cols:
        raise StereoConfigError(
            f"camera_info field '{what}' has {len(values)} values, expected {rows * cols}; "
            "publish a complete sensor_msgs/CameraInfo"
        )
    return np.asarray(values, dtype=np.float64).reshape(rows, cols)


def _is_rectified(info: CameraInfo) -> bool:
    k = _mat(info.k, 3, 3, "k")
    r = _mat(info.r, 3, 3, "r")
    p = _mat(info.p, 3, 4, "p")
    no_distortion = not any(abs(v) > 0.0 for v in info.distortion)
    return no_distortion and np.allclose(r, np.eye(3)) and np.allclose(k, p[:, :3])


def stereo_rig(
    left: CameraInfo,
    right: CameraInfo,
    right_from_left: tuple[FloatArray, FloatArray] | None = None,
) -> StereoRig:
    """The rectified rig of a CameraInfo pair. `right_from_left` = (R, t) with
    p_right = R p_left + t (metres) makes cv2.stereoRectify compute R and P; without it
    the pair's own R and P are used (the right P's Tx = -f B carries the baseline)."""
    if (left.width_px, left.height_px) != (right.width_px, right.height_px):
        raise StereoConfigError(
            f"camera_info sizes differ: left {left.width_px}x{left.height_px}, right "
            f"{right.width_px}x{right.height_px}; the pair must share one resolution"
        )
    size = (left.width_px, left.height_px)
    k1, k2 = _mat(left.k, 3, 3, "left k"), _mat(right.k, 3, 3, "right k")
    d1, d2 = np.asarray(left.distortion, float), np.asarray(right.distortion, float)
    if right_from_left is not None:
        rot, t = (np.asarray(a, dtype=np.float64) for a in right_from_left)
        r1, r2, p1, p2, *_ = cv2.stereoRectify(
            k1, d1, k2, d2, size, rot, t.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=0
        )
    else:
        r1, r2 = _mat(left.r, 3, 3, "left r"), _mat(right.r, 3, 3, "right r")
        p1, p2 = _mat(left.p, 3, 4, "left p"), _mat(right.p, 3, 4, "right p")
    baseline_m = -float(p2[0, 3]) / float(p2[0, 0])
    if not baseline_m > 0:
        raise StereoConfigError(
            f"right camera_info p[3] = {p2[0, 3]!r} gives baseline {baseline_m!r} m; the right "
            "camera's P must hold Tx = -f * baseline (calibrate the pair, or pass the "
            "right-from-left extrinsic)"
        )
    maps = None
    if right_from_left is not None or not (_is_rectified(left) and _is_rectified(right)):
        lx, ly = cv2.initUndistortRectifyMap(k1, d1, r1, p1[:, :3], size, cv2.CV_16SC2)
        rx, ry = cv2.initUndistortRectifyMap(k2, d2, r2, p2[:, :3], size, cv2.CV_16SC2)
        maps = (lx, ly, rx, ry)
    return StereoRig(
        width_px=size[0],
        height_px=size[1],
        focal_px=float(p1[0, 0]),
        focal_y_px=float(p1[1, 1]),
        cx_px=float(p1[0, 2]),
        cy_px=float(p1[1, 2]),
        baseline_m=baseline_m,
        doffs_px=float(p2[0, 2] - p1[0, 2]),
        rect_from_camera=np.asarray(r1, dtype=np.float64),
        maps=maps,
    )


def grey(image: Image, rig: StereoRig | None = None) -> np.ndarray:
    """The image as uint8 grey (mono8 as is; rgb8/bgr8 converted); checks the size."""
    px = image.pixels
    if image.encoding is ImageEncoding.RGB8:
        px = cv2.cvtColor(np.ascontiguousarray(px), cv2.COLOR_RGB2GRAY)
    elif image.encoding is ImageEncoding.BGR8:
        px = cv2.cvtColor(np.ascontiguousarray(px), cv2.COLOR_BGR2GRAY)
    elif image.encoding is not ImageEncoding.MONO8:
        raise PerceptionConfigError(
            f"image on frame '{image.frame_id}' is {image.encoding.value}; stereo needs mono8, "
            "rgb8 or bgr8"
        )
    if rig is not None and px.shape != (rig.height_px, rig.width_px):
        raise PerceptionConfigError(
            f"image on frame '{image.frame_id}' is {px.shape[1]}x{px.shape[0]} but its "
            f"camera_info says {rig.width_px}x{rig.height_px}; pair images with their calibration"
        )
    return np.ascontiguousarray(px)


class DisparityMatcher:
    """cv2.StereoSGBM with the params' filters: left border matching (padding), the
    explicit left-right check, and a disparity window [d(max_range), d(min_range)]."""

    def __init__(self, params: StereoParams, num_disparities: int) -> None:
        s = params.sgbm
        self.params = params
        self.num_disparities = num_disparities
        self._pad_px = num_disparities + max(s.min_disparity_px, 0)
        self._sgbm = cv2.StereoSGBM.create(
            minDisparity=s.min_disparity_px,
            numDisparities=num_disparities,
            blockSize=s.block_size_px,
            P1=s.p1,
            P2=s.p2,
            disp12MaxDiff=s.disp12_max_diff_px,
            preFilterCap=s.pre_filter_cap,
            uniquenessRatio=s.uniqueness_ratio_pct,
            speckleWindowSize=s.speckle_window_px,
            speckleRange=s.speckle_range_px,
            mode=s.mode.cv2_mode,
        )

    def _raw(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """float32 disparity of `left`, NaN where SGBM found none."""
        pad = self._pad_px if self.params.filters.match_left_border else 0
        if pad:
            left = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
            right = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        d16 = self._sgbm.compute(left, right)[:, pad:]
        disp = d16.astype(np.float32) * np.float32(1.0 / 16.0)
        disp[d16 < self.params.sgbm.min_disparity_px * 16] = np.nan
        return disp

    def compute(
        self, left: np.ndarray, right: np.ndarray, window_px: tuple[float, float] | None = None
    ) -> np.ndarray:
        """Filtered float32 disparity of the rectified `left` (NaN invalid); `window_px`
        = (min, max) disparity kept (the range window)."""
        disp = self._raw(left, right)
        cols = np.arange(disp.shape[1], dtype=np.float32)[None, :]
        disp[disp > cols] = np.nan  # the match would lie left of the right image
        tol = self.params.filters.left_right_max_diff_px
        if tol > 0:
            disp_r = cv2.flip(self._raw(cv2.flip(right, 1), cv2.flip(left, 1)), 1)
            xr = np.rint(cols - np.nan_to_num(disp, nan=0.0)).astype(np.intp)
            np.clip(xr, 0, disp.shape[1] - 1, out=xr)
            back = np.take_along_axis(disp_r, xr, axis=1)
            disp[~(np.abs(disp - back) <= tol)] = np.nan
        if window_px is not None:
            lo, hi = window_px
            disp[~((disp >= lo) & (disp <= hi))] = np.nan
        return disp


@njit(cache=True)
def _reproject(
    disparity_px: NDArray[np.float32],
    stride_px: int,
    focal_px: float,
    focal_y_px: float,
    cx_px: float,
    cy_px: float,
    baseline_m: float,
    doffs_px: float,
) -> tuple[FloatArray, NDArray[np.intp]]:
    """`points_from_disparity` in one pass: row-major over the strided valid pixels."""
    h, w = disparity_px.shape
    out = np.empty((((h + stride_px - 1) // stride_px) * ((w + stride_px - 1) // stride_px), 3))
    index = np.empty(out.shape[0], dtype=np.intp)
    m = 0
    for r in range(0, h, stride_px):
        for c in range(0, w, stride_px):
            d = float(disparity_px[r, c])
            if not np.isfinite(d):
                continue
            den = d + doffs_px
            z = focal_px * baseline_m / den if den > 0 else np.inf
            out[m, 0] = (c - cx_px) * z / focal_px
            out[m, 1] = (r - cy_px) * z / focal_y_px
            out[m, 2] = z
            index[m] = r * w + c
            m += 1
    return out[:m], index[:m]


def points_from_disparity(
    disparity_px: np.ndarray, rig: StereoRig, stride_px: int = 1
) -> tuple[FloatArray, NDArray[np.intp]]:
    """3-D points (N, 3) in the rectified left optical frame (z forward, x right, y
    down) of the valid pixels (every `stride_px`-th row and column), and their flat
    pixel indices."""
    return _reproject(
        np.ascontiguousarray(disparity_px, dtype=np.float32),
        stride_px,
        rig.focal_px,
        rig.focal_y_px,
        rig.cx_px,
        rig.cy_px,
        rig.baseline_m,
        rig.doffs_px,
    )


@njit(cache=True)
def _rigid(points_m: FloatArray, rot: FloatArray, t_m: FloatArray) -> FloatArray:
    """rot p + t for each point (N, 3): one pass, no (N, 3) temporaries."""
    out = np.empty_like(points_m)
    for i in range(points_m.shape[0]):
        x, y, z = points_m[i, 0], points_m[i, 1], points_m[i, 2]
        for a in range(3):
            out[i, a] = rot[a, 0] * x + rot[a, 1] * y + rot[a, 2] * z + t_m[a]
    return out


def to_map(points_rect_m: FloatArray, T_map_camera: FloatArray, rig: StereoRig) -> FloatArray:
    """Points from the rectified left frame into `map`, by the left camera's
    (unrectified) optical-frame pose `T_map_camera` (4 x 4)."""
    T = np.asarray(T_map_camera, dtype=np.float64)
    rot = T[:3, :3] @ rig.rect_from_camera.T
    pts = np.ascontiguousarray(points_rect_m, dtype=np.float64).reshape(-1, 3)
    return _rigid(pts, np.ascontiguousarray(rot), np.ascontiguousarray(T[:3, 3]))


@njit(cache=True)
def _voxel_sums(
    points_m: FloatArray, voxel_m: float
) -> tuple[NDArray[np.int64], FloatArray, NDArray[np.int64]]:
    """Per occupied voxel (keys floor(p / voxel) packed into one int64): its key, the
    sum of its points and their count, in first-seen order (open-addressing hash)."""
    n = points_m.shape[0]
    cells = np.empty((n, 3), dtype=np.int64)
    lo = np.full(3, np.iinfo(np.int64).max)
    hi = np.full(3, np.iinfo(np.int64).min)
    for i in range(n):
        for a in range(3):
            k = int(np.floor(points_m[i, a] / voxel_m))
            cells[i, a] = k
            lo[a], hi[a] = min(lo[a], k), max(hi[a], k)
    span1, span2 = hi[1] - lo[1] + 1, hi[2] - lo[2] + 1
    cap = 16
    while cap < 2 * n:
        cap *= 2
    slot_of = np.full(cap, -1, dtype=np.int64)
    keys = np.empty(n, dtype=np.int64)
    sums = np.zeros((n, 3))
    counts = np.zeros(n, dtype=np.int64)
    m, last_key, u = 0, -1, -1
    for i in range(n):
        key = ((cells[i, 0] - lo[0]) * span1 + cells[i, 1] - lo[1]) * span2 + cells[i, 2] - lo[2]
        if key != last_key:  # neighbouring pixels often share a voxel: skip the lookup
            h = ((key * 2654435761) ^ (key >> 15)) & (cap - 1)
            while slot_of[h] >= 0 and keys[slot_of[h]] != key:
                h = (h + 1) & (cap - 1)
            if slot_of[h] < 0:
                slot_of[h] = m
                keys[m] = key
                m += 1
            u, last_key = slot_of[h], key
        sums[u, 0] += points_m[i, 0]
        sums[u, 1] += points_m[i, 1]
        sums[u, 2] += points_m[i, 2]
        counts[u] += 1
    return keys[:m], sums[:m], counts[:m]


def voxel_means(points_m: FloatArray, voxel_m: float) -> FloatArray:
    """One point per occupied voxel (keys floor(p / voxel)), the mean of its points,
    ordered by voxel key: what Open3D's `voxel_down_sample` returns (checked in the
    tests), by one hash pass (numba) instead of its hash map (several times faster
    here on one core)."""
    if len(points_m) == 0:
        return np.zeros((0, 3))
    keys, sums, counts = _voxel_sums(np.ascontiguousarray(points_m, dtype=np.float64), voxel_m)
    order = np.argsort(keys)
    return np.asarray(sums[order] / counts[order, None], dtype=np.float64)


def voxel_cloud(points_m: FloatArray, voxel_m: float) -> o3d.t.geometry.PointCloud:
    """An Open3D tensor point cloud of the points, voxel-downsampled (`voxel_means`)."""
    positions = o3d.core.Tensor(
        voxel_means(points_m, voxel_m), o3d.core.float64, o3d.core.Device("CPU:0")
    )
    return o3d.t.geometry.PointCloud(positions)


@dataclass(frozen=True, eq=False)
class StereoResult:
    """One processed frame: the filtered disparity (NaN invalid), the rig it came
    from, the voxel-downsampled cloud in `map` and the valid-pixel fraction."""

    disparity_px: np.ndarray
    rig: StereoRig
    cloud: o3d.t.geometry.PointCloud
    valid_fraction: float

    @property
    def points_map_m(self) -> FloatArray:
        return np.asarray(self.cloud.point.positions.numpy(), dtype=np.float64)

    @property
    def range_m(self) -> np.ndarray:
        """float32 z-range image in the rectified left frame, NaN invalid (computed on
        demand: the navigation cycle does not need it)."""
        d = self.disparity_px
        return np.where(np.isfinite(d), self.rig.range_m(np.nan_to_num(d)), np.nan).astype(
            np.float32
        )


class StereoPipeline:
    """Rectify, match, filter, reproject, transform, downsample: one rig, one params."""

    def __init__(self, rig: StereoRig, params: StereoParams) -> None:
        self.rig = rig
        self.params = params
        n = derived_num_disparities(params, rig.focal_px, rig.baseline_m, rig.doffs_px)
        self.matcher = DisparityMatcher(params, n)
        f = params.filters
        self.far_m = min(
            f.max_range_m, math.sqrt(f.max_range_step_m * rig.focal_px * rig.baseline_m)
        )
        self.window_px = (
            rig.disparity_for_range_px(self.far_m),
            rig.disparity_for_range_px(f.min_range_m),
        )

    def disparity(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Filtered disparity of a raw grey pair."""
        lr, rr = self.rig.rectify(left, right)
        return self.matcher.compute(lr, rr, self.window_px)

    def process(
        self,
        left: Image,
        right: Image,
        T_map_camera: FloatArray,
        disparity_px: np.ndarray | None = None,
    ) -> StereoResult:
        """The pair through the pipeline; `disparity_px`, when given, is its
        `disparity` already computed (with these params, in another process)."""
        if disparity_px is None:
            disparity_px = self.disparity(grey(left, self.rig), grey(right, self.rig))
        elif disparity_px.shape != (self.rig.height_px, self.rig.width_px):
            raise PerceptionConfigError(
                f"disparity of shape {disparity_px.shape} for a "
                f"{self.rig.width_px}x{self.rig.height_px} rig; match the pair with this rig"
            )
        disp = disparity_px
        pts, _ = points_from_disparity(disp, self.rig, self.params.cloud.stride_px)
        cloud = voxel_cloud(to_map(pts, T_map_camera, self.rig), self.params.cloud.voxel_m)
        return StereoResult(disp, self.rig, cloud, float(np.isfinite(disp).mean()))
