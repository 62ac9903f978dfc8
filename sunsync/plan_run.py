"""`sunsync plan`: lighting, TEMPEST, the baseline from the same start, and the
plan's files, figures and summary."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.lighting.compute import load_or_compute_lighting
from sunsync.datasets.rover import panel_cos_incidence, sun_panel_azimuth_rad
from sunsync.datasets.scenarios import Scenario, load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem
from sunsync.datasets.terrain.attitude import TerrainSlopes
from sunsync.outputs import iso_utc, write_bytes_atomic, write_json_atomic
from sunsync.planning.baseline import plan_baseline
from sunsync.planning.energy import EnergyModel, required_energy_wh
from sunsync.planning.plan import Plan
from sunsync.planning.tempest import TempestConfig, TempestResult, plan_tempest

LIGHTING_STEP_S = 300.0  # lighting maps every 5 minutes: the Sun moves 1.25 deg between them
WITHIN_DEG = 15.0  # section 2.7: within 15 deg of the Sun the panel gets 90 % of the energy


def tempest_config(scenario: Scenario) -> TempestConfig:
    """TEMPEST's defaults with the scenario's operator options (section 2.10.1)."""
    m = scenario.mission
    return TempestConfig(
        final_min_wh=m.final_battery_min_wh,
        reserve_margin_wh=m.planning_margin_wh,
        min_sun_elevation_deg=m.min_sun_elevation_deg,
        avoid_shadow=m.avoid_shadow,
        exclusion_polygons_xy_m=m.exclusion_polygons_xy_m,
    )


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sunsync" / "lighting"


@dataclass(frozen=True)
class PlanningContext:
    """Everything a plan is computed from, built once per run."""

    scenario: Scenario
    dem: Dem
    sun: SunTable
    lighting: LightingMaps
    frame: EnuFrame


def planning_context(
    scenario: Scenario, cache_dir: Path | None = None, config: TempestConfig | None = None
) -> PlanningContext:
    """Terrain, the Sun table and the lighting maps over the start window plus the
    longest plan TEMPEST considers."""
    cfg = config or TempestConfig()
    dem = load_terrain(scenario).dem
    m = scenario.mission
    t0 = m.start_window_open_ns
    t1 = t0 + int((m.start_window_s + cfg.max_duration_s) * 1e9)
    ephemeris = Ephemeris()
    sun = SunTable.build(ephemeris, scenario.site, t0, t1 + 3_600_000_000_000)
    times = t0 + np.arange(0, t1 - t0 + 1, int(LIGHTING_STEP_S * 1e9), dtype=np.int64)
    lighting = load_or_compute_lighting(
        dem, scenario.site, times, ephemeris, cache_dir or default_cache_dir()
    )
    site = scenario.site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    return PlanningContext(scenario, dem, sun, lighting, frame)


def pointing_fractions(ctx: PlanningContext, plan: Plan) -> tuple[float | None, float | None]:
    """Fractions of driving time with the Sun within 15 deg of the panel normal, in 3-D
    (with the terrain's tilt under the rover) and in azimuth (Fig. 26's angle)."""
    moving = plan.speed_mps > 0
    if not np.any(moving):
        return None, None
    xy, yaw = plan.xy_m[moving], plan.yaw_rad[moving]
    sun = ctx.sun.at(plan.t_ns[moving]).sun_enu
    along, across = TerrainSlopes.of(ctx.dem).along_across_rad(xy[:, 0], xy[:, 1], yaw)
    elev = ctx.scenario.rover.geometry.panel_normal_elevation_rad
    cos = panel_cos_incidence(sun, yaw, -along, across, elev)
    inc = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    az = np.degrees(np.abs(sun_panel_azimuth_rad(sun, yaw)))
    return float(np.mean(inc <= WITHIN_DEG)), float(np.mean(az <= WITHIN_DEG))


def baseline_from(ctx: PlanningContext, start_ns: int, final_min_wh: float) -> dict[str, Any]:
    """The baseline from the same start with the same models (shadows included)."""
    base = plan_baseline(ctx.scenario, ctx.dem, ctx.sun, start_ns=start_ns, lighting=ctx.lighting)
    model = EnergyModel.predicted(ctx.scenario)
    dt_s = float(np.median(np.diff(base.t_ns)) / 1e9)
    battery_w = (base.solar_w * model.environment.power_conversion_efficiency - base.load_w)[:-1]
    required = required_energy_wh(battery_w, dt_s, ctx.scenario.rover.battery, final_min_wh)
    initial = float(required[0])
    return {
        "battery_end_wh": round(float(base.energy_wh[-1]), 2),
        "battery_min_wh": round(float(base.energy_wh.min()), 2),
        "required_initial_wh": round(initial, 2) if np.isfinite(initial) else None,
        "distance_m": round(base.distance_m, 1),
    }


def plan_summary(
    ctx: PlanningContext, result: TempestResult, baseline: dict[str, Any]
) -> dict[str, Any]:
    plan = result.plan
    battery = ctx.scenario.rover.battery
    incidence, azimuth = pointing_fractions(ctx, plan)
    return {
        "scenario": ctx.scenario.name,
        "planner": plan.planner,
        "start_utc": iso_utc(plan.start_ns),
        "end_utc": iso_utc(plan.end_ns),
        "distance_m": round(plan.distance_m, 1),
        "duration_s": round((plan.end_ns - plan.start_ns) / 1e9, 1),
        "driving_s": round(float(np.count_nonzero(plan.speed_mps > 0)) * _dt_s(plan), 1),
        "battery_start_wh": round(float(plan.energy_wh[0]), 2),
        "battery_end_wh": round(float(plan.energy_wh[-1]), 2),
        "battery_min_wh": round(float(plan.energy_wh.min()), 2),
        "reserve_wh": battery.reserve_wh,
        "incidence_within_15deg_fraction": None if incidence is None else round(incidence, 4),
        "azimuth_within_15deg_fraction": None if azimuth is None else round(azimuth, 4),
        "planning_s": round(result.planning_s, 3),
        "states_expanded": int(result.states_expanded),
        "required_initial_wh": round(result.required_initial_wh, 2),
        "peak_required_wh": round(result.peak_required_wh, 2),
        "baseline": baseline,
    }


def _dt_s(plan: Plan) -> float:
    return float(np.median(np.diff(plan.t_ns)) / 1e9) if len(plan.t_ns) > 1 else 0.0


def run_plan(
    scenario_name: str | Scenario,
    out_dir: Path,
    window: tuple[int, int] | None = None,
    cache_dir: Path | None = None,
) -> dict[str, Any]:
    """Plan `scenario_name` (optionally over another start window, [open, close) in ns)
    and write plan.csv, plan.geojson, plan.npz (for `mission run --plan`), plan.png,
    pointing.png and summary.json."""
    from sunsync.plan_files import plan_waypoints, write_csv, write_geojson
    from sunsync.plan_npz import write_plan_npz
    from sunsync.plan_report import pointing_plan_figure, snapshots_figure
    from sunsync.report import png_bytes

    scenario = (
        scenario_name if isinstance(scenario_name, Scenario) else load_scenario(scenario_name)
    )
    if window is not None:
        mission = replace(
            scenario.mission,
            start_window_open_ns=window[0],
            start_window_s=(window[1] - window[0]) / 1e9,
        )
        scenario = replace(scenario, mission=mission)
    t0 = time.perf_counter()
    ctx = planning_context(scenario, cache_dir)
    context_s = time.perf_counter() - t0
    config = tempest_config(scenario)
    result = plan_tempest(ctx.scenario, ctx.dem, ctx.sun, ctx.lighting, config)
    final_min = config.final_min_wh
    battery = scenario.rover.battery
    baseline = baseline_from(
        ctx, result.plan.start_ns, battery.capacity_wh if final_min is None else final_min
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    elev = scenario.rover.geometry.panel_normal_elevation_rad
    waypoints = plan_waypoints(result.plan, ctx.sun, ctx.frame, elev)
    write_csv(waypoints, out_dir / "plan.csv")
    write_geojson(waypoints, out_dir / "plan.geojson", scenario.name)
    write_plan_npz(result.plan, scenario.name, out_dir / "plan.npz")
    write_bytes_atomic(
        out_dir / "plan.png",
        png_bytes(snapshots_figure(scenario, ctx.dem, result.plan, ctx.lighting)),
    )
    write_bytes_atomic(
        out_dir / "pointing.png", png_bytes(pointing_plan_figure(result.plan, ctx.sun))
    )
    summary = plan_summary(ctx, result, baseline)
    summary["lighting_and_terrain_s"] = round(context_s, 3)
    summary["files"] = {
        name: str(out_dir / name)
        for name in (
            "plan.csv",
            "plan.geojson",
            "plan.npz",
            "plan.png",
            "pointing.png",
            "summary.json",
        )
    }
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def read_goals_xy_m(path: Path) -> tuple[tuple[float, float], ...]:
    """Goals as `x_m,y_m` lines (map ENU metres; '#' comments; a header line is allowed)."""
    from sunsync.datasets.errors import ScenarioError

    goals = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the goals file: {exc.strerror}") from None
    for n, line in enumerate(lines, 1):
        text = line.split("#")[0].strip()
        if not text or (n == 1 and any(c.isalpha() for c in text)):
            continue
        try:
            x, y = (float(v) for v in text.replace(",", " ").split())
        except ValueError:
            raise ScenarioError(
                f"{path}: line {n}: '{line}' is not 'x_m,y_m' (map ENU metres)"
            ) from None
        goals.append((x, y))
    if not goals:
        raise ScenarioError(f"{path}: no goals; write one 'x_m,y_m' per line")
    return tuple(goals)


def scenario_from_dem(
    dem_path: Path, start_xy_m: tuple[float, float], goals_path: Path, base: str = "devon-2001"
) -> Scenario:
    """A scenario on your own GeoTIFF: the map origin at the DEM footprint's centre, your
    start and goals, and `base`'s rover, date, window and environments."""
    import rasterio
    from pyproj import Transformer

    from sunsync.datasets.errors import DemError
    from sunsync.datasets.scenarios import Provenance, Site, TerrainSource

    sc = load_scenario(base)
    try:
        with rasterio.open(dem_path) as src:
            if src.crs is None:
                raise DemError(f"{dem_path}: GeoTIFF has no CRS; assign one (gdal_edit.py -a_srs)")
            b = src.bounds
            lon, lat = Transformer.from_crs(src.crs, "EPSG:4326", always_xy=True).transform(
                (b.left + b.right) / 2, (b.bottom + b.top) / 2
            )
    except rasterio.errors.RasterioIOError as exc:
        raise DemError(f"{dem_path}: cannot read as a GeoTIFF: {exc}") from None
    site = Site(sc.site.body, float(lat), float(lon), sc.site.elevation_m)
    goals = read_goals_xy_m(goals_path)
    terrain = TerrainSource(kind="geotiff", cell_size_m=sc.terrain.cell_size_m, path=str(dem_path))
    note = Provenance("assumed", "given on the command line")
    provenance = dict(sc.provenance) | {
        "site.latitude_deg": note,
        "site.longitude_deg": note,
        "terrain.kind": note,
        "mission.start_xy_m": note,
        "mission.goals_xy_m": note,
    }
    return replace(
        sc,
        name=dem_path.stem,
        description=f"{dem_path.name} with {len(goals)} goals",
        source=str(dem_path),
        site=site,
        terrain=terrain,
        provenance=provenance,
        mission=replace(sc.mission, start_xy_m=start_xy_m, goals_xy_m=goals),
    )
