"""Multi-level ray sampling (`sim.ray_reuse`): the triangle test against a slow
reference, and renders with reuse against one ray per pixel."""

import numpy as np
import pytest
from sunsync.datasets.bodies import Body
from sunsync.datasets.terrain import Dem, local_crs
from sunsync.sim import ray_reuse
from sunsync.sim.camera import StereoRenderer, StereoRig, T_mast_cameras
from sunsync.sim.ground import refine_ground
from sunsync.sim.raycast import WorldScene, rock_meshes
from sunsync.sim.rocks import scatter_rocks
from sunsync.sim.texture import ProceduralTexture

CRS = local_crs(Body.EARTH, 75.36, -89.68).to_wkt()


def _slow_triangle_t(o: np.ndarray, d: np.ndarray, tri: np.ndarray) -> float:
    """Ray-plane parameter, then the barycentric coordinates of the hit by a 3 x 3 solve."""
    a, b, c = tri
    n = np.cross(b - a, c - a)
    if abs(n @ d) < 1e-12:
        return np.inf
    t = n @ (a - o) / (n @ d)
    p = o + t * d
    w = np.linalg.lstsq(np.column_stack([b - a, c - a]), p - a, rcond=None)[0]
    inside = w.min() >= 0.0 and w.sum() <= 1.0
    return float(t) if inside and t > 0 else np.inf


def test_triangle_hits_match_a_slow_reference() -> None:
    rng = np.random.default_rng(4)
    vertices = rng.uniform(-1.0, 1.0, (300, 3)).astype(np.float32)
    triangles = rng.integers(0, 300, (100, 3)).astype(np.int64)
    corners = np.empty((1, 1, 1, 9))
    hits = 0
    for prim in range(100):
        o = rng.uniform(-3.0, 3.0, 3)
        d = vertices[triangles[prim]].astype(np.float64).mean(0) - o
        d += rng.normal(0.0, 0.3, 3)  # some rays miss
        ray_reuse._corners(vertices, triangles, prim, corners, 0, 0, 0)
        fast = ray_reuse._triangle_t(*o, *d, corners, 0, 0, 0)
        slow = _slow_triangle_t(o, d, vertices[triangles[prim]].astype(np.float64))
        hits += np.isfinite(slow)
        # float64 both ways: agreement to rounding, 1e-9 of the unit-sized scene
        assert (np.isinf(fast) and np.isinf(slow)) or abs(fast - slow) < 1e-9
    assert 20 < hits < 100  # both hits and misses were exercised


def _rocky_scene() -> tuple[WorldScene, float]:
    n = 81
    flat = Dem(np.zeros((n, n)), 0.5, (-20.0, -20.0), CRS, np.zeros((n, n), bool))
    ground = refine_ground(flat, (-10.0, -10.0), (134, 134), 0.15, seed=5)
    rocks = scatter_rocks(ground, np.random.default_rng(5), 0.8, boulder_fraction=0.05)
    return WorldScene.build(ground, rock_meshes(rocks)), float(ground.elevation_at(0.0, 0.0))


@pytest.mark.parametrize("size", [(160, 120), (101, 77)])  # odd: edge rows and columns
def test_reused_rays_render_what_one_ray_per_pixel_renders_with_fewer_rays(
    size: tuple[int, int],
) -> None:
    scene, z0 = _rocky_scene()
    rig = StereoRig(width_px=size[0], height_px=size[1])
    T = np.eye(4)
    T[2, 3] = z0 + 0.33
    T = T @ T_mast_cameras(rig)[0]
    sun = np.array([0.6, 0.5, 0.62])
    rays = {"n": 0}
    for name in ("cast_local", "cast_local_triangles", "occluded_local"):
        method = getattr(scene, name)

        def counted(r: np.ndarray, _m=method):  # type: ignore[no-untyped-def]
            rays["n"] += len(r)
            return _m(r)

        setattr(scene, name, counted)
    frames = {}
    cast = {}
    for reuse in (False, True):
        rays["n"] = 0
        renderer = StereoRenderer(
            scene,
            rig,
            ProceduralTexture.seeded(np.random.default_rng(7)),
            np.random.default_rng(8),
            ray_reuse=reuse,
        )
        frames[reuse] = renderer.render(0, T, sun, with_depth=True)
        cast[reuse] = rays["n"]
    exact, reused = frames[False], frames[True]
    assert exact.depth is not None and reused.depth is not None
    d0, d1 = exact.depth.pixels, reused.depth.pixels
    assert np.array_equal(np.isfinite(d0), np.isfinite(d1))  # the same sky
    seen = np.isfinite(d0)
    # exact triangle intersections: float32 rays at < 20 m agree to ~10 um; a pebble
    # that fits between the coarsest rays may be missed (measured: 0.06 % of pixels)
    assert np.mean(np.abs(d0[seen] - d1[seen]) <= 1e-3) > 0.998
    for a, b in ((exact.left, reused.left), (exact.right, reused.right)):
        dn = np.abs(a.pixels.astype(int) - b.pixels.astype(int))
        assert np.mean(dn <= 2) > 0.995  # same noise: equal but at missed details (0.16 %)
    # without reuse: a primary ray per pixel and camera, a shadow ray per sunlit hit
    assert cast[False] > 3 * rig.width_px * rig.height_px
    assert cast[True] < 0.5 * cast[False]  # measured 0.27


def test_a_scene_without_obstacles_combines_to_the_terrain_alone() -> None:
    v = np.zeros((4, 3), np.float32)
    f = np.array([[0, 1, 2], [1, 3, 2]])
    vertices, triangles, offset = ray_reuse.combined_mesh([(v, f)])
    assert vertices.shape == (4, 3) and np.array_equal(triangles, f) and offset == 2
    vertices, triangles, offset = ray_reuse.combined_mesh([(v, f), (v[:3], f[:1])])
    assert len(vertices) == 7 and triangles[2].tolist() == [4, 5, 6] and offset == 2
