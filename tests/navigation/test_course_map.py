"""The course grid's disc maximum (OpenCV's dilation) against scipy's
`maximum_filter` with the same footprint, the slow obvious reference."""

import cv2
import numpy as np
import pytest
from scipy.ndimage import maximum_filter
from sunsync.navigation.course_map import _disc_max


@pytest.mark.parametrize("shape", [(1, 1), (7, 30), (64, 64), (121, 97)])
@pytest.mark.parametrize("radius_cells", [1, 4])
def test_disc_max_equals_scipys_maximum_filter(shape: tuple[int, int], radius_cells: int) -> None:
    rng = np.random.default_rng([shape[0], shape[1], radius_cells])
    offs = np.arange(-radius_cells, radius_cells + 1)
    disc = np.hypot(*np.meshgrid(offs, offs, indexing="ij")) <= radius_cells
    cost = rng.uniform(1.0, 5.0, shape)
    cost[rng.random(shape) < 0.05] = np.inf
    walls = np.isinf(cost)
    got = _disc_max(walls.view(np.uint8), disc.astype(np.uint8), cv2.BORDER_CONSTANT) > 0
    want = maximum_filter(walls, footprint=disc, mode="constant", cval=False)
    assert np.array_equal(got, want)
    got_cost = _disc_max(cost, disc.astype(np.uint8), cv2.BORDER_REPLICATE)
    assert np.array_equal(got_cost, maximum_filter(cost, footprint=disc, mode="nearest"))
