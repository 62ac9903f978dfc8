"""Our stereo matcher against plain SGBM on a Middlebury-style pair with ground truth.

    benchmarks/stereo_middlebury.py [LEFT RIGHT GT_DISPARITY] [--invalid-value V]
                                    [--gt-scale S] [--params stereo.toml]

Without arguments it runs on Middlebury 2014 *motorcycle* as scikit-image ships it
(`skimage.data.stereo_motorcycle()`, ground truth invalid = inf). Both images are
converted to grey. Ground truth: `.npz` (key `disparity`, else the first array),
`.pfm` (Middlebury; inf = invalid), `.png` / `.tif` (raw values / S; 0 = invalid for
integer images, as Middlebury's and KITTI's PNGs). `--invalid-value V` marks raw value
V invalid as well. Non-finite truth is always invalid.

Prints one JSON line on stdout:
    {"bad1", "bad2", "density", "ms", "baseline": {"bad1", "bad2", "density", "ms"}}
bad* counts pixels where both estimate and truth are valid; density = estimated
pixels where the truth is valid / truth-valid pixels. `ms` is the median of
--repeats runs on one core (cv2.setNumThreads(1)). A table goes to stderr.
Baseline: numDisparities 80, block 5, P1 = 8 b^2, P2 = 32 b^2, uniqueness 10,
speckle 100/2, disp12MaxDiff 1, MODE_HH.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np


def read_pfm(path: Path) -> np.ndarray:
    """A PFM image (Middlebury's float disparity format): header, scale (negative:
    little-endian), rows stored bottom to top."""
    with path.open("rb") as f:
        kind = f.readline().strip()
        if kind not in (b"Pf", b"PF"):
            raise SystemExit(f"{path}: not a PFM file (header {kind!r})")
        width, height = (int(v) for v in f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4")
    channels = 3 if kind == b"PF" else 1
    img = data[: width * height * channels].reshape(height, width, channels)[..., 0]
    return np.flipud(img).astype(np.float32)


def read_gt(path: Path, invalid_value: float | None, scale: float) -> np.ndarray:
    """Ground-truth disparity in pixels, NaN where invalid."""
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with np.load(path) as z:
            raw = z["disparity"] if "disparity" in z.files else z[z.files[0]]
    elif suffix == ".pfm":
        raw = read_pfm(path)
    elif suffix in (".png", ".tif", ".tiff"):
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise SystemExit(f"{path}: cannot read the ground truth image")
        if raw.ndim == 3:
            raw = raw[..., 0]
        if invalid_value is None and raw.dtype.kind in "ui":
            invalid_value = 0.0
    else:
        raise SystemExit(f"{path}: ground truth must be .npz, .pfm, .png or .tif")
    gt = np.asarray(raw, dtype=np.float64)
    invalid = ~np.isfinite(gt)
    if invalid_value is not None:
        invalid |= gt == invalid_value
    gt = gt / scale
    gt[invalid] = np.nan
    return gt


def read_grey(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SystemExit(f"{path}: cannot read the image")
    return img


def scores(disp: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    truth = np.isfinite(gt)
    both = truth & np.isfinite(disp)
    err = np.abs(disp[both] - gt[both])
    return {
        "bad1": float((err > 1.0).mean()),
        "bad2": float((err > 2.0).mean()),
        "density": float(both.sum() / truth.sum()),
    }


def baseline_sgbm(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Plain SGBM with the common settings the issue names; NaN where unmatched."""
    b = 5
    sgbm = cv2.StereoSGBM.create(
        minDisparity=0,
        numDisparities=80,
        blockSize=b,
        P1=8 * b * b,
        P2=32 * b * b,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_HH,
    )
    d16 = sgbm.compute(left, right)
    disp = d16.astype(np.float32) / 16.0
    disp[d16 < 0] = np.nan
    return disp


def timed(fn: Callable[[], np.ndarray], repeats: int) -> tuple[np.ndarray, float]:
    times, out = [], np.empty(0)
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return out, statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("left", nargs="?", type=Path)
    ap.add_argument("right", nargs="?", type=Path)
    ap.add_argument("gt", nargs="?", type=Path, metavar="GT_DISPARITY")
    ap.add_argument("--invalid-value", type=float, default=None)
    ap.add_argument("--gt-scale", type=float, default=1.0, help="GT disparity = raw / S")
    ap.add_argument("--params", type=Path, default=None, help="our stereo TOML (default: ours)")
    ap.add_argument("--num-disparities", type=int, default=80, help="for ours, as the baseline")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="(the JSON line is always printed)")
    args = ap.parse_args()

    from sunsync.perception.stereo import DisparityMatcher
    from sunsync.perception.stereo_params import StereoParams, load_stereo_params

    if args.left is None:
        from skimage.data import stereo_motorcycle

        left_rgb, right_rgb, gt = stereo_motorcycle()
        left = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY)
        right = cv2.cvtColor(right_rgb, cv2.COLOR_RGB2GRAY)
        gt = np.where(np.isfinite(gt), gt, np.nan).astype(np.float64)
        name = "skimage motorcycle"
    elif args.right is None or args.gt is None:
        raise SystemExit("give LEFT RIGHT GT_DISPARITY, or nothing for the motorcycle pair")
    else:
        left, right = read_grey(args.left), read_grey(args.right)
        gt = read_gt(args.gt, args.invalid_value, args.gt_scale)
        name = str(args.left.parent)
    if left.shape != right.shape or left.shape != gt.shape:
        raise SystemExit(f"sizes differ: left {left.shape}, right {right.shape}, gt {gt.shape}")

    cv2.setNumThreads(1)
    params = load_stereo_params(args.params) if args.params else StereoParams()
    ours = DisparityMatcher(params, args.num_disparities)
    disp, ms = timed(lambda: ours.compute(left, right), args.repeats)
    base, base_ms = timed(lambda: baseline_sgbm(left, right), args.repeats)
    result = {**scores(disp, gt), "ms": ms, "baseline": {**scores(base, gt), "ms": base_ms}}

    b = result["baseline"]
    print(f"{name}: {left.shape[1]}x{left.shape[0]}, 1 core", file=sys.stderr)
    print(f"{'':10}{'bad>1':>8}{'bad>2':>8}{'density':>9}{'ms':>8}", file=sys.stderr)
    for label, r in (("ours", result), ("baseline", b)):
        print(
            f"{label:10}{r['bad1']:8.4f}{r['bad2']:8.4f}{r['density']:9.4f}{r['ms']:8.1f}",
            file=sys.stderr,
        )
    print(json.dumps(result))


if __name__ == "__main__":
    main()
