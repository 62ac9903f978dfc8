"""Steering arcs scored over the local traversability map (paper Table 3, steps 5-7).

An arc is a constant-curvature path of base_link, whose radius is R_robot of Fig. 7
(ARCHITECTURE.md), so that the steering controller can execute it as commanded: at
least 2.5 m (section 3.1.2: the tightest arcs tested), or straight. Each arc is swept
over the rover's footprint: at every sample along it the footprint's cells are read
from the map, and the arc costs the sum over samples of step length x the worst
effective cell cost under the footprint there. A seen impassable cell makes the arc
infinite. Unseen cells (certainty 0) cost the free-terrain minimum, the optimism of
section 2.9; between, a cell's cost is blended toward that minimum as its certainty
falls. The total adds the D* cost-to-goal from the arc's end (step 6), in the same
units (cost per metre x metres), and the Navigator takes the least (step 7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

MIN_RADIUS_M = 2.5  # section 3.1.2: Hyperion's tightest commanded arc
#: Radii of the default set (assumed: Table 4 tested 2.5 to 20 m; 40 m is a gentle correction).
DEFAULT_RADII_M = (2.5, 3.5, 5.0, 7.5, 10.0, 15.0, 20.0, 40.0)
DEFAULT_LENGTHS_M = (3.0, 6.0)  # assumed: the stereo map reaches about 10 m (ARCHITECTURE.md)


@dataclass(frozen=True)
class Footprint:
    """The rover's outline in base_link: a rectangle `length_m` x `width_m` whose
    centre is `center_x_m` ahead of base_link."""

    length_m: float
    width_m: float
    center_x_m: float = 0.0

    def points(self, spacing_m: float) -> FloatArray:
        """Sample points (P, 2) covering the rectangle at most `spacing_m` apart."""
        nx = max(int(np.ceil(self.length_m / spacing_m)) + 1, 2)
        ny = max(int(np.ceil(self.width_m / spacing_m)) + 1, 2)
        xs = self.center_x_m + np.linspace(-self.length_m / 2, self.length_m / 2, nx)
        ys = np.linspace(-self.width_m / 2, self.width_m / 2, ny)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return np.column_stack([gx.ravel(), gy.ravel()])


@dataclass(frozen=True)
class ArcSet:
    """Arcs as (curvature 1/m, length m): + is a left turn, 0 straight."""

    curvature_1pm: FloatArray
    length_m: FloatArray

    @classmethod
    def default(
        cls,
        radii_m: tuple[float, ...] = DEFAULT_RADII_M,
        lengths_m: tuple[float, ...] = DEFAULT_LENGTHS_M,
    ) -> ArcSet:
        """Straight plus each radius turning left and right, at each length."""
        if min(radii_m) < MIN_RADIUS_M:
            raise ValueError(
                f"radius {min(radii_m)} m is tighter than Hyperion's {MIN_RADIUS_M} m minimum"
            )
        k = np.concatenate([[0.0], 1.0 / np.asarray(radii_m), -1.0 / np.asarray(radii_m)])
        kk, ll = np.meshgrid(k, np.asarray(lengths_m, dtype=np.float64), indexing="ij")
        return cls(kk.ravel(), ll.ravel())

    def __len__(self) -> int:
        return int(self.curvature_1pm.size)


def arc_poses(x_m: float, y_m: float, yaw_rad: float, arcs: ArcSet, samples: int) -> FloatArray:
    """Poses (n_arcs, samples, 3) = (x, y, yaw) at equal steps along each arc, from
    the start pose (excluded) to the arc's end (included)."""
    s = arcs.length_m[:, None] * (np.arange(1, samples + 1) / samples)[None, :]
    k = arcs.curvature_1pm[:, None]
    turn = k * s
    # sin(a + ks) - sin(a) over k, with its straight-line limit s cos(a) as k -> 0
    straight = np.abs(k) < 1e-9
    safe_k = np.where(straight, 1.0, k)
    dx = np.where(
        straight, s * np.cos(yaw_rad), (np.sin(yaw_rad + turn) - np.sin(yaw_rad)) / safe_k
    )
    dy = np.where(
        straight, s * np.sin(yaw_rad), (np.cos(yaw_rad) - np.cos(yaw_rad + turn)) / safe_k
    )
    return np.stack([x_m + dx, y_m + dy, yaw_rad + turn], axis=-1)


@dataclass(frozen=True)
class LocalMap:
    """Cost and certainty on a grid in `map`: cell (r, c) covers origin + ((c, r) +
    [0, 1)) x cell_m, as OccupancyGrid. Cost is >= c_min (free terrain) or inf
    (impassable); certainty is 0 (unseen) .. 1."""

    cost: FloatArray
    certainty: FloatArray
    origin_xy_m: tuple[float, float]
    cell_m: float
    c_min: float = 1.0

    def cells(
        self, xy: FloatArray
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
        """(row, col, inside) of points (..., 2)."""
        c = np.floor((xy[..., 0] - self.origin_xy_m[0]) / self.cell_m).astype(np.int64)
        r = np.floor((xy[..., 1] - self.origin_xy_m[1]) / self.cell_m).astype(np.int64)
        rows, cols = self.cost.shape
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        return np.clip(r, 0, rows - 1), np.clip(c, 0, cols - 1), inside

    def effective_cost(self) -> FloatArray:
        """Seen impassable stays inf; otherwise the cost blended toward c_min as the
        certainty falls (unseen: c_min, the optimism of section 2.9)."""
        q = np.clip(self.certainty, 0.0, 1.0)
        blended = self.c_min + q * (np.where(np.isinf(self.cost), 0.0, self.cost) - self.c_min)
        return np.where(np.isinf(self.cost) & (q > 0.0), np.inf, blended)


def arc_costs(
    local: LocalMap,
    x_m: float,
    y_m: float,
    yaw_rad: float,
    arcs: ArcSet,
    footprint: Footprint,
    sample_step_m: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Cost of each arc swept over the footprint (n_arcs,), and each arc's end pose
    (n_arcs, 3). Off-map cells are unseen (c_min)."""
    step = sample_step_m or local.cell_m / 2.0
    samples = max(int(np.ceil(arcs.length_m.max() / step)), 1)
    poses = arc_poses(x_m, y_m, yaw_rad, arcs, samples)  # (A, S, 3)
    pts = footprint.points(local.cell_m / 2.0)  # (P, 2)
    c, s = np.cos(poses[..., 2])[..., None], np.sin(poses[..., 2])[..., None]
    wx = poses[..., 0:1] + c * pts[:, 0] - s * pts[:, 1]  # (A, S, P)
    wy = poses[..., 1:2] + s * pts[:, 0] + c * pts[:, 1]
    r, col, inside = local.cells(np.stack([wx, wy], axis=-1))
    eff = local.effective_cost()
    worst = np.where(inside, eff[r, col], local.c_min).max(axis=2)  # (A, S)
    ds = arcs.length_m / samples
    return worst.sum(axis=1) * ds, poses[:, -1, :]


def total_costs(arc_cost: FloatArray, cost_to_goal: FloatArray) -> FloatArray:
    """Table 3 step 6: arc cost plus the D* cost-to-goal from its end."""
    return np.asarray(arc_cost) + np.asarray(cost_to_goal)
