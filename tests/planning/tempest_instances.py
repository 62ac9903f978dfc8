"""Seeded random small TEMPEST instances: a tiny DEM, a hand-built Sun table and
lighting maps, and devon-2001's rover with a small battery."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.scenarios import Mission, Scenario, load_scenario
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem
from sunsync.planning.tempest import TempestConfig

T0_NS = 1_000_000_000_000_000_000
CELL_M = 10.0


@dataclass(frozen=True)
class Instance:
    scenario: Scenario
    dem: Dem
    sun: SunTable
    lighting: LightingMaps
    config: TempestConfig


def hand_sun(n_steps: int, dt_s: float, rng: np.random.Generator) -> SunTable:
    """The Sun turning 0.25 deg a minute at a random elevation, random clear-sky flux."""
    t = T0_NS + np.round(np.arange(n_steps + 1) * dt_s * 1e9).astype(np.int64)
    minutes = np.arange(n_steps + 1) * dt_s / 60.0
    az = rng.uniform(0, 2 * np.pi) + np.radians(0.25) * minutes
    el = np.radians(rng.uniform(5, 40) + rng.uniform(-5, 5) * np.sin(minutes / 10.0))
    enu = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    # flux rising or falling over the run, so that the start step matters
    ramp = np.linspace(0.0, 1.0, n_steps + 1)
    dni = rng.uniform(300, 900) * (0.2 + 0.8 * (ramp if rng.random() < 0.5 else 1.0 - ramp))
    dhi = np.full(n_steps + 1, rng.uniform(0, 80))
    return SunTable(t, enu, dni, dhi)


def lit_maps(
    shape: tuple[int, int], t_ns: np.ndarray, shadowed: np.ndarray | None = None
) -> LightingMaps:
    sh = np.zeros((len(t_ns), *shape), dtype=bool) if shadowed is None else shadowed
    return LightingMaps(
        np.asarray(t_ns, dtype=np.int64),
        np.tile([0.0, 0.0, 1.0], (len(t_ns), 1)),
        sh,
        np.tile(np.array([0, 0, 1], dtype=np.float32), (*shape, 1)),
    )


def small_scenario(
    start_xy: tuple[float, float],
    goals_xy: list[tuple[float, float]],
    window_s: float,
    capacity_wh: float = 40.0,
    reserve_wh: float = 5.0,
    max_slope_deg: float = 15.0,
) -> Scenario:
    base = load_scenario("devon-2001")
    battery = dataclasses.replace(
        base.rover.battery, capacity_wh=capacity_wh, reserve_wh=reserve_wh
    )
    mission = Mission(
        start_xy_m=start_xy,
        goals_xy_m=tuple(goals_xy),
        start_window_open_ns=T0_NS,
        start_window_s=window_s,
        max_slope_rad=float(np.radians(max_slope_deg)),
    )
    return dataclasses.replace(
        base, mission=mission, rover=dataclasses.replace(base.rover, battery=battery)
    )


def flat_dem(rows: int, cols: int, z: np.ndarray | None = None) -> Dem:
    elevation = np.zeros((rows, cols)) if z is None else z
    return Dem(elevation, CELL_M, (0.0, 0.0), 'LOCAL_CS["test"]', np.zeros((rows, cols), bool))


def random_instance(seed: int) -> Instance:
    rng = np.random.default_rng(seed)
    rows, cols = (int(v) for v in rng.integers(6, 10, size=2))
    yy, xx = np.mgrid[0:rows, 0:cols] * CELL_M
    grade = rng.uniform(0.0, 0.25, size=2)
    z = grade[0] * xx + grade[1] * yy + rng.normal(0.0, rng.uniform(0.2, 1.0), (rows, cols))
    dem = flat_dem(rows, cols, z)
    n_goals = int(rng.integers(2, 4))
    cells = rng.choice(rows * cols, size=n_goals + 1, replace=False)
    pts = [(float(c % cols) * CELL_M, float(c // cols) * CELL_M) for c in cells]
    dt_s = 60.0
    window_steps = int(rng.integers(1, 7))
    duration_steps = int(rng.integers(14, 26))
    config = TempestConfig(
        dt_s=dt_s,
        straight_steps=(1, 2),
        diagonal_steps=(1, 2),
        charge_steps=int(rng.integers(2, 5)),
        charge_headings=8,
        corridor_m=float(rng.uniform(15, 35)),
        max_duration_s=duration_steps * dt_s,
        min_sun_elevation_deg=float(rng.uniform(10, 30)) if rng.random() < 0.3 else None,
        avoid_shadow=bool(rng.random() < 0.3),
        exclusion_polygons_xy_m=(
            (
                tuple(
                    (float(x), float(y))
                    for x, y in rng.uniform(0, CELL_M * min(rows, cols), size=(3, 2))
                ),
            )
            if rng.random() < 0.3
            else ()
        ),
        final_min_wh=float(rng.uniform(5, 40)),
    )
    n_steps = window_steps - 1 + duration_steps
    sun = hand_sun(n_steps + 2, dt_s, rng)
    shadowed = np.zeros((len(sun.t_ns), rows, cols), dtype=bool)
    band = int(rng.integers(0, cols))
    k0, k1 = sorted(rng.integers(0, len(sun.t_ns), size=2))
    shadowed[k0:k1, :, band] = True
    shadowed |= rng.random(shadowed.shape) < 0.05
    scenario = small_scenario(pts[0], pts[1:], window_steps * dt_s)
    return Instance(scenario, dem, sun, lit_maps((rows, cols), sun.t_ns, shadowed), config)


def corridor_instance(**config_changes):  # type: ignore[no-untyped-def]
    """A 9 x 9 flat map, start at the west edge, goal at the east edge."""
    rng = np.random.default_rng(7)
    dem = flat_dem(9, 9)
    config = TempestConfig(
        dt_s=60.0,
        straight_steps=(1, 2),
        diagonal_steps=(1, 2),
        charge_steps=3,
        charge_headings=8,
        corridor_m=60.0,
        max_duration_s=40 * 60.0,
        final_min_wh=10.0,
    )
    config = dataclasses.replace(config, **config_changes)
    sun = hand_sun(45, 60.0, rng)
    sc = small_scenario((0.0, 40.0), [(80.0, 40.0)], 60.0, capacity_wh=60.0)
    return sc, dem, sun, config


def low_sun(sun, k0: int, k1: int):  # type: ignore[no-untyped-def]
    """The Sun at 3 deg from step k0 to before k1, at 30 deg otherwise."""
    enu = sun.sun_enu.copy()
    k = np.arange(len(enu))
    el = np.where((k >= k0) & (k < k1), np.radians(3.0), np.radians(30.0))
    az = np.arctan2(enu[:, 1], enu[:, 0])
    enu = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return dataclasses.replace(sun, sun_enu=enu)
