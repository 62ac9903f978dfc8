"""The rolling traversability map in `map` around the rover (section 2.9, Fig. 12).

Each frame's points, sigma-clipped per cell against sparse stereo mismatches, give
per-patch slope, roughness and step (`patch_fit`). Each metric is normalised by its
limit (15 degrees of slope, section 2.9.1; the 20 cm the rover surmounts, section 2.1,
as the height standard deviation a 20 cm step leaves in a cell: between h / sqrt(12)
for a vertical face seen edge-on and h / 2 for two levels, taken as 0.4 h; an RMS
roughness limit) and traversability is the worst of the three: 0 is flat, >= 1 is
impassable. Certainty is min(1, points / full_certainty_points) x evenness (the fraction of the
patch's cells that hold points). Frames fuse per cell, each metric a mean weighted by
certainty over at most `fusion_max_weight` of certainty; certainty combines as
1 - (1 - c_old)(1 - c_new). Unseen cells are
optimistic (section 2.9): traversable, certainty 0.

Exports: cost and certainty arrays for the navigator (cost >= min_cost, inf where
impassable, unseen at min_cost) and the contract's `OccupancyGrid`s for
/traversability (0..100, 100 impassable, -1 unseen) and /traversability/certainty.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import PerceptionConfigError
from sunsync.datasets.records import OccupancyGrid
from sunsync.perception.patch_fit import PatchMetrics, patch_metrics

FloatArray = NDArray[np.float64]


class TerrainClass(enum.IntEnum):
    """Fig. 12's shading: easily passable, moderate difficulty, impassable; unseen."""

    UNSEEN = 0
    EASY = 1
    MODERATE = 2
    IMPASSABLE = 3


@dataclass(frozen=True)
class TraversabilityParams:
    """Grid and metric limits. The patch defaults to 1.25 m (5 cells): smaller than
    Hyperion's 1.8 m x 2.0 m body (assumed: a body-sized window dilutes a 30 cm rock's
    residual below the noise of a 10 deg slope; the navigator sweeps the rover's
    footprint over the grid itself). 25 cm cells hold enough of a rock's face for the
    step metric (assumed; 20 cm cells missed more domed rocks in benchmarks/perception)."""

    cell_m: float = 0.25
    patch_m: float = 1.25
    # the slope's plane is fitted over a rover-sized patch (section 2.9.1: "the steepest
    # of the pitch or roll the vehicle would encounter", in "rover sized patches"; 2.0 m,
    # Hyperion's wheelbase, is 9 cells). On 1.25 m patches, stereo noise and 10-20 cm
    # rocks tilted the plane past 15 deg on devon-2001's 11-13 deg slopes near (-845, 375):
    # 168 of a leg's 202 impassable cells were slope walls where the true 1.25 m slope
    # was 12.4 deg (median); the true 2.25 m slope there never reaches 15 deg
    slope_patch_m: float = 2.0
    size_m: float = 24.0
    max_slope_rad: float = math.radians(15.0)  # section 2.9.1
    max_step_m: float = 0.20  # section 2.1: surmounts obstacles up to 20 cm
    # assumed: cell height std of a step, per its height (0.5 at most, a step across half a
    # cell). 0.4 flagged rocks under 20 cm as walls: in the obstacle courses a quarter of
    # the impassable cells were passable rocks; 0.5 drops benchmarks/perception's
    # recall_impassable to 0.95; 0.45 keeps it at 0.993
    step_std_per_height: float = 0.45
    max_roughness_m: float = 0.08  # assumed: RMS plane residual that still rolls smoothly
    moderate_above: float = 0.5  # Fig. 12's light grey from here to 1
    min_points: int = 20
    min_cell_points: int = 3
    clip_sigma: float = 2.5  # assumed: drop points this far from their cell's mean height
    full_certainty_points: int = 150
    min_cost: float = 1.0
    cost_per_traversability: float = 4.0
    # frames fuse as a certainty-weighted mean over at most this many full-certainty
    # frames' weight (~13 s of 1.5 Hz cycles, 4 m of driving), so that a changed cell
    # is still relearnt. Weighing the fused value by its certainty (at most 1) against
    # each new frame made the map a running mean of the last two frames: on devon-2001
    # near (-843, 395), 3.7 % of the seen cells of a 25 m drive at 320 x 240 were
    # impassable, 3 % with no rock of 20 cm in their patch; at 20, 1.9 % and the same
    # recall of the patches that hold one (assumed, measured in session 10)
    fusion_max_weight: float = 20.0

    @property
    def patch_cells(self) -> int:
        k = max(1, round(self.patch_m / self.cell_m))
        return k if k % 2 == 1 else k + 1

    @property
    def patch_reach_m(self) -> float:
        """How far a cell's patch reaches beyond it, centre to centre: an obstacle marks
        every cell whose patch holds it, out to this distance around itself."""
        return (self.patch_cells // 2) * self.cell_m

    @property
    def slope_patch_cells(self) -> int:
        k = max(1, round(self.slope_patch_m / self.cell_m))
        return k if k % 2 == 1 else k + 1

    @property
    def cells(self) -> int:
        return max(1, round(self.size_m / self.cell_m))


def validated_params(p: TraversabilityParams) -> TraversabilityParams:
    checks = [
        (p.cell_m > 0, "cell_m", p.cell_m, "use a positive cell size in metres"),
        (p.patch_m >= p.cell_m, "patch_m", p.patch_m, f"use at least cell_m = {p.cell_m}"),
        (
            p.slope_patch_m >= p.patch_m,
            "slope_patch_m",
            p.slope_patch_m,
            f"use at least patch_m = {p.patch_m}",
        ),
        (p.size_m >= 2 * p.patch_m, "size_m", p.size_m, "use at least two patches across"),
        (0 < p.max_slope_rad < math.pi / 2, "max_slope_rad", p.max_slope_rad, "use 0..pi/2"),
        (p.max_step_m > 0, "max_step_m", p.max_step_m, "use a positive height"),
        (
            0 < p.step_std_per_height <= 0.5,
            "step_std_per_height",
            p.step_std_per_height,
            "use 0..0.5 (a step's std is at most half its height)",
        ),
        (p.max_roughness_m > 0, "max_roughness_m", p.max_roughness_m, "use a positive RMS"),
        (0 < p.moderate_above < 1, "moderate_above", p.moderate_above, "use 0..1"),
        (p.min_points >= 3, "min_points", p.min_points, "a plane needs at least 3 points"),
        (p.clip_sigma > 0, "clip_sigma", p.clip_sigma, "use a positive number of sigmas"),
        (p.full_certainty_points >= 1, "full_certainty_points", p.full_certainty_points, ">= 1"),
        (p.fusion_max_weight >= 1, "fusion_max_weight", p.fusion_max_weight, "use >= 1 frame"),
        (p.min_cost > 0, "min_cost", p.min_cost, "the navigator needs a positive minimum"),
    ]
    for ok, name, value, fix in checks:
        if not ok:
            raise PerceptionConfigError(f"traversability parameter '{name}' = {value!r}: {fix}")
    return p


def normalised_traversability(
    slope_rad: FloatArray, roughness_m: FloatArray, step_m: FloatArray, p: TraversabilityParams
) -> FloatArray:
    """Worst of the three normalised metrics (NaN where the metrics are NaN)."""
    return np.maximum.reduce(
        [
            slope_rad / p.max_slope_rad,
            roughness_m / p.max_roughness_m,
            step_m / (p.step_std_per_height * p.max_step_m),
        ]
    )


def frame_certainty(metrics: PatchMetrics, p: TraversabilityParams) -> FloatArray:
    """min(1, n / full) x evenness; 0 where the patch had too few points to fit."""
    c = np.minimum(metrics.count / p.full_certainty_points, 1.0) * metrics.evenness
    return np.where(np.isfinite(metrics.slope_rad), c, 0.0)


class TraversabilityMap:
    """The fused grid. Row r, column c covers origin + ((c, r) + [0, 1)) * cell_m in
    `map`, as OccupancyGrid; `recentre` rolls it with the rover."""

    def __init__(self, params: TraversabilityParams, centre_xy_m: tuple[float, float]) -> None:
        self.params = validated_params(params)
        n = params.cells
        self.shape = (n, n)
        self.origin_xy_m = self._origin_for(centre_xy_m)
        self.certainty = np.zeros(self.shape)
        self.weight = np.zeros(self.shape)  # the fused metrics' summed certainty, capped
        self.slope_rad = np.zeros(self.shape)
        self.roughness_m = np.zeros(self.shape)
        self.step_m = np.zeros(self.shape)
        self.height_m = np.zeros(self.shape)  # plane height at the cell centre (display)

    def _origin_for(self, centre_xy_m: tuple[float, float]) -> tuple[float, float]:
        cell, half = self.params.cell_m, 0.5 * self.shape[0]
        return (
            (math.floor(centre_xy_m[0] / cell) - math.floor(half)) * cell,
            (math.floor(centre_xy_m[1] / cell) - math.floor(half)) * cell,
        )

    def recentre(self, centre_xy_m: tuple[float, float]) -> None:
        """Move the grid with the rover by whole cells; cells that scroll in are unseen."""
        new = self._origin_for(centre_xy_m)
        dc = round((new[0] - self.origin_xy_m[0]) / self.params.cell_m)
        dr = round((new[1] - self.origin_xy_m[1]) / self.params.cell_m)
        if dc == 0 and dr == 0:
            return
        for name in ("certainty", "weight", "slope_rad", "roughness_m", "step_m", "height_m"):
            setattr(self, name, _shifted(getattr(self, name), dr, dc))
        self.origin_xy_m = new

    def local(self, points_map_m: FloatArray) -> FloatArray:
        """Points in grid-local metres (x, y from the grid's corner; z unchanged)."""
        out = np.array(points_map_m, dtype=np.float64, copy=True)
        out[:, 0] -= self.origin_xy_m[0]
        out[:, 1] -= self.origin_xy_m[1]
        return out

    def frame_metrics(self, points_map_m: FloatArray) -> PatchMetrics:
        p = self.params
        return patch_metrics(
            self.local(points_map_m),
            self.shape,
            p.cell_m,
            p.patch_cells,
            p.min_points,
            p.min_cell_points,
            p.clip_sigma,
            p.slope_patch_cells,
        )

    def update(self, points_map_m: FloatArray) -> PatchMetrics:
        """Fuse one frame's points (in `map`); returns that frame's metrics."""
        m = self.frame_metrics(points_map_m)
        c_new = frame_certainty(m, self.params)
        seen = c_new > 0
        w_old = np.where(seen, self.weight, 1.0)
        w_new = np.where(seen, c_new, 0.0)
        total = w_old + w_new
        self.weight = np.minimum(np.where(seen, total, self.weight), self.params.fusion_max_weight)
        for name, value in (
            ("slope_rad", m.slope_rad),
            ("roughness_m", m.roughness_m),
            ("step_m", m.step_m),
            ("height_m", m.height_m),
        ):
            old = getattr(self, name)
            setattr(self, name, (w_old * old + w_new * np.nan_to_num(value)) / total)
        self.certainty = 1.0 - (1.0 - self.certainty) * (1.0 - c_new)
        return m

    @property
    def traversability(self) -> FloatArray:
        """0 flat .. >= 1 impassable; unseen cells 0 (optimistic)."""
        t = normalised_traversability(self.slope_rad, self.roughness_m, self.step_m, self.params)
        return np.where(self.certainty > 0, t, 0.0)

    @property
    def impassable(self) -> NDArray[np.bool_]:
        return self.traversability >= 1.0

    def classes(self) -> NDArray[np.int8]:
        """TerrainClass per cell (Fig. 12)."""
        t = self.traversability
        out = np.full(self.shape, TerrainClass.EASY, dtype=np.int8)
        out[t >= self.params.moderate_above] = TerrainClass.MODERATE
        out[t >= 1.0] = TerrainClass.IMPASSABLE
        out[self.certainty <= 0] = TerrainClass.UNSEEN
        return out

    def cost_and_certainty(self) -> tuple[FloatArray, FloatArray]:
        """For the navigator: inf where impassable; easy terrain (Fig. 12, below
        `moderate_above`) costs min_cost, as unseen terrain does (optimistic, certainty
        0); moderate terrain from min_cost up to min_cost + k at traversability 1.
        Easy terrain is not priced by its traversability: with cost min_cost + k t, the
        seen open ground ahead (median t 0.33 on an obstacle-free course) cost 2.3
        against unseen ground's 1.0, so D* led the rover toward the unseen sides of its
        view cone and it weaved (9.6-9.9 deg mean heading error with no obstacle)."""
        p = self.params
        t = self.traversability
        above = np.clip((t - p.moderate_above) / (1.0 - p.moderate_above), 0.0, 1.0)
        cost = np.where(t >= 1.0, np.inf, p.min_cost + p.cost_per_traversability * above)
        return cost, self.certainty.copy()

    def cell_centres_xy_m(self) -> tuple[FloatArray, FloatArray]:
        """(x, y) of every cell centre in `map`, each (rows, cols)."""
        idx = (np.arange(self.shape[0]) + 0.5) * self.params.cell_m
        return np.meshgrid(idx + self.origin_xy_m[0], idx + self.origin_xy_m[1])

    def occupancy_grids(
        self, t_ns: int, frame_id: str = "map"
    ) -> tuple[OccupancyGrid, OccupancyGrid]:
        """/traversability (0..100, 100 impassable, -1 unseen) and
        /traversability/certainty (0..100)."""
        seen = self.certainty > 0
        trav = np.clip(np.rint(100.0 * self.traversability), 0, 100).astype(np.int8)
        trav[~seen] = -1
        cert = np.clip(np.rint(100.0 * self.certainty), 0, 100).astype(np.int8)
        origin = (self.origin_xy_m[0], self.origin_xy_m[1], 0.0)
        ident = (1.0, 0.0, 0.0, 0.0)
        r = self.params.cell_m
        return (
            OccupancyGrid(t_ns, frame_id, r, origin, ident, trav),
            OccupancyGrid(t_ns, frame_id, r, origin, ident, cert),
        )


def _shifted(a: FloatArray, dr: int, dc: int) -> FloatArray:
    """`a` moved so that new[r, c] = old[r + dr, c + dc]; outside cells are 0."""
    out = np.zeros_like(a)
    rows, cols = a.shape
    src_r = slice(max(dr, 0), rows + min(dr, 0))
    dst_r = slice(max(-dr, 0), rows + min(-dr, 0))
    src_c = slice(max(dc, 0), cols + min(dc, 0))
    dst_c = slice(max(-dc, 0), cols + min(-dc, 0))
    if src_r.start < src_r.stop and src_c.start < src_c.stop:
        out[dst_r, dst_c] = a[src_r, src_c]
    return out
