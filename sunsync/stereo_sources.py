"""The sources `sunsync stereo tune` reads stereo from: a bag (the contract's stereo
topics, with the pose from /tf and true depth when recorded), a left/right image pair
(two files, or a folder with left*/right* or im0/im1 and a Middlebury calib.txt), or an
embedded scenario (rendered by `sim.camera` over the scenario's terrain at the start,
with true depth). Each becomes a list of `StereoSample`s."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from sunsync.datasets.errors import BagFormatError, SunsyncError
from sunsync.datasets.records import CameraInfo, Image, ImageEncoding

FloatArray = NDArray[np.float64]
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp", ".tif", ".tiff")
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
