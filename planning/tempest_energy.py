"""TEMPEST's energy tables: the shared power equations of `datasets.rover`, with
the scenario's predicted environment, split into a time-independent part per
(cell, move) and a time series per step, so that the search can combine them
in compiled code without storing (time x cells x moves) arrays.

The split is exact. For a body-fixed panel the net battery power of a step is

    net_w = conversion * (direct_w[t] * max(0, n(cell, move) . sun[t]) * lit[t, cell]
                          + diffuse_w[t]) - (continuous_load_w + locomotion_w(cell, move))

where n is the panel normal in `map` for the move's heading with the terrain's
pitch and roll (`rotation_map_base` of `datasets.rover`), direct_w and diffuse_w
are `solar_power_w` of the predicted direct-normal and sky-view-weighted diffuse
flux at unit incidence, and locomotion_w is `locomotion_power_w` at the move's
speed and slopes. `power_balance` computes the same terms in the same way;
tests/planning/test_tempest.py checks the two against each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.rover import (
    locomotion_power_w,
    panel_normal_body,
    rotation_map_base,
    solar_power_w,
)
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem
from sunsync.datasets.terrain.attitude import TerrainSlopes
from sunsync.planning.energy import EnergyModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

# The 8 moves as (d_row, d_col); rows run north, columns east (Dem: row 0 south).
MOVES = np.array([(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)])
MOVE_YAW_RAD = np.arctan2(MOVES[:, 0], MOVES[:, 1]).astype(np.float64)  # ENU yaw of each move
MOVE_LENGTH_CELLS = np.hypot(MOVES[:, 0], MOVES[:, 1]).astype(np.float64)
DIAGONAL = (MOVES[:, 0] != 0) & (MOVES[:, 1] != 0)


def charge_yaw_rad(n_headings: int) -> FloatArray:
    """The candidate parking headings for Charge and Wait: n evenly spaced yaws from 0."""
    return np.asarray(2.0 * np.pi * np.arange(n_headings) / n_headings, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class LayerSeries:
    """Per time step k = 0..K (t_ns = t0 + k dt): what the whole map shares."""

    t_ns: IntArray  # (K+1,)
    sun_enu: FloatArray  # (K+1, 3)
    direct_w: FloatArray  # (K+1,) panel output from the direct beam at unit incidence
    diffuse_w: FloatArray  # (K+1,) panel output from the diffuse sky
    drive_ok: BoolArray  # (K+1,) the Sun is high enough to drive (operator constraint)
    light_index: IntArray  # (K+1,) the lighting map in force at each step

    @property
    def sun_elevation_rad(self) -> FloatArray:
        return np.asarray(np.arcsin(np.clip(self.sun_enu[:, 2], -1.0, 1.0)))


def layer_series(
    model: EnergyModel,
    sun: SunTable,
    lighting: LightingMaps,
    t_ns: IntArray,
    min_sun_elevation_rad: float | None,
) -> LayerSeries:
    """The per-step series. The lighting map in force is the nearest one in time."""
    s = sun.at(t_ns)
    rover, env = model.rover, model.environment
    tilt = np.pi / 2 - rover.geometry.panel_normal_elevation_rad
    view = (1.0 + np.cos(tilt)) / 2.0  # isotropic sky view factor, as in power_balance
    one = np.ones(len(t_ns))
    direct = solar_power_w(
        env.flux_scale * s.direct_normal_w_m2, rover.panel.area_m2, rover.panel.efficiency, one
    )
    diffuse = solar_power_w(
        env.flux_scale * s.diffuse_horizontal_w_m2 * view,
        rover.panel.area_m2,
        rover.panel.efficiency,
        one,
    )
    elevation = np.arcsin(np.clip(s.sun_enu[:, 2], -1.0, 1.0))
    drive_ok = (
        np.ones(len(t_ns), dtype=bool)
        if min_sun_elevation_rad is None
        else elevation >= min_sun_elevation_rad
    )
    lt = np.asarray(lighting.t_ns, dtype=np.int64)
    right = np.clip(np.searchsorted(lt, t_ns), 1, max(len(lt) - 1, 1))
    left = right - 1
    nearest = np.where(np.abs(lt[right] - t_ns) < np.abs(t_ns - lt[left]), right, left)
    nearest = np.clip(nearest, 0, len(lt) - 1)
    return LayerSeries(
        t_ns=np.asarray(t_ns, dtype=np.int64),
        sun_enu=np.ascontiguousarray(s.sun_enu, dtype=np.float64),
        direct_w=np.ascontiguousarray(direct),
        diffuse_w=np.ascontiguousarray(diffuse),
        drive_ok=np.ascontiguousarray(drive_ok),
        light_index=nearest.astype(np.int64),
    )


@dataclass(frozen=True, eq=False)
class CellTables:
    """Time-independent energy terms for a set of cells (one leg's corridor)."""

    cells: IntArray  # (n,) flat DEM indices, row-major
    drive_normal: FloatArray  # (n, 8, 3) panel normal in map while making each move
    drive_along_rad: FloatArray  # (n, 8) slope along the move at the edge midpoint
    drive_across_rad: FloatArray  # (n, 8)
    drive_speed_mps: FloatArray  # (8, J)
    drive_load_w: FloatArray  # (n, 8, J) continuous load + locomotion
    charge_normal: FloatArray  # (n, H, 3) panel normal parked at each candidate heading
    charge_along_rad: FloatArray  # (n, H) at the cell centre
    charge_across_rad: FloatArray  # (n, H)
    charge_load_w: float  # continuous load (parked: no locomotion)
    lit: BoolArray  # (K+1, n) direct Sun reaches the cell at step k


def cell_tables(
    model: EnergyModel,
    dem: Dem,
    slopes: TerrainSlopes,
    cells: IntArray,
    move_steps: IntArray,
    dt_s: float,
    n_headings: int,
    lighting: LightingMaps,
    layers: LayerSeries,
) -> CellTables:
    rover, env = model.rover, model.environment
    rows, cols = np.divmod(np.asarray(cells, dtype=np.int64), dem.shape[1])
    x = dem.origin_xy_m[0] + cols * dem.cell_size_m
    y = dem.origin_xy_m[1] + rows * dem.cell_size_m
    body_normal = panel_normal_body(rover.geometry.panel_normal_elevation_rad)
    half = 0.5 * dem.cell_size_m

    yaw = np.broadcast_to(MOVE_YAW_RAD, (len(cells), 8))
    mx = x[:, None] + half * MOVES[None, :, 1]
    my = y[:, None] + half * MOVES[None, :, 0]
    along, across = slopes.along_across_rad(mx, my, yaw)
    along, across = np.asarray(along).reshape(-1, 8), np.asarray(across).reshape(-1, 8)
    drive_normal = rotation_map_base(yaw, -along, across) @ body_normal  # pitch = -along
    speed = (MOVE_LENGTH_CELLS[:, None] * dem.cell_size_m) / (move_steps * dt_s)  # (8, J)
    loco = locomotion_power_w(
        speed[None, :, :],
        along[:, :, None],
        across[:, :, None],
        rover.mass_kg,
        model.gravity_mps2,
        env.rolling_resistance,
        rover.locomotion,
    )

    cyaw = np.broadcast_to(charge_yaw_rad(n_headings), (len(cells), n_headings))
    cx = np.broadcast_to(x[:, None], cyaw.shape)
    cy = np.broadcast_to(y[:, None], cyaw.shape)
    calong, cacross = slopes.along_across_rad(cx, cy, cyaw)
    calong = np.asarray(calong).reshape(-1, n_headings)
    cacross = np.asarray(cacross).reshape(-1, n_headings)
    charge_normal = rotation_map_base(cyaw, -calong, cacross) @ body_normal
    shadowed = lighting.shadowed[layers.light_index[:, None], rows[None, :], cols[None, :]]
    return CellTables(
        cells=np.asarray(cells, dtype=np.int64),
        drive_normal=np.ascontiguousarray(drive_normal),
        drive_along_rad=np.ascontiguousarray(along),
        drive_across_rad=np.ascontiguousarray(across),
        drive_speed_mps=np.ascontiguousarray(speed),
        drive_load_w=np.ascontiguousarray(rover.continuous_load_w + loco),
        charge_normal=np.ascontiguousarray(charge_normal),
        charge_along_rad=np.ascontiguousarray(calong),
        charge_across_rad=np.ascontiguousarray(cacross),
        charge_load_w=float(rover.continuous_load_w),
        lit=np.ascontiguousarray(~shadowed),
    )


@njit(cache=True)
def best_headings(charge_normal: FloatArray, sun_enu: FloatArray) -> NDArray[np.int16]:
    """(K+1, n): the candidate heading whose panel normal is closest to the Sun at each
    step and cell (the largest cos incidence; the first on ties)."""
    n, h_count = charge_normal.shape[0], charge_normal.shape[1]
    out = np.zeros((sun_enu.shape[0], n), dtype=np.int16)
    for k in range(sun_enu.shape[0]):
        sx, sy, sz = sun_enu[k, 0], sun_enu[k, 1], sun_enu[k, 2]
        for c in range(n):
            best = -2.0
            arg = 0
            for h in range(h_count):
                v = charge_normal[c, h, 0] * sx + charge_normal[c, h, 1] * sy
                v += charge_normal[c, h, 2] * sz
                if v > best:
                    best = v
                    arg = h
            out[k, c] = arg
    return out
