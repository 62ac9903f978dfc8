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

import os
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

from sunsync.datasets.errors import BagFormatError, SunsyncError
from sunsync.datasets.records import CameraInfo, Image, ImageEncoding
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

FloatArray = NDArray[np.float64]
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp", ".tif", ".tiff")
# Fig. 12's classes as colours: unseen grey, easy green, moderate amber, impassable red
CLASS_RGB = np.array([[128, 128, 128], [70, 170, 70], [235, 185, 50], [210, 40, 40]], np.uint8)
# optical (z forward, x right, y down) -> a level, z-up frame: for pairs without a pose
LEVEL_CAMERA = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 1.5], [0, 0, 0, 1]], float)


@dataclass(frozen=True, eq=False)
class StereoSample:
    """One calibrated pair to tune on, its left camera's pose (in `pose_frame`: `map`,
    the root of a bag's tf tree when that is not `map`, or `level_camera`, a level
    camera 1.5 m up, assumed for pairs without a pose), and the true z-depth of the
    left image when the source has it."""

    name: str
    t_ns: int
    left: Image
    right: Image
    left_info: CameraInfo
    right_info: CameraInfo
    T_map_camera: FloatArray
    depth_m: np.ndarray | None
    pose_frame: str = "map"


@dataclass(frozen=True)
class Setting:
    """One sweep setting: `label` as typed (`block_size_px=5`), logged under
    `entity` (`tune/block_size_px_5`: rerun paths keep to letters, digits, _ - .)."""

    label: str
    params: StereoParams

    @property
    def entity(self) -> str:
        return "tune/" + re.sub(r"[^A-Za-z0-9_.-]", "_", self.label)


# --- sources ----------------------------------------------------------------------------


def pinhole_pair(
    width: int,
    height: int,
    focal_px: float,
    baseline_m: float,
    cx_px: float | None = None,
    cy_px: float | None = None,
    doffs_px: float = 0.0,
) -> tuple[CameraInfo, CameraInfo]:
    """The CameraInfo pair of a rectified pinhole rig (principal point at the centre
    unless given; the right camera's at cx + doffs, as Middlebury's calib.txt)."""
    cx = (width - 1) / 2.0 if cx_px is None else cx_px
    cy = (height - 1) / 2.0 if cy_px is None else cy_px
    r = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    def info(frame: str, c: float, tx: float) -> CameraInfo:
        k = (focal_px, 0.0, c, 0.0, focal_px, cy, 0.0, 0.0, 1.0)
        p = (focal_px, 0.0, c, tx, 0.0, focal_px, cy, 0.0, 0.0, 0.0, 1.0, 0.0)
        return CameraInfo(0, frame, width, height, "plumb_bob", (0.0,) * 5, k, r, p)

    return info("left", cx, 0.0), info("right", cx + doffs_px, -focal_px * baseline_m)


def _read_grey(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SunsyncError(f"cannot read image {path}; give a PNG, JPEG, PGM or TIFF file")
    return img


def _pair_in_folder(folder: Path) -> tuple[Path, Path]:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
    for a, b in (("left", "right"), ("im0", "im1")):
        left = [p for p in files if p.stem.lower().startswith(a)]
        right = [p for p in files if p.stem.lower().startswith(b)]
        if left and right:
            return left[0], right[0]
    raise SunsyncError(
        f"folder {folder} has no left*/right* or im0/im1 image pair; name the two files"
    )


def middlebury_calib(path: Path, width_px: int) -> tuple[float, float, float, float, float]:
    """(focal, cx, cy, doffs in px; baseline in m) from a Middlebury calib.txt, scaled
    to an image `width_px` wide when the file's `width` differs (quarter-size pairs)."""
    try:
        lines = [line.split("=", 1) for line in path.read_text().splitlines() if "=" in line]
        values = {k.strip(): v.strip() for k, v in lines}
        cam0 = values["cam0"].strip("[]").replace(";", " ").split()
        cam1 = values["cam1"].strip("[]").replace(";", " ").split()
        scale = width_px / float(values.get("width", width_px))
        f, cx, cy = (float(cam0[i]) * scale for i in (0, 2, 5))
        doffs = (float(cam1[2]) - float(cam0[2])) * scale
        return f, cx, cy, doffs, float(values["baseline"]) / 1000.0  # Middlebury: mm
    except (KeyError, IndexError, ValueError) as exc:
        raise SunsyncError(
            f"{path}: not a Middlebury calib.txt (cam0, cam1, baseline; {exc}); pass "
            "--focal-px and --baseline-m instead"
        ) from None


def pair_samples(
    left_path: Path, right_path: Path, focal_px: float | None, baseline_m: float | None
) -> list[StereoSample]:
    """A plain image pair; calibration from --focal-px and --baseline-m, or from a
    Middlebury calib.txt beside the left image."""
    left, right = _read_grey(left_path), _read_grey(right_path)
    if left.shape != right.shape:
        raise SunsyncError(f"{left_path} and {right_path} differ in size; pair the same camera")
    h, w = left.shape
    calib = left_path.parent / "calib.txt"
    if focal_px is not None and baseline_m is not None:
        li, ri = pinhole_pair(w, h, focal_px, baseline_m)
    elif calib.is_file():
        f, cx, cy, doffs, base = middlebury_calib(calib, w)
        li, ri = pinhole_pair(w, h, f, base, cx, cy, doffs)
    else:
        raise SunsyncError(
            f"no calibration for {left_path}: pass --focal-px and --baseline-m (or put a "
            "Middlebury calib.txt beside the images)"
        )
    return [
        StereoSample(
            left_path.stem,
            0,
            Image(0, "left", ImageEncoding.MONO8, left),
            Image(0, "right", ImageEncoding.MONO8, right),
            li,
            ri,
            LEVEL_CAMERA,
            None,
            "level_camera",
        )
    ]


def _tf_matrix(translation: tuple[float, float, float], quat_wxyz: tuple[float, ...]) -> FloatArray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat_wxyz, scalar_first=True).as_matrix()
    T[:3, 3] = translation
    return T


def _chain_to_root(frame: str, tf: dict[str, tuple[str, FloatArray]]) -> tuple[str, FloatArray]:
    """(root frame, T_root_frame) following parents from `frame`."""
    T = np.eye(4)
    seen = {frame}
    while frame in tf:
        parent, T_pc = tf[frame]
        T = T_pc @ T
        frame = parent
        if frame in seen:
            break
        seen.add(frame)
    return frame, T


def _decode(record: Any) -> Image:
    if isinstance(record, Image):
        return record
    data = np.frombuffer(record.data, np.uint8)
    px = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    if px is None:
        raise BagFormatError(f"cannot decode a {record.format} image on {record.frame_id}")
    return Image(record.t_ns, record.frame_id, ImageEncoding.MONO8, px)


def bag_samples(path: Path, max_frames: int) -> list[StereoSample]:
    """Stereo pairs of a bag (left and right by equal stamps), their calibration, the
    left camera's pose from /tf (in `map` when the chain reaches it), and
    /ground_truth/depth when recorded."""
    from sunsync.datasets.bags import read_records

    topics = [
        "/stereo/left/image_raw",
        "/stereo/right/image_raw",
        "/stereo/left/image_raw/compressed",
        "/stereo/right/image_raw/compressed",
        "/stereo/left/camera_info",
        "/stereo/right/camera_info",
        "/tf",
        "/tf_static",
        "/ground_truth/depth",
    ]
    tf: dict[str, tuple[str, FloatArray]] = {}
    info: dict[str, CameraInfo] = {}
    pending: dict[str, dict[int, Image]] = {"left": {}, "right": {}}
    depth: dict[int, np.ndarray] = {}
    out: list[StereoSample] = []
    for topic, _, rec in read_records(path, topics):
        side = "left" if "/left/" in topic else "right" if "/right/" in topic else None
        if topic in ("/tf", "/tf_static"):
            for t in rec.transforms:
                tf[t.child_frame_id] = (t.parent_frame_id, _tf_matrix(t.translation_m, t.quat_wxyz))
        elif topic == "/ground_truth/depth":
            depth[rec.t_ns] = np.asarray(rec.pixels, np.float32)
        elif side and topic.endswith("camera_info"):
            info[side] = rec
        elif side:
            img = _decode(rec)
            pending[side][img.t_ns] = img
            other = pending["right" if side == "left" else "left"]
            if img.t_ns in other and "left" in info and "right" in info:
                left = pending["left"].pop(img.t_ns)
                right = pending["right"].pop(img.t_ns)
                root, T = _chain_to_root(left.frame_id, tf)
                if root == left.frame_id:  # no tf for the camera: assume a level one
                    root, T = "level_camera", LEVEL_CAMERA
                out.append(
                    StereoSample(
                        f"{Path(path).name}@{img.t_ns}",
                        img.t_ns,
                        left,
                        right,
                        info["left"],
                        info["right"],
                        T,
                        depth.get(img.t_ns),
                        root,
                    )
                )
                if len(out) >= max_frames:
                    break
    if not out:
        raise SunsyncError(
            f"bag {path} has no stereo pair with camera_info on /stereo/{{left,right}}/"
            "image_raw[/compressed] and /stereo/{left,right}/camera_info; record the "
            "'full' profile, or pass an image pair"
        )
    return out


def scenario_samples(name: str, max_frames: int, width_px: int = 640) -> list[StereoSample]:
    """Frames rendered by `sim.camera` over the scenario's ground (`sim.ground` detail on
    its DEM, `sim.rocks` at the tiles' density) in a 48 m square around the start,
    driving 0.5 m per frame toward the first goal, with true depth. The Sun is fixed
    behind the rover, 20 deg up (assumed: a tuning view, not a mission time)."""
    from sunsync.datasets.scenarios import load_scenario, load_terrain
    from sunsync.sim.camera import StereoRenderer, StereoRig, T_mast_cameras, camera_infos
    from sunsync.sim.ground import refine_ground
    from sunsync.sim.raycast import WorldScene, rock_meshes
    from sunsync.sim.rocks import scatter_rocks
    from sunsync.sim.texture import ProceduralTexture
    from sunsync.sim.tiles import TileSpec

    sc = load_scenario(name)
    dem = load_terrain(sc).dem
    sx, sy = sc.mission.start_xy_m
    gx, gy = sc.mission.goals_xy_m[0] if sc.mission.goals_xy_m else (sx + 1.0, sy)
    yaw = float(np.arctan2(gy - sy, gx - sx))
    spec = TileSpec()
    half_m, cell = 24.0, spec.cell_size_m
    n = round(2 * half_m / cell) + 1
    ground = refine_ground(dem, (sx - half_m, sy - half_m), (n, n), cell, sc.seed, spec.detail)
    rng = np.random.default_rng(sc.seed)
    rocks = scatter_rocks(
        ground,
        rng,
        spec.rock_density_per_m2,
        boulder_fraction=spec.boulder_fraction,
        keep_clear_xy_m=(sx, sy),
        keep_clear_radius_m=1.5,
    )
    scene = WorldScene.build(ground, rock_meshes(rocks))
    rig = StereoRig(width_px=width_px, height_px=width_px * 3 // 4)
    renderer = StereoRenderer(scene, rig, ProceduralTexture.seeded(rng), rng)
    li, ri = camera_infos(rig, 0)
    sun = np.array([-np.cos(yaw), -np.sin(yaw), np.tan(np.radians(20.0))])
    c, s = np.cos(yaw), np.sin(yaw)
    out = []
    for i in range(max_frames):
        x, y = sx + 0.5 * i * c, sy + 0.5 * i * s
        z = float(ground.elevation_at(np.array([x]), np.array([y]))[0])
        T_axle = np.eye(4)
        T_axle[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T_axle[:3, 3] = [x, y, z + sc.rover.geometry.wheel_radius_m]  # axle height
        T = T_axle @ T_mast_cameras(rig)[0]
        frame = renderer.render(i, T, sun, with_depth=True)
        assert frame.depth is not None
        out.append(
            StereoSample(f"{name}#{i}", i, frame.left, frame.right, li, ri, T, frame.depth.pixels)
        )
    return out


def load_source(
    source: list[str],
    max_frames: int,
    focal_px: float | None = None,
    baseline_m: float | None = None,
) -> list[StereoSample]:
    """SOURCE: two image paths, a folder holding a pair, a bag, or a scenario name."""
    if len(source) == 2:
        return pair_samples(Path(source[0]), Path(source[1]), focal_px, baseline_m)
    if len(source) != 1:
        raise SunsyncError("SOURCE is one bag, folder or scenario name, or two image paths")
    p = Path(source[0])
    if (
        p.is_dir()
        and not (p / "metadata.yaml").is_file()
        and not any(f.suffix in (".mcap", ".db3") for f in p.iterdir())
    ):
        return pair_samples(*_pair_in_folder(p), focal_px, baseline_m)
    if p.exists():
        return bag_samples(p, max_frames)
    from sunsync.datasets.scenarios import scenario_names

    if source[0] in scenario_names():
        return scenario_samples(source[0], max_frames)
    raise SunsyncError(
        f"SOURCE '{source[0]}' is not a file, folder or scenario; scenarios: {scenario_names()}"
    )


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


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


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
    if save is None and has_display():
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
