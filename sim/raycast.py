"""One Open3D `RaycastingScene` per terrain tile: the DEM as a triangle mesh plus the
rocks' convex hulls, built once and shared by the cameras (primary and shadow rays),
the power truth (panel shadowing) and anything else that needs rays in the world.

Open3D works in float32, so the scene keeps a local origin (the tile's centre) and
every ray is shifted into it: at 2.5 km from the map origin float32 alone would leave
only ~0.2 mm resolution, near the centre it is micrometres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import open3d as o3d
from numpy.typing import NDArray
from sunsync.datasets.errors import SceneError
from sunsync.datasets.terrain import Dem

FloatArray = NDArray[np.float64]
Mesh = tuple[FloatArray, NDArray[np.integer]]  # (vertices_m (K, 3) in map, triangles (M, 3))

TERRAIN_GEOMETRY_ID = 0  # the terrain is added first
OBSTACLE_GEOMETRY_ID = 1  # then every obstacle, merged into one mesh
SHADOW_OFFSET_M = 2e-3  # shadow rays start this far off the surface (above float32 noise)


class RockHulls(Protocol):
    """What `sim.rocks.Rocks` offers: all rocks' convex hulls as one mesh (stacked
    vertices in map, triangles indexing them)."""

    def __len__(self) -> int: ...

    def mesh(self) -> tuple[FloatArray, NDArray[np.integer]]: ...


def rock_meshes(rocks: RockHulls) -> list[Mesh]:
    """Adapter from the physics world's rocks to plain (vertices, triangles) meshes:
    one mesh holding every rock (the scene merges its obstacles into one geometry
    anyway), none when there are no rocks."""
    if len(rocks) == 0:
        return []
    vertices, triangles = rocks.mesh()
    return [(np.asarray(vertices, dtype=np.float64), np.asarray(triangles))]


def dem_mesh(dem: Dem) -> Mesh:
    """The DEM as triangles between cell centres (two per cell, wound counter-clockwise
    seen from above so normals point up); cells touching nodata are left out."""
    rows, cols = dem.shape
    xx, yy = dem.cell_centres_xy_m()
    z = dem.elevation_m
    vertices = np.stack([xx.ravel(), yy.ravel(), np.nan_to_num(z).ravel()], axis=1)
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()  # row i: south; b is east of a
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()  # row i + 1: north
    ok = ~(dem.nodata[:-1, :-1] | dem.nodata[:-1, 1:] | dem.nodata[1:, :-1] | dem.nodata[1:, 1:])
    ok = ok.ravel()
    tri = np.concatenate([np.stack([a, b, d], 1)[ok], np.stack([a, d, c], 1)[ok]])
    return vertices, tri


def _tensor(array: NDArray[np.generic], copy: bool = True) -> o3d.core.Tensor:
    """The array as an Open3D tensor: a copy (the scene keeps no view of numpy memory),
    or, for rays used within one call, a view."""
    view = o3d.core.Tensor.from_numpy(np.ascontiguousarray(array))
    return view.clone() if copy else view


def _checked(vertices: FloatArray, triangles: NDArray[np.integer]) -> Mesh:
    v = np.asarray(vertices, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or tri.ndim != 2 or tri.shape[1] != 3:
        raise SceneError(
            f"a mesh must be vertices (K, 3) and triangles (M, 3); got {v.shape} and "
            f"{tri.shape}: pass (vertices_m, triangles) per rock"
        )
    if tri.size and (tri.min() < 0 or tri.max() >= len(v)):
        raise SceneError(
            f"a mesh's triangles index vertices {int(tri.min())}..{int(tri.max())} but it has "
            f"{len(v)} vertices: triangles must index that mesh's own vertices"
        )
    return v, tri


def merge_meshes(meshes: Sequence[Mesh]) -> Mesh:
    """Several meshes as one (triangle indices offset into the stacked vertices)."""
    checked = [_checked(*m) for m in meshes]
    offsets = np.cumsum([0] + [len(v) for v, _ in checked[:-1]])
    return (
        np.concatenate([v for v, _ in checked]),
        np.concatenate([t + o for (_, t), o in zip(checked, offsets, strict=True)]),
    )


@dataclass(frozen=True)
class Hits:
    """First hits of a batch of rays. `t` has the rays' batch shape (units of the
    direction's length, inf on a miss); the other fields list the hits only, in the
    order of `index` (flat indices of the rays that hit). Normals face back toward the
    ray's origin."""

    t: FloatArray
    index: NDArray[np.intp]
    points_m: FloatArray  # (H, 3) in map
    normals: FloatArray  # (H, 3) unit
    geometry_ids: NDArray[np.int64]  # TERRAIN_GEOMETRY_ID or OBSTACLE_GEOMETRY_ID

    @property
    def hit(self) -> NDArray[np.bool_]:
        return np.asarray(np.isfinite(self.t))


class WorldScene:
    """The ray-casting scene of one tile: terrain mesh and obstacle meshes."""

    def __init__(self, terrain: Mesh, obstacles: list[Mesh], origin_m: FloatArray) -> None:
        """Terrain and obstacles as (vertices_m in map, triangles) meshes; the obstacles
        are merged into one geometry (thousands of rocks stay one Embree object)."""
        self.origin_m = np.asarray(origin_m, dtype=np.float64)
        self._scene = o3d.t.geometry.RaycastingScene()
        meshes = [_checked(*terrain)]
        if obstacles:
            meshes.append(merge_meshes(obstacles))
        self.n_triangles = sum(len(t) for _, t in meshes)
        # per geometry id: (vertices (K, 3) float32 local, triangles (M, 3) int64), what
        # Embree holds, for renderers that intersect a known triangle themselves
        self.local_meshes: list[tuple[NDArray[np.float32], NDArray[np.int64]]] = []
        for vertices, triangles in meshes:
            local = (vertices - self.origin_m).astype(np.float32)
            self.local_meshes.append((local, triangles.astype(np.int64)))
            self._scene.add_triangles(_tensor(local), _tensor(triangles.astype(np.uint32)))

    @classmethod
    def build(cls, dem: Dem, obstacles: list[Mesh] | None = None) -> WorldScene:
        """The scene of a DEM tile and the obstacles on it, with its origin at the
        tile's centre."""
        xmin, xmax, ymin, ymax = dem.extent_xy_m
        z0 = float(np.nanmean(dem.elevation_m))
        origin = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2, z0])
        return cls(dem_mesh(dem), list(obstacles or []), origin)

    @classmethod
    def from_tiles(cls, dems: Sequence[Dem], obstacles: list[Mesh] | None = None) -> WorldScene:
        """One scene over several loaded tiles (their grounds merged into the terrain
        geometry), with its origin at the centre of their joint extent."""
        extents = np.array([d.extent_xy_m for d in dems])
        z0 = float(np.mean([np.nanmean(d.elevation_m) for d in dems]))
        origin = np.array(
            [
                (extents[:, 0].min() + extents[:, 1].max()) / 2,
                (extents[:, 2].min() + extents[:, 3].max()) / 2,
                z0,
            ]
        )
        return cls(merge_meshes([dem_mesh(d) for d in dems]), list(obstacles or []), origin)

    def _rays(self, origins_m: FloatArray, directions: FloatArray) -> o3d.core.Tensor:
        o, d = np.broadcast_arrays(np.asarray(origins_m) - self.origin_m, directions)
        rays = np.empty((*o.shape[:-1], 6), dtype=np.float32)
        rays[..., :3] = o
        rays[..., 3:] = d
        return _tensor(rays.reshape(-1, 6), copy=False)  # Open3D wants at least 2-D

    def cast(self, origins_m: FloatArray, directions: FloatArray) -> Hits:
        """First hits of rays (origins (..., 3) in map, directions (..., 3), broadcast)."""
        origins = np.asarray(origins_m, dtype=np.float64)
        dirs = np.asarray(directions, dtype=np.float64)
        ans = self._scene.cast_rays(self._rays(origins, dirs))
        shape = np.broadcast_shapes(origins.shape, dirs.shape)
        t = ans["t_hit"].numpy().reshape(shape[:-1])
        index = np.flatnonzero(np.isfinite(t))
        t_hit = t.ravel()[index].astype(np.float64)
        o = np.broadcast_to(origins, shape).reshape(-1, 3)[index]
        d = np.broadcast_to(dirs, shape).reshape(-1, 3)[index]
        normals = ans["primitive_normals"].numpy().reshape(-1, 3)[index].astype(np.float64)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        normals *= np.where(np.sum(normals * d, axis=1) > 0.0, -1.0, 1.0)[:, None]
        ids = ans["geometry_ids"].numpy().ravel()[index].astype(np.int64)
        return Hits(t.astype(np.float64), index, o + t_hit[:, None] * d, normals, ids)

    def cast_local(
        self, rays: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.uint32]]:
        """Raw first hits of rays (N, 6) float32 in the scene's local frame (origins
        relative to `origin_m`): hit parameter (inf: miss), triangle normal as wound
        (not flipped), geometry id. For renderers that do their own shading."""
        ans = self._scene.cast_rays(_tensor(rays, copy=False))
        return (
            ans["t_hit"].numpy(),
            ans["primitive_normals"].numpy(),
            ans["geometry_ids"].numpy(),
        )

    def cast_local_triangles(
        self, rays: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.uint32], NDArray[np.uint32]]:
        """`cast_local` plus the hit triangle's index within its geometry
        (`local_meshes[geometry_id][1]`; undefined on a miss)."""
        ans = self._scene.cast_rays(_tensor(rays, copy=False))
        return (
            ans["t_hit"].numpy(),
            ans["primitive_normals"].numpy(),
            ans["geometry_ids"].numpy(),
            ans["primitive_ids"].numpy(),
        )

    def occluded_local(self, rays: NDArray[np.float32]) -> NDArray[np.bool_]:
        """`occluded` for rays (N, 6) float32 already in the local frame."""
        if len(rays) == 0:
            return np.zeros(0, dtype=bool)
        return np.asarray(self._scene.test_occlusions(_tensor(rays, copy=False)).numpy(), bool)

    def occluded(
        self, origins_m: FloatArray, directions: FloatArray, t_far: float = np.inf
    ) -> NDArray[np.bool_]:
        """True where a ray meets anything before `t_far` (units of the direction)."""
        o, d = np.asarray(origins_m, np.float64), np.asarray(directions, np.float64)
        shape = np.broadcast_shapes(o.shape, d.shape)[:-1]
        if int(np.prod(shape)) == 0:
            return np.zeros(shape, dtype=bool)
        hit = self._scene.test_occlusions(self._rays(o, d), tfar=float(t_far)).numpy()
        return np.asarray(hit, bool).reshape(shape)

    def sunlit(
        self, points_m: FloatArray, normals: FloatArray, sun_enu: FloatArray
    ) -> NDArray[np.bool_]:
        """True where a point on a surface sees the Sun: the Sun above the surface's
        tangent plane and a shadow ray toward it unobstructed."""
        sun = np.asarray(sun_enu, dtype=np.float64)
        facing = np.sum(normals * sun, axis=-1) > 0.0
        start = points_m + SHADOW_OFFSET_M * normals
        return facing & ~self.occluded(start, sun)
