"""The stereo pair rendered in a worker process: bit-for-bit the in-process
`WorldStereo`'s frames (across a tile change, with shadow-ray queries between them
that agree with the in-process scene), and a drive with stereo writes the same bag
twice, its frames in time order."""

from pathlib import Path

import numpy as np
from sunsync.datasets.bags import PROFILES, BagWriter, read_records
from sunsync.datasets.records import Image
from sunsync.datasets.scenarios import load_scenario
from sunsync.perception.stereo import StereoPipeline, grey, stereo_rig
from sunsync.perception.stereo_params import StereoParams
from sunsync.sim.physics_world import PhysicsWorld
from sunsync.sim.stereo_worker import StereoWorker
from sunsync.sim.tiles import TileSpec
from sunsync.sim.world_stereo import WorldStereo

from sunsync.sim_drive import DriveLeg, DriveOptions, run_drive
from sunsync.stereo_match import WorkerMatcher, stereo_pair

SIZE_PX = (64, 48)  # small frames: the test is about identity, not image quality
SUN_ENU = np.array([0.5, -0.5, 0.3]) / np.linalg.norm([0.5, -0.5, 0.3])


def test_worker_frames_equal_in_process_frames() -> None:
    sc = load_scenario("devon-2001")
    spec = TileSpec(tile_size_m=3.0)  # the rover crosses a tile edge within the drive
    world = PhysicsWorld(sc, 4, tiles=spec)
    try:
        local = WorldStereo(world, SIZE_PX, 11)
        with StereoWorker(world.dem, spec, 4, SIZE_PX, 11) as worker:
            worker.attach(world)
            expected = []
            loads = world.tiles.loads
            rng = np.random.default_rng(5)
            hits: list[bool] = []
            for _ in range(6):
                expected.append(local.records(world.t_ns, SUN_ENU))
                worker.submit(world.t_ns, SUN_ENU)
                # shadow rays between the frames: answered at once, against the scene
                # the frames have brought (the in-process renderer's, frame for frame)
                origins = world.state().position_m + rng.uniform(-3.0, 3.0, (64, 3))
                directions = rng.normal(size=(64, 3))
                got_hits = worker.occluded(origins, directions)
                want_hits = local.pair.renderer.scene.occluded(origins, directions)
                assert got_hits.tolist() == want_hits.tolist()
                hits += got_hits.tolist()
                world.set_wheel_speeds(np.full(4, 2.5))
                for _ in range(25):
                    world.step(0.04)
            assert world.tiles.loads > loads  # the scene was rebuilt on the way
            assert 0 < sum(hits) < len(hits)  # rays both blocked and free
            got = [worker.result() for _ in expected]
            assert len(worker.render_ms) == len(expected)
    finally:
        world.close()
    for frame_a, frame_b in zip(expected, got, strict=True):
        assert [t for t, _ in frame_a] == [t for t, _ in frame_b]
        for (_, a), (_, b) in zip(frame_a, frame_b, strict=True):
            assert a == b  # bit for bit
            if isinstance(b, Image):
                assert not b.pixels.flags.writeable  # records stay read-only


def test_the_pair_matched_in_the_worker_is_the_in_process_disparity() -> None:
    """`after` runs in the worker on each frame: the closed loop's `WorkerMatcher`
    gives the disparity the in-process pipeline computes from the same records."""
    size_px = (160, 120)  # wide enough for the derived disparity search
    world = PhysicsWorld(load_scenario("devon-2001"), 4)
    try:
        local = WorldStereo(world, size_px, 11)
        params = StereoParams()
        with StereoWorker(world.dem, TileSpec(), 4, size_px, 11, WorkerMatcher(params)) as w:
            w.attach(world)
            w.submit(world.t_ns, SUN_ENU)
            records, disparity = w.result_with()
        want_records = local.records(world.t_ns, SUN_ENU)
    finally:
        world.close()
    assert records == want_records
    left, right, li, ri = stereo_pair(records)
    pipeline = StereoPipeline(stereo_rig(li, ri), params)
    want = pipeline.disparity(grey(left, pipeline.rig), grey(right, pipeline.rig))
    assert np.isfinite(want).mean() > 0.3  # the ground ahead is matched
    assert np.array_equal(disparity, want, equal_nan=True)


def _stereo_bag(path: Path) -> list:  # type: ignore[type-arg]
    opts = DriveOptions(stereo_rate_hz=1.5, stereo_size_px=SIZE_PX)
    with BagWriter(path, profile=PROFILES["full"]) as bag:
        trace = run_drive(load_scenario("devon-2001"), [DriveLeg(6.0, 0.3, 4.0)], 8, opts, bag)
    records = list(read_records(path))
    left = [s for t, s, _ in records if t == "/stereo/left/image_raw"]
    assert len(left) == len(trace.stereo_ms) >= 5  # 1.5 Hz over 4 s
    assert left == sorted(left)
    return records


def test_drive_with_stereo_is_deterministic_and_in_order(tmp_path: Path) -> None:
    a = _stereo_bag(tmp_path / "a")
    b = _stereo_bag(tmp_path / "b")
    assert len(a) == len(b)
    for (ta, sa, ra), (tb, sb, rb) in zip(a, b, strict=True):
        assert (ta, sa) == (tb, sb)
        assert ra == rb
