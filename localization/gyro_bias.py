"""The gyro's bias, from what it reads while the rover stands.

The live pose turns with the gyro instead of the wheels (`live_pose.FusedPose`).
Hyperion's passive axle swings on every rock, and the heading its wheel odometry
integrates wandered by up to 4 deg in 12 s in issue 8's 24-hour physics run, where the
dGPS drop-outs also take the dual-antenna heading. A gyro's error is mostly its turn-on
bias (devon-2001's simulated one: 0.05 deg/s, 1-sigma per axis; 3.6 deg over a 72 s
drop-out if left in). A rover standing with its wheels still turns at the Earth's rate
at most, so there the gyro reads its bias: its mean while standing is subtracted.
Hyperion stands often, to charge and to wait for the schedule.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
# Readings averaged at most: at 50 Hz ten minutes of standing, so that the estimate
# follows a bias that drifts with temperature over hours (assumed) and its noise is
# 0.1 deg/s / sqrt(30 000) ~ 0.0006 deg/s at devon-2001's per-sample gyro noise
MEMORY_SAMPLES = 30_000
# Readings needed before the estimate is used: 0.1 deg/s / sqrt(100) = 0.01 deg/s, a
# fifth of the bias it removes
MIN_SAMPLES = 100


class GyroBias:
    """A running mean of the gyro's readings at rest, forgetting over MEMORY_SAMPLES."""

    def __init__(self) -> None:
        self._mean_radps = np.zeros(3)
        self._n = 0

    def at_rest(self, angular_velocity_radps: tuple[float, float, float]) -> None:
        """One reading taken while the rover stood."""
        self._n += 1
        weight = 1.0 / min(self._n, MEMORY_SAMPLES)
        self._mean_radps += weight * (np.asarray(angular_velocity_radps) - self._mean_radps)

    @property
    def bias_radps(self) -> FloatArray:
        """The bias per gyro axis; zero until MIN_SAMPLES readings at rest."""
        return self._mean_radps.copy() if self._n >= MIN_SAMPLES else np.zeros(3)
