"""Stereo VO (ORB, PnP-RANSAC, window bundle adjustment) on a rendered textured
plane with known motion, and GPS-denied fusion of wheel odometry with it."""

import numpy as np
import pytest
from loc_stereo_scene import HEIGHT_M, camera_infos, camera_pose, pair, texture
from scipy.spatial.transform import Rotation
from sunsync.datasets.records import Odometry
from sunsync.localization.sensor_set import Extrinsic, SensorSet, fuse
from sunsync.localization.stereo_vo import StereoCalibration, StereoVO, vo_odometry

FRAMES, STEP_M, TURN_RAD, DT_S = 20, 0.15, 0.01, 0.5
T0_NS = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def run():  # type: ignore[no-untyped-def]
    tex = texture(0)
    vo = StereoVO(StereoCalibration.of(*camera_infos()))
    poses = []  # base_link (x, y, yaw)
    x = y = yaw = 0.0
    for _ in range(FRAMES):
        vo.add(*pair(tex, x, y, yaw))
        poses.append((x, y, yaw))
        x, y, yaw = x + STEP_M * np.cos(yaw), y + STEP_M * np.sin(yaw), yaw + TURN_RAD
    return vo, np.array(poses)


def test_vo_tracks_the_plane_within_one_percent(run) -> None:  # type: ignore[no-untyped-def]
    vo, poses = run
    r0, c0 = camera_pose(*poses[0])
    _, c_end = camera_pose(*poses[-1])
    true_rel = r0.T @ (c_end - c0)  # in the first camera's frame
    est = np.asarray(vo.poses[-1].translation())
    distance = STEP_M * (FRAMES - 1)
    assert np.linalg.norm(est - true_rel) < 0.01 * distance  # the 1 % of distance


def test_gps_denied_fusion_beats_odometry_alone(run) -> None:  # type: ignore[no-untyped-def]
    vo, poses = run
    t_frames = [T0_NS + int(k * DT_S * 1e9) for k in range(FRAMES)]
    r_bc, _ = camera_pose(0.0, 0.0, 0.0)  # optical axes in base_link (yaw 0)
    camera = Extrinsic(
        (0.0, 0.0, HEIGHT_M), tuple(Rotation.from_matrix(r_bc).as_quat(scalar_first=True))
    )
    visual = vo_odometry(t_frames, vo.poses, camera)
    # wheel odometry at 10 Hz with a 3 % scale error (slip on loose soil)
    n = 5 * (FRAMES - 1) + 1
    cov = tuple(float(v) for v in np.diag([1e-4, 1e-4, 1e6, 1e6, 1e6, 1e-4]).ravel())
    odom = [
        Odometry(
            T0_NS + int(i * 0.1e9),
            "odom",
            "base_link",
            (0.0, 0.0, 0.0),
            (1.0, 0.0, 0.0, 0.0),
            (1.03 * STEP_M / DT_S, 0.0, 0.0),
            (0.0, 0.0, TURN_RAD / DT_S),
            (0.0,) * 36,
            cov,
        )
        for i in range(n)
    ]
    truth_end = poses[-1, :2] - poses[0, :2]
    alone = fuse(SensorSet(odometry=odom), covariance_t_ns=[])
    both = fuse(SensorSet(odometry=odom, visual_odometry=visual), covariance_t_ns=[])
    err_alone = np.linalg.norm(np.array(alone.final_position_m[:2]) - truth_end)
    err_both = np.linalg.norm(np.array(both.final_position_m[:2]) - truth_end)
    distance = STEP_M * (FRAMES - 1)
    assert err_alone > 0.025 * distance  # the 3 % scale error shows
    assert err_both < 0.01 * distance
