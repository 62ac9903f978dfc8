"""Keyframe selection: about 2 Hz while moving, a slow heartbeat while parked.

The rate is `FusionConfig.keyframe_rate_hz` (2 Hz by default: at Hyperion's
0.3 m/s that is a pose every 15 cm, finer than the 1 m navigation cells, and
it keeps an hour of driving at 7200 keyframes) and `heartbeat_s` (60 s) while
the rover is slower than `moving_speed_mps`, so that a night parked adds only
a few keyframes. Candidates are the stamps of the densest motion stream; a
candidate within `gnss_association_s` of a GNSS fix is preferred so that fixes
land on keyframes, and when none comes within half a period more (a drop-out)
an un-anchored keyframe is taken. Batch and online share `keyframes_after`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit(cache=True)
def keyframes_after(
    t_ns: IntArray,
    speed_mps: FloatArray,
    anchored: NDArray[np.bool_],
    last_ns: int,
    moving_mps: float,
    moving_period_ns: int,
    parked_period_ns: int,
) -> NDArray[np.intp]:
    """Indices of the candidates (sorted stamps after the keyframe at `last_ns`) that
    become keyframes: due one period after the last, taken at an anchored candidate,
    or at any candidate once half a period overdue."""
    chosen = np.empty(t_ns.shape[0], dtype=np.intp)
    n = 0
    last = last_ns
    for i in range(t_ns.shape[0]):
        period = moving_period_ns if speed_mps[i] > moving_mps else parked_period_ns
        # 1 % of slack, so that jitter on a fix-aligned stamp does not skip a period
        due = t_ns[i] - last >= period - period // 100
        overdue = t_ns[i] - last >= period + period // 2
        if (due and anchored[i]) or overdue:
            chosen[n] = i
            n += 1
            last = t_ns[i]
    return chosen[:n]


def select_keyframes_all(
    t_ns: IntArray,
    speed_mps: FloatArray,
    anchored: NDArray[np.bool_],
    moving_mps: float,
    moving_period_ns: int,
    parked_period_ns: int,
) -> NDArray[np.intp]:
    """Batch selection over a whole stream: the first and last candidates are always
    keyframes."""
    if len(t_ns) == 0:
        return np.zeros(0, dtype=np.intp)
    rest = keyframes_after(
        np.ascontiguousarray(t_ns[1:], dtype=np.int64),
        np.ascontiguousarray(speed_mps[1:], dtype=np.float64),
        np.ascontiguousarray(anchored[1:], dtype=np.bool_),
        int(t_ns[0]),
        moving_mps,
        moving_period_ns,
        parked_period_ns,
    )
    chosen = np.concatenate([[0], rest + 1]).astype(np.intp)
    if chosen[-1] != len(t_ns) - 1:
        chosen = np.append(chosen, len(t_ns) - 1)
    return chosen
