"""The fault and delay injection timeline (ARCHITECTURE.md, conventions): a TOML
file that tests, missions and sweeps share, and that both worlds apply.

Times are mission time: seconds after the plan's start. A file holds any of

    [[delay]]                 # the rover is held in place (section 3.3: 3 h behind plan)
    at_s = 14400.0
    duration_s = 10800.0

    [[fault]]                 # a fault of a kind, for a duration
    kind = "laser_obstacle"   # see FaultKind
    at_s = 3600.0
    duration_s = 20.0
    process = "stereo_mapper" # heartbeat_lost only: whose heartbeat stops

    [[operator]]              # the scripted operator (navigation.operator)
    at_s = 3640.0
    mode = "autonomous"       # an AutonomyMode value

`apply_faults` turns a world's nominal records into faulty ones: it is a pure
function of records, so the kinematic and the physics world apply a fault the
same way.
"""

from __future__ import annotations

import dataclasses
import enum
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sunsync.datasets.errors import InjectionError
from sunsync.datasets.records import (
    AutonomyMode,
    BumperEvent,
    Diagnostics,
    GnssFix,
    HardwareStatus,
    LinkState,
)

NS_PER_S = 1_000_000_000
OBSTACLE_RANGE_M = 1.2  # an injected laser obstacle sits this far ahead (inside the envelope)
BLINDED_VALID_FRACTION = 0.02  # stereo valid fraction when the Sun is in the cameras' view
LIMIT_CURRENT_A = 12.0  # motor current reported while an amplifier current-limits (assumed)


class FaultKind(enum.Enum):
    """The injectable faults of issue 7 plus the amplifier fault of section 2.8."""

    LASER_OBSTACLE = "laser_obstacle"
    HEARTBEAT_LOST = "heartbeat_lost"
    STEREO_BLINDED = "stereo_blinded"
    AXLE_LIMIT = "axle_limit"
    GPS_DROPOUT = "gps_dropout"
    COMM_OUTAGE = "comm_outage"
    AMPLIFIER_CURRENT_LIMIT = "amplifier_current_limit"


@dataclass(frozen=True)
class Delay:
    """The rover is held in place from `at_s` for `duration_s` (mission time)."""

    at_s: float
    duration_s: float


@dataclass(frozen=True)
class Fault:
    kind: FaultKind
    at_s: float
    duration_s: float
    process: str = "stereo_mapper"  # heartbeat_lost: the process whose heartbeat stops


@dataclass(frozen=True)
class OperatorStep:
    """A scripted operator's mode request at mission time `at_s`."""

    at_s: float
    mode: AutonomyMode


@dataclass(frozen=True)
class Timeline:
    delays: tuple[Delay, ...] = ()
    faults: tuple[Fault, ...] = ()
    operator: tuple[OperatorStep, ...] = ()
    source: str = "<none>"

    def boundaries_s(self) -> tuple[float, ...]:
        """Every time a delay or fault starts or ends, sorted: a world step must not
        cross one, so that a step is wholly held or free, faulty or nominal."""
        ends = [(d.at_s, d.at_s + d.duration_s) for d in self.delays]
        ends += [(f.at_s, f.at_s + f.duration_s) for f in self.faults]
        return tuple(sorted({t for pair in ends for t in pair}))

    def held_at(self, t_s: float) -> bool:
        return any(d.at_s <= t_s < d.at_s + d.duration_s for d in self.delays)

    def faults_at(self, t_s: float) -> tuple[Fault, ...]:
        return tuple(f for f in self.faults if f.at_s <= t_s < f.at_s + f.duration_s)


def _number(entry: dict[str, Any], key: str, where: str, *, positive: bool) -> float:
    if key not in entry:
        raise InjectionError(f"{where}: missing `{key}` (seconds of mission time); add it")
    value = entry[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InjectionError(f"{where}: `{key}` = {value!r} must be a number of seconds")
    if value < 0 or (positive and value == 0):
        bound = "> 0" if positive else ">= 0"
        raise InjectionError(f"{where}: `{key}` = {value!r} must be {bound}")
    return float(value)


def _entries(doc: dict[str, Any], key: str, source: str) -> list[dict[str, Any]]:
    value = doc.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise InjectionError(f"{source}: `{key}` must be an array of tables ([[{key}]])")
    return value


def parse_timeline(doc: dict[str, Any], source: str = "<timeline>") -> Timeline:
    """Validate a parsed TOML document; errors name the file, entry and field."""
    unknown = set(doc) - {"delay", "fault", "operator"}
    if unknown:
        raise InjectionError(
            f"{source}: unknown section(s) {sorted(unknown)}; use [[delay]], [[fault]], "
            "[[operator]]"
        )
    delays = []
    for i, e in enumerate(_entries(doc, "delay", source)):
        where = f"{source}: delay[{i}]"
        delays.append(
            Delay(
                _number(e, "at_s", where, positive=False),
                _number(e, "duration_s", where, positive=True),
            )
        )
    faults = []
    kinds = [k.value for k in FaultKind]
    for i, e in enumerate(_entries(doc, "fault", source)):
        where = f"{source}: fault[{i}]"
        try:
            kind = FaultKind(e.get("kind"))
        except ValueError:
            raise InjectionError(
                f"{where}: kind = {e.get('kind')!r}; choose one of {kinds}"
            ) from None
        process = e.get("process", "stereo_mapper")
        if not isinstance(process, str) or not process:
            raise InjectionError(f"{where}: process = {process!r} must be a process name")
        faults.append(
            Fault(
                kind,
                _number(e, "at_s", where, positive=False),
                _number(e, "duration_s", where, positive=True),
                process,
            )
        )
    steps = []
    modes = [m.value for m in AutonomyMode]
    for i, e in enumerate(_entries(doc, "operator", source)):
        where = f"{source}: operator[{i}]"
        try:
            mode = AutonomyMode(e.get("mode"))
        except ValueError:
            raise InjectionError(
                f"{where}: mode = {e.get('mode')!r}; choose one of {modes}"
            ) from None
        steps.append(OperatorStep(_number(e, "at_s", where, positive=False), mode))
    return Timeline(
        tuple(sorted(delays, key=lambda d: d.at_s)),
        tuple(sorted(faults, key=lambda f: f.at_s)),
        tuple(sorted(steps, key=lambda s: s.at_s)),
        source,
    )


def load_timeline(path: str | Path) -> Timeline:
    """Read and validate a timeline TOML file."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InjectionError(f"timeline {p} does not exist; pass an existing TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InjectionError(f"timeline {p} is not valid TOML: {exc}") from None
    return parse_timeline(doc, str(p))


# --- applying faults to records ---------------------------------------------------


def _faulty(record: object, kind: FaultKind, fault: Fault) -> object | None:
    """The record as the fault makes it (None: the fault suppresses it)."""
    if kind is FaultKind.LASER_OBSTACLE and isinstance(record, BumperEvent):
        return dataclasses.replace(
            record, stop=True, nearest_range_m=OBSTACLE_RANGE_M, nearest_bearing_rad=0.0
        )
    if kind is FaultKind.AXLE_LIMIT and isinstance(record, HardwareStatus):
        return dataclasses.replace(record, axle_limit_switch=True)
    if kind is FaultKind.AMPLIFIER_CURRENT_LIMIT and isinstance(record, HardwareStatus):
        return dataclasses.replace(
            record,
            amplifiers_enabled=(False, *record.amplifiers_enabled[1:]),
            motor_currents_a=(LIMIT_CURRENT_A, *record.motor_currents_a[1:]),
        )
    if kind is FaultKind.GPS_DROPOUT and isinstance(record, GnssFix):
        return None
    if kind is FaultKind.COMM_OUTAGE and isinstance(record, LinkState):
        return dataclasses.replace(record, up=False)
    if isinstance(record, Diagnostics):
        if kind is FaultKind.HEARTBEAT_LOST:
            kept = tuple(s for s in record.statuses if s.name != fault.process)
            return dataclasses.replace(record, statuses=kept)
        if kind is FaultKind.STEREO_BLINDED:
            statuses = tuple(
                dataclasses.replace(
                    s,
                    values=tuple(
                        (k, f"{BLINDED_VALID_FRACTION:.3f}" if k == "stereo_valid_fraction" else v)
                        for k, v in s.values
                    ),
                )
                for s in record.statuses
            )
            return dataclasses.replace(record, statuses=statuses)
    return record


def apply_faults(
    records: Iterable[tuple[str, object]], faults: tuple[Fault, ...]
) -> list[tuple[str, object]]:
    """The records of one world step with `faults` (those active over the whole step)
    applied: a pure function, so both worlds inject a fault the same way."""
    if not faults:
        return list(records)
    out = []
    for topic, record in records:
        value: object | None = record
        for f in faults:
            value = _faulty(value, f.kind, f)
            if value is None:
                break
        if value is not None:
            out.append((topic, value))
    return out
