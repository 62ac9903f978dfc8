"""Rocks and rover-scale ground: the size law, the spatial query against brute
force, outward hull faces, and ground that is a pure function of position (so
tiles abut without a seam)."""

import numpy as np
from sunsync.datasets.bodies import Body
from sunsync.datasets.terrain import Dem, local_crs
from sunsync.sim.ground import GroundDetail, fbm_m, refine_ground, value_noise
from sunsync.sim.rocks import (
    BOULDER_DIAMETER_M,
    SMALL_DIAMETER_M,
    golombek_density_per_m2,
    rock_forms,
    scatter_rocks,
)


def _flat_dem(size_m: float = 30.0, cell_m: float = 0.15) -> Dem:
    n = round(size_m / cell_m)
    crs = local_crs(Body.EARTH, 75.36, -89.68).to_wkt()
    return Dem(np.zeros((n, n)), cell_m, (-size_m / 2, -size_m / 2), crs, np.zeros((n, n), bool))


def test_small_rocks_are_under_20_cm_and_boulders_sparse() -> None:
    rocks = scatter_rocks(_flat_dem(), np.random.default_rng(4), boulder_fraction=0.01)
    small = rocks.diameters_m <= SMALL_DIAMETER_M[1] + 0.005
    assert np.all(rocks.heights_m[small] < 0.20)  # "rocks under 20 cm everywhere"
    big = ~small
    assert np.all(rocks.diameters_m[big] >= BOULDER_DIAMETER_M[0] - 0.005)
    # 1 % boulders of ~2000 rocks: 20 expected, Poisson 3-sigma is about +/- 14
    assert 6 <= big.sum() <= 34
    # Hull heights match the recorded heights (the top of each hull above its base, 1 mm)
    tops = np.array([h[:, 2].max() for h in rocks.hulls_m]) - rocks.centres_m[:, 2]
    np.testing.assert_allclose(tops, rocks.heights_m, atol=1e-3)


def test_count_follows_the_golombek_density() -> None:
    dem = _flat_dem(40.0)
    rocks = scatter_rocks(dem, np.random.default_rng(5), boulder_fraction=0.0)
    area = 40.15**2  # the extent holds half a cell more on each side
    expected = golombek_density_per_m2(SMALL_DIAMETER_M, 0.05) * area
    assert abs(len(rocks) - expected) < 4 * np.sqrt(expected)  # Poisson, 4 sigma


def test_within_matches_brute_force() -> None:
    rocks = scatter_rocks(_flat_dem(), np.random.default_rng(6))
    rng = np.random.default_rng(7)
    for _ in range(20):
        xy = rng.uniform(-15, 15, 2)
        r = rng.uniform(0.1, 3.0)
        brute = [
            i
            for i in range(len(rocks))
            if np.hypot(*(rocks.centres_m[i, :2] - xy)) - rocks.radii_m[i] <= r
        ]
        np.testing.assert_array_equal(rocks.within(xy, r), brute)


def test_hull_faces_point_outward() -> None:
    rocks = scatter_rocks(_flat_dem(10.0), np.random.default_rng(8))
    for i in range(min(len(rocks), 50)):
        v = rocks.hulls_m[i]
        f = rocks.triangles(i)
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        normal = np.cross(b - a, c - a)
        assert np.all(np.einsum("ij,ij->i", normal, a - v.mean(axis=0)) > 0)
        assert set(np.unique(f)) == set(range(len(v)))  # every hull vertex is on a face


def test_rock_forms_are_fixed_and_scatter_is_seeded() -> None:
    a, b = rock_forms(), rock_forms()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    r1 = scatter_rocks(_flat_dem(10.0), np.random.default_rng(9))
    r2 = scatter_rocks(_flat_dem(10.0), np.random.default_rng(9))
    np.testing.assert_array_equal(r1.centres_m, r2.centres_m)
    np.testing.assert_array_equal(r1.diameters_m, r2.diameters_m)


def test_value_noise_is_bounded_and_continuous() -> None:
    x = np.linspace(-50, 50, 20001)
    v = value_noise(x, np.zeros_like(x), 2.0, salt=3)
    assert np.all(np.abs(v) <= 1.0)
    # smoothstep interpolation: slope at most 1.5 x (value range 2) / wavelength
    assert np.max(np.abs(np.diff(v))) <= 1.5 * 2.0 / 2.0 * (x[1] - x[0]) + 1e-12


def test_ground_is_a_pure_function_of_position() -> None:
    coarse = _flat_dem(200.0, 25.0)
    a = refine_ground(coarse, (0.0, 0.0), (101, 101), 0.15, seed=11)
    b = refine_ground(coarse, (15.0, 0.0), (101, 101), 0.15, seed=11)  # shares a's east edge
    np.testing.assert_array_equal(a.elevation_m[:, -1], b.elevation_m[:, 0])
    c = refine_ground(coarse, (0.0, 0.0), (101, 101), 0.15, seed=12)
    assert not np.array_equal(a.elevation_m, c.elevation_m)


def test_detail_amplitude_is_as_documented() -> None:
    detail = GroundDetail()
    rng = np.random.default_rng(13)
    xy = rng.uniform(-5000, 5000, (2, 200_000))
    z = fbm_m(xy[0], xy[1], seed=1, detail=detail)
    # sigma is set from the per-octave 0.36 of smoothstep value noise; 25 % covers its spread
    assert abs(z.std() - detail.sigma_m) < 0.25 * detail.sigma_m
    assert abs(z.mean()) < 0.2 * detail.sigma_m


def test_mesh_has_every_rocks_own_hull_faces() -> None:
    """`Rocks.mesh` reuses each form's faces for all its rocks (an affine map keeps a
    hull's faces); the reference is each rock's own hull."""
    rocks = scatter_rocks(_flat_dem(10.0), np.random.default_rng(8))
    vertices, triangles = rocks.mesh()
    assert len(vertices) == sum(len(h) for h in rocks.hulls_m)
    start, first = 0, 0
    for i in range(len(rocks)):
        own = rocks.triangles(i)
        part = triangles[start : start + len(own)] - first
        assert {_cyclic(f) for f in part} == {_cyclic(f) for f in own}  # same faces, wound alike
        start += len(own)
        first += len(rocks.hulls_m[i])
    assert start == len(triangles)


def _cyclic(face: np.ndarray) -> tuple[int, ...]:
    k = int(np.argmin(face))
    return tuple(int(v) for v in np.roll(face, -k))
