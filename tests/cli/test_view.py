"""`sunsync view`: a bag's trajectories, battery, maps, images and mode land in
a saved rerun recording under the documented entity paths."""

from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rrc
from sunsync.datasets import records as rec
from sunsync.datasets.bags import PROFILES, BagWriter, Storage
from sunsync.sim.sensors import NOMINAL_BUS_V

from sunsync.view import view_bag

T0_NS = 1_000_000_000 * 1_000_000_000
COV36 = (0.0,) * 36


def _odom(t_ns: int, x_m: float) -> rec.Odometry:
    return rec.Odometry(
        t_ns, "map", "base_link", (x_m, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
        (0.3, 0.0, 0.0), (0.0, 0.0, 0.0), COV36, COV36,
    )  # fmt: skip


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("view") / "bag"
    with BagWriter(path, Storage.MCAP, PROFILES["full"]) as w:
        for k in range(20):
            t = T0_NS + k * 500_000_000
            w.write("/localization/odometry", _odom(t, 0.15 * k))
            w.write("/ground_truth/odometry", _odom(t, 0.15 * k + 0.01))
            for bus in ("bus_a", "bus_b"):
                w.write(f"/power/{bus}", rec.BatteryState(t, bus, 25.0, -2.0, 7.0, 7.3, 0.96))
        w.write(
            "/stereo/left/image_raw",
            rec.Image(T0_NS, "left_optical", rec.ImageEncoding.MONO8, np.zeros((6, 8), np.uint8)),
        )
        w.write(
            "/traversability",
            rec.OccupancyGrid(
                T0_NS, "map", 0.2, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                np.full((5, 4), 30, dtype=np.int8),
            ),
        )  # fmt: skip
        w.write("/autonomy/mode", rec.AutonomyModeState(T0_NS, rec.AutonomyMode.AUTONOMOUS))
    return path


def test_saved_recording_holds_every_viewed_entity(bag: Path, tmp_path: Path) -> None:
    rrd = tmp_path / "mission.rrd"
    summary = view_bag(bag, save=rrd, spawn=False)
    assert summary["rrd"] == str(rrd) and not summary["spawned"]
    entities = {chunk.entity_path for chunk in rrc.RrdReader(rrd).stream()}
    for entity in (
        "/map/trajectory/fused/path",
        "/map/trajectory/fused/rover",
        "/map/trajectory/true/path",
        "/battery/actual_wh",
        "/camera/left",
        "/maps/traversability",
        "/autonomy/mode",
    ):
        assert entity in entities, entity
    assert summary["entities"]["map/trajectory/fused"] == 20
    assert summary["entities"]["battery/actual_wh"] == 20  # both buses summed per stamp
    assert not list(tmp_path.glob(".*.partial"))  # written under a temporary name, then renamed


def test_battery_energy_is_the_sum_of_both_buses(bag: Path, tmp_path: Path) -> None:
    rrd = tmp_path / "b.rrd"
    view_bag(bag, save=rrd, spawn=False)
    values = [
        v
        for chunk in rrc.RrdReader(rrd).stream()
        if chunk.entity_path == "/battery/actual_wh"
        for v in chunk.to_record_batch().column("Scalars:scalars").to_pylist()
    ]
    # 7.0 Ah on each bus at the nominal 24 V (section 2.4): 336 Wh, to float rounding
    assert len(values) == 20
    assert np.allclose(np.concatenate(values), 2 * 7.0 * NOMINAL_BUS_V, atol=1e-6)


def test_cli_saves_without_a_display_and_reports_json(
    bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json

    from typer.testing import CliRunner

    from sunsync.cli import app

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rrd = tmp_path / "cli.rrd"
    result = CliRunner().invoke(app, ["view", str(bag), "--save", str(rrd), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["rrd"] == str(rrd) and rrd.stat().st_size > 0
    missing = CliRunner().invoke(app, ["view", str(tmp_path / "nope")])
    assert missing.exit_code == 1 and "does not exist" in missing.output
