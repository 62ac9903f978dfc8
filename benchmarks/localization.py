"""The localization issue's figures, on the kinematic world (sim/kinematic.py and
sim/sensors.py) driving a 1 km loop at 0.3 m/s on devon-2001's terrain (994 m in
about 55 minutes):

- `ate_rmse_m_dgps`, `heading_rmse_deg_dgps`: wheel odometry from ticks and the
  axle angle (20 Hz), tilt (10 Hz, 0.2 deg), dGPS (5 Hz, 2 cm) and dual-antenna
  heading (5 Hz, 0.2 deg), with two 60 s drop-outs of both; odometry alone
  (with tilt) beside each, its start pose given.
- `gps_denied_final_error_pct`: final position error of odometry + tilt, in % of
  the distance driven over the loop. `gps_denied_final_error_pct_vo` adds stereo
  VO on the simulator's rendered pair (benchmarks/localization_vo.py) over the
  loop's first 120 s, beside `gps_denied_final_error_pct_segment_odometry`, the
  same segment without VO (rendering the whole loop would take 6600 pairs).
- `batch_realtime_factor`: recording duration over the wall time of batch fusion
  of odometry 20 Hz, GPS 5 Hz and tilt 10 Hz (covariance at the last keyframe).
- `isam2_update_ms`: median wall time of an OnlineFuser.update() that adds a
  keyframe (factor building, iSAM2 update, marginal covariance), over 20 min.
- `dask_speedup_2v1`: benchmarks/localization_dask.py's measure_dask_speedup().

The kinematic world emits no heading; the benchmark draws it from the true yaw
with 0.2 deg noise, seeded. Medians over `--seeds` seeded runs.

    .venv/bin/python benchmarks/localization.py [--json] [--seeds 3] [--no-dask] [--no-vo]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
from sunsync.datasets.records import GnssFix, GnssHeading, JointStates, Odometry, Tilt
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.localization.fusion import FusedTrajectory
from sunsync.localization.metrics import associate
from sunsync.localization.online import OnlineFuser
from sunsync.localization.sensor_set import SensorSet, fuse
from sunsync.localization.wheel_odometry import odometry_from_joint_states
from sunsync.sim.kinematic import KinematicWorld

SPEED_MPS = 0.3
HEADING_SIGMA_RAD = np.radians(0.2)
DROPOUTS_S = ((900.0, 960.0), (2400.0, 2460.0))
HOUR_NS = 3_600_000_000_000


def _loop(t0_ns: int) -> tuple[np.ndarray, ...]:
    """A 300 m x 200 m rectangle (1 km) from the origin, 1 m apart, at SPEED_MPS."""
    corners = np.array([[0, 0], [300, 0], [300, 200], [0, 200], [0, 0]], dtype=np.float64)
    pts = [corners[0]]
    for a, b in itertools.pairwise(corners):
        n = int(np.hypot(*(b - a)))
        pts += [a + (b - a) * (i + 1) / n for i in range(n)]
    xy = np.array(pts)
    seg = np.hypot(*np.diff(xy, axis=0).T)
    t_ns = t0_ns + np.round(np.concatenate([[0.0], np.cumsum(seg)]) / SPEED_MPS * 1e9)
    yaw = np.arctan2(*np.diff(xy, axis=0).T[::-1])
    speed = np.full(len(xy), SPEED_MPS)
    speed[-1] = 0.0
    return xy, speed, t_ns.astype(np.int64), np.append(yaw, yaw[-1])


@dataclasses.dataclass
class Traverse:
    frame: Any
    geometry: Any
    joints: list[JointStates]
    gnss: list[GnssFix]
    tilt: list[Tilt]
    truth: list[Odometry]


def simulate(seed: int) -> Traverse:
    sc = load_scenario("devon-2001")
    sc = dataclasses.replace(
        sc,
        sensors=dataclasses.replace(
            sc.sensors,
            odometry_rate_hz=20.0,
            gnss_rate_hz=5.0,
            gnss_sigma_m=0.02,
            tilt_rate_hz=10.0,
        ),
    )
    dem = load_terrain(sc).dem
    t0 = sc.mission.start_window_open_ns + 18 * HOUR_NS
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 4 * HOUR_NS, step_s=600)
    xy, speed, t, yaw = _loop(t0)
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(seed))
    out = Traverse(world.frame, sc.rover.geometry, [], [], [], [])
    for chunk in world.run(t0 + 2 * HOUR_NS, 600.0):
        for topic, rec in chunk.records:
            if topic == "/joint_states":
                out.joints.append(rec)  # type: ignore[arg-type]
            elif topic == "/gnss/fix":
                out.gnss.append(rec)  # type: ignore[arg-type]
            elif topic == "/tilt":
                out.tilt.append(rec)  # type: ignore[arg-type]
            elif topic == "/ground_truth/odometry":
                out.truth.append(rec)  # type: ignore[arg-type]
    return out


def _heading(truth: list[Odometry], rng: np.random.Generator) -> list[GnssHeading]:
    """Dual-antenna heading at 5 Hz from the true attitude (pitch at twice the noise)."""
    t = np.array([o.t_ns for o in truth], dtype=np.int64)
    keep = np.flatnonzero(t % 200_000_000 == 0)
    ypr = Rotation.from_quat([truth[i].quat_wxyz for i in keep], scalar_first=True).as_euler("ZYX")
    noise = rng.normal(0.0, 1.0, (len(keep), 2)) * [HEADING_SIGMA_RAD, 2 * HEADING_SIGMA_RAD]
    return [
        GnssHeading(
            int(t[i]),
            "gnss",
            float(ypr[k, 0] + noise[k, 0]),
            float(ypr[k, 1] + noise[k, 1]),
            HEADING_SIGMA_RAD**2,
            (2 * HEADING_SIGMA_RAD) ** 2,
        )
        for k, i in enumerate(keep)
    ]


def _without_dropouts(records: list[Any], t0_ns: int) -> list[Any]:
    def out(t_ns: int) -> bool:
        s = (t_ns - t0_ns) / 1e9
        return any(a <= s < b for a, b in DROPOUTS_S)

    return [r for r in records if not out(r.t_ns)]


def _errors(
    fused: FusedTrajectory, truth: list[Odometry], start_aligned: bool
) -> tuple[float, float, float, float]:
    """(ATE RMSE m, heading RMSE deg, final error m, distance m). Without GNSS the fused
    world is the first pose's level frame: truth is then expressed in it."""
    gt_t = np.array([o.t_ns for o in truth], dtype=np.int64)
    gt_p = np.array([o.position_m for o in truth], dtype=np.float64)
    gt_r = Rotation.from_quat([o.quat_wxyz for o in truth], scalar_first=True)
    i, j = associate(fused.t_ns, gt_t)
    est_p = fused.position_m[i]
    est_r = Rotation.from_quat(fused.quat_wxyz[i], scalar_first=True)
    if start_aligned:
        # tilt fixes roll and pitch, so that frame is level, turned by the first yaw
        r0 = Rotation.from_euler("Z", gt_r[j[0]].as_euler("ZYX")[0])
        ref_p = r0.inv().apply(gt_p[j] - gt_p[j[0]])
        ref_r = r0.inv() * gt_r[j]
    else:
        ref_p = gt_p[j] - np.array(fused.origin_enu_m)
        ref_r = gt_r[j]
    err = np.linalg.norm(est_p - ref_p, axis=1)
    yaw_err = (est_r * ref_r.inv()).as_euler("ZYX")[:, 0]
    distance = float(np.sum(np.linalg.norm(np.diff(gt_p[j], axis=0), axis=1)))
    return (
        float(np.sqrt(np.mean(err**2))),
        float(np.degrees(np.sqrt(np.mean(yaw_err**2)))),
        float(err[-1]),
        distance,
    )


def _isam2_update_ms(sensors: SensorSet, minutes: float) -> float:
    t0 = sensors.odometry[0].t_ns
    end = t0 + int(minutes * 60e9)
    streams = [*sensors.odometry, *sensors.gnss, *sensors.heading, *sensors.tilt]
    records = sorted((r for r in streams if r.t_ns < end), key=lambda r: r.t_ns)
    online = OnlineFuser(enu_frame=sensors.enu_frame)
    times = []
    for r in records:
        online.add(r)
        if isinstance(r, Odometry):
            n = len(online.key_t_ns)
            start = time.perf_counter()
            online.update()
            if len(online.key_t_ns) > n:
                times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def run_seed(seed: int, with_vo: bool = True) -> dict[str, float]:
    tr = simulate(seed)
    odom = odometry_from_joint_states(tr.joints, tr.geometry)
    t0 = odom[0].t_ns
    duration_s = (odom[-1].t_ns - t0) / 1e9
    heading = _heading(tr.truth, np.random.default_rng(seed + 1000))
    full = SensorSet(
        odometry=odom,
        gnss=_without_dropouts(tr.gnss, t0),
        heading=_without_dropouts(heading, t0),
        tilt=tr.tilt,
        enu_frame=tr.frame,
    )
    fused = fuse(full, covariance_t_ns=[])
    ate, head, _, distance = _errors(fused, tr.truth, start_aligned=False)
    alone = fuse(SensorSet(odometry=odom, tilt=tr.tilt), covariance_t_ns=[])
    ate_o, head_o, final_o, _ = _errors(alone, tr.truth, start_aligned=True)
    bag = SensorSet(odometry=odom, gnss=tr.gnss, tilt=tr.tilt, enu_frame=tr.frame)
    start = time.perf_counter()
    fuse(bag, covariance_t_ns=[odom[-1].t_ns])
    batch_s = time.perf_counter() - start
    vo = _vo(tr, odom, seed) if with_vo else {}
    return {
        **vo,
        "ate_rmse_m_dgps": ate,
        "heading_rmse_deg_dgps": head,
        "ate_rmse_m_odometry_alone": ate_o,
        "heading_rmse_deg_odometry_alone": head_o,
        "gps_denied_final_error_pct": 100.0 * final_o / distance,
        "distance_m": distance,
        "duration_s": duration_s,
        "batch_fusion_s": batch_s,
        "batch_realtime_factor": duration_s / batch_s,
        "isam2_update_ms": _isam2_update_ms(full, 20.0),
        "keyframes": float(len(fused.t_ns)),
    }


def _vo(tr: Traverse, odom: list[Odometry], seed: int) -> dict[str, float]:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from localization_vo import measure_vo_segment  # type: ignore[import-not-found]

    return dict(measure_vo_segment(tr, odom, seed))


def _dask() -> dict[str, Any] | None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    try:
        from localization_dask import measure_dask_speedup  # type: ignore[import-not-found]
    except ImportError:
        return None
    try:
        return dict(measure_dask_speedup())
    except Exception as exc:  # another helper's part: report its failure, keep ours
        return {"dask_speedup_2v1": None, "error": f"{type(exc).__name__}: {exc}"}


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    ap.add_argument("--seeds", type=int, default=3, help="seeded runs; medians are reported")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask throughput part")
    ap.add_argument("--no-vo", action="store_true", help="skip the rendered-stereo VO segment")
    args = ap.parse_args()
    start = time.perf_counter()
    runs = [run_seed(seed, not args.no_vo) for seed in range(1, args.seeds + 1)]
    median = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    dask = None if args.no_dask else _dask()
    result: dict[str, Any] = {
        "benchmark": "localization",
        "seeds": args.seeds,
        **{k: round(v, 4) for k, v in median.items()},
        "dask_speedup_2v1": None if dask is None else dask.get("dask_speedup_2v1"),
        "dask": dask,
        "targets": {
            "ate_rmse_m_dgps": "<= 0.05",
            "heading_rmse_deg_dgps": "<= 0.5",
            "gps_denied_final_error_pct": "<= 1.0",
            "batch_realtime_factor": ">= 1000",
            "isam2_update_ms": "<= 5",
            "dask_speedup_2v1": ">= 1.7",
        },
        "runs": runs,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    if args.json:
        print(json.dumps(result))
        return
    rows = [
        (
            "ATE RMSE, dGPS 2 cm + heading, 2 x 60 s drop-outs (m)",
            "ate_rmse_m_dgps",
            "ate_rmse_m_odometry_alone",
            "<= 0.05",
        ),
        (
            "heading RMSE, same (deg)",
            "heading_rmse_deg_dgps",
            "heading_rmse_deg_odometry_alone",
            "<= 0.5",
        ),
        (
            "no GPS (odometry + tilt): final error (% of distance)",
            "gps_denied_final_error_pct",
            None,
            "<= 1.0",
        ),
        *(
            [
                (
                    "no GPS, first 120 s: + stereo VO, final error (%)",
                    "gps_denied_final_error_pct_vo",
                    "gps_denied_final_error_pct_segment_odometry",
                    "<= 1.0",
                )
            ]
            if "gps_denied_final_error_pct_vo" in median
            else []
        ),
        ("batch fusion, x real time (1 core)", "batch_realtime_factor", None, ">= 1000"),
        ("online update per keyframe (ms, median)", "isam2_update_ms", None, "<= 5"),
    ]
    print(f"{'figure':58} {'fused':>10} {'odometry alone':>15} {'target':>8}")
    for label, key, alone, target in rows:
        other = f"{median[alone]:.4g}" if alone else ""
        print(f"{label:58} {median[key]:>10.4g} {other:>15} {target:>8}")
    speedup = result["dask_speedup_2v1"]
    shown = "n/a" if speedup is None else f"{speedup:.4g}"
    print(f"{'Dask 2 workers vs 1 (throughput)':58} {shown:>10} {'':>15} {'>= 1.7':>8}")
    print(
        f"distance {median['distance_m']:.0f} m over {median['duration_s']:.0f} s; "
        f"{args.seeds} seeds; wall {result['wall_s']} s"
    )


if __name__ == "__main__":
    main()
