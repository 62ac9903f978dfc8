"""The fast kinematic world: the rover follows the plan's route with Fig. 7's
articulated-axle kinematics on the DEM, and the world integrates the *true*
energy balance and emits the sensor records it can produce.

The rover point is base_link. A pure-pursuit follower sets the desired axle
angle; the passive axle answers with the first-order lag that Table 4 measured
(3.31 s average time constant at 0.3 m/s). Attitude comes from the DEM under
the rover. No rocks, no wheel-terrain contact: that is the physics world's job.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray
from sunsync.datasets.bodies import BODY_CONSTANTS
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.injection import Timeline, apply_faults
from sunsync.datasets.lighting import LightingMaps
from sunsync.datasets.records import (
    BumperEvent,
    Diagnostics,
    DiagnosticStatus,
    HardwareStatus,
    LinkState,
)
from sunsync.datasets.rover import (
    PowerBalance,
    integrate_battery_wh,
    power_balance,
    wheel_speeds_radps,
)
from sunsync.datasets.scenarios import Scenario
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem
from sunsync.datasets.terrain.attitude import TerrainSlopes
from sunsync.sim.sensors import NOMINAL_BUS_V, SensorModel, SensorState, TrueMotion

FloatArray = NDArray[np.float64]

DT_S = 0.1  # integration step
AXLE_TIME_CONSTANT_S = 3.31  # Table 4: mean fitted time constant of the axle's response
LOOKAHEAD_M = 4.0  # pure-pursuit lookahead (assumed: two axle lengths)
ARRIVAL_M = 0.5  # a wait point or the final goal counts as reached within this distance
# Turning on the spot toward a charge heading: Hyperion cannot pivot, so this stands for the
# short manoeuvre it would drive; at v / R_min = 0.25 / 2.5 m it takes about 30 s per 180 deg.
TURN_RATE_RADPS = 0.1
PASS_M = 3.0  # a wait point passed within this distance counts as reached
# Leaving a stop with the route more than this far off the bow, the rover first turns on
# the spot toward it (the charge-heading stand-in again) rather than loop at the tightest
# axle angle: a plan that faced the Sun for a one-step wait between two drives would
# otherwise cost a ~11 m U-turn loop and ~50 s per wait (devon-2001-long after a 3 h
# delay: 136 such waits, 1.5 km). Pure pursuit's arcs handle smaller angles (assumed).
DEPART_TURN_RAD = np.pi / 4.0
DENSIFY_M = 1.0  # route points are at most this far apart for the follower (< LOOKAHEAD_M)
STATUS_HZ = 2.0  # /bumper and /hardware/status: faster than the 1.5 Hz navigation cycle
HEARTBEAT_HZ = 1.0  # /diagnostics heartbeats and /link
#: On-board processes whose heartbeats /diagnostics carries (Fig. 9's components).
PROCESSES = (
    "state_estimator",
    "stereo_mapper",
    "laser_mapper",
    "navigator",
    "mission_executive",
    "vehicle_controller",
)
# Stand-in: the kinematic world renders no images, so the stereo mapper's valid-pixel
# fraction is drawn from this range (assumed: textured Arctic ground, Sun behind).
STEREO_VALID_RANGE = (0.75, 0.95)


def densify_schedule(
    xy_m: FloatArray,
    speed_mps: FloatArray,
    t_ns: NDArray[np.int64],
    yaw_rad: FloatArray,
    step_m: float,
) -> tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray]:
    """Insert points every `step_m` along each driven segment (times interpolated, the
    segment's speed and heading kept), so that pure pursuit always has a point ahead
    within its lookahead. Waits (zero-length segments) are kept as they are."""
    d = np.hypot(*np.diff(xy_m, axis=0).T)
    parts = np.maximum(np.ceil(d / step_m).astype(np.int64), 1)
    seg = np.repeat(np.arange(len(d)), parts)
    frac = (np.arange(parts.sum()) - np.repeat(np.cumsum(parts) - parts, parts)) / np.repeat(
        parts, parts
    )
    xy = xy_m[seg] + frac[:, None] * (xy_m[seg + 1] - xy_m[seg])
    t = t_ns[seg] + np.round(frac * (t_ns[seg + 1] - t_ns[seg])).astype(np.int64)
    head = np.where(
        speed_mps[seg] > 0, np.arctan2(*(xy_m[seg + 1] - xy_m[seg]).T[::-1]), yaw_rad[seg]
    )
    return (
        np.vstack([xy, xy_m[-1:]]),
        np.concatenate([speed_mps[seg], speed_mps[-1:]]),
        np.concatenate([t, t_ns[-1:]]),
        np.concatenate([head, yaw_rad[-1:]]),
    )


@dataclass
class _FollowState:
    x_m: float
    y_m: float
    yaw_rad: float
    axle_rad: float
    path_index: int
    done: bool = False
    speed_mps: float = 0.0  # at the last step: 0 while standing (waits, holds, turns)


@njit(cache=True)
def _follow(
    path_xy: FloatArray,
    path_speed: FloatArray,
    path_t_s: FloatArray,
    path_yaw: FloatArray,
    t_s: float,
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
    turn_rate: float,
    hold: bool,
    v_prev: float,
    depart_turn: float,
) -> tuple[FloatArray, int, bool]:
    """Integrate n_steps of the schedule: pure pursuit along the route at each sample's
    speed; at a sample whose speed is 0 (wait or charge) stand until the plan's time for
    the next sample, turning in place toward that sample's heading at `turn_rate`. With
    `hold` (power cut) stand still. Leaving a stop (`v_prev`, the speed at the step before,
    is 0) with the pursuit target more than `depart_turn` off the bow, turn on the spot
    toward it first. Returns rows (x, y, yaw, axle, axle_desired, speed,
    yaw_rate, path_index) after each step, the path index reached, and whether the end was."""
    out = np.empty((n_steps, 8))
    n = path_xy.shape[0]
    done = False
    for k in range(n_steps):
        t_s += dt
        v = 0.0
        yaw_rate = 0.0
        desired = axle
        waiting = path_speed[idx] == 0.0 and idx < n - 1
        if waiting and t_s >= path_t_s[idx + 1]:
            idx += 1  # the wait is over
            waiting = path_speed[idx] == 0.0 and idx < n - 1
        if not done and not hold and waiting:
            # turning on the spot pivots about the rear axle's centre (its wheels
            # counter-rotate), so base_link, L/2 ahead, swings sideways
            err = (path_yaw[idx] - yaw + np.pi) % (2.0 * np.pi) - np.pi
            yaw_rate = max(-turn_rate, min(turn_rate, err / dt))
            vy = yaw_rate * axle_sep / 2.0
            x -= vy * np.sin(yaw) * dt
            y += vy * np.cos(yaw) * dt
            yaw += yaw_rate * dt
        elif not done and not hold:
            # progress: nearest path point ahead, never past the next wait sample
            best = idx
            best_d = 1e18
            for j in range(idx, min(idx + 40, n)):
                d = (path_xy[j, 0] - x) ** 2 + (path_xy[j, 1] - y) ** 2
                if d < best_d:
                    best_d = d
                    best = j
                if path_speed[j] == 0.0:
                    break
            idx = best
            stop = n - 1  # the route's end, or the next wait, is where pursuit aims last
            for j in range(idx, n):
                if path_speed[j] == 0.0:
                    stop = j
                    break
            target = stop
            for j in range(idx, stop + 1):
                if (path_xy[j, 0] - x) ** 2 + (path_xy[j, 1] - y) ** 2 >= lookahead * lookahead:
                    target = j
                    break
            dxs = path_xy[stop, 0] - x
            dys = path_xy[stop, 1] - y
            d2 = dxs * dxs + dys * dys
            behind = dxs * np.cos(yaw) + dys * np.sin(yaw) < 0.0
            # reached: close enough, or near and already passed (an articulated rover
            # cannot always turn tightly enough to touch a point: it would orbit it)
            if target == stop and (d2 < arrival * arrival or (behind and d2 < PASS_M * PASS_M)):
                idx = stop  # arrived at a wait (or at the end)
                if stop == n - 1:
                    done = True
            else:
                tx = path_xy[target, 0] - x
                ty = path_xy[target, 1] - y
                alpha = (np.arctan2(ty, tx) - yaw + np.pi) % (2.0 * np.pi) - np.pi
                standing = v_prev == 0.0
                v = path_speed[min(idx, n - 2)]
                if standing and abs(alpha) > depart_turn:
                    # leaving a stop (a wait or charge that faced the Sun, a hold) with the
                    # route well off the bow: turn on the spot toward it, the same stand-in
                    # manoeuvre as turning into the charge heading, instead of driving a
                    # U-turn loop at the tightest axle angle
                    v = 0.0
                    yaw_rate = max(-turn_rate, min(turn_rate, alpha / dt))
                    vy = yaw_rate * axle_sep / 2.0
                    x -= vy * np.sin(yaw) * dt
                    y += vy * np.cos(yaw) * dt
                    yaw += yaw_rate * dt
                else:
                    if np.cos(alpha) < 0.0:
                        # the target is behind (a route doubling back after a charge faced
                        # the other way): pure pursuit's sin(alpha) vanishes at alpha = pi,
                        # which would drive straight away from the route, so turn toward
                        # the target as tightly as the axle allows
                        desired = max_axle if alpha >= 0.0 else -max_axle
                    else:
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
        out[k, 7] = idx
        v_prev = v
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
class _PowerSeries:
    t_ns: NDArray[np.int64]  # the whole seconds of a chunk
    index: NDArray[np.intp]  # into the chunk's integration steps
    balance: PowerBalance
    energy_wh: FloatArray
    sun_enu: FloatArray

    def head(self, n: int) -> _PowerSeries:
        b = self.balance
        return _PowerSeries(
            self.t_ns[:n],
            self.index[:n],
            PowerBalance(b.solar_w[:n], b.locomotion_w[:n], b.load_w[:n], b.battery_w[:n]),
            self.energy_wh[:n],
            self.sun_enu[:n],
        )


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
        path_t_ns: NDArray[np.int64],
        path_yaw_rad: FloatArray,
        sun: SunTable,
        rng: np.random.Generator,
        lighting: LightingMaps | None = None,
        timeline: Timeline | None = None,
    ) -> None:
        """Follow a schedule: the route's samples with their times, speeds and headings
        (speed 0 marks a wait or charge until the next sample's time). The mission starts
        at the first sample's time. With `lighting`, terrain shadows (where and while the
        maps cover) remove the direct beam from the true panel power. With `timeline`,
        its delays hold the rover in place and its faults are applied to the records."""
        self.scenario = scenario
        self.dem = dem
        self.start_ns = int(path_t_ns[0])
        self.timeline = timeline or Timeline()
        self._boundaries_ns = self.start_ns + np.round(
            np.asarray(self.timeline.boundaries_s(), dtype=np.float64) * 1e9
        ).astype(np.int64)
        self.stopped = False  # the robot's emergency stop (its health monitor sets it)
        self._set_schedule(path_xy_m, path_speed_mps, path_t_ns, path_yaw_rad)
        self.sun = sun
        self.lighting = lighting
        self.slopes = TerrainSlopes.of(dem)
        self.frame = EnuFrame(
            scenario.site.body,
            scenario.site.latitude_deg,
            scenario.site.longitude_deg,
            scenario.site.elevation_m,
        )
        self.sensors = SensorModel(scenario, self.frame, rng)
        # the status records draw from their own stream, leaving the sensors' as they were
        self.status_rng = rng.spawn(1)[0]
        d0 = self.path_xy_m[min(5, len(self.path_xy_m) - 1)] - self.path_xy_m[0]
        self.state = _FollowState(
            float(self.path_xy_m[0, 0]),
            float(self.path_xy_m[0, 1]),
            float(np.arctan2(d0[1], d0[0])),
            0.0,
            0,
        )
        self.sensor_state = SensorState.start()
        self.t_ns = self.start_ns
        self.last_power_ns = self.start_ns
        self.energy_wh = scenario.rover.battery.capacity_wh  # starts full
        self.browned_out = False  # battery emptied: the drive is off until it recovers to reserve
        self.truth = TruthLog()

    def _set_schedule(
        self,
        path_xy_m: FloatArray,
        path_speed_mps: FloatArray,
        path_t_ns: NDArray[np.int64],
        path_yaw_rad: FloatArray,
    ) -> None:
        path_xy_m, path_speed_mps, path_t_ns, path_yaw_rad = densify_schedule(
            np.asarray(path_xy_m, dtype=np.float64),
            np.asarray(path_speed_mps, dtype=np.float64),
            np.asarray(path_t_ns, dtype=np.int64),
            np.asarray(path_yaw_rad, dtype=np.float64),
            DENSIFY_M,
        )
        self.path_xy_m = np.ascontiguousarray(path_xy_m, dtype=np.float64)
        self.path_speed_mps = np.ascontiguousarray(path_speed_mps, dtype=np.float64)
        self.path_t_s = np.ascontiguousarray((np.asarray(path_t_ns) - self.start_ns) / 1e9)
        self.path_yaw_rad = np.ascontiguousarray(path_yaw_rad, dtype=np.float64)

    def follow(
        self,
        path_xy_m: FloatArray,
        path_speed_mps: FloatArray,
        path_t_ns: NDArray[np.int64],
        path_yaw_rad: FloatArray,
    ) -> None:
        """Follow a new schedule (a replan) from where the rover is now."""
        self._set_schedule(path_xy_m, path_speed_mps, path_t_ns, path_yaw_rad)
        self.state = dataclasses.replace(self.state, path_index=0, done=False)

    @property
    def done(self) -> bool:
        return self.state.done

    def step(self, duration_s: float) -> Chunk:
        """Advance up to `duration_s` of mission time: less if the final goal is reached,
        if the battery runs empty (the drive browns out) or recovers to reserve, or at the
        next start or end of an injected delay or fault (a step is wholly one or the other)."""
        sc = self.scenario
        geom = sc.rover.geometry
        ahead = self._boundaries_ns[self._boundaries_ns > self.t_ns]
        if ahead.size:
            duration_s = min(duration_s, (int(ahead[0]) - self.t_ns) / 1e9)
        n = max(round(duration_s / DT_S), 1)
        s = self.state
        mission_s = (self.t_ns - self.start_ns) / 1e9
        faults = self.timeline.faults_at(mission_s)
        hold = self.browned_out or self.stopped or self.timeline.held_at(mission_s)
        rows, _, done = _follow(
            self.path_xy_m,
            self.path_speed_mps,
            self.path_t_s,
            self.path_yaw_rad,
            (self.t_ns - self.start_ns) / 1e9,
            s.x_m,
            s.y_m,
            s.yaw_rad,
            s.axle_rad,
            s.path_index,
            n,
            DT_S,
            geom.axle_separation_m,
            geom.max_axle_angle_rad,
            LOOKAHEAD_M,
            AXLE_TIME_CONSTANT_S,
            ARRIVAL_M,
            TURN_RATE_RADPS,
            hold,
            s.speed_mps,
            DEPART_TURN_RAD,
        )
        if done:  # keep the steps up to and including arrival at the route's end
            last = len(self.path_xy_m) - 1
            arrived = np.flatnonzero((rows[:, 7] == last) & (rows[:, 5] == 0.0))
            rows = rows[: int(arrived[0]) + 1] if arrived.size else rows
        t = self.t_ns + np.round(np.arange(1, len(rows) + 1) * DT_S * 1e9).astype(np.int64)
        motion = self._true_motion(t, rows)
        power = self._power(motion)
        cut = self._power_event(power.energy_wh)
        if cut is not None:
            keep = int(np.searchsorted(t, power.t_ns[cut], side="right"))
            rows, t, done = rows[:keep], t[:keep], False
            motion = self._true_motion(t, rows)
            power = power.head(cut + 1)
            self.browned_out = not self.browned_out
        self.state = _FollowState(
            float(rows[-1, 0]),
            float(rows[-1, 1]),
            float(rows[-1, 2]),
            float(rows[-1, 3]),
            int(rows[-1, 7]),
            done,
            float(rows[-1, 5]),
        )
        self.t_ns = int(t[-1])
        if power.t_ns.size:  # a step shorter than a second may hold no 1 Hz sample
            self.energy_wh = float(power.energy_wh[-1])
            self.last_power_ns = int(power.t_ns[-1])
        self._log(motion, power)
        records = self.sensors.records(motion, self.sensor_state)
        records += self.sensors.power_records(power.t_ns, power.balance, power.energy_wh)
        records += self._status_records(motion.t_ns, power)
        return Chunk(self.t_ns, apply_faults(records, faults), bool(np.any(rows[:, 5] > 0.0)))

    def _status_records(
        self, t_ns: NDArray[np.int64], power: _PowerSeries
    ) -> list[tuple[str, object]]:
        """Nominal safety and process status: the laser bumper (clear: no rocks here), the
        hardware status (motor currents from the true locomotion power), the comm link
        (up) and each process's heartbeat; injected faults then change these records."""
        out: list[tuple[str, object]] = []
        fast = t_ns[t_ns % round(1e9 / STATUS_HZ) == 0]
        if power.t_ns.size:
            k = np.clip(np.searchsorted(power.t_ns, fast, side="right") - 1, 0, power.t_ns.size - 1)
            amps = power.balance.locomotion_w[k] / 4.0 / NOMINAL_BUS_V
        else:
            amps = np.zeros(fast.size)
        for t, a in zip(fast.tolist(), amps.tolist(), strict=True):
            out.append(("/bumper", BumperEvent(t, "front_axle", False, None, None)))
            out.append(("/hardware/status", HardwareStatus(t, False, (True,) * 4, (a,) * 4, ())))
        slow = t_ns[t_ns % round(1e9 / HEARTBEAT_HZ) == 0]
        valid = self.status_rng.uniform(*STEREO_VALID_RANGE, slow.size)
        for t, v in zip(slow.tolist(), valid.tolist(), strict=True):
            out.append(("/link", LinkState(t, True)))
            statuses = tuple(
                DiagnosticStatus(
                    p,
                    0,
                    "ok",
                    "hyperion",
                    (("heartbeat_ns", str(t)), ("stereo_valid_fraction", f"{v:.3f}"))
                    if p == "stereo_mapper"
                    else (("heartbeat_ns", str(t)),),
                )
                for p in PROCESSES
            )
            out.append(("/diagnostics", Diagnostics(t, statuses)))
        return out

    def _power_event(self, energy_wh: FloatArray) -> int | None:
        """Index of the 1 Hz sample where the battery runs empty and the low-voltage
        disconnect drops every load (the rover halts), or, when disconnected, where the
        battery is back at reserve and the loads reconnect."""
        if self.browned_out:
            hit = np.flatnonzero(energy_wh >= self.scenario.rover.battery.reserve_wh)
        else:
            hit = np.flatnonzero(energy_wh <= 0.0)
        return int(hit[0]) if hit.size else None

    def run(self, until_ns: int, chunk_s: float = 600.0) -> Iterator[Chunk]:
        """Chunks until the final goal is reached or mission time reaches `until_ns`."""
        while not self.done and self.t_ns < until_ns:
            yield self.step(min(chunk_s, (until_ns - self.t_ns) / 1e9))

    def _true_motion(self, t: NDArray[np.int64], rows: FloatArray) -> TrueMotion:
        x, y, yaw = rows[:, 0], rows[:, 1], rows[:, 2]
        along, across = self.slopes.along_across_rad(x, y, yaw)
        z = self.dem.elevation_at(x, y)
        geom = self.scenario.rover.geometry
        wheels = wheel_speeds_radps(rows[:, 5], rows[:, 3], rows[:, 3], geom)
        # turning on the spot (charge headings): the wheels counter-rotate
        spin = np.where(rows[:, 5] == 0.0, rows[:, 6], 0.0) * geom.track_width_m / 2
        wheels = wheels + (spin / geom.wheel_radius_m)[:, None] * np.array([-1.0, 1.0, -1.0, 1.0])
        return TrueMotion(
            t_ns=t,
            dt_s=DT_S,
            x_m=x,
            y_m=y,
            z_m=np.nan_to_num(z),
            yaw_rad=yaw,
            pitch_rad=-along,
            roll_rad=across,
            slope_along_rad=along,
            slope_across_rad=across,
            axle_rad=rows[:, 3],
            speed_mps=rows[:, 5],
            yaw_rate_radps=rows[:, 6],
            wheel_radps=wheels,
        )

    def _power(self, m: TrueMotion) -> _PowerSeries:
        """True power at 1 Hz: the scenario's true environment through the shared equations."""
        sc = self.scenario
        env = sc.true
        one_hz = np.flatnonzero(np.diff(m.t_ns // 1_000_000_000, prepend=-1) > 0)
        one_hz = one_hz[m.t_ns[one_hz] % 1_000_000_000 == 0]
        t = m.t_ns[one_hz]
        sun = self.sun.at(t)
        if self.lighting is not None:
            xy = np.column_stack([m.x_m[one_hz], m.y_m[one_hz]])
            covered = (t >= self.lighting.t_ns[0]) & (t <= self.lighting.t_ns[-1])
            sun = sun.shadowed(covered & self.lighting.shadowed_at(self.dem, t, xy))
        bal = power_balance(
            sc.rover,
            flux_scale=env.flux_scale,
            rolling_resistance=env.rolling_resistance,
            conversion_efficiency=env.power_conversion_efficiency,
            gravity_mps2=BODY_CONSTANTS[sc.site.body].gravity_mps2,
            sun_enu=sun.sun_enu,
            direct_normal_w_m2=sun.direct_normal_w_m2,
            diffuse_horizontal_w_m2=sun.diffuse_horizontal_w_m2,
            yaw_rad=m.yaw_rad[one_hz],
            pitch_rad=m.pitch_rad[one_hz],
            roll_rad=m.roll_rad[one_hz],
            speed_mps=m.speed_mps[one_hz],
            slope_along_rad=m.slope_along_rad[one_hz],
            slope_across_rad=m.slope_across_rad[one_hz],
        )
        if self.browned_out:  # the low-voltage disconnect has dropped every load
            zero = np.zeros_like(bal.load_w)
            bal = PowerBalance(
                bal.solar_w, zero, zero, bal.solar_w * env.power_conversion_efficiency
            )
        dt_s = np.diff(np.concatenate([[self.last_power_ns], t])) / 1e9
        energy = integrate_battery_wh(self.energy_wh, bal.battery_w, dt_s, sc.rover.battery)
        return _PowerSeries(t, one_hz, bal, energy, sun.sun_enu)

    def _log(self, m: TrueMotion, p: _PowerSeries) -> None:
        log = self.truth
        i = p.index
        log.t_ns.append(p.t_ns)
        log.xyz_m.append(np.column_stack([m.x_m[i], m.y_m[i], m.z_m[i]]))
        log.yaw_rad.append(m.yaw_rad[i])
        log.speed_mps.append(m.speed_mps[i])
        log.energy_wh.append(p.energy_wh)
        log.solar_w.append(p.balance.solar_w)
        log.load_w.append(p.balance.load_w)
        log.sun_enu.append(p.sun_enu)
