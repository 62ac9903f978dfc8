"""TEMPEST: optimal Sun-synchronous plans through ordered goals, and replanning
(Wettergreen et al., sections 2.10.1-2.10.3 and 3.5).

Formulation
-----------
Time runs in steps of `dt_s` from the start window's opening (t_k = t0 + k dt). A
state is (cell, step k, next goal g). Instead of carrying battery energy as a state
dimension, a backward dynamic programme computes the **minimum required energy**
R(cell, k, g): the least battery energy at that state with which the rest of the
plan stays feasible (battery >= reserve after every step, >= `final_min_wh` at the
final goal, never more than the capacity at any state).

Actions from (c, k, g), all on the 8-connected DEM:

- **Drive** to a neighbour at each speed of the speed set, taking an integer number of
  steps n (`straight_steps` for N/E/S/W moves, `diagonal_steps` for diagonal ones), so
  the speed is the edge length / (n dt); every speed must be <= the rover's max speed.
  The heading is the move's direction; pitch and roll come from the DEM gradient at the
  edge midpoint along and across it. Step i of n is spent in the source cell while
  2 i + 1 < n and in the destination cell after (this cell's shadow applies).
- **Charge**: park facing the candidate heading (`charge_headings` evenly spaced yaws)
  whose panel normal is closest to the Sun at the charge's middle step, for
  `charge_steps` steps. **Wait**: one step parked as the rover stands, so schedules
  can be fine-tuned. The state does not hold the heading, so a Wait counts the diffuse
  light only: Hyperion cannot turn on the spot, and turning to face the Sun takes a
  rover that steers by arcs most of a 2-minute step (the physics mission's
  orientation legs took 40-60 s), so only a Charge turns to face the Sun. The plan keeps
  the heading it arrived with through a Wait.

Reaching goal g's cell makes the state (goal cell, k, g + 1) at once (arriving costs
no time). The terminal states are (final goal cell, any k, G) with R = max(final_min,
reserve). Plans must end by the horizon: the last start step plus `max_duration_s`.

Energy of a step: the battery-side net power of `datasets.rover.power_balance` with
the scenario's predicted environment (see `tempest_energy`), direct beam zero where
the lighting maps say the occupied cell is shadowed, times dt. Inverse battery step,
for a step of net energy de (Wh): R = max(reserve, R' - de x charge_eff) for a surplus,
R = max(reserve, R' - de / discharge_eff) for a deficit; R = inf when R or R' exceeds
the capacity. R(c, k, g) = the minimum over actions, chained over the action's steps.

Why this is exact: the forward battery step E -> clip(E + f(de), 0, capacity) is
monotone non-decreasing in E. So for a fixed action sequence, if a starting energy
keeps every later energy above its bound, any larger one does too: the feasible
starting energies form an interval [r, capacity], and r is obtained exactly by
applying the inverse step from the end. The minimum over all sequences is the
minimum over the first action of the minimum over the rest (Bellman), which is the
recursion above. The same monotonicity makes "most energy reachable" exact for the
forward reachability used to explain infeasibility.

Objective (section 2.10.3), in priority order, ties within `tie_tolerance_wh`:
1. least initial required energy R(start, k0, 0) over start steps k0 in the window;
2. least peak required energy along the plan: a second DP value P(s) = the maximum of
   the required energies at s and along the chosen continuation (including the steps
   inside each action), chosen lexicographically with R. (This is exact whenever the
   reserve clip is not active; where it is, a continuation with a larger required
   energy can map to the same R, and the recursion keeps the lexicographic best.)
3. earliest start step.
Then, with `finish_early` (the default), among plans from that start with that
required energy and no higher peak, one that reaches the final goal earliest.

Corridor: for next goal g the states are the passable cells within `corridor_m` of
the segment from goal g-1 (or the start) to goal g. Operator constraints (section
2.10.1): max slope (cells steeper than the scenario's max_slope are impassable, as
`baseline.slope_cost` judges them), minimum Sun elevation for driving, no entry into
shadow (a cell is impassable at steps when it is shadowed), exclusion polygons,
battery capacity, minimum battery at the final goal, the start window.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import InfeasiblePlan, SunsyncError
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.rover import integrate_battery_wh
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.sunlight.table import SunSample, SunTable
from sunsync.datasets.terrain import Dem
from sunsync.datasets.terrain.attitude import TerrainSlopes
from sunsync.planning import tempest_kernels as kern
from sunsync.planning.corridor import Passability, connected, corridor_cells, passability
from sunsync.planning.energy import EnergyModel
from sunsync.planning.plan import Plan
from sunsync.planning.tempest_energy import (
    DIAGONAL,
    MOVE_LENGTH_CELLS,
    MOVE_YAW_RAD,
    MOVES,
    CellTables,
    LayerSeries,
    best_headings,
    cell_tables,
    charge_yaw_rad,
    layer_series,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class TempestConfigError(SunsyncError):
    """A TEMPEST configuration or input that cannot be used (speed set, lighting span)."""


@dataclass(frozen=True)
class TempestConfig:
    """Search parameters. The defaults suit 25 m cells (devon-2001):

    - dt_s 120 s: the Sun moves 0.5 deg a step. (60 s with steps (2, 3) / (2, 3) and
      charge_steps 10 also works: 0.208/0.139 and 0.295/0.196 m/s, but the search has
      2x the states and 1.7x the work per state; see the benchmark.)
    - straight_steps (1, 2): a 25 m edge in 1 or 2 steps is 0.208 or 0.104 m/s;
      diagonal_steps (1, 2): 35.4 m is 0.295 or 0.147 m/s (Table 1: max 0.3 m/s);
      both tuples must have the same length (one entry per speed index);
    - charge_steps 5 (10 min) and charge_headings 16 (22.5 deg apart: <= 2 % below
      the best pointing);
    - corridor_m 200 m around each leg; max_duration_s 24 h after the last start;
    - final_min_wh None means the battery capacity: come home full (section 3);
    - reserve_margin_wh: the plan keeps the battery this far above the reserve (a floor of
      reserve + margin wherever the reserve appears below); the plan's `reserve_wh` stays
      the battery's own;
    - tie_tolerance_wh 1e-6 Wh: far below any modelled energy, far above rounding;
    - finish_early: among the plans from the chosen start with the optimal (required,
      peak), return one that reaches the final goal earliest. The recursion alone keeps,
      at each state, the continuation of least required energy, and where the reserve
      clip makes many continuations tie it keeps one that charges longest and so ends at
      the horizon; this finds the earliest feasible end (forward, exact) and searches
      again with the terminal allowed only up to it.
    """

    dt_s: float = 120.0
    straight_steps: tuple[int, ...] = (1, 2)
    diagonal_steps: tuple[int, ...] = (1, 2)
    charge_steps: int = 5
    charge_headings: int = 16
    corridor_m: float = 200.0
    max_duration_s: float = 86400.0
    min_sun_elevation_deg: float | None = None
    avoid_shadow: bool = False
    exclusion_polygons_xy_m: tuple[tuple[tuple[float, float], ...], ...] = ()
    final_min_wh: float | None = None
    reserve_margin_wh: float = 0.0
    tie_tolerance_wh: float = 1e-6
    finish_early: bool = True


@dataclass(frozen=True, eq=False)
class Leg:
    """The search over one leg: states (corridor cell, step) toward goal `index`."""

    index: int
    from_xy_m: tuple[float, float]
    goal_xy_m: tuple[float, float]
    local_of: IntArray  # (rows * cols,) local index of each DEM cell, -1 outside the leg
    nbr: IntArray  # (n, 8) local index of each move's destination, -1 if none
    entry_l: int  # the leg's first cell (-1: impassable)
    goal_l: int  # the goal's cell (-1: impassable)
    tables: CellTables
    best_h: NDArray[np.int16]  # (K+1, n)
    R: FloatArray  # (K+1, n) minimum required energy, Wh
    P: FloatArray  # (K+1, n) peak required energy along the chosen continuation, Wh
    T: NDArray[np.int32]  # (K+1, n) the step at which the chosen continuation ends
    k_min: int
    states_expanded: int = 0

    @property
    def n_cells(self) -> int:
        return int(self.nbr.shape[0])


@dataclass(frozen=True, eq=False)
class TempestTables:
    """Everything replanning needs: the inputs, the discretisation and the R tables."""

    scenario: Scenario
    dem: Dem
    config: TempestConfig
    model: EnergyModel
    sun: SunTable
    lighting: LightingMaps
    layers: LayerSeries
    slopes: TerrainSlopes
    passability: Passability
    t0_ns: int
    window_steps: int
    horizon_steps: int  # K: the last step index
    move_steps: IntArray  # (8, J)
    prm: FloatArray
    terminal_wh: float
    legs: tuple[Leg, ...]

    @property
    def memory_bytes(self) -> int:
        """The per-state arrays: R, P, T, the lighting and best-heading tables."""
        return int(
            sum(
                leg.R.nbytes
                + leg.P.nbytes
                + leg.T.nbytes
                + leg.tables.lit.nbytes
                + leg.best_h.nbytes
                for leg in self.legs
            )
        )


@dataclass(frozen=True, eq=False)
class TempestResult:
    plan: Plan  # with its per-sample actions and required energies
    action_start: NDArray[np.bool_]  # per sample: an action (or the final arrival) starts here
    required_initial_wh: float
    peak_required_wh: float
    start_step: int
    states_expanded: int
    planning_s: float
    tables: TempestTables = field(repr=False)  # the tables the plan was extracted from
    # the full-horizon tables when `tables` were cut short by finish_early: replan falls
    # back on them when the state is not covered (a delay, leaving the corridor)
    fallback: TempestTables | None = field(default=None, repr=False)


# --- set-up --------------------------------------------------------------


def _move_steps(config: TempestConfig, dem: Dem, max_speed_mps: float) -> IntArray:
    straight, diagonal = tuple(config.straight_steps), tuple(config.diagonal_steps)
    if not straight or len(straight) != len(diagonal):
        raise TempestConfigError(
            f"straight_steps {straight} and diagonal_steps {diagonal} must be non-empty and of "
            "equal length (one entry per speed index)"
        )
    if min(straight + diagonal) < 1:
        raise TempestConfigError("straight_steps and diagonal_steps must be >= 1 step")
    steps = np.where(DIAGONAL[:, None], np.array(diagonal)[None, :], np.array(straight)[None, :])
    speed = MOVE_LENGTH_CELLS[:, None] * dem.cell_size_m / (steps * config.dt_s)
    if speed.max() > max_speed_mps + 1e-9:
        raise TempestConfigError(
            f"a move of {steps.min()} step(s) of {config.dt_s} s over {dem.cell_size_m} m cells "
            f"is {speed.max():.3f} m/s, above the rover's max_speed_mps {max_speed_mps}; "
            "raise the step counts or dt_s"
        )
    return np.ascontiguousarray(steps.astype(np.int64))


def _check_inputs(
    scenario: Scenario, dem: Dem, sun: SunTable, lighting: LightingMaps, config: TempestConfig
) -> None:
    if not config.dt_s > 0 or config.charge_steps < 1 or config.charge_headings < 1:
        raise TempestConfigError("dt_s must be > 0, charge_steps and charge_headings >= 1")
    if not (config.corridor_m > 0 and config.max_duration_s > 0):
        raise TempestConfigError("corridor_m and max_duration_s must be > 0")
    cap = scenario.rover.battery.capacity_wh
    if config.final_min_wh is not None and not 0.0 <= config.final_min_wh <= cap:
        raise TempestConfigError(
            f"final_min_wh {config.final_min_wh} must lie in [0, battery capacity {cap}] Wh"
        )
    reserve = scenario.rover.battery.reserve_wh
    if not 0.0 <= config.reserve_margin_wh <= cap - reserve:
        raise TempestConfigError(
            f"reserve_margin_wh {config.reserve_margin_wh} must lie in [0, capacity {cap} - "
            f"reserve {reserve}] Wh"
        )
    if lighting.shadowed.shape[1:] != dem.shape:
        raise TempestConfigError(
            f"lighting maps of shape {lighting.shadowed.shape[1:]} do not match the DEM "
            f"{dem.shape}; compute them on the same grid"
        )
    points = np.array([scenario.mission.start_xy_m, *scenario.mission.goals_xy_m])
    inside = dem.contains(points[:, 0], points[:, 1])
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        what = "the start" if k == 0 else f"goal {k - 1}"
        raise InfeasiblePlan(
            f"{what} at ({points[k, 0]:.0f}, {points[k, 1]:.0f}) m lies outside the DEM; move it"
        )


def _time_grid(scenario: Scenario, config: TempestConfig) -> tuple[int, int, IntArray]:
    m = scenario.mission
    window_steps = max(1, math.ceil(m.start_window_s / config.dt_s - 1e-9))
    horizon = window_steps - 1 + math.ceil(config.max_duration_s / config.dt_s - 1e-9)
    t_ns = m.start_window_open_ns + np.round(np.arange(horizon + 1) * config.dt_s * 1e9).astype(
        np.int64
    )
    return window_steps, horizon, t_ns


def _cell_index(dem: Dem, xy_m: tuple[float, float]) -> int:
    i, j = dem.cell_of(xy_m[0], xy_m[1])
    return int(i) * dem.shape[1] + int(j)


def _make_leg(
    tab: TempestTables,
    index: int,
    from_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    k_min: int,
) -> Leg:
    dem, cfg = tab.dem, tab.config
    rows, cols = dem.shape
    cells = corridor_cells(
        dem, np.array(from_xy), np.array(goal_xy), cfg.corridor_m, tab.passability.passable
    ).astype(np.int64)
    local_of = np.full(rows * cols, -1, dtype=np.int64)
    local_of[cells] = np.arange(len(cells))
    ci, cj = np.divmod(cells, cols)
    ni, nj = ci[:, None] + MOVES[None, :, 0], cj[:, None] + MOVES[None, :, 1]
    ok = (ni >= 0) & (ni < rows) & (nj >= 0) & (nj < cols)
    nbr = np.where(ok, local_of[np.where(ok, ni * cols + nj, 0)], -1)
    tables = cell_tables(
        tab.model,
        dem,
        tab.slopes,
        cells,
        tab.move_steps,
        cfg.dt_s,
        cfg.charge_headings,
        tab.lighting,
        tab.layers,
    )
    K = tab.horizon_steps
    return Leg(
        index=index,
        from_xy_m=from_xy,
        goal_xy_m=goal_xy,
        local_of=local_of,
        nbr=np.ascontiguousarray(nbr),
        entry_l=int(local_of[_cell_index(dem, from_xy)]),
        goal_l=int(local_of[_cell_index(dem, goal_xy)]),
        tables=tables,
        best_h=best_headings(tables.charge_normal, tab.layers.sun_enu),
        R=np.full((K + 1, 0), np.inf),  # filled by _solve
        P=np.full((K + 1, 0), np.inf),
        T=np.full((K + 1, 0), K + 1, dtype=np.int32),
        k_min=k_min,
    )


def _args(tab: TempestTables, leg: Leg) -> tuple[Any, ...]:
    t, ly, cfg = leg.tables, tab.layers, tab.config
    return (
        leg.nbr,
        tab.move_steps,
        t.drive_normal,
        t.drive_load_w,
        t.charge_normal,
        t.charge_load_w,
        t.lit,
        leg.best_h,
        ly.sun_enu,
        ly.direct_w,
        ly.diffuse_w,
        ly.drive_ok,
        tab.prm,
        cfg.charge_steps,
        cfg.avoid_shadow,
    )


def _stacked(tab: TempestTables, legs: list[Leg]) -> tuple[IntArray, tuple[Any, ...]]:
    """Consecutive legs side by side: column offsets, and (goal_state, next_entry, then the
    kernels' shared tables) with state indices shifted to the concatenation."""
    off = np.concatenate([[0], np.cumsum([leg.n_cells for leg in legs])]).astype(np.int64)
    t = [leg.tables for leg in legs]
    nbr = np.concatenate(
        [np.where(leg.nbr >= 0, leg.nbr + off[g], -1) for g, leg in enumerate(legs)]
    )
    goal_state = np.array(
        [off[g] + leg.goal_l if leg.goal_l >= 0 else -1 for g, leg in enumerate(legs)],
        dtype=np.int64,
    )
    next_entry = np.array(
        [
            off[g + 1] + legs[g + 1].entry_l
            if g + 1 < len(legs) and legs[g + 1].entry_l >= 0
            else -1
            for g in range(len(legs))
        ],
        dtype=np.int64,
    )
    ly, cfg = tab.layers, tab.config
    shared = (
        np.ascontiguousarray(nbr),
        tab.move_steps,
        np.concatenate([x.drive_normal for x in t]),
        np.concatenate([x.drive_load_w for x in t]),
        np.concatenate([x.charge_normal for x in t]),
        t[0].charge_load_w,
        np.concatenate([x.lit for x in t], axis=1),
        np.concatenate([leg.best_h for leg in legs], axis=1),
        ly.sun_enu,
        ly.direct_w,
        ly.diffuse_w,
        ly.drive_ok,
        tab.prm,
        cfg.charge_steps,
        cfg.avoid_shadow,
    )
    return off, (goal_state, next_entry, *shared)


def _solve(
    tab: TempestTables,
    legs: list[Leg],
    boundary: tuple[FloatArray, FloatArray, NDArray[np.int32]],
    k_min: int,
    k_max: int | None = None,
) -> list[Leg]:
    """Search consecutive legs at once (their states side by side) over steps k_min..k_max;
    the last one's goal takes `boundary`. Returns the legs with their R, P, T tables
    (column views of one array each)."""
    K = tab.horizon_steps
    k_hi = K if k_max is None else k_max
    n = sum(leg.n_cells for leg in legs)
    R = np.full((K + 1, n), np.inf)
    P = np.full((K + 1, n), np.inf)
    T = np.full((K + 1, n), K + 1, dtype=np.int32)
    off = np.zeros(len(legs) + 1, dtype=np.int64)
    if n:
        off, (goal_state, next_entry, *shared) = _stacked(tab, legs)
        kern.solve_legs(R, P, T, k_min, k_hi, goal_state, next_entry, *boundary, *shared)
    return [
        replace(
            leg,
            R=R[:, off[g] : off[g + 1]],
            P=P[:, off[g] : off[g + 1]],
            T=T[:, off[g] : off[g + 1]],
            k_min=k_min,
            states_expanded=(k_hi - k_min + 1) * leg.n_cells,
        )
        for g, leg in enumerate(legs)
    ]


def _finish_early(tab: TempestTables, k0: int) -> TempestTables | None:
    """Among plans from start step k0 with the optimal (required, peak), one that ends as
    early as possible: the earliest step the final goal is reachable from R(start, k0)
    (forward, exact), then the backward search again with the terminal allowed only up
    to that step. None when that would raise the peak (kept only if (R, P) is unchanged)."""
    legs = list(tab.legs)
    leg0 = legs[0]
    r0, p0 = float(leg0.R[k0, leg0.entry_l]), float(leg0.P[k0, leg0.entry_l])
    tol = tab.config.tie_tolerance_wh
    _, (goal_state, next_entry, *shared) = _stacked(tab, legs)
    k_end = kern.earliest_finish(
        k0, leg0.entry_l, r0 + tol, tab.terminal_wh - tol, goal_state, next_entry, *shared
    )
    if k_end < 0:
        return None
    r_end = np.full(tab.horizon_steps + 1, np.inf)
    r_end[: k_end + 1] = tab.terminal_wh
    t_end = np.arange(tab.horizon_steps + 1, dtype=np.int32)
    refined = _solve(tab, legs, (r_end, r_end.copy(), t_end), k0, k_end)
    r1, p1 = float(refined[0].R[k0, leg0.entry_l]), float(refined[0].P[k0, leg0.entry_l])
    if not (r1 <= r0 + tol and p1 <= p0 + tol):
        return None
    return replace(tab, legs=tuple(refined))


def _boundary(
    tab: TempestTables, legs: list[Leg] | tuple[Leg, ...], g: int
) -> tuple[FloatArray, FloatArray, NDArray[np.int32]]:
    """R, P and end step at the goal cell of leg g: the next leg's values at its entry, or
    the terminal ones (arrival ends the plan)."""
    K = tab.horizon_steps
    if g == len(legs) - 1:
        r = np.full(K + 1, tab.terminal_wh)
        return r, r.copy(), np.arange(K + 1, dtype=np.int32)
    nxt = legs[g + 1]
    if nxt.entry_l < 0:
        return np.full(K + 1, np.inf), np.full(K + 1, np.inf), np.full(K + 1, K + 1, np.int32)
    u = nxt.entry_l
    return (
        np.ascontiguousarray(nxt.R[:, u]),
        np.ascontiguousarray(nxt.P[:, u]),
        np.ascontiguousarray(nxt.T[:, u]),
    )


def prepare(
    scenario: Scenario,
    dem: Dem,
    sun: SunTable,
    lighting: LightingMaps,
    config: TempestConfig = TempestConfig(),
) -> TempestTables:
    """Validate the inputs and build the legs' tables (unsolved)."""
    _check_inputs(scenario, dem, sun, lighting, config)
    model = EnergyModel.predicted(scenario)
    battery = scenario.rover.battery
    move_steps = _move_steps(config, dem, scenario.rover.max_speed_mps)
    window_steps, horizon, t_ns = _time_grid(scenario, config)
    for name, ts in (("Sun table", sun.t_ns), ("lighting maps", lighting.t_ns)):
        if ts[0] > t_ns[0] or ts[-1] < t_ns[-1]:
            raise TempestConfigError(
                f"the {name} span [{ts[0]}, {ts[-1]}] ns does not cover the planning horizon "
                f"[{t_ns[0]}, {t_ns[-1]}] ns (start window + max_duration_s); build it longer"
            )
    min_el = config.min_sun_elevation_deg
    layers = layer_series(
        model, sun, lighting, t_ns, None if min_el is None else math.radians(min_el)
    )
    polygons = tuple(np.asarray(p, dtype=np.float64) for p in config.exclusion_polygons_xy_m)
    final = battery.capacity_wh if config.final_min_wh is None else config.final_min_wh
    floor_wh = battery.reserve_wh + config.reserve_margin_wh
    prm = np.array(
        [
            floor_wh,
            battery.capacity_wh,
            battery.charge_efficiency,
            battery.discharge_efficiency,
            scenario.predicted.power_conversion_efficiency,
            config.dt_s / 3600.0,
            config.tie_tolerance_wh,
        ]
    )
    tab = TempestTables(
        scenario=scenario,
        dem=dem,
        config=config,
        model=model,
        sun=sun,
        lighting=lighting,
        layers=layers,
        slopes=TerrainSlopes.of(dem),
        passability=passability(dem, scenario.mission.max_slope_rad, polygons),
        t0_ns=int(t_ns[0]),
        window_steps=window_steps,
        horizon_steps=horizon,
        move_steps=move_steps,
        prm=prm,
        terminal_wh=max(final, floor_wh),
        legs=(),
    )
    m = scenario.mission
    points = [m.start_xy_m, *m.goals_xy_m]
    legs = tuple(_make_leg(tab, g, points[g], points[g + 1], 0) for g in range(len(m.goals_xy_m)))
    return replace(tab, legs=legs)


def solve(tab: TempestTables) -> TempestTables:
    """Run the backward recursion over every leg, last leg first."""
    legs = _solve(tab, list(tab.legs), _boundary(tab, tab.legs, len(tab.legs) - 1), 0)
    return replace(tab, legs=tuple(legs))


def plan_tempest(
    scenario: Scenario,
    dem: Dem,
    sun: SunTable,
    lighting: LightingMaps,
    config: TempestConfig = TempestConfig(),
) -> TempestResult:
    """The optimal plan from the scenario's start through its goals, and its start time.
    Raises InfeasiblePlan naming the first goal that cannot be reached, and why."""
    t_begin = time.perf_counter()
    tab = solve(prepare(scenario, dem, sun, lighting, config))
    leg0 = tab.legs[0]
    W = tab.window_steps
    if leg0.entry_l >= 0:
        k0 = int(
            kern.pick_start(
                leg0.R[:W, leg0.entry_l], leg0.P[:W, leg0.entry_l], config.tie_tolerance_wh
            )
        )
    else:
        k0 = -1
    if k0 < 0:
        entry = np.full(tab.horizon_steps + 1, -np.inf)
        entry[:W] = scenario.rover.battery.capacity_wh
        raise InfeasiblePlan(_diagnose(tab, list(tab.legs), 0, entry))
    expanded = sum(leg.states_expanded for leg in tab.legs)
    early = _finish_early(tab, k0) if config.finish_early else None
    chosen = tab if early is None else early
    if early is not None:
        expanded += sum(leg.states_expanded for leg in early.legs)
    result = _extract(
        chosen,
        chosen.legs,
        0,
        k0,
        leg0.entry_l,
        scenario.rover.battery.capacity_wh,
        scenario.mission.start_xy_m,
        expanded,
        t_begin,
    )
    return replace(result, fallback=tab if early is not None else None)


def replan(
    result_or_tables: TempestResult | TempestTables,
    position_xy_m: tuple[float, float],
    t_ns: int,
    battery_wh: float,
    next_goal_index: int,
) -> TempestResult:
    """A new optimal plan from any mid-mission state: position, time (the plan starts at
    the first step at or after it), battery and the index of the next goal to reach.

    Inside the next leg's corridor the backward tables already hold the answer: a lookup
    and a forward extraction. Outside it, only that leg is searched again (its corridor
    re-centred on the segment from the position to the goal), from the current step on;
    the later legs' tables are reused. A result's own tables are tried first (so a state
    of its plan reproduces the rest of the plan), then its full-horizon fallback."""
    t_begin = time.perf_counter()
    if isinstance(result_or_tables, TempestResult):
        full = result_or_tables.fallback or result_or_tables.tables
        first = result_or_tables.tables
    else:
        full = first = result_or_tables
    G = len(full.legs)
    g = int(next_goal_index)
    if not 0 <= g < G:
        raise TempestConfigError(f"next_goal_index {g} must lie in [0, {G - 1}]")
    k = max(0, math.ceil((int(t_ns) - full.t0_ns) / (full.config.dt_s * 1e9) - 1e-9))
    xy = (float(position_xy_m[0]), float(position_xy_m[1]))
    battery = min(float(battery_wh), float(full.prm[1]))
    tol = full.config.tie_tolerance_wh
    if first is not full and k <= first.horizon_steps and bool(full.dem.contains(*xy)):
        ci, cj = (int(v) for v in full.dem.cell_of(xy[0], xy[1]))
        lcl = int(first.legs[g].local_of[ci * full.dem.shape[1] + cj])
        if lcl >= 0 and battery >= first.legs[g].R[k, lcl] - tol:
            res = _extract(first, first.legs, g, k, lcl, battery, xy, 0, t_begin)
            return replace(res, fallback=full)
    return _replan_full(full, xy, k, battery, g, t_begin)


def _replan_full(
    tab: TempestTables,
    xy: tuple[float, float],
    k: int,
    battery: float,
    g: int,
    t_begin: float,
) -> TempestResult:
    goal_xy = tab.legs[g].goal_xy_m
    name = f"goal {g} at ({goal_xy[0]:.0f}, {goal_xy[1]:.0f}) m"
    if k > tab.horizon_steps:
        raise InfeasiblePlan(
            f"{name} cannot be reached within the time window: t is past the planning horizon "
            "(start window + max_duration_s); plan again with a later window"
        )
    if not bool(tab.dem.contains(xy[0], xy[1])):
        raise InfeasiblePlan(f"position ({xy[0]:.0f}, {xy[1]:.0f}) m lies outside the DEM")
    ci, cj = (int(v) for v in tab.dem.cell_of(xy[0], xy[1]))
    if not tab.passability.passable[ci, cj]:
        raise InfeasiblePlan(
            f"{name} cannot be reached: the position ({xy[0]:.0f}, {xy[1]:.0f}) m is on an "
            f"impassable cell ({tab.passability.reason(ci, cj)})"
        )
    legs = list(tab.legs)
    leg = legs[g]
    lcl = int(leg.local_of[ci * tab.dem.shape[1] + cj])
    expanded = 0
    if lcl < 0:
        (leg,) = _solve(tab, [_make_leg(tab, g, xy, goal_xy, k)], _boundary(tab, legs, g), k)
        legs[g] = leg
        lcl = leg.entry_l
        expanded = leg.states_expanded
    if not battery >= leg.R[k, lcl] - tab.config.tie_tolerance_wh:
        entry = np.full(tab.horizon_steps + 1, -np.inf)
        entry[k] = battery
        legs[g] = replace(leg, entry_l=lcl)
        raise InfeasiblePlan(_diagnose(tab, legs, g, entry))
    return _extract(tab, tuple(legs), g, k, lcl, battery, xy, expanded, t_begin)


# --- extraction ----------------------------------------------------------

ACTION_NAMES = {kern.WAIT: "wait", kern.CHARGE: "charge", kern.DRIVE0: "drive"}


def _held_through_waits(yaw_rad: FloatArray, wait: NDArray[np.bool_]) -> FloatArray:
    """Yaws with each Wait sample holding the yaw before it; Waits that open the plan take
    the first yaw after them (the rover's heading there is not the planner's to know)."""
    idx = np.where(wait, 0, np.arange(len(yaw_rad)))
    first = int(np.argmin(wait)) if not wait.all() else 0
    idx[: first + 1] = first
    return yaw_rad[np.maximum.accumulate(idx)]


def _extract(
    tab: TempestTables,
    legs: tuple[Leg, ...],
    g0: int,
    k0: int,
    l0: int,
    energy0_wh: float,
    start_xy: tuple[float, float],
    states_expanded: int,
    t_begin: float,
) -> TempestResult:
    dem, cfg, layers = tab.dem, tab.config, tab.layers
    J = tab.move_steps.shape[1]
    headings = charge_yaw_rad(cfg.charge_headings)
    parts: dict[str, list[NDArray[Any]]] = {
        k: []
        for k in (
            "t",
            "sub",
            "flat_a",
            "flat_b",
            "frac",
            "yaw",
            "speed",
            "along",
            "across",
            "lit",
            "code",
            "de",
        )
    }
    goal_sample = []
    total = 0
    k, lcl = k0, l0
    last_flat = _cell_index(dem, start_xy)
    for g in range(g0, len(legs)):
        leg = legs[g]
        args = _args(tab, leg)
        codes, cells, k_end, l_end = kern.extract_leg(
            k, lcl, leg.goal_l, leg.R, leg.P, leg.T, *args
        )
        if l_end != leg.goal_l:  # the tables promised a route; this would be a bug
            raise InfeasiblePlan(
                f"extraction stopped short of goal {g}; the tables are inconsistent"
            )
        rows, de = kern.expand_steps(  # type: ignore[call-arg]  # mypy cannot count *args
            codes, cells, k, *args[:11], tab.prm, cfg.charge_steps
        )
        t = leg.tables
        a, b, h, code = rows[:, 2], rows[:, 3], rows[:, 6], rows[:, 1]
        drive = code >= kern.DRIVE0
        j = np.where(drive, (code - kern.DRIVE0) % J, 0)
        parts["t"].append(rows[:, 0])
        parts["sub"].append(rows[:, 4])
        parts["flat_a"].append(t.cells[a])
        parts["flat_b"].append(t.cells[b])
        parts["frac"].append(rows[:, 4] / rows[:, 5])
        parts["yaw"].append(np.where(drive, MOVE_YAW_RAD[h % 8], headings[h % len(headings)]))
        parts["speed"].append(np.where(drive, t.drive_speed_mps[h % 8, j], 0.0))
        hd = np.minimum(h, 7)
        hc = np.minimum(h, cfg.charge_headings - 1)
        parts["along"].append(np.where(drive, t.drive_along_rad[a, hd], t.charge_along_rad[a, hc]))
        parts["across"].append(
            np.where(drive, t.drive_across_rad[a, hd], t.charge_across_rad[a, hc])
        )
        parts["lit"].append(rows[:, 8].astype(bool))
        parts["code"].append(code)
        parts["de"].append(de)
        total += len(rows)
        goal_sample.append(total)
        k, lcl = k_end, (legs[g + 1].entry_l if g + 1 < len(legs) else -1)
        last_flat = int(t.cells[l_end]) if leg.n_cells else last_flat
    cat = {name: np.concatenate(v) if v else np.zeros(0) for name, v in parts.items()}
    steps_t = cat["t"].astype(np.int64)
    n = len(steps_t)
    # positions at each sample: along the move from its cell centre to the next
    xs, ys = dem.cell_centres_xy_m()
    xs, ys = xs.ravel(), ys.ravel()
    fa, fb = cat["flat_a"].astype(np.int64), cat["flat_b"].astype(np.int64)
    x = np.concatenate([xs[fa] + (xs[fb] - xs[fa]) * cat["frac"], [xs[last_flat]]])
    y = np.concatenate([ys[fa] + (ys[fb] - ys[fa]) * cat["frac"], [ys[last_flat]]])
    xy = np.column_stack([x, y])
    xy[0] = start_xy
    goal_idx = np.array(goal_sample, dtype=np.int64)
    xy[goal_idx] = np.array([leg.goal_xy_m for leg in legs[g0:]]) if len(goal_idx) else xy[goal_idx]
    k_final = int(k)
    sample_t = np.concatenate([steps_t, [k_final]])
    t_ns = layers.t_ns[sample_t]
    wait = np.concatenate([cat["code"] == kern.WAIT, [False]])
    yaw = _held_through_waits(np.concatenate([cat["yaw"], cat["yaw"][-1:] if n else [0.0]]), wait)
    speed = np.concatenate([cat["speed"], [0.0]])
    along = np.concatenate([cat["along"], cat["along"][-1:] if n else [0.0]])
    across = np.concatenate([cat["across"], cat["across"][-1:] if n else [0.0]])
    fi, fj = divmod(last_flat, dem.shape[1])
    lit_final = not bool(tab.lighting.shadowed[layers.light_index[k_final], fi, fj])
    lit = np.concatenate([cat["lit"].astype(bool), [lit_final]])
    s = tab.sun.at(t_ns)
    sample = SunSample(
        s.sun_enu, np.where(lit & ~wait, s.direct_normal_w_m2, 0.0), s.diffuse_horizontal_w_m2
    )
    power = tab.model.power(sample, yaw, speed, along, across)
    battery = tab.scenario.rover.battery
    energy = np.concatenate(
        [[energy0_wh], integrate_battery_wh(energy0_wh, power.battery_w[:-1], cfg.dt_s, battery)]
    )
    prm = tab.prm
    required = kern.required_chain(
        np.ascontiguousarray(cat["de"], dtype=np.float64),
        tab.terminal_wh,
        prm[0],
        prm[1],
        prm[2],
        prm[3],
    )
    leg0 = legs[g0]
    plan = Plan(
        planner="tempest",
        t_ns=t_ns,
        xy_m=xy,
        yaw_rad=yaw,
        speed_mps=speed,
        energy_wh=energy,
        solar_w=power.solar_w,
        load_w=power.load_w,
        goal_sample=goal_idx,
        reserve_wh=battery.reserve_wh,
        action=np.array([*(ACTION_NAMES[min(int(c), kern.DRIVE0)] for c in cat["code"]), "charge"]),
        required_wh=required,
        margin_wh=cfg.reserve_margin_wh,
    )
    return TempestResult(
        plan=plan,
        action_start=np.concatenate([cat["sub"] == 0, [True]]),
        required_initial_wh=float(leg0.R[k0, l0]),
        peak_required_wh=float(leg0.P[k0, l0]),
        start_step=k0,
        states_expanded=int(states_expanded),
        planning_s=time.perf_counter() - t_begin,
        tables=replace(tab, legs=legs),
    )


# --- why a plan is infeasible -------------------------------------------


def _floor_words(cfg: TempestConfig, floor_wh: float) -> str:
    if cfg.reserve_margin_wh == 0.0:
        return f"{floor_wh:.0f} Wh reserve"
    margin = cfg.reserve_margin_wh
    return f"{floor_wh:.0f} Wh floor (reserve {floor_wh - margin:.0f} + margin {margin:.0f})"


def _diagnose(tab: TempestTables, legs: list[Leg], g0: int, entry_wh: FloatArray) -> str:
    """Name the first goal that cannot be reached from the entry energies, and why."""
    cfg, dem = tab.config, tab.dem
    cap, reserve = float(tab.prm[1]), float(tab.prm[0])
    time_entry = np.where(entry_wh > -np.inf, cap, -np.inf)
    energy_entry = np.asarray(entry_wh, dtype=np.float64)
    limits = ["the start window", f"max_duration_s {cfg.max_duration_s:.0f} s"]
    if cfg.avoid_shadow:
        limits.append("shadow avoidance")
    if cfg.min_sun_elevation_deg is not None:
        limits.append(f"min_sun_elevation_deg {cfg.min_sun_elevation_deg}")
    for g in range(g0, len(legs)):
        leg = legs[g]
        gx, gy = leg.goal_xy_m
        name = f"goal {g} at ({gx:.0f}, {gy:.0f}) m"
        src = "the start" if g == 0 else f"goal {g - 1}"
        gi, gj = (int(v) for v in dem.cell_of(gx, gy))
        if leg.goal_l < 0:
            why = tab.passability.reason(gi, gj)
            return f"{name} cannot be reached: its cell is impassable ({why}); move it"
        if leg.entry_l < 0:
            fi, fj = (int(v) for v in dem.cell_of(*leg.from_xy_m))
            return (
                f"{name} cannot be reached: {src} is on an impassable cell "
                f"({tab.passability.reason(fi, fj)}); move it"
            )
        mask = np.zeros(dem.shape, dtype=bool)
        mask.ravel()[leg.tables.cells] = True
        fi, fj = (int(v) for v in dem.cell_of(*leg.from_xy_m))
        if not connected(mask, (fi, fj), (gi, gj)):
            p = tab.passability
            open_ground = corridor_cells(
                dem,
                np.array(leg.from_xy_m),
                np.array(leg.goal_xy_m),
                cfg.corridor_m,
                ~(p.steep | p.nodata),
            )
            relaxed = np.zeros(dem.shape, dtype=bool)
            relaxed.ravel()[open_ground] = True
            if connected(relaxed, (fi, fj), (gi, gj)):
                why = "exclusion polygons block every route"
            else:
                why = "no route on ground under max_slope_deg (slope or no data)"
            return (
                f"{name} cannot be reached from {src} within the {cfg.corridor_m:.0f} m "
                f"corridor: {why}"
            )
        args = _args(tab, leg)
        te = kern.forward_leg(  # type: ignore[call-arg]  # mypy cannot count *args
            leg.entry_l, time_entry, leg.goal_l, *args, False, leg.n_cells
        )
        if not np.any(te > -np.inf):
            return (
                f"{name} cannot be reached from {src} within the time window "
                f"({', '.join(limits)}); widen the window or max_duration_s, or relax the "
                "constraints"
            )
        ee = kern.forward_leg(  # type: ignore[call-arg]  # mypy cannot count *args
            leg.entry_l, energy_entry, leg.goal_l, *args, True, leg.n_cells
        )
        if not np.any(ee > -np.inf):
            return (
                f"{name} cannot be reached from {src} on energy: every route in time takes the "
                f"battery below the {_floor_words(cfg, reserve)}; move goals, widen the window "
                "or start with more energy"
            )
        time_entry, energy_entry = te, ee
    best = float(np.max(energy_entry))
    last = legs[-1]
    return (
        f"goal {len(legs) - 1} at ({last.goal_xy_m[0]:.0f}, {last.goal_xy_m[1]:.0f}) m cannot be "
        f"reached with enough energy: at most {best:.1f} Wh on arrival, below final_min_wh "
        f"{tab.terminal_wh:.1f} Wh; lower final_min_wh or widen the window"
    )
