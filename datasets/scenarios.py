"""Named missions: site, terrain, goals, start window, rover, and the predicted
and true environments.

A scenario is a TOML file (the embedded ones are in `scenario_files/`). Every
parameter is a table `{value = ..., status = "sourced", ref = "..."}` or
`{value = ..., status = "assumed", reason = "..."}`, so that each number says
where it came from. Unknown keys are errors: a typo never silently falls back
to a default.
"""

from __future__ import annotations

import datetime as dt
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import ScenarioError, ScenarioNotFound
from sunsync.datasets.rover import (
    BatteryParams,
    DriveTrain,
    LocomotionParams,
    PanelParams,
    RoverGeometry,
    RoverParams,
)
from sunsync.datasets.sunlight import Site


@dataclass(frozen=True)
class Provenance:
    status: str  # "sourced" or "assumed"
    note: str  # the paper's section, or the reason for the assumption


@dataclass(frozen=True)
class Environment:
    """What the world is like (true) or is believed to be like (predicted)."""

    flux_scale: float  # multiplies the clear-sky flux model
    rolling_resistance: float  # of the terrain, for locomotion power
    power_conversion_efficiency: float  # MPPT and bus, panel to battery


@dataclass(frozen=True)
class TerrainSource:
    kind: str  # "synthetic" | "jacksboro" | "geotiff"
    cell_size_m: float
    size_m: float | None = None  # synthetic extent, or a crop of a loaded DEM
    crop_centre_xy_m: tuple[float, float] = (0.0, 0.0)  # centre of that crop, in map
    path: str | None = None  # geotiff
    synthetic: dict[str, float] | None = None  # SyntheticTerrainSpec fields


@dataclass(frozen=True)
class SensorParams:
    gnss_rate_hz: float
    gnss_sigma_m: float
    odometry_rate_hz: float
    wheel_slip_sigma: float
    axle_angle_sigma_rad: float
    tilt_rate_hz: float
    tilt_sigma_rad: float


@dataclass(frozen=True)
class Mission:
    start_xy_m: tuple[float, float]
    goals_xy_m: tuple[tuple[float, float], ...]
    start_window_open_ns: int
    start_window_s: float
    max_slope_rad: float
    final_battery_min_wh: float | None = None  # None: come home full (the capacity)
    # TEMPEST plans to keep the battery this far above the reserve, for the true world's
    # departures from the predicted one; a replan that cannot keep it plans to the reserve
    planning_margin_wh: float = 0.0
    # operator constraints on TEMPEST (section 2.10.1)
    min_sun_elevation_deg: float | None = None  # drive only with the Sun at least this high
    avoid_shadow: bool = False  # never enter a shadowed cell
    exclusion_polygons_xy_m: tuple[tuple[tuple[float, float], ...], ...] = ()  # map polygons


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    source: str  # file it was read from
    seed: int
    site: Site
    terrain: TerrainSource
    mission: Mission
    rover: RoverParams
    predicted: Environment
    true: Environment
    sensors: SensorParams
    provenance: dict[str, Provenance]  # "section.key" -> where it came from


_SECTIONS = ("scenario", "site", "terrain", "mission", "rover", "predicted", "true", "sensors")
SYNTHETIC_KEYS = (
    "relief_m",
    "regional_slope_deg",
    "n_gullies",
    "gully_depth_m",
    "gully_width_m",
    "promontory_x_m",
    "promontory_y_m",
    "promontory_height_m",
    "promontory_radius_m",
    "boulder_density_per_km2",
)


class _Reader:
    """Pulls typed parameters out of the parsed TOML, recording provenance and
    naming the file and field in every error."""

    def __init__(self, doc: dict[str, Any], source: str) -> None:
        self.doc = doc
        self.source = source
        self.provenance: dict[str, Provenance] = {}
        self.used: set[str] = set()

    def fail(self, field: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: field '{field}': {problem}")

    def section(self, name: str) -> dict[str, Any]:
        sec = self.doc.get(name)
        if not isinstance(sec, dict):
            raise self.fail(
                name, f"missing section [{name}]; every scenario needs {list(_SECTIONS)}"
            )
        return sec

    def has(self, section: str, key: str) -> bool:
        return key in self.section(section)

    def param(self, section: str, key: str, kind: Callable[[Any], Any]) -> Any:
        field = f"{section}.{key}"
        entry = self.section(section).get(key)
        if entry is None:
            raise self.fail(field, "missing; add {value = ..., status = ..., ref|reason = ...}")
        if not isinstance(entry, dict) or "value" not in entry:
            raise self.fail(field, f"must be a table with 'value' and 'status', got {entry!r}")
        status = entry.get("status")
        note_key = {"sourced": "ref", "assumed": "reason"}.get(str(status))
        if note_key is None:
            raise self.fail(field, f"status must be 'sourced' or 'assumed', got {status!r}")
        note = entry.get(note_key)
        if not isinstance(note, str) or not note.strip():
            raise self.fail(field, f"status '{status}' needs a non-empty '{note_key}'")
        extra = set(entry) - {"value", "status", note_key}
        if extra:
            raise self.fail(field, f"unknown keys {sorted(extra)}")
        try:
            value = kind(entry["value"])
        except (TypeError, ValueError) as exc:
            raise self.fail(field, f"bad value {entry['value']!r}: {exc}") from None
        self.provenance[field] = Provenance(str(status), note)
        self.used.add(field)
        return value

    def check_unknown(self) -> None:
        for name, sec in self.doc.items():
            if name not in _SECTIONS:
                raise self.fail(name, f"unknown section; expected one of {list(_SECTIONS)}")
            if name == "scenario":
                continue
            for key in sec:
                if f"{name}.{key}" not in self.used:
                    raise self.fail(f"{name}.{key}", "unknown parameter (a typo?)")


def _positive(x: Any) -> float:
    v = float(x)
    if not v > 0:
        raise ValueError("must be positive")
    return v


def _fraction(x: Any) -> float:
    v = float(x)
    if not 0 < v <= 1:
        raise ValueError("must be in (0, 1]")
    return v


def _xy(x: Any) -> tuple[float, float]:
    if not (isinstance(x, list) and len(x) == 2):
        raise ValueError("must be [x_m, y_m]")
    return (float(x[0]), float(x[1]))


def _xy_list(x: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(x, list) or len(x) < 1:
        raise ValueError("must be a non-empty list of [x_m, y_m]")
    return tuple(_xy(p) for p in x)


def _bool(x: Any) -> bool:
    if not isinstance(x, bool):
        raise ValueError("must be true or false")
    return x


def _polygons(x: Any) -> tuple[tuple[tuple[float, float], ...], ...]:
    if not isinstance(x, list):
        raise ValueError("must be a list of polygons, each a list of [x_m, y_m] (3 or more)")
    polys = tuple(_xy_list(p) for p in x)
    if any(len(p) < 3 for p in polys):
        raise ValueError("each polygon needs at least 3 vertices")
    return polys


def _utc_ns(x: Any) -> int:
    t = dt.datetime.fromisoformat(str(x).replace("Z", "+00:00"))
    if t.tzinfo is None:
        raise ValueError("must be ISO 8601 with a UTC offset, e.g. 2001-07-19T00:00:00Z")
    return round(t.timestamp()) * 1_000_000_000


def _body(x: Any) -> Body:
    try:
        return Body(str(x))
    except ValueError:
        raise ValueError(f"unknown body; one of {[b.value for b in Body]}") from None


def _terrain_kind(x: Any) -> str:
    if x not in ("synthetic", "jacksboro", "geotiff"):
        raise ValueError("one of 'synthetic', 'jacksboro', 'geotiff'")
    return str(x)


def _parse(doc: dict[str, Any], source: str) -> Scenario:
    r = _Reader(doc, source)
    meta = r.section("scenario")
    for key in ("name", "description"):
        if not isinstance(meta.get(key), str):
            raise r.fail(f"scenario.{key}", "missing or not a string")
    if not isinstance(meta.get("seed"), int):
        raise r.fail("scenario.seed", "missing or not an integer")

    site = Site(
        body=r.param("site", "body", _body),
        latitude_deg=r.param("site", "latitude_deg", float),
        longitude_deg=r.param("site", "longitude_deg", float),
        elevation_m=r.param("site", "elevation_m", float),
    )

    kind = r.param("terrain", "kind", _terrain_kind)
    synthetic = None
    if kind == "synthetic":
        synthetic = {k: r.param("terrain", k, float) for k in SYNTHETIC_KEYS}
    path = r.param("terrain", "path", str) if kind == "geotiff" else None
    if path is not None and not Path(path).is_absolute():
        path = str(Path(source).parent / path)  # relative to the scenario file
    terrain = TerrainSource(
        kind=kind,
        cell_size_m=r.param("terrain", "cell_size_m", _positive),
        size_m=r.param("terrain", "size_m", _positive) if r.has("terrain", "size_m") else None,
        crop_centre_xy_m=(
            r.param("terrain", "crop_centre_xy_m", _xy)
            if r.has("terrain", "crop_centre_xy_m")
            else (0.0, 0.0)
        ),
        path=path,
        synthetic=synthetic,
    )

    mission = Mission(
        start_xy_m=r.param("mission", "start_xy_m", _xy),
        goals_xy_m=r.param("mission", "goals_xy_m", _xy_list),
        start_window_open_ns=r.param("mission", "start_window_open_utc", _utc_ns),
        start_window_s=r.param("mission", "start_window_s", _positive),
        max_slope_rad=float(np.radians(r.param("mission", "max_slope_deg", _positive))),
        final_battery_min_wh=(
            r.param("mission", "final_battery_min_wh", _positive)
            if r.has("mission", "final_battery_min_wh")
            else None
        ),
        planning_margin_wh=(
            r.param("mission", "planning_margin_wh", _positive)
            if r.has("mission", "planning_margin_wh")
            else 0.0
        ),
        min_sun_elevation_deg=(
            r.param("mission", "min_sun_elevation_deg", float)
            if r.has("mission", "min_sun_elevation_deg")
            else None
        ),
        avoid_shadow=(
            r.param("mission", "avoid_shadow", _bool) if r.has("mission", "avoid_shadow") else False
        ),
        exclusion_polygons_xy_m=(
            r.param("mission", "exclusion_polygons_xy_m", _polygons)
            if r.has("mission", "exclusion_polygons_xy_m")
            else ()
        ),
    )

    def rv(key: str, kind: Callable[[Any], Any] = _positive) -> Any:
        return r.param("rover", key, kind)

    rover = RoverParams(
        mass_kg=rv("mass_kg"),
        geometry=RoverGeometry(
            axle_separation_m=rv("axle_separation_m"),
            track_width_m=rv("track_width_m"),
            wheel_radius_m=rv("wheel_radius_m"),
            max_axle_angle_rad=float(np.radians(rv("max_axle_angle_deg"))),
            panel_normal_elevation_rad=float(np.radians(rv("panel_normal_elevation_deg", float))),
        ),
        drive=DriveTrain(
            encoder_counts_per_motor_rev=rv("encoder_counts_per_motor_rev", int),
            quadrature_factor=rv("quadrature_factor", int),
            gear_ratio=rv("gear_ratio"),
            chain_ratio=rv("chain_ratio"),
        ),
        panel=PanelParams(
            area_m2=rv("panel_area_m2"), efficiency=rv("panel_efficiency", _fraction)
        ),
        locomotion=LocomotionParams(
            cross_slope_coefficient=rv("cross_slope_coefficient", float),
            drive_efficiency=rv("drive_efficiency", _fraction),
            idle_drive_w=rv("idle_drive_w", float),
        ),
        battery=BatteryParams(
            capacity_wh=rv("battery_capacity_wh"),
            charge_efficiency=rv("battery_charge_efficiency", _fraction),
            discharge_efficiency=rv("battery_discharge_efficiency", _fraction),
            reserve_wh=rv("battery_reserve_wh", float),
        ),
        continuous_load_w=rv("continuous_load_w"),
        nominal_speed_mps=rv("nominal_speed_mps"),
        max_speed_mps=rv("max_speed_mps"),
    )
    if not 0 <= rover.battery.reserve_wh < rover.battery.capacity_wh:
        raise r.fail("rover.battery_reserve_wh", "must be at least 0 and below battery_capacity_wh")

    def env(section: str) -> Environment:
        return Environment(
            flux_scale=r.param(section, "flux_scale", _positive),
            rolling_resistance=r.param(section, "rolling_resistance", _positive),
            power_conversion_efficiency=r.param(section, "power_conversion_efficiency", _fraction),
        )

    sensors = SensorParams(
        gnss_rate_hz=r.param("sensors", "gnss_rate_hz", _positive),
        gnss_sigma_m=r.param("sensors", "gnss_sigma_m", _positive),
        odometry_rate_hz=r.param("sensors", "odometry_rate_hz", _positive),
        wheel_slip_sigma=r.param("sensors", "wheel_slip_sigma", float),
        axle_angle_sigma_rad=float(np.radians(r.param("sensors", "axle_angle_sigma_deg", float))),
        tilt_rate_hz=r.param("sensors", "tilt_rate_hz", _positive),
        tilt_sigma_rad=float(np.radians(r.param("sensors", "tilt_sigma_deg", _positive))),
    )
    predicted, true = env("predicted"), env("true")
    r.check_unknown()
    return Scenario(
        name=meta["name"],
        description=meta["description"],
        source=source,
        seed=meta["seed"],
        site=site,
        terrain=terrain,
        mission=mission,
        rover=rover,
        predicted=predicted,
        true=true,
        sensors=sensors,
        provenance=r.provenance,
    )


def _embedded() -> dict[str, Path]:
    folder = resources.files("sunsync.datasets.scenario_files")
    # resolve(): name the real file, not the editable install's link to it
    return {
        Path(str(f)).stem: Path(str(f)).resolve()
        for f in folder.iterdir()
        if str(f).endswith(".toml")
    }


def scenario_names() -> list[str]:
    """Names of the embedded scenarios, sorted."""
    return sorted(_embedded())


def load_scenario(name_or_path: str | Path) -> Scenario:
    """An embedded scenario by name, or a TOML file by path."""
    path = _embedded().get(str(name_or_path))
    if path is None:
        path = Path(name_or_path)
        if not path.is_file():
            raise ScenarioNotFound(
                f"no scenario '{name_or_path}': not an embedded name "
                f"({', '.join(scenario_names())}) nor a TOML file; see `sunsync scenario list`"
            )
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    return _parse(doc, str(path))


@dataclass(frozen=True)
class ScenarioTerrain:
    dem: Any  # sunsync.datasets.terrain.Dem
    boulders_xyd_m: np.ndarray  # (N, 3) x, y, diameter; empty for real DEMs


def load_terrain(scenario: Scenario) -> ScenarioTerrain:
    """The scenario's DEM on its `map` grid. Synthetic terrain is seeded from the
    scenario's own seed: the terrain is part of the scenario, not of a run."""
    from sunsync.datasets import terrain  # deferred: rasterio and pyproj are slow to import

    src, site = scenario.terrain, scenario.site
    if src.kind == "synthetic":
        assert src.synthetic is not None and src.size_m is not None
        p = src.synthetic
        spec = terrain.SyntheticTerrainSpec(
            size_m=src.size_m,
            cell_size_m=src.cell_size_m,
            relief_m=p["relief_m"],
            regional_slope_deg=p["regional_slope_deg"],
            n_gullies=int(p["n_gullies"]),
            gully_depth_m=p["gully_depth_m"],
            gully_width_m=p["gully_width_m"],
            promontory_xy_m=(p["promontory_x_m"], p["promontory_y_m"]),
            promontory_height_m=p["promontory_height_m"],
            promontory_radius_m=p["promontory_radius_m"],
            boulder_density_per_km2=p["boulder_density_per_km2"],
        )
        synth = terrain.synthetic_polar_terrain(
            spec,
            np.random.default_rng(scenario.seed),
            site.body,
            site.latitude_deg,
            site.longitude_deg,
        )
        return ScenarioTerrain(synth.dem, synth.boulders_xyd_m)
    if src.kind == "jacksboro":
        dem = terrain.load_jacksboro(
            site.body, site.latitude_deg, site.longitude_deg, src.cell_size_m
        )
    else:
        assert src.path is not None
        dem = terrain.load_geotiff(
            src.path, site.body, site.latitude_deg, site.longitude_deg, src.cell_size_m
        )
    if src.size_m is not None:
        dem = terrain.crop(dem, src.size_m, src.crop_centre_xy_m)
    return ScenarioTerrain(dem, np.zeros((0, 3)))
