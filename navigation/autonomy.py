"""Sliding autonomy (paper section 2.7.1): monitored teleoperation, safeguarded
teleoperation and autonomous navigation. The Health Monitor demotes; an operator
promotes, and only after a fault check (section 2.8: "When the operator engages the
autonomous operational mode, the Health Monitor first checks for faults before
allowing the robot to begin driving").

At kinematic fidelity no one teleoperates: in either teleoperation mode the rover
waits for its operator, so it drives only in autonomous mode with no stopping fault.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.records import AutonomyMode, AutonomyModeState
from sunsync.navigation.health import FaultEvent, FaultRule, Recovery

#: Lower rank is less autonomy.
RANK = {
    AutonomyMode.MONITORED_TELEOP: 0,
    AutonomyMode.SAFEGUARDED_TELEOP: 1,
    AutonomyMode.AUTONOMOUS: 2,
}


@dataclass(frozen=True)
class ModeChange:
    t_ns: int
    mode: AutonomyMode
    reason: str

    def record(self) -> AutonomyModeState:
        return AutonomyModeState(self.t_ns, self.mode)


@dataclass(frozen=True)
class Refusal:
    """An operator's promotion refused by the fault check."""

    t_ns: int
    requested: AutonomyMode
    faults: tuple[str, ...]


@dataclass
class SlidingAutonomy:
    """The operating mode and the faults that hold it down."""

    start_ns: int
    mode: AutonomyMode = AutonomyMode.AUTONOMOUS
    active: dict[str, FaultRule] = field(default_factory=dict)
    latched: set[str] = field(default_factory=set)  # raised, cleared only by an operator
    changes: list[ModeChange] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.changes.append(ModeChange(self.start_ns, self.mode, "start"))

    @property
    def motion_allowed(self) -> bool:
        """Drive only in autonomous mode with no fault that stops the rover."""
        stop = any(r.stop for r in self.active.values())
        return self.mode is AutonomyMode.AUTONOMOUS and not stop

    def _set(self, t_ns: int, mode: AutonomyMode, reason: str) -> ModeChange | None:
        if mode is self.mode:
            return None
        self.mode = mode
        change = ModeChange(t_ns, mode, reason)
        self.changes.append(change)
        return change

    def on_fault(self, event: FaultEvent) -> ModeChange | None:
        """A fault raised demotes to its rule's mode (never promotes); cleared, it
        leaves the mode as it is: only operator-recovery faults need a promotion."""
        rule = event.rule
        if not event.active:
            self.active.pop(rule.fault, None)
            return None
        self.active[rule.fault] = rule
        if rule.recovery is Recovery.OPERATOR:
            self.latched.add(rule.fault)
        target = rule.demote_to
        if target is not None and RANK[target] < RANK[self.mode]:
            return self._set(event.t_ns, target, rule.fault)
        return None

    def request(self, t_ns: int, mode: AutonomyMode) -> ModeChange | Refusal | None:
        """An operator's mode request: a demotion is always granted; a promotion only
        when no fault that stops or demotes is active (the fault check)."""
        if RANK[mode] <= RANK[self.mode]:
            return self._set(t_ns, mode, "operator")
        blocking = tuple(
            sorted(f for f, r in self.active.items() if r.stop or r.demote_to is not None)
        )
        if blocking:
            return Refusal(t_ns, mode, blocking)
        self.latched.clear()
        return self._set(t_ns, mode, "operator")


def mode_fractions(
    changes: list[ModeChange], t_ns: NDArray[np.int64], driving: NDArray[np.bool_]
) -> dict[str, float]:
    """Fraction of driving samples (uniform in time) spent in each mode, as the paper's
    90.0 / 9.9 / 0.1 (section 3.3)."""
    times = np.array([c.t_ns for c in changes], dtype=np.int64)
    idx = np.clip(np.searchsorted(times, t_ns, side="right") - 1, 0, len(changes) - 1)
    modes = np.array([RANK[c.mode] for c in changes])[idx]
    n = max(int(np.count_nonzero(driving)), 1)
    return {
        m.value: round(float(np.count_nonzero(driving & (modes == RANK[m])) / n), 4)
        for m in AutonomyMode
    }
