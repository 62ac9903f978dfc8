"""The Health Monitor (paper section 2.8): it samples named state variables from the
records, turns them into faults through declarative rules with severity and
hysteresis, and says which faults stop the rover and which change its mode.

Section 2.8: "the Health Monitor samples approximately 100 state variables including
temperatures, voltages, currents, positions, orientations, and velocities. It also
monitors software state, such as process activity and uncertainties in stereo
correlation". `STATE_VARIABLES` lists ours (more than 60); `FAULT_RULES` is the fault
table of the README. Evaluation is vectorised over the ticks of a batch of records:
each variable is held from its last record (zero-order hold) and each rule's condition
is an array over ticks; only the hysteresis runs as a compiled loop.
"""

from __future__ import annotations

import enum
import math
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray
from sunsync.datasets.records import (
    AutonomyMode,
    DiagnosticLevel,
    Diagnostics,
    DiagnosticStatus,
)

FloatArray = NDArray[np.float64]
NS_PER_S = 1_000_000_000
CYCLE_S = 0.5  # the monitor's tick: faster than the Navigator's 1.5 Hz cycle (Table 3)
NOMINAL_BUS_V = 24.0  # section 2.4: energy of a bus = charge x nominal voltage
PROCESSES = (
    "state_estimator",
    "stereo_mapper",
    "laser_mapper",
    "navigator",
    "mission_executive",
    "vehicle_controller",
)
WHEELS = ("fl", "fr", "rl", "rr")  # records.WHEEL_ORDER


@dataclass(frozen=True)
class StateVariable:
    """A named quantity read from one topic's latest record."""

    name: str
    topic: str
    read: Callable[[Any], float]  # the topic's record -> value


def _diag_value(record: Diagnostics, key: str) -> float:
    for s in record.statuses:
        for k, v in s.values:
            if k == key:
                return float(v)
    return math.nan


def _field(name: str) -> Callable[[Any], float]:
    return lambda r: float(getattr(r, name))


def _item(name: str, i: int) -> Callable[[Any], float]:
    return lambda r: float(getattr(r, name)[i])


def _variables() -> tuple[StateVariable, ...]:
    """Every sampled variable; units are in the names."""
    v: list[StateVariable] = []
    for bus in ("a", "b"):
        topic = f"/power/bus_{bus}"
        for field, unit in (
            ("voltage_v", "voltage_v"),
            ("current_a", "current_a"),
            ("charge_ah", "charge_ah"),
            ("percentage", "soc"),
        ):
            v.append(StateVariable(f"bus_{bus}_{unit}", topic, _field(field)))
    for i, side in enumerate(("a", "b")):
        v += [
            StateVariable(f"array_{side}_input_w", "/power/telemetry", _item("array_input_w", i)),
            StateVariable(f"mppt_{side}_output_w", "/power/telemetry", _item("mppt_output_w", i)),
        ]
    v += [
        StateVariable("load_w", "/power/telemetry", lambda r: r.load_w),
        StateVariable("locomotion_w", "/power/telemetry", lambda r: r.locomotion_w),
    ]
    for i, w in enumerate(WHEELS):
        v += [
            StateVariable(f"wheel_{w}_position_rad", "/joint_states", _item("positions", i)),
            StateVariable(f"wheel_{w}_speed_radps", "/joint_states", _item("velocities", i)),
            StateVariable(
                f"amplifier_{w}_enabled",
                "/hardware/status",
                _item("amplifiers_enabled", i),
            ),
            StateVariable(f"motor_{w}_current_a", "/hardware/status", _item("motor_currents_a", i)),
        ]
    v += [
        StateVariable("axle_yaw_rad", "/joint_states", lambda r: r.positions[4]),
        StateVariable("axle_roll_rad", "/joint_states", lambda r: r.positions[5]),
        StateVariable(
            "axle_limit_switch", "/hardware/status", lambda r: float(r.axle_limit_switch)
        ),
        StateVariable("tilt_roll_rad", "/tilt", lambda r: r.roll_rad),
        StateVariable("tilt_pitch_rad", "/tilt", lambda r: r.pitch_rad),
        StateVariable("tilt_variance_rad2", "/tilt", lambda r: r.variance_rad2),
        StateVariable("odom_x_m", "/wheel_odom", lambda r: r.position_m[0]),
        StateVariable("odom_y_m", "/wheel_odom", lambda r: r.position_m[1]),
        StateVariable("odom_vx_mps", "/wheel_odom", lambda r: r.linear_velocity_mps[0]),
        StateVariable("odom_vy_mps", "/wheel_odom", lambda r: r.linear_velocity_mps[1]),
        StateVariable("odom_yaw_rate_radps", "/wheel_odom", lambda r: r.angular_velocity_radps[2]),
        StateVariable("gnss_latitude_deg", "/gnss/fix", lambda r: r.latitude_deg),
        StateVariable("gnss_longitude_deg", "/gnss/fix", lambda r: r.longitude_deg),
        StateVariable("gnss_altitude_m", "/gnss/fix", lambda r: r.altitude_m),
        StateVariable(
            "gnss_sigma_m", "/gnss/fix", lambda r: math.sqrt(r.position_covariance_m2[0])
        ),
        StateVariable("gnss_status", "/gnss/fix", lambda r: float(r.status)),
        StateVariable(
            "pose_sigma_xy_m",
            "/localization/odometry",
            lambda r: math.sqrt(r.pose_covariance[0] + r.pose_covariance[7]),
        ),
        StateVariable(
            "pose_sigma_yaw_rad",
            "/localization/odometry",
            lambda r: math.sqrt(r.pose_covariance[35]),
        ),
        StateVariable("bumper_stop", "/bumper", lambda r: float(r.stop)),
        StateVariable(
            "bumper_range_m",
            "/bumper",
            lambda r: math.nan if r.nearest_range_m is None else r.nearest_range_m,
        ),
        StateVariable("link_up", "/link", lambda r: float(r.up)),
        StateVariable(
            "stereo_valid_fraction",
            "/diagnostics",
            lambda r: _diag_value(r, "stereo_valid_fraction"),
        ),
        StateVariable(
            "diagnostics_level_max",
            "/diagnostics",
            lambda r: float(max((s.level for s in r.statuses), default=0)),
        ),
        StateVariable("schedule_slack_s", "/executive/status", lambda r: r.schedule_slack_s),
        StateVariable("energy_margin_wh", "/executive/status", lambda r: r.energy_margin_wh),
        StateVariable("goal_index", "/executive/status", lambda r: float(r.goal_index)),
        StateVariable("replans", "/executive/status", lambda r: float(r.replans)),
    ]
    return tuple(v)


#: Topics whose record age (seconds since the last one) is itself a variable.
AGE_TOPICS = {
    "gnss_fix_age_s": "/gnss/fix",
    "joint_states_age_s": "/joint_states",
    "power_age_s": "/power/bus_a",
    "hardware_age_s": "/hardware/status",
    "bumper_age_s": "/bumper",
    "tilt_age_s": "/tilt",
    "link_age_s": "/link",
}

# derived variables: name -> (inputs, function of their columns)
_DERIVED: dict[str, tuple[tuple[str, ...], Callable[..., FloatArray]]] = {
    "battery_energy_wh": (
        ("bus_a_charge_ah", "bus_b_charge_ah"),
        lambda a, b: (a + b) * NOMINAL_BUS_V,
    ),
    "bus_voltage_min_v": (("bus_a_voltage_v", "bus_b_voltage_v"), np.fmin),
    "amplifiers_enabled_min": (
        tuple(f"amplifier_{w}_enabled" for w in WHEELS),
        lambda *c: np.min(np.column_stack(c), axis=1),
    ),
    "motor_current_max_a": (
        tuple(f"motor_{w}_current_a" for w in WHEELS),
        lambda *c: np.max(np.column_stack(c), axis=1),
    ),
    "tilt_max_rad": (
        ("tilt_roll_rad", "tilt_pitch_rad"),
        lambda r, p: np.fmax(np.abs(r), np.abs(p)),
    ),
    "heartbeat_age_max_s": (
        tuple(f"heartbeat_age_s.{p}" for p in PROCESSES),
        lambda *c: np.max(np.column_stack(c), axis=1),
    ),
}


def variable_names() -> tuple[str, ...]:
    """Every state variable the monitor samples, in column order."""
    base = tuple(v.name for v in _variables())
    beats = tuple(f"heartbeat_age_s.{p}" for p in PROCESSES)
    return (*base, *AGE_TOPICS, *beats, *_DERIVED)


class Recovery(enum.Enum):
    """How a fault ends (section 2.8)."""

    AUTO = "auto"  # clears by itself (imagery returns, fixes resume); motion resumes
    AUTO_RESET = "auto_reset"  # the monitor clears it: re-enable the amplifiers
    OPERATOR = "operator"  # clears, but the mode stays down until an operator promotes


@dataclass(frozen=True)
class FaultRule:
    """A fault: `variable` above (or below) `threshold`; raised once true for
    `raise_after_s`, cleared once false for `clear_after_s` (hysteresis)."""

    fault: str
    variable: str
    threshold: float
    above: bool
    level: DiagnosticLevel
    stop: bool  # emergency stop while active
    demote_to: AutonomyMode | None
    recovery: Recovery
    action: str
    raise_after_s: float = 0.0
    clear_after_s: float = 2.0

    def condition(self, values: FloatArray) -> NDArray[np.bool_]:
        """NaN (no record yet) is never a fault."""
        with np.errstate(invalid="ignore"):
            return values > self.threshold if self.above else values < self.threshold


def fault_rules(
    reserve_wh: float,
    max_tilt_rad: float,
    lateness_s: float,
    energy_deficit_wh: float,
) -> tuple[FaultRule, ...]:
    """The fault table (README). Thresholds the paper does not give are assumed and
    explained inline; the mission's reserve, slope limit and the executive's
    replanning thresholds come in as arguments."""
    E, W = DiagnosticLevel.ERROR, DiagnosticLevel.WARN
    safe, monitored = AutonomyMode.SAFEGUARDED_TELEOP, AutonomyMode.MONITORED_TELEOP
    return (
        FaultRule("laser_obstacle", "bumper_stop", 0.5, True, E, True, safe, Recovery.OPERATOR,
                  "emergency stop; signal the operator (section 2.7.1)", 0.0, 1.0),
        # 1 Hz heartbeats: 2.5 s is two missed beats and a half (assumed)
        FaultRule("heartbeat_lost", "heartbeat_age_max_s", 2.5, True, E, True, safe,
                  Recovery.OPERATOR, "emergency stop; ask the operator (section 3.3)", 0.0, 2.0),
        # section 2.8: stop until imagery becomes available and the fault clears
        FaultRule("stereo_blinded", "stereo_valid_fraction", 0.2, False, E, True, None,
                  Recovery.AUTO, "emergency stop; wait or re-orient until imagery returns",
                  0.0, 3.0),
        # section 3.3: the axle tripped its limit switch; the axle was repositioned by hand
        FaultRule("axle_limit", "axle_limit_switch", 0.5, True, E, True, monitored,
                  Recovery.OPERATOR, "emergency stop; ask the operator to reposition it", 0.0, 1.0),
        # section 2.9.2: dGPS is subject to drop-out; navigation works in the local frame
        FaultRule("gps_dropout", "gnss_fix_age_s", 3.0, True, W, False, None, Recovery.AUTO,
                  "warn; drive on wheel odometry", 0.0, 2.0),
        FaultRule("comm_outage", "link_up", 0.5, False, W, False, None, Recovery.AUTO,
                  "warn; autonomy continues (teleoperation cannot)", 0.0, 2.0),
        # section 2.8: "re-enabling amplifiers after current limiting"
        FaultRule("amplifier_current_limit", "amplifiers_enabled_min", 0.5, False, E, True, None,
                  Recovery.AUTO_RESET, "stop; re-enable the amplifiers; resume", 0.0, 1.0),
        FaultRule("tilt_excess", "tilt_max_rad", max_tilt_rad, True, E, True, safe,
                  Recovery.OPERATOR, "emergency stop; ask the operator", 2.0, 2.0),
        FaultRule("odometry_stale", "joint_states_age_s", 2.0, True, E, True, safe,
                  Recovery.OPERATOR, "emergency stop; ask the operator", 0.0, 2.0),
        FaultRule("battery_low", "battery_energy_wh", reserve_wh, False, W, False, None,
                  Recovery.AUTO, "warn; the executive replans", 0.0, 10.0),
        FaultRule("schedule_late", "schedule_slack_s", -lateness_s, False, W, False, None,
                  Recovery.AUTO, "warn; the executive replans", 0.0, 10.0),
        FaultRule("energy_deficit", "energy_margin_wh", -energy_deficit_wh, False, W, False, None,
                  Recovery.AUTO, "warn; the executive replans", 0.0, 10.0),
    )  # fmt: skip


@njit(cache=True)
def _hysteresis(
    cond: NDArray[np.bool_], raise_n: int, clear_n: int, active: bool, count: int
) -> tuple[NDArray[np.bool_], bool, int]:
    """Raise after raise_n consecutive true ticks, clear after clear_n false ones."""
    out = np.empty(cond.size, dtype=np.bool_)
    for i in range(cond.size):
        if active:
            count = count + 1 if not cond[i] else 0
            if count >= clear_n:
                active = False
                count = 0
        else:
            count = count + 1 if cond[i] else 0
            if count >= raise_n:
                active = True
                count = 0
        out[i] = active
    return out, active, count


@dataclass(frozen=True)
class FaultEvent:
    """A fault raised (active) or cleared at tick t_ns."""

    t_ns: int
    rule: FaultRule
    active: bool


@dataclass(frozen=True)
class HealthBatch:
    """The monitor's view of one batch of records."""

    ticks_ns: NDArray[np.int64]
    values: FloatArray  # (ticks, variables)
    active: NDArray[np.bool_]  # (ticks, rules)
    events: tuple[FaultEvent, ...]


class HealthMonitor:
    """Samples records, applies the rules; holds only what hysteresis and the
    zero-order hold carry from one batch to the next."""

    def __init__(self, rules: tuple[FaultRule, ...], start_ns: int) -> None:
        self.rules = rules
        self.names = variable_names()
        self.column = {n: i for i, n in enumerate(self.names)}
        missing = [r.variable for r in rules if r.variable not in self.column]
        if missing:
            raise ValueError(f"fault rules use unknown state variables {missing}")
        self._variables = _variables()
        self._topics = {v.topic for v in self._variables} | set(AGE_TOPICS.values())
        self._last_value = np.full(len(self.names), np.nan)
        self._last_seen_ns: dict[str, int] = {}  # topic or "heartbeat:<process>" -> stamp
        self._start_ns = start_ns
        self._tick_ns = start_ns  # last tick evaluated
        self._state = [(False, 0) for _ in rules]

    def active_faults(self) -> tuple[FaultRule, ...]:
        return tuple(r for r, (a, _) in zip(self.rules, self._state, strict=True) if a)

    def _stamps_since(self, topic: str) -> int:
        return self._last_seen_ns.get(topic, self._start_ns)

    def process(self, records: Iterable[tuple[str, object]], until_ns: int) -> HealthBatch:
        """Evaluate every tick in (last tick, until_ns] on these records (the batch up
        to until_ns, in any order)."""
        period = round(CYCLE_S * NS_PER_S)
        first = self._tick_ns + period
        ticks = np.arange(first, until_ns + 1, period, dtype=np.int64)
        by_topic: dict[str, list[object]] = defaultdict(list)
        for topic, record in records:
            if topic in self._topics:
                by_topic[topic].append(record)
        n_t = ticks.size
        values = np.tile(self._last_value, (n_t, 1))
        for recs in by_topic.values():
            recs.sort(key=lambda r: r.t_ns)  # type: ignore[attr-defined]
        self._sample(by_topic, ticks, values)
        self._ages(by_topic, ticks, values)
        for name, (inputs, fn) in _DERIVED.items():
            values[:, self.column[name]] = fn(*(values[:, self.column[i]] for i in inputs))
        if n_t:
            self._last_value = values[-1].copy()
            self._tick_ns = int(ticks[-1])
        active = np.zeros((n_t, len(self.rules)), dtype=np.bool_)
        events: list[FaultEvent] = []
        for j, rule in enumerate(self.rules):
            cond = rule.condition(values[:, self.column[rule.variable]])
            raise_n = max(1, math.ceil(rule.raise_after_s / CYCLE_S - 1e-9) + 1)
            clear_n = max(1, math.ceil(rule.clear_after_s / CYCLE_S - 1e-9))
            was = self._state[j][0]
            col, a, c = _hysteresis(cond, raise_n, clear_n, was, self._state[j][1])
            self._state[j] = (bool(a), int(c))
            active[:, j] = col
            change = np.flatnonzero(np.diff(np.concatenate([[was], col]).astype(np.int8)))
            events += [FaultEvent(int(ticks[k]), rule, bool(col[k])) for k in change]
        events.sort(key=lambda e: e.t_ns)
        return HealthBatch(ticks, values, active, tuple(events))

    def _sample(
        self, by_topic: dict[str, list[object]], ticks: NDArray[np.int64], values: FloatArray
    ) -> None:
        """Zero-order hold: each variable at a tick is its topic's last record at or
        before the tick (or the carried value from the previous batch)."""
        per_topic: dict[str, list[tuple[int, StateVariable]]] = defaultdict(list)
        for v in self._variables:
            per_topic[v.topic].append((self.column[v.name], v))
        for topic, cols in per_topic.items():
            recs = by_topic.get(topic)
            if not recs:
                continue
            stamps = np.array([r.t_ns for r in recs], dtype=np.int64)  # type: ignore[attr-defined]
            idx = np.searchsorted(stamps, ticks, side="right") - 1
            used = np.unique(np.concatenate([idx[idx >= 0], [len(recs) - 1]]))
            table = np.array([[v.read(recs[k]) for _, v in cols] for k in used], dtype=np.float64)
            pos = np.searchsorted(used, idx)
            rows = idx >= 0
            for c, (col, _) in enumerate(cols):
                values[rows, col] = table[pos[rows], c]
            self._last_value[[col for col, _ in cols]] = table[-1]

    def _ages(
        self, by_topic: dict[str, list[object]], ticks: NDArray[np.int64], values: FloatArray
    ) -> None:
        """Seconds since a topic's last record, and since each process's last heartbeat
        (a /diagnostics status bearing its name)."""
        series: dict[str, NDArray[np.int64]] = {
            name: np.array([r.t_ns for r in by_topic.get(topic, [])], dtype=np.int64)  # type: ignore[attr-defined]
            for name, topic in AGE_TOPICS.items()
        }
        diags: list[Diagnostics] = by_topic.get("/diagnostics", [])  # type: ignore[assignment]
        for p in PROCESSES:
            series[f"heartbeat_age_s.{p}"] = np.array(
                [d.t_ns for d in diags if any(s.name == p for s in d.statuses)], dtype=np.int64
            )
        for name, stamps in series.items():
            key = AGE_TOPICS.get(name, name)
            last = np.full(ticks.size, self._stamps_since(key), dtype=np.int64)
            if stamps.size:
                idx = np.searchsorted(stamps, ticks, side="right") - 1
                last = np.where(idx >= 0, stamps[np.maximum(idx, 0)], last)
                self._last_seen_ns[key] = max(int(stamps[-1]), self._stamps_since(key))
            values[:, self.column[name]] = (ticks - last) / NS_PER_S


def diagnostics_record(t_ns: int, active: tuple[FaultRule, ...]) -> Diagnostics:
    """/diagnostics from the health monitor: one status per active fault, or OK."""
    statuses = tuple(
        DiagnosticStatus(f"health_monitor/{r.fault}", int(r.level), r.action, "health_monitor", ())
        for r in active
    ) or (
        DiagnosticStatus(
            "health_monitor", int(DiagnosticLevel.OK), "no faults", "health_monitor", ()
        ),
    )
    return Diagnostics(t_ns, statuses)
