"""Batch throughput of `sunsync bags process` on Dask: 2 workers against 1.

    PYTHONSAFEPATH=1 .venv/bin/python benchmarks/localization_dask.py [--bags 8]
        [--minutes 10] [--repeat 1] [--bags-dir DIR] [--json]

Generates `--bags` kinematic-world bags of `--minutes` each (odometry 20 Hz, GPS
5 Hz, tilt 10 Hz, ground truth; different seeds and routes), then processes
them all (`sunsync.bags_process.run_jobs`, the command's engine, outputs
written) on a LocalCluster of 1 worker and of 2 workers, one thread each.
Cluster start-up, including each worker's first use of the fusion stack (one
bag processed on each worker and thrown away: imports, numba's JIT or cache
load, GTSAM), is timed apart and excluded. `dask_speedup_2v1` is the ratio of
batch wall times (equal work), the median over `--repeat` runs;
`task_slowdown_2v1` says how much the machine's other load slowed each task
when two ran at once (1.0: each worker had a core to itself).

The kinematic world integrates at 0.1 s, which caps its sensors at 10 Hz; here
its step is 0.05 s (`DT_S` patched for the generation only) so that odometry
runs at 20 Hz.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np

TOPICS = ("/wheel_odom", "/gnss/fix", "/tilt", "/ground_truth/odometry")
TOPIC_MAP = """\
[sensors.odometry]
topic = "/wheel_odom"
use = ["twist"]

[sensors.gnss]
topic = "/gnss/fix"
T_base_sensor = { xyz_m = [0.0, 0.0, 0.0], rpy_rad = [0.0, 0.0, 0.0] }

[sensors.tilt]
topic = "/tilt"

[ground_truth]
topic = "/ground_truth/odometry"
align = "posyaw"
"""
SIM_DT_S = 0.05  # for 20 Hz odometry


def _route(rng: np.random.Generator, duration_s: float, speed_mps: float) -> np.ndarray:
    """An L-shaped route a little longer than `duration_s` at `speed_mps` (the bag is
    cut at `duration_s`), in a random direction."""
    leg_m = 1.1 * speed_mps * duration_s / 2
    heading = rng.uniform(0, 2 * np.pi)
    turn = heading + rng.choice([-1.0, 1.0]) * np.pi / 2
    a = leg_m * np.array([np.cos(heading), np.sin(heading)])
    b = a + leg_m * np.array([np.cos(turn), np.sin(turn)])
    return np.array([[0.0, 0.0], a, b])


def generate_bags(folder: Path, n_bags: int, minutes: float, seed: int = 7) -> list[Path]:
    """`n_bags` kinematic-world bags of `minutes` each in `folder` (MCAP)."""
    from sunsync.datasets.bags import BagWriter
    from sunsync.datasets.bags.profiles import PROFILES
    from sunsync.datasets.scenarios import load_scenario, load_terrain
    from sunsync.datasets.sunlight import Ephemeris
    from sunsync.datasets.sunlight.table import SunTable
    from sunsync.sim import kinematic

    sc = load_scenario("devon-2001")
    sc = dataclasses.replace(
        sc,
        sensors=dataclasses.replace(
            sc.sensors, odometry_rate_hz=20.0, gnss_rate_hz=5.0, tilt_rate_hz=10.0
        ),
    )
    dem = load_terrain(sc).dem
    t0 = sc.mission.start_window_open_ns + 18 * 3_600_000_000_000  # near local noon
    duration_s = 60.0 * minutes
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + int(2 * duration_s * 1e9), step_s=300)
    speed = 0.25  # Table 1's nominal speed
    paths = []
    for k in range(n_bags):
        rng = np.random.default_rng(seed + k)
        xy = _route(rng, duration_s, speed)
        seg = np.hypot(*np.diff(xy, axis=0).T)
        t = t0 + np.round(np.concatenate([[0.0], np.cumsum(seg)]) / speed * 1e9).astype(np.int64)
        v = np.array([speed, speed, 0.0])
        yaw = np.arctan2(*np.diff(xy, axis=0)[[0, 1, 1]].T[::-1])
        path = folder / f"sim_{k:02d}"
        with mock.patch.object(kinematic, "DT_S", SIM_DT_S):
            world = kinematic.KinematicWorld(sc, dem, xy, v, t, yaw, sun, rng)
            with BagWriter(path, profile=PROFILES["full"]) as bag:
                for chunk in world.run(t0 + int(duration_s * 1e9), chunk_s=120.0):
                    for topic, record in chunk.records:
                        if topic in TOPICS:
                            bag.write(topic, record)
        paths.append(path)
    return paths


def _warm(bag: str, topic_map: Any, scratch: str) -> bool:
    """Process one bag on this worker, outputs thrown away: the imports, numba's JIT
    (or its cache load) and GTSAM's first use belong to start-up, not to the batch."""
    from sunsync.bags_process import BagJob, process_bag

    folder = Path(scratch) / f"warm-{os.getpid()}"
    entry = process_bag(BagJob(bag, str(folder), topic_map, {}))
    shutil.rmtree(folder, ignore_errors=True)
    return entry["status"] == "ok"


def _batch(workers: int, bags: list[Path], topic_map: Any, out: Path) -> dict[str, Any]:
    """Start-up s, batch wall s and the failures on a fresh LocalCluster of `workers`."""
    from sunsync.bags_process import dask_client, make_jobs, run_jobs

    shutil.rmtree(out, ignore_errors=True)
    jobs = make_jobs(bags, out, [topic_map] * len(bags))
    t0 = time.perf_counter()
    with dask_client(workers) as client:
        client.wait_for_workers(workers)
        client.run(_warm, str(bags[0]), topic_map, str(out.parent))
        startup_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        entries = run_jobs(client, jobs)
        wall_s = time.perf_counter() - t1
    failures = [f"{e['path']}: {e['reason']}" for e in entries if e["status"] != "ok"]
    task_s = sum(e["wall_s"] or 0.0 for e in entries)
    return {"startup_s": startup_s, "wall_s": wall_s, "task_s": task_s, "failures": failures}


def _bags(folder: Path | None, tmp: Path, n_bags: int, minutes: float, seed: int) -> list[Path]:
    """The simulator bags: reused from `folder` when it holds them for these
    parameters, else generated (into `folder`, or a temporary one)."""
    if folder is None:
        return generate_bags(tmp / "bags", n_bags, minutes, seed)
    stamp = folder / "parameters.json"
    params = {"bags": n_bags, "minutes": minutes, "seed": seed, "dt_s": SIM_DT_S}
    if stamp.is_file() and json.loads(stamp.read_text()) == params:
        return sorted(p for p in folder.iterdir() if p.is_dir())
    shutil.rmtree(folder, ignore_errors=True)
    bags = generate_bags(folder, n_bags, minutes, seed)
    stamp.write_text(json.dumps(params))
    return bags


def measure_dask_speedup(
    n_bags: int = 8,
    minutes: float = 10.0,
    repeat: int = 1,
    seed: int = 7,
    bags_dir: Path | None = None,
) -> dict[str, Any]:
    """Throughput of 2 Dask workers against 1 over `n_bags` simulator bags (kept in
    `bags_dir` for the next run when given)."""
    from sunsync.topic_map import topic_map_from_text

    topic_map = topic_map_from_text(TOPIC_MAP, "benchmarks/localization_dask.py")
    with tempfile.TemporaryDirectory(prefix="sunsync-dask-bench-") as tmp:
        t0 = time.perf_counter()
        bags = _bags(bags_dir, Path(tmp), n_bags, minutes, seed)
        generate_s = time.perf_counter() - t0
        runs: dict[int, list[dict[str, Any]]] = {1: [], 2: []}
        for _ in range(repeat):
            for workers in (1, 2):
                runs[workers].append(_batch(workers, bags, topic_map, Path(tmp) / f"out{workers}"))
    wall = {w: statistics.median(r["wall_s"] for r in runs[w]) for w in runs}
    startup = {w: statistics.median(r["startup_s"] for r in runs[w]) for w in runs}
    task = {w: statistics.median(r["task_s"] for r in runs[w]) for w in runs}
    failures = sorted({f for w in runs for r in runs[w] for f in r["failures"]})
    return {
        "benchmark": "localization_dask",
        "bags": n_bags,
        "bag_minutes": minutes,
        "repeat": repeat,
        "generate_s": generate_s,
        "batch_wall_s_1_worker": wall[1],
        "batch_wall_s_2_workers": wall[2],
        "throughput_bags_per_min_1_worker": 60.0 * n_bags / wall[1],
        "throughput_bags_per_min_2_workers": 60.0 * n_bags / wall[2],
        "cluster_startup_s_1_worker": startup[1],
        "cluster_startup_s_2_workers": startup[2],
        "dask_speedup_2v1": wall[1] / wall[2],
        # summed per-bag task time, 2 workers over 1: 1.0 when each worker has a core to
        # itself; above 1 the machine's other load (or memory bandwidth) slowed the tasks
        "task_slowdown_2v1": task[2] / task[1],
        "target_speedup": 1.7,
        "failures": failures,  # a failed bag is less work: the ratio then means little
        "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--bags", type=int, default=8)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--bags-dir", type=Path, help="keep the generated bags here for re-runs")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    r = measure_dask_speedup(args.bags, args.minutes, args.repeat, bags_dir=args.bags_dir)
    if args.json:
        print(json.dumps(r))
        return
    print(f"{r['bags']} simulator bags of {r['bag_minutes']:g} min", end=" ")
    print(f"(generated in {r['generate_s']:.1f} s)")
    print(f"{'workers':>8} {'start-up s':>11} {'batch s':>9} {'bags/min':>9}")
    for w, label in ((1, "1_worker"), (2, "2_workers")):
        print(
            f"{w:>8} {r[f'cluster_startup_s_{label}']:>11.2f} {r[f'batch_wall_s_{label}']:>9.2f} "
            f"{r[f'throughput_bags_per_min_{label}']:>9.1f}"
        )
    print(
        f"dask_speedup_2v1 = {r['dask_speedup_2v1']:.2f} (target >= {r['target_speedup']});",
        end=" ",
    )
    print(f"{r['cpu_count']} CPUs, load average {r['load_average_1min']:.1f} at the end;", end=" ")
    print(f"per-bag tasks ran {r['task_slowdown_2v1']:.2f}x slower with 2 workers")
    for failure in r["failures"]:
        print(f"failed: {failure}")


if __name__ == "__main__":
    main()
