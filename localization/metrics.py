"""Trajectory accuracy against ground truth.

Association follows evo's default: each estimate is paired with the nearest
ground-truth stamp, and kept only when the two are at most 0.01 s apart.
(Alignment, RPE and the `sunsync eval traj` command come with the
localization issue.)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

MAX_DIFF_S = 0.01  # evo's default --t_max_diff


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
