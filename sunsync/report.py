"""The mission report (issue 8): PNG figures and one self-contained `report.html`
that embeds them, written atomically, from `MissionData` (either fidelity).

Figures: Fig. 17 as executed, the route, battery planned and actual, Fig. 26's
pointing histograms, power, autonomy, faults and replans, Fig. 25's heading error,
distance and localization error (`sunsync.report_snapshots`, `sunsync.report_panels`).
"""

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

from sunsync.datasets.terrain import hillshade
from sunsync.mission_data import MissionData
from sunsync.mission_metrics import (
    ANGLE_BINS_DEG,
    WITHIN_DEG,
    Weighted,
    executed_pointing_deg,
    plan_periods,
    planned_pointing_deg,
)
from sunsync.outputs import write_bytes_atomic
from sunsync.report_panels import (
    autonomy_figure,
    heading_figure,
    hours,
    power_figure,
    progress_figure,
    timeline_figure,
)
from sunsync.report_snapshots import executed_snapshots_figure


def route_figure(data: MissionData) -> Figure:
    """The route over hillshade: plan (and replans), true path, fused estimate, goals."""
    scenario, dem, plan = data.scenario, data.dem, data.plan
    fig, ax = plt.subplots(figsize=(8, 7.5), dpi=100)
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    shade = hillshade(dem.elevation_m, dem.cell_size_m)
    ax.imshow(np.nan_to_num(shade), origin="lower", extent=(xmin, xmax, ymin, ymax), cmap="gray")
    xyz = np.concatenate(data.truth.xyz_m)
    ax.plot(plan.xy_m[:, 0], plan.xy_m[:, 1], color="tab:orange", lw=2.5, label="plan")
    for k, (_, p) in enumerate(data.plans[1:]):
        label = "replans" if k == 0 else None
        ax.plot(p.xy_m[:, 0], p.xy_m[:, 1], color="tab:pink", lw=1.5, ls="--", label=label)
    ax.plot(xyz[:, 0], xyz[:, 1], color="black", lw=0.8, label="driven (truth)")
    fused = data.fused.position_m
    ax.plot(fused[:, 0], fused[:, 1], color="tab:cyan", lw=0.8, ls="--", label="fused (GTSAM)")
    goals = np.array(scenario.mission.goals_xy_m)
    ax.scatter(
        goals[:, 0], goals[:, 1], s=28, color="black", edgecolor="white", zorder=5, label="goals"
    )
    sx, sy = scenario.mission.start_xy_m
    ax.scatter(
        [sx], [sy], s=90, marker="*", color="gold", edgecolor="black", zorder=6, label="start"
    )
    pad = 300.0
    allx = np.concatenate([plan.xy_m[:, 0], goals[:, 0], xyz[:, 0]])
    ally = np.concatenate([plan.xy_m[:, 1], goals[:, 1], xyz[:, 1]])
    ax.set_xlim(max(xmin, allx.min() - pad), min(xmax, allx.max() + pad))
    ax.set_ylim(max(ymin, ally.min() - pad), min(ymax, ally.max() + pad))
    ax.set_xlabel("east (m, map)")
    ax.set_ylabel("north (m, map)")
    ax.set_title(f"{scenario.name}: route over hillshade")
    ax.legend(loc="upper right", fontsize=8)
    return fig


def battery_figure(data: MissionData) -> Figure:
    """Battery energy against time on one axis: each plan's prediction over the time it
    was followed (after a replan: dashed, from the battery then) and the true energy."""
    fig, ax = plt.subplots(figsize=(10, 4), dpi=100)
    t0 = data.start_ns
    for k, (plan, a, b) in enumerate(plan_periods(data)):
        sel = (plan.t_ns >= a) & (plan.t_ns < b)
        ax.plot(
            hours(plan.t_ns[sel], t0),
            plan.energy_wh[sel],
            color="tab:orange",
            ls="-" if k == 0 else "--",
            label="planned (predicted model)" if k == 0 else ("replanned" if k == 1 else None),
        )
        if k > 0:
            ax.axvline((a - t0) / 3.6e12, color="tab:pink", lw=0.8, ls=":")
    truth = data.truth
    ax.plot(
        hours(truth.array("t_ns").astype(np.int64), t0),
        truth.array("energy_wh"),
        label="actual (true world)",
        color="tab:blue",
    )
    battery = data.scenario.rover.battery
    ax.axhline(battery.reserve_wh, color="tab:red", ls=":", label="reserve")
    ax.axhline(battery.capacity_wh, color="gray", ls=":", lw=0.8)
    ax.set_ylim(0, battery.capacity_wh * 1.05)
    ax.set_xlabel("hours since mission start")
    ax.set_ylabel("battery energy (Wh)")
    ax.set_title("Battery energy, planned and actual")
    ax.legend(fontsize=8)
    return fig


POINTING_BINS_DEG = [float(b) for b in ANGLE_BINS_DEG]


def pointing_histogram(
    ax: plt.Axes,
    angles_deg: np.ndarray,
    title: str,
    color: str,
    weights_s: np.ndarray | None = None,
    fontsize: float | None = None,
) -> None:
    """Fig. 26: share of driving time per 10-degree bin of the signed Sun-to-panel angle
    (section 3.5: zero is optimal, negative Sun aft, positive Sun forward); without
    `weights_s` each angle counts alike."""
    w = np.ones(angles_deg.shape) if weights_s is None else np.asarray(weights_s)
    weights = 100.0 * w / max(float(w.sum()), 1e-12)
    ax.hist(angles_deg, bins=POINTING_BINS_DEG, weights=weights, color=color)
    ax.set_title(title, fontsize=fontsize)
    ax.set_xlabel("Sun to panel angle (deg; + Sun forward, - aft)")
    ax.set_ylabel("% of traverse")


def pointing_figure(data: MissionData) -> Figure:
    """Fig. 26: the signed Sun-to-panel angle between the horizontal projections of the
    Sun vector and the panel normal, over driving time: (a) planned, (b) executed."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), dpi=100, sharey=True)
    for ax, (name, w, color) in zip(
        axes,
        (
            ("(a) planned", planned_pointing_deg(data), "tab:orange"),
            ("(b) executed", executed_pointing_deg(data.truth), "tab:blue"),
        ),
        strict=True,
    ):
        within = w.fraction(np.abs(w.value) <= WITHIN_DEG)
        pointing_histogram(
            ax,
            w.value,
            f"{name}: {100 * (within or 0.0):.0f} % within 15 deg, mean {_mean(w):+.0f} deg",
            color,
            w.weight_s,
            fontsize=10,
        )
    return fig


def _mean(w: Weighted) -> float:
    m = w.mean()
    return 0.0 if m is None else m


def png_bytes(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _figures(data: MissionData) -> dict[str, tuple[str, Figure]]:
    return {
        "snapshots": (
            "Fig. 17, executed: the driven path over the dynamic lighting maps at six times, "
            "with the plan ahead, the goals still to reach, the Sun direction and the panel "
            "normal",
            executed_snapshots_figure(data),
        ),
        "route": (
            "Route over hillshade: plan, replans, driven path and fused estimate",
            route_figure(data),
        ),
        "battery": ("Battery energy, planned and actual", battery_figure(data)),
        "pointing": (
            "Fig. 26: Sun-to-panel pointing over driving time, planned and executed",
            pointing_figure(data),
        ),
        "power": ("Power: mean solar input against mean load (section 3.2)", power_figure(data)),
        "autonomy": ("Autonomy: driving time per mode (section 3.3)", autonomy_figure(data)),
        "timeline": ("Faults and replans on a timeline", timeline_figure(data)),
        "heading": ("Fig. 25: heading error over driving time", heading_figure(data)),
        "progress": (
            "Distance travelled, and localization error against ground truth",
            progress_figure(data),
        ),
    }


def _rows(data: MissionData) -> list[tuple[str, str]]:
    truth, plan, sc = data.truth, data.plan, data.scenario
    energy = truth.array("energy_wh")
    xyz = np.concatenate(truth.xyz_m)
    dist = float(np.sum(np.hypot(*np.diff(xyz[:, :2], axis=0).T)))
    share = data.onboard_summary["autonomy_fraction"]
    battery = sc.rover.battery
    return [
        ("Scenario", sc.name),
        ("Planner", plan.planner),
        ("Distance driven", f"{dist / 1000:.2f} km (plan {plan.distance_m / 1000:.2f} km)"),
        ("Mission time", f"{(int(truth.array('t_ns')[-1]) - plan.start_ns) / 3.6e12:.2f} h"),
        (
            "Battery start / end / min",
            f"{battery.capacity_wh:.0f} / {energy[-1]:.0f} / {energy.min():.0f} Wh "
            f"(reserve {battery.reserve_wh:.0f})",
        ),
        (
            "Mean solar input / load",
            f"{truth.array('solar_w').mean():.0f} W / {truth.array('load_w').mean():.0f} W"
            " (paper, section 3.2: 144 W / 113 W)",
        ),
        (
            "Driving time autonomous / safeguarded / monitored",
            " / ".join(f"{100 * share[k]:.1f} %" for k in share)
            + " (paper, section 3.3: 90.0 / 9.9 / 0.1 %)",
        ),
        (
            "Replans / fault episodes / operator commands",
            f"{data.onboard_summary['replans']} / {len(data.fault_episodes)} / "
            f"{len(data.operator_t_ns)}",
        ),
        (
            "Collisions",
            "not modelled (kinematic)" if data.collisions is None else str(data.collisions),
        ),
        (
            "Localization ATE (unaligned, map)",
            f"{data.ate_m:.3f} m over {len(data.fused.t_ns)} keyframes",
        ),
    ]


def write_report(out_dir: Path, data: MissionData) -> Path:
    """Write figures/*.png and report.html (figures embedded) into out_dir."""
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    sections = []
    for name, (caption, fig) in _figures(data).items():
        png = png_bytes(fig)
        write_bytes_atomic(fig_dir / f"{name}.png", png)
        b64 = base64.b64encode(png).decode("ascii")
        sections.append(
            f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
    table = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in _rows(data)
    )
    name = html.escape(data.scenario.name)
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>sunsync mission report: {name}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}
table{{border-collapse:collapse}}
th,td{{text-align:left;padding:4px 12px;border-bottom:1px solid #ddd}}
img{{max-width:100%}}figure{{margin:2em 0}}</style></head>
<body><h1>Mission report: {name}</h1>
<p>{html.escape(data.scenario.description)}</p>
<table>{table}</table>
{"".join(sections)}
</body></html>
"""
    report = out_dir / "report.html"
    write_bytes_atomic(report, page.encode("utf-8"))
    return report
