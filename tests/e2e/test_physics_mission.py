"""A slice of the devon-2001 mission at physics fidelity: TEMPEST's plan, its first
two legs driven by the navigation cycle in the pybullet world, the robot's processes live,
power truth integrated, one bag."""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest
from sunsync.datasets.bags.io import read_records
from sunsync.datasets.injection import Delay, Timeline
from sunsync.datasets.records import (
    BatteryState,
    CmdArc,
    Diagnostics,
    ExecutiveStatus,
    GnssFix,
    HardwareStatus,
    JointStates,
    LaserScan,
    LinkState,
    Odometry,
    PowerTelemetry,
)
from sunsync.datasets.scenarios import load_scenario
from sunsync.navigation.executive import Route
from sunsync.planning.plan import Plan
from sunsync.planning.tempest import plan_tempest
from sunsync.sim.physics_world import PhysicsWorld, WorldState

from sunsync import physics_mission
from sunsync.bags_process import BagJob, process_bag
from sunsync.closed_loop import ClosedLoop
from sunsync.mission import Fidelity, run_mission
from sunsync.plan_npz import write_plan_npz
from sunsync.plan_run import planning_context, tempest_config
from sunsync.topic_map import parse_topic_map

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from scenario_helpers import MISSION_SUMMARY_FIELDS

CONTRACT = {
    "/gnss/fix": GnssFix,
    "/joint_states": JointStates,
    "/wheel_odom": Odometry,
    "/ground_truth/odometry": Odometry,
    "/localization/odometry": Odometry,
    "/power/bus_a": BatteryState,
    "/power/bus_b": BatteryState,
    "/power/telemetry": PowerTelemetry,
    "/hardware/status": HardwareStatus,
    "/diagnostics": Diagnostics,
    "/link": LinkState,
    "/scan": LaserScan,
    "/cmd_arc": CmdArc,
    "/executive/status": ExecutiveStatus,
}


@pytest.fixture(scope="module")
def physics_slice(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("physics") / "out"
    result = run_mission("devon-2001", out, Fidelity.PHYSICS, max_legs=2)
    return out, result.summary


def test_the_first_legs_reach_their_waypoints_without_collision(physics_slice) -> None:  # type: ignore[no-untyped-def]
    _out, s = physics_slice
    assert s["fidelity"] == "physics"
    assert s["outcome"] == "slice" and s["legs_driven"] == 2
    assert all(leg["reached"] for leg in s["legs"]), s["legs"]
    # devon-2001's plan drives 9 m to its first route node, then 12.5 m north to the next
    # (each leg may end up to PASS_M short, at the node's arrival distance)
    assert 10.0 < s["distance_m"] < 80.0
    assert isinstance(s["collisions"], int) and s["collisions"] == 0
    # the live fused pose against the true base_link: dGPS at a few cm, 1.5 Hz cycles
    assert 0.0 < s["ate_rmse_m"] < 0.3
    # Fig. 25 against the legs' goals: short legs driven nearly straight at them
    assert s["heading_error"]["median_abs_deg"] < 20.0, s["heading_error"]


def test_summary_has_the_kinematic_fields_with_no_nulls(physics_slice) -> None:  # type: ignore[no-untyped-def]
    out, s = physics_slice
    assert json.loads((out / "summary.json").read_text()) == s
    for key in MISSION_SUMMARY_FIELDS:
        assert s[key] is not None, key
    assert s["autonomy_fraction"]["autonomous"] == 1.0  # nothing injected
    # computed (its value is a speed: benchmarks, not tests)
    assert s["physics_profile"]["drive_realtime_factor"] > 0.0


def test_battery_is_integrated_while_driving(physics_slice) -> None:  # type: ignore[no-untyped-def]
    _out, s = physics_slice
    # full at the start; driving ~2 min draws the 75 W continuous load plus locomotion while
    # the fixed panel charges: the energy must move, by well under 1 % of the 350 Wh
    assert s["battery_min_wh"] < s["battery_start_wh"]
    assert abs(s["battery_end_wh"] - s["battery_start_wh"]) < 5.0
    assert s["battery_min_wh"] <= s["battery_end_wh"]
    assert s["mean_solar_w"] > 0.0
    assert s["mean_load_w"] >= 75.0  # devon-2001's continuous load alone


def test_bag_opens_with_the_contract_types(physics_slice) -> None:  # type: ignore[no-untyped-def]
    _out, s = physics_slice
    seen: dict[str, int] = {}
    energy: list[float] = []
    for topic, _stamp, record in read_records(s["bag"], topics=CONTRACT):
        assert isinstance(record, CONTRACT[topic]), topic
        seen[topic] = seen.get(topic, 0) + 1
        if topic == "/power/bus_a":
            energy.append(record.charge_ah)
    assert set(seen) == set(CONTRACT), set(CONTRACT) - set(seen)
    assert np.ptp(energy) > 0.0  # bus A's charge changes over the leg


def test_the_bag_fuses_with_the_physics_topic_map(physics_slice, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """`sunsync bags process` on the slice's bag with
    examples/topics/sunsync_physics_mission.toml: the antenna's lever arm comes from the
    bag's /tf_static, and the fused track meets the simulator's truth."""
    _out, s = physics_slice
    topics = Path(__file__).resolve().parents[2] / "examples" / "topics"
    job = BagJob(
        s["bag"],
        str(tmp_path / "fused"),
        parse_topic_map(topics / "sunsync_physics_mission.toml"),
        {},
    )
    entry = process_bag(job)
    assert entry["status"] == "ok", entry["reason"]
    # 5 cm: the dGPS's 2-3 cm per axis, smoothed; a lost 1.6 m lever arm moves the base
    # 2.8 cm per degree of tilt on these rocks (the kinematic world's map: 9 cm over a day)
    assert entry["metrics"]["ape"]["rmse"] < 0.05


def test_a_delay_parks_the_rover_without_physics(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An injected delay from the start: the rover stands (no physics, power only)."""
    stepped_s: list[float] = []
    step = PhysicsWorld.step

    def counted(world: PhysicsWorld, dt_s: float) -> list[WorldState]:
        stepped_s.append(dt_s)
        return step(world, dt_s)

    monkeypatch.setattr(PhysicsWorld, "step", counted)
    timeline = Timeline(delays=(Delay(0.0, 7200.0),))
    out = tmp_path / "out"
    s = run_mission(
        "devon-2001", out, Fidelity.PHYSICS, timeline=timeline, duration_h=0.5, profile="minimal"
    )
    assert s.summary["outcome"] == "time_limit"
    assert s.summary["legs_driven"] == 0
    assert s.summary["distance_m"] < 0.05  # standing: only the settled pose
    assert s.summary["driving_s"] == 0.0
    # half an hour of 1 Hz power truth, ending at the duration limit
    assert abs(s.summary["duration_s"] - 1800.0) <= 1.0
    # the power truth ran while parked: the panel's input and the continuous load (the
    # battery starts full and may stay clipped there when the panel covers the load)
    assert s.summary["mean_solar_w"] > 0.0
    assert s.summary["mean_load_w"] >= 75.0
    assert s.summary["battery_end_wh"] <= s.summary["battery_start_wh"]
    # the half hour passed on the world's clock, not in pybullet (how much faster that
    # runs is a speed, measured in summary.json's physics_profile, not asserted here)
    assert sum(stepped_s) < 1.0


class _AxleOnItsStop(ClosedLoop):
    """The closed loop with the passive axle swung onto its left stop at the start
    (section 3.3's tripped limit switch, without waiting for a wheel to stall)."""

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        w = self.world
        pb.resetJointState(
            w.rover.body_id, w.rover.axle_yaw_joint, np.radians(45.0), physicsClientId=w.client
        )


def test_a_tripped_axle_is_swung_back_by_the_field_operator_and_the_leg_driven(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(physics_mission, "ClosedLoop", _AxleOnItsStop)
    s = run_mission("devon-2001", tmp_path / "out", Fidelity.PHYSICS, max_legs=2).summary
    (trip,) = [f for f in s["faults"] if f["fault"] == "axle_limit"]
    assert trip["end_utc"] is not None  # the switch opened again
    modes = [(m["mode"], m["reason"]) for m in s["mode_changes"]]
    assert modes[:3] == [
        ("autonomous", "start"),
        ("monitored_teleop", "axle_limit"),
        ("autonomous", "operator"),
    ]
    # the wheel turn, its stop, then the promotion: nothing refused
    assert s["operator_commands"] == 3 and s["operator_refusals"] == 0
    assert s["legs"][-1]["reached"], s["legs"]
    assert s["collisions"] == 0
    # turning the axle on the spot is not driving: the driven time stays autonomous
    assert s["autonomy_fraction"]["autonomous"] > 0.99


def _first_nodes_plan(nodes: int) -> Plan:
    """A stand-in plan: devon-2001's TEMPEST plan up to its `nodes`-th route node, which
    is made its only goal and where it ends (no replanner: not TEMPEST's own)."""
    scenario = load_scenario("devon-2001")
    ctx = planning_context(scenario)
    plan = plan_tempest(scenario, ctx.dem, ctx.sun, ctx.lighting, tempest_config(scenario)).plan
    k = int(np.searchsorted(plan.t_ns, Route.of(plan).arrive_ns[nodes]))
    cut = {f: getattr(plan, f)[: k + 1] for f in ("t_ns", "xy_m", "yaw_rad", "energy_wh",
           "solar_w", "load_w")}  # fmt: skip
    speed = plan.speed_mps[: k + 1].copy()
    speed[-1] = 0.0
    return dataclasses.replace(
        plan, planner="stand-in", speed_mps=speed, goal_sample=np.array([k]), action=None,
        required_wh=None, **cut,
    )  # fmt: skip


def test_the_mission_ends_completed_at_its_final_goal(tmp_path: Path) -> None:
    """The last leg reaches the final goal and the executive counts it: the mission ends
    completed. The 24 h run of session 12 stood at home instead, while the executive's
    last look at the rover was from 3.1 m out, and ended stuck after three zero-length
    legs there. With dGPS fixes 5 s apart that look is well behind the fused pose, and
    the mission ended so before `PhysicsMission._settle`."""
    plan_file = tmp_path / "plan.npz"
    write_plan_npz(_first_nodes_plan(2), "devon-2001", plan_file)
    scenario = load_scenario("devon-2001")
    # a dGPS fix every 5 s: the executive's track lags the fused pose by up to 1.5 m
    slow = dataclasses.replace(scenario.sensors, gnss_rate_hz=0.2)
    scenario = dataclasses.replace(scenario, sensors=slow)
    s = run_mission(
        scenario, tmp_path / "out", Fidelity.PHYSICS, plan_file=plan_file, profile="minimal"
    ).summary
    assert s["outcome"] == "completed", s["legs"]
    assert s["reached_final_goal"]
    assert all(leg["distance_m"] > 0.0 for leg in s["legs"]), s["legs"]  # no empty legs
    assert s["collisions"] == 0
