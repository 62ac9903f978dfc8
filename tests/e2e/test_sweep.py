"""`mission sweep`: seeded cases are reproducible, run on a real 2-worker Dask
LocalCluster, and a failing case is reported without losing the others."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from scenario_helpers import small_scenario
from sunsync.datasets.errors import SunsyncError
from sunsync.datasets.scenarios import load_scenario

from sunsync.sweep import run_case, run_sweep, sweep_cases


def test_cases_are_seeded_and_vary_what_they_say(tmp_path: Path) -> None:
    base = load_scenario("devon-2001")
    a = sweep_cases(base, 3, delays_h=(0.0, 3.0), flux_range=(0.9, 1.2), vary_start=True)
    b = sweep_cases(base, 3, delays_h=(0.0, 3.0), flux_range=(0.9, 1.2), vary_start=True)
    assert a == b and len(a) == 6  # seeds x delays, the same draws every time
    assert {c.delay_h for c in a} == {0.0, 3.0}
    assert all(0.9 <= c.flux_factor <= 1.2 for c in a)
    assert all(0.0 <= (c.start_offset_h or 0.0) <= 24.0 for c in a)
    case = next(c for c in a if c.delay_h == 3.0)
    varied = case.scenario(base)
    assert varied.true.flux_scale == pytest.approx(base.true.flux_scale * case.flux_factor)
    assert varied.predicted == base.predicted  # the planner's beliefs are not varied
    assert varied.mission.start_window_s == 120.0  # TEMPEST must start at the drawn time
    (delay,) = case.timeline().delays
    assert delay.duration_s == 3 * 3600.0
    with pytest.raises(SunsyncError, match="unknown fault"):
        sweep_cases(base, 1, faults=("gremlins",))


def test_a_failing_case_reports_its_reason(tmp_path: Path) -> None:
    scenario = small_scenario(tmp_path)
    (case,) = sweep_cases(load_scenario(str(scenario)), 1)
    (tmp_path / "out" / case.case_id / "mission_bag").mkdir(parents=True)  # refuses to overwrite
    row = run_case(case, load_scenario(str(scenario)), tmp_path / "out", "kinematic", None)
    assert row["status"] == "failed" and "exists" in row["reason"]


@pytest.mark.slow
def test_sweep_runs_on_a_two_worker_local_cluster(tmp_path: Path) -> None:
    scenario = small_scenario(tmp_path)
    cases = sweep_cases(load_scenario(str(scenario)), 2, flux_range=(1.0, 1.1))
    summary = run_sweep(str(scenario), cases, tmp_path / "sweep", workers=2)
    assert json.loads((tmp_path / "sweep" / "summary.json").read_text()) == summary
    assert summary["cases"] == summary["ok"] == 2, summary["runs"]
    assert summary["reached_final_goal_fraction"] == 1.0
    for row in summary["runs"]:
        assert Path(row["summary"]).is_file()
    # each case's world has its own flux factor, so the two missions' energies differ
    assert len({row["battery_min_wh"] for row in summary["runs"]}) == 2
