"""Terrain tiles around the rover: heightfields and their rocks, loaded ahead of
the rover and dropped behind it, so that peak memory stays bounded whatever the
mission's length (a 5 km scenario cannot be one 0.15 m heightfield).

Tile (ti, tj) covers x in [ti S, (ti + 1) S], y in [tj S, (tj + 1) S] (S the tile
size) with vertices every cell; neighbouring tiles share their edge vertices,
and because the ground is a pure function of position (`sim.ground`) those
vertices are identical, so tiles abut without a seam. A tile's rocks are those
of a generator seeded from (world seed, ti, tj) whose centres fall inside it: a
tile dropped and loaded again comes back the same.

pybullet never frees a collision shape while its client lives (removeBody keeps
it; bullet3 issues 2086, 3319, 4326), so nothing here creates shapes per tile:
- the heightfields are a fixed pool of (2k+1)^2 bodies whose data is replaced in
  place (`replaceHeightfieldIndex`) and which are moved to their new tile;
- rocks are bodies only within ACTIVE_ROCK_RADIUS_M of the rover (static bodies
  cost time every step, ~1 us each, in pybullet's AABB update), drawn from a
  free list per (form, diameter) shape; shapes are created once per
  (form, diameter), a bounded set (`sim.rocks`: 32 forms, whole centimetres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation
from sunsync.datasets.terrain import Dem
from sunsync.sim.ground import GroundDetail, refine_ground
from sunsync.sim.hyperion import (
    ROCK_COLLISION_GROUP,
    TERRAIN_COLLISION_GROUP,
    WORLD_COLLISION_MASK,
)
from sunsync.sim.rocks import Rocks, form_vertices_m, rock_forms, scatter_rocks

TERRAIN_FRICTION = 1.0  # Bullet multiplies the two bodies' coefficients: the tyre's sets it
# Rocks within this distance of base_link are bodies: the rover's footprint (1.5 m
# from base_link to a wheel's outer edge) plus the laser's ground line (~3.5 m
# ahead of the mast) plus a 1 m margin for the update interval and rock radii.
ACTIVE_ROCK_RADIUS_M = 6.0
ROCK_UPDATE_M = 0.25  # the active set is refreshed after the rover moves this far
# The pooled heightfields are created spanning +/- this height so that their
# bounding box holds any terrain loaded later (pybullet keeps the first one).
HEIGHTFIELD_SPAN_M = 1.0e4
PARKED_Z_M = -1.0e5  # free rock bodies wait far below the world


@dataclass(frozen=True)
class TileSpec:
    """How the world is cut and dressed."""

    tile_size_m: float = 24.0
    cell_size_m: float = 0.15  # rover scale (issue: 0.1-0.2 m)
    # rocks of 6 cm and up; None: from the rock abundance (sim.rocks, section 3.1.1)
    rock_density_per_m2: float | None = None
    rock_abundance_k: float = 0.05  # Golombek-Rapp abundance (assumed, see sim.rocks)
    boulder_fraction: float = 0.001  # ~2 boulders per 1000 m^2 (assumed: "sparse")
    load_radius_tiles: int = 1  # keep the (2k+1)^2 tiles around the rover's tile
    detail: GroundDetail = field(default_factory=GroundDetail)

    @property
    def cells_per_tile(self) -> int:
        return round(self.tile_size_m / self.cell_size_m)


@dataclass
class Tile:
    key: tuple[int, int]
    ground: Dem
    rocks: Rocks
    slot: int  # index into the heightfield pool


def tile_seed(seed: int, key: tuple[int, int]) -> np.random.Generator:
    """The generator of a tile's rocks: a pure function of the world seed and the tile."""
    return np.random.default_rng([seed & 0xFFFFFFFF, key[0] & 0xFFFFFFFF, key[1] & 0xFFFFFFFF])


def tile_ground(dem: Dem, spec: TileSpec, seed: int, key: tuple[int, int]) -> Dem:
    """The refined ground of one tile, its edge vertices included."""
    n = spec.cells_per_tile
    origin = (key[0] * n * spec.cell_size_m, key[1] * n * spec.cell_size_m)
    return refine_ground(dem, origin, (n + 1, n + 1), spec.cell_size_m, seed, spec.detail)


def tile_rocks(
    ground: Dem,
    spec: TileSpec,
    seed: int,
    key: tuple[int, int],
    keep_clear_xy_m: tuple[float, float] | None,
    keep_clear_radius_m: float,
) -> Rocks:
    """The tile's rocks: centres inside its half-open square, none within
    `keep_clear_radius_m` of `keep_clear_xy_m`."""
    rocks = scatter_rocks(
        ground,
        tile_seed(seed, key),
        spec.rock_density_per_m2,
        boulder_fraction=spec.boulder_fraction,
        rock_abundance_k=spec.rock_abundance_k,
        keep_clear_xy_m=keep_clear_xy_m,
        keep_clear_radius_m=keep_clear_radius_m,
    )
    s = (ground.shape[0] - 1) * ground.cell_size_m
    return _within(rocks, ground.origin_xy_m, (s, s))


def _within(rocks: Rocks, origin_xy_m: tuple[float, float], size_m: tuple[float, float]) -> Rocks:
    """The rocks whose centres lie in the half-open rectangle."""
    (x0, y0), c = origin_xy_m, rocks.centres_m
    inside = (c[:, 0] >= x0) & (c[:, 0] < x0 + size_m[0])
    inside &= (c[:, 1] >= y0) & (c[:, 1] < y0 + size_m[1])
    return rocks.subset(np.flatnonzero(inside))


def world_rocks(
    dem: Dem,
    spec: TileSpec,
    seed: int,
    origin_xy_m: tuple[float, float],
    size_m: tuple[float, float],
    keep_clear_xy_m: tuple[float, float] | None,
    keep_clear_radius_m: float,
) -> Rocks:
    """The world's own rocks whose centres lie over a rectangle, without loading it:
    those of every tile it meets, as `TileManager` would load them."""
    n = spec.cells_per_tile * spec.cell_size_m  # as `TileManager.key_of`
    x0, y0 = origin_xy_m
    cols = range(math.floor(x0 / n), math.floor((x0 + size_m[0]) / n) + 1)
    rows = range(math.floor(y0 / n), math.floor((y0 + size_m[1]) / n) + 1)
    parts = [
        tile_rocks(
            tile_ground(dem, spec, seed, (i, j)),
            spec,
            seed,
            (i, j),
            keep_clear_xy_m,
            keep_clear_radius_m,
        )
        for i in cols
        for j in rows
    ]
    return _within(Rocks.concatenate(parts), origin_xy_m, size_m)


class TileManager:
    """Keeps the tiles within `spec.load_radius_tiles` of the rover loaded in a
    pybullet client, and the rocks near the rover as bodies; `update(x, y)` loads,
    drops and re-activates as the rover moves."""

    def __init__(
        self,
        client: int,
        dem: Dem,
        seed: int,
        spec: TileSpec,
        keep_clear_xy_m: tuple[float, float] | None = None,
        keep_clear_radius_m: float = 0.0,
    ) -> None:
        self.client = client
        self.dem = dem
        self.seed = seed
        self.spec = spec
        self.keep_clear_xy_m = keep_clear_xy_m
        self.keep_clear_radius_m = keep_clear_radius_m
        self.tiles: dict[tuple[int, int], Tile] = {}
        self.loads = 0
        self.drops = 0
        self._forms = rock_forms()
        self._pool = [self._new_heightfield() for _ in range((2 * spec.load_radius_tiles + 1) ** 2)]
        self._free_slots = list(range(len(self._pool)))
        self._rock_shapes: dict[tuple[int, int], int] = {}
        self._free_bodies: dict[tuple[int, int], list[int]] = {}
        self._active: dict[tuple[tuple[int, int], int], int] = {}  # (tile, rock) -> body
        self.rock_of_body: dict[int, tuple[tuple[int, int], int]] = {}
        self._last_rock_xy: tuple[float, float] | None = None
        self._last_key: tuple[int, int] | None = None  # the tile under the last update

    # --- tiles -----------------------------------------------------------------------

    def key_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        s = self.spec.cells_per_tile * self.spec.cell_size_m
        return int(np.floor(x_m / s)), int(np.floor(y_m / s))

    def update(self, x_m: float, y_m: float) -> bool:
        """Load missing tiles around (x, y), drop far ones and refresh the active
        rocks; True if a tile was loaded or dropped."""
        ki, kj = self.key_of(x_m, y_m)
        last = self._last_rock_xy
        near = last is not None and math.hypot(x_m - last[0], y_m - last[1]) <= ROCK_UPDATE_M
        if near and (ki, kj) == self._last_key:
            return False  # called every physics step: the same tiles and rocks
        self._last_key = (ki, kj)
        k = self.spec.load_radius_tiles
        wanted = {(ki + a, kj + b) for a in range(-k, k + 1) for b in range(-k, k + 1)}
        drop = sorted(set(self.tiles) - wanted)
        load = sorted(wanted - set(self.tiles))
        for key in drop:
            self._drop(key)
        for key in load:
            self._load(key)
        if drop or load or not near:
            self._activate_rocks(x_m, y_m)
        return bool(drop or load)

    def _new_heightfield(self) -> tuple[int, int]:
        import pybullet as pb

        n = self.spec.cells_per_tile + 1
        # A checkerboard of +/- the span: every chunk of Bullet's ray accelerator
        # (built once, from these heights) then admits any later height.
        span = HEIGHTFIELD_SPAN_M * np.where(np.indices((n, n)).sum(axis=0) % 2 == 0, -1.0, 1.0)
        span = span.ravel()
        c = self.spec.cell_size_m
        shape = pb.createCollisionShape(
            pb.GEOM_HEIGHTFIELD,
            meshScale=[c, c, 1.0],
            heightfieldData=span.tolist(),
            numHeightfieldRows=n,
            numHeightfieldColumns=n,
            physicsClientId=self.client,
        )
        body = pb.createMultiBody(
            0.0, shape, basePosition=[0.0, 0.0, PARKED_Z_M], physicsClientId=self.client
        )
        pb.changeDynamics(body, -1, lateralFriction=TERRAIN_FRICTION, physicsClientId=self.client)
        pb.setCollisionFilterGroupMask(
            body, -1, TERRAIN_COLLISION_GROUP, WORLD_COLLISION_MASK, physicsClientId=self.client
        )
        return shape, body

    def _load(self, key: tuple[int, int]) -> None:
        import pybullet as pb

        ground = tile_ground(self.dem, self.spec, self.seed, key)
        rocks = tile_rocks(
            ground, self.spec, self.seed, key, self.keep_clear_xy_m, self.keep_clear_radius_m
        )
        slot = self._free_slots.pop()
        shape, body = self._pool[slot]
        rows, cols = ground.shape
        c = ground.cell_size_m
        pb.createCollisionShape(
            pb.GEOM_HEIGHTFIELD,
            meshScale=[c, c, 1.0],
            heightfieldData=ground.elevation_m.ravel().tolist(),  # row 0 south, x fastest
            numHeightfieldRows=cols,  # pybullet's "rows" run along x
            numHeightfieldColumns=rows,
            replaceHeightfieldIndex=shape,
            physicsClientId=self.client,
        )
        x0, y0 = ground.origin_xy_m
        # The pool shape was centred on its +/- span, so heights are absolute at z = 0.
        centre = (x0 + (cols - 1) * c / 2, y0 + (rows - 1) * c / 2, 0.0)
        pb.resetBasePositionAndOrientation(body, centre, (0, 0, 0, 1), physicsClientId=self.client)
        self.tiles[key] = Tile(key, ground, rocks, slot)
        self.loads += 1

    def _drop(self, key: tuple[int, int]) -> None:
        import pybullet as pb

        for rk in sorted(rk for rk in self._active if rk[0] == key):
            self._park_rock(rk)
        tile = self.tiles.pop(key)
        body = self._pool[tile.slot][1]
        pb.resetBasePositionAndOrientation(
            body, (0.0, 0.0, PARKED_Z_M), (0, 0, 0, 1), physicsClientId=self.client
        )
        self._free_slots.append(tile.slot)
        self.drops += 1

    # --- rocks -------------------------------------------------------------------------

    def _activate_rocks(self, x_m: float, y_m: float) -> None:
        wanted: set[tuple[tuple[int, int], int]] = set()
        for key in sorted(self.tiles):
            near = self.tiles[key].rocks.within((x_m, y_m), ACTIVE_ROCK_RADIUS_M)
            wanted.update((key, int(i)) for i in near)
        for rk in sorted(set(self._active) - wanted):
            self._park_rock(rk)
        for rk in sorted(wanted - set(self._active)):
            self._place_rock(rk)
        self._last_rock_xy = (x_m, y_m)

    def _shape_key(self, rk: tuple[tuple[int, int], int]) -> tuple[int, int]:
        rocks = self.tiles[rk[0]].rocks
        return int(rocks.form_index[rk[1]]), round(float(rocks.diameters_m[rk[1]]) * 100)

    def _place_rock(self, rk: tuple[tuple[int, int], int]) -> None:
        import pybullet as pb

        sk = self._shape_key(rk)
        free = self._free_bodies.setdefault(sk, [])
        if free:
            body = free.pop()
        else:
            shape = self._rock_shapes.get(sk)
            if shape is None:
                vertices = form_vertices_m(self._forms[sk[0]], sk[1] / 100.0)
                shape = pb.createCollisionShape(
                    pb.GEOM_MESH, vertices=vertices.tolist(), physicsClientId=self.client
                )
                self._rock_shapes[sk] = shape
            body = pb.createMultiBody(
                0.0, shape, useMaximalCoordinates=True, physicsClientId=self.client
            )
            pb.setCollisionFilterGroupMask(
                body, -1, ROCK_COLLISION_GROUP, WORLD_COLLISION_MASK, physicsClientId=self.client
            )
            pb.changeDynamics(
                body, -1, lateralFriction=TERRAIN_FRICTION, physicsClientId=self.client
            )
        rocks = self.tiles[rk[0]].rocks
        q = Rotation.from_euler("z", rocks.yaws_rad[rk[1]]).as_quat()
        pb.resetBasePositionAndOrientation(
            body, rocks.centres_m[rk[1]].tolist(), q.tolist(), physicsClientId=self.client
        )
        self._active[rk] = body
        self.rock_of_body[body] = rk

    def _park_rock(self, rk: tuple[tuple[int, int], int]) -> None:
        import pybullet as pb

        body = self._active.pop(rk)
        del self.rock_of_body[body]
        pb.resetBasePositionAndOrientation(
            body, (0.0, 0.0, PARKED_Z_M), (0, 0, 0, 1), physicsClientId=self.client
        )
        sk = self._shape_key(rk)
        self._free_bodies.setdefault(sk, []).append(body)

    def rock_height_m(self, body_id: int) -> float | None:
        """The height of the rock that is `body_id`; None if it is not a rock."""
        rk = self.rock_of_body.get(body_id)
        if rk is None:
            return None
        return float(self.tiles[rk[0]].rocks.heights_m[rk[1]])

    @property
    def active_rock_count(self) -> int:
        return len(self._active)

    @property
    def rock_body_count(self) -> int:
        """Rock bodies in the client, active or free (bounded by the busiest area)."""
        return len(self._active) + sum(len(v) for v in self._free_bodies.values())

    def loaded_rocks(self) -> Rocks:
        """All rocks of the loaded tiles, tiles in key order."""
        return Rocks.concatenate([self.tiles[k].rocks for k in sorted(self.tiles)])
