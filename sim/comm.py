"""The comm link to the base station, as `/link` up/down records.

Section 2.6: 802.11b wireless Ethernet bridges, a directional antenna at the control
station and an omnidirectional one on Hyperion, "a transportable omnidirectional
repeater ... as needed to maintain continuous line of sight"; section 3: the second
experiment had "numerous communication outages due to the distance and line-of-sight
visibility to the base camp". So the link is up when the rover is within range, the
straight path between the antennas clears the terrain, and no scripted outage (the
fault timeline's comm faults) is running.

Line of sight is checked against the scenario DEM (the km scale is what matters), at
half-cell steps, with the body's curvature: the terrain between two points stands
d1 d2 / (2 k R) above their chord, k = 4/3 on Earth for radio refraction (the standard
effective-Earth factor), 1 elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.bodies import BODY_CONSTANTS, Body
from sunsync.datasets.errors import SensorConfigError
from sunsync.datasets.records import LinkState
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.terrain import Dem
from sunsync.sim.physics_sensors import hold_index, sample_grid

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]

EARTH_RADIO_K = 4.0 / 3.0
MAX_SAMPLES_PER_BLOCK = 2_000_000  # bounds memory of the vectorised profile check


@dataclass(frozen=True)
class CommLinkConfig:
    """Where the base is and what the link can span (*assumed* where not sourced)."""

    base_xy_m: tuple[float, float]
    base_antenna_m: float = 3.0  # directional antenna on a tripod mast above the ground
    rover_antenna_m: float = 1.5  # omnidirectional antenna above base_link
    range_m: float = 4000.0  # "beyond 10 km with appropriate mounting" (2.6); 4 km in practice
    outages_ns: tuple[tuple[int, int], ...] = ()  # scripted [start, end) windows, UTC ns
    rate_hz: float = 1.0
    clearance_m: float = 0.0  # the ray must pass this far above the terrain

    @classmethod
    def at_start(cls, scenario: Scenario, **overrides: Any) -> CommLinkConfig:
        """The base camp at the mission's start (*assumed*: Hyperion's circuits began
        and ended at the field camp, section 3)."""
        return cls(base_xy_m=scenario.mission.start_xy_m, **overrides)

    def __post_init__(self) -> None:
        if self.range_m <= 0.0 or self.rate_hz <= 0.0:
            raise SensorConfigError(
                f"CommLinkConfig range_m={self.range_m} and rate_hz={self.rate_hz} must be > 0"
            )
        for a, b in self.outages_ns:
            if b <= a:
                raise SensorConfigError(
                    f"comm outage ({a}, {b}) ends before it starts; give (start_ns, end_ns)"
                )


def line_of_sight(
    dem: Dem,
    a_xyz_m: FloatArray,
    b_xyz_m: FloatArray,
    effective_radius_m: float,
    clearance_m: float = 0.0,
) -> NDArray[np.bool_]:
    """True where the straight path from a (3,) to each b (N, 3) clears the terrain
    (samples every half cell; terrain outside the DEM does not block)."""
    a = np.asarray(a_xyz_m, dtype=np.float64)
    b = np.atleast_2d(np.asarray(b_xyz_m, dtype=np.float64))
    dist = np.hypot(b[:, 0] - a[0], b[:, 1] - a[1])
    n_s = max(int(np.ceil(dist.max(initial=0.0) / (dem.cell_size_m / 2))), 2)
    s = (np.arange(1, n_s) / n_s)[None, :]  # interior samples, (1, S)
    out = np.empty(len(b), dtype=bool)
    block = max(MAX_SAMPLES_PER_BLOCK // n_s, 1)
    for lo in range(0, len(b), block):  # blocks of rays bound memory; samples are vectorised
        bb, d = b[lo : lo + block], dist[lo : lo + block, None]
        x = a[0] + s * (bb[:, 0:1] - a[0])
        y = a[1] + s * (bb[:, 1:2] - a[1])
        ray_z = a[2] + s * (bb[:, 2:3] - a[2])
        bulge = (s * d) * ((1.0 - s) * d) / (2.0 * effective_radius_m)
        ground = np.nan_to_num(dem.elevation_at(x, y), nan=-np.inf)
        out[lo : lo + block] = ~np.any(ground + bulge + clearance_m > ray_z, axis=1)
    return out


class CommLink:
    """The base-station link over one scenario DEM."""

    def __init__(self, config: CommLinkConfig, dem: Dem, body: Body) -> None:
        self.config = config
        self.dem = dem
        k = EARTH_RADIO_K if body is Body.EARTH else 1.0
        self.effective_radius_m = k * BODY_CONSTANTS[body].mean_radius_m
        bx, by = config.base_xy_m
        ground = float(dem.elevation_at(bx, by))
        if not np.isfinite(ground):
            raise SensorConfigError(
                f"comm base at ({bx}, {by}) m is off the DEM or on nodata; put base_xy_m on "
                f"the terrain (extent {dem.extent_xy_m})"
            )
        self.base_xyz_m = np.array([bx, by, ground + config.base_antenna_m])
        self.last_t_ns: int | None = None

    def up(self, t_ns: NDArray[np.int64], position_m: FloatArray) -> NDArray[np.bool_]:
        """Link state for base_link positions (N, 3) in map at times (N,)."""
        c = self.config
        t = np.asarray(t_ns, dtype=np.int64)
        antenna = np.atleast_2d(np.asarray(position_m, dtype=np.float64)).copy()
        antenna[:, 2] += c.rover_antenna_m
        in_range = np.hypot(*(antenna[:, :2] - self.base_xyz_m[:2]).T) <= c.range_m
        ok = in_range.copy()
        if ok.any():
            ok[ok] = line_of_sight(
                self.dem, self.base_xyz_m, antenna[ok], self.effective_radius_m, c.clearance_m
            )
        for a, b in c.outages_ns:
            ok &= ~((t >= a) & (t < b))
        return ok

    def records(self, t_ns: NDArray[np.int64], position_m: FloatArray) -> Records:
        """`/link` at the link's rate for the stamps after the last call, from pose
        samples (t_ns (N,), positions (N, 3)) held to each stamp."""
        t = np.asarray(t_ns, dtype=np.int64)
        if t.size == 0:
            return []
        start = int(t[0]) - 1 if self.last_t_ns is None else self.last_t_ns
        grid = sample_grid(start, t, self.config.rate_hz)
        self.last_t_ns = int(t[-1])
        if grid.size == 0:
            return []
        i = hold_index(t, grid)
        state = self.up(grid, np.asarray(position_m)[i])
        return [("/link", LinkState(int(g), bool(u))) for g, u in zip(grid, state, strict=True)]
