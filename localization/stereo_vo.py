"""Stereo visual odometry for GPS-denied fusion (the paper's "beyond Earth" case):
ORB features, left-right matching on rectified rows with triangulation,
frame-to-frame motion by PnP with RANSAC (cv2.solvePnPRansac), and bundle
adjustment over a sliding window of frames with GTSAM's GenericStereoFactor3D.

Input is a rectified pair per frame (mono8 pixels) and the pair's calibration
from the two CameraInfo records (P of the right camera carries -fx * baseline).
Output is the left camera's pose in the first left camera's frame at each frame;
`vo_odometry` turns it into base_link poses (Odometry records, pose only) that
fusion joins as relative-motion factors (`SensorSet.visual_odometry`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import gtsam
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.errors import FusionError
from sunsync.datasets.records import CameraInfo, Odometry
from sunsync.localization.graph import quat_wxyz
from sunsync.localization.sensor_set import Extrinsic

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class StereoCalibration:
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    baseline_m: float

    @classmethod
    def of(cls, left: CameraInfo, right: CameraInfo) -> StereoCalibration:
        p_l, p_r = np.reshape(left.p, (3, 4)), np.reshape(right.p, (3, 4))
        baseline = -p_r[0, 3] / p_r[0, 0]
        if not baseline > 0.0:
            raise FusionError(
                f"camera_info of {right.frame_id}: P[0,3] = {p_r[0, 3]} gives no positive "
                "baseline; the pair must be rectified with the right camera's P holding -fx*B"
            )
        return cls(float(p_l[0, 0]), float(p_l[1, 1]), float(p_l[0, 2]), float(p_l[1, 2]), baseline)

    def k(self) -> FloatArray:
        return np.array([[self.fx_px, 0, self.cx_px], [0, self.fy_px, self.cy_px], [0, 0, 1.0]])

    def gtsam(self) -> gtsam.Cal3_S2Stereo:
        return gtsam.Cal3_S2Stereo(
            self.fx_px, self.fy_px, 0.0, self.cx_px, self.cy_px, self.baseline_m
        )


@dataclass(frozen=True)
class VoConfig:
    features: int = 800
    row_tolerance_px: float = 1.5  # rectified: a left-right match lies on the same row
    min_disparity_px: float = 1.0
    max_depth_m: float = 30.0
    ratio: float = 0.8  # Lowe's ratio test on temporal matches
    ransac_reprojection_px: float = 2.0
    min_inliers: int = 20
    window: int = 4  # frames in the bundle adjustment
    ba_iterations: int = 5
    pixel_sigma: float = 1.0


@dataclass
class _Frame:
    pose: gtsam.Pose3  # left camera in the first left camera's frame
    keypoints: FloatArray  # (n, 2) left pixels of the stereo-matched features
    right_u: FloatArray  # (n,)
    descriptors: NDArray[np.uint8]
    landmark: NDArray[np.int64]  # landmark id of each feature


@dataclass
class StereoVO:
    """Feed rectified pairs in time order with `add`; `poses` are the refined camera
    poses after each window bundle adjustment."""

    calibration: StereoCalibration
    config: VoConfig = field(default_factory=VoConfig)

    def __post_init__(self) -> None:
        self.orb = cv2.ORB.create(self.config.features)
        self.matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self.frames: list[_Frame] = []
        self.landmarks: dict[int, FloatArray] = {}  # id -> point in the first camera's frame
        self.next_id = 0

    def add(self, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> gtsam.Pose3:
        """Add one pair; returns the current left camera pose."""
        kp, ur, desc, pts_cam = self._stereo(left, right)
        if not self.frames:
            pose = gtsam.Pose3()
            ids = self._new_ids(len(kp))
        else:
            pose, ids = self._track(kp, desc, pts_cam)
        for i, lid in enumerate(ids):
            if lid not in self.landmarks:
                self.landmarks[int(lid)] = np.asarray(pose.transformFrom(pts_cam[i]))
        self.frames.append(_Frame(pose, kp, ur, desc, ids))
        if len(self.frames) >= 2:
            self._bundle_adjust()
        return self.frames[-1].pose

    @property
    def poses(self) -> list[gtsam.Pose3]:
        return [f.pose for f in self.frames]

    def _new_ids(self, n: int) -> NDArray[np.int64]:
        ids = np.arange(self.next_id, self.next_id + n, dtype=np.int64)
        self.next_id += n
        return ids

    def _stereo(
        self, left: NDArray[np.uint8], right: NDArray[np.uint8]
    ) -> tuple[FloatArray, FloatArray, NDArray[np.uint8], FloatArray]:
        """Left features with a right match on the same row: pixels, right u, descriptors
        and the triangulated point in the left camera's frame."""
        cfg, cal = self.config, self.calibration
        kl, dl = self.orb.detectAndCompute(np.ascontiguousarray(left), None)
        kr, dr = self.orb.detectAndCompute(np.ascontiguousarray(right), None)
        if dl is None or dr is None:
            return np.zeros((0, 2)), np.zeros(0), np.zeros((0, 32), np.uint8), np.zeros((0, 3))
        pl = np.array([k.pt for k in kl], dtype=np.float64)
        pr = np.array([k.pt for k in kr], dtype=np.float64)
        # candidates on the same rectified row with positive disparity; best Hamming match
        # both ways (mutual), so one right feature serves one left feature
        disparity = pl[:, None, 0] - pr[None, :, 0]
        band = (np.abs(pl[:, None, 1] - pr[None, :, 1]) <= cfg.row_tolerance_px) & (
            disparity >= cfg.min_disparity_px
        )
        fwd = self.matcher.match(dl, dr, mask=band.astype(np.uint8))
        back = self.matcher.match(dr, dl, mask=band.T.astype(np.uint8))
        back_of = {m.queryIdx: m.trainIdx for m in back}
        pairs = [
            (m.queryIdx, m.trainIdx)
            for m in fwd
            if back_of.get(m.trainIdx) == m.queryIdx and m.distance < 64
        ]
        if not pairs:
            return np.zeros((0, 2)), np.zeros(0), np.zeros((0, 32), np.uint8), np.zeros((0, 3))
        i, best_r = (np.array(v, dtype=np.intp) for v in zip(*pairs, strict=True))
        best = np.zeros(len(pl), dtype=np.intp)
        best[i] = best_r
        d = disparity[i, best[i]]
        z = cal.fx_px * cal.baseline_m / d
        keep = z < cfg.max_depth_m
        i, z = i[keep], z[keep]
        x = (pl[i, 0] - cal.cx_px) * z / cal.fx_px
        y = (pl[i, 1] - cal.cy_px) * z / cal.fy_px
        points = np.column_stack([x, y, z]).astype(np.float64)
        return pl[i], pr[best[i], 0].astype(np.float64), np.asarray(dl[i], np.uint8), points

    def _track(
        self, kp: FloatArray, desc: NDArray[np.uint8], pts_cam: FloatArray
    ) -> tuple[gtsam.Pose3, NDArray[np.int64]]:
        """Match against the previous frame; PnP-RANSAC on the matched landmarks."""
        cfg = self.config
        prev = self.frames[-1]
        ids = self._new_ids(len(kp))
        if len(kp) == 0 or len(prev.keypoints) == 0:
            raise FusionError("visual odometry lost track: a frame has no stereo features")
        pairs = self.matcher.knnMatch(desc, prev.descriptors, k=2)
        cur_i, prev_i = [], []
        for m in pairs:
            if len(m) == 2 and m[0].distance < cfg.ratio * m[1].distance:
                cur_i.append(m[0].queryIdx)
                prev_i.append(m[0].trainIdx)
        if len(cur_i) < cfg.min_inliers:
            raise FusionError(
                f"visual odometry lost track: {len(cur_i)} temporal matches (needs "
                f"{cfg.min_inliers}); the scene lacks texture or the frames are too far apart"
            )
        c, p = np.array(cur_i), np.array(prev_i)
        world = np.array([self.landmarks[int(prev.landmark[j])] for j in p])
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            world,
            kp[c],
            self.calibration.k(),
            None,
            reprojectionError=cfg.ransac_reprojection_px,
            iterationsCount=200,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
        if not ok or inliers is None or len(inliers) < cfg.min_inliers:
            raise FusionError("visual odometry lost track: PnP RANSAC found too few inliers")
        inl = inliers.ravel()
        ids[c[inl]] = prev.landmark[p[inl]]
        r_cw = cv2.Rodrigues(rvec)[0]  # world (first camera) -> current camera
        pose = gtsam.Pose3(gtsam.Rot3(r_cw.T), (-r_cw.T @ tvec).ravel())
        return pose, ids

    def _bundle_adjust(self) -> None:
        """Window BA: the oldest window pose fixed, stereo reprojection of every landmark
        seen twice or more in the window (Huber on pixels)."""
        cfg = self.config
        window = self.frames[-cfg.window :]
        seen: dict[int, int] = {}
        for f in window:
            for lid in f.landmark:
                seen[int(lid)] = seen.get(int(lid), 0) + 1
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        k = self.calibration.gtsam()
        noise = gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Huber.Create(1.345),
            gtsam.noiseModel.Isotropic.Sigma(3, cfg.pixel_sigma),
        )
        for n, f in enumerate(window):
            values.insert(gtsam.symbol("c", n), f.pose)
            for j, lid in enumerate(f.landmark):
                if seen[int(lid)] < 2:
                    continue
                meas = gtsam.StereoPoint2(f.keypoints[j, 0], f.right_u[j], f.keypoints[j, 1])
                graph.add(
                    gtsam.GenericStereoFactor3D(
                        meas, noise, gtsam.symbol("c", n), gtsam.symbol("l", int(lid)), k
                    )
                )
        for lid, count in seen.items():
            if count >= 2:
                values.insert(gtsam.symbol("l", lid), self.landmarks[lid])
        graph.add(gtsam.NonlinearEqualityPose3(gtsam.symbol("c", 0), window[0].pose))
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(cfg.ba_iterations)
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        for n, f in enumerate(window):
            f.pose = result.atPose3(gtsam.symbol("c", n))
        for lid, count in seen.items():
            if count >= 2:
                self.landmarks[lid] = np.asarray(result.atPoint3(gtsam.symbol("l", lid)))


def vo_odometry(
    t_ns: Sequence[int], camera_poses: Sequence[gtsam.Pose3], camera_in_base: Extrinsic
) -> list[Odometry]:
    """base_link poses in the first base_link frame from left-camera poses in the first
    camera frame: T_b0_b = T_bc T_c0_c T_bc^-1. Pose only; twist left zero."""
    r = Rotation.from_quat(np.asarray(camera_in_base.quat_wxyz), scalar_first=True).as_matrix()
    t_bc = gtsam.Pose3(gtsam.Rot3(r), np.asarray(camera_in_base.xyz_m, dtype=np.float64))
    out = []
    for t, pose in zip(t_ns, camera_poses, strict=True):
        b = t_bc.compose(pose).compose(t_bc.inverse())
        qw, qx, qy, qz = (float(v) for v in quat_wxyz(b.rotation()))
        x, y, z = (float(v) for v in b.translation())
        out.append(
            Odometry(
                int(t),
                "vo",
                "base_link",
                (x, y, z),
                (qw, qx, qy, qz),
                (0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0),
                (0.0,) * 36,
                (0.0,) * 36,
            )
        )
    return out
