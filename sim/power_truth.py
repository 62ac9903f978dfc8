"""Power-system truth of the physics world (section 2.4, Fig. 8).

Two arrays of 12.8 % cells, 3.45 m^2 in all (220 W at 500 W/m^2), each behind its own
maximum power-point tracker feeding its own battery bus at a nominal 24 V; the buses
supply the main bus (computing, sensing, control, communication: the continuous load)
and the drives. Fig. 8 draws the front and rear drives apart: here bus A carries the
front drive and bus B the rear (*assumed*), each half of the main bus and of the
drive's idle load, and each bus holds half of the scenario's battery (350 Wh in all,
*assumed*: "approximately 2 h under typical operating conditions").

Truth the planner never sees: the Sun and flux come from `datasets.sunlight` scaled
by the scenario's *true* flux factor; each array's direct beam is cut by the fraction
of its sample points whose ray to the Sun meets terrain or a rock of the loaded tiles
(an `Occluder`: the tiles' `WorldScene`, or the stereo worker that holds it); the MPPT
output is the true conversion efficiency times the input; the locomotion load is the
wheels' mechanical power (torque x speed, as pybullet reports) through the drive
efficiency, without regeneration. The panel equations are the shared ones of
`datasets.rover.power_balance`, called per array.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.bodies import BODY_CONSTANTS
from sunsync.datasets.records import PowerTelemetry
from sunsync.datasets.rover import (
    PanelParams,
    RoverParams,
    integrate_battery_wh,
    panel_normal_body,
    power_balance,
)
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.sunlight.table import SunTable
from sunsync.sim.sensors import battery_state

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]

BUSES = ("bus_a", "bus_b")


class Occluder(Protocol):
    """Rays against the world: `sim.raycast.WorldScene`, `sim.stereo_worker.StereoWorker`."""

    def occluded(self, origins_m: FloatArray, directions: FloatArray) -> NDArray[np.bool_]: ...


MOVING_RADPS = 1e-3  # a wheel turning faster than this keeps the drive amplifiers busy


@dataclass(frozen=True)
class PanelLayout:
    """The two arrays on the rear body, in base_link (*assumed*: Fig. 2 shows the
    array over the chassis; 3.45 m^2 as two 1.1 m x 1.57 m halves, A ahead of B, centres
    1.2 m above the axles). Shadow rays start on a `samples` x `samples` grid per array."""

    centres_xyz_m: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.55, 0.0, 1.2),
        (-0.55, 0.0, 1.2),
    )
    length_m: float = 1.1  # along base_link x
    width_m: float = 1.57  # across, in the tilted plane
    samples: int = 4

    def sample_points_body(self, elevation_rad: float) -> FloatArray:
        """(2, S, 3) ray origins on the arrays in base_link, 1 cm off the cells."""
        n = panel_normal_body(elevation_rad)
        along = np.array([1.0, 0.0, 0.0])
        across = np.cross(n, along)
        f = (np.arange(self.samples) + 0.5) / self.samples - 0.5
        a, b = np.meshgrid(f * self.length_m, f * self.width_m, indexing="ij")
        grid = a.ravel()[:, None] * along + b.ravel()[:, None] * across + 0.01 * n
        return np.stack([np.asarray(c) + grid for c in self.centres_xyz_m])


@dataclass(frozen=True)
class PowerSeries:
    """Per sample: each array's input and MPPT output, loads, each bus's energy."""

    t_ns: NDArray[np.int64]
    array_w: FloatArray  # (N, 2) panel output, A and B
    mppt_w: FloatArray  # (N, 2)
    lit_fraction: FloatArray  # (N, 2) of each array's direct beam reaching it
    locomotion_w: FloatArray  # (N,) electrical, both drives
    load_w: FloatArray  # (N,) continuous + locomotion
    bus_w: FloatArray  # (N, 2) net power into each bus's battery
    energy_wh: FloatArray  # (N, 2)


def drive_power_w(
    wheel_effort_nm: FloatArray, wheel_radps: FloatArray, drive_efficiency: float
) -> FloatArray:
    """Electrical power of each wheel's drive, (..., 4): mechanical torque x speed
    through the drive efficiency; a wheel that is being driven backward by the ground
    (braking) draws nothing and returns nothing (no regeneration)."""
    mech = np.asarray(wheel_effort_nm) * np.asarray(wheel_radps)
    return np.asarray(np.clip(mech, 0.0, None) / drive_efficiency, dtype=np.float64)


class PowerTruth:
    """Integrates the two buses over consecutive samples, driving or parked."""

    def __init__(
        self,
        scenario: Scenario,
        sun: SunTable,
        start_ns: int,
        layout: PanelLayout | None = None,
        energy_wh: tuple[float, float] | None = None,
    ) -> None:
        """Starts at `start_ns` with both buses full unless `energy_wh` says otherwise."""
        self.scenario = scenario
        self.sun = sun
        self.layout = layout or PanelLayout()
        rover = scenario.rover
        battery = rover.battery
        self.bus_battery = dataclasses.replace(
            battery, capacity_wh=battery.capacity_wh / 2, reserve_wh=battery.reserve_wh / 2
        )
        half = self.bus_battery.capacity_wh
        self.energy_wh = np.array(energy_wh if energy_wh is not None else (half, half), float)
        self.last_t_ns = start_ns
        self._array_rover: RoverParams = dataclasses.replace(
            rover, panel=PanelParams(rover.panel.area_m2 / 2, rover.panel.efficiency)
        )
        self._points_body = self.layout.sample_points_body(
            rover.geometry.panel_normal_elevation_rad
        )

    def step(
        self,
        t_ns: NDArray[np.int64],
        position_m: FloatArray,
        quat_wxyz: FloatArray,
        wheel_effort_nm: FloatArray,
        wheel_radps: FloatArray,
        scene: Occluder | None = None,
        far_shadowed: NDArray[np.bool_] | None = None,
    ) -> PowerSeries:
        """Advance through samples at `t_ns` (N, increasing, after the last): pose of
        base_link (N, 3) and (N, 4), wheel torques and speeds (N, 4). `scene` casts the
        panels' shadow rays (None: no near shadows); `far_shadowed` marks samples in the
        shadow of terrain beyond the tile (from `datasets.lighting`)."""
        sc = self.scenario
        env = sc.true
        t = np.asarray(t_ns, dtype=np.int64)
        sample = self.sun.at(t)
        rot = Rotation.from_quat(np.asarray(quat_wxyz), scalar_first=True)
        yaw, pitch, roll = rot.as_euler("ZYX").T
        lit = self._lit_fraction(np.asarray(position_m), rot, sample.sun_enu, scene)
        if far_shadowed is not None:
            lit = np.where(np.asarray(far_shadowed)[:, None], 0.0, lit)
        zeros = np.zeros(len(t))
        array_w = np.column_stack(
            [
                power_balance(
                    self._array_rover,
                    flux_scale=env.flux_scale,
                    rolling_resistance=env.rolling_resistance,
                    conversion_efficiency=env.power_conversion_efficiency,
                    gravity_mps2=BODY_CONSTANTS[sc.site.body].gravity_mps2,
                    sun_enu=sample.sun_enu,
                    direct_normal_w_m2=sample.direct_normal_w_m2 * lit[:, k],
                    diffuse_horizontal_w_m2=sample.diffuse_horizontal_w_m2,
                    yaw_rad=yaw,
                    pitch_rad=pitch,
                    roll_rad=roll,
                    speed_mps=zeros,
                    slope_along_rad=zeros,
                    slope_across_rad=zeros,
                ).solar_w
                for k in range(2)
            ]
        )
        mppt_w = array_w * env.power_conversion_efficiency
        loco = sc.rover.locomotion
        wheels_w = drive_power_w(wheel_effort_nm, wheel_radps, loco.drive_efficiency)
        moving = np.any(np.abs(np.asarray(wheel_radps)) > MOVING_RADPS, axis=-1)
        idle_w = np.where(moving, loco.idle_drive_w, 0.0)
        drive_w = np.column_stack([wheels_w[:, :2].sum(-1), wheels_w[:, 2:].sum(-1)])
        bus_load_w = drive_w + (idle_w[:, None] + sc.rover.continuous_load_w) / 2
        bus_w = mppt_w - bus_load_w
        dt_s = np.diff(np.concatenate([[self.last_t_ns], t])) / 1e9
        energy = np.column_stack(
            [
                integrate_battery_wh(self.energy_wh[k], bus_w[:, k], dt_s, self.bus_battery)
                for k in range(2)
            ]
        )
        if len(t):
            self.energy_wh = energy[-1].copy()
            self.last_t_ns = int(t[-1])
        locomotion_w = drive_w.sum(-1) + idle_w
        return PowerSeries(
            t,
            array_w,
            mppt_w,
            lit,
            locomotion_w,
            locomotion_w + sc.rover.continuous_load_w,
            bus_w,
            energy,
        )

    def _lit_fraction(
        self,
        position_m: FloatArray,
        rot: Rotation,
        sun_enu: FloatArray,
        scene: Occluder | None,
    ) -> FloatArray:
        """(N, 2): the fraction of each array's sample points that see the Sun."""
        n = len(position_m)
        if scene is None:
            return np.ones((n, 2))
        pts = self._points_body  # (2, S, 3)
        s = pts.shape[1]
        R = rot.as_matrix()  # (N, 3, 3)
        world = position_m[:, None, None, :] + np.einsum("nij,asj->nasi", R, pts)
        sun = np.broadcast_to(sun_enu[:, None, None, :], world.shape)
        blocked = scene.occluded(world.reshape(-1, 3), sun.reshape(-1, 3))
        return np.asarray(1.0 - blocked.reshape(n, 2, s).mean(axis=-1))

    def records(self, series: PowerSeries) -> Records:
        """`/power/bus_a`, `/power/bus_b` and `/power/telemetry` per sample."""
        cap = self.bus_battery.capacity_wh
        out: Records = []
        for k, t in enumerate(series.t_ns):
            for b, bus in enumerate(BUSES):
                state = battery_state(
                    int(t), bus, float(series.energy_wh[k, b]), cap, float(series.bus_w[k, b])
                )
                out.append((f"/power/{bus}", state))
            out.append(
                (
                    "/power/telemetry",
                    PowerTelemetry(
                        int(t),
                        (float(series.array_w[k, 0]), float(series.array_w[k, 1])),
                        (float(series.mppt_w[k, 0]), float(series.mppt_w[k, 1])),
                        float(series.load_w[k]),
                        float(series.locomotion_w[k]),
                    ),
                )
            )
        return out
