"""Hyperion's stereo pair: a pinhole model of the two cameras on the sensor mast, their
calibration as `CameraInfo`, and a ray-cast renderer over a tile's `WorldScene`.

Section 2.9 gives 60 deg cameras on a 20 cm baseline, 1.5 m above the ground on the
steered front axle (section 2.1); ARCHITECTURE.md pitches them down about 30 deg
(*assumed*) so that flat ground from about 1 m to 10 m is in view. The cameras were
Sony DFW-V500 (section 2.5, 640 x 480 grey).

Rendering, per camera: one primary ray per pixel centre (directions with optical
z = 1, so the hit parameter *is* the z-depth), procedural albedo at the hit point
(`sim.texture`), Lambert shading with the hit normal and a shadow ray to the Sun, plus
an ambient sky term, with an auto-exposure that keeps level ground at the same grey
whatever the Sun's height; misses see the sky. When the Sun stands inside the view cone (or
within `blinding_margin_rad` of it) and is not hidden by terrain, a bloom around its
image saturates the frame and the frame is flagged blinded: section 3's "stereo camera
blinding from the Sun directly ahead" on Devon Island.

Rays are cast for every 4th pixel (rows and columns) of both cameras, in one batch,
and the pixels between take their neighbours' triangles and shadows where those agree,
level by level (`sim.ray_reuse`: depth stays the exact ray-triangle parameter; about a
third of the rays). Render time scales with pixels (rays, texture per hit) and only
logarithmically with triangles (Embree's BVH); `benchmarks/render_stereo.py` measures
it against one primary and one shadow ray per pixel (`ray_reuse=False`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.errors import SensorConfigError
from sunsync.datasets.records import CameraInfo, Image, ImageEncoding, TransformStamped
from sunsync.sim import ray_reuse as reuse
from sunsync.sim.raycast import SHADOW_OFFSET_M, TERRAIN_GEOMETRY_ID, WorldScene
from sunsync.sim.texture import ProceduralTexture, fbm_at

FloatArray = NDArray[np.float64]

LEFT_FRAME = "stereo_left_optical"
RIGHT_FRAME = "stereo_right_optical"
MAST_FRAME = "front_axle"


@dataclass(frozen=True)
class StereoRig:
    """Geometry and optics of the pair. The mast height above the front_axle frame is
    1.5 m above ground (section 2.9) minus the 0.33 m axle height (the *assumed* wheel
    radius of the scenarios)."""

    width_px: int = 640
    height_px: int = 480
    hfov_rad: float = float(np.deg2rad(60.0))  # section 2.9
    baseline_m: float = 0.20  # section 2.9
    mast_xyz_m: tuple[float, float, float] = (0.0, 0.0, 1.17)  # midpoint, in front_axle
    pitch_down_rad: float = float(np.deg2rad(30.0))  # ARCHITECTURE.md, assumed
    blinding_margin_rad: float = float(np.deg2rad(5.0))  # flare from just outside (assumed)
    ambient: float = 0.25  # sky light as a fraction of full Sun on a normal surface (assumed)
    exposure_dn: float = 280.0  # DN of albedo 1 on level ground (auto-exposure, assumed)
    sky_dn: float = 190.0  # a bright polar sky
    rock_albedo_scale: float = 0.75  # rocks darker than the soil (assumed)
    noise_dn: float = 1.0  # read noise, DN rms
    bloom_radius_px: float = 0.08  # fraction of the width: the core that saturates

    def __post_init__(self) -> None:
        if self.width_px < 8 or self.height_px < 8:
            raise SensorConfigError(
                f"StereoRig size {self.width_px} x {self.height_px} px is too small; "
                f"use at least 8 x 8 (the default is 640 x 480)"
            )
        if not 0.0 < self.hfov_rad < np.pi:
            raise SensorConfigError(f"StereoRig.hfov_rad={self.hfov_rad} must be in (0, pi)")
        if self.baseline_m <= 0.0:
            raise SensorConfigError(f"StereoRig.baseline_m={self.baseline_m} must be > 0")

    @property
    def fx_px(self) -> float:
        """Focal length in pixels; square pixels, so fy = fx."""
        return self.width_px / 2.0 / float(np.tan(self.hfov_rad / 2.0))

    @property
    def principal_point_px(self) -> tuple[float, float]:
        """(cx, cy) at the image centre, pixel centres at integer coordinates."""
        return (self.width_px - 1) / 2.0, (self.height_px - 1) / 2.0

    def k(self) -> FloatArray:
        cx, cy = self.principal_point_px
        f = self.fx_px
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def camera_infos(rig: StereoRig, t_ns: int) -> tuple[CameraInfo, CameraInfo]:
    """Left and right calibration of the ideal rectified pair: no distortion, identity
    rectification, and the right P carrying Tx = -fx * B (sensor_msgs/CameraInfo)."""
    k = rig.k()
    p_left = np.hstack([k, np.zeros((3, 1))])
    p_right = p_left.copy()
    p_right[0, 3] = -rig.fx_px * rig.baseline_m

    def info(frame: str, p: FloatArray) -> CameraInfo:
        return CameraInfo(
            t_ns,
            frame,
            rig.width_px,
            rig.height_px,
            "plumb_bob",
            (0.0,) * 5,
            tuple(float(v) for v in k.ravel()),
            tuple(float(v) for v in np.eye(3).ravel()),
            tuple(float(v) for v in p.ravel()),
        )

    return info(LEFT_FRAME, p_left), info(RIGHT_FRAME, p_right)


def R_mast_optical(pitch_down_rad: float) -> FloatArray:
    """Rotation mapping optical coordinates (z forward, x right, y down) into the mast
    frame (x forward, y left, z up), pitched down by `pitch_down_rad`."""
    level = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    c, s = np.cos(pitch_down_rad), np.sin(pitch_down_rad)
    pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # about y: x tips down
    return np.asarray(pitch @ level)


def T_mast_cameras(rig: StereoRig) -> tuple[FloatArray, FloatArray]:
    """4 x 4 poses of the left and right optical frames in front_axle; left is at
    +B/2 along y (left), so the right camera sits +B along the left's optical x."""
    R = R_mast_optical(rig.pitch_down_rad)
    mid = np.asarray(rig.mast_xyz_m, dtype=np.float64)
    out = []
    for side in (+1.0, -1.0):
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = mid + side * np.array([0.0, rig.baseline_m / 2.0, 0.0])
        out.append(T)
    return out[0], out[1]


def camera_static_transforms(rig: StereoRig, t_ns: int) -> tuple[TransformStamped, ...]:
    """front_axle -> stereo optical frames, for `/tf_static`."""
    out = []
    for frame, T in zip((LEFT_FRAME, RIGHT_FRAME), T_mast_cameras(rig), strict=True):
        q = Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True)
        out.append(
            TransformStamped(
                t_ns,
                MAST_FRAME,
                frame,
                (float(T[0, 3]), float(T[1, 3]), float(T[2, 3])),
                (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
            )
        )
    return tuple(out)


def sun_image_px(
    rig: StereoRig, T_map_camera: FloatArray, sun_enu: FloatArray
) -> tuple[float, float] | None:
    """Where the Sun projects in the image (u, v) px, or None when it is behind."""
    s_cam = T_map_camera[:3, :3].T @ np.asarray(sun_enu, dtype=np.float64)
    if s_cam[2] <= 1e-9:
        return None
    cx, cy = rig.principal_point_px
    f = rig.fx_px
    return float(cx + f * s_cam[0] / s_cam[2]), float(cy + f * s_cam[1] / s_cam[2])


def sun_in_view_cone(rig: StereoRig, T_map_camera: FloatArray, sun_enu: FloatArray) -> bool:
    """The Sun is inside the image, or within `blinding_margin_rad` of its edge."""
    s_cam = T_map_camera[:3, :3].T @ np.asarray(sun_enu, dtype=np.float64)
    if s_cam[2] <= 0.0:
        return False
    half_w = rig.hfov_rad / 2.0
    half_h = float(np.arctan((rig.height_px / 2.0) / rig.fx_px))
    az = float(np.arctan2(s_cam[0], s_cam[2]))
    el = float(np.arctan2(s_cam[1], s_cam[2]))
    m = rig.blinding_margin_rad
    return abs(az) <= half_w + m and abs(el) <= half_h + m


@dataclass(frozen=True, eq=False)
class StereoFrame:
    """One rendered pair. `depth` is the left camera's z-depth (32FC1, m; +inf where
    the ray sees sky) when asked for; `blinded` says the Sun saturated the frame."""

    left: Image
    right: Image
    depth: Image | None
    blinded: bool


@njit(cache=True)
def _surface(
    t: NDArray[np.float32],
    normals: NDArray[np.float32],
    ids: NDArray[np.uint32],
    rays: NDArray[np.float32],
    origin_m: FloatArray,
    sun: FloatArray,
    perm: NDArray[np.int64],
    lattice: FloatArray,
    inv_wavelength: FloatArray,
    weight: FloatArray,
    albedo_low: float,
    albedo_high: float,
    rock_scale: float,
    pixel_rad: float,
    shadow_rays: NDArray[np.float32],
) -> tuple[FloatArray, FloatArray]:
    """Per ray: albedo at the hit (NaN on a miss; texture band-limited to the pixel's
    footprint, range x `pixel_rad`) and the cosine of the Sun on the hit normal turned
    toward the camera (0 when it faces away). For every hit facing the Sun, writes its
    shadow ray (from just off the surface toward it) into the ray's row of
    `shadow_rays`."""
    n = t.shape[0]
    albedo = np.full(n, np.nan)
    cos_sun = np.zeros(n)
    for k in range(n):
        if not np.isfinite(t[k]):
            continue
        dx, dy, dz = rays[k, 3], rays[k, 4], rays[k, 5]
        px = rays[k, 0] + t[k] * dx
        py = rays[k, 1] + t[k] * dy
        pz = rays[k, 2] + t[k] * dz
        nx, ny, nz = normals[k, 0], normals[k, 1], normals[k, 2]
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        if nx * dx + ny * dy + nz * dz > 0.0:
            norm = -norm
        nx, ny, nz = nx / norm, ny / norm, nz / norm
        footprint = t[k] * np.sqrt(dx * dx + dy * dy + dz * dz) * pixel_rad
        a = fbm_at(
            px + origin_m[0],
            py + origin_m[1],
            pz + origin_m[2],
            perm,
            lattice,
            inv_wavelength,
            weight,
            footprint,
        )
        a = albedo_low + (albedo_high - albedo_low) * a
        albedo[k] = a if ids[k] == TERRAIN_GEOMETRY_ID else a * rock_scale
        c = nx * sun[0] + ny * sun[1] + nz * sun[2]
        if c > 0.0:
            cos_sun[k] = c
            shadow_rays[k, 0] = px + SHADOW_OFFSET_M * nx
            shadow_rays[k, 1] = py + SHADOW_OFFSET_M * ny
            shadow_rays[k, 2] = pz + SHADOW_OFFSET_M * nz
            shadow_rays[k, 3] = sun[0]
            shadow_rays[k, 4] = sun[1]
            shadow_rays[k, 5] = sun[2]
    return albedo, cos_sun


@njit(cache=True)
def _fill_rays(
    dirs_cam: FloatArray,
    R: FloatArray,
    origins_local: FloatArray,
    out: NDArray[np.float32],
) -> None:
    """Primary rays of each camera c (origin `origins_local[c]`, directions R d) into
    `out` (C, N, 6), in place: the renderer's reused buffer."""
    for k in range(dirs_cam.shape[0]):
        x, y, z = dirs_cam[k, 0], dirs_cam[k, 1], dirs_cam[k, 2]
        wx = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z
        wy = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z
        wz = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z
        for c in range(origins_local.shape[0]):
            out[c, k, 0] = origins_local[c, 0]
            out[c, k, 1] = origins_local[c, 1]
            out[c, k, 2] = origins_local[c, 2]
            out[c, k, 3] = wx
            out[c, k, 4] = wy
            out[c, k, 5] = wz


@njit(cache=True)
def _expose(
    albedo: FloatArray,
    direct: FloatArray,
    extra_dn: NDArray[np.float32],
    ambient: float,
    gain_dn: float,
    sky_dn: float,
) -> NDArray[np.uint8]:
    """mono8 pixels: gain x albedo x (ambient + (1 - ambient) x direct), the sky where
    the ray missed, plus noise and glare, rounded and clipped to 0..255."""
    out = np.empty(albedo.shape[0], dtype=np.uint8)
    for k in range(albedo.shape[0]):
        a = albedo[k]
        dn = sky_dn if np.isnan(a) else gain_dn * a * (ambient + (1.0 - ambient) * direct[k])
        out[k] = np.uint8(min(max(np.rint(dn + extra_dn[k]), 0.0), 255.0))
    return out


class StereoRenderer:
    """Renders the pair over one tile's scene; build it once per tile and call
    `render` per frame (ray directions and buffers are allocated once).

    `ray_reuse` (default) casts the rays of a coarse grid of pixels and fills the rest
    from them where they agree (`sim.ray_reuse`, about 3x fewer rays); False casts one
    primary and one shadow ray per pixel (the reference)."""

    def __init__(
        self,
        scene: WorldScene,
        rig: StereoRig,
        texture: ProceduralTexture,
        rng: np.random.Generator,
        ray_reuse: bool = True,
    ) -> None:
        self.scene = scene
        self.rig = rig
        self.texture = texture
        self.rng = rng
        self.ray_reuse = ray_reuse
        cx, cy = rig.principal_point_px
        u, v = np.meshgrid(np.arange(rig.width_px), np.arange(rig.height_px), indexing="xy")
        f = rig.fx_px
        # optical-frame directions with z = 1: a hit's ray parameter is its z-depth
        dirs = np.stack([(u - cx) / f, (v - cy) / f, np.ones_like(u, float)], -1)
        self._dirs_cam = dirs.reshape(-1, 3)
        self._uv = np.stack([u, v], axis=-1).astype(np.float64)
        n = rig.width_px * rig.height_px
        self._rays = np.empty((2, n, 6), dtype=np.float32)  # left then right
        self._shadow = np.empty((2 * n, 6), dtype=np.float32)  # per pixel, if facing
        self._batch = np.empty((2 * n, 6), dtype=np.float32)  # rays gathered for a cast
        self._index = np.empty(2 * n, dtype=np.int64)
        # ray reuse, per level (every pixel, every 2nd, 4th, ...): rays and hits
        self._levels: list[tuple[np.ndarray, ...]] = []
        h, w = rig.height_px, rig.width_px
        for level in range(reuse.LEVELS + 1 if ray_reuse else 0):
            shape = (2, h, w)
            self._levels.append(
                (
                    self._rays.reshape(*shape, 6)
                    if level == 0
                    else np.empty((*shape, 6), np.float32),
                    np.empty(shape, np.float32),  # t
                    np.empty((*shape, 3), np.float32),  # normals
                    np.empty(shape, np.uint32),  # geometry ids
                    np.empty(shape, np.uint32),  # triangle within the geometry
                )
            )
            h, w = (h + 1) // 2, (w + 1) // 2
        self._mesh = reuse.combined_mesh(scene.local_meshes) if ray_reuse else None
        self._T_mast_left = T_mast_cameras(rig)[0]
        self._half_vfov = float(np.arctan((rig.height_px / 2.0) / f))

    def render(
        self,
        t_ns: int,
        T_map_left: FloatArray,
        sun_enu: FloatArray,
        with_depth: bool = False,
        force_blinded: bool = False,
    ) -> StereoFrame:
        """Both images at `t_ns` for the left camera's pose in map (4 x 4); the right
        camera is B along the left's optical x. Both cameras' rays go to the scene as
        one batch, and the shadow rays of both as another. `force_blinded` (an injected
        `stereo_blinded` fault) blooms the frame as if the Sun stood at the top centre."""
        rig = self.rig
        T_left = np.asarray(T_map_left, dtype=np.float64)
        R = T_left[:3, :3]
        sun = np.asarray(sun_enu, dtype=np.float64)
        sun = sun / np.linalg.norm(sun)
        local = T_left[:3, 3] - self.scene.origin_m
        _fill_rays(
            self._dirs_cam, R, np.stack([local, local + R[:, 0] * rig.baseline_m]), self._rays
        )
        rays = self._rays.reshape(-1, 6)
        if self.ray_reuse:
            t, normals, ids = self._primary_reused()
        else:
            t, normals, ids = self.scene.cast_local(rays)
        tex = self.texture
        albedo, cos_sun = _surface(
            t,
            normals,
            ids,
            rays,
            self.scene.origin_m,
            sun if sun[2] > 0.0 else np.zeros(3),
            tex.perm,
            tex.lattice,
            tex.inv_wavelength,
            tex.weight,
            tex.low,
            tex.high,
            rig.rock_albedo_scale,
            1.0 / rig.fx_px,
            self._shadow,
        )
        if self.ray_reuse:
            self._shadows_reused(cos_sun)
        else:
            facing = np.flatnonzero(cos_sun > 0.0)
            cos_sun[facing[self.scene.occluded_local(self._shadow[facing])]] = 0.0
        # auto-exposure: level ground of albedo 1 reads exposure_dn under a Sun 30 deg
        # high or higher; under a lower Sun the ground darkens (slopes facing it do not)
        level = rig.ambient + (1.0 - rig.ambient) * max(float(sun[2]), 0.5)
        extra = rig.noise_dn * self.rng.standard_normal((2, *self._uv.shape[:2]), np.float32)
        natural = self._blinded(T_left, sun)
        if natural or force_blinded:
            glare_dir = sun if natural else R @ np.array([0.0, -np.tan(self._half_vfov), 1.0])
            extra += self._bloom(T_left, glare_dir / np.linalg.norm(glare_dir))[None]
        pixels = _expose(
            albedo, cos_sun, extra.ravel(), rig.ambient, rig.exposure_dn / level, rig.sky_dn
        ).reshape(extra.shape)
        depth = None
        if with_depth:
            z = t[: rig.width_px * rig.height_px].reshape(rig.height_px, rig.width_px)
            depth = Image(t_ns, LEFT_FRAME, ImageEncoding.DEPTH_32FC1, z.astype(np.float32))
        return StereoFrame(
            Image(t_ns, LEFT_FRAME, ImageEncoding.MONO8, pixels[0]),
            Image(t_ns, RIGHT_FRAME, ImageEncoding.MONO8, pixels[1]),
            depth,
            natural or force_blinded,
        )

    def _cast_listed(self, rays: NDArray[np.float32], n: int) -> NDArray[np.int64]:
        """Gathers rays[self._index[:n]] into the batch buffer; returns those indices."""
        reuse.gather_rays(rays, self._index, n, self._batch)
        return self._index[:n]

    def _primary_reused(
        self,
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.uint32]]:
        """Primary hits of every pixel of both cameras (flat t, normals, ids): rays cast
        on the coarsest level, each finer level filled from the one above and cast
        where it cannot be (`sim.ray_reuse`)."""
        assert self._mesh is not None
        vertices, triangles, obstacle_offset = self._mesh
        for fine, coarse in zip(self._levels[:-1], self._levels[1:], strict=True):
            reuse.coarse_rays(fine[0], coarse[0])
        rays, *above = self._levels[-1]
        self._scatter_cast(rays.reshape(-1, 6), above, None)
        for rays, *hits in reversed(self._levels[:-1]):
            t_c, n_c, g_c, p_c = above
            t, normals, ids, prims = hits
            m = reuse.fill_primary(
                rays,
                t_c,
                n_c,
                g_c,
                p_c,
                vertices,
                triangles,
                obstacle_offset,
                t,
                normals,
                ids,
                prims,
                self._index,
            )
            if m:
                index = self._cast_listed(rays.reshape(-1, 6), m)
                self._scatter_cast(self._batch[:m], hits, index)
            above = hits
        t, normals, ids, _ = above
        return t.reshape(-1), normals.reshape(-1, 3), ids.reshape(-1)

    def _scatter_cast(
        self,
        rays: NDArray[np.float32],
        hits: list[np.ndarray],
        index: NDArray[np.int64] | None,
    ) -> None:
        """Casts rays (N, 6) and writes t, normal, geometry and triangle ids into the
        level's hit images `hits`, at the flat pixels `index` (None: all, in order)."""
        answers = self.scene.cast_local_triangles(rays)
        for out, answer in zip(hits, answers, strict=True):
            flat = out.reshape(-1, *out.shape[3:])
            if index is None:
                flat[:] = answer
            else:
                flat[index] = answer

    def _shadows_reused(self, cos_sun: FloatArray) -> None:
        """Zeroes cos_sun (flat, both cameras) where the hit is in shadow: shadow rays
        on the coarsest level, then each finer level filled from the one above and cast
        where it cannot be (`sim.ray_reuse`)."""
        image = cos_sun.reshape(2, self.rig.height_px, self.rig.width_px)
        t = self._levels[0][1]
        facing = image > 0.0
        step = 2**reuse.LEVELS
        top = facing[:, ::step, ::step]
        shadowed = self._cast_shadows(cos_sun, np.flatnonzero(top), top.shape, step)
        lit = np.full(top.shape, -1, dtype=np.int8)
        lit[top] = ~shadowed
        while step > 1:
            step //= 2
            sub = image[:, ::step, ::step]  # a view: fill_shadows writes through
            m = reuse.fill_shadows(sub, lit, t[:, ::step, ::step], self._index)
            self._cast_shadows(cos_sun, self._index[:m].copy(), sub.shape, step)
            if step > 1:
                lit = np.where(facing[:, ::step, ::step], sub > 0.0, -1).astype(np.int8)

    def _cast_shadows(
        self,
        cos_sun: FloatArray,
        index: NDArray[np.int64],
        shape: tuple[int, ...],
        step: int,
    ) -> NDArray[np.bool_]:
        """Shadow rays of the pixels `index` (flat in `shape`, the (2, h, w) grid of
        every `step`-th pixel); zeroes cos_sun (flat, full size) where they are
        occluded and returns which are."""
        k, r, c = np.unravel_index(index, shape)
        w = self.rig.width_px
        self._index[: len(index)] = (k * self.rig.height_px + r * step) * w + c * step
        full = self._cast_listed(self._shadow, len(index))
        shadowed = self.scene.occluded_local(self._batch[: len(index)])
        cos_sun[full[shadowed]] = 0.0
        return shadowed

    def records(
        self,
        t_ns: int,
        T_map_front_axle: FloatArray,
        sun_enu: FloatArray,
        with_depth: bool = False,
        force_blinded: bool = False,
    ) -> tuple[list[tuple[str, object]], bool]:
        """The contract's stereo records for the front axle's pose in map (4 x 4): both
        images, both camera_info, and `/ground_truth/depth` when asked; and whether the
        frame is blinded."""
        T_left = np.asarray(T_map_front_axle, dtype=np.float64) @ self._T_mast_left
        frame = self.render(t_ns, T_left, sun_enu, with_depth, force_blinded)
        left_info, right_info = camera_infos(self.rig, t_ns)
        out: list[tuple[str, object]] = [
            ("/stereo/left/image_raw", frame.left),
            ("/stereo/right/image_raw", frame.right),
            ("/stereo/left/camera_info", left_info),
            ("/stereo/right/camera_info", right_info),
        ]
        if frame.depth is not None:
            out.append(("/ground_truth/depth", frame.depth))
        return out, frame.blinded

    def _blinded(self, T_map_camera: FloatArray, sun: FloatArray) -> bool:
        if sun[2] <= 0.0 or not sun_in_view_cone(self.rig, T_map_camera, sun):
            return False
        hidden = self.scene.occluded(T_map_camera[:3, 3], sun)
        return not bool(hidden)

    def _bloom(self, T_map_camera: FloatArray, sun: FloatArray) -> FloatArray:
        """Glare around the Sun's image (which may lie just outside the frame):
        saturating inside the bloom core, falling off as 1 / (1 + (r / r0)^2) beyond
        it (veiling glare over the whole frame)."""
        rig = self.rig
        uv = sun_image_px(rig, T_map_camera, sun)
        if uv is None:  # never: a blinding Sun is in front (view cone or forced)
            return np.zeros(self._uv.shape[:2])
        r0 = rig.bloom_radius_px * rig.width_px
        r2 = (self._uv[..., 0] - uv[0]) ** 2 + (self._uv[..., 1] - uv[1]) ** 2
        return np.asarray(4.0 * 255.0 / (1.0 + r2 / r0**2))
