"""The stereo pair rendered in a second process, overlapping the physics; the same
process answers shadow rays against its scene (the power truth's panel shadowing), so
that the simulator holds one ray-casting scene of the loaded tiles, not two.

One pair costs ~30 ms of CPU at 320 x 240, more than the physics, the laser and the
sensor models of a simulated second together, and the renderer holds the GIL for
most of it (numba loops, numpy), so a thread cannot overlap it with pybullet (which
holds the GIL too). A worker process can: the drive sends each frame's request (time,
front-axle pose, Sun, and the scene when the tiles changed) and goes on stepping;
the replies come back in order.

The worker holds a `world_stereo.PairRenderer` built from the same DEM, tile spec and
seeds as the in-process `WorldStereo`, and gets the same requests in the same order,
so its images are bit-for-bit those `WorldStereo` renders (tests/sim checks it).
Shadow-ray queries (`occluded`) are answered in turn with the frames but waited for at
once; frames that come back meanwhile are kept for `result`. They draw no random
numbers, so they leave the frames as they would be without them.
The process is spawned (not forked: the parent may hold pybullet, Embree and BLAS
threads), so a script that starts a drive must guard its top level with
`if __name__ == "__main__":`, as multiprocessing requires.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import queue
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import StereoWorkerError
from sunsync.datasets.terrain import Dem
from sunsync.sim.physics_world import PhysicsWorld
from sunsync.sim.tiles import TileSpec
from sunsync.sim.world_stereo import PairRenderer, Records, front_axle_pose, scene_if_changed

FloatArray = NDArray[np.float64]
JOIN_TIMEOUT_S = 10.0
FRAME, OCCLUDED, ERROR = "frame", "occluded", "error"  # request and reply kinds


def _serve(
    conn: Connection,
    dem: Dem,
    spec: TileSpec,
    world_seed: int,
    size_px: tuple[int, int],
    seed: int,
    after: Callable[[Records], Any] | None,
) -> None:
    """The worker: one reply per request, in order; None ends it. A frame request
    (FRAME, t_ns, T_map_front_axle, sun, scene) gets (FRAME, records, render ms,
    after(records) or None); an occlusion request (OCCLUDED, origins, directions,
    scene) gets (OCCLUDED, hits).
    `scene`, when not None, replaces the scene first. An exception is sent back as its
    traceback (the parent raises it)."""
    try:
        pair = PairRenderer(dem, spec, world_seed, size_px, seed)
        while (request := conn.recv()) is not None:
            kind, *args, scene = request
            if scene is not None:
                pair.set_scene(scene)
            tic = time.perf_counter()
            if kind == FRAME:
                recs = pair.records(*args)
                ms = (time.perf_counter() - tic) * 1e3
                conn.send((FRAME, recs, ms, None if after is None else after(recs)))
            else:
                conn.send((OCCLUDED, pair.occluded(*args)))
    except EOFError:  # the parent went away
        return
    except Exception:  # reported to the parent, which raises it typed
        conn.send((ERROR, traceback.format_exc()))
    finally:
        conn.close()


class StereoWorker:
    """`WorldStereo` in a worker process: `submit` a frame, `result` its records later
    (in submission order); `occluded` casts shadow rays against its scene at once.
    Start it early (it imports the renderer, ~1-2 s, while the caller builds its world)
    and `attach` the world before the first frame.

    `after`, a picklable callable of a frame's records, runs in the worker on each
    frame once rendered; `result_with` returns its value with the records. The caller
    chooses it (the closed loop matches the pair there: `sunsync.stereo_match`), so the
    simulator imports none of the robot's software."""

    def __init__(
        self,
        dem: Dem,
        spec: TileSpec,
        world_seed: int,
        size_px: tuple[int, int],
        seed: int,
        after: Callable[[Records], Any] | None = None,
    ) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(
            target=_serve,
            args=(child, dem, spec, int(world_seed), tuple(size_px), int(seed), after),
            name="sunsync-stereo",
            daemon=True,
        )
        self._process.start()
        child.close()
        # Replies are read as they come, by a thread (it waits in recv without the GIL):
        # a reply left unread would block the worker's send while the drive blocks
        # sending it a scene, both waiting on full pipes.
        self._replies: queue.Queue[Any] = queue.Queue()
        self._reader = threading.Thread(target=self._read, name="sunsync-stereo-reader")
        self._reader.daemon = True
        self._reader.start()
        self._world: PhysicsWorld | None = None
        self._loads = -1
        self._pending = 0
        self._frames: deque[Any] = deque()  # frame replies read while awaiting another
        self.render_ms: deque[float] = deque()

    def _read(self) -> None:
        while True:
            try:
                reply = self._conn.recv()
            except (EOFError, OSError):
                self._replies.put(None)  # the worker exited
                return
            self._replies.put(reply)
            if reply[0] == ERROR:
                return

    def attach(self, world: PhysicsWorld) -> None:
        """The world whose pose and tiles the frames follow (its DEM, spec and seed
        must be those the worker was started with)."""
        self._world = world

    def submit(self, t_ns: int, sun_enu: FloatArray) -> None:
        """Request the pair at `t_ns` at the world's present pose (the scene goes along
        when the tiles changed since the last request)."""
        pose = front_axle_pose(self._attached())
        self._send((FRAME, int(t_ns), pose, np.asarray(sun_enu), self._scene()))
        self._pending += 1

    def occluded(self, origins_m: FloatArray, directions: FloatArray) -> NDArray[np.bool_]:
        """True where a ray (origins and directions, (..., 3) in map) meets the terrain
        or a rock: `sim.raycast.WorldScene.occluded` in the worker, waited for (frames
        still rendering ahead of it go on to `result`). The rays meet the worker's
        present scene, which follows the tiles with the frames: after a tile change, up
        to a frame late, the tiles around the rover's previous tile, which still hold
        the ground within a tile of the rover (a query never waits for a scene build)."""
        scene = self._scene() if self._loads < 0 else None  # the first request builds one
        self._send((OCCLUDED, np.asarray(origins_m), np.asarray(directions), scene))
        while True:
            reply = self._reply()
            if reply[0] == OCCLUDED:
                return np.asarray(reply[1], dtype=bool)
            self._frames.append(reply)

    def _attached(self) -> PhysicsWorld:
        if self._world is None:
            raise StereoWorkerError("StereoWorker used before attach(world): attach it first")
        return self._world

    def _scene(self) -> Any:
        """The scene of the world's tiles when they changed since the last request."""
        scene, self._loads = scene_if_changed(self._attached(), self._loads)
        return scene

    def _send(self, request: tuple[Any, ...]) -> None:
        try:
            self._conn.send(request)
        except (BrokenPipeError, OSError) as exc:
            raise self._died() from exc

    def _reply(self) -> Any:
        reply = self._replies.get()
        if reply is None:
            raise self._died()
        if reply[0] == ERROR:
            raise StereoWorkerError(f"the stereo worker failed:\n{reply[1]}")
        return reply

    def result(self) -> Records:
        """The records of the oldest request not yet returned (blocks until rendered);
        its render time is appended to `render_ms`."""
        return self.result_with()[0]

    def result_with(self) -> tuple[Records, Any]:
        """`result`, with the value `after` gave for it in the worker (None without)."""
        if self._pending == 0:
            raise StereoWorkerError("StereoWorker.result with no frame submitted")
        _, recs, ms, extra = self._frames.popleft() if self._frames else self._reply()
        self._pending -= 1
        self.render_ms.append(float(ms))
        # rebuilt through their constructors: arrays read-only again, as records are
        return [(topic, replace(rec)) for topic, rec in recs], extra

    def _died(self) -> StereoWorkerError:
        self._process.join(1.0)
        return StereoWorkerError(
            f"the stereo worker process exited (code {self._process.exitcode}); "
            "see its stderr, and guard the calling script with if __name__ == '__main__'"
        )

    def close(self) -> None:
        """Stop and join the worker (frames not yet collected are dropped)."""
        if self._process.is_alive():
            with contextlib.suppress(BrokenPipeError, OSError):
                self._conn.send(None)
            self._process.join(JOIN_TIMEOUT_S)
            if self._process.is_alive():
                self._process.terminate()
                self._process.join(JOIN_TIMEOUT_S)
        self._reader.join(JOIN_TIMEOUT_S)
        self._conn.close()

    def __enter__(self) -> StereoWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
