"""A leg that stops getting closer to its goal is stuck.

Boxed in among rocks, the navigator can alternate a short reverse (every arc blocked)
with a short forward arc (one opens again) for as long as the leg's timeout allows:
the 24 h physics run of session 9 did so for 25 minutes at 6.4 h of mission time, at
up to 420 W. Every-arc-blocked counting (`stuck_cycles`) never fires on such a loop,
since each forward arc resets it. This is ROS move_base's oscillation check
(`oscillation_distance`, `oscillation_timeout`), measured toward the goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class ProgressWatchdog:
    """Fires once the distance to the goal has not fallen by `min_gain_m` over
    `window_s` of driving time (time the rover is held does not count)."""

    min_gain_m: float
    window_s: float
    closest_m: float = field(default=math.inf, init=False)
    waited_s: float = field(default=0.0, init=False)

    def update(self, distance_m: float, dt_s: float) -> bool:
        """Count `dt_s` of driving ending `distance_m` from the goal; whether stuck."""
        if distance_m < self.closest_m - self.min_gain_m:
            self.closest_m, self.waited_s = distance_m, 0.0
            return False
        self.waited_s += dt_s
        return self.waited_s >= self.window_s
