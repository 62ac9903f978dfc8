"""The physics world's stereo pair: `sim.camera`'s renderer over a ray-casting scene of
the tiles loaded around the rover (`sim.raycast`), rebuilt whenever the tiles change,
posed on the front axle's mast."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.terrain import Dem
from sunsync.sim.physics_world import PhysicsWorld, ground_square
from sunsync.sim.tiles import TileSpec

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]


@dataclass(frozen=True)
class SceneSpec:
    """What the stereo scene of the loaded tiles is built from: the square the tiles
    cover (centre, side) and every rock's hull as one mesh (`Rocks.mesh`). Small
    enough to send to another process; the ground follows from the world's DEM."""

    centre_xy_m: tuple[float, float]
    size_m: float
    rock_vertices_m: FloatArray
    rock_triangles: NDArray[np.intp]

    @classmethod
    def of(cls, world: PhysicsWorld) -> SceneSpec:
        keys = np.array(sorted(world.tiles.tiles))
        size = world.tile_spec.tile_size_m
        centre = ((keys[:, 0].mean() + 0.5) * size, (keys[:, 1].mean() + 0.5) * size)
        vertices, triangles = world.rocks.mesh()
        return cls(
            (float(centre[0]), float(centre[1])),
            (float(np.ptp(keys[:, 0])) + 1) * size,
            vertices,
            triangles,
        )

    def build(self, dem: Dem, spec: TileSpec, world_seed: int) -> Any:
        """The `WorldScene` of the true ground and the rocks."""
        from sunsync.sim.raycast import Mesh, WorldScene

        ground = ground_square(dem, spec, world_seed, self.centre_xy_m, self.size_m)
        rocks: list[Mesh] = []
        if len(self.rock_triangles):
            rocks.append((self.rock_vertices_m, self.rock_triangles))
        return WorldScene.build(ground, rocks)


class PairRenderer:
    """The stereo pair of one world (DEM, tile spec and seed) given its scene and the
    front axle's pose: the renderer and its seeded texture and read noise, so that the
    same calls give the same images in this process or another."""

    def __init__(
        self, dem: Dem, spec: TileSpec, world_seed: int, size_px: tuple[int, int], seed: int
    ) -> None:
        from sunsync.sim.camera import StereoRig
        from sunsync.sim.texture import ProceduralTexture

        self.dem, self.spec, self.world_seed = dem, spec, world_seed
        self.rig = StereoRig(width_px=size_px[0], height_px=size_px[1])
        self.rng = np.random.default_rng([seed, 7])
        self.texture = ProceduralTexture.seeded(self.rng)
        self.renderer: Any = None

    def set_scene(self, scene: SceneSpec) -> None:
        """Build the scene and a renderer over it (the texture and read noise go on)."""
        from sunsync.sim.camera import StereoRenderer

        built = scene.build(self.dem, self.spec, self.world_seed)
        self.renderer = StereoRenderer(built, self.rig, self.texture, self.rng)

    def records(self, t_ns: int, T_map_front_axle: FloatArray, sun_enu: FloatArray) -> Records:
        """The stereo records at `t_ns` (a scene must be set)."""
        recs, _ = self.renderer.records(t_ns, T_map_front_axle, sun_enu)
        return list(recs)

    def occluded(self, origins_m: FloatArray, directions: FloatArray) -> NDArray[np.bool_]:
        """True where a ray meets the scene (a scene must be set)."""
        return np.asarray(self.renderer.scene.occluded(origins_m, directions), dtype=bool)


def front_axle_pose(world: PhysicsWorld) -> FloatArray:
    """T_map_front_axle (4 x 4): the mast's base."""
    pos, R = world.link_pose(world.rover.front_axle_link)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, pos
    return T


def scene_if_changed(world: PhysicsWorld, loads: int) -> tuple[SceneSpec | None, int]:
    """The scene to (re)build when the tiles changed since `loads` (else None), and
    the world's tile-load count now."""
    if world.tiles.loads == loads:
        return None, loads
    return SceneSpec.of(world), world.tiles.loads


class WorldStereo:
    """The stereo pair over a ray-casting scene of the loaded tiles, rebuilt when the
    tiles change (sim.camera and sim.raycast), rendered in this process: the reference
    the worker process (`sim.stereo_worker`) is checked against."""

    def __init__(self, world: PhysicsWorld, size_px: tuple[int, int], seed: int) -> None:
        self.world = world
        self.pair = PairRenderer(world.dem, world.tile_spec, world.seed, size_px, seed)
        self.loads = -1

    def records(self, t_ns: int, sun_enu: FloatArray) -> Records:
        scene, self.loads = scene_if_changed(self.world, self.loads)
        if scene is not None:
            self.pair.set_scene(scene)
        return self.pair.records(t_ns, front_axle_pose(self.world), sun_enu)
