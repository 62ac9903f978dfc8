"""Pictures of a plan: Fig. 17's snapshots over the dynamic lighting maps and
Fig. 26(a)'s pointing histogram."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.rover import panel_normal_body, rotation_map_base, sun_panel_azimuth_rad
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem
from sunsync.outputs import iso_utc
from sunsync.planning.plan import Plan
from sunsync.report import pointing_histogram
from sunsync.report_snapshots import SNAPSHOTS, draw_rover, view_box


def snapshots_figure(scenario: Scenario, dem: Dem, plan: Plan, lighting: LightingMaps) -> Figure:
    """Fig. 17: the plan at six times over the lighting maps (lighter is higher-angle
    incidence, black is shadow), with the route so far (white), the remaining goals
    (black dots), the rover, the Sun direction (circle end) and the panel normal."""
    fig, axes = plt.subplots(3, 2, figsize=(9, 12.5), dpi=100)
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    goals = np.array(scenario.mission.goals_xy_m)
    box = view_box(dem.extent_xy_m, np.vstack([plan.xy_m, goals]))
    arrow_m = 0.12 * (box[1] - box[0])
    normal_body = panel_normal_body(scenario.rover.geometry.panel_normal_elevation_rad)
    samples = np.linspace(0, len(plan.t_ns) - 1, SNAPSHOTS).round().astype(int)
    for ax, i in zip(axes.ravel(), samples, strict=True):
        k = int(np.argmin(np.abs(lighting.t_ns - plan.t_ns[i])))
        ax.imshow(
            lighting.cos_incidence(k),
            origin="lower",
            extent=(xmin, xmax, ymin, ymax),
            cmap="gray",
            vmin=0.0,
            vmax=1.0,
        )
        ax.plot(plan.xy_m[: i + 1, 0], plan.xy_m[: i + 1, 1], color="white", lw=1.6)
        remaining = goals[int(np.searchsorted(plan.goal_sample, i, side="right")) :]
        ax.scatter(remaining[:, 0], remaining[:, 1], s=16, color="black", edgecolor="white", lw=0.5)
        normal = rotation_map_base(plan.yaw_rad[i], 0.0, 0.0) @ normal_body
        normal_h = normal[:2] / np.hypot(*normal[:2])
        draw_rover(ax, plan.xy_m[i], lighting.sun_enu[k], normal_h, arrow_m)
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
        ax.set_title(
            f"{iso_utc(int(plan.t_ns[i]))[:16]}Z  battery {plan.energy_wh[i]:.0f} Wh", fontsize=9
        )
        ax.tick_params(labelsize=7)
    fig.suptitle(f"{scenario.name}: plan over the lighting maps (Sun: gold, panel normal: black)")
    fig.tight_layout()
    return fig


def planned_pointing_deg(plan: Plan, sun: SunTable) -> np.ndarray:
    """Fig. 26(a)'s angle at the plan's driving samples."""
    moving = plan.speed_mps > 0
    return np.degrees(
        sun_panel_azimuth_rad(sun.at(plan.t_ns[moving]).sun_enu, plan.yaw_rad[moving])
    )


def pointing_plan_figure(plan: Plan, sun: SunTable) -> Figure:
    fig, ax = plt.subplots(figsize=(6, 3.8), dpi=110)
    pointing_histogram(ax, planned_pointing_deg(plan, sun), "planned (driving time)", "tab:orange")
    return fig
