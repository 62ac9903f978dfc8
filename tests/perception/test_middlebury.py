"""Our SGBM defaults against plain SGBM on Middlebury 2014 *motorcycle* (the ground
truth scikit-image ships): at least as good on bad > 1 px, bad > 2 px and density.
The baseline and the scores are the benchmark's own (benchmarks/stereo_middlebury.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import pytest
from sunsync.perception.stereo import DisparityMatcher
from sunsync.perception.stereo_params import StereoParams

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from stereo_middlebury import baseline_sgbm, scores


def test_defaults_beat_plain_sgbm_on_motorcycle() -> None:
    data = pytest.importorskip("skimage.data")
    left_rgb, right_rgb, gt = data.stereo_motorcycle()  # invalid truth is inf
    left = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY)
    right = cv2.cvtColor(right_rgb, cv2.COLOR_RGB2GRAY)
    base = scores(baseline_sgbm(left, right), gt)
    ours = scores(DisparityMatcher(StereoParams(), 80).compute(left, right), gt)
    # the figures for plain SGBM on this grey pair: 0.079, 0.060, 0.848
    assert (base["bad1"], base["bad2"], base["density"]) == pytest.approx(
        (0.079, 0.060, 0.848), abs=0.001
    )
    assert ours["bad1"] <= base["bad1"] and ours["bad2"] <= base["bad2"]
    assert ours["density"] >= base["density"]
