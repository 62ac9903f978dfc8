"""A whole kinematic mission on a short circuit: bag, report and summary."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from scenario_helpers import MISSION_SUMMARY_FIELDS, small_scenario
from sunsync.datasets.bags.info import bag_info
from sunsync.datasets.bags.io import read_records

from sunsync.mission import run_mission


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    folder = tmp_path_factory.mktemp("mission")
    scenario = small_scenario(folder)
    out = folder / "out"
    result = run_mission(str(scenario), out, seed=3, rerun=True)
    return out, result


def test_summary_has_every_field_and_nulls_for_the_uncomputed(mission) -> None:  # type: ignore[no-untyped-def]
    out, result = mission
    summary = json.loads((out / "summary.json").read_text())
    assert summary == result.summary
    assert set(summary) >= MISSION_SUMMARY_FIELDS
    assert summary["collisions"] is None  # the kinematic world has no contact model
    # nothing injected: autonomous all the way, no replan, no fault
    assert summary["autonomy_fraction"] == {
        "autonomous": 1.0,
        "safeguarded_teleop": 0.0,
        "monitored_teleop": 0.0,
    }
    assert summary["replans"] == 0
    assert summary["faults"] == []
    assert summary["reached_final_goal"] is True
    assert 1000.0 < summary["distance_m"] < 1600.0
    assert summary["battery_min_wh"] <= summary["battery_end_wh"] <= summary["battery_start_wh"]
    assert 0.0 < summary["ate_rmse_m"] < 0.1  # 3 cm dGPS, 1 Hz keyframes: a few cm
    # numpy, gtsam and open3d alone are over 100 MiB resident (no upper bound here: it
    # is this test process's peak, which earlier tests in it may have set)
    assert summary["peak_rss_bytes"] > 100 * 2**20
    assert Path(summary["report"]).read_text().startswith("<!doctype html>")
    figures = ("snapshots", "route", "battery", "pointing", "power", "autonomy", "timeline")
    for name in (*figures, "heading", "progress"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    page = Path(summary["report"]).read_text()
    assert page.count('src="data:image/png;base64,') == len(figures) + 2  # self-contained
    # every figure's number is in the summary: Figs. 25 and 26 over the driving time
    for angles in (summary["pointing"]["planned"], summary["pointing"]["executed"]):
        assert sum(angles["histogram"]["percent"]) == pytest.approx(100.0, abs=0.1)
    assert summary["pointing"]["executed"]["driving_s"] == pytest.approx(summary["driving_s"])
    assert 0.0 <= summary["heading_error"]["mean_abs_deg"] < 15.0  # pure pursuit on the plan
    assert summary["goals_reached"] == summary["goals_total"] == 4
    loc = summary["localization_error_m"]
    assert loc["median"] <= summary["ate_rmse_m"] <= loc["max"]


def test_rerun_recording_is_written_beside_the_bag(mission) -> None:  # type: ignore[no-untyped-def]
    out, result = mission
    rrd = out / "mission.rrd"
    assert result.summary["rerun"] == str(rrd)
    assert rrd.stat().st_size > 10_000  # trajectories, plan, battery and mode, not a header
    assert not list(out.glob(".*.partial"))  # written whole, then renamed


def test_bag_holds_the_contract_topics(mission) -> None:  # type: ignore[no-untyped-def]
    _out, result = mission
    info = bag_info(result.summary["bag"])
    counts = {t.name: t.count for t in info.topics}
    for topic in (
        "/gnss/fix",
        "/wheel_odom",
        "/tilt",
        "/joint_states",
        "/power/bus_a",
        "/power/bus_b",
        "/power/telemetry",
        "/ground_truth/odometry",
        "/plan",
        "/plan/waypoints",
        "/localization/odometry",
        "/tf",
        "/clock",
    ):
        assert counts.get(topic, 0) > 0, topic
    assert counts["/plan"] == 1
    # the fused trajectory read back from the bag reproduces the summary's ATE
    fused = [r for _, _, r in read_records(result.summary["bag"], ["/localization/odometry"])]
    truth = [r for _, _, r in read_records(result.summary["bag"], ["/ground_truth/odometry"])]
    from sunsync.localization.metrics import ate_rmse_m

    ate = ate_rmse_m(
        np.array([r.t_ns for r in fused]),
        np.array([r.position_m for r in fused]),
        np.array([r.t_ns for r in truth]),
        np.array([r.position_m for r in truth]),
    )
    assert ate == pytest.approx(result.summary["ate_rmse_m"], abs=1e-3)
