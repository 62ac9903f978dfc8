"""The CLI: help everywhere, JSON where results are produced, one-line errors."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from scenario_helpers import SYNTHETIC_KEYS, small_scenario

from sunsync.cli import app

runner = CliRunner()


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["mission"],
        ["mission", "run"],
        ["scenario"],
        ["scenario", "list"],
        ["scenario", "show"],
        ["bags"],
        ["bags", "info"],
    ],
)
def test_every_command_has_help(args: list[str]) -> None:
    result = runner.invoke(app, [*args, "--help"])
    assert result.exit_code == 0
    assert "Usage" in result.output


def _one_line_error(args: list[str], expect: str) -> None:
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert expect in lines[0]
    assert "Traceback" not in result.output


def test_missing_scenario() -> None:
    _one_line_error(["scenario", "show", "no-such-place"], "no-such-place")
    _one_line_error(["mission", "run", "--scenario", "no-such-place"], "no-such-place")


def test_malformed_toml_names_the_field(tmp_path: Path) -> None:
    path = small_scenario(
        tmp_path, **{"mass_kg": 'mass_kg = { value = "heavy", status = "sourced", ref = "x" }'}
    )
    _one_line_error(["scenario", "show", str(path)], "rover.mass_kg")


def test_unreadable_bag(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("not a bag")
    _one_line_error(["bags", "info", str(junk)], "junk.mcap")
    _one_line_error(["bags", "info", str(tmp_path / "missing.bag")], "missing.bag")


def _geotiff_scenario(tmp_path: Path, crs: str | None, fill: float) -> Path:
    import rasterio
    from affine import Affine

    tif = tmp_path / f"dem_{crs is None}_{np.isnan(fill)}.tif"
    with rasterio.open(
        tif,
        "w",
        driver="GTiff",
        width=20,
        height=20,
        count=1,
        dtype="float32",
        crs=crs,
        transform=Affine(0.001, 0.0, -89.7, 0.0, -0.001, 75.37),
        nodata=np.nan,
    ) as f:
        f.write(np.full((1, 20, 20), fill, dtype=np.float32))
    return small_scenario(
        tmp_path,
        drop=SYNTHETIC_KEYS,
        **{
            "kind": 'kind = { value = "geotiff", status = "assumed", reason = "test" }\n'
            f'path = {{ value = "{tif}", status = "assumed", reason = "test" }}',
        },
    )


def test_dem_without_crs_or_all_nodata(tmp_path: Path) -> None:
    no_crs = _geotiff_scenario(tmp_path, None, 100.0)
    _one_line_error(
        ["mission", "run", "--scenario", str(no_crs), "--out", str(tmp_path / "a")], "CRS"
    )
    empty = _geotiff_scenario(tmp_path, "EPSG:4326", np.nan)
    _one_line_error(
        ["mission", "run", "--scenario", str(empty), "--out", str(tmp_path / "b")], "nodata"
    )


def test_scenario_list_and_show_json() -> None:
    listed = json.loads(runner.invoke(app, ["scenario", "list", "--json"]).output)
    assert {"devon-2001", "jacksboro"} <= {row["name"] for row in listed}
    shown = json.loads(runner.invoke(app, ["scenario", "show", "devon-2001", "--json"]).output)
    mass = shown["parameters"]["rover.mass_kg"]
    assert mass == {"value": 156.0, "status": "sourced", "note": "Table 1"}


def test_bags_info_json_matches_rosbags(shared_data) -> None:  # type: ignore[no-untyped-def]
    from rosbags.highlevel import AnyReader

    for bag in [
        shared_data("bags", "nav2_turtlebot.mcap"),
        shared_data("bags", "tilt_laser.bag"),
        shared_data("bags", "test_bag_sqlite3"),
        shared_data("localization", "robot_localization", "test2.bag"),
    ]:
        out = json.loads(runner.invoke(app, ["bags", "info", str(bag), "--json"]).output)
        with AnyReader([bag]) as reader:
            expected: dict[str, int] = {}
            for conn, _, _ in reader.messages():
                expected[conn.topic] = expected.get(conn.topic, 0) + 1
        assert {t["name"]: t["count"] for t in out["topics"]} == expected
        assert out["duration_s"] > 0


def test_feasibility_json_has_every_case_and_body() -> None:
    rows = json.loads(runner.invoke(app, ["feasibility", "--json"]).output)
    assert {(r["case"], r["body"]) for r in rows} == {
        (c, b)
        for c in ("equatorial", "polar80", "circuit5km")
        for b in ("mercury", "earth", "moon", "mars")
    }
    assert set(rows[0]) == {"case", "body", "distance_km", "speed_kmh", "power_w", "area_m2"}


def test_bad_start_window_is_one_line() -> None:
    _one_line_error(["plan", "--start-window", "yesterday/today"], "--start-window")


def test_plan_on_a_user_dem_writes_every_file(tmp_path: Path) -> None:
    """`sunsync plan --dem --start-enu-m --goals`: TEMPEST on a GeoTIFF, with the files,
    figures and summary a user reads, and the margin over the baseline."""
    from sunsync.datasets.scenarios import load_scenario, load_terrain
    from sunsync.datasets.terrain import write_geotiff

    write_geotiff(load_terrain(load_scenario("devon-2001")).dem, tmp_path / "dem.tif")
    (tmp_path / "goals.csv").write_text("x_m,y_m\n700,-1000\n560,-760\n919,-919\n")
    out = tmp_path / "plan"
    args = [
        "plan",
        "--dem",
        str(tmp_path / "dem.tif"),
        "--start-enu-m",
        "919,-919",
        "--goals",
        str(tmp_path / "goals.csv"),
        "--out",
        str(out),
        "--cache",
        str(tmp_path / "cache"),
        "--json",
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    s = json.loads(result.output)
    for name in (
        "plan.csv",
        "plan.geojson",
        "plan.npz",
        "plan.png",
        "pointing.png",
        "summary.json",
    ):
        assert (out / name).stat().st_size > 0
    assert s["battery_end_wh"] >= s["battery_start_wh"] - 1e-6  # home full (section 3)
    assert s["battery_min_wh"] >= s["reserve_wh"]
    baseline = s["baseline"]
    assert (
        baseline["required_initial_wh"] is None
        or s["required_initial_wh"] < baseline["required_initial_wh"]
    )
    assert s["battery_min_wh"] >= baseline["battery_min_wh"]
    geo = json.loads((out / "plan.geojson").read_text())
    lon, lat = geo["features"][0]["geometry"]["coordinates"][0]
    assert abs(lat - 75.36) < 0.05 and abs(lon + 89.68) < 0.2  # the DEM's footprint
    header = (out / "plan.csv").read_text().splitlines()[0]
    assert "required_wh" in header and "sun_panel_azimuth_deg" in header
    _one_line_error(["plan", "--dem", str(tmp_path / "dem.tif")], "--start-enu-m")


@pytest.mark.parametrize(
    "command", [["nav", "course"], ["mission", "run", "--fidelity", "physics"]]
)
@pytest.mark.parametrize("bad", ["640", "640x", "x480", "640*480", "16x12", "-640x480"])
def test_bad_stereo_resolution_is_one_line(command: list[str], bad: str, tmp_path: Path) -> None:
    _one_line_error([*command, "--stereo-px", bad, "--out", str(tmp_path)], "e.g. 640x480")
    assert not any(tmp_path.iterdir())  # refused before anything ran


def test_stereo_resolution_parses_width_by_height() -> None:
    from sunsync.cli import parse_stereo_size

    assert parse_stereo_size("640x480") == (640, 480)
    assert parse_stereo_size("320X240") == (320, 240)
