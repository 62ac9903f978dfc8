"""The feasibility calculator reproduces every printed cell of the paper's Table 5
(section 4.1), and its equations behave as written."""

import dataclasses
import math

import pytest
from sunsync.planning.feasibility import (
    FIELDS,
    PAPER_BODIES,
    PAPER_TABLE_5,
    FeasibilityRow,
    array_area_m2,
    feasibility_table,
    format_feasibility,
    parallel_circumference_km,
    required_power_w,
    sun_synchronous_speed_kmh,
)

# The cells that are not within one in their last printed digit and need the 5 % band
# (see the module docstring): both Mars powers.
NEEDS_FIVE_PERCENT = {("equatorial", "mars", "power_w"), ("polar80", "mars", "power_w")}


def _last_digit(printed: str) -> float:
    """One unit in the last printed digit: '0.04' -> 0.01, '15327' -> 1, '8930' -> 1
    (a trailing zero is read as printed, the strict reading)."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 10.0**-decimals


def _misses() -> dict[tuple[str, str, str], tuple[float, str]]:
    """Cells outside one in the last printed digit: key -> (computed, printed)."""
    out = {}
    for row in feasibility_table():
        for field, printed in zip(FIELDS, PAPER_TABLE_5[(row.case, row.body)], strict=True):
            value = getattr(row, field)
            # 1e-9 relative: float noise on an exact boundary, not a tolerance
            if abs(value - float(printed)) > _last_digit(printed) * (1 + 1e-9):
                out[(row.case, row.body, field)] = (value, printed)
    return out


def test_every_printed_cell_is_reproduced() -> None:
    rows = feasibility_table()
    assert {(r.case, r.body) for r in rows} == set(PAPER_TABLE_5)
    assert len(rows) == 12
    for row in rows:
        for field, printed in zip(FIELDS, PAPER_TABLE_5[(row.case, row.body)], strict=True):
            value, target = getattr(row, field), float(printed)
            # the brief's band: one in the last printed digit, or 5 %, whichever is looser
            tolerance = max(_last_digit(printed), 0.05 * abs(target))
            assert abs(value - target) <= tolerance, (row.case, row.body, field, value, printed)


def test_only_the_two_mars_powers_need_the_five_percent_band() -> None:
    misses = _misses()
    assert set(misses) == NEEDS_FIVE_PERCENT, misses
    for value, printed in misses.values():
        assert abs(value / float(printed) - 1.0) < 0.005  # both well inside 0.5 %


def test_paper_text_figures() -> None:
    """Numbers section 4.1 states in its text: Mercury needs "only 4 km/h", the
    effective circumference at 80 deg on the Moon is 1895 km, and the 5 km circuit on
    Earth and Mars runs at 1.3 km/h."""
    cell = {(r.case, r.body): r for r in feasibility_table()}
    assert 3.5 <= cell[("equatorial", "mercury")].speed_kmh <= 4.0
    assert round(cell[("polar80", "moon")].distance_km) == 1895
    assert round(cell[("circuit5km", "earth")].speed_kmh, 1) == 1.3
    assert round(cell[("circuit5km", "mars")].speed_kmh, 1) == 1.3
    # "the solar insolation is nine times higher than on Earth"
    flux = {b.name: b.irradiance_w_m2 for b in PAPER_BODIES}
    assert round(flux["mercury"] / flux["earth"]) == 9


def test_equations_against_hand_values() -> None:
    # 2 pi x 1 km at the equator; half of it at 60 deg
    assert parallel_circumference_km(1.0, 0.0) == pytest.approx(2 * math.pi, rel=1e-15)
    assert parallel_circumference_km(1.0, 60.0) == pytest.approx(math.pi, rel=1e-12)
    assert sun_synchronous_speed_kmh(48.0, 24.0) == 2.0
    # 100 kg x 10 m/s2 x 1 m/s x 0.1 = 100 W, plus 50 W
    assert required_power_w(100.0, 10.0, 1.0, 0.1, 50.0) == pytest.approx(150.0, rel=1e-12)
    # 200 W at 20 % of 1000 W/m2 is 1 m2
    assert array_area_m2(200.0, 0.2, 1000.0) == pytest.approx(1.0, rel=1e-12)


def test_parameters_flow_through() -> None:
    base = {(r.case, r.body): r for r in feasibility_table()}
    heavier = {(r.case, r.body): r for r in feasibility_table(rover_mass_kg=200.0)}
    for key, row in base.items():
        # doubling the mass doubles the locomotion part of the power only
        assert heavier[key].power_w - 50.0 == pytest.approx(2 * (row.power_w - 50.0), rel=1e-12)
        assert heavier[key].speed_kmh == row.speed_kmh
    named = feasibility_table(polar_latitude_deg=70.0, circuit_radius_km=2.0)
    assert {r.case for r in named} == {"equatorial", "polar70", "circuit2km"}
    circuit = next(r for r in named if r.case == "circuit2km")
    assert circuit.distance_km == pytest.approx(4 * math.pi, rel=1e-12)


def test_rows_have_exactly_the_json_fields() -> None:
    names = [f.name for f in dataclasses.fields(FeasibilityRow)]
    assert names == ["case", "body", *FIELDS]
    row = feasibility_table()[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        row.power_w = 0.0  # type: ignore[misc]


def test_format_is_laid_out_like_table_5() -> None:
    text = format_feasibility(feasibility_table())
    lines = text.splitlines()
    assert lines[0].split() == ["Mercury", "Earth", "Moon", "Mars"]
    assert "Equatorial" in lines and "Polar, 80 deg latitude" in lines
    assert "Circuit, 5 km radius" in lines
    assert len(lines) == 1 + 3 * 5
    distance = next(line for line in lines if line.strip().startswith("Distance"))
    assert distance.split()[-4:] == ["15328", "40074", "10915", "21344"]
    area = next(line for line in lines if line.strip().startswith("Solar array"))
    assert area.split()[-4:] == ["0.0478", "227", "0.436", "75.8"]
