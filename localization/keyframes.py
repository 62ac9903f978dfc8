"""Keyframe selection: about 2 Hz while moving, a slow heartbeat while parked.

The rate is `FusionConfig.keyframe_rate_hz` (2 Hz by default: at Hyperion's
0.3 m/s that is a pose every 15 cm, finer than the 1 m navigation cells, and
it keeps an hour of driving at 7200 keyframes) and `heartbeat_s` (60 s) while
the rover is slower than `moving_speed_mps`, so that a night parked adds only
a few keyframes. Candidates are the stamps of the densest motion stream; a
candidate within `gnss_association_s` of a GNSS fix is *anchored*, and every fix
should land on a keyframe, for the fix (and the tilt and heading sampled with it)
is what holds the pose. So an anchored candidate is taken once a period has passed
since the last anchored keyframe, and any candidate once a period has passed since
the last keyframe (parked, half a period more, to prefer a fix). With 1 Hz fixes,
5 Hz odometry and a 0.5 s period the keyframes fall at 0, 0.6, 1.0, 1.6, 2.0 s:
every fix used, at most two keyframes a period. The earlier rule (anchored when a
period after the last keyframe, any candidate half a period overdue) gave 0, 0.8,
1.6, 2.4, 3.0 s and fused one fix in three. Batch and online share `keyframes_after`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: `last_anchored_ns` before any anchored keyframe: every period has passed since.
NO_ANCHOR_NS = -(2**62)


@njit(cache=True)
def keyframes_after(
    t_ns: IntArray,
    speed_mps: FloatArray,
    anchored: NDArray[np.bool_],
    last_ns: int,
    last_anchored_ns: int,
    moving_mps: float,
    moving_period_ns: int,
    parked_period_ns: int,
) -> NDArray[np.intp]:
    """Indices of the candidates (sorted stamps after the keyframe at `last_ns`; the
    last anchored keyframe was at `last_anchored_ns`) that become keyframes: an anchored
    candidate a period after the last anchored keyframe, any candidate a period after
    the last keyframe. Parked, an anchored candidate is preferred for up to half a
    period more."""
    chosen = np.empty(t_ns.shape[0], dtype=np.intp)
    n = 0
    last, last_anchored = last_ns, last_anchored_ns
    for i in range(t_ns.shape[0]):
        moving = speed_mps[i] > moving_mps
        period = moving_period_ns if moving else parked_period_ns
        # 1 % of slack, so that jitter on a fix-aligned stamp does not skip a period
        slack = period // 100
        since, since_anchored = t_ns[i] - last, t_ns[i] - last_anchored
        take_anchored = since_anchored >= period - slack
        take_any = since >= (period if moving else period + period // 2) - slack
        if (anchored[i] and take_anchored) or take_any:
            chosen[n] = i
            n += 1
            last = t_ns[i]
            if anchored[i]:
                last_anchored = t_ns[i]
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
        int(t_ns[0]) if anchored[0] else NO_ANCHOR_NS,
        moving_mps,
        moving_period_ns,
        parked_period_ns,
    )
    chosen = np.concatenate([[0], rest + 1]).astype(np.intp)
    if chosen[-1] != len(t_ns) - 1:
        chosen = np.append(chosen, len(t_ns) - 1)
    return chosen
