"""A plan as files: its waypoints as CSV and as GeoJSON (WGS84, for QGIS).

A waypoint is a stretch of the plan spent at one position: driving through a
cell (arrival = departure) or charging or waiting there (departure later).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.rover import panel_cos_incidence, sun_panel_azimuth_rad
from sunsync.datasets.sunlight.table import SunTable
from sunsync.outputs import iso_utc, write_text_atomic
from sunsync.planning.plan import Plan


@dataclass(frozen=True)
class Waypoint:
    index: int
    arrival_ns: int
    departure_ns: int
    x_m: float
    y_m: float
    latitude_deg: float
    longitude_deg: float
    speed_mps: float  # planned speed leaving it
    action: str  # "drive", "charge" or "wait"
    energy_wh: float  # predicted battery on arrival
    required_wh: float | None  # least battery with which the rest stays feasible
    heading_deg: float  # ENU yaw, counter-clockwise from east
    sun_panel_azimuth_deg: float  # Fig. 26's angle: + Sun forward, - aft
    sun_panel_incidence_deg: float  # 3-D angle between Sun and panel normal (flat ground)


def plan_waypoints(
    plan: Plan, sun: SunTable, frame: EnuFrame, elevation_rad: float
) -> list[Waypoint]:
    """Group the plan's samples into waypoints: consecutive samples at one position
    (a charge or a wait) become one waypoint with an arrival and a departure time."""
    xy = plan.xy_m
    moved = np.any(np.abs(np.diff(xy, axis=0)) > 1e-6, axis=1)
    starts = np.concatenate([[0], np.flatnonzero(moved) + 1])
    ends = np.concatenate([starts[1:] - 1, [len(xy) - 1]])
    s = sun.at(plan.t_ns[starts])
    yaw = plan.yaw_rad[ends]  # the heading held there (a charge's heading is its last sample's)
    az = np.degrees(sun_panel_azimuth_rad(s.sun_enu, yaw))
    cos = panel_cos_incidence(s.sun_enu, yaw, 0.0, 0.0, elevation_rad)
    inc = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    lat, lon, _ = frame.to_geodetic(np.column_stack([xy[starts], np.zeros(len(starts))]))
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    actions = plan.actions
    req = plan.required_wh
    return [
        Waypoint(
            index=k,
            arrival_ns=int(plan.t_ns[a]),
            departure_ns=int(plan.t_ns[min(e + 1, len(xy) - 1)]) if e > a else int(plan.t_ns[a]),
            x_m=float(xy[a, 0]),
            y_m=float(xy[a, 1]),
            latitude_deg=float(lat[k]),
            longitude_deg=float(lon[k]),
            speed_mps=float(plan.speed_mps[e]),
            action=str(actions[a]),
            energy_wh=float(plan.energy_wh[a]),
            required_wh=None if req is None else float(req[a]),
            heading_deg=float(np.degrees(yaw[k])),
            sun_panel_azimuth_deg=float(az[k]),
            sun_panel_incidence_deg=float(inc[k]),
        )
        for k, (a, e) in enumerate(zip(starts, ends, strict=True))
    ]


CSV_COLUMNS = (
    "index",
    "arrival_utc",
    "departure_utc",
    "arrival_ns",
    "departure_ns",
    "x_m",
    "y_m",
    "latitude_deg",
    "longitude_deg",
    "speed_mps",
    "action",
    "energy_wh",
    "required_wh",
    "heading_deg",
    "sun_panel_azimuth_deg",
    "sun_panel_incidence_deg",
)


def write_csv(waypoints: list[Waypoint], path: Path) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(CSV_COLUMNS)
    for p in waypoints:
        w.writerow(
            [
                p.index,
                iso_utc(p.arrival_ns),
                iso_utc(p.departure_ns),
                p.arrival_ns,
                p.departure_ns,
                f"{p.x_m:.3f}",
                f"{p.y_m:.3f}",
                f"{p.latitude_deg:.8f}",
                f"{p.longitude_deg:.8f}",
                f"{p.speed_mps:.3f}",
                p.action,
                f"{p.energy_wh:.3f}",
                "" if p.required_wh is None else f"{p.required_wh:.3f}",
                f"{p.heading_deg:.2f}",
                f"{p.sun_panel_azimuth_deg:.2f}",
                f"{p.sun_panel_incidence_deg:.2f}",
            ]
        )
    write_text_atomic(path, buf.getvalue())


def write_geojson(waypoints: list[Waypoint], path: Path, name: str) -> None:
    """RFC 7946: WGS84 longitude, latitude. The route as a LineString, each waypoint a Point."""
    line = [[p.longitude_deg, p.latitude_deg] for p in waypoints]
    features = [
        {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": line},
            "properties": {
                "name": f"{name} route",
                "start_utc": iso_utc(waypoints[0].arrival_ns),
                "end_utc": iso_utc(waypoints[-1].departure_ns),
            },
        }
    ]
    for p in waypoints:
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [p.longitude_deg, p.latitude_deg]},
                "properties": {
                    "index": p.index,
                    "arrival_utc": iso_utc(p.arrival_ns),
                    "departure_utc": iso_utc(p.departure_ns),
                    "action": p.action,
                    "speed_mps": p.speed_mps,
                    "energy_wh": round(p.energy_wh, 3),
                    "required_wh": None if p.required_wh is None else round(p.required_wh, 3),
                    "sun_panel_azimuth_deg": round(p.sun_panel_azimuth_deg, 2),
                },
            }
        )
    write_text_atomic(
        path,
        json.dumps({"type": "FeatureCollection", "name": name, "features": features}, indent=1)
        + "\n",
    )
