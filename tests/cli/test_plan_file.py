"""`sunsync plan`'s plan.npz read back for `mission run --plan`: lossless, and bad files
are one-line errors that name the file and the field."""

from pathlib import Path

import numpy as np
import pytest
from sunsync.datasets.errors import PlanFileError
from sunsync.planning.plan import Plan
from typer.testing import CliRunner

from sunsync.cli import app
from sunsync.plan_npz import read_plan_npz, write_plan_npz


def _plan() -> Plan:
    rng = np.random.default_rng(8)
    n = 7
    return Plan(
        "tempest",
        np.arange(n, dtype=np.int64) * 120_000_000_000 + 995_500_800_000_000_000,
        rng.uniform(-900, 900, (n, 2)),
        rng.uniform(-np.pi, np.pi, n),
        np.array([0.3, 0.3, 0.0, 0.0, 0.25, 0.3, 0.0]),
        rng.uniform(70, 350, n),
        rng.uniform(0, 300, n),
        rng.uniform(60, 200, n),
        np.array([2, 6], dtype=np.int64),
        70.0,
        np.array(["drive", "drive", "charge", "wait", "drive", "drive", "wait"]),
        rng.uniform(70, 350, n),
        50.0,
    )


def test_a_saved_plan_reads_back_exactly(tmp_path: Path) -> None:
    plan = _plan()
    write_plan_npz(plan, "devon-2001", tmp_path / "plan.npz")
    got = read_plan_npz(tmp_path / "plan.npz", "devon-2001")
    assert got.planner == plan.planner and got.reserve_wh == plan.reserve_wh
    for name in ("t_ns", "xy_m", "yaw_rad", "speed_mps", "energy_wh", "solar_w", "load_w"):
        assert np.array_equal(getattr(got, name), getattr(plan, name)), name  # bit for bit
    assert np.array_equal(got.goal_sample, plan.goal_sample)
    assert np.array_equal(got.actions, plan.actions)
    assert got.required_wh is not None and plan.required_wh is not None
    assert np.array_equal(got.required_wh, plan.required_wh)
    assert got.floor_wh == 120.0  # the 70 Wh reserve and the plan's 50 Wh margin


def test_a_plan_for_another_scenario_names_the_field(tmp_path: Path) -> None:
    write_plan_npz(_plan(), "jacksboro", tmp_path / "plan.npz")
    with pytest.raises(PlanFileError, match="field scenario is 'jacksboro'"):
        read_plan_npz(tmp_path / "plan.npz", "devon-2001")


def test_a_file_that_is_not_a_plan_is_refused(tmp_path: Path) -> None:
    (tmp_path / "plan.npz").write_text("x_m,y_m\n1,2\n")
    with pytest.raises(PlanFileError, match="not a plan file"):
        read_plan_npz(tmp_path / "plan.npz", "devon-2001")
    np.savez(tmp_path / "other.npz", t_ns=np.arange(3))
    with pytest.raises(PlanFileError, match="field format missing"):
        read_plan_npz(tmp_path / "other.npz", "devon-2001")


def test_mission_run_with_a_missing_plan_is_one_line(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["mission", "run", "--plan", str(tmp_path / "none.npz"), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "none.npz" in lines[0] and "Traceback" not in result.output
