"""Operator commands (`/operator/command`) from two sources: a scriptable operator (the
`[[operator]]` entries of an injection timeline, for tests and missions) and a live
JSON-lines channel, a file or named pipe with one command per line:

    {"mode": "autonomous"}
    {"mode": "safeguarded_teleop", "t_ns": 996150000000000000}

A line without `t_ns` takes the mission time at which it is read.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from sunsync.datasets.errors import OperatorCommandError
from sunsync.datasets.injection import OperatorStep
from sunsync.datasets.records import AutonomyMode, OperatorCommand
from sunsync.datasets.rover import RoverGeometry
from sunsync.navigation.autonomy import SlidingAutonomy

NS_PER_S = 1_000_000_000
AXLE_YAW_INDEX = 4  # /joint_states: four wheels, then axle yaw and roll


class ScriptedOperator:
    """Plays timeline steps (mission seconds) as commands once their time has come."""

    def __init__(self, steps: tuple[OperatorStep, ...], start_ns: int) -> None:
        self._due = sorted(
            (start_ns + round(s.at_s * NS_PER_S), s.mode) for s in steps
        )  # (t_ns, mode)
        self._next = 0

    def next_ns(self) -> int | None:
        """When the next command is due (a world step should end there)."""
        return self._due[self._next][0] if self._next < len(self._due) else None

    def poll(self, until_ns: int) -> list[OperatorCommand]:
        out = []
        while self._next < len(self._due) and self._due[self._next][0] <= until_ns:
            t, mode = self._due[self._next]
            out.append(OperatorCommand(t, requested_mode=mode))
            self._next += 1
        return out


def parse_command(line: str, now_ns: int, source: str) -> OperatorCommand:
    """One JSON line -> a command; errors name the source, the line and the fix."""
    try:
        doc = json.loads(line)
    except json.JSONDecodeError as exc:
        raise OperatorCommandError(f"{source}: {line!r} is not JSON ({exc})") from None
    if not isinstance(doc, dict) or "mode" not in doc:
        raise OperatorCommandError(f'{source}: {line!r} needs a "mode" field')
    try:
        mode = AutonomyMode(doc["mode"])
    except ValueError:
        choices = [m.value for m in AutonomyMode]
        raise OperatorCommandError(
            f"{source}: mode {doc['mode']!r} is not one of {choices}"
        ) from None
    t = doc.get("t_ns", now_ns)
    if isinstance(t, bool) or not isinstance(t, int):
        raise OperatorCommandError(f"{source}: t_ns {t!r} must be integer nanoseconds (UTC)")
    return OperatorCommand(t, requested_mode=mode)


class JsonLinesChannel:
    """A live command channel: reads whatever complete lines have arrived, without
    blocking (a pipe is opened non-blocking; a file is read from where it left off)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise OperatorCommandError(
                f"operator channel {self.path} does not exist; create the file or a named pipe"
            )
        fd = os.open(self.path, os.O_RDONLY | os.O_NONBLOCK)
        self._file = os.fdopen(fd, "rb", buffering=0)
        self._partial = b""

    def poll(self, now_ns: int) -> list[OperatorCommand]:
        try:
            data = self._file.read() or b""
        except BlockingIOError:
            data = b""
        self._partial += data
        *lines, self._partial = self._partial.split(b"\n")
        return [
            parse_command(raw.decode("utf-8"), now_ns, str(self.path))
            for raw in lines
            if raw.strip()
        ]

    def close(self) -> None:
        self._file.close()


@dataclass(frozen=True)
class FieldOperatorConfig:
    """The field operator's habits (all assumed; the paper gives none of them)."""

    # from a fault to the first command: telemetry arrives at 1 Hz (section 3.3) and the
    # operator looks at the imagery before acting
    response_s: float = 30.0
    retry_s: float = 30.0  # the next look after a command (or a refused promotion)
    # the axle is turned on the spot by the front wheels turning opposite ways at this
    # rim speed (the rear wheels held): 0.1 m/s turns it ~7 deg/s on the 1.6 m track
    recentre_rim_mps: float = 0.1
    centred_rad: float = math.radians(5.0)  # close enough to straight to drive on
    # one turn lasts at most this long; a front wheel against a rock can hold the axle
    # for a while (15 s in the 24-hour physics run) before it comes free
    turn_timeout_s: float = 30.0
    max_turns: int = 3  # turns per fault; after them the axle is jammed


class FieldOperator:
    """The scripted operator at physics fidelity, standing in for the paper's operations
    team: it answers every fault that waits for an operator (Recovery.OPERATOR).

    After `response_s` it asks for autonomous mode again (the fault check refuses while
    the fault is active; it asks again every `retry_s`). For `axle_limit` it first
    does what section 3.3's team did by hand, from the console instead: in monitored
    teleoperation (section 2.7.1: setting individual wheel speeds, "occasionally
    necessary ... in situations of recovering from a specific fault") it turns the
    front wheels opposite ways, the rear wheels held, which swings the free axle about
    its pivot back toward straight, watching the axle yaw in `/joint_states`, and stops
    the wheels inside `centred_rad` or after `turn_timeout_s`. An axle still off
    centre gets another turn, up to `max_turns`; after them, an axle off its limit
    switch is driven on (autonomy is asked for: the steering controller turns it from
    there; in session 7's 24 h run three turns left it 5-20 deg off with the switch open,
    and the rover stood the remaining 42 h), and one still on the switch is jammed and
    the operator leaves it (nothing more is scripted). Once the rover is autonomous again
    the count starts afresh for the next fault."""

    def __init__(self, geometry: RoverGeometry, config: FieldOperatorConfig | None = None) -> None:
        self.cfg = FieldOperatorConfig() if config is None else config
        self.geometry = geometry
        self._since_ns: int | None = None  # when the rover was first seen waiting
        self._next_ns: int | None = None  # when the operator acts next
        self._turn_since_ns: int | None = None  # the wheels are turning the axle
        self._turns = 0  # turns for the fault in hand
        self._axle_rad = math.nan  # the latest measured axle yaw
        self.jammed = False
        self.turns_total = 0

    def next_ns(self) -> int | None:
        """When the operator acts next (a parked world step should end there)."""
        return self._next_ns

    def poll(
        self, t_ns: int, records: list[tuple[str, object]], autonomy: SlidingAutonomy
    ) -> list[OperatorCommand]:
        """Commands for what the console shows at t_ns: the records of the batch, and
        the mode and faults of `autonomy`."""
        joints = [r for topic, r in records if topic == "/joint_states"]
        if joints:
            self._axle_rad = float(joints[-1].positions[AXLE_YAW_INDEX])  # type: ignore[attr-defined]
        if self._turn_since_ns is not None:
            return self._turning(t_ns)
        if not autonomy.latched or autonomy.mode is AutonomyMode.AUTONOMOUS:
            self._since_ns = self._next_ns = None
            self._turns = 0
            self.jammed = False
            return []
        if self._since_ns is None:
            self._since_ns = t_ns
            self._next_ns = t_ns + round(self.cfg.response_s * NS_PER_S)
        if self._next_ns is None or t_ns < self._next_ns:
            return []
        if "axle_limit" in autonomy.latched and self._off_centre():
            if self._turns < self.cfg.max_turns:
                return self._turn(t_ns)
            if "axle_limit" in autonomy.active:
                self.jammed = True  # still on its stop: nothing more is scripted
                self._next_ns = None
                return []
            # off centre but off the switch: the steering controller drives it from here
        self._next_ns = t_ns + round(self.cfg.retry_s * NS_PER_S)
        return [OperatorCommand(t_ns, requested_mode=AutonomyMode.AUTONOMOUS)]

    def _turn(self, t_ns: int) -> list[OperatorCommand]:
        """Start a turn of the axle toward straight."""
        self._turn_since_ns = t_ns
        self._next_ns = None
        self._turns += 1
        self.turns_total += 1
        return [OperatorCommand(t_ns, wheel_speeds_radps=self._turning_radps())]

    def _off_centre(self) -> bool:
        return not abs(self._axle_rad) <= self.cfg.centred_rad  # NaN: not seen, try

    def _turning_radps(self) -> tuple[float, float, float, float]:
        """Front left forward and front right back turns the axle clockwise (toward
        straight from a left turn, positive yaw), and the other way round."""
        w = self.cfg.recentre_rim_mps / self.geometry.wheel_radius_m
        s = 1.0 if self._axle_rad > 0 else -1.0
        return (s * w, -s * w, 0.0, 0.0)

    def _turning(self, t_ns: int) -> list[OperatorCommand]:
        """Stop the wheels once the axle is straight or the turn has lasted its time;
        look again `retry_s` later (promote, or turn again)."""
        assert self._turn_since_ns is not None
        timed_out = t_ns - self._turn_since_ns >= self.cfg.turn_timeout_s * NS_PER_S
        if self._off_centre() and not timed_out:
            return []
        self._turn_since_ns = None
        self._next_ns = t_ns + round(self.cfg.retry_s * NS_PER_S)
        return [OperatorCommand(t_ns, wheel_speeds_radps=(0.0, 0.0, 0.0, 0.0))]
