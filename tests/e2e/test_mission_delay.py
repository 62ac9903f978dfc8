"""Issue 7's "Checked by": a kinematic-fidelity mission on devon-2001 with a 3-hour
delay injected through the timeline (`--inject`): the executive replans, no operator
acts, and the circuit is completed with the battery back at its start level (1 %)."""

import json
import sys
from pathlib import Path

import pytest
from sunsync.datasets.injection import load_timeline

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from scenario_helpers import small_scenario

from sunsync.mission import run_mission

DELAY = """
[[delay]]            # held in place for 3 h, 4 h into the mission (section 3.3)
at_s = 14400.0
duration_s = 10800.0
"""


@pytest.mark.slow
def test_three_hour_delay_is_recovered_by_replanning(tmp_path: Path) -> None:
    path = tmp_path / "delay.toml"
    path.write_text(DELAY)
    s = run_mission("devon-2001", tmp_path / "out", timeline=load_timeline(path)).summary
    assert json.loads((tmp_path / "out" / "summary.json").read_text()) == s
    assert s["reached_final_goal"] is True  # the circuit is completed
    assert s["replans"] >= 1  # the executive replanned
    assert s["operator_commands"] == 0  # nobody acted
    assert s["autonomy_fraction"]["autonomous"] == 1.0
    assert s["battery_end_wh"] >= 0.99 * s["battery_start_wh"]  # back at its start level
    assert s["battery_min_wh"] > 0.0  # never emptied (no brown-out)
    held_s = 10800.0
    assert s["duration_s"] >= s["plan"]["distance_m"] / 0.3 + held_s  # it really was held


def test_three_hour_delay_on_the_small_circuit(tmp_path: Path) -> None:
    """The same on the 1.2 km test circuit, 1 h in (it would be home by 3.4 h)."""
    path = tmp_path / "delay.toml"
    path.write_text(DELAY.replace("14400.0", "3600.0"))
    scenario = small_scenario(tmp_path)
    s = run_mission(str(scenario), tmp_path / "out", seed=3, timeline=load_timeline(path)).summary
    assert s["reached_final_goal"] is True
    assert s["replans"] >= 1 and s["operator_commands"] == 0
    assert s["battery_end_wh"] >= 0.99 * s["battery_start_wh"]
    assert s["duration_s"] > 3 * 3600 + 1000 / 0.3  # held 3 h, then drove the rest
    replanned = [r for r in s["replan_log"] if r["result"] == "replanned"]
    assert replanned[0]["slack_s"] < -3600  # replanned once it could drive, hours late
