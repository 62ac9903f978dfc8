"""Health monitor sampling and hysteresis against a slow reference; sliding autonomy's
demote/promote rules; the operator's JSON-lines channel."""

import numpy as np
import pytest
from sunsync.datasets.errors import OperatorCommandError
from sunsync.datasets.records import AutonomyMode, BumperEvent, DiagnosticLevel, LinkState
from sunsync.navigation.autonomy import Refusal, SlidingAutonomy, mode_fractions
from sunsync.navigation.health import (
    CYCLE_S,
    FaultEvent,
    FaultRule,
    HealthMonitor,
    Recovery,
    fault_rules,
    variable_names,
)
from sunsync.navigation.operator import JsonLinesChannel

NS = 1_000_000_000


def test_samples_at_least_sixty_named_variables() -> None:
    names = variable_names()
    assert len(names) >= 60 and len(set(names)) == len(names)
    for must in ("bus_a_voltage_v", "battery_energy_wh", "array_a_input_w", "motor_fl_current_a",
                 "wheel_rr_speed_radps", "axle_yaw_rad", "axle_limit_switch", "tilt_max_rad",
                 "pose_sigma_xy_m", "stereo_valid_fraction", "bumper_stop",
                 "heartbeat_age_s.navigator", "link_up", "schedule_slack_s"):  # fmt: skip
        assert must in names


def _slow_hysteresis(cond: np.ndarray, raise_n: int, clear_n: int) -> np.ndarray:
    out, active, run = [], False, 0
    for c in cond:
        run = run + 1 if c != active else 0
        if run >= (clear_n if active else raise_n):
            active, run = not active, 0
        out.append(active)
    return np.array(out)


def test_link_rule_hysteresis_matches_a_slow_reference_across_batches() -> None:
    rule = FaultRule("comm_outage", "link_up", 0.5, False, DiagnosticLevel.WARN, False, None,
                     Recovery.AUTO, "warn", raise_after_s=1.0, clear_after_s=2.0)  # fmt: skip
    rng = np.random.default_rng(3)
    up = rng.random(400) < 0.6  # one LinkState per tick, flapping
    ticks = (np.arange(400) + 1) * round(CYCLE_S * NS)
    monitor = HealthMonitor((rule,), 0)
    got = []
    for lo in range(0, 400, 37):  # uneven batches: the state must carry across
        recs = [
            ("/link", LinkState(int(t), bool(u)))
            for t, u in zip(ticks[lo : lo + 37], up[lo : lo + 37], strict=True)
        ]
        got.append(monitor.process(recs, int(ticks[min(lo + 37, 400) - 1])).active[:, 0])
    want = _slow_hysteresis(~up, raise_n=3, clear_n=4)  # 1 s = 2 more ticks; 2 s = 4 ticks
    np.testing.assert_array_equal(np.concatenate(got), want)


def test_zero_order_hold_and_record_age() -> None:
    rules = fault_rules(100.0, 0.35, 900.0, 35.0)
    monitor = HealthMonitor(rules, 0)
    recs = [("/bumper", BumperEvent(1 * NS, "front_axle", True, 1.0, 0.0))]
    batch = monitor.process(recs, 4 * NS)
    col = monitor.column
    stop = batch.values[:, col["bumper_stop"]]
    assert np.isnan(stop[0]) and np.all(stop[1:] == 1.0)  # held after its record
    np.testing.assert_allclose(batch.values[1:, col["bumper_age_s"]], np.arange(7) * CYCLE_S)
    raised = {e.rule.fault for e in batch.events if e.active}
    assert "laser_obstacle" in raised
    # nothing else arrived: the absence rules fire too, each after its timeout
    assert {"heartbeat_lost", "odometry_stale", "gps_dropout"} <= raised


def _event(rule: FaultRule, active: bool, t: int = 0) -> FaultEvent:
    return FaultEvent(t, rule, active)


def test_monitor_demotes_and_operator_promotes_only_after_the_fault_check() -> None:
    rules = {r.fault: r for r in fault_rules(100.0, 0.35, 900.0, 35.0)}
    auto = SlidingAutonomy(0)
    auto.on_fault(_event(rules["axle_limit"], True, 10))
    assert auto.mode is AutonomyMode.MONITORED_TELEOP and not auto.motion_allowed
    auto.on_fault(_event(rules["laser_obstacle"], True, 11))
    assert auto.mode is AutonomyMode.MONITORED_TELEOP  # a fault never promotes
    assert isinstance(auto.request(12, AutonomyMode.AUTONOMOUS), Refusal)
    auto.on_fault(_event(rules["axle_limit"], False, 13))
    auto.on_fault(_event(rules["laser_obstacle"], False, 14))
    assert auto.mode is AutonomyMode.MONITORED_TELEOP  # still down: an operator must act
    auto.request(15, AutonomyMode.AUTONOMOUS)
    assert auto.mode is AutonomyMode.AUTONOMOUS and auto.motion_allowed
    auto.on_fault(_event(rules["gps_dropout"], True, 16))
    assert auto.motion_allowed  # a warning does not stop the rover
    t = np.arange(0, 20, dtype=np.int64)
    frac = mode_fractions(auto.changes, t, np.ones(20, dtype=bool))
    assert frac == {"autonomous": pytest.approx(0.75), "safeguarded_teleop": 0.0,
                    "monitored_teleop": pytest.approx(0.25)}  # fmt: skip


def test_json_lines_channel_reads_complete_lines_only(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "ops.jsonl"
    path.write_text("")
    ch = JsonLinesChannel(path)
    assert ch.poll(5) == []
    with path.open("a") as f:
        f.write('{"mode": "safeguarded_teleop"}\n{"mode": "autonomous", "t_ns": 7')
    cmds = ch.poll(5)
    assert [(c.t_ns, c.requested_mode) for c in cmds] == [(5, AutonomyMode.SAFEGUARDED_TELEOP)]
    with path.open("a") as f:
        f.write("}\nnot json\n")
    with pytest.raises(OperatorCommandError, match="not JSON"):
        ch.poll(6)
    ch.close()
    with pytest.raises(OperatorCommandError, match="does not exist"):
        JsonLinesChannel(tmp_path / "none")
