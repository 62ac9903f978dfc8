"""Trajectory accuracy against a reference: association, alignment, APE and RPE.

The definitions are evo's (Grupp, github.com/MichaelGrupp/evo, documented in
its wiki "Metrics"), implemented here from the formulas:

- Association (evo's default "nearest time"): the trajectory with fewer poses
  is walked; each of its poses is paired with the nearest stamp of the other
  (after adding `offset_s` to the estimate's stamps) and kept when they are at
  most `max_diff_s` apart (0.01 s). A pose of the longer one can serve twice.
- Alignment: the estimate is aligned onto the reference (`alignment`).
- APE translation: |p_est,i - p_ref,i| in metres. APE rotation: the angle of
  q_ref,i^-1 q_est,i, in degrees.
- RPE: for index pairs (i, j), E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j), Q the
  reference and P the estimate poses; translation error |t(E)| in metres,
  rotation error angle(R(E)) in degrees. The pairs come from the estimate: in
  frames, i = 0, delta, 2 delta, ... and consecutive ones are paired; in
  metres, walking the estimate's path, an index is taken each time the path
  since the last taken index (or since the start) reaches delta.
- Statistics (evo's): rmse, mean, median, max, min, std (population), sse.

`associate` and `ate_rmse_m` are the mission runner's quick unaligned check:
each estimate is paired with the nearest ground-truth stamp.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from sunsync.datasets.errors import SunsyncError
from sunsync.localization.alignment import (
    Alignment,
    SimTransform,
    fit_alignment,
    quat_angle_rad,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_rotate,
)

MAX_DIFF_S = 0.01  # evo's default --t_max_diff
Array = NDArray[np.float64]


class DeltaUnit(enum.Enum):
    """Unit of the RPE delta, as evo's --delta_unit."""

    FRAMES = "f"
    METRES = "m"


def _frozen(a: NDArray[np.generic]) -> NDArray[np.generic]:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Trajectory:
    """Poses in time order: T_frame_body at each stamp.

    `t_ns` is None for path-only formats (KITTI); such trajectories are
    associated by index. Arrays are copied and made read-only."""

    t_ns: NDArray[np.int64] | None
    positions_m: Array  # (N, 3)
    quat_wxyz: Array  # (N, 4), unit

    def __post_init__(self) -> None:
        p = np.asarray(self.positions_m, dtype=np.float64)
        q = np.asarray(self.quat_wxyz, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or q.shape != (p.shape[0], 4):
            msg = (
                "a trajectory needs (N, 3) positions and (N, 4) quaternions, "
                f"got {p.shape}, {q.shape}"
            )
            raise SunsyncError(msg)
        object.__setattr__(self, "positions_m", _frozen(p))
        object.__setattr__(self, "quat_wxyz", _frozen(quat_normalize(q) if len(q) else q))
        if self.t_ns is not None:
            t = np.asarray(self.t_ns, dtype=np.int64)
            if t.shape != (p.shape[0],):
                msg = f"a trajectory needs one stamp per pose, got {t.shape} for {p.shape[0]} poses"
                raise SunsyncError(msg)
            object.__setattr__(self, "t_ns", _frozen(t))

    def __len__(self) -> int:
        return int(self.positions_m.shape[0])

    def subset(self, idx: NDArray[np.intp]) -> Trajectory:
        """The poses at `idx` (repeats allowed)."""
        t = None if self.t_ns is None else self.t_ns[idx]
        return Trajectory(t, self.positions_m[idx], self.quat_wxyz[idx])

    def transformed(self, transform: SimTransform) -> Trajectory:
        """T * pose for every pose: positions s R p + t, orientations R q."""
        return Trajectory(
            self.t_ns,
            transform.apply_positions(self.positions_m),
            transform.apply_quats(self.quat_wxyz),
        )


@dataclass(frozen=True)
class Statistics:
    """evo's error statistics of one metric."""

    rmse: float
    mean: float
    median: float
    max: float
    min: float
    std: float
    sse: float

    @staticmethod
    def of(errors: Array) -> Statistics:
        e = np.asarray(errors, dtype=np.float64)
        if e.size == 0:
            raise SunsyncError("no error values to summarise; the metric found no pose pairs")
        sse = float(np.sum(e**2))
        return Statistics(
            rmse=float(np.sqrt(sse / e.size)),
            mean=float(np.mean(e)),
            median=float(np.median(e)),
            max=float(np.max(e)),
            min=float(np.min(e)),
            std=float(np.std(e)),
            sse=sse,
        )

    def as_dict(self) -> dict[str, float]:
        return {
            "rmse": self.rmse,
            "mean": self.mean,
            "median": self.median,
            "max": self.max,
            "min": self.min,
            "std": self.std,
            "sse": self.sse,
        }


# --- association ---------------------------------------------------------------


def associate(
    est_t_ns: NDArray[np.int64], ref_t_ns: NDArray[np.int64], max_diff_s: float = MAX_DIFF_S
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Index pairs (estimate, reference) of the nearest stamps within max_diff_s."""
    ref_t = np.asarray(ref_t_ns, dtype=np.int64)
    order = np.argsort(ref_t)
    ref_sorted = ref_t[order]
    est = np.asarray(est_t_ns, dtype=np.int64)
    hi = np.clip(np.searchsorted(ref_sorted, est), 1, len(ref_sorted) - 1)
    lo = hi - 1
    nearest = np.where(np.abs(ref_sorted[lo] - est) <= np.abs(ref_sorted[hi] - est), lo, hi)
    ok = np.abs(ref_sorted[nearest] - est) <= max_diff_s * 1e9
    return np.flatnonzero(ok), order[nearest[ok]]


def nearest_stamps(
    query_t_ns: NDArray[np.int64], pool_t_ns: NDArray[np.int64]
) -> tuple[NDArray[np.intp], NDArray[np.int64]]:
    """For each query stamp, the index in `pool` of the nearest stamp and |difference| ns.

    Ties go to the lowest pool index, as numpy.argmin over the pool would."""
    pool = np.asarray(pool_t_ns, dtype=np.int64)
    query = np.asarray(query_t_ns, dtype=np.int64)
    if pool.size == 0:
        return np.zeros(query.shape, np.intp), np.full(query.shape, np.iinfo(np.int64).max)
    order = np.argsort(pool, kind="stable")
    ps = pool[order]
    hi = np.minimum(np.searchsorted(ps, query, side="left"), ps.size - 1)
    lo = np.maximum(hi - 1, 0)
    lo = np.searchsorted(ps, ps[lo], side="left")  # first of a run of equal stamps
    d_lo, d_hi = np.abs(ps[lo] - query), np.abs(ps[hi] - query)
    pick_lo = (d_lo < d_hi) | ((d_lo == d_hi) & (order[lo] < order[hi]))
    best = np.where(pick_lo, lo, hi)
    return order[best], np.where(pick_lo, d_lo, d_hi)


def associate_trajectories(
    ref: Trajectory,
    est: Trajectory,
    max_diff_s: float = MAX_DIFF_S,
    offset_s: float = 0.0,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Index pairs (reference, estimate) as evo associates them (see module doc).

    Without stamps on either side the poses are paired by index, which needs
    equal lengths (as evo's KITTI mode)."""
    if ref.t_ns is None or est.t_ns is None:
        if len(ref) != len(est):
            msg = (
                f"a trajectory without stamps (KITTI) is associated by index, but the "
                f"reference has {len(ref)} poses and the estimate {len(est)}; give both the "
                "same number of poses, or use files with stamps (TUM)"
            )
            raise SunsyncError(msg)
        idx = np.arange(len(ref), dtype=np.intp)
        return idx, idx.copy()
    est_t = est.t_ns + np.int64(round(offset_s * 1e9))
    max_diff_ns = round(max_diff_s * 1e9)
    if len(est) > len(ref):  # walk the shorter one, as evo does
        j, diff = nearest_stamps(ref.t_ns, est_t)
        keep = diff <= max_diff_ns
        i_ref, i_est = np.flatnonzero(keep), j[keep]
    else:
        i, diff = nearest_stamps(est_t, ref.t_ns)
        keep = diff <= max_diff_ns
        i_ref, i_est = i[keep], np.flatnonzero(keep)
    if i_ref.size == 0:
        msg = (
            f"no pose of the estimate is within {max_diff_s} s of a reference stamp "
            f"(offset {offset_s} s); check both are on the same clock, or raise --max-diff"
        )
        raise SunsyncError(msg)
    return i_ref.astype(np.intp), i_est.astype(np.intp)


# --- alignment -------------------------------------------------------------------


def align_trajectory(
    ref: Trajectory, est: Trajectory, alignment: Alignment, n_first: int | None = None
) -> tuple[Trajectory, SimTransform]:
    """`est` aligned onto the associated `ref` (same length), fitted on the first
    `n_first` pairs (None: all), and the transform T_ref_est used."""
    if len(ref) != len(est):
        msg = f"align associated trajectories: {len(ref)} reference vs {len(est)} estimate poses"
        raise SunsyncError(msg)
    n = len(est) if n_first is None else n_first
    if n < 1:
        raise SunsyncError(f"align on at least one pose, not {n_first}; pass a positive count")
    transform = fit_alignment(est.positions_m[:n], ref.positions_m[:n], alignment)
    return est.transformed(transform), transform


# --- errors ------------------------------------------------------------------------


def ape_translation_m(ref: Trajectory, est: Trajectory) -> Array:
    """Per-pose absolute position error of associated trajectories, metres."""
    return np.asarray(np.linalg.norm(est.positions_m - ref.positions_m, axis=1))


def ape_rotation_deg(ref: Trajectory, est: Trajectory) -> Array:
    """Per-pose angle of q_ref^-1 q_est, degrees."""
    rel = quat_multiply(quat_conjugate(ref.quat_wxyz), est.quat_wxyz)
    return np.degrees(quat_angle_rad(rel))


def path_length_m(positions_m: Array) -> float:
    """Sum of the distances between consecutive positions."""
    p = np.asarray(positions_m, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def distances_travelled_m(positions_m: Array) -> Array:
    """Path length from the first position to each position, metres."""
    p = np.asarray(positions_m, dtype=np.float64)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


@njit(cache=True)
def _path_ids(positions_m: Array, delta_m: float) -> NDArray[np.int64]:
    # Sequential by nature: the path restarts from each index taken. The sum is
    # accumulated step by step, as evo does, so a threshold crossing is decided
    # on the same floating-point value.
    n = positions_m.shape[0]
    out = np.empty(n, np.int64)
    k = 0
    path = 0.0
    for i in range(1, n):
        d = positions_m[i] - positions_m[i - 1]
        path += np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if path >= delta_m:
            out[k] = i
            k += 1
            path = 0.0
    return out[:k]


def rpe_pairs(
    est: Trajectory, delta: float, unit: DeltaUnit, *, all_pairs: bool = False
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Index pairs (i, j) of the RPE, chosen on the estimate (see module doc).

    `all_pairs` (frames only) uses every (i, i + delta) instead of consecutive
    pairs of i = 0, delta, 2 delta, ..."""
    n = len(est)
    if unit is DeltaUnit.FRAMES:
        if delta < 1 or int(delta) != delta:
            raise SunsyncError(f"an RPE delta in frames must be a whole number >= 1, not {delta}")
        step = int(delta)
        if all_pairs:
            i = np.arange(max(n - step, 0), dtype=np.intp)
            return i, i + step
        ids = np.arange(0, n, step, dtype=np.intp)
    else:
        if not delta > 0.0:
            raise SunsyncError(f"an RPE delta in metres must be > 0, not {delta}")
        if all_pairs:
            raise SunsyncError(
                "all_pairs is supported for a delta in frames only; use --delta-unit f"
            )
        if n == 0:
            ids = np.zeros(0, np.intp)
        else:
            ids = _path_ids(np.ascontiguousarray(est.positions_m), float(delta)).astype(np.intp)
    if ids.size < 2:
        msg = (
            f"RPE delta {delta} {unit.value} gives no pose pairs on a trajectory of {n} poses "
            f"(path {path_length_m(est.positions_m):.3f} m); use a smaller --delta"
        )
        raise SunsyncError(msg)
    return ids[:-1], ids[1:]


def rpe(
    ref: Trajectory, est: Trajectory, i: NDArray[np.intp], j: NDArray[np.intp]
) -> tuple[Array, Array]:
    """Per-pair RPE of associated trajectories: (translation m, rotation deg).

    |t(E)| = |R_Pi^T (p_j - p_i) - R_Qi^T (q_j - q_i)|, because the rotation
    (Q_i^-1 Q_j)^-1 in front does not change a norm."""
    q_ref, q_est = ref.quat_wxyz, est.quat_wxyz
    t_ref = quat_rotate(quat_conjugate(q_ref[i]), ref.positions_m[j] - ref.positions_m[i])
    t_est = quat_rotate(quat_conjugate(q_est[i]), est.positions_m[j] - est.positions_m[i])
    trans = np.linalg.norm(t_est - t_ref, axis=1)
    rel_ref = quat_multiply(quat_conjugate(q_ref[i]), q_ref[j])
    rel_est = quat_multiply(quat_conjugate(q_est[i]), q_est[j])
    rot = np.degrees(quat_angle_rad(quat_multiply(quat_conjugate(rel_ref), rel_est)))
    return np.asarray(trans), np.asarray(rot)


def ate_rmse_m(
    est_t_ns: NDArray[np.int64],
    est_xyz_m: NDArray[np.float64],
    ref_t_ns: NDArray[np.int64],
    ref_xyz_m: NDArray[np.float64],
) -> float:
    """Unaligned absolute trajectory error (translation RMSE), both in the same frame."""
    i, j = associate(est_t_ns, ref_t_ns)
    if i.size == 0:
        raise ValueError("no estimate is within 0.01 s of a ground-truth stamp")
    err = np.asarray(est_xyz_m)[i] - np.asarray(ref_xyz_m)[j]
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
