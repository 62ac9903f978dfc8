"""`sunsync stereo tune`: the stereo configuration interface of section 4.2 / Fig. 12.

The paper credits a viewer that showed range data in 3-D with the traversability
analysis superimposed with making stereo tuning tractable. This front end drives the
perception pipeline (`sunsync.perception`) over a SOURCE and logs to rerun:

- `input/left`, `input/right`: the grey pair; `input/depth_truth` when present;
- per setting `tune/<setting>/` (e.g. `tune/block_size_px_5`): `disparity` (colour),
  `range` (depth image), `cloud` (map-frame points coloured by their patch's class),
  `patches` (the grid as a mesh at the fitted plane heights, shaded by class),
  `stats/valid_fraction` and, with true depth, `stats/range_error_m` (median |range - truth|);
- timeline `frame` (the source's frames) and `run` (re-runs under --watch).

SOURCE is a bag (the contract's stereo topics), a left/right image pair (two files,
or a folder with left*/right* or im0/im1), or an embedded scenario name (rendered
by `sim.camera` over the scenario's terrain tile at the start, with true depth).
"""

from __future__ import annotations

import re
import statistics
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from sunsync.datasets.errors import SunsyncError
from sunsync.outputs import write_json_atomic
from sunsync.perception.stereo import StereoPipeline, stereo_rig
from sunsync.perception.stereo_params import (
    StereoParams,
    load_stereo_params,
    params_as_dict,
    with_setting,
)
from sunsync.perception.traversability import (
    TerrainClass,
    TraversabilityMap,
    TraversabilityParams,
)
from sunsync.stereo_sources import StereoSample, load_source
from sunsync.view import display_available

FloatArray = NDArray[np.float64]
# Fig. 12's classes as colours: unseen grey, easy green, moderate amber, impassable red
CLASS_RGB = np.array([[128, 128, 128], [70, 170, 70], [235, 185, 50], [210, 40, 40]], np.uint8)


@dataclass(frozen=True)
class Setting:
    """One sweep setting: `label` as typed (`block_size_px=5`), logged under
    `entity` (`tune/block_size_px_5`: rerun paths keep to letters, digits, _ - .)."""

    label: str
    params: StereoParams

    @property
    def entity(self) -> str:
        return "tune/" + re.sub(r"[^A-Za-z0-9_.-]", "_", self.label)


# --- settings ---------------------------------------------------------------------------


def _value(text: str) -> Any:
    t = text.strip()
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    for cast in (int, float):
        try:
            return cast(t)
        except ValueError:
            pass
    return t


def settings(base: StereoParams, sweep: str | None) -> list[Setting]:
    """The base parameters, or one setting per value of `NAME=V1,V2,...`."""
    if not sweep:
        return [Setting("base", base)]
    name, sep, values = sweep.partition("=")
    if not sep or not values:
        raise SunsyncError(f"--sweep '{sweep}' is not NAME=V1,V2,...; e.g. block_size_px=3,5,7")
    short = name.strip().rpartition(".")[2]
    return [
        Setting(f"{short}={v.strip()}", with_setting(base, name.strip(), _value(v)))
        for v in values.split(",")
    ]


# --- evaluation and logging ----------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FrameResult:
    disparity_px: np.ndarray
    range_m: np.ndarray
    points_map_m: FloatArray
    grid: TraversabilityMap
    valid_fraction: float
    range_error_m: float | None
    ms: float


def evaluate(
    sample: StereoSample, pipeline: StereoPipeline, tparams: TraversabilityParams
) -> FrameResult:
    """Stereo and one traversability update on one sample; range error against truth."""
    t0 = time.perf_counter()
    result = pipeline.process(sample.left, sample.right, sample.T_map_camera)
    pts = result.points_map_m
    grid = TraversabilityMap(
        tparams, (float(sample.T_map_camera[0, 3]), float(sample.T_map_camera[1, 3]))
    )
    grid.update(pts)
    ms = (time.perf_counter() - t0) * 1e3
    err = None
    # true depth is of the raw left image: compare only when no remap moved the pixels
    if sample.depth_m is not None and pipeline.rig.maps is None:
        both = np.isfinite(result.range_m) & np.isfinite(sample.depth_m)
        if both.any():
            err = float(np.median(np.abs(result.range_m[both] - sample.depth_m[both])))
    return FrameResult(
        result.disparity_px, result.range_m, pts, grid, result.valid_fraction, err, ms
    )


def class_of_points(grid: TraversabilityMap, points_m: FloatArray) -> NDArray[np.int8]:
    """The TerrainClass of the cell under each point (UNSEEN outside the grid)."""
    cell = grid.params.cell_m
    c = np.floor((points_m[:, 0] - grid.origin_xy_m[0]) / cell).astype(np.int64)
    r = np.floor((points_m[:, 1] - grid.origin_xy_m[1]) / cell).astype(np.int64)
    ok = (c >= 0) & (c < grid.shape[1]) & (r >= 0) & (r < grid.shape[0])
    out = np.full(len(points_m), TerrainClass.UNSEEN, np.int8)
    out[ok] = grid.classes()[r[ok], c[ok]]
    return out


def patch_mesh(grid: TraversabilityMap) -> tuple[FloatArray, NDArray[np.uint32], np.ndarray]:
    """Seen cells as quads at their fitted plane height: vertices (4 per cell),
    triangles (2 per cell) and vertex colours by class (Fig. 12)."""
    seen = np.flatnonzero(grid.certainty.ravel() > 0)
    cell = grid.params.cell_m
    r, c = np.divmod(seen, grid.shape[1])
    x0 = grid.origin_xy_m[0] + c * cell
    y0 = grid.origin_xy_m[1] + r * cell
    z = grid.height_m.ravel()[seen]
    dx = np.array([0.0, cell, cell, 0.0])
    dy = np.array([0.0, 0.0, cell, cell])
    verts = np.stack(
        [x0[:, None] + dx, y0[:, None] + dy, np.repeat(z[:, None], 4, axis=1)], axis=-1
    ).reshape(-1, 3)
    base = (np.arange(len(seen)) * 4)[:, None]
    quad = np.array([0, 1, 2, 0, 2, 3])
    tris = (base + quad).reshape(-1, 3)
    colours = np.repeat(CLASS_RGB[grid.classes().ravel()[seen]], 4, axis=0)
    return verts, tris.astype(np.uint32), colours


def disparity_rgb(disparity_px: np.ndarray, num_disparities: int) -> np.ndarray:
    """Disparity as a turbo-coloured RGB image, black where invalid."""
    d = np.nan_to_num(disparity_px, nan=0.0)
    scaled = np.clip(255.0 * d / max(num_disparities, 1), 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    rgb[~np.isfinite(disparity_px)] = 0
    return rgb


def log_inputs(rec: Any, sample: StereoSample) -> None:
    import rerun as rr

    rec.log("input/left", rr.Image(np.asarray(sample.left.pixels)))
    rec.log("input/right", rr.Image(np.asarray(sample.right.pixels)))
    if sample.depth_m is not None:
        rec.log("input/depth_truth", rr.DepthImage(np.nan_to_num(sample.depth_m, posinf=0.0)))


def log_result(rec: Any, root: str, res: FrameResult, num_disparities: int) -> None:
    import rerun as rr

    rec.log(f"{root}/disparity", rr.Image(disparity_rgb(res.disparity_px, num_disparities)))
    rec.log(f"{root}/range", rr.DepthImage(np.nan_to_num(res.range_m, nan=0.0), meter=1.0))
    cls = class_of_points(res.grid, res.points_map_m)
    rec.log(f"{root}/cloud", rr.Points3D(res.points_map_m, colors=CLASS_RGB[cls], radii=0.02))
    verts, tris, colours = patch_mesh(res.grid)
    if len(tris):
        rec.log(
            f"{root}/patches",
            rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, vertex_colors=colours),
        )
    rec.log(f"{root}/stats/valid_fraction", rr.Scalars(res.valid_fraction))
    if res.range_error_m is not None:
        rec.log(f"{root}/stats/range_error_m", rr.Scalars(res.range_error_m))


# --- the command ---------------------------------------------------------------------------


def tune_once(
    rec: Any,
    samples: list[StereoSample],
    setting_list: list[Setting],
    run_index: int,
    on_step: Callable[[], None] | None = None,
) -> list[dict[str, Any]]:
    """Every setting over every sample, logged; one summary row per setting."""
    tparams = TraversabilityParams()
    rows = []
    rigs = {id(s): stereo_rig(s.left_info, s.right_info) for s in samples}
    stats: dict[str, list[FrameResult]] = {s.label: [] for s in setting_list}
    for i, sample in enumerate(samples):
        rec.set_time("run", sequence=run_index)
        rec.set_time("frame", sequence=i)
        log_inputs(rec, sample)
        for setting in setting_list:
            pipeline = StereoPipeline(rigs[id(sample)], setting.params)
            res = evaluate(sample, pipeline, tparams)
            log_result(rec, setting.entity, res, pipeline.matcher.num_disparities)
            stats[setting.label].append(res)
            if on_step is not None:
                on_step()
    for setting in setting_list:
        got = stats[setting.label]
        errs = [r.range_error_m for r in got if r.range_error_m is not None]
        rows.append(
            {
                "setting": setting.label,
                "entity": setting.entity,
                "params": params_as_dict(setting.params),
                "frames": len(got),
                "valid_fraction": statistics.fmean(r.valid_fraction for r in got),
                "range_error_m": statistics.fmean(errs) if errs else None,
                "impassable_fraction": statistics.fmean(
                    float(r.grid.impassable[r.grid.certainty > 0].mean())
                    if (r.grid.certainty > 0).any()
                    else 0.0
                    for r in got
                ),
                "ms_median": statistics.median(r.ms for r in got),
            }
        )
    return rows


def _watch(path: Path, poll_s: float = 0.5) -> Iterator[None]:
    """Yields each time the file's modification time changes (forever)."""
    last = path.stat().st_mtime_ns
    while True:
        time.sleep(poll_s)
        now = path.stat().st_mtime_ns
        if now != last:
            last = now
            yield None


def run_tune(
    source: list[str],
    params_path: Path | None,
    sweep: str | None,
    watch: bool,
    save: Path | None,
    out: Path,
    max_frames: int = 10,
    focal_px: float | None = None,
    baseline_m: float | None = None,
    progress: Callable[[int], Callable[[], None]] | None = None,
    max_runs: int | None = None,
) -> dict[str, Any]:
    """Load SOURCE, log every setting to rerun (viewer if a display exists, else an
    .rrd), write out/summary.json; with `watch`, re-run on each change of the params
    file (until interrupted, or `max_runs` runs)."""
    import rerun as rr

    if watch and params_path is None:
        raise SunsyncError("--watch needs --params FILE to watch")
    samples = load_source(source, max_frames, focal_px, baseline_m)
    rec = rr.RecordingStream("sunsync_stereo_tune")
    spawned = False
    if save is None and display_available():
        rec.spawn()
        spawned = True
    else:
        save = save or out / "stereo_tune.rrd"
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(save))
    run = 0
    summary: dict[str, Any] = {}
    changes = _watch(params_path) if watch and params_path is not None else iter(())
    while True:
        base = load_stereo_params(params_path) if params_path else StereoParams()
        setting_list = settings(base, sweep)
        step = progress(len(samples) * len(setting_list)) if progress else None
        rows = tune_once(rec, samples, setting_list, run, step)
        summary = {
            "source": source,
            "frames": len(samples),
            "pose_frames": sorted({smp.pose_frame for smp in samples}),
            "params_file": str(params_path) if params_path else None,
            "sweep": sweep,
            "runs": run + 1,
            "recording": None if spawned else str(save),
            "viewer": spawned,
            "settings": rows,
        }
        write_json_atomic(out / "summary.json", summary)
        run += 1
        if max_runs is not None and run >= max_runs:
            break
        if next(changes, "done") == "done":
            break
    rec.flush()
    rec.disconnect()
    return summary
