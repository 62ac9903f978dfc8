"""Scenarios load, every parameter has provenance, and bad files name the field."""

from pathlib import Path

import numpy as np
import pytest
from sunsync.datasets.errors import ScenarioError, ScenarioNotFound
from sunsync.datasets.scenarios import load_scenario, scenario_names

DEVON = Path(__file__).resolve().parents[2] / "datasets" / "scenario_files" / "devon-2001.toml"


def test_embedded_scenarios_load_with_provenance() -> None:
    assert {"devon-2001", "jacksboro"} <= set(scenario_names())
    for name in scenario_names():
        sc = load_scenario(name)
        assert sc.provenance, name
        assert all(p.status in ("sourced", "assumed") and p.note for p in sc.provenance.values())


def test_devon_2001_matches_the_paper() -> None:
    sc = load_scenario("devon-2001")
    assert sc.site.latitude_deg == 75.36 and sc.site.longitude_deg == -89.68
    assert sc.rover.mass_kg == 156.0 and sc.rover.panel.area_m2 == 3.45
    assert sc.provenance["rover.track_width_m"].status == "assumed"
    goals = np.array([sc.mission.start_xy_m, *sc.mission.goals_xy_m])
    legs = np.hypot(*np.diff(goals, axis=0).T)
    assert 15 <= len(sc.mission.goals_xy_m) <= 20
    assert np.allclose(legs, 400.0, atol=60.0)  # "intervals of approximately 400 m" (section 3.5)
    assert 5500.0 <= legs.sum() <= 6800.0  # "more than 6 km"
    assert sc.mission.goals_xy_m[-1] == sc.mission.start_xy_m  # a circuit
    # clockwise (section 3.5): negative signed area
    x, y = goals[:, 0], goals[:, 1]
    assert np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) < 0
    assert sc.mission.start_window_s == 86400.0


def test_devon_2001_long_circles_the_promontory() -> None:
    """Section 3.5 and Fig. 18: 9.1 km, the same terrain, all the way around the promontory."""
    sc, first = load_scenario("devon-2001-long"), load_scenario("devon-2001")
    assert sc.terrain == first.terrain and sc.rover == first.rover
    goals = np.array([sc.mission.start_xy_m, *sc.mission.goals_xy_m])
    legs = np.hypot(*np.diff(goals, axis=0).T)
    assert np.allclose(legs, 400.0, atol=60.0)  # "intervals of approximately 400 m"
    assert 8800.0 <= legs.sum() <= 9400.0  # 9.1 km, measured along the goals
    assert sc.mission.goals_xy_m[-1] == sc.mission.start_xy_m
    x, y = goals[:, 0], goals[:, 1]
    assert np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) < 0  # clockwise
    # the promontory lies inside the circuit: the winding number about it is -1 (clockwise)
    px = first.terrain.synthetic["promontory_x_m"]
    py = first.terrain.synthetic["promontory_y_m"]
    angles = np.unwrap(np.arctan2(y - py, x - px))
    assert round((angles[-1] - angles[0]) / (2 * np.pi)) == -1


def test_missing_scenario() -> None:
    with pytest.raises(ScenarioNotFound, match="no-such"):
        load_scenario("no-such")


def test_malformed_toml_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario\nname = 1")
    with pytest.raises(ScenarioError, match=r"bad\.toml"):
        load_scenario(bad)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        (
            'mass_kg = { value = 156.0, status = "sourced", ref = "Table 1" }',
            'mass_kg = { value = -1.0, status = "sourced", ref = "Table 1" }',
            "rover.mass_kg",
        ),
        (
            'mass_kg = { value = 156.0, status = "sourced", ref = "Table 1" }',
            'mass_kg = { value = 156.0, status = "guessed", ref = "Table 1" }',
            "rover.mass_kg",
        ),
        (
            'mass_kg = { value = 156.0, status = "sourced", ref = "Table 1" }',
            'mass_kgs = { value = 156.0, status = "sourced", ref = "Table 1" }',
            "rover.mass_kg",
        ),
        (
            'gear_ratio = { value = 80.0, status = "sourced", '
            'ref = "section 2.1: harmonic drive 80:1" }',
            'gear_ratio = { value = 80.0, status = "assumed" }',
            "rover.gear_ratio",
        ),
    ],
)
def test_bad_field_is_named(tmp_path: Path, old: str, new: str, field: str) -> None:
    text = DEVON.read_text()
    assert old in text
    path = tmp_path / "edited.toml"
    path.write_text(text.replace(old, new))
    with pytest.raises(ScenarioError, match=f"edited.toml.*{field}"):
        load_scenario(path)


def test_operator_constraints_are_scenario_options(tmp_path: Path) -> None:
    text = DEVON.read_text()
    anchor = (
        'max_slope_deg = { value = 15.0, status = "sourced", '
        'ref = "section 2.9.1: slopes and side slopes up to 15 deg" }'
    )
    assert anchor in text
    extra = "\n".join(
        [
            anchor,
            'min_sun_elevation_deg = { value = 8.0, status = "assumed", reason = "test" }',
            'avoid_shadow = { value = true, status = "assumed", reason = "test" }',
            "exclusion_polygons_xy_m = { value = [[[0, 0], [100, 0], [100, 100]]], "
            'status = "assumed", reason = "test" }',
        ]
    )
    path = tmp_path / "ops.toml"
    path.write_text(text.replace(anchor, extra))
    m = load_scenario(path).mission
    assert m.min_sun_elevation_deg == 8.0 and m.avoid_shadow is True
    assert m.exclusion_polygons_xy_m == (((0.0, 0.0), (100.0, 0.0), (100.0, 100.0)),)
    path.write_text(
        text.replace(
            anchor, anchor + '\navoid_shadow = { value = "yes", status = "assumed", reason = "t" }'
        )
    )
    with pytest.raises(ScenarioError, match=r"mission\.avoid_shadow"):
        load_scenario(path)
