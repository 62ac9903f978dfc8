"""`sunsync sim drive`: the physics world driven by the steering controller on a
fixed sequence of arcs, recorded to a bag.

The app wires the robot's controller (`navigation.control`, Fig. 6) to the world
(`sim.physics_world`): every control period the controller reads the axle
encoder (true angle plus the scenario's encoder noise) and sets the four wheel
speeds; the world steps its physics; the sensor models
(`sim.physics_sensors`) turn the true state into the contract's records. The
laser scans at `laser_rate_hz`; the stereo pair renders at `stereo_rate_hz`
(off when 0) over a ray-casting scene of the loaded tiles, in a worker process
(`sim.stereo_worker`) while the physics runs ahead; a chunk's records are written
once its frames are back, in the order an in-process renderer would write them.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from sunsync.datasets.bags import PROFILES, BagWriter
from sunsync.datasets.errors import DriveCommandError
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import (
    Clock,
    CmdArc,
    Contact,
    GnssFix,
    JointStates,
    Odometry,
    TfMessage,
    TransformStamped,
)
from sunsync.datasets.rover import RoverGeometry, body_twist, robot_curvature_1pm
from sunsync.datasets.scenarios import Scenario, load_terrain
from sunsync.localization.wheel_odometry import twist_covariances
from sunsync.navigation.control import SteeringCommand, SteeringController
from sunsync.sim.camera import StereoRig, camera_static_transforms
from sunsync.sim.hyperion import LASER_MOUNT_M
from sunsync.sim.physics_sensors import (
    PhysicsSensorConfig,
    PhysicsSensors,
    hold_index,
    truth_from_states,
)
from sunsync.sim.physics_world import PhysicsWorld, WorldState
from sunsync.sim.sensors import GNSS_FRAME
from sunsync.sim.stereo_worker import StereoWorker
from sunsync.sim.tiles import TileSpec

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]
ZERO36 = (0.0,) * 36
CHUNK_S = 1.0  # records are produced and written once per simulated second
# A chunk is written once its stereo frames are back from the worker; up to this many
# chunks wait, so the physics runs ahead while the worker renders.
STEREO_LAG_CHUNKS = 4
# The dGPS antenna in base_link (assumed; section 2.8 names the Novatel receiver and
# its two antennae, not where they sit): on a mast above base_link (so the arc it
# traces is R_robot's), ~1.9 m above the ground. The fix is of the antenna, so the roll
# and pitch over rocks swing it, as on the real rover.
GNSS_ANTENNA_M = (0.0, 0.0, 1.6)


@dataclass(frozen=True)
class DriveLeg:
    """One fixed command: R_robot (m, positive left, inf straight), speed, duration."""

    arc_radius_m: float
    speed_mps: float
    duration_s: float


@dataclass(frozen=True)
class DriveOptions:
    laser_rate_hz: float = 5.0
    stereo_rate_hz: float = 0.0  # 0: no stereo
    stereo_size_px: tuple[int, int] = (320, 240)
    start_yaw_rad: float = 0.0
    tiles: TileSpec = field(default_factory=TileSpec)
    power: bool = False  # integrate the power-system truth (sim.power_truth) at 1 Hz


@dataclass
class DriveTrace:
    """What a drive produced, for the characterisation and the summary."""

    t_ns: NDArray[np.int64]  # control ticks
    axle_yaw_rad: FloatArray  # true, at the control ticks
    position_m: FloatArray  # (N, 3) true base_link
    leg_index: NDArray[np.intp]
    gnss_t_ns: NDArray[np.int64]
    gnss_enu_m: FloatArray  # (M, 3) the dGPS fixes back in map (drop-outs left out)
    collisions: int
    contacts: list[Contact]  # the collisions, as recorded
    tile_loads: int
    wall_s: float  # world construction included
    setup_s: float  # world construction (tiles, rocks, rover settling)
    stereo_ms: list[float]
    scans: int


class WheelOdometry:
    """On-board dead reckoning in `odom` from `/joint_states` (encoder angles and the
    axle encoder) through `datasets.rover.body_twist`, midpoint heading; its twist
    covariance is `localization.wheel_odometry`'s slip model."""

    def __init__(self, geometry: RoverGeometry) -> None:
        self.geometry = geometry
        self.xy_yaw = np.zeros(3)
        self.last: JointStates | None = None

    def update(self, js: JointStates) -> Odometry | None:
        last, self.last = self.last, js
        if last is None:
            return None
        dt = (js.t_ns - last.t_ns) / 1e9
        w = (np.array(js.positions[:4]) - np.array(last.positions[:4])) / dt
        vx, vy, wz = (float(a) for a in body_twist(w, js.positions[4], self.geometry))
        x, y, yaw = self.xy_yaw
        mid = yaw + wz * dt / 2
        x += (vx * np.cos(mid) - vy * np.sin(mid)) * dt
        y += (vx * np.sin(mid) + vy * np.cos(mid)) * dt
        yaw += wz * dt
        self.xy_yaw = np.array([x, y, yaw])
        q = (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))
        return Odometry(
            js.t_ns,
            "odom",
            "base_link",
            (x, y, 0.0),
            q,
            (vx, vy, 0.0),
            (0.0, 0.0, wz),
            ZERO36,
            tuple(float(v) for v in twist_covariances(vx, self.geometry)[0].ravel()),
        )


def _quat_wxyz(R: Rotation) -> tuple[float, float, float, float]:
    q = R.as_quat(scalar_first=True)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def static_transforms(world: PhysicsWorld, t_ns: int, rig: StereoRig | None = None) -> TfMessage:
    """The rover's fixed frames, for /tf_static: front_axle -> laser (the mast mount,
    pitched down), base_link -> gnss (the antenna, whose lever arm a bag's fusion needs)
    and front_axle -> the stereo optical frames (`rig`'s; the default rig's if None:
    the resolution does not move them)."""
    R = Rotation.from_euler("y", world.laser.pitch_down_rad)
    level = (1.0, 0.0, 0.0, 0.0)
    return TfMessage(
        (
            TransformStamped(
                t_ns, "front_axle", world.laser.frame_id, LASER_MOUNT_M, _quat_wxyz(R)
            ),
            TransformStamped(t_ns, "base_link", GNSS_FRAME, GNSS_ANTENNA_M, level),
            *camera_static_transforms(StereoRig() if rig is None else rig, t_ns),
        )
    )


def state_records(world: PhysicsWorld, s: WorldState, odom: Odometry | None) -> Records:
    """/tf (odom -> base_link from wheel odometry, base_link -> front_axle from the
    true axle joints) and /ground_truth/odometry for one true state."""
    half = world.scenario.rover.geometry.axle_separation_m / 2
    axle = Rotation.from_euler("ZX", [s.axle_yaw_rad, s.axle_roll_rad])
    tfs = [TransformStamped(s.t_ns, "base_link", "front_axle", (half, 0.0, 0.0), _quat_wxyz(axle))]
    if odom is not None:
        tfs.insert(
            0, TransformStamped(s.t_ns, "odom", "base_link", odom.position_m, odom.quat_wxyz)
        )
    R = Rotation.from_quat(s.quat_wxyz, scalar_first=True)
    truth = Odometry(
        s.t_ns,
        "map",
        "base_link",
        (float(s.position_m[0]), float(s.position_m[1]), float(s.position_m[2])),
        _quat_wxyz(R),
        tuple(float(v) for v in R.inv().apply(s.linear_velocity_mps)),  # type: ignore[arg-type]
        tuple(float(v) for v in R.inv().apply(s.angular_velocity_radps)),  # type: ignore[arg-type]
        ZERO36,
        ZERO36,
    )
    out: Records = [("/tf", TfMessage(tuple(tfs))), ("/ground_truth/odometry", truth)]
    if odom is not None:
        out.append(("/wheel_odom", odom))
    return out


def run_drive(
    scenario: Scenario,
    legs: Sequence[DriveLeg],
    seed: int,
    options: DriveOptions | None = None,
    bag: BagWriter | None = None,
    progress: Callable[[float], None] | None = None,
    gain_radps_per_rad: float | None = None,
) -> DriveTrace:
    """Drive `legs` one after the other from the scenario's start; records go to
    `bag` when given. `progress` is called with simulated seconds after each chunk."""
    opts = DriveOptions() if options is None else options
    rng = np.random.default_rng(seed)
    sensor_rng, axle_rng = rng.spawn(2)
    wall0 = time.perf_counter()
    dem = load_terrain(scenario).dem
    # the stereo worker starts first: it imports the renderer while the world is built
    stereo = (
        StereoWorker(dem, opts.tiles, seed, opts.stereo_size_px, seed)
        if opts.stereo_rate_hz > 0
        else None
    )
    try:
        world = PhysicsWorld(
            scenario, seed, start_yaw_rad=opts.start_yaw_rad, tiles=opts.tiles, dem=dem
        )
        try:
            return _drive(
                world,
                scenario,
                legs,
                opts,
                bag,
                progress,
                sensor_rng,
                axle_rng,
                gain_radps_per_rad,
                wall0,
                stereo,
            )
        finally:
            world.close()
    finally:
        if stereo is not None:
            stereo.close()


def _drive(
    world: PhysicsWorld,
    scenario: Scenario,
    legs: Sequence[DriveLeg],
    opts: DriveOptions,
    bag: BagWriter | None,
    progress: Callable[[float], None] | None,
    sensor_rng: np.random.Generator,
    axle_rng: np.random.Generator,
    gain: float | None,
    wall0: float,
    stereo: StereoWorker | None,
) -> DriveTrace:
    setup_s = time.perf_counter() - wall0
    geom = scenario.rover.geometry
    ctl = (
        SteeringController(geom)
        if gain is None
        else SteeringController(geom, gain_radps_per_rad=gain)
    )
    site = scenario.site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    config = PhysicsSensorConfig.from_scenario(scenario, gnss_antenna_xyz_m=GNSS_ANTENNA_M)
    sensors = PhysicsSensors(config, frame, sensor_rng, world.t_ns)
    odometry = WheelOdometry(geom)
    if stereo is not None:
        stereo.attach(world)
    power = _power_truth(scenario, world.t_ns, legs) if opts.power else None
    sun_enu = np.array([0.5, -0.5, 0.3]) / np.linalg.norm([0.5, -0.5, 0.3])  # fixed, for images
    control_dt = 1.0 / ctl.rate_hz
    tick_ns = round(control_dt * 1e9)
    ticks_per_chunk = round(CHUNK_S / control_dt)
    laser_period = round(1e9 / opts.laser_rate_hz)
    stereo_period = round(1e9 / opts.stereo_rate_hz) if stereo else 0
    t0 = world.t_ns
    log_t: list[int] = []
    log_axle: list[float] = []
    log_pos: list[FloatArray] = []
    log_leg: list[int] = []
    gnss: list[GnssFix] = []
    contacts: list[Contact] = []
    scans = 0
    write = _writer(bag)
    # chunks whose stereo frames are still rendering: (records, where each frame goes)
    held: deque[tuple[Records, list[int]]] = deque()
    write(
        [
            ("/tf_static", static_transforms(world, t0)),
            ("/ground_truth/rocks", world.rock_records()),
        ]
    )
    loads = world.tiles.loads
    previous: WorldState | None = None
    now: WorldState | None = None  # the last step's state: the next tick's, unread again
    for index, leg in enumerate(legs):
        command = SteeringCommand(leg.arc_radius_m, leg.speed_mps)
        n_ticks = round(leg.duration_s / control_dt)
        for chunk_start in range(0, n_ticks, ticks_per_chunk):
            states: list[WorldState] = []
            out: Records = []
            frames: list[int] = []
            for _ in range(min(ticks_per_chunk, n_ticks - chunk_start)):
                s = now if now is not None and now.t_ns == world.t_ns else world.state()
                measured = s.axle_yaw_rad + scenario.sensors.axle_angle_sigma_rad * float(
                    axle_rng.standard_normal()
                )
                world.set_wheel_speeds(ctl.wheel_speeds_radps(command, measured))
                stepped = world.step(control_dt)
                states += stepped
                now = stepped[-1] if stepped else None
                log_t.append(s.t_ns)
                log_axle.append(s.axle_yaw_rad)
                log_pos.append(s.position_m)
                log_leg.append(index)
                if (world.t_ns - t0) % laser_period < tick_ns:
                    out.append(("/scan", world.laser_scan()))
                    scans += 1
                if stereo is not None and (world.t_ns - t0) % stereo_period < tick_ns:
                    stereo.submit(world.t_ns, sun_enu)
                    frames.append(len(out))
            truth = truth_from_states(states, previous)
            previous = states[-1]
            recs = sensors.records(truth)
            for _, rec in recs:
                if isinstance(rec, JointStates):
                    odom = odometry.update(rec)
                    match = states[max(int(hold_index(truth.t_ns, np.array([rec.t_ns]))[0]), 0)]
                    out += state_records(world, match, odom)
                elif isinstance(rec, GnssFix) and rec.status >= 0:
                    gnss.append(rec)
            out += recs
            if power is not None:
                out += _power_records(power, states)
            out.append(("/clock", Clock(world.t_ns)))
            yaw_rate = 0.0 if np.isinf(leg.arc_radius_m) else leg.speed_mps / leg.arc_radius_m
            out.append(("/cmd_arc", CmdArc(world.t_ns, "base_link", leg.speed_mps, yaw_rate)))
            fresh = world.take_collisions()
            contacts += fresh
            out += [("/ground_truth/collisions", c) for c in fresh]
            if world.tiles.loads != loads:
                loads = world.tiles.loads
                out.append(("/ground_truth/rocks", world.rock_records()))
            held.append((out, frames))
            while held and (stereo is None or len(held) > STEREO_LAG_CHUNKS):
                write(_with_frames(*held.popleft(), stereo))
            if progress is not None:
                progress((world.t_ns - t0) / 1e9)
    while held:
        write(_with_frames(*held.popleft(), stereo))
    enu = (
        frame.to_enu(
            [g.latitude_deg for g in gnss],
            [g.longitude_deg for g in gnss],
            [g.altitude_m for g in gnss],
        )
        if gnss
        else np.zeros((0, 3))
    )
    return DriveTrace(
        t_ns=np.array(log_t, dtype=np.int64),
        axle_yaw_rad=np.array(log_axle),
        position_m=np.array(log_pos).reshape(-1, 3),
        leg_index=np.array(log_leg, dtype=np.intp),
        gnss_t_ns=np.array([g.t_ns for g in gnss], dtype=np.int64),
        gnss_enu_m=np.asarray(enu).reshape(-1, 3),
        collisions=world.collision_count,
        contacts=contacts,
        tile_loads=world.tiles.loads,
        wall_s=time.perf_counter() - wall0,
        setup_s=setup_s,
        stereo_ms=[] if stereo is None else list(stereo.render_ms),
        scans=scans,
    )


def _with_frames(out: Records, frames: list[int], stereo: StereoWorker | None) -> Records:
    """A chunk's records with its stereo frames (in request order) put back where they
    were requested, so the bag is the one an in-process renderer writes."""
    if not frames or stereo is None:
        return out
    merged: Records = []
    start = 0
    for at in frames:
        merged += out[start:at]
        merged += stereo.result()
        start = at
    return merged + out[start:]


def _power_truth(scenario: Scenario, start_ns: int, legs: Sequence[DriveLeg]) -> Any:
    """The two buses' truth over the drive, from the scenario's true environment."""
    from sunsync.datasets.sunlight import Ephemeris
    from sunsync.datasets.sunlight.table import SunTable
    from sunsync.sim.power_truth import PowerTruth

    end_ns = start_ns + round((sum(leg.duration_s for leg in legs) + 60.0) * 1e9)
    sun = SunTable.build(Ephemeris(), scenario.site, start_ns, end_ns)
    return PowerTruth(scenario, sun, start_ns)


def _power_records(power: Any, states: list[WorldState]) -> Records:
    """/power/bus_a, /power/bus_b, /power/telemetry at the whole seconds of a chunk,
    from the wheels' torques and speeds (locomotion) and the pose (panel incidence)."""
    at = [s for s in states if s.t_ns % 1_000_000_000 == 0]
    if not at:
        return []
    series = power.step(
        np.array([s.t_ns for s in at], dtype=np.int64),
        np.array([s.position_m for s in at]),
        np.array([s.quat_wxyz for s in at]),
        np.array([s.wheel_torque_nm for s in at]),
        np.array([s.wheel_radps for s in at]),
    )
    return list(power.records(series))


def _writer(bag: BagWriter | None) -> Callable[[Records], None]:
    def write(records: Records) -> None:
        if bag is None:
            return
        for topic, rec in sorted(records, key=lambda r: _stamp(r[1])):
            bag.write(topic, rec)

    return write


def _stamp(record: object) -> int:
    from sunsync.datasets.bags.convert import bag_stamp_ns

    stamp = bag_stamp_ns(record)
    return 0 if stamp is None else int(stamp)


def check_command(
    scenario: Scenario, arc_radius_m: float, speed_mps: float, duration_s: float
) -> None:
    """Reject a command the rover cannot drive, naming the value and the limit."""
    geom = scenario.rover.geometry
    if not (np.isfinite(duration_s) and duration_s > 0.0):
        raise DriveCommandError(f"--duration-s {duration_s} must be a positive number of seconds")
    if not (np.isfinite(speed_mps) and 0.0 < abs(speed_mps) <= scenario.rover.max_speed_mps):
        raise DriveCommandError(
            f"--speed-mps {speed_mps} must be non-zero and at most the rover's max_speed_mps "
            f"{scenario.rover.max_speed_mps} (Table 1)"
        )
    if np.isnan(arc_radius_m) or (
        np.isfinite(arc_radius_m) and abs(arc_radius_m) <= geom.axle_separation_m / 2
    ):
        raise DriveCommandError(
            f"--arc-radius-m {arc_radius_m} must be 'inf' (straight) or exceed L/2 = "
            f"{geom.axle_separation_m / 2} m in magnitude"
        )
    theta = SteeringController(geom).desired_axle_angle_rad(arc_radius_m)
    if abs(theta) >= geom.max_axle_angle_rad:
        tightest = 1.0 / float(robot_curvature_1pm(geom.max_axle_angle_rad, geom.axle_separation_m))
        raise DriveCommandError(
            f"--arc-radius-m {arc_radius_m} needs an axle angle beyond the "
            f"{np.degrees(geom.max_axle_angle_rad):.0f} deg stop; the tightest arc is "
            f"{tightest:.2f} m"
        )


def sim_drive(
    scenario: Scenario,
    arc_radius_m: float,
    speed_mps: float,
    duration_s: float,
    seed: int,
    out: Path,
    progress: Callable[[float], None] | None = None,
    profile: str = "mission",
) -> dict[str, Any]:
    """Drive one fixed command, record `out/bag`, write `out/summary.json`; returns
    the summary. The fitted figures of the characterisation come with it: the
    track's error about a fitted line (straight) or its fitted radius (arc)."""
    from sunsync.outputs import write_json_atomic
    from sunsync.sim_characterise import arc_radius_fit_m, line_fit_errors_m

    bag_path = out / "bag"
    leg = DriveLeg(arc_radius_m, speed_mps, duration_s)
    with BagWriter(bag_path, profile=PROFILES[profile]) as bag:
        trace = run_drive(
            scenario, [leg], seed, DriveOptions(power=True), bag=bag, progress=progress
        )
    settled = trace.gnss_t_ns >= trace.t_ns[0] + round(15e9)  # past the axle's transient
    xy = trace.gnss_enu_m[settled, :2]
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "seed": seed,
        "arc_radius_m": None if np.isinf(arc_radius_m) else arc_radius_m,
        "speed_mps": speed_mps,
        "duration_s": duration_s,
        "bag": str(bag_path),
        "distance_m": float(np.sum(np.hypot(*np.diff(trace.position_m[:, :2], axis=0).T))),
        "collisions": trace.collisions,
        "tiles_loaded": trace.tile_loads,
        "laser_scans": trace.scans,
        "gnss_fixes": len(trace.gnss_t_ns),
        "wall_s": trace.wall_s,
        "setup_s": trace.setup_s,
        "realtime_factor": duration_s / (trace.wall_s - trace.setup_s),
        "final_axle_yaw_deg": float(np.degrees(trace.axle_yaw_rad[-1])),
    }
    if len(xy) >= 5:
        if np.isinf(arc_radius_m):
            err = line_fit_errors_m(xy)
            summary["track_error_cm_mean"] = float(100 * err.mean())
            summary["track_error_cm_sd"] = float(100 * err.std())
        else:
            fitted = arc_radius_fit_m(xy)
            summary["fitted_radius_m"] = fitted
            summary["radius_error_pct"] = float(
                100 * (fitted - abs(arc_radius_m)) / abs(arc_radius_m)
            )
    write_json_atomic(out / "summary.json", summary)
    return summary
