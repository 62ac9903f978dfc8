"""Our SGBM defaults against plain SGBM on Middlebury 2014 *motorcycle* (the ground
truth scikit-image ships): at least as good on bad > 1 px, bad > 2 px and density."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from sunsync.perception.stereo import DisparityMatcher
from sunsync.perception.stereo_params import StereoParams


def _scores(disp: np.ndarray, gt: np.ndarray) -> tuple[float, float, float]:
    truth = np.isfinite(gt)
    both = truth & np.isfinite(disp)
    err = np.abs(disp[both] - gt[both])
    return float((err > 1).mean()), float((err > 2).mean()), float(both.sum() / truth.sum())


def test_defaults_beat_plain_sgbm_on_motorcycle() -> None:
    data = pytest.importorskip("skimage.data")
    left_rgb, right_rgb, gt = data.stereo_motorcycle()  # invalid truth is inf
    left = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY)
    right = cv2.cvtColor(right_rgb, cv2.COLOR_RGB2GRAY)
    b = 5
    plain = cv2.StereoSGBM.create(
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
    ).compute(left, right)
    base = np.where(plain >= 0, plain / 16.0, np.nan)
    ours = DisparityMatcher(StereoParams(), 80).compute(left, right)
    b1, b2, dens = _scores(base, gt)
    o1, o2, odens = _scores(ours, gt)
    # the figures for plain SGBM on this grey pair: 0.079, 0.060, 0.848
    assert (b1, b2, dens) == pytest.approx((0.079, 0.060, 0.848), abs=0.001)
    assert o1 <= b1 and o2 <= b2 and odens >= dens
