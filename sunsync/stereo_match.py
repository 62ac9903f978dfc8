"""The closed loop's stereo matching, run in the stereo worker beside the renderer.

Matching the pair (OpenCV's SGBM, ~16 ms at 320 x 240) was the main process's largest
share of a navigation cycle after the physics and the laser, while the worker, which
renders the pair, had CPU to spare (session 12: main ~0.24 s of CPU per driven second,
worker ~0.14). The closed loop hands the worker a `WorkerMatcher`; the worker matches
each frame once rendered and sends the disparity back with it, and the main process
reprojects, filters and maps it as before. The disparity is the in-process pipeline's
(the same code on the same images; tests/sim/test_stereo_worker.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sunsync.datasets.records import CameraInfo, Image
from sunsync.perception.stereo import StereoPipeline, grey, stereo_rig
from sunsync.perception.stereo_params import StereoParams

Records = list[tuple[str, object]]


def stereo_pair(records: Records) -> tuple[Image, Image, CameraInfo, CameraInfo]:
    """Left and right images and calibrations out of the renderer's contract records."""
    by_topic = dict(records)
    left, right = by_topic["/stereo/left/image_raw"], by_topic["/stereo/right/image_raw"]
    li, ri = by_topic["/stereo/left/camera_info"], by_topic["/stereo/right/camera_info"]
    if not (
        isinstance(left, Image)
        and isinstance(right, Image)
        and isinstance(li, CameraInfo)
        and isinstance(ri, CameraInfo)
    ):
        raise TypeError("the renderer's stereo records are not Image and CameraInfo records")
    return left, right, li, ri


class WorkerMatcher:
    """A frame's records to its filtered disparity (NaN invalid), with `params`; the
    pipeline is built from the first frame's calibration. Picklable before first use,
    so that it can be sent to the worker process."""

    def __init__(self, params: StereoParams) -> None:
        self.params = params
        self._pipeline: StereoPipeline | None = None

    def __call__(self, records: Records) -> NDArray[np.float32]:
        left, right, left_info, right_info = stereo_pair(records)
        if self._pipeline is None:
            self._pipeline = StereoPipeline(stereo_rig(left_info, right_info), self.params)
        rig = self._pipeline.rig
        return self._pipeline.disparity(grey(left, rig), grey(right, rig))
