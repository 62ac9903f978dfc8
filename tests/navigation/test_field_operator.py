"""The field operator (physics fidelity's scripted operator): when it acts, which way it
turns the axle, when it stops the wheels and promotes, and when it gives up."""

import math

import pytest
from sunsync.datasets.records import AutonomyMode, JointStates
from sunsync.datasets.scenarios import load_scenario
from sunsync.navigation.autonomy import SlidingAutonomy
from sunsync.navigation.health import FaultEvent, fault_rules
from sunsync.navigation.operator import FieldOperator, FieldOperatorConfig

NS = 1_000_000_000
RULES = {r.fault: r for r in fault_rules(100.0, 0.35, 900.0, 35.0)}


def _joints(t_s: float, axle_deg: float) -> list[tuple[str, object]]:
    js = JointStates(round(t_s * NS), (), (0.0,) * 4 + (math.radians(axle_deg), 0.0), (), ())
    return [("/joint_states", js)]


def _tripped(fault: str = "axle_limit") -> SlidingAutonomy:
    auto = SlidingAutonomy(0)
    auto.on_fault(FaultEvent(10 * NS, RULES[fault], True))
    return auto


@pytest.fixture
def operator() -> FieldOperator:
    return FieldOperator(load_scenario("devon-2001").rover.geometry, FieldOperatorConfig())


def test_axle_on_its_left_stop_is_turned_back_then_autonomy_requested(
    operator: FieldOperator,
) -> None:
    auto = _tripped()
    cfg = operator.cfg
    assert operator.poll(10 * NS, _joints(10, 45.0), auto) == []  # the fault seen
    assert operator.next_ns() == round((10 + cfg.response_s) * NS)
    assert operator.poll(round((9.5 + cfg.response_s) * NS), _joints(20, 45.0), auto) == []
    t_act = 10 + cfg.response_s
    (turn,) = operator.poll(round(t_act * NS), _joints(t_act, 45.0), auto)
    fl, fr, rl, rr = turn.wheel_speeds_radps  # type: ignore[misc]
    # positive yaw is a left turn: front left forward, front right back, rear held
    r = load_scenario("devon-2001").rover.geometry.wheel_radius_m
    assert fl == pytest.approx(cfg.recentre_rim_mps / r) and fr == -fl and rl == rr == 0.0
    assert turn.requested_mode is None
    assert operator.poll(round((t_act + 2) * NS), _joints(t_act + 2, 20.0), auto) == []
    (stop,) = operator.poll(round((t_act + 4) * NS), _joints(t_act + 4, 3.0), auto)
    assert stop.wheel_speeds_radps == (0.0, 0.0, 0.0, 0.0)
    auto.on_fault(FaultEvent(round((t_act + 5) * NS), RULES["axle_limit"], False))
    t_ask = t_act + 4 + cfg.retry_s
    assert operator.next_ns() == round(t_ask * NS)
    (ask,) = operator.poll(round(t_ask * NS), _joints(t_ask, 3.0), auto)
    assert ask.requested_mode is AutonomyMode.AUTONOMOUS and ask.wheel_speeds_radps is None
    auto.request(ask.t_ns, AutonomyMode.AUTONOMOUS)
    assert auto.motion_allowed
    assert operator.poll(round((t_ask + 1) * NS), _joints(t_ask + 1, 3.0), auto) == []
    assert operator.turns_total == 1 and not operator.jammed


def test_right_stop_turns_the_other_way(operator: FieldOperator) -> None:
    auto = _tripped()
    operator.poll(10 * NS, _joints(10, -45.0), auto)
    t = 10 + operator.cfg.response_s
    (turn,) = operator.poll(round(t * NS), _joints(t, -45.0), auto)
    assert turn.wheel_speeds_radps[0] < 0 < turn.wheel_speeds_radps[1]  # type: ignore[index]


def test_a_held_axle_gets_more_turns_then_is_left_and_the_count_resets(
    operator: FieldOperator,
) -> None:
    auto = _tripped()
    cfg = operator.cfg
    operator.poll(10 * NS, _joints(10, 45.0), auto)
    t = 10 + cfg.response_s
    for _ in range(cfg.max_turns):
        (start,) = operator.poll(round(t * NS), _joints(t, 44.0), auto)
        assert start.wheel_speeds_radps is not None and any(start.wheel_speeds_radps)
        t_out = t + cfg.turn_timeout_s
        assert operator.poll(round((t_out - 1) * NS), _joints(t_out - 1, 44.0), auto) == []
        (stop,) = operator.poll(round(t_out * NS), _joints(t_out, 44.0), auto)
        assert stop.wheel_speeds_radps == (0.0, 0.0, 0.0, 0.0)
        assert not operator.jammed
        t = t_out + cfg.retry_s
    assert operator.poll(round(t * NS), _joints(t, 44.0), auto) == [] and operator.jammed
    later = t + 10 * cfg.retry_s  # nothing more is scripted: no endless refusals
    assert operator.poll(round(later * NS), _joints(later, 44.0), auto) == []
    assert operator.next_ns() is None
    # someone else brings it back (the live channel): the next trip starts afresh
    auto.on_fault(FaultEvent(round(later * NS), RULES["axle_limit"], False))
    auto.request(round(later * NS), AutonomyMode.AUTONOMOUS)
    operator.poll(round((later + 1) * NS), _joints(later + 1, 0.0), auto)
    assert not operator.jammed
    auto.on_fault(FaultEvent(round((later + 2) * NS), RULES["axle_limit"], True))
    operator.poll(round((later + 2) * NS), _joints(later + 2, 45.0), auto)
    t2 = later + 2 + cfg.response_s
    (again,) = operator.poll(round(t2 * NS), _joints(t2, 45.0), auto)
    assert again.wheel_speeds_radps is not None and any(again.wheel_speeds_radps)


def test_after_its_turns_an_axle_off_the_switch_is_driven_on(operator: FieldOperator) -> None:
    # session 7's 24-hour run: the first turn opened the switch, three turns left the
    # axle 5-20 deg off centre, and the operator called it jammed for the remaining 42 h
    auto = _tripped()
    cfg = operator.cfg
    operator.poll(10 * NS, _joints(10, 45.0), auto)
    t = 10 + cfg.response_s
    for k in range(cfg.max_turns):
        operator.poll(round(t * NS), _joints(t, 30.0), auto)
        t_out = t + cfg.turn_timeout_s
        operator.poll(round(t_out * NS), _joints(t_out, 15.0), auto)
        if k == 0:
            auto.on_fault(FaultEvent(round((t_out + 1) * NS), RULES["axle_limit"], False))
        t = t_out + cfg.retry_s
    (ask,) = operator.poll(round(t * NS), _joints(t, 15.0), auto)
    assert ask.requested_mode is AutonomyMode.AUTONOMOUS and not operator.jammed
    auto.request(ask.t_ns, AutonomyMode.AUTONOMOUS)
    assert auto.motion_allowed


def test_a_turn_stopped_short_of_centre_is_followed_by_another(operator: FieldOperator) -> None:
    # the 24-hour run's case: a wheel held by a rock, the turn timed out at 11 deg
    auto = _tripped()
    cfg = operator.cfg
    operator.poll(10 * NS, _joints(10, 45.0), auto)
    t = 10 + cfg.response_s
    operator.poll(round(t * NS), _joints(t, 45.0), auto)
    t_out = t + cfg.turn_timeout_s
    operator.poll(round(t_out * NS), _joints(t_out, 11.0), auto)  # the switch is open now
    auto.on_fault(FaultEvent(round((t_out + 1) * NS), RULES["axle_limit"], False))
    t = t_out + cfg.retry_s
    (turn,) = operator.poll(round(t * NS), _joints(t, 11.0), auto)
    assert turn.wheel_speeds_radps is not None and turn.wheel_speeds_radps[0] > 0
    (stop,) = operator.poll(round((t + 2) * NS), _joints(t + 2, 2.0), auto)
    assert stop.wheel_speeds_radps == (0.0, 0.0, 0.0, 0.0)
    t = t + 2 + cfg.retry_s
    (ask,) = operator.poll(round(t * NS), _joints(t, 2.0), auto)
    assert ask.requested_mode is AutonomyMode.AUTONOMOUS


def test_other_operator_faults_get_a_promotion_after_the_response_time(
    operator: FieldOperator,
) -> None:
    auto = _tripped("laser_obstacle")
    assert auto.mode is AutonomyMode.SAFEGUARDED_TELEOP
    operator.poll(10 * NS, [], auto)
    t = 10 + operator.cfg.response_s
    (ask,) = operator.poll(round(t * NS), [], auto)
    assert ask.requested_mode is AutonomyMode.AUTONOMOUS and ask.wheel_speeds_radps is None
    assert operator.turns_total == 0


def test_nothing_to_do_in_autonomous_mode(operator: FieldOperator) -> None:
    auto = SlidingAutonomy(0)
    assert operator.poll(100 * NS, _joints(100, 45.0), auto) == []
    assert operator.next_ns() is None
