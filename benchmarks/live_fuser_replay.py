"""The live pose's fuser replayed over a recorded mission: the full iSAM2 smoother
against the fixed-lag one (`OnlineFuser(lag_s=...)`), fed the same records in one loop
and asked for the pose at every navigation cycle (1.5 Hz of bag time), as the closed
loop asks. Prints each one's update cost by keyframe count and how far apart their live
poses are.

    .venv/bin/python benchmarks/live_fuser_replay.py BAG [--lag-s 120] [--keyframes N]
        [--json]

BAG is a physics mission's bag (`sunsync mission run --fidelity physics`: wheel
odometry, dGPS fixes and heading, tilt); its site is devon-2001's unless `--scenario`
says otherwise. A whole day of driving holds ~50k keyframes and takes about 20 minutes.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

TOPICS = ("/wheel_odom", "/gnss/fix", "/gnss/heading", "/tilt")
BIN = 4000  # keyframes per row of the table
CYCLE_HZ = 1.5  # the navigation cycle's rate (paper Table 3)


def replay(bag: Path, scenario: str, lag_s: float, keyframes: int | None) -> dict[str, Any]:
    from sunsync.datasets.bags.io import read_records
    from sunsync.datasets.geodesy import EnuFrame
    from sunsync.datasets.scenarios import load_scenario
    from sunsync.localization.live_pose import FusedPose
    from sunsync.localization.sensor_set import Extrinsic

    from sunsync.closed_loop import GNSS_ANTENNA_M

    site = load_scenario(scenario).site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    extrinsics = {"gnss": Extrinsic(GNSS_ANTENNA_M)}
    poses = {
        "full": FusedPose(frame, extrinsics, lag_s=None),
        "lag": FusedPose(frame, extrinsics, lag_s=lag_s),
    }
    cycle_ns = round(1e9 / CYCLE_HZ)
    next_ns: int | None = None
    rows: list[tuple[int, float, float, float]] = []  # keyframes, full s, lag s, |d| m
    for _, t_ns, record in read_records(bag, TOPICS):
        for pose in poses.values():
            pose.add(record)
        next_ns = t_ns if next_ns is None else next_ns
        if t_ns < next_ns:
            continue
        next_ns += cycle_ns
        got, cost = {}, {}
        for name, pose in poses.items():
            wall0 = time.perf_counter()
            got[name] = pose.current()
            cost[name] = time.perf_counter() - wall0
        if got["full"] is None or got["lag"] is None:
            continue
        gap_m = float(np.linalg.norm(got["full"][1][:3, 3] - got["lag"][1][:3, 3]))
        k = len(poses["full"].fuser.key_t_ns)
        rows.append((k, cost["full"], cost["lag"], gap_m))
        if keyframes is not None and k >= keyframes:
            break
    if not rows:
        raise SystemExit(f"error: {bag} holds no fused pose (topics {', '.join(TOPICS)})")
    a = np.array(rows)
    table = []
    for lo in range(0, int(a[:, 0].max()) + 1, BIN):
        sel = (a[:, 0] >= lo) & (a[:, 0] < lo + BIN)
        if sel.any():
            table.append(
                {
                    "keyframes": [lo, lo + BIN],
                    "cycles": int(sel.sum()),
                    "full_median_ms": round(float(np.median(a[sel, 1])) * 1e3, 3),
                    "full_mean_ms": round(float(a[sel, 1].mean()) * 1e3, 3),
                    "lag_median_ms": round(float(np.median(a[sel, 2])) * 1e3, 3),
                    "lag_mean_ms": round(float(a[sel, 2].mean()) * 1e3, 3),
                }
            )
    return {
        "benchmark": "live_fuser_replay",
        "bag": str(bag),
        "lag_s": lag_s,
        "keyframes": int(a[:, 0].max()),
        "cycles": len(a),
        "full_total_s": round(float(a[:, 1].sum()), 2),
        "lag_total_s": round(float(a[:, 2].sum()), 2),
        "pose_gap_m": {
            "median": float(np.median(a[:, 3])),
            "p99": float(np.percentile(a[:, 3], 99)),
            "max": float(a[:, 3].max()),
        },
        "by_keyframes": table,
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("bag", type=Path, help="a physics mission's bag")
    ap.add_argument("--scenario", default="devon-2001", help="the bag's scenario (its site)")
    ap.add_argument("--lag-s", type=float, default=None, help="default: the live pose's")
    ap.add_argument("--keyframes", type=int, default=None, help="stop after this many")
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    args = ap.parse_args()
    from sunsync.datasets.errors import SunsyncError
    from sunsync.localization.live_pose import LIVE_LAG_S

    lag_s = LIVE_LAG_S if args.lag_s is None else args.lag_s
    try:
        out = replay(args.bag, args.scenario, lag_s, args.keyframes)
    except SunsyncError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"{out['bag']}: {out['keyframes']} keyframes, {out['cycles']} cycles, lag {lag_s:g} s")
    print(f"{'keyframes':>15} {'cycles':>7} {'full median/mean ms':>21} {'lag median/mean ms':>20}")
    for r in out["by_keyframes"]:
        lo, hi = r["keyframes"]
        full = f"{r['full_median_ms']:.2f} / {r['full_mean_ms']:.2f}"
        lag = f"{r['lag_median_ms']:.2f} / {r['lag_mean_ms']:.2f}"
        print(f"{lo:>7}-{hi:<7} {r['cycles']:>7} {full:>21} {lag:>20}")
    gap = out["pose_gap_m"]
    ratio = out["full_total_s"] / out["lag_total_s"] if out["lag_total_s"] > 0 else math.inf
    print(
        f"total: full {out['full_total_s']:.1f} s, lag {out['lag_total_s']:.1f} s "
        f"({ratio:.1f}x); live poses apart by median {gap['median'] * 1e3:.3f} mm, "
        f"p99 {gap['p99'] * 1e3:.3f} mm, max {gap['max'] * 1e3:.3f} mm"
    )


if __name__ == "__main__":
    main()
