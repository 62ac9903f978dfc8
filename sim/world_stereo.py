"""The physics world's stereo pair: `sim.camera`'s renderer over a ray-casting scene of
the tiles loaded around the rover (`sim.raycast`), rebuilt whenever the tiles change,
posed on the front axle's mast."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from sunsync.sim.physics_world import PhysicsWorld

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]


class WorldStereo:
    """The stereo pair over a ray-casting scene of the loaded tiles, rebuilt when the
    tiles change (sim.camera and sim.raycast)."""

    def __init__(self, world: PhysicsWorld, size_px: tuple[int, int], seed: int) -> None:
        from sunsync.sim.camera import StereoRig
        from sunsync.sim.texture import ProceduralTexture

        self.world = world
        self.rig = StereoRig(width_px=size_px[0], height_px=size_px[1])
        rng = np.random.default_rng([seed, 7])
        self.texture = ProceduralTexture.seeded(rng)
        self.rng = rng
        self.loads = -1
        self.renderer: Any = None

    def records(self, t_ns: int, sun_enu: FloatArray) -> Records:
        from sunsync.sim.camera import StereoRenderer
        from sunsync.sim.raycast import WorldScene, rock_meshes

        w = self.world
        if w.tiles.loads != self.loads:
            keys = np.array(sorted(w.tiles.tiles))
            size = w.tile_spec.tile_size_m
            centre = ((keys[:, 0].mean() + 0.5) * size, (keys[:, 1].mean() + 0.5) * size)
            span = (float(np.ptp(keys[:, 0])) + 1) * size
            ground = w.heightmap(centre, span)
            scene = WorldScene.build(ground, rock_meshes(w.rocks))
            self.renderer = StereoRenderer(scene, self.rig, self.texture, self.rng)
            self.loads = w.tiles.loads
        pos, R = w.link_pose(w.rover.front_axle_link)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, pos
        recs, _ = self.renderer.records(t_ns, T, sun_enu)
        return list(recs)
