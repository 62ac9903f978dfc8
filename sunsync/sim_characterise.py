"""The paper's field characterisation (section 3.1, Table 4) in the physics world.

- Steering latency (3.1.2): at 0.3 m/s, from steady state on one arc a new arc is
  commanded; an exponential is fitted to the axle angle's transition, giving the
  time constant and the steady-state angle (Table 4's eight transitions).
- Accuracy (3.1.1): a straight path commanded at 0.3 m/s; a line is fitted to
  the dGPS track and the perpendicular error taken (Fig. 19: mean 6.0 cm).
  Arcs of 2.5-20 m radius for about one circle; a circle is fitted to the dGPS
  track and its radius compared with the command (within 3 %, one trial 11.8 %).

Everything is measured as the paper measured it: the axle angle from the
simulated joint, the tracks from the simulated dGPS fixes (with their noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import curve_fit, least_squares

from sunsync.datasets.scenarios import Scenario
from sunsync.navigation.control import SteeringController
from sunsync.sim.tiles import TileSpec
from sunsync.sim_drive import DriveLeg, DriveOptions, run_drive

FloatArray = NDArray[np.float64]

SPEED_MPS = 0.3  # section 3.1: all characterisation drives at 0.3 m/s
SETTLE_S = 15.0  # ~5 time constants: the arc fit starts after the axle's transient
# Table 4: (initial arc, new arc) in metres of R_robot (positive left), and the paper's fits.
TABLE4_SEQUENCES: tuple[tuple[float, ...], ...] = (
    (np.inf, 10.0, 7.5, 5.0, 10.0),
    (np.inf, -10.0, -5.0, -2.5, -10.0),
)
TABLE4_TIME_CONSTANTS_S = (3.25, 3.11, 3.36, 3.42, 3.04, 3.75, 3.53, 3.05)


def paper_terrain() -> DriveOptions:
    """Section 3.1.1's test area: "compacted fine soil with rocks less than 20 cm
    high distributed throughout" -- the world's rocks without its boulders."""
    return DriveOptions(tiles=TileSpec(boulder_fraction=0.0))


@dataclass(frozen=True)
class StepFit:
    """theta(t) = final + (initial - final) exp(-t / tau), t from the new command."""

    time_constant_s: float
    initial_rad: float
    final_rad: float


@dataclass(frozen=True)
class Transition:
    from_radius_m: float
    to_radius_m: float
    commanded_rad: float  # Fig. 7's axle angle of the new arc
    fit: StepFit

    @property
    def steady_state_error_rad(self) -> float:
        return abs(self.fit.final_rad - self.commanded_rad)


def fit_step_response(t_s: FloatArray, angle_rad: FloatArray) -> StepFit:
    """Least-squares first-order exponential through a transition."""
    t = np.asarray(t_s, dtype=np.float64)
    a = np.asarray(angle_rad, dtype=np.float64)
    tail = a[-max(len(a) // 5, 1) :].mean()

    def model(tt: FloatArray, tau: float, a0: float, af: float) -> FloatArray:
        return np.asarray(af + (a0 - af) * np.exp(-tt / tau))

    (tau, a0, af), _ = curve_fit(
        model, t, a, p0=(3.0, a[0], tail), bounds=([0.05, -2, -2], [60, 2, 2])
    )
    return StepFit(float(tau), float(a0), float(af))


def line_fit_errors_m(xy_m: FloatArray) -> FloatArray:
    """Perpendicular distances of points from their total-least-squares line."""
    xy = np.asarray(xy_m, dtype=np.float64)
    centred = xy - xy.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return np.asarray(np.abs(centred @ vt[1]))


def arc_radius_fit_m(xy_m: FloatArray) -> float:
    """Radius of the least-squares (geometric) circle through the points, started
    from the algebraic (Kasa) fit."""
    xy = np.asarray(xy_m, dtype=np.float64)
    mean = xy.mean(axis=0)
    p = xy - mean
    A = np.column_stack([2 * p, np.ones(len(p))])
    b = (p**2).sum(axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    r0 = float(np.sqrt(c + cx**2 + cy**2))

    def residual(q: FloatArray) -> FloatArray:
        return np.asarray(np.hypot(p[:, 0] - q[0], p[:, 1] - q[1]) - q[2])

    sol = least_squares(residual, np.array([cx, cy, r0]))
    return float(abs(sol.x[2]))


def steering_transitions(
    scenario: Scenario,
    seed: int,
    leg_s: float = 25.0,
    sequences: tuple[tuple[float, ...], ...] = TABLE4_SEQUENCES,
    options: DriveOptions | None = None,
) -> list[Transition]:
    """Table 4: each sequence is driven from its first arc (held `leg_s` to reach
    steady state), then each later arc for `leg_s`; one exponential per transition."""
    controller = SteeringController(scenario.rover.geometry)
    out: list[Transition] = []
    for k, radii in enumerate(sequences):
        legs = [DriveLeg(r, SPEED_MPS, leg_s) for r in radii]
        trace = run_drive(scenario, legs, seed + k, options or paper_terrain())
        for i in range(1, len(radii)):
            m = trace.leg_index == i
            t = (trace.t_ns[m] - trace.t_ns[m][0]) / 1e9
            fit = fit_step_response(t, trace.axle_yaw_rad[m])
            out.append(
                Transition(radii[i - 1], radii[i], controller.desired_axle_angle_rad(radii[i]), fit)
            )
    return out


def straight_track_errors_m(
    scenario: Scenario, seed: int, duration_s: float = 90.0, options: DriveOptions | None = None
) -> FloatArray:
    """Fig. 19: perpendicular errors of the dGPS track about its fitted line."""
    leg = DriveLeg(np.inf, SPEED_MPS, duration_s)
    trace = run_drive(scenario, [leg], seed, options or paper_terrain())
    settled = trace.gnss_t_ns >= trace.t_ns[0] + round(SETTLE_S * 1e9)
    return line_fit_errors_m(trace.gnss_enu_m[settled, :2])


def arc_radius_errors_pct(
    scenario: Scenario,
    seed: int,
    radii_m: tuple[float, ...] = (2.5, -5.0, 10.0, -20.0),
    circles: float = 1.0,
    options: DriveOptions | None = None,
) -> FloatArray:
    """Figs. 20-21: signed % error of the radius fitted to each arc's dGPS track,
    each arc driven for `circles` turns after the transient."""
    errors = []
    for k, r in enumerate(radii_m):
        duration = SETTLE_S + circles * 2 * np.pi * abs(r) / SPEED_MPS
        leg = DriveLeg(r, SPEED_MPS, duration)
        trace = run_drive(scenario, [leg], seed + 100 + k, options or paper_terrain())
        settled = trace.gnss_t_ns >= trace.t_ns[0] + round(SETTLE_S * 1e9)
        fitted = arc_radius_fit_m(trace.gnss_enu_m[settled, :2])
        errors.append(100.0 * (fitted - abs(r)) / abs(r))
    return np.array(errors)
