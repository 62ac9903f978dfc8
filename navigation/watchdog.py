"""A leg that stops getting closer to its goal is stuck.

Boxed in among rocks, the navigator can alternate a short reverse (every arc blocked)
with a short forward arc (one opens again) for as long as the leg's timeout allows:
the 24 h physics run of session 9 did so for 25 minutes at 6.4 h of mission time, at
up to 420 W. Every-arc-blocked counting (`stuck_cycles`) never fires on such a loop,
since each forward arc resets it. This is ROS move_base's oscillation check
(`oscillation_distance`, `oscillation_timeout`), measured toward the goal.

Nearness to the goal is the caller's measure, taken again at every update both where
the rover is and where it last gained (`to_goal`): with D*'s cost-to-goal on the
present map, a rover that has found its pocket a dead end and drives back out of it,
round the boulder field, is gaining, though it draws away from the goal in a straight
line (20 % course 1 turned out of its pocket and was some 13 m into the way round when a
straight-line watchdog ended it). The place where it was nearest costs more once the
map shows it a dead end, so the mark is priced on the same map as the rover.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

Place = TypeVar("Place", bound=Hashable)


@dataclass
class ProgressWatchdog(Generic[Place]):
    """Fires once the rover has come no nearer its goal by `min_gain` over `window_s`
    of driving time (time the rover is held does not count); nearness is `to_goal` of
    a place, re-evaluated at each update for the place of the last gain."""

    min_gain: float
    window_s: float
    mark: Place | None = field(default=None, init=False)
    waited_s: float = field(default=0.0, init=False)

    def update(self, place: Place, to_goal: Callable[[Place], float], dt_s: float) -> bool:
        """Count `dt_s` of driving ending at `place`; whether stuck."""
        ref = math.inf if self.mark is None else to_goal(self.mark)
        if to_goal(place) < ref - self.min_gain:
            self.mark, self.waited_s = place, 0.0
            return False
        self.waited_s += dt_s
        return self.waited_s >= self.window_s

    def restart(self) -> None:
        """Forget the mark: the next update sets it, and the window starts again."""
        self.mark, self.waited_s = None, 0.0
