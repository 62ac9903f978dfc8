"""Fig. 17 as executed: six snapshots of the driven path over the planner's dynamic
lighting maps at that time, with the remaining goals, the Sun vector and the panel
normal (the paper's notation: Sun direction with a circle end, normal with an arrow)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from sunsync.mission_data import MissionData
from sunsync.mission_metrics import goal_reached_ns, plan_at
from sunsync.navigation.autonomy import ModeChange
from sunsync.outputs import iso_utc

SNAPSHOTS = 6  # as Fig. 17: three rows of two
PAD_M = 250.0  # margin around the circuit


def snapshot_times_ns(t_ns: np.ndarray) -> np.ndarray:
    """Six times spread evenly from the first truth sample to the last."""
    return np.linspace(int(t_ns[0]), int(t_ns[-1]), SNAPSHOTS).round().astype(np.int64)


def view_box(
    extent_xy_m: tuple[float, float, float, float], points_xy_m: np.ndarray
) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) around the points with PAD_M to spare, inside the DEM."""
    xmin, xmax, ymin, ymax = extent_xy_m
    return (
        max(xmin, float(points_xy_m[:, 0].min()) - PAD_M),
        min(xmax, float(points_xy_m[:, 0].max()) + PAD_M),
        max(ymin, float(points_xy_m[:, 1].min()) - PAD_M),
        min(ymax, float(points_xy_m[:, 1].max()) + PAD_M),
    )


def draw_rover(
    ax: plt.Axes, xy_m: np.ndarray, sun_enu: np.ndarray, normal_h: np.ndarray, arrow_m: float
) -> None:
    """Fig. 17's notation at the rover (red): the horizontal Sun direction (gold, circle
    end) and the panel normal's horizontal direction `normal_h` (black arrow)."""
    x, y = float(xy_m[0]), float(xy_m[1])
    sun_h = sun_enu[:2] / max(float(np.hypot(*sun_enu[:2])), 1e-9)
    ax.plot([x, x + arrow_m * sun_h[0]], [y, y + arrow_m * sun_h[1]], color="gold", lw=2)
    ax.plot(x + arrow_m * sun_h[0], y + arrow_m * sun_h[1], "o", color="gold", mec="black")
    ax.annotate(
        "",
        xy=(x + arrow_m * normal_h[0], y + arrow_m * normal_h[1]),
        xytext=(x, y),
        arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 2},
    )
    ax.plot(x, y, "o", color="tab:red", mec="white", ms=7)


def _mode_at(changes: tuple[ModeChange, ...], t_ns: int) -> str:
    times = np.array([c.t_ns for c in changes], dtype=np.int64)
    return changes[max(int(np.searchsorted(times, t_ns, side="right")) - 1, 0)].mode.value


def executed_snapshots_figure(data: MissionData) -> Figure:
    """Fig. 17 over the mission: at each of six times, the cosine of the Sun's incidence
    on the ground (lighter is higher, black is shadow) from the lighting map nearest in
    time, the true path so far (white), the plan then followed still ahead (dashed),
    the goals not yet reached (black dots), the rover (red), the horizontal Sun
    direction (gold, circle end) and the panel normal (black arrow, from the true
    heading: 90 deg left of travel)."""
    dem, lighting, truth = data.dem, data.lighting, data.truth
    t = truth.array("t_ns").astype(np.int64)
    xy = np.concatenate(truth.xyz_m)[:, :2]
    yaw, energy = truth.array("yaw_rad"), truth.array("energy_wh")
    goals = np.asarray(data.scenario.mission.goals_xy_m, dtype=np.float64)
    reached = goal_reached_ns(data)
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    box = view_box(dem.extent_xy_m, np.vstack([xy, goals, *(p.xy_m for _, p in data.plans)]))
    arrow_m = 0.12 * (box[1] - box[0])
    fig, axes = plt.subplots(3, 2, figsize=(9, 12.5), dpi=90)
    for ax, when in zip(axes.ravel(), snapshot_times_ns(t), strict=True):
        i = min(int(np.searchsorted(t, when, side="right")) - 1, len(t) - 1)
        k = int(np.argmin(np.abs(lighting.t_ns - when)))
        ax.imshow(
            lighting.cos_incidence(k),
            origin="lower",
            extent=(xmin, xmax, ymin, ymax),
            cmap="gray",
            vmin=0.0,
            vmax=1.0,
            interpolation="nearest",
        )
        plan = plan_at(data, int(when))
        ahead = plan.xy_m[plan.t_ns >= when]
        ax.plot(ahead[:, 0], ahead[:, 1], color="tab:orange", lw=0.9, ls="--")
        ax.plot(xy[: i + 1, 0], xy[: i + 1, 1], color="white", lw=1.6)
        left = goals[(reached < 0) | (reached > when)]
        ax.scatter(left[:, 0], left[:, 1], s=18, color="black", edgecolor="white", lw=0.6)
        normal_h = np.array([-np.sin(yaw[i]), np.cos(yaw[i])])  # 90 deg left of travel
        draw_rover(ax, xy[i], lighting.sun_enu[k], normal_h, arrow_m)
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
        hours = (when - data.start_ns) / 3.6e12
        ax.set_title(
            f"{iso_utc(int(when))[:16]}Z (+{hours:.1f} h)  battery {energy[i]:.0f} Wh, "
            f"{_mode_at(data.mode_changes, int(when))}",
            fontsize=8.5,
        )
        ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("east (m, map)", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("north (m, map)", fontsize=8)
    fig.suptitle(
        f"{data.scenario.name}: executed path over the lighting maps\n"
        "(driven: white; plan ahead: dashed; goals left: black; Sun: gold; panel normal: arrow)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig
