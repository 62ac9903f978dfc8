"""The live pose replayed over a recorded mission against ground truth: at every pose
the run published (`/localization/odometry`, one per navigation cycle), the position
error of that recorded pose and of the pose today's fuser (`live_pose.FusedPose`) gives
from the same records, both against `/ground_truth/odometry` (unaligned, `map`). So a
bag recorded before a fusion change measures the change in one pass: the recorded
column is the old code, the replayed one the new.

    .venv/bin/python benchmarks/live_pose_ate.py BAG [--scenario devon-2001] [--json]

BAG is a physics mission's bag (`sunsync mission run --fidelity physics`). The replay
sees what the bag kept: the `mission` profile records the IMU at 10 Hz (the run's fuser
had 50 Hz) and parked odometry at 1 Hz (5 Hz). Bags recorded before c86cd43 keep parked
odometry off the fixes' whole seconds, so that no parked replayed keyframe is anchored.
Over an 18 h bag it takes about 15 minutes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

FUSED = ("/wheel_odom", "/imu/data", "/gnss/fix", "/gnss/heading", "/tilt")
TRUTH, RECORDED = "/ground_truth/odometry", "/localization/odometry"
OFF_M = 0.3  # a pose this far off counts as an excursion (3x issue 8's 10 cm ATE target)
HOUR_NS = 3_600_000_000_000


def replay(bag: Path, scenario: str) -> dict[str, Any]:
    from sunsync.datasets.bags.io import read_records
    from sunsync.datasets.geodesy import EnuFrame
    from sunsync.datasets.scenarios import load_scenario
    from sunsync.localization.live_pose import FusedPose
    from sunsync.localization.sensor_set import Extrinsic

    from sunsync.closed_loop import GNSS_ANTENNA_M

    site = load_scenario(scenario).site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    pose = FusedPose(frame, {"gnss": Extrinsic(GNSS_ANTENNA_M)})
    truth_t: list[int] = []
    truth_xyz: list[tuple[float, float, float]] = []
    rows: list[tuple[int, int, float, float, float, float, float, float]] = []
    for topic, _, record in read_records(bag, (*FUSED, TRUTH, RECORDED)):
        if topic == TRUTH:
            truth_t.append(record.t_ns)
            truth_xyz.append(record.position_m)
        elif topic == RECORDED:
            got = pose.current()
            if got is not None:
                rows.append((record.t_ns, got[0], *record.position_m, *got[1][:3, 3]))
        else:
            pose.add(record)
    if not rows or not truth_t:
        raise SystemExit(f"error: {bag} holds no {RECORDED} with {TRUTH} to compare")
    a = np.array(rows, dtype=np.float64)
    tt, txyz = np.array(truth_t, dtype=np.float64), np.array(truth_xyz)

    def truth_at(t: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t, tt, txyz[:, i]) for i in range(3)])

    err = {
        "recorded": np.linalg.norm(a[:, 2:5] - truth_at(a[:, 0]), axis=1),
        "replayed": np.linalg.norm(a[:, 5:8] - truth_at(a[:, 1]), axis=1),
    }
    hour = ((a[:, 0] - a[0, 0]) // HOUR_NS).astype(int)
    by_hour = [
        {"hour": int(h)}
        | {f"{k}_ate_m": float(np.sqrt(np.mean(e[hour == h] ** 2))) for k, e in err.items()}
        for h in np.unique(hour)
    ]
    return {
        "benchmark": "live_pose_ate",
        "bag": str(bag),
        "poses": len(a),
        **{
            name: {
                "ate_m": float(np.sqrt(np.mean(e**2))),
                "p99_m": float(np.percentile(e, 99)),
                "max_m": float(e.max()),
                "poses_off": int((e > OFF_M).sum()),
                "ate_without_off_m": float(np.sqrt(np.mean(e[e <= OFF_M] ** 2))),
            }
            for name, e in err.items()
        },
        "off_m": OFF_M,
        "gnss_rejected": pose.fuser.gnss_rejected,
        "by_hour": by_hour,
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("bag", type=Path, help="a physics mission's bag")
    ap.add_argument("--scenario", default="devon-2001", help="the bag's scenario (its site)")
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    args = ap.parse_args()
    from sunsync.datasets.errors import SunsyncError

    try:
        out = replay(args.bag, args.scenario)
    except SunsyncError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"{out['bag']}: {out['poses']} published poses against ground truth")
    off = f"> {OFF_M:g} m"
    print(f"{'':>9} {'ATE m':>8} {'p99 m':>8} {'max m':>8} {off:>8} {'ATE rest m':>11}")
    for name in ("recorded", "replayed"):
        r = out[name]
        print(
            f"{name:>9} {r['ate_m']:8.4f} {r['p99_m']:8.3f} {r['max_m']:8.2f} "
            f"{r['poses_off']:8d} {r['ate_without_off_m']:11.4f}"
        )
    print("by hour (ATE m, recorded / replayed):")
    for h in out["by_hour"]:
        print(f"  {h['hour']:>3} h  {h['recorded_ate_m']:.4f} / {h['replayed_ate_m']:.4f}")


if __name__ == "__main__":
    main()
