"""The fast kinematic world: the rover follows the plan's route with Fig. 7's
articulated-axle kinematics on the DEM, and the world integrates the *true*
energy balance and emits the sensor records it can produce.

The rover point is base_link. A pure-pursuit follower sets the desired axle
angle; the passive axle answers with the first-order lag that Table 4 measured
(3.31 s average time constant at 0.3 m/s). Attitude comes from the DEM under
the rover. No rocks, no wheel-terrain contact: that is the physics world's job.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from sunsync.datasets.bodies import BODY_CONSTANTS
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.rover import integrate_battery_wh, power_balance, wheel_speeds_radps
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem
from sunsync.datasets.terrain.attitude import TerrainSlopes
from sunsync.sim.sensors import SensorModel, SensorState, TrueMotion

FloatArray = NDArray[np.float64]

DT_S = 0.1  # integration step
AXLE_TIME_CONSTANT_S = 3.31  # Table 4: mean fitted time constant of the axle's response
LOOKAHEAD_M = 4.0  # pure-pursuit lookahead (assumed: two axle lengths)
ARRIVAL_M = 0.5  # the final goal counts as reached within this distance


@dataclass
class _FollowState:
    x_m: float
    y_m: float
    yaw_rad: float
    axle_rad: float
    path_index: int
    done: bool = False


@njit(cache=True)
def _follow(
    path_xy: FloatArray,
    path_speed: FloatArray,
    x: float,
    y: float,
    yaw: float,
    axle: float,
    idx: int,
    n_steps: int,
    dt: float,
    axle_sep: float,
    max_axle: float,
    lookahead: float,
    tau: float,
    arrival: float,
) -> tuple[FloatArray, int, bool]:
    """Integrate n_steps of pure pursuit. Returns rows (x, y, yaw, axle, axle_desired,
    speed, yaw_rate) after each step, the path index reached, and whether the end was."""
    out = np.empty((n_steps, 7))
    n = path_xy.shape[0]
    done = False
    for k in range(n_steps):
        # progress: nearest path point in a window ahead
        best = idx
        best_d = 1e18
        for j in range(idx, min(idx + 40, n)):
            d = (path_xy[j, 0] - x) ** 2 + (path_xy[j, 1] - y) ** 2
            if d < best_d:
                best_d = d
                best = j
        idx = best
        target = n - 1
        for j in range(idx, n):
            if (path_xy[j, 0] - x) ** 2 + (path_xy[j, 1] - y) ** 2 >= lookahead * lookahead:
                target = j
                break
        dx_end = path_xy[n - 1, 0] - x
        dy_end = path_xy[n - 1, 1] - y
        if target == n - 1 and dx_end * dx_end + dy_end * dy_end < arrival * arrival:
            done = True
        v = 0.0 if done else path_speed[idx]
        tx = path_xy[target, 0] - x
        ty = path_xy[target, 1] - y
        alpha = np.arctan2(ty, tx) - yaw
        dist = max(np.hypot(tx, ty), 1e-6)
        kappa = 2.0 * np.sin(alpha) / max(dist, lookahead)
        half = min(abs(kappa) * axle_sep / 2.0, 0.999)
        desired = np.arctan(kappa * axle_sep / np.sqrt(1.0 - half * half))
        desired = min(max(desired, -max_axle), max_axle)
        axle += (desired - axle) * (1.0 - np.exp(-dt / tau))
        shape = np.sqrt(np.cos(axle) ** 2 + np.sin(axle) ** 2 / 4.0)
        yaw_rate = v * np.sin(axle) / (axle_sep * shape)
        vx = v * np.cos(axle) / shape
        vy = yaw_rate * axle_sep / 2.0
        c = np.cos(yaw)
        s = np.sin(yaw)
        x += (vx * c - vy * s) * dt
        y += (vx * s + vy * c) * dt
        yaw += yaw_rate * dt
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = yaw
        out[k, 3] = axle
        out[k, 4] = desired
        out[k, 5] = v
        out[k, 6] = yaw_rate
    return out, idx, done


@dataclass
class TruthLog:
    """The world's truth at 1 Hz, for the report and the summary."""

    t_ns: list[NDArray[np.int64]] = field(default_factory=list)
    xyz_m: list[FloatArray] = field(default_factory=list)
    yaw_rad: list[FloatArray] = field(default_factory=list)
    speed_mps: list[FloatArray] = field(default_factory=list)
    energy_wh: list[FloatArray] = field(default_factory=list)
    solar_w: list[FloatArray] = field(default_factory=list)
    load_w: list[FloatArray] = field(default_factory=list)
    sun_enu: list[FloatArray] = field(default_factory=list)

    def array(self, name: str) -> NDArray[np.float64]:
        return np.concatenate(getattr(self, name))


@dataclass(frozen=True)
class Chunk:
    """One slice of mission time: the records it produced, in time order per topic."""

    t_end_ns: int
    records: list[tuple[str, object]]
    driving: bool


class KinematicWorld:
    """Drives the plan's route from its start time until the final goal is reached."""

    def __init__(
        self,
        scenario: Scenario,
        dem: Dem,
        path_xy_m: FloatArray,
        path_speed_mps: FloatArray,
        start_ns: int,
        sun: SunTable,
        rng: np.random.Generator,
    ) -> None:
        self.scenario = scenario
        self.dem = dem
        self.path_xy_m = np.ascontiguousarray(path_xy_m, dtype=np.float64)
        self.path_speed_mps = np.ascontiguousarray(path_speed_mps, dtype=np.float64)
        self.sun = sun
        self.slopes = TerrainSlopes.of(dem)
        self.frame = EnuFrame(
            scenario.site.body, scenario.site.latitude_deg, scenario.site.longitude_deg,
            scenario.site.elevation_m,
        )
        self.sensors = SensorModel(scenario, self.frame, rng)
        d0 = self.path_xy_m[min(5, len(self.path_xy_m) - 1)] - self.path_xy_m[0]
        self.state = _FollowState(
            float(self.path_xy_m[0, 0]), float(self.path_xy_m[0, 1]),
            float(np.arctan2(d0[1], d0[0])), 0.0, 0,
        )
        self.sensor_state = SensorState.start(self.state.x_m, self.state.y_m, self.state.yaw_rad)
        self.t_ns = start_ns
        self.last_power_ns = start_ns
        self.energy_wh = scenario.rover.battery.capacity_wh  # starts full
        self.truth = TruthLog()

    @property
    def done(self) -> bool:
        return self.state.done

    def step(self, duration_s: float) -> Chunk:
        """Advance up to `duration_s` of mission time (less if the final goal is reached)."""
        sc = self.scenario
        geom = sc.rover.geometry
        n = max(int(round(duration_s / DT_S)), 1)
        s = self.state
        rows, idx, done = _follow(
            self.path_xy_m, self.path_speed_mps, s.x_m, s.y_m, s.yaw_rad, s.axle_rad,
            s.path_index, n, DT_S, geom.axle_separation_m, geom.max_axle_angle_rad,
            LOOKAHEAD_M, AXLE_TIME_CONSTANT_S, ARRIVAL_M,
        )
        if done:  # keep the steps up to and including the first stopped one
            stopped = np.flatnonzero(rows[:, 5] == 0.0)
            rows = rows[: int(stopped[0]) + 1] if stopped.size else rows
        self.state = _FollowState(
            float(rows[-1, 0]), float(rows[-1, 1]), float(rows[-1, 2]), float(rows[-1, 3]),
            idx, done,
        )
        t = self.t_ns + np.round(np.arange(1, len(rows) + 1) * DT_S * 1e9).astype(np.int64)
        self.t_ns = int(t[-1])
        motion = self._true_motion(t, rows)
        records = self.sensors.records(motion, self.sensor_state)
        records += self._power(motion)
        return Chunk(self.t_ns, records, bool(np.any(rows[:, 5] > 0.0)))

    def run(self, chunk_s: float = 600.0) -> Iterator[Chunk]:
        while not self.done:
            yield self.step(chunk_s)

    def _true_motion(self, t: NDArray[np.int64], rows: FloatArray) -> TrueMotion:
        x, y, yaw = rows[:, 0], rows[:, 1], rows[:, 2]
        along, across = self.slopes.along_across_rad(x, y, yaw)
        z = self.dem.elevation_at(x, y)
        geom = self.scenario.rover.geometry
        wheels = wheel_speeds_radps(rows[:, 5], rows[:, 3], rows[:, 3], geom)
        return TrueMotion(
            t_ns=t, dt_s=DT_S, x_m=x, y_m=y, z_m=np.nan_to_num(z), yaw_rad=yaw,
            pitch_rad=-along, roll_rad=across, slope_along_rad=along, slope_across_rad=across,
            axle_rad=rows[:, 3], speed_mps=rows[:, 5], yaw_rate_radps=rows[:, 6],
            wheel_radps=wheels,
        )

    def _power(self, m: TrueMotion) -> list[tuple[str, object]]:
        """True power at 1 Hz: the scenario's true environment through the shared equations."""
        sc = self.scenario
        env = sc.true
        one_hz = np.flatnonzero(np.diff(m.t_ns // 1_000_000_000, prepend=-1) > 0)
        t = m.t_ns[one_hz]
        sun = self.sun.at(t)
        bal = power_balance(
            sc.rover,
            flux_scale=env.flux_scale,
            rolling_resistance=env.rolling_resistance,
            conversion_efficiency=env.power_conversion_efficiency,
            gravity_mps2=BODY_CONSTANTS[sc.site.body].gravity_mps2,
            sun_enu=sun.sun_enu,
            direct_normal_w_m2=sun.direct_normal_w_m2,
            diffuse_horizontal_w_m2=sun.diffuse_horizontal_w_m2,
            yaw_rad=m.yaw_rad[one_hz], pitch_rad=m.pitch_rad[one_hz], roll_rad=m.roll_rad[one_hz],
            speed_mps=m.speed_mps[one_hz],
            slope_along_rad=m.slope_along_rad[one_hz], slope_across_rad=m.slope_across_rad[one_hz],
        )
        dt_s = np.diff(np.concatenate([[self.last_power_ns], t])) / 1e9
        energy = integrate_battery_wh(self.energy_wh, bal.battery_w, dt_s, sc.rover.battery)
        self.energy_wh = float(energy[-1])
        self.last_power_ns = int(t[-1])
        log = self.truth
        log.t_ns.append(t)
        log.xyz_m.append(np.column_stack([m.x_m[one_hz], m.y_m[one_hz], m.z_m[one_hz]]))
        log.yaw_rad.append(m.yaw_rad[one_hz])
        log.speed_mps.append(m.speed_mps[one_hz])
        log.energy_wh.append(energy)
        log.solar_w.append(bal.solar_w)
        log.load_w.append(bal.load_w)
        log.sun_enu.append(sun.sun_enu)
        return self.sensors.power_records(t, bal, energy)
