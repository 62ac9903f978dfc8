"""The stereo camera: calibration, exact depth, stereo-matchable texture, Sun
shading with shadows, and blinding when the Sun is in view."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sunsync.datasets.bags import PROFILES, BagWriter, read_records
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import SceneError, SensorConfigError
from sunsync.datasets.terrain import Dem, local_crs
from sunsync.sim.camera import (
    StereoRenderer,
    StereoRig,
    T_mast_cameras,
    camera_infos,
    camera_static_transforms,
    sun_in_view_cone,
)
from sunsync.sim.ground import refine_ground
from sunsync.sim.raycast import (
    OBSTACLE_GEOMETRY_ID,
    TERRAIN_GEOMETRY_ID,
    WorldScene,
    dem_mesh,
    rock_meshes,
)
from sunsync.sim.rocks import scatter_rocks
from sunsync.sim.texture import ProceduralTexture

CRS = local_crs(Body.EARTH, 75.36, -89.68).to_wkt()
T0 = 995_500_800 * 10**9  # 2001-07-19T00:00:00Z


def _flat_dem(size_m: float = 40.0, cell_m: float = 0.5, z_m: float = 0.0) -> Dem:
    n = int(size_m / cell_m) + 1
    return Dem(
        np.full((n, n), z_m), cell_m, (-size_m / 2, -size_m / 2), CRS, np.zeros((n, n), bool)
    )


def _box(centre: tuple[float, float, float], half: float) -> tuple[np.ndarray, np.ndarray]:
    """A cube as 8 vertices and 12 triangles."""
    c = np.asarray(centre)
    v = c + half * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tri = np.array([t for a, b, c_, d in faces for t in ((a, b, c_), (a, c_, d))])
    return v, tri


def _renderer(scene: WorldScene, rig: StereoRig, plain: bool = False) -> StereoRenderer:
    """`plain`: no read noise and a uniform albedo, so that shading alone sets the DN."""
    texture = ProceduralTexture.seeded(np.random.default_rng(7))
    if plain:
        rig = StereoRig(**{**rig.__dict__, "noise_dn": 0.0, "rock_albedo_scale": 1.0})
        texture = ProceduralTexture(texture.perm, low=0.5, high=0.5)
    return StereoRenderer(scene, rig, texture, np.random.default_rng(8))


def _pose_looking(origin: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """Optical frame at `origin` looking along `forward` (not vertical), image x right."""
    z = forward / np.linalg.norm(forward)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = origin
    return T


def test_camera_info_is_the_60_degree_pair_with_the_right_projection_offset() -> None:
    rig = StereoRig()
    left, right = camera_infos(rig, 5)
    fx = left.k[0]
    assert 2 * np.degrees(np.arctan(320 / fx)) == pytest.approx(60.0, abs=1e-9)
    assert (left.width_px, left.height_px) == (640, 480)
    assert right.p[3] == pytest.approx(-fx * 0.2, abs=1e-9)  # Tx = -fx B, B = 0.2 m
    assert left.p[3] == 0.0 and right.frame_id != left.frame_id


def test_rendered_depth_of_flat_ground_is_the_analytic_ray_plane_distance() -> None:
    rig = StereoRig(width_px=160, height_px=120)
    scene = WorldScene.build(_flat_dem())
    T_base = np.eye(4)
    T_base[2, 3] = 0.33  # front_axle at axle height above ground z = 0
    T_left = T_base @ T_mast_cameras(rig)[0]
    frame = _renderer(scene, rig).render(0, T_left, np.array([0.3, 0.2, 0.93]), with_depth=True)
    assert frame.depth is not None
    depth = frame.depth.pixels.astype(np.float64)
    # analytic: the ray c + s d (d with optical z = 1) meets z = 0 at s = -c_z / d_z
    cx, cy = rig.principal_point_px
    u, v = np.meshgrid(np.arange(160), np.arange(120))
    d_cam = np.stack([(u - cx) / rig.fx_px, (v - cy) / rig.fx_px, np.ones_like(u, float)], -1)
    d_map = d_cam @ T_left[:3, :3].T
    with np.errstate(divide="ignore"):
        s = -T_left[2, 3] / d_map[..., 2]
    ground = (d_map[..., 2] < 0) & (s < 19.0)  # rays that meet the plane inside the tile
    assert ground.mean() > 0.9  # pitched 30 deg down: nearly all pixels see the ground
    # float32 rays and hits: 1 mm is ~100x the float32 error at 20 m
    np.testing.assert_allclose(depth[ground], s[ground], atol=1e-3)
    # the camera sits 1.5 m above the ground (section 2.9)
    assert T_left[2, 3] == pytest.approx(1.5, abs=1e-9)


def test_sgbm_disparity_of_a_textured_wall_matches_fx_b_over_z() -> None:
    """A vertical textured wall 4 m ahead, seen square on: SGBM on the rendered pair
    gives the disparity fx B / Z of the projection model."""
    rig = StereoRig(width_px=320, height_px=240, pitch_down_rad=0.0)
    z_wall = 4.0
    wall = _box((z_wall + 50.0, 0.0, 1.5), 50.0)  # its near face is the plane x = 4
    scene = WorldScene(dem_mesh(_flat_dem(z_m=-5.0)), [wall], np.zeros(3))
    T_left = _pose_looking(np.array([0.0, 0.1, 1.5]), np.array([1.0, 0.0, 0.0]))
    frame = _renderer(scene, rig).render(0, T_left, np.array([-0.6, 0.3, 0.74]), True)
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=48, blockSize=7, P1=8 * 49, P2=32 * 49, uniquenessRatio=5
    )
    disp = sgbm.compute(frame.left.pixels, frame.right.pixels).astype(np.float64) / 16.0
    expected = rig.fx_px * rig.baseline_m / z_wall
    valid = disp[20:-20, 60:-20] > 0
    assert valid.mean() > 0.9  # the texture is rich enough to match nearly everywhere
    # SGBM's subpixel interpolation is good to a few tenths of a pixel on clean texture
    assert np.median(disp[20:-20, 60:-20][valid]) == pytest.approx(expected, abs=0.25)
    assert np.mean(np.abs(disp[20:-20, 60:-20][valid] - expected) < 1.0) > 0.95


def test_a_rock_casts_a_shadow_and_shadowed_ground_is_darker() -> None:
    rig = StereoRig(width_px=160, height_px=120, pitch_down_rad=np.pi / 2 - 1e-3)
    rock = _box((0.0, 0.0, 0.25), 0.25)
    scene = WorldScene.build(_flat_dem(), [rock])
    sun = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)  # 45 deg from the east: shadow to the west
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # looking down
    T[:3, 3] = (0.0, 0.0, 6.0)
    frame = _renderer(scene, rig, plain=True).render(0, T, sun, with_depth=True)
    # rays to the ground 0.6 m west and 0.6 m east of the rock's centre
    hits = scene.cast(T[:3, 3], np.array([[-0.1, 0.0, -1.0], [0.1, 0.0, -1.0]]))
    lit = scene.sunlit(hits.points_m, hits.normals, sun)
    assert lit.tolist() == [False, True]  # the 0.5 m rock shadows x in (-0.75, -0.25)
    # in the image (v grows westward, u southward): shadowed ground gets only the ambient
    img = frame.left.pixels.astype(float)
    f = rig.fx_px
    cx, cy = rig.principal_point_px
    cols = slice(int(cx - 0.15 / 6 * f), int(cx + 0.15 / 6 * f) + 1)  # |y| < 0.15 m

    def band(x0: float, x1: float) -> np.ndarray:  # ground x in (x0, x1), from the depth 6 m
        return img[int(cy - x1 / 6 * f) + 1 : int(cy - x0 / 6 * f), cols]

    ratio = band(-0.7, -0.35).mean() / band(0.35, 0.7).mean()
    ambient = rig.ambient / (rig.ambient + (1 - rig.ambient) * sun[2])
    # uniform albedo, no noise: the ratio is exact but for uint8 rounding (1 DN in ~45)
    assert ratio == pytest.approx(ambient, rel=0.03)


def test_sun_in_the_view_cone_blinds_the_pair() -> None:
    rig = StereoRig(width_px=160, height_px=120, pitch_down_rad=0.0)
    scene = WorldScene.build(_flat_dem())
    T = _pose_looking(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.0, -0.1]))
    low_sun_ahead = np.array([np.cos(0.1), 0.0, np.sin(0.1)])
    sun_behind = np.array([-np.cos(0.3), 0.0, np.sin(0.3)])
    r = _renderer(scene, rig)
    blinded = r.render(0, T, low_sun_ahead)
    clear = r.render(0, T, sun_behind)
    assert sun_in_view_cone(rig, T, low_sun_ahead) and not sun_in_view_cone(rig, T, sun_behind)
    assert blinded.blinded and not clear.blinded
    assert (blinded.left.pixels == 255).mean() > 0.05  # a saturated bloom
    assert (clear.left.pixels == 255).mean() < 0.01
    # a Sun hidden behind a ridge does not blind
    ridge = _box((5.0, 0.0, 2.0), 2.0)
    hidden = _renderer(WorldScene.build(_flat_dem(), [ridge]), rig).render(0, T, low_sun_ahead)
    assert not hidden.blinded
    # an injected blinding fault blooms the frame whatever the Sun
    forced = r.render(0, T, sun_behind, force_blinded=True)
    assert forced.blinded and (forced.left.pixels == 255).mean() > 0.05


def test_renders_are_reproducible_and_the_texture_is_the_same_in_both_views() -> None:
    rig = StereoRig(width_px=96, height_px=72)
    scene = WorldScene.build(_flat_dem())
    T = np.eye(4)
    T[2, 3] = 0.33
    T = T @ T_mast_cameras(rig)[0]
    sun = np.array([0.2, 0.4, 0.89])
    a = _renderer(scene, rig).render(3, T, sun)
    b = _renderer(scene, rig).render(3, T, sun)
    assert a.left == b.left and a.right == b.right
    tex = ProceduralTexture.seeded(np.random.default_rng(7))
    p = np.random.default_rng(0).uniform(-5, 5, (100, 3))
    assert np.array_equal(tex.noise(p), tex.noise(p.copy()))
    assert tex.noise(p).std() > 0.15  # contrast across the albedo range


def test_the_physics_worlds_rocks_render_and_the_frame_records_write_to_a_bag(
    tmp_path: Path,
) -> None:
    dem = _flat_dem(size_m=20.0, cell_m=0.25)
    rocks = scatter_rocks(dem, np.random.default_rng(3), 2.0, boulder_fraction=0.05)
    scene = WorldScene.build(dem, rock_meshes(rocks))
    assert scene.n_triangles == 2 * 80 * 80 + sum(
        len(rocks.triangles(i)) for i in range(len(rocks))
    )
    # straight down onto each of the ten tallest rocks' centres: the ray meets the rock,
    # near its top: above half its height, below its top plus 2 cm (hull jitter)
    tall = np.argsort(rocks.heights_m)[-10:]
    top = rocks.centres_m[tall] + [0.0, 0.0, 5.0]
    hits = scene.cast(top, np.array([0.0, 0.0, -1.0]))
    assert np.all(hits.geometry_ids == OBSTACLE_GEOMETRY_ID)
    top_m = 5.0 - hits.t
    assert np.all((top_m > 0.5 * rocks.heights_m[tall]) & (top_m <= rocks.heights_m[tall] + 0.02))
    rig = StereoRig(width_px=64, height_px=48)
    T = np.eye(4)
    T[2, 3] = 0.33
    frame = _renderer(scene, rig).render(
        T0,
        T @ T_mast_cameras(rig)[0],
        np.array([0.5, 0.1, 0.86]),
        with_depth=True,
    )
    records, blinded = _renderer(scene, rig).records(
        T0, T, np.array([0.5, 0.1, 0.86]), with_depth=True
    )
    assert not blinded
    assert [t for t, _ in records] == [
        "/stereo/left/image_raw",
        "/stereo/right/image_raw",
        "/stereo/left/camera_info",
        "/stereo/right/camera_info",
        "/ground_truth/depth",
    ]
    assert records[0][1] == frame.left  # same seeds: records() renders the same pair
    with BagWriter(tmp_path / "bag", profile=PROFILES["full"]) as bag:
        for topic, record in records:
            bag.write(topic, record)
    back = {t: r for t, _, r in read_records(tmp_path / "bag")}
    assert back == dict(records)


def test_sgbm_on_rendered_rocky_ground_recovers_the_true_disparity() -> None:
    """The pair as the robot sees it, over rover-scale ground with rocks: SGBM's
    disparity agrees with fx B / depth of the exact depth image almost everywhere."""
    ground = refine_ground(_flat_dem(), (-15.0, -15.0), (201, 201), 0.15, seed=5)
    rocks = scatter_rocks(ground, np.random.default_rng(5), 0.5, boulder_fraction=0.02)
    scene = WorldScene.build(ground, rock_meshes(rocks))
    rig = StereoRig(width_px=320, height_px=240)
    T = np.eye(4)
    T[2, 3] = float(ground.elevation_at(0.0, 0.0)) + 0.33
    frame = _renderer(scene, rig).render(
        T0, T @ T_mast_cameras(rig)[0], np.array([0.6, 0.5, 0.62]), True
    )
    n_disp = 64
    sgbm = cv2.StereoSGBM_create(0, n_disp, 7, P1=8 * 49, P2=32 * 49, uniquenessRatio=5)
    disp = sgbm.compute(frame.left.pixels, frame.right.pixels).astype(np.float64) / 16.0
    assert frame.depth is not None
    truth = rig.fx_px * rig.baseline_m / frame.depth.pixels.astype(np.float64)
    usable = np.isfinite(truth) & (np.arange(320)[None, :] >= n_disp)  # SGBM's left margin
    valid = usable & (disp > 0)
    assert valid.sum() / usable.sum() > 0.9
    err = np.abs(disp[valid] - truth[valid])
    # measured: 0.15 px median on this kind of scene; 0.5 px is a loose bound on SGBM's
    # sub-pixel error on well-textured surfaces
    assert np.median(err) < 0.5 and np.mean(err < 1.0) > 0.95


def test_a_scene_over_several_tiles_is_seamless() -> None:
    """Two abutting tiles of a tilted plane as one scene: depth across the seam is the
    analytic one and both tiles count as terrain."""

    def tile(x0: float) -> Dem:
        n = 41
        x = x0 + 0.25 * np.arange(n)
        z = np.tile(0.1 * x, (n, 1))  # z = 0.1 x, continuous across the seam at x = 10
        return Dem(z, 0.25, (x0, -5.0), CRS, np.zeros((n, n), bool))

    scene = WorldScene.from_tiles([tile(0.0), tile(10.0)])
    x = np.array([2.0, 9.9, 10.1, 18.0])
    hits = scene.cast(np.column_stack([x, np.zeros(4), np.full(4, 5.0)]), np.array([0, 0, -1.0]))
    np.testing.assert_allclose(hits.t, 5.0 - 0.1 * x, atol=1e-4)  # float32 at 20 m: 2 um
    assert np.all(hits.geometry_ids == TERRAIN_GEOMETRY_ID)


def test_bad_rigs_and_meshes_are_refused() -> None:
    with pytest.raises(SensorConfigError, match="hfov_rad"):
        StereoRig(hfov_rad=4.0)
    v, tri = _box((0.0, 0.0, 0.0), 1.0)
    with pytest.raises(SceneError, match="index vertices"):
        WorldScene.build(_flat_dem(), [(v[:4], tri)])


def test_static_transforms_put_the_pair_on_the_mast_looking_30_degrees_down() -> None:
    left, right = camera_static_transforms(StereoRig(), 7)
    assert (left.parent_frame_id, left.child_frame_id) == ("front_axle", "stereo_left_optical")
    np.testing.assert_allclose(left.translation_m, (0.0, 0.1, 1.17), atol=1e-12)
    np.testing.assert_allclose(right.translation_m, (0.0, -0.1, 1.17), atol=1e-12)
    z_optical = Rotation.from_quat(left.quat_wxyz, scalar_first=True).apply([0.0, 0.0, 1.0])
    # optical z forward and 30 deg below the horizon; optical x (image right) is -y (right)
    np.testing.assert_allclose(z_optical, (np.cos(np.pi / 6), 0.0, -np.sin(np.pi / 6)), atol=1e-12)
    x_optical = Rotation.from_quat(left.quat_wxyz, scalar_first=True).apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(x_optical, (0.0, -1.0, 0.0), atol=1e-12)
