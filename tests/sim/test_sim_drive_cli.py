"""`sunsync sim drive`: a short arc recorded to a bag with a summary.json, and a
command the rover cannot drive rejected in one line."""

import json
from pathlib import Path

from sunsync.datasets.bags import read_records
from typer.testing import CliRunner

from sunsync.cli import app


def test_sim_drive_writes_bag_and_summary(tmp_path: Path) -> None:
    out = tmp_path / "arc"
    args = ["sim", "drive", "--arc-radius-m", "5", "--duration-s", "20", "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(result.stdout)
    # 20 s at 0.3 m/s from rest (the wheels spin up within a few physics steps); 5 % slack
    assert abs(summary["distance_m"] - 6.0) < 0.3
    assert "fitted_radius_m" in summary  # 5 fixes after the 15 s transient
    topics = {topic for topic, _, _ in read_records(out / "bag")}
    assert {"/power/telemetry", "/scan", "/gnss/fix", "/tf", "/joint_states"} <= topics


def test_sim_drive_rejects_an_impossible_arc(tmp_path: Path) -> None:
    args = ["sim", "drive", "--arc-radius-m", "2.0", "--out", str(tmp_path / "x")]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1
    assert "tightest arc" in result.output and len(result.output.strip().splitlines()) == 1
