"""Feasibility of Sun-synchronous solar roving on the inner bodies: the paper's
Table 5 (Wettergreen et al., section 4.1).

For each body and each case (a circuit of the equator, of the 80 degree
parallel, and of a 5 km radius) the paper gives the map distance, the average
speed needed to keep pace with the Sun, the average power, and the solar array
area that supplies it:

    v = D / T                              map distance over the Sun's diurnal period
    P = m g v c_r + 50 W                   m = 100 kg, c_r = 0.1 (soil resistance)
    A = P / (eta E)                        eta = 0.20, E the irradiance at the body

The constants below are the ones that reproduce the printed numbers; where the
paper's choice differs from today's best value, both are given.

- Equatorial distance is 2 pi R with R the equatorial radius; the polar case is
  the parallel at 80 degrees, 2 pi R cos(80 deg); the circuit is 2 pi 5 km
  (printed "31"). The circuit is computed from the exact 31.42 km, not the
  rounded 31: Earth's circuit power is then 85.6 W against the printed 85 (the
  paper evidently carried 31 km or 1.3 km/h), still within one in its last digit.
- The day is the Sun's diurnal (synodic) period: Moon 29.53 d, not the sidereal
  27.3 d that the text of section 4.1 quotes (27.3 d would give 16.7 km/h on the
  equator, not the printed 15); Mars 24.7 h as NASA's Planetary Fact Sheet rounds
  it (the sol of 24.66 h gives 865.5 km/h, not the printed 864).
- Earth's irradiance is 1000 W/m2 at the surface, not the 1368 W/m2 outside the
  atmosphere: the printed Earth areas need it (45412 W / (0.2 x 227 m2) =
  1000 W/m2; 1368 W/m2 would give 166 m2). The airless bodies use the paper's
  1368 W/m2 at 1 AU over the square of their mean distance from the Sun, so
  Mercury gets about nine times Earth's surface value, as section 4.1 says.

Two cells, both Mars powers, are not within one in their last printed digit
(every other cell is):

- equatorial, 8931.3 W against the printed 8930 W (0.015 %): the paper's number
  is 100 kg x 3.7 m/s2 x 0.1 x 240 m/s + 50 W = 8930 W exactly, from the speed
  already rounded to 864 km/h; read as three significant figures, it is matched.
- 80 degrees, 1592.2 W against the printed 1598 W (0.36 %). The equatorial power
  pins g = 3.70 m/s2 with T = 24.7 h; the polar power needs a speed 0.4 % higher,
  as if that row had used the sidereal day (24.62 h). No single set of constants
  gives both.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

_S_PER_H = 3600.0
_M_PER_KM = 1000.0

# --- the paper's rover (section 4.1) -----------------------------------------
ROVER_MASS_KG = 100.0  # "a rover mass of 100 kg"
ROLLING_RESISTANCE = 0.1  # "a soil resistance of 0.1"
HOTEL_LOAD_W = 50.0  # "the constant of 50 W ... computing and communication"
ARRAY_EFFICIENCY = 0.20  # "an assumed efficiency of 20%"
POLAR_LATITUDE_DEG = 80.0  # Table 5, "Polar, 80 deg latitude"
CIRCUIT_RADIUS_KM = 5.0  # Table 5, "Circuit, 5 km radius"

# The paper's flux at 1 AU (section 4.1: "the insolation is high (1368 W m-2)"),
# which the airless bodies scale by the inverse square of their mean distance.
IRRADIANCE_1AU_W_M2 = 1368.0
# Semi-major axes in AU: the Mercury and Mars Fact Sheets' 57.909e6 km and
# 227.956e6 km over the IAU 2012 astronomical unit, 149.597871e6 km.
MERCURY_SEMIMAJOR_AXIS_AU = 0.387098
MARS_SEMIMAJOR_AXIS_AU = 1.523792


@dataclass(frozen=True)
class FeasibilityBody:
    """What Table 5 needs of a body."""

    name: str  # "mercury" | "earth" | "moon" | "mars"
    equatorial_radius_km: float
    gravity_mps2: float  # surface gravity
    solar_day_h: float  # the Sun's diurnal period in the sky: noon to noon
    irradiance_w_m2: float  # on a surface facing the Sun


# Sources: NASA/NSSDCA Planetary Fact Sheet and the per-body fact sheets
# (nssdc.gsfc.nasa.gov/planetary/factsheet/), the paper (section 4.1), and LOLA.
PAPER_BODIES: tuple[FeasibilityBody, ...] = (
    FeasibilityBody(
        name="mercury",
        # half the Fact Sheet's 4879 km diameter (the IAU mean radius is 2439.7 km,
        # which gives 15329 km, 2 km over the printed 15327)
        equatorial_radius_km=2439.5,
        gravity_mps2=3.70,  # Mercury Fact Sheet, surface gravity 3.70 m/s2
        solar_day_h=176.0 * 24.0,  # section 4.1: "rotation takes 176 Earth days" (solar day)
        irradiance_w_m2=IRRADIANCE_1AU_W_M2 / MERCURY_SEMIMAJOR_AXIS_AU**2,  # 9129 W/m2
    ),
    FeasibilityBody(
        name="earth",
        # half the Fact Sheet's 12,756 km diameter (WGS84 a = 6378.137 km)
        equatorial_radius_km=6378.0,
        gravity_mps2=9.78,  # Earth Fact Sheet, surface gravity at the equator 9.780 m/s2
        solar_day_h=24.0,  # the mean solar day
        # at the surface under a clear sky: the 1000 W/m2 of standard test
        # conditions (IEC 60904-3, ASTM G173), which the printed Earth areas imply
        irradiance_w_m2=1000.0,
    ),
    FeasibilityBody(
        name="moon",
        # LOLA mean radius 1737.151 km (Smith et al. 2017, Icarus 283); the Moon
        # Fact Sheet's 1737.4 km gives 10916 km, 2 km over the printed 10914
        equatorial_radius_km=1737.151,
        gravity_mps2=1.62,  # Moon Fact Sheet, surface gravity 1.62 m/s2
        solar_day_h=29.530589 * 24.0,  # synodic month (Fact Sheet: length of day 708.7 h)
        irradiance_w_m2=IRRADIANCE_1AU_W_M2,  # section 4.1: 1368 W/m2
    ),
    FeasibilityBody(
        name="mars",
        # the pre-MOLA equatorial radius 3397 km (MOLA: 3396.2 km, Mars Fact Sheet,
        # which gives 21339 km, 5 km under the printed 21344)
        equatorial_radius_km=3397.0,
        gravity_mps2=3.7,  # Planetary Fact Sheet, gravity 3.7 m/s2 (Mars Fact Sheet 3.71)
        solar_day_h=24.7,  # Planetary Fact Sheet, length of day 24.7 h (the sol is 24.6597 h)
        irradiance_w_m2=IRRADIANCE_1AU_W_M2 / MARS_SEMIMAJOR_AXIS_AU**2,  # 589 W/m2
    ),
)

FIELDS = ("distance_km", "speed_kmh", "power_w", "area_m2")

# Table 5 as printed, cell by cell, as text so that the printed precision is kept:
# (case, body) -> (distance km, speed km/h, power W, solar array area m2).
PAPER_TABLE_5: Mapping[tuple[str, str], tuple[str, str, str, str]] = MappingProxyType(
    {
        ("equatorial", "mercury"): ("15327", "3.6", "87", "0.04"),
        ("equatorial", "earth"): ("40074", "1670", "45412", "227"),
        ("equatorial", "moon"): ("10914", "15", "119", "0.4"),
        ("equatorial", "mars"): ("21344", "864", "8930", "75.8"),
        ("polar80", "mercury"): ("2662", "0.6", "56", "0.03"),
        ("polar80", "earth"): ("6959", "290", "7927", "40"),
        ("polar80", "moon"): ("1895", "3", "62", "0.2"),
        ("polar80", "mars"): ("3706", "150", "1598", "13.6"),
        ("circuit5km", "mercury"): ("31", "0.01", "50.1", "0.03"),
        ("circuit5km", "earth"): ("31", "1.3", "85", "0.4"),
        ("circuit5km", "moon"): ("31", "0.04", "50.2", "0.18"),
        ("circuit5km", "mars"): ("31", "1.3", "63", "0.5"),
    }
)


@dataclass(frozen=True)
class FeasibilityRow:
    """One column of one case of Table 5."""

    case: str  # "equatorial" | "polar80" | "circuit5km"
    body: str  # "mercury" | "earth" | "moon" | "mars"
    distance_km: float  # map distance of the circuit
    speed_kmh: float  # average speed that keeps pace with the Sun
    power_w: float  # average power: locomotion plus the constant load
    area_m2: float  # solar array that supplies that power


# --- the equations, on scalars or arrays ---------------------------------------


def parallel_circumference_km(radius_km: float, latitude_deg: float) -> float:
    """Length of the parallel at `latitude_deg` on a sphere: 2 pi R cos(latitude)."""
    return 2.0 * math.pi * radius_km * math.cos(math.radians(latitude_deg))


def sun_synchronous_speed_kmh(distance_km: float, solar_day_h: float) -> float:
    """Average speed that covers the circuit in one diurnal period of the Sun."""
    return distance_km / solar_day_h


def required_power_w(
    mass_kg: float,
    gravity_mps2: float,
    speed_mps: float,
    rolling_resistance: float,
    hotel_load_w: float,
) -> float:
    """Section 4.1's idealised power: P = m g v c_r + constant load. (No slope, no
    drive efficiency: `datasets.rover.locomotion_power_w` is the full model.)"""
    return mass_kg * gravity_mps2 * speed_mps * rolling_resistance + hotel_load_w


def array_area_m2(power_w: float, efficiency: float, irradiance_w_m2: float) -> float:
    """Section 4.1: A = P / (k_efficiency E_irradiance)."""
    return power_w / (efficiency * irradiance_w_m2)


# --- the table -------------------------------------------------------------------


def feasibility_table(
    bodies: Sequence[FeasibilityBody] = PAPER_BODIES,
    rover_mass_kg: float = ROVER_MASS_KG,
    rolling_resistance: float = ROLLING_RESISTANCE,
    hotel_load_w: float = HOTEL_LOAD_W,
    array_efficiency: float = ARRAY_EFFICIENCY,
    polar_latitude_deg: float = POLAR_LATITUDE_DEG,
    circuit_radius_km: float = CIRCUIT_RADIUS_KM,
) -> list[FeasibilityRow]:
    """Table 5: for each case (equatorial, polar at `polar_latitude_deg`, a circuit
    of `circuit_radius_km`) and each body, in Table 5's order. Cases are named
    "equatorial", f"polar{latitude:g}" and f"circuit{radius:g}km" ("polar80" and
    "circuit5km" by default)."""
    cases = (
        ("equatorial", lambda b: parallel_circumference_km(b.equatorial_radius_km, 0.0)),
        (
            f"polar{polar_latitude_deg:g}",
            lambda b: parallel_circumference_km(b.equatorial_radius_km, polar_latitude_deg),
        ),
        (f"circuit{circuit_radius_km:g}km", lambda _b: 2.0 * math.pi * circuit_radius_km),
    )
    rows = []
    for case, distance_of in cases:
        for body in bodies:
            distance_km = distance_of(body)
            speed_kmh = sun_synchronous_speed_kmh(distance_km, body.solar_day_h)
            speed_mps = speed_kmh * _M_PER_KM / _S_PER_H
            power_w = required_power_w(
                rover_mass_kg, body.gravity_mps2, speed_mps, rolling_resistance, hotel_load_w
            )
            area = array_area_m2(power_w, array_efficiency, body.irradiance_w_m2)
            rows.append(FeasibilityRow(case, body.name, distance_km, speed_kmh, power_w, area))
    return rows


_QUANTITIES = (
    ("distance_km", "Distance (km)"),
    ("speed_kmh", "Speed (km/h)"),
    ("power_w", "Power (W)"),
    ("area_m2", "Solar array area (m2)"),
)


def _case_title(case: str) -> str:
    if case == "equatorial":
        return "Equatorial"
    if case.startswith("polar"):
        return f"Polar, {case.removeprefix('polar')} deg latitude"
    if case.startswith("circuit") and case.endswith("km"):
        return f"Circuit, {case.removeprefix('circuit').removesuffix('km')} km radius"
    return case


def _three_figures(value: float) -> str:
    """Three significant figures, but never fewer than the units digit and never
    in exponent notation: 15327.6 -> '15328', 3.629 -> '3.63', 0.0478 -> '0.0478'."""
    if value == 0.0 or not math.isfinite(value):
        return f"{value:g}"
    decimals = max(0, 2 - math.floor(math.log10(abs(value))))
    return f"{value:.{decimals}f}"


def format_feasibility(rows: Sequence[FeasibilityRow]) -> str:
    """A text table laid out like Table 5: bodies across, cases down with their four
    quantities, each to three significant figures."""
    bodies = list(dict.fromkeys(r.body for r in rows))
    cases = list(dict.fromkeys(r.case for r in rows))
    cell = {(r.case, r.body): r for r in rows}
    label_w = max(len(label) for _, label in _QUANTITIES) + 2
    col_w = 10
    lines = [" " * label_w + "".join(f"{b.capitalize():>{col_w}}" for b in bodies)]
    for case in cases:
        lines.append(_case_title(case))
        for field, label in _QUANTITIES:
            values = [
                _three_figures(getattr(cell[(case, b)], field)) if (case, b) in cell else "-"
                for b in bodies
            ]
            lines.append(f"  {label:<{label_w - 2}}" + "".join(f"{v:>{col_w}}" for v in values))
    return "\n".join(lines)
