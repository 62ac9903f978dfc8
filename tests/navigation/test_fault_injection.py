"""One injected fault of each kind, end to end at kinematic fidelity: the world applies
it to its records, the health monitor detects it (every time), the rover is in the
mode the fault table gives and stopped or not as it says, within one monitor cycle;
the scripted operator's promotion is refused during the fault, granted after it."""

import dataclasses

import numpy as np
import pytest
from sunsync.datasets.injection import Fault, FaultKind, OperatorStep, Timeline
from sunsync.datasets.records import AutonomyMode
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.navigation.health import CYCLE_S
from sunsync.planning.plan import Plan
from sunsync.sim.kinematic import KinematicWorld

from sunsync.onboard import Onboard, drive

NS = 1_000_000_000
AT_S, FOR_S = 40.0, 12.0
# fault kind -> (rule, mode while active, rover stopped, mode after clearing if no operator)
TABLE = {
    FaultKind.LASER_OBSTACLE: ("laser_obstacle", AutonomyMode.SAFEGUARDED_TELEOP, True),
    FaultKind.HEARTBEAT_LOST: ("heartbeat_lost", AutonomyMode.SAFEGUARDED_TELEOP, True),
    FaultKind.STEREO_BLINDED: ("stereo_blinded", AutonomyMode.AUTONOMOUS, True),
    FaultKind.AXLE_LIMIT: ("axle_limit", AutonomyMode.MONITORED_TELEOP, True),
    FaultKind.GPS_DROPOUT: ("gps_dropout", AutonomyMode.AUTONOMOUS, False),
    FaultKind.COMM_OUTAGE: ("comm_outage", AutonomyMode.AUTONOMOUS, False),
    FaultKind.AMPLIFIER_CURRENT_LIMIT: ("amplifier_current_limit", AutonomyMode.AUTONOMOUS, True),
}
# when the records first show the fault, after its onset: the next 2 Hz status record,
# the next 1 Hz diagnostics or link record, or the absence rule's timeout (health.py)
EVIDENCE_S = {
    FaultKind.LASER_OBSTACLE: 0.5,
    FaultKind.AXLE_LIMIT: 0.5,
    FaultKind.AMPLIFIER_CURRENT_LIMIT: 0.5,
    FaultKind.STEREO_BLINDED: 1.0,
    FaultKind.COMM_OUTAGE: 1.0,
    FaultKind.HEARTBEAT_LOST: 2.5,  # last beat at the onset, then 2.5 s without one
    FaultKind.GPS_DROPOUT: 3.0,  # last fix at the onset, then 3 s without one
}


@pytest.fixture(scope="module")
def setting():  # type: ignore[no-untyped-def]
    sc = load_scenario("devon-2001")
    dem = load_terrain(sc).dem
    t0 = sc.mission.start_window_open_ns + 18 * 3600 * NS
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 3600 * NS, step_s=60)
    return sc, dem, sun, t0


def _plan(t0: int, sc) -> Plan:  # type: ignore[no-untyped-def]
    """A straight 60 m drive at 0.25 m/s from the origin (a plan without a planner)."""
    s = np.arange(0.0, 60.01, 1.0)
    xy = np.column_stack([s, 0.2 * s])
    speed = np.full(len(s), 0.25)
    speed[-1] = 0.0
    t = t0 + np.round(s * np.hypot(1, 0.2) / 0.25 * NS).astype(np.int64)
    e = np.full(len(s), sc.rover.battery.capacity_wh)
    return Plan("test", t, xy, np.full(len(s), np.arctan(0.2)), speed, e, e * 0, e * 0,
                np.array([len(s) - 1]), sc.rover.battery.reserve_wh)  # fmt: skip


@pytest.mark.parametrize("kind", list(FaultKind))
def test_injected_fault_is_detected_and_acted_on_within_one_cycle(setting, kind) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    plan = _plan(t0, sc)
    steps = (
        OperatorStep(AT_S + 6.0, AutonomyMode.AUTONOMOUS),  # during: refused
        OperatorStep(AT_S + FOR_S + 5.0, AutonomyMode.AUTONOMOUS),
    )  # after: granted
    timeline = Timeline(faults=(Fault(kind, AT_S, FOR_S, "navigator"),), operator=steps)
    world = KinematicWorld(sc, dem, plan.xy_m, plan.speed_mps, plan.t_ns, plan.yaw_rad, sun,
                           np.random.default_rng(5), timeline=timeline)  # fmt: skip
    onboard = Onboard(sc, plan, None, world.frame, timeline)
    modes: list[tuple[int, AutonomyMode, bool]] = []  # after each batch: (t, mode, may drive)
    for chunk, _ in drive(world, onboard, t0 + 400 * NS, 10.0):
        modes.append((chunk.t_end_ns, onboard.autonomy.mode, onboard.autonomy.motion_allowed))
    fault, mode_during, stops = TABLE[kind]
    onset = t0 + round(AT_S * NS)
    raised = [e for e in onboard.events if e.rule.fault == fault and e.active]
    assert len(raised) == 1  # detected, once (hysteresis: no chatter)
    latency_s = (raised[0].t_ns - onset) / NS - EVIDENCE_S[kind]
    assert 0.0 <= latency_s <= CYCLE_S + 1e-9  # within one monitor cycle of the evidence
    others = {e.rule.fault for e in onboard.events} - {fault}
    assert not others & {"laser_obstacle", "heartbeat_lost", "axle_limit", "tilt_excess"}
    during = [m for m in modes if raised[0].t_ns + CYCLE_S * NS <= m[0] <= onset + FOR_S * NS]
    assert during and all(m[1] is mode_during for m in during)
    assert all(m[2] is not stops for m in during)
    # the world obeys: no motion from one cycle after detection to the fault's end
    t = world.truth.array("t_ns")
    v = world.truth.array("speed_mps")
    held = (t >= raised[0].t_ns + 2 * CYCLE_S * NS) & (t <= onset + FOR_S * NS)
    assert np.all(v[held] == 0.0) if stops else np.all(v[held] > 0.0)
    refused = [r.t_ns for r in onboard.refusals]
    if mode_during is not AutonomyMode.AUTONOMOUS:
        assert refused == [onset + 6 * NS]  # the fault check refuses the early promotion
    assert onboard.autonomy.mode is AutonomyMode.AUTONOMOUS  # promoted after it cleared
    assert world.done  # and the drive was completed


def test_operator_fault_stays_demoted_without_an_operator(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    plan = _plan(t0, sc)
    timeline = Timeline(faults=(Fault(FaultKind.AXLE_LIMIT, AT_S, 3.0),))
    world = KinematicWorld(sc, dem, plan.xy_m, plan.speed_mps, plan.t_ns, plan.yaw_rad, sun,
                           np.random.default_rng(6), timeline=timeline)  # fmt: skip
    onboard = Onboard(sc, plan, None, world.frame, timeline)
    for _ in drive(world, onboard, t0 + 200 * NS, 10.0):
        pass
    assert onboard.autonomy.mode is AutonomyMode.MONITORED_TELEOP
    assert not world.done  # it waits for its operator (section 3.3: the axle was reset by hand)
    x_end = dataclasses.astuple(world.state)[0]
    assert x_end < 20.0  # stopped at the fault, about 10 m along
