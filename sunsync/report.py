"""The mission report: PNG figures and one self-contained `report.html` that
embeds them, written atomically."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.rover import sun_panel_azimuth_rad
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.terrain import Dem, hillshade
from sunsync.localization.fusion import FusedTrajectory
from sunsync.outputs import write_bytes_atomic
from sunsync.planning.plan import Plan
from sunsync.sim.kinematic import TruthLog


def _hours(t_ns: np.ndarray, t0_ns: int) -> np.ndarray:
    return (np.asarray(t_ns) - t0_ns) / 3.6e12


def route_figure(
    scenario: Scenario, dem: Dem, plan: Plan, truth: TruthLog, fused: FusedTrajectory
) -> Figure:
    fig, ax = plt.subplots(figsize=(8, 7.5), dpi=110)
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    shade = hillshade(dem.elevation_m, dem.cell_size_m)
    ax.imshow(np.nan_to_num(shade), origin="lower", extent=(xmin, xmax, ymin, ymax), cmap="gray")
    xyz = np.concatenate(truth.xyz_m)
    ax.plot(plan.xy_m[:, 0], plan.xy_m[:, 1], color="tab:orange", lw=2.5, label="plan")
    ax.plot(xyz[:, 0], xyz[:, 1], color="black", lw=0.8, label="driven (truth)")
    ax.plot(
        fused.position_m[:, 0],
        fused.position_m[:, 1],
        color="tab:cyan",
        lw=0.8,
        ls="--",
        label="fused (GTSAM)",
    )
    goals = np.array(scenario.mission.goals_xy_m)
    ax.scatter(
        goals[:, 0], goals[:, 1], s=28, color="black", edgecolor="white", zorder=5, label="goals"
    )
    sx, sy = scenario.mission.start_xy_m
    ax.scatter(
        [sx], [sy], s=90, marker="*", color="gold", edgecolor="black", zorder=6, label="start"
    )
    pad = 300.0
    allx = np.concatenate([plan.xy_m[:, 0], goals[:, 0]])
    ally = np.concatenate([plan.xy_m[:, 1], goals[:, 1]])
    ax.set_xlim(max(xmin, allx.min() - pad), min(xmax, allx.max() + pad))
    ax.set_ylim(max(ymin, ally.min() - pad), min(ymax, ally.max() + pad))
    ax.set_xlabel("east (m, map)")
    ax.set_ylabel("north (m, map)")
    ax.set_title(f"{scenario.name}: route over hillshade")
    ax.legend(loc="upper right", fontsize=8)
    return fig


def battery_figure(scenario: Scenario, plan: Plan, truth: TruthLog) -> Figure:
    fig, ax = plt.subplots(figsize=(9, 4), dpi=110)
    t0 = plan.start_ns
    ax.plot(
        _hours(plan.t_ns, t0), plan.energy_wh, label="planned (predicted model)", color="tab:orange"
    )
    ax.plot(
        _hours(truth.array("t_ns"), t0),
        truth.array("energy_wh"),
        label="actual (true world)",
        color="tab:blue",
    )
    battery = scenario.rover.battery
    ax.axhline(battery.reserve_wh, color="tab:red", ls=":", label="reserve")
    ax.axhline(battery.capacity_wh, color="gray", ls=":", lw=0.8)
    ax.set_ylim(0, battery.capacity_wh * 1.05)
    ax.set_xlabel("hours since mission start")
    ax.set_ylabel("battery energy (Wh)")
    ax.set_title("Battery energy")
    ax.legend(fontsize=8)
    return fig


POINTING_BINS_DEG = [float(b) for b in range(-180, 181, 10)]


def pointing_histogram(ax: plt.Axes, angles_deg: np.ndarray, title: str, color: str) -> None:
    """Fig. 26: share of driving time per 10-degree bin of the Sun-to-panel angle."""
    weights = np.full(angles_deg.shape, 100.0 / max(angles_deg.size, 1))
    ax.hist(angles_deg, bins=POINTING_BINS_DEG, weights=weights, color=color)
    ax.set_title(title)
    ax.set_xlabel("Sun to panel angle (deg; + Sun forward, - aft)")
    ax.set_ylabel("% of traverse")


def pointing_figure(plan: Plan, truth: TruthLog) -> Figure:
    """Fig. 26: Sun-to-panel pointing angle over driving time, planned and executed."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), dpi=110, sharey=True)
    driving = truth.array("speed_mps") > 0
    executed = np.degrees(
        sun_panel_azimuth_rad(np.concatenate(truth.sun_enu), truth.array("yaw_rad"))
    )
    planned = np.degrees(plan_pointing_rad(plan, truth))
    pointing_histogram(axes[0], planned, "planned (driving time)", "tab:orange")
    pointing_histogram(axes[1], executed[driving], "executed (driving time)", "tab:blue")
    return fig


def plan_pointing_rad(plan: Plan, truth: TruthLog) -> np.ndarray:
    """The planned pointing angle at the plan's driving samples, with the Sun taken from
    the world's log (same ephemeris) at the nearest second."""
    t_log = truth.array("t_ns")
    sun = np.concatenate(truth.sun_enu)
    moving = plan.speed_mps > 0
    idx = np.clip(np.searchsorted(t_log, plan.t_ns[moving]), 0, len(t_log) - 1)
    return sun_panel_azimuth_rad(sun[idx], plan.yaw_rad[moving])


def png_bytes(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def write_report(
    out_dir: Path,
    scenario: Scenario,
    dem: Dem,
    plan: Plan,
    truth: TruthLog,
    fused: FusedTrajectory,
    ate_m: float,
    lighting: LightingMaps | None = None,
) -> Path:
    """Write figures/*.png and report.html (figures embedded) into out_dir."""
    figures: dict[str, tuple[str, Figure]] = {}
    if lighting is not None:
        from sunsync.plan_report import snapshots_figure

        figures["plan"] = (
            "The plan over the lighting maps (Fig. 17): route so far, remaining goals, "
            "Sun direction and panel normal",
            snapshots_figure(scenario, dem, plan, lighting),
        )
    figures |= {
        "route": (
            "Route over hillshade: plan, driven path and fused estimate",
            route_figure(scenario, dem, plan, truth, fused),
        ),
        "battery": ("Battery energy, planned and actual", battery_figure(scenario, plan, truth)),
        "pointing": ("Sun-to-panel pointing (Fig. 26)", pointing_figure(plan, truth)),
    }
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    sections = []
    for name, (caption, fig) in figures.items():
        png = png_bytes(fig)
        write_bytes_atomic(fig_dir / f"{name}.png", png)
        b64 = base64.b64encode(png).decode("ascii")
        sections.append(
            f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
    energy = truth.array("energy_wh")
    xyz = np.concatenate(truth.xyz_m)
    dist = float(np.sum(np.hypot(*np.diff(xyz[:, :2], axis=0).T)))
    rows = [
        ("Scenario", scenario.name),
        ("Planner", plan.planner),
        ("Distance driven", f"{dist / 1000:.2f} km (plan {plan.distance_m / 1000:.2f} km)"),
        ("Mission time", f"{(int(truth.array('t_ns')[-1]) - plan.start_ns) / 3.6e12:.2f} h"),
        (
            "Battery start / end / min",
            f"{scenario.rover.battery.capacity_wh:.0f} / {energy[-1]:.0f} / "
            f"{energy.min():.0f} Wh (reserve {scenario.rover.battery.reserve_wh:.0f})",
        ),
        (
            "Mean solar input / load",
            f"{truth.array('solar_w').mean():.0f} W / {truth.array('load_w').mean():.0f} W"
            " (paper, section 3.2: 144 W / 113 W)",
        ),
        ("Localization ATE (unaligned, map)", f"{ate_m:.3f} m over {len(fused.t_ns)} keyframes"),
    ]
    table = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    title = f"sunsync mission report: {html.escape(scenario.name)}"
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}
table{{border-collapse:collapse}}
th,td{{text-align:left;padding:4px 12px;border-bottom:1px solid #ddd}}
img{{max-width:100%}}figure{{margin:2em 0}}</style></head>
<body><h1>Mission report: {html.escape(scenario.name)}</h1>
<p>{html.escape(scenario.description)}</p>
<table>{table}</table>
{"".join(sections)}
</body></html>
"""
    report = out_dir / "report.html"
    write_bytes_atomic(report, page.encode("utf-8"))
    return report
