"""`sunsync eval traj`: trajectory accuracy of an estimate against a reference,
with evo's definitions (see `sunsync.localization.metrics`), and its plots.

The first trajectory is the reference (ground truth): association and the RPE
pairs follow evo's rules, and the estimate is aligned onto the reference.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from sunsync.datasets.errors import SunsyncError
from sunsync.localization.alignment import Alignment
from sunsync.localization.metrics import (
    MAX_DIFF_S,
    DeltaUnit,
    Statistics,
    Trajectory,
    align_trajectory,
    ape_rotation_deg,
    ape_translation_m,
    associate_trajectories,
    distances_travelled_m,
    path_length_m,
    rpe,
    rpe_pairs,
)
from sunsync.localization.trajectory_io import read_trajectory
from sunsync.outputs import write_bytes_atomic

PLOT_NAMES: Final = ("trajectories.png", "ape_vs_time.png", "ape_vs_distance.png")
_ALIGN_TEXT: Final = {
    Alignment.NONE: "no alignment",
    Alignment.SE3: "SE(3) Umeyama alignment",
    Alignment.SIM3: "Sim(3) Umeyama alignment",
    Alignment.POSYAW: "4-DoF (position + yaw) alignment",
}
_METRIC_TEXT: Final = {
    "ape": "APE translation (m)",
    "ape_rot_deg": "APE rotation (deg)",
    "rpe": "RPE translation (m)",
    "rpe_rot_deg": "RPE rotation (deg)",
}


def _enum(kind: type[Alignment] | type[DeltaUnit], value: object, flag: str) -> Any:
    if isinstance(value, kind):
        return value
    try:
        return kind(value)
    except ValueError:
        choices = "|".join(str(m.value) for m in kind)
        raise SunsyncError(f"{flag} {value!r} is not one of {choices}") from None


def eval_traj(
    gt_spec: str,
    est_spec: str,
    align: Alignment | str = Alignment.NONE,
    delta: float = 1.0,
    delta_unit: DeltaUnit | str = DeltaUnit.FRAMES,
    max_diff_s: float = MAX_DIFF_S,
    plot_dir: Path | None = None,
    *,
    offset_s: float = 0.0,
    n_align: int | None = None,
) -> dict[str, Any]:
    """APE and RPE (translation m, rotation deg) of `est_spec` against `gt_spec`.

    Specs are TUM/KITTI files or `bag:PATH:/topic` (`read_trajectory`).
    `align` is none|se3|sim3|posyaw, fitted on the first `n_align` associated
    poses (None: all). `delta` and `delta_unit` (f frames, m metres) choose the
    RPE pairs. `max_diff_s` and `offset_s` (added to the estimate's stamps)
    control association. With `plot_dir`, three PNGs are written there
    (`PLOT_NAMES`). Returns a JSON-ready dict; each metric holds evo's
    statistics rmse, mean, median, max, min, std, sse."""
    alignment = _enum(Alignment, align, "--align")
    unit = _enum(DeltaUnit, delta_unit, "--delta-unit")
    ref_full = read_trajectory(gt_spec)
    est_full = read_trajectory(est_spec)
    i_ref, i_est = associate_trajectories(ref_full, est_full, max_diff_s, offset_s)
    ref, est = ref_full.subset(i_ref), est_full.subset(i_est)
    est_aligned, transform = align_trajectory(ref, est, alignment, n_align)
    ape_m = ape_translation_m(ref, est_aligned)
    pi, pj = rpe_pairs(est_aligned, delta, unit)
    rpe_m, rpe_deg = rpe(ref, est_aligned, pi, pj)
    result: dict[str, Any] = {
        "reference": gt_spec,
        "estimate": est_spec,
        "align": alignment.value,
        "n_align": n_align,
        "max_diff_s": max_diff_s,
        "offset_s": offset_s,
        "pairs": len(i_ref),
        "reference_poses": len(ref_full),
        "estimate_poses": len(est_full),
        "reference_path_length_m": path_length_m(ref_full.positions_m),
        "estimate_path_length_m": path_length_m(est_full.positions_m),
        "transform": transform.as_dict(),
        "delta": delta,
        "delta_unit": unit.value,
        "rpe_pairs": len(pi),
        "ape": Statistics.of(ape_m).as_dict(),
        "rpe": Statistics.of(rpe_m).as_dict(),
        "ape_rot_deg": Statistics.of(ape_rotation_deg(ref, est_aligned)).as_dict(),
        "rpe_rot_deg": Statistics.of(rpe_deg).as_dict(),
    }
    if plot_dir is not None:
        travelled_m = distances_travelled_m(ref_full.positions_m)[i_ref]
        distance_m = travelled_m - travelled_m[0]
        paths = write_plots(
            Path(plot_dir), ref_full, est_full.transformed(transform), ref, ape_m, distance_m
        )
        result["plots"] = [str(p) for p in paths]
    return result


# --- plots ---------------------------------------------------------------------------


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    return buf.getvalue()


def write_plots(
    plot_dir: Path,
    ref_full: Trajectory,
    est_full_aligned: Trajectory,
    ref_assoc: Trajectory,
    ape_m: NDArray[np.float64],
    distance_m: NDArray[np.float64],
) -> list[Path]:
    """Write the overlaid trajectories (x-y, estimate aligned), APE against time
    and APE against distance travelled on the reference, each atomically."""
    from matplotlib.figure import Figure  # deferred: matplotlib is slow to import

    if ref_assoc.t_ns is None:
        t, t_label = np.arange(len(ref_assoc), dtype=np.float64), "pose index"
    else:
        t = (ref_assoc.t_ns - ref_assoc.t_ns[0]) / 1e9
        t_label = "time since first associated pose (s)"
    rmse = float(np.sqrt(np.mean(ape_m**2)))

    traj = Figure(figsize=(7, 6), dpi=110)
    ax = traj.subplots()
    ax.plot(ref_full.positions_m[:, 0], ref_full.positions_m[:, 1], "k--", lw=1, label="reference")
    ax.plot(*est_full_aligned.positions_m[:, :2].T, color="tab:blue", lw=1.2, label="estimate")
    ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal", title="Trajectories (estimate aligned)")
    ax.legend()

    figures = {"trajectories.png": traj}
    for name, x, x_label in (
        ("ape_vs_time.png", t, t_label),
        (
            "ape_vs_distance.png",
            distance_m,
            "distance travelled on the reference since the first pair (m)",
        ),
    ):
        fig = Figure(figsize=(8, 4), dpi=110)
        ax = fig.subplots()
        ax.plot(x, ape_m, color="tab:red", lw=1, label="APE")
        ax.axhline(rmse, color="gray", ls="--", lw=1, label=f"RMSE {rmse:.4f} m")
        ax.set(xlabel=x_label, ylabel="APE translation (m)", title="Absolute pose error")
        ax.legend()
        figures[name] = fig

    plot_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name in PLOT_NAMES:
        path = plot_dir / name
        write_bytes_atomic(path, _png(figures[name]))
        written.append(path)
    return written


# --- text ----------------------------------------------------------------------------


def format_table(result: dict[str, Any]) -> str:
    """An evo-like table of the four metrics' statistics."""
    stats = ("rmse", "mean", "median", "std", "min", "max", "sse")
    align = _ALIGN_TEXT[Alignment(result["align"])]
    if result.get("n_align") is not None:
        align += f" on the first {result['n_align']} poses"
    unit = "frames" if result["delta_unit"] == DeltaUnit.FRAMES.value else "m"
    lines = [
        f"reference {result['reference']} ({result['reference_poses']} poses, "
        f"path {result['reference_path_length_m']:.3f} m)",
        f"estimate  {result['estimate']} ({result['estimate_poses']} poses, "
        f"path {result['estimate_path_length_m']:.3f} m)",
        f"{result['pairs']} associated pairs (max diff {result['max_diff_s']} s), {align}; "
        f"RPE delta {result['delta']:g} {unit} ({result['rpe_pairs']} pairs)",
        "",
        f"{'':22}" + "".join(f"{s:>12}" for s in stats),
    ]
    for key, label in _METRIC_TEXT.items():
        lines.append(f"{label:22}" + "".join(f"{result[key][s]:12.6f}" for s in stats))
    if result.get("plots"):
        lines += ["", "plots: " + ", ".join(result["plots"])]
    return "\n".join(lines)


def eval_traj_command(
    gt: str,
    est: str,
    align: str = "none",
    delta: float = 1.0,
    delta_unit: str = "f",
    max_diff: float = MAX_DIFF_S,
    plots: Path | None = None,
    json_out: bool = False,
) -> str:
    """Compare trajectory EST against reference GT (TUM, KITTI or bag:PATH:/topic):
    APE and RPE, translation (m) and rotation (deg), as evo computes them.

    Returns the text to print: JSON with `json_out`, else a table. Raises
    SunsyncError (one line for the CLI) on bad input."""
    result = eval_traj(gt, est, align, delta, delta_unit, max_diff, plots)
    return json.dumps(result, indent=2) if json_out else format_table(result)
