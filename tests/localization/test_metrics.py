"""Trajectory metrics against evo 1.38.1's published numbers, and the fast
(vectorised) pieces against slow obvious references."""

import itertools
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sunsync.datasets.errors import SunsyncError
from sunsync.localization.alignment import (
    Alignment,
    SimTransform,
    fit_alignment,
    quat_angle_rad,
    quat_to_matrix,
    umeyama,
    umeyama_yaw,
    yaw_rotation,
)
from sunsync.localization.metrics import (
    DeltaUnit,
    Statistics,
    Trajectory,
    align_trajectory,
    ape_rotation_deg,
    ape_translation_m,
    associate_trajectories,
    nearest_stamps,
    path_length_m,
    rpe,
    rpe_pairs,
)
from sunsync.localization.trajectory_io import read_trajectory

# evo prints 6 decimals; a value rounds to the published one when within half a unit
# of the last digit (5e-7 m).
EVO_6DP = 5e-7
# Exact recovery on noise-free data is limited by float64 round-off on coordinates of
# order 10 m: 1e-9 is ~1e5 ulp, far above round-off and far below any real error.
EXACT = 1e-9


def _random_traj(rng: np.random.Generator, n: int, *, stamps: bool = True) -> Trajectory:
    t = (1_700_000_000 * 10**9 + np.cumsum(rng.integers(20_000_000, 40_000_000, n))).astype(
        np.int64
    )
    xyz = np.cumsum(rng.normal(0.0, 0.3, (n, 3)), axis=0)
    q = Rotation.random(n, random_state=rng).as_quat()  # xyzw
    return Trajectory(t if stamps else None, xyz, np.column_stack([q[:, 3], q[:, :3]]))


def _evaluate(ref_full: Trajectory, est_full: Trajectory, alignment: Alignment):  # type: ignore[no-untyped-def]
    i, j = associate_trajectories(ref_full, est_full)
    ref, est = ref_full.subset(i), est_full.subset(j)
    aligned, _ = align_trajectory(ref, est, alignment)
    return ref, aligned


# --- evo's published numbers ---------------------------------------------------------


@pytest.fixture
def tum_pair(shared_data):  # type: ignore[no-untyped-def]
    folder = shared_data("trajectories")
    return (
        read_trajectory(str(folder / "freiburg1_xyz-groundtruth.txt")),
        read_trajectory(str(folder / "freiburg1_xyz-rgbdslam.txt")),
    )


@pytest.mark.parametrize(
    ("alignment", "rmse_m"), [(Alignment.NONE, 0.020079), (Alignment.SE3, 0.013470)]
)
def test_tum_ape_matches_evo(tum_pair, alignment: Alignment, rmse_m: float) -> None:  # type: ignore[no-untyped-def]
    ref, est = _evaluate(*tum_pair, alignment)
    assert abs(Statistics.of(ape_translation_m(ref, est)).rmse - rmse_m) <= EVO_6DP


def test_tum_rpe_one_frame_matches_evo(tum_pair) -> None:  # type: ignore[no-untyped-def]
    ref, est = _evaluate(*tum_pair, Alignment.NONE)
    i, j = rpe_pairs(est, 1, DeltaUnit.FRAMES)
    trans_m, _ = rpe(ref, est, i, j)
    assert abs(Statistics.of(trans_m).rmse - 0.005764) <= EVO_6DP


@pytest.mark.parametrize(
    ("alignment", "rmse_m"), [(Alignment.NONE, 12.191233), (Alignment.SE3, 0.512301)]
)
def test_bag_amcl_against_odom_matches_evo(
    shared_data, alignment: Alignment, rmse_m: float
) -> None:  # type: ignore[no-untyped-def]
    bag = shared_data("bags", "nav2_turtlebot.mcap")
    odom = read_trajectory(f"bag:{bag}:/odom")
    amcl = read_trajectory(f"bag:{bag}:/amcl_pose")
    assert (len(odom), len(amcl)) == (2639, 135)
    # README: path length of /odom 34.32 m (2 decimals given)
    assert abs(path_length_m(odom.positions_m) - 34.32) <= 0.005
    ref, est = _evaluate(odom, amcl, alignment)
    assert abs(Statistics.of(ape_translation_m(ref, est)).rmse - rmse_m) <= EVO_6DP


# --- alignment -----------------------------------------------------------------------


def _points(seed: int, n: int = 50) -> tuple[np.random.Generator, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng, rng.normal(0.0, 5.0, (n, 3))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_umeyama_recovers_se3_and_sim3(seed: int) -> None:
    rng, x = _points(seed)
    r = Rotation.random(random_state=rng).as_matrix()
    t = rng.normal(0.0, 10.0, 3)
    s = float(rng.uniform(0.2, 5.0))
    rigid = umeyama(x, x @ r.T + t)
    assert np.abs(rigid.rotation - r).max() <= EXACT
    assert np.abs(rigid.translation_m - t).max() <= EXACT
    assert rigid.scale == 1.0
    sim = umeyama(x, s * x @ r.T + t, with_scale=True)
    assert np.abs(sim.rotation - r).max() <= EXACT
    assert np.abs(sim.translation_m - t).max() <= EXACT
    assert abs(sim.scale - s) <= EXACT


def test_umeyama_never_returns_a_reflection() -> None:
    # A mirrored point set is best fitted by a reflection; Umeyama's S keeps det R = +1.
    _, x = _points(4)
    fit = umeyama(x, x * np.array([1.0, 1.0, -1.0]))
    assert abs(np.linalg.det(fit.rotation) - 1.0) <= EXACT


@pytest.mark.parametrize("seed", [5, 6])
def test_yaw_alignment_recovers_yaw_and_translation(seed: int) -> None:
    rng, x = _points(seed)
    yaw = float(rng.uniform(-np.pi, np.pi))
    t = rng.normal(0.0, 10.0, 3)
    fit = umeyama_yaw(x, x @ yaw_rotation(yaw).T + t)
    assert np.abs(fit.rotation - yaw_rotation(yaw)).max() <= EXACT
    assert np.abs(fit.translation_m - t).max() <= EXACT


def test_yaw_alignment_is_the_least_squares_yaw_on_noisy_data() -> None:
    # Slow reference: the cost on a 0.01 degree grid of yaws, each with its best translation.
    rng, x = _points(7)
    y = x @ Rotation.from_euler("xyz", [0.1, -0.05, 0.7]).as_matrix().T + rng.normal(
        0, 0.5, x.shape
    )
    fit = umeyama_yaw(x, y)

    def cost(rot: np.ndarray) -> np.ndarray:
        xr = np.einsum("kij,nj->kni", rot, x)
        t = y.mean(axis=0) - xr.mean(axis=1)
        return np.sum((y - xr - t[:, None, :]) ** 2, axis=(1, 2))

    grid = np.radians(np.arange(-180.0, 180.0, 0.01))
    best = cost(np.stack([yaw_rotation(g) for g in grid])).min()
    assert cost(fit.rotation[None])[0] <= best + 1e-9  # m^2; closed form beats any grid yaw


def test_alignment_on_first_poses_uses_only_those() -> None:
    rng = np.random.default_rng(8)
    ref = _random_traj(rng, 40)
    r = Rotation.random(random_state=rng).as_matrix()
    moved = ref.transformed(SimTransform(r, np.array([1.0, 2.0, 3.0])))
    # corrupt the tail: alignment on the first 10 poses must ignore it
    xyz = np.array(moved.positions_m)
    xyz[10:] += 100.0
    est = Trajectory(moved.t_ns, xyz, moved.quat_wxyz)
    aligned, fit = align_trajectory(ref, est, Alignment.SE3, n_first=10)
    assert np.abs(aligned.positions_m[:10] - ref.positions_m[:10]).max() <= EXACT
    assert np.abs(fit.rotation - r.T).max() <= EXACT
    # orientations are rotated too: APE rotation of the clean head is zero
    assert ape_rotation_deg(ref.subset(np.arange(10)), aligned.subset(np.arange(10))).max() <= 1e-6


def test_fit_alignment_none_is_identity() -> None:
    _, x = _points(9)
    fit = fit_alignment(x, x + 5.0, Alignment.NONE)
    assert np.array_equal(fit.apply_positions(x), x)


# --- association ---------------------------------------------------------------------


def _slow_associate(ref: Trajectory, est: Trajectory, max_diff_s: float, offset_s: float):  # type: ignore[no-untyped-def]
    """evo's documented rule, pose by pose with argmin over float seconds."""
    assert ref.t_ns is not None and est.t_ns is not None
    t_ref = ref.t_ns / 1e9
    t_est = est.t_ns / 1e9 + offset_s
    pairs = []
    if len(est) > len(ref):
        for a, t in enumerate(t_ref):
            b = int(np.argmin(np.abs(t_est - t)))
            if abs(t_est[b] - t) <= max_diff_s:
                pairs.append((a, b))
    else:
        for b, t in enumerate(t_est):
            a = int(np.argmin(np.abs(t_ref - t)))
            if abs(t_ref[a] - t) <= max_diff_s:
                pairs.append((a, b))
    return pairs


@pytest.mark.parametrize(
    ("n_ref", "n_est", "offset_s"), [(300, 80, 0.0), (60, 200, 0.0), (90, 90, 0.3)]
)
def test_association_equals_slow_reference(n_ref: int, n_est: int, offset_s: float) -> None:
    rng = np.random.default_rng(n_ref + n_est)
    ref, est = _random_traj(rng, n_ref), _random_traj(rng, n_est)
    shifted = Trajectory(est.t_ns - round(offset_s * 1e9), est.positions_m, est.quat_wxyz)
    i, j = associate_trajectories(ref, shifted, 0.01, offset_s)
    assert len(i) > 5  # the random stamps do produce matches
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == _slow_associate(
        ref, shifted, 0.01, offset_s
    )


def test_nearest_stamp_ties_go_to_the_first_index_as_argmin() -> None:
    pool = np.array([30, 10, 20, 20, 10], dtype=np.int64)
    query = np.array([15, 25, 0, 40, 20], dtype=np.int64)
    idx, diff = nearest_stamps(query, pool)
    expected = [int(np.argmin(np.abs(pool - q))) for q in query]
    assert idx.tolist() == expected
    assert diff.tolist() == [int(np.abs(pool - q).min()) for q in query]


def test_association_without_stamps_is_by_index() -> None:
    rng = np.random.default_rng(10)
    a, b = _random_traj(rng, 20, stamps=False), _random_traj(rng, 20)
    i, j = associate_trajectories(a, b)
    assert i.tolist() == j.tolist() == list(range(20))
    with pytest.raises(SunsyncError, match="same number of poses"):
        associate_trajectories(a, _random_traj(rng, 21))


def test_association_without_matches_says_what_to_do() -> None:
    rng = np.random.default_rng(11)
    ref = _random_traj(rng, 10)
    est = Trajectory(ref.t_ns + 10**12, ref.positions_m, ref.quat_wxyz)
    with pytest.raises(SunsyncError, match="max-diff"):
        associate_trajectories(ref, est)


# --- APE / RPE against slow references -------------------------------------------------


def _se3(traj: Trajectory) -> np.ndarray:
    q = traj.quat_wxyz
    poses = np.tile(np.eye(4), (len(traj), 1, 1))
    poses[:, :3, :3] = Rotation.from_quat(np.column_stack([q[:, 1:], q[:, :1]])).as_matrix()
    poses[:, :3, 3] = traj.positions_m
    return poses


def _angle_deg(rot: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0))))


def _slow_rpe(ref: Trajectory, est: Trajectory, pairs: list[tuple[int, int]]):  # type: ignore[no-untyped-def]
    q, p = _se3(ref), _se3(est)
    trans, rot = [], []
    for i, j in pairs:
        q_rel = np.linalg.inv(q[i]) @ q[j]
        p_rel = np.linalg.inv(p[i]) @ p[j]
        e = np.linalg.inv(q_rel) @ p_rel
        trans.append(np.linalg.norm(e[:3, 3]))
        rot.append(_angle_deg(e[:3, :3]))
    return np.array(trans), np.array(rot)


def _noisy_copy(rng: np.random.Generator, ref: Trajectory) -> Trajectory:
    noise = Rotation.from_rotvec(rng.normal(0.0, 0.05, (len(ref), 3)))
    q = ref.quat_wxyz
    rot = Rotation.from_quat(np.column_stack([q[:, 1:], q[:, :1]])) * noise
    xyzw = rot.as_quat()
    return Trajectory(
        ref.t_ns,
        ref.positions_m + rng.normal(0.0, 0.05, ref.positions_m.shape),
        np.column_stack([xyzw[:, 3], xyzw[:, :3]]),
    )


@pytest.mark.parametrize(("delta", "all_pairs"), [(1, False), (3, False), (2, True)])
def test_rpe_frames_equals_slow_reference(delta: int, all_pairs: bool) -> None:
    rng = np.random.default_rng(12 + delta)
    ref = _random_traj(rng, 30)
    est = _noisy_copy(rng, ref)
    i, j = rpe_pairs(est, delta, DeltaUnit.FRAMES, all_pairs=all_pairs)
    if all_pairs:
        expected = [(k, k + delta) for k in range(30 - delta)]
    else:
        ids = list(range(0, 30, delta))
        expected = list(itertools.pairwise(ids))
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == expected
    trans_m, rot_deg = rpe(ref, est, i, j)
    slow_m, slow_deg = _slow_rpe(ref, est, expected)
    assert np.abs(trans_m - slow_m).max() <= EXACT  # m
    # arccos of the trace (the slow way) is only good to ~1e-6 deg for small angles
    assert np.abs(rot_deg - slow_deg).max() <= 1e-5


def _slow_path_pairs(positions_m: np.ndarray, delta_m: float) -> list[tuple[int, int]]:
    """evo's --delta_unit m rule: walk the path, take an index when the path since
    the last taken one reaches delta, pair consecutive taken indices."""
    ids, path = [], 0.0
    for k in range(1, len(positions_m)):
        path += float(np.linalg.norm(positions_m[k] - positions_m[k - 1]))
        if path >= delta_m:
            ids.append(k)
            path = 0.0
    return list(itertools.pairwise(ids))


@pytest.mark.parametrize("delta_m", [0.5, 1.0, 2.5])
def test_rpe_metres_pairs_equal_slow_reference(delta_m: float) -> None:
    rng = np.random.default_rng(20)
    ref = _random_traj(rng, 60)
    est = _noisy_copy(rng, ref)
    i, j = rpe_pairs(est, delta_m, DeltaUnit.METRES)
    expected = _slow_path_pairs(np.asarray(est.positions_m), delta_m)
    assert len(expected) >= 3
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == expected
    trans_m, _ = rpe(ref, est, i, j)
    assert np.abs(trans_m - _slow_rpe(ref, est, expected)[0]).max() <= EXACT


def test_rpe_bad_deltas_raise() -> None:
    est = _random_traj(np.random.default_rng(21), 10)
    for delta, unit in [(0, DeltaUnit.FRAMES), (1.5, DeltaUnit.FRAMES), (-1.0, DeltaUnit.METRES)]:
        with pytest.raises(SunsyncError, match="delta"):
            rpe_pairs(est, delta, unit)
    with pytest.raises(SunsyncError, match="smaller --delta"):
        rpe_pairs(est, 1e6, DeltaUnit.METRES)


def test_ape_rotation_and_statistics_equal_slow_reference() -> None:
    rng = np.random.default_rng(22)
    ref = _random_traj(rng, 25)
    est = _noisy_copy(rng, ref)
    q, p = _se3(ref), _se3(est)
    slow = np.array([_angle_deg((np.linalg.inv(q[k]) @ p[k])[:3, :3]) for k in range(25)])
    fast = ape_rotation_deg(ref, est)
    assert np.abs(fast - slow).max() <= 1e-5  # deg; arccos-trace precision, as above
    e = ape_translation_m(ref, est)
    stats = Statistics.of(e)
    assert stats.sse == pytest.approx(sum(float(v) ** 2 for v in e), rel=1e-12)
    assert stats.rmse == pytest.approx(np.sqrt(stats.sse / 25), rel=1e-12)
    assert stats.std == pytest.approx(np.sqrt(np.mean((e - e.mean()) ** 2)), rel=1e-12)
    assert (stats.min, stats.max, stats.median) == (e.min(), e.max(), np.median(e))


def test_quaternion_helpers_agree_with_scipy() -> None:
    rng = np.random.default_rng(23)
    xyzw = Rotation.random(20, random_state=rng).as_quat()
    wxyz = np.column_stack([xyzw[:, 3], xyzw[:, :3]])
    assert np.abs(quat_to_matrix(wxyz) - Rotation.from_quat(xyzw).as_matrix()).max() <= 1e-12
    assert np.abs(quat_angle_rad(wxyz) - Rotation.from_quat(xyzw).magnitude()).max() <= 1e-12


def test_trajectory_is_frozen_and_validated() -> None:
    traj = _random_traj(np.random.default_rng(24), 5)
    with pytest.raises(ValueError, match="read-only"):
        traj.positions_m[0, 0] = 1.0
    with pytest.raises(SunsyncError, match="one stamp per pose"):
        Trajectory(np.zeros(4, np.int64), traj.positions_m, traj.quat_wxyz)
    with pytest.raises(SunsyncError, match=r"\(N, 3\)"):
        Trajectory(None, np.zeros((5, 2)), traj.quat_wxyz)


def test_metrics_module_keeps_mission_runner_api() -> None:
    # associate / ate_rmse_m: estimate-to-nearest-reference pairs, unaligned RMSE
    from sunsync.localization.metrics import associate, ate_rmse_m

    t = np.arange(10, dtype=np.int64) * 10**8
    est_i, ref_i = associate(t + 3_000_000, t)
    assert est_i.tolist() == ref_i.tolist() == list(range(10))
    xyz = np.zeros((10, 3))
    assert ate_rmse_m(t, xyz + np.array([3.0, 4.0, 0.0]), t, xyz) == pytest.approx(5.0, abs=1e-12)


def test_readers_are_importable_without_data(tmp_path: Path) -> None:
    f = tmp_path / "t.txt"
    f.write_text("1.5 0 0 0 0 0 0 1\n")
    assert read_trajectory(str(f)).t_ns.tolist() == [1_500_000_000]  # type: ignore[union-attr]
