"""The mission report's figures beyond the route and the battery: power (section
3.2), autonomy shares (section 3.3), faults and replans on a timeline, heading error
(Fig. 25), distance travelled and localization error against ground truth."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from sunsync.datasets.records import AutonomyMode
from sunsync.mission_data import MissionData
from sunsync.mission_metrics import (
    ANGLE_BINS_DEG,
    distance_m,
    driving_mask,
    heading_errors_deg,
    localization_errors_m,
    plan_means_w,
    plan_periods,
)

PAPER_SOLAR_W, PAPER_LOAD_W = 144.0, 113.0  # section 3.2, first experiment
#: Section 3.3: share of the first experiment's time in each mode.
PAPER_MODE_PERCENT = {
    AutonomyMode.AUTONOMOUS: 90.0,
    AutonomyMode.SAFEGUARDED_TELEOP: 9.9,
    AutonomyMode.MONITORED_TELEOP: 0.1,
}
MODE_COLOR = {
    AutonomyMode.AUTONOMOUS: "tab:green",
    AutonomyMode.SAFEGUARDED_TELEOP: "tab:orange",
    AutonomyMode.MONITORED_TELEOP: "tab:red",
}
POWER_BIN_S = 1800.0  # the power time series is shown as half-hour means
LOC_BIN_S = 600.0  # the localization error is summarised per 10 minutes


def hours(t_ns: NDArray[np.int64] | int, t0_ns: int) -> NDArray[np.float64]:
    return np.asarray((np.asarray(t_ns) - t0_ns) / 3.6e12, dtype=np.float64)


def runs(mask: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Start and end (exclusive) indices of each run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def bin_means(
    t_ns: NDArray[np.int64], values: NDArray[np.float64], t0_ns: int, bin_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Means of `values` per `bin_s` window from t0_ns: (mean time in the window, in
    hours from t0_ns; mean value), for the windows that hold samples."""
    t_h = hours(np.asarray(t_ns), t0_ns)
    b = (t_h // (bin_s / 3600.0)).astype(np.intp)
    keep = b >= 0
    count = np.bincount(b[keep])
    has = count > 0
    mean_h = np.bincount(b[keep], t_h[keep])[has] / count[has]
    return mean_h, np.bincount(b[keep], values[keep])[has] / count[has]


def power_figure(data: MissionData) -> Figure:
    """Mean solar input against mean load, as section 3.2's 144 W against 113 W: the
    true world, the plan's prediction and the paper; and their half-hour means."""
    truth = data.truth
    solar, load = truth.array("solar_w"), truth.array("load_w")
    plan_solar, plan_load = plan_means_w(data.plan)
    fig, (bar, series) = plt.subplots(
        1, 2, figsize=(11, 3.8), dpi=100, gridspec_kw={"width_ratios": [1, 2]}
    )
    groups = ("actual", "planned", "paper")
    x = np.arange(len(groups))
    means_solar = [float(solar.mean()), plan_solar, PAPER_SOLAR_W]
    means_load = [float(load.mean()), plan_load, PAPER_LOAD_W]
    bar.bar(x - 0.2, means_solar, 0.4, color="gold", edgecolor="black", label="solar input")
    bar.bar(x + 0.2, means_load, 0.4, color="tab:gray", edgecolor="black", label="load")
    for xi, (s, ld) in enumerate(zip(means_solar, means_load, strict=True)):
        bar.text(xi - 0.2, s, f"{s:.0f}", ha="center", va="bottom", fontsize=8)
        bar.text(xi + 0.2, ld, f"{ld:.0f}", ha="center", va="bottom", fontsize=8)
    bar.set_xticks(x, groups)
    bar.set_ylabel("mission mean (W)")
    bar.set_title("Mean solar input and load")
    bar.legend(fontsize=8, loc="upper right")
    t = truth.array("t_ns").astype(np.int64)
    t0 = data.start_ns
    for values, color, label in ((solar, "goldenrod", "solar input"), (load, "dimgray", "load")):
        series.plot(*bin_means(t, values, t0, POWER_BIN_S), color=color, label=f"{label}")
    # each plan's prediction over the time it was followed (after a replan, the new one's)
    followed = [(p, (p.t_ns >= a) & (p.t_ns < b)) for p, a, b in plan_periods(data)]
    plan_t = np.concatenate([p.t_ns[sel] for p, sel in followed])
    for name, color in (("solar_w", "goldenrod"), ("load_w", "dimgray")):
        values = np.concatenate([getattr(p, name)[sel] for p, sel in followed])
        series.plot(*bin_means(plan_t, values, t0, POWER_BIN_S), color=color, ls=":")
    series.legend(fontsize=8)
    series.set_xlabel("hours since mission start")
    series.set_ylabel("power (W)")
    series.set_title("Half-hour means (solid: actual; dotted: the plans' predictions)")
    fig.tight_layout()
    return fig


def autonomy_figure(data: MissionData) -> Figure:
    """Share of driving time in each mode, against the paper's 90.0 / 9.9 / 0.1 %."""
    share = data.onboard_summary["autonomy_fraction"]
    modes = list(AutonomyMode)
    ours = [100.0 * float(share[m.value]) for m in modes]
    paper = [PAPER_MODE_PERCENT[m] for m in modes]
    fig, ax = plt.subplots(figsize=(8, 2.8), dpi=100)
    y = np.arange(len(modes))
    ax.barh(y + 0.2, ours, 0.4, color=[MODE_COLOR[m] for m in modes], label="this mission")
    ax.barh(y - 0.2, paper, 0.4, color="white", edgecolor="black", hatch="//", label="paper")
    for yi, (o, p) in enumerate(zip(ours, paper, strict=True)):
        ax.text(o + 1, yi + 0.2, f"{o:.1f} %", va="center", fontsize=8)
        ax.text(p + 1, yi - 0.2, f"{p:.1f} %", va="center", fontsize=8)
    ax.set_yticks(y, [m.value.replace("_", " ") for m in modes])
    ax.set_xlim(0, 125)
    ax.set_xlabel("% of driving time")
    ax.set_title("Autonomy: driving time per mode (paper: section 3.3)")
    ax.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    return fig


def _spans(ax: Axes, row: float, starts_h: np.ndarray, ends_h: np.ndarray, color: str) -> None:
    ax.broken_barh(
        list(zip(starts_h, np.maximum(ends_h - starts_h, 1e-3), strict=True)),
        (row - 0.35, 0.7),
        color=color,
    )


def timeline_figure(data: MissionData) -> Figure:
    """Faults and replans on one time axis, with what explains them: when the rover
    drove, its autonomy mode (green autonomous, orange safeguarded, red monitored),
    what was injected (delays, faults), each fault the health monitor or executive
    raised until it cleared (red error, gold warning), the replans (and failed ones)
    and the operator's commands."""
    t0 = data.start_ns
    truth = data.truth
    t = truth.array("t_ns").astype(np.int64)
    end_h = float(hours(t[-1], t0))
    faults = sorted({ep["fault"] for ep in data.fault_episodes})
    tl = data.timeline
    inj = [(d.at_s, d.duration_s, "injected delay") for d in tl.delays]
    inj += [(f.at_s, f.duration_s, f"injected {f.kind.value}") for f in tl.faults]
    injected = sorted({label for _, _, label in inj})
    rows = ["driving", "mode", *injected, *faults, "replans", "operator"]
    row = {name: len(rows) - 1 - i for i, name in enumerate(rows)}
    fig, ax = plt.subplots(figsize=(11, 1.2 + 0.45 * len(rows)), dpi=100)
    a, b = runs(driving_mask(truth))
    _spans(ax, row["driving"], hours(t[a], t0), hours(t[np.minimum(b, len(t) - 1)], t0), "k")
    changes = data.mode_changes
    for c, nxt in zip(changes, [*changes[1:], None], strict=True):
        until = t[-1] if nxt is None else nxt.t_ns
        _spans(
            ax,
            row["mode"],
            hours(np.array([c.t_ns]), t0),
            hours(np.array([until]), t0),
            MODE_COLOR[c.mode],
        )
    for at_s, dur_s, label in inj:  # marked at the start too: a minute is a hairline here
        ax.broken_barh([(at_s / 3600, dur_s / 3600)], (row[label] - 0.35, 0.7), color="m")
        ax.plot(at_s / 3600, row[label], "o", color="m", ms=4)
    for ep in data.fault_episodes:
        t_end = ep["t_end_ns"] if ep["t_end_ns"] is not None else int(t[-1])
        color = {"WARN": "gold", "ERROR": "tab:red"}.get(ep["level"], "tab:gray")
        start_h = hours(np.array([ep["t_start_ns"]]), t0)
        _spans(ax, row[ep["fault"]], start_h, hours(np.array([t_end]), t0), color)
        ax.plot(start_h, row[ep["fault"]], "o", color=color, ms=4)
    for r in data.replan_log:
        ok = r["result"] == "replanned"
        ax.plot(
            hours(int(r["t_ns"]), t0),
            row["replans"],
            "v" if ok else "x",
            color="tab:blue" if ok else "tab:red",
            ms=9,
        )
    if data.operator_t_ns:
        ax.plot(
            hours(np.array(data.operator_t_ns), t0),
            np.full(len(data.operator_t_ns), row["operator"]),
            "d",
            color="tab:purple",
        )
    ax.set_yticks(list(row.values()), list(row.keys()), fontsize=8)
    ax.set_ylim(-0.8, len(rows) - 0.2)
    ax.set_xlim(0, max(end_h, 1e-3))
    ax.set_xlabel("hours since mission start")
    n_ok = sum(r["result"] == "replanned" for r in data.replan_log)
    ax.set_title(
        f"Faults and replans: {len(data.fault_episodes)} fault episode(s), {n_ok} replan(s) "
        f"(v: replanned, x: no plan found), {len(data.operator_t_ns)} operator command(s)"
    )
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def heading_figure(data: MissionData) -> Figure:
    """Fig. 25: relative occurrence of the heading error (heading minus bearing to the
    executive's current target) over driving time, on a log scale so that the rare
    large errors show as the paper's do."""
    err = heading_errors_deg(data)
    fig, ax = plt.subplots(figsize=(8, 3.8), dpi=100)
    pct = err.percent_per_bin()
    ax.bar(ANGLE_BINS_DEG[:-1], pct, width=10.0, align="edge", color="tab:blue")
    if np.any(pct > 0):
        ax.set_yscale("log")
        ax.set_ylim(max(float(pct[pct > 0].min()) / 2, 1e-4), 150)
    else:  # no driving time: nothing to put on a log axis
        ax.text(0.5, 0.5, "no driving time", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlim(-180, 180)
    ax.set_xticks(np.arange(-180, 181, 30))
    ax.set_xlabel("heading error (deg; heading minus bearing to the current target)")
    ax.set_ylabel("% of driving time")
    mean_abs = np.abs(err.value) @ err.weight_s / max(float(err.weight_s.sum()), 1e-9)
    ax.set_title(f"Heading error (Fig. 25): mean |error| {mean_abs:.1f} deg (paper: under 5 deg)")
    fig.tight_layout()
    return fig


def progress_figure(data: MissionData) -> Figure:
    """Distance travelled against time, actual and planned (each plan from when it was
    followed, from the distance then driven), and the fused pose's error against
    ground truth with the ATE."""
    t0 = data.start_ns
    truth = data.truth
    t = truth.array("t_ns").astype(np.int64)
    dist = distance_m(np.concatenate(truth.xyz_m))
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), dpi=100, sharex=True)
    top.plot(hours(t, t0), dist / 1000, color="tab:blue", label="actual (truth)")
    for k, (plan, a, b) in enumerate(plan_periods(data)):
        sel = (plan.t_ns >= a) & (plan.t_ns < b)
        if not np.any(sel):
            continue
        at = float(np.interp(plan.t_ns[sel][0], t, dist))
        d = distance_m(plan.xy_m)[sel]
        top.plot(
            hours(plan.t_ns[sel], t0),
            (at + d - d[0]) / 1000,
            color="tab:orange",
            ls="-" if k == 0 else "--",
            label="planned" if k == 0 else ("replanned" if k == 1 else None),
        )
    top.set_ylabel("distance (km)")
    top.set_title(f"Distance travelled: {dist[-1] / 1000:.2f} km")
    top.legend(fontsize=8)
    lt, err = localization_errors_m(data)
    centre_h, rms = bin_means(lt, err**2, t0, LOC_BIN_S)
    bottom.plot(hours(lt, t0), 100 * err, ".", color="tab:cyan", ms=0.8, alpha=0.3)
    bottom.plot(centre_h, 100 * np.sqrt(rms), color="tab:blue", label="RMS per 10 min")
    bottom.axhline(100 * data.ate_m, color="black", ls="--", lw=0.8, label="ATE (RMSE)")
    bottom.set_ylabel("|fused - true| (cm)")
    bottom.set_xlabel("hours since mission start")
    bottom.set_title(
        f"Localization error against ground truth (unaligned, map): ATE {100 * data.ate_m:.1f} cm"
    )
    bottom.legend(fontsize=8)
    fig.tight_layout()
    return fig
