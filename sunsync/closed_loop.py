"""The navigation cycle in the physics world: the app wires `sim` to the robot stack
(which never imports `sim`) and drives from a start to a goal.

Mission time advances in fixed control ticks (the steering controller's 25 Hz,
`navigation.control`; two physics steps each):

- every tick the controller turns the current arc into wheel speeds from the
  MEASURED axle angle (the yaw encoder: true angle plus the scenario's encoder
  noise, as `sunsync.sim_drive`), and the world steps;
- every 0.2 s (5 Hz) the laser scans and the virtual bumper (`perception.bumper`)
  checks the current arc's stopping envelope: a return inside stops the rover at
  once, and its cell becomes impassable in the navigator's grid;
- at 1.5 Hz of mission time (Table 3) the sensor models publish the records since the
  last cycle (`sim.physics_sensors`: joint states, dGPS, heading, tilt); on-board
  wheel odometry and the iSAM2 fuser turn them into the pose (`sunsync.localization.live_pose`:
  fused keyframe plus odometry since, never ground truth); the stereo pair is rendered
  at the TRUE camera pose (`sim.camera`), and perception
  (`perception.stereo`) puts its points into `map` with the ESTIMATED camera pose
  (fused base_link, measured axle yaw and roll, the mast's extrinsics); the rolling
  traversability map is updated and pasted into the course grid (`sunsync.navigation.course_map`),
  whose changed cells go to D* as one batch, and Table 3's cycle
  (`navigation.cycle`) scores the arcs and picks the next command.

The pair renders in a worker process (`sim.stereo_worker`) while the world steps on,
so a cycle maps the frame taken at the cycle before (with the camera pose estimated
then) and plans from the pose estimated now: the map is one cycle, ~0.2 m of driving,
behind, as on a rover whose perception takes a cycle. A drive's first cycle has no
earlier frame; the rover stands still through it (nothing is driven unseen).

The cycle's compute is measured without stereo (rendering and matching): once as the
cycle's own work (`navigation_cycle`'s `compute_s`: D* update, arcs, choice) and once
with the traversability update and paste. Collisions are the world's (issue 4's rule).
When every arc is blocked the rover backs up at half speed, straight or on an arc
(`navigation.cycle.best_reverse`: the reverse after which the best forward arc scores
least, a three-point turn where a pocket is narrower than its turning circle; the
controller steers backwards with its reverse gain). It backs no farther than it has
driven forward, less what it has backed since and a margin, so that it reverses over
ground it has just crossed (the laser looks forward only; backing up blind caused
collisions in trials). Failing that it backs `backup_m` straight where the cells its
rear enters are passable (`rear_clear`), or it stops (speed 0) and keeps perceiving.
Blocked again within `BLOCKED_AGAIN_M` of an earlier block of the leg, the one reverse
has not got it out: it searches a multi-point turn over seen ground
(`navigation.maneuver`) and drives its segments one after the other, without a
navigation cycle between them (the laser bumper still stops a forward one); a turn
restarts the progress watchdog, `MAX_TURNS` times a leg at most.
After `stuck_cycles` blocked cycles in a row the drive ends as stuck, where the paper's
rover would call its operator; so does a drive that has come no nearer its goal, by
D*'s cost-to-goal on the present map, by `no_progress_m` in `no_progress_s` of driving
(`navigation.watchdog`). D* plans a point
in the grown grid, which can thread gaps that no arc of at least 2.5 m radius can
follow: that is the usual way a drive gets stuck.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from sunsync.closed_loop_result import ClosedLoopResult, heading_errors_rad
from sunsync.course_rocks import add_course_rocks
from sunsync.datasets.bags import BagWriter
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import (
    BumperEvent,
    Clock,
    CmdArc,
    JointStates,
    Odometry,
)
from sunsync.datasets.scenarios import Scenario, load_terrain
from sunsync.localization.live_pose import FusedPose, yaw_of
from sunsync.localization.sensor_set import Extrinsic
from sunsync.navigation.arcs import ArcSet, Footprint, LocalMap
from sunsync.navigation.control import SteeringCommand, SteeringController
from sunsync.navigation.course_map import CourseGrid
from sunsync.navigation.cycle import (
    CYCLE_HZ,
    Pose2D,
    Reverse,
    best_reverse,
    navigation_cycle,
    rear_clear,
)
from sunsync.navigation.dstar import DStarLite
from sunsync.navigation.maneuver import Maneuver, Segment, plan_maneuver
from sunsync.navigation.watchdog import ProgressWatchdog
from sunsync.perception.bumper import BumperParams, bumper_event
from sunsync.perception.stereo import StereoPipeline, stereo_rig
from sunsync.perception.stereo_params import StereoParams
from sunsync.perception.traversability import TraversabilityMap, TraversabilityParams
from sunsync.sim.camera import StereoRig, T_mast_cameras
from sunsync.sim.hyperion import LASER_MOUNT_M
from sunsync.sim.physics_sensors import (
    PhysicsSensorConfig,
    PhysicsSensors,
    hold_index,
    truth_from_states,
)
from sunsync.sim.physics_world import PHYSICS_DT_S, PhysicsWorld, WorldState
from sunsync.sim.rocks import Rocks
from sunsync.sim.stereo_worker import StereoWorker
from sunsync.sim.tiles import TileSpec
from sunsync.sim_drive import (
    GNSS_ANTENNA_M,
    WheelOdometry,
    state_records,
    static_transforms,
)
from sunsync.stereo_match import WorkerMatcher, stereo_pair

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]
TYRE_WIDTH_M = 0.2  # Table 1's 1.8 m overall width less the 1.6 m track (scenario note)
LASER_BLOCK_RADIUS_M = 0.3  # cells around a bumper return made impassable (assumed)
REVERSE_MARGIN_M = 0.5  # forward distance not spent backing up (assumed)
# blocked again this near an earlier block of the leg: one reverse did not get the
# rover out, so search a multi-point turn (`navigation.maneuver`; assumed: about a
# body length)
BLOCKED_AGAIN_M = 3.0
MAX_TURNS = 3  # multi-point turns per leg; each restarts the progress watchdog (assumed)


class LegControl(enum.Enum):
    """What a mission's hook tells the loop at a navigation cycle."""

    DRIVE = "drive"  # navigate on
    HOLD = "hold"  # wheels stopped, no navigation cycle (a stopping fault, a mode)
    END = "end"  # end the drive now (a new plan, a delay, the mission's end)


#: (true states since the last call, every record the loop published since) -> control
CycleHook = Callable[[list["WorldState"], Records], LegControl]


@dataclass(frozen=True)
class ClosedLoopConfig:
    """How one drive runs. Speed is Table 1's 0.3 m/s; the goal counts as reached within
    `goal_radius_m` (assumed: Fig. 24's goal region, a few metres across); the Sun is
    fixed `sun_elevation_deg` up, behind the rover's initial heading (assumed: a course
    is not a mission time, and a Sun ahead would blind the cameras, section 3)."""

    speed_mps: float = 0.3
    goal_radius_m: float = 2.0
    # the paper's 640 x 480 cameras, at which perception's accuracy figures are measured
    # (benchmarks/perception.py); at 320 x 240 a course's map held four times the
    # impassable cells that no rock explains (course 2 at 6.9 %: 961 against 226, 43 % of
    # all impassable cells against 15 %), grown into walls the rover detoured round
    stereo_size_px: tuple[int, int] = (640, 480)
    laser_rate_hz: float = 5.0
    cycle_hz: float = CYCLE_HZ
    map_margin_m: float = 12.0
    clearance_m: float = 0.15  # beyond the half-width, each side (assumed)
    # D*'s extra cost beyond the grown walls: at the wall that of the roughest passable
    # terrain (traversability 1), falling to nothing this far off (assumed; course_map)
    soft_clearance_m: float = 1.5
    soft_clearance_cost: float = 4.0
    impassable_certainty: float = 0.3  # a cell is impassable from this certainty on (assumed)
    # navigation.arcs' radii at these lengths: its 3 and 6 m plus 1.5 m, so that the
    # rover can still creep round an obstacle that closes every longer arc (assumed)
    arc_lengths_m: tuple[float, ...] = (1.5, 3.0, 6.0)
    stuck_cycles: int = 15  # every arc blocked this many cycles in a row: give up (10 s)
    # not this much nearer the goal (D*'s cost-to-goal: metres of free terrain) in this
    # much driving time: stuck too (a rover rocking between a reverse and a forward arc;
    # `navigation.watchdog`). 180 s is 54 m of driving at 0.3 m/s (assumed)
    no_progress_m: float = 2.0
    no_progress_s: float = 180.0
    backup_m: float = 1.0  # straight back when blocked, over ground just driven (assumed)
    backup_max_m: float = 4.0  # the longest reverse looking for a way on (assumed)
    sun_elevation_deg: float = 30.0
    timeout_factor: float = 3.0  # give up after this many times the straight-line time
    timeout_extra_s: float = 60.0
    tiles: TileSpec = field(default_factory=TileSpec)
    traversability: TraversabilityParams = field(default_factory=TraversabilityParams)
    stereo: StereoParams = field(default_factory=StereoParams)
    bumper: BumperParams = field(default_factory=BumperParams)


def body_line(scenario: Scenario) -> Footprint:
    """Hyperion's centre line about base_link (halfway between the axles): axle
    separation plus a wheel diameter long, no width (the course grid is grown by the
    half-width, `cspace_growth_m`)."""
    g = scenario.rover.geometry
    return Footprint(g.axle_separation_m + 2 * g.wheel_radius_m, 0.0)


def half_width_m(scenario: Scenario) -> float:
    """Half of the track plus a tyre: Table 1's 1.8 m overall width."""
    return 0.5 * (scenario.rover.geometry.track_width_m + TYRE_WIDTH_M)


def cspace_growth_m(scenario: Scenario, cfg: ClosedLoopConfig) -> float:
    """How far the course grid grows impassable cells: the half-width plus the
    clearance, less the reach of perception's patches, which already marks the cells
    round an obstacle. Grown by the whole 1.05 m, the walls stood 1.55-1.7 m off the
    boulders of a 20 % course (cells 0.25-0.5 m outside one marked as often as those
    on it; 0.5-0.75 m out, 0.27 against 0.62) and closed gaps the truth way takes."""
    return max(half_width_m(scenario) + cfg.clearance_m - cfg.traversability.patch_reach_m, 0.0)


def T_base_front_axle(half_separation_m: float, yaw_rad: float, roll_rad: float) -> FloatArray:
    """front_axle in base_link: the steering pivot ahead of base_link, yaw then roll."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZX", [yaw_rad, roll_rad]).as_matrix()
    T[:3, 3] = half_separation_m, 0.0, 0.0
    return T


def T_front_axle_laser(pitch_down_rad: float) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("y", pitch_down_rad).as_matrix()
    T[:3, 3] = LASER_MOUNT_M
    return T


def steering_command(cmd: CmdArc) -> SteeringCommand:
    """A `/cmd_arc` (v, v / R) as the controller's (R, v)."""
    if abs(cmd.yaw_rate_radps) < 1e-12 or cmd.speed_mps == 0.0:
        return SteeringCommand(math.inf, cmd.speed_mps)
    return SteeringCommand(cmd.speed_mps / cmd.yaw_rate_radps, cmd.speed_mps)


@dataclass
class _Log:
    t_ns: list[int] = field(default_factory=list)
    xy_yaw: list[tuple[float, float, float]] = field(default_factory=list)
    driving: list[bool] = field(default_factory=list)
    compute_ms: list[float] = field(default_factory=list)
    with_map_ms: list[float] = field(default_factory=list)
    stereo_ms: list[float] = field(default_factory=list)
    pose_err_m: list[float] = field(default_factory=list)
    bumper_stops: int = 0
    blocked: int = 0
    cycles: int = 0


class ClosedLoop:
    """Drives in one physics world: `run` from the world's start to `goal_xy_m`, or a
    mission's legs one after the other with `drive_to`. The world, the sensors, the
    odometry, the fuser and the rolling traversability map persist across legs; the
    course grid and D* are built per leg, spanning the estimated pose and the leg's
    goal. A mission sets `sun_enu` (the ephemeris at mission time), `record_filter`
    (injected faults, applied before the robot sees a record) and `park`s the rover
    between legs."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int,
        start_xy_m: tuple[float, float],
        start_yaw_rad: float,
        goal_xy_m: tuple[float, float],
        config: ClosedLoopConfig | None = None,
        course_rocks: Rocks | None = None,
        bag: BagWriter | None = None,
        start_ns: int | None = None,
    ) -> None:
        """`start_ns`: the world's clock at the start (default: the scenario's start
        window opening, as `sim.physics_world.PhysicsWorld`)."""
        wall0 = time.perf_counter()
        self.cfg = ClosedLoopConfig() if config is None else config
        self.scenario = scenario
        self.goal_xy_m = goal_xy_m
        self.bag = bag
        rng = np.random.default_rng(seed)
        sensor_rng, self.axle_rng = rng.spawn(2)
        dem = load_terrain(scenario).dem
        # started first: the worker imports the renderer while the world is built
        self.camera = StereoWorker(
            dem,
            self.cfg.tiles,
            seed,
            self.cfg.stereo_size_px,
            seed,
            WorkerMatcher(self.cfg.stereo),  # the pair is matched in the worker too
        )
        self.world = PhysicsWorld(
            scenario,
            seed,
            start_xy_m=start_xy_m,
            start_ns=start_ns,
            start_yaw_rad=start_yaw_rad,
            tiles=self.cfg.tiles,
            dem=dem,
        )
        if course_rocks is not None and len(course_rocks):
            add_course_rocks(self.world, course_rocks)
        geom = scenario.rover.geometry
        self.geom = geom
        self.controller = SteeringController(geom)
        site = scenario.site
        frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
        sensor_cfg = PhysicsSensorConfig.from_scenario(scenario, gnss_antenna_xyz_m=GNSS_ANTENNA_M)
        self.sensors = PhysicsSensors(sensor_cfg, frame, sensor_rng, self.world.t_ns)
        self.odometry = WheelOdometry(geom)
        self.pose = FusedPose(frame, {"gnss": Extrinsic(GNSS_ANTENNA_M)})
        self.camera.attach(self.world)
        # the estimated left-camera pose of each frame still rendering, oldest first
        self.frame_poses: collections.deque[FloatArray] = collections.deque()
        width_px, height_px = self.cfg.stereo_size_px
        self.rig = StereoRig(width_px=width_px, height_px=height_px)
        self.T_axle_left = T_mast_cameras(self.rig)[0]
        self.T_axle_laser = T_front_axle_laser(self.world.laser.pitch_down_rad)
        self.pipeline: StereoPipeline | None = None
        tp = self.cfg.traversability
        self.trav = TraversabilityMap(tp, start_xy_m)
        self._plan_leg(start_xy_m, goal_xy_m)
        self.arcs = ArcSet.default(lengths_m=self.cfg.arc_lengths_m)
        self.footprint = body_line(scenario)
        c, s = math.cos(start_yaw_rad), math.sin(start_yaw_rad)
        el = math.radians(self.cfg.sun_elevation_deg)
        self.sun_enu = np.array([-c * math.cos(el), -s * math.cos(el), math.sin(el)])
        self.command = CmdArc(self.world.t_ns, "base_link", 0.0, 0.0)
        self.joint: JointStates | None = None
        self.blocked_run = 0  # consecutive cycles with every arc blocked
        self.backup_until_ns = 0  # no navigation cycle before (a reverse or a turn's segment)
        self.maneuver: collections.deque[Segment] = collections.deque()  # segments left
        self.turning = False  # driving a multi-point turn's segments
        self.blocked_xy: list[tuple[float, float]] = []  # the leg's blocked cycles' poses
        self.watchdog: ProgressWatchdog[tuple[int, int]] = ProgressWatchdog(
            self.cfg.no_progress_m, self.cfg.no_progress_s
        )
        self.turns = 0  # multi-point turns this leg
        self.forward_m = 0.0  # driven forward since the last back-up (estimated)
        self.last_xy: tuple[float, float] | None = None
        self.log = _Log()
        self.record_filter: Callable[[Records], Records] | None = None
        self.collect = False  # keep what is published in `outbox` (a mission's hook)
        self.outbox: Records = []  # published since the hook last took them
        self.stereo_valid_fraction: float | None = None  # of the latest processed frame
        self._previous: WorldState | None = None  # the last state the sensors saw
        self.legs = 0
        self.arrive_m = self.cfg.goal_radius_m  # the leg in progress's arrival distance
        self.wall0 = wall0
        self.setup_s = time.perf_counter() - wall0

    def _plan_leg(self, start_xy_m: tuple[float, float], goal_xy_m: tuple[float, float]) -> None:
        """The course grid spanning start and goal, and D* toward the goal."""
        tp = self.cfg.traversability
        self.goal_xy_m = goal_xy_m
        self.grid = CourseGrid.spanning(
            np.array([start_xy_m, goal_xy_m]),
            self.cfg.map_margin_m,
            tp.cell_m,
            tp.min_cost,
            cspace_growth_m(self.scenario, self.cfg),
            self.cfg.impassable_certainty,
            tp.min_cost + tp.cost_per_traversability,  # the cost at traversability 1
            self.cfg.soft_clearance_m,
            self.cfg.soft_clearance_cost,
        )
        self.dstar = DStarLite(
            self.grid.local_map(goal_xy_m, self.cfg.goal_radius_m).effective_cost(),
            self.grid.cell_of(goal_xy_m),
            self.grid.cell_of(start_xy_m),
            cell_size_m=tp.cell_m,
            c_min=tp.min_cost,
        )

    # --- the loop -----------------------------------------------------------------------

    def run(self, progress: Callable[[float], None] | None = None) -> ClosedLoopResult:
        """Drive until the estimated pose is within the goal radius, or the timeout.
        `progress` gets the fraction of the straight-line distance covered."""
        return self.drive_to(self.goal_xy_m, progress=progress)

    def drive_to(
        self,
        goal_xy_m: tuple[float, float],
        timeout_s: float | None = None,
        progress: Callable[[float], None] | None = None,
        hook: CycleHook | None = None,
        arrive_m: float | None = None,
    ) -> ClosedLoopResult:
        """One leg: drive from where the rover is to `goal_xy_m` until the estimated
        pose is within `arrive_m` of it (default: the goal radius; D* still plans to the
        goal, and only the goal radius about it is free of walls), the rover is stuck,
        `timeout_s` of mission time has passed (default: `timeout_factor` x the
        straight-line time plus `timeout_extra_s`), or `hook` (called at every
        navigation cycle, before it) ends the leg. Every leg after the first builds a
        new course grid and D* from the estimated pose. The result is the leg's
        (collisions count from the world's start)."""
        cfg, w = self.cfg, self.world
        tick_s = 1.0 / self.controller.rate_hz
        tick_ns = round(tick_s * 1e9)
        laser_every = max(round(self.controller.rate_hz / cfg.laser_rate_hz), 1)
        cycle_ns = round(1e9 / cfg.cycle_hz)
        s0 = w.state()
        t0 = s0.t_ns
        self.arrive_m = cfg.goal_radius_m if arrive_m is None else arrive_m
        if self.legs == 0:  # the rocks once: converting ~30k rocks per tile load is slow
            self._write(
                [
                    ("/tf_static", static_transforms(w, t0, self.rig)),
                    ("/ground_truth/rocks", w.rock_records()),
                ]
            )
        else:
            self.wall0, self.setup_s = time.perf_counter(), 0.0
            self.log = _Log()
            self.blocked_run = 0
            T = self.estimated_T_map_base()
            here = (float(T[0, 3]), float(T[1, 3])) if T is not None else self.goal_xy_m
            self._plan_leg(here, goal_xy_m)  # a fresh D* also when retrying a goal
        self.legs += 1
        straight_m = float(np.hypot(*(np.asarray(self.goal_xy_m) - s0.position_m[:2])))
        if timeout_s is None:
            timeout_s = cfg.timeout_factor * straight_m / cfg.speed_mps + cfg.timeout_extra_s
        timeout_ns = round(timeout_s * 1e9)
        pending: list[WorldState] = []
        previous = self._previous
        next_cycle = t0
        tick = 0
        s = s0
        self.watchdog = ProgressWatchdog(cfg.no_progress_m, cfg.no_progress_s)
        self.blocked_xy, self.turns = [], 0
        self._drop_turn()
        ended_by = "timeout"
        while s.t_ns - t0 < timeout_ns:
            if s.t_ns >= next_cycle:
                next_cycle += cycle_ns
                taken = pending
                previous = self._publish(pending, previous)
                pending = []
                control = LegControl.DRIVE if hook is None else hook(taken, self.take_outbox())
                if control is LegControl.END:
                    ended_by = "ended"
                    break
                if control is LegControl.HOLD:
                    self._drop_turn()
                    if self.command.speed_mps != 0.0:
                        self._set_command(CmdArc(s.t_ns, "base_link", 0.0, 0.0))
                elif self._cycle(s):
                    ended_by = "goal"
                    break
                if self.blocked_run >= cfg.stuck_cycles:
                    ended_by = "blocked"
                    break
                if control is LegControl.DRIVE and self._no_progress():
                    ended_by = "no_progress"
                    break
                if progress is not None:
                    left = float(np.hypot(*(np.asarray(self.goal_xy_m) - s.position_m[:2])))
                    progress(min(max(1.0 - left / max(straight_m, 1e-9), 0.0), 1.0))
            self._drive_tick(s, tick_s)
            states = w.step(tick_s)
            pending += states
            s = states[-1]
            tick += 1
            driving = self.command.speed_mps > 0.0
            self.log.t_ns.append(s.t_ns)
            self.log.xy_yaw.append(
                (float(s.position_m[0]), float(s.position_m[1]), float(s.rpy_rad[2]))
            )
            self.log.driving.append(driving)
            if tick % laser_every == 0:
                self._bumper(s)
        self._previous = self._publish(pending, previous)
        if hook is not None and pending:
            hook(pending, self.take_outbox())
        return self._result(ended_by, s, tick_ns)

    def _no_progress(self) -> bool:
        """One driven cycle for the watchdog: the estimated pose's cell, nearness by D*'s
        cost-to-goal on the present map (`navigation.watchdog`)."""
        T = self.estimated_T_map_base()
        if T is None:
            return False
        cell = self.grid.cell_of((float(T[0, 3]), float(T[1, 3])))
        return self.watchdog.update(cell, self.dstar.cost_to_goal, 1.0 / self.cfg.cycle_hz)

    def take_outbox(self) -> Records:
        """The records published since the last call (for the robot's other processes)."""
        out, self.outbox = self.outbox, []
        return out

    def park(self, dt_s: float) -> tuple[WorldState, Records]:
        """Stand still `dt_s` without physics (the world's clock only): the sensors
        publish the held state at their rates, odometry and the fuser take them in.
        Returns the held state and the records (also in the bag)."""
        held = self._held_state()
        self.world.park(dt_s)
        self.command = CmdArc(self.world.t_ns, "base_link", 0.0, 0.0)
        first = dataclasses.replace(held, t_ns=held.t_ns + round(PHYSICS_DT_S * 1e9))
        last = dataclasses.replace(held, t_ns=self.world.t_ns)
        states = [first, last] if last.t_ns > first.t_ns else [last]
        self._previous = self._publish(states, self._previous)
        return last, self.take_outbox()

    def teleop(self, wheel_radps: FloatArray, dt_s: float) -> tuple[list[WorldState], Records]:
        """Monitored teleoperation for `dt_s`: the wheels at the operator's speeds (FL FR
        RL RR, rad/s) at the controller's rate, no navigation cycle and no bumper (its
        warnings are the operator's to heed, section 2.7.1). The sensors publish as
        while driving. Returns the true states and the records."""
        if self.command.speed_mps != 0.0:
            self._set_command(CmdArc(self.world.t_ns, "base_link", 0.0, 0.0))
        tick_s = 1.0 / self.controller.rate_hz
        states: list[WorldState] = []
        for _ in range(max(round(dt_s / tick_s), 1)):
            self.world.set_wheel_speeds(wheel_radps)
            states += self.world.step(tick_s)
        self._previous = self._publish(states, self._previous)
        return states, self.take_outbox()

    def _held_state(self) -> WorldState:
        """The rover at rest where it stands: the true pose and joints, no motion."""
        s = self._previous if self._previous is not None else self.world.state()
        zero3 = np.zeros(3)
        return dataclasses.replace(
            s,
            t_ns=self.world.t_ns,
            linear_velocity_mps=zero3,
            angular_velocity_radps=zero3,
            axle_yaw_rate_radps=0.0,
            wheel_radps=np.zeros(4),
            wheel_torque_nm=np.zeros(4),
        )

    def look(self) -> float | None:
        """One stereo pair rendered and matched where the rover stands, without a
        navigation cycle: the stereo mapper's valid fraction now (a parked rover
        waiting for imagery to return, section 2.8). None before the first pose. A frame
        still rendering is mapped first."""
        T_map_base = self.estimated_T_map_base()
        if T_map_base is None or self.joint is None:
            return self.stereo_valid_fraction
        self._submit_frame(T_map_base, self.joint)
        while self.frame_poses:
            frame, points = self._perceive()
            self.trav.update(points)
            self._record_map(frame, self.world.t_ns)
        return self.stereo_valid_fraction

    def _submit_frame(self, T_map_base: FloatArray, joint: JointStates) -> None:
        """Ask the worker for the pair at the present true pose, and keep the left
        camera's pose estimated now (fused base_link, measured axle yaw and roll, the
        mast's extrinsics) for mapping it."""
        half = self.geom.axle_separation_m / 2
        axle = T_base_front_axle(half, joint.positions[4], joint.positions[5])
        self.camera.submit(self.world.t_ns, self.sun_enu)
        self.frame_poses.append(np.asarray(T_map_base @ axle @ self.T_axle_left))

    def _perceive(self) -> tuple[Records, FloatArray]:
        """The oldest frame in flight (waited for) through stereo, with the camera pose
        estimated when it was taken: its records and its points in map."""
        tic = time.perf_counter()
        records, disparity_px = self.camera.result_with()
        T_cam = self.frame_poses.popleft()
        left, right, left_info, right_info = stereo_pair(records)
        if self.pipeline is None:
            self.pipeline = StereoPipeline(stereo_rig(left_info, right_info), self.cfg.stereo)
        res = self.pipeline.process(left, right, T_cam, disparity_px)
        self.stereo_valid_fraction = res.valid_fraction
        self.log.stereo_ms.append((time.perf_counter() - tic) * 1e3)
        return records, res.points_map_m

    def _record_map(self, frame: Records, t_ns: int, extra: Records | None = None) -> None:
        """A frame's records and the traversability map at `t_ns` to the bag."""
        if self.bag is None:
            return
        trav, cert = self.trav.occupancy_grids(t_ns)
        self._write(
            [
                *((k, v) for k, v in frame if not k.startswith("/ground_truth")),
                ("/traversability", trav),
                ("/traversability/certainty", cert),
                *(extra or []),
            ]
        )

    def estimated_T_map_base(self) -> FloatArray | None:
        """The fused pose now (never ground truth); None before the first keyframe."""
        got = self.pose.current()
        return None if got is None else got[1]

    def _drive_tick(self, s: WorldState, tick_s: float) -> None:
        """The steering controller at its rate, from the measured axle angle (and a
        multi-point turn's next segment once the last one has been driven)."""
        if self.turning and s.t_ns >= self.backup_until_ns:
            if self.maneuver:
                self._next_segment(s.t_ns)
            else:  # the turn is done: stand for the next navigation cycle
                self.turning = False
                self._set_command(CmdArc(s.t_ns, "base_link", 0.0, 0.0))
        cmd = steering_command(self.command)
        if cmd.speed_mps == 0.0:
            self.world.set_wheel_speeds(np.zeros(4))
            return
        sigma = self.scenario.sensors.axle_angle_sigma_rad
        measured = s.axle_yaw_rad + sigma * float(self.axle_rng.standard_normal())
        self.world.set_wheel_speeds(self.controller.wheel_speeds_radps(cmd, measured))

    def _publish(self, pending: list[WorldState], previous: WorldState | None) -> WorldState | None:
        """Sensor records since the last cycle into odometry and the fuser (and the bag)."""
        if not pending:
            return previous
        truth = truth_from_states(pending, previous)
        recs = self._faulty(self.sensors.records(truth))
        out: Records = []
        for _, rec in recs:
            if isinstance(rec, JointStates):
                self.joint = rec
                odom = self.odometry.update(rec)
                if odom is not None:
                    self.pose.add(odom)
                if self.bag is not None:
                    k = max(int(hold_index(truth.t_ns, np.array([rec.t_ns]))[0]), 0)
                    out += state_records(self.world, pending[k], odom)
            else:
                self.pose.add(rec)
        if self.bag is not None:
            fresh = self.world.take_collisions()
            out += recs
            out += [("/ground_truth/collisions", c) for c in fresh]
            out.append(("/clock", Clock(self.world.t_ns)))
            self._write(out)
        return pending[-1]

    def _cycle(self, s: WorldState) -> bool:
        """Table 3 once; True when the estimated pose has reached the goal."""
        log = self.log
        T_map_base = self.estimated_T_map_base()
        if T_map_base is None or self.joint is None or s.t_ns < self.backup_until_ns:
            return False
        x, y, yaw = float(T_map_base[0, 3]), float(T_map_base[1, 3]), yaw_of(T_map_base)
        log.pose_err_m.append(float(np.hypot(x - s.position_m[0], y - s.position_m[1])))
        if math.hypot(self.goal_xy_m[0] - x, self.goal_xy_m[1] - y) <= self.arrive_m:
            self._set_command(CmdArc(s.t_ns, "base_link", 0.0, 0.0))
            return True
        self._submit_frame(T_map_base, self.joint)
        if len(self.frame_poses) == 1:  # a drive's first frame: nothing seen yet
            if self.command.speed_mps != 0.0:
                self._set_command(CmdArc(s.t_ns, "base_link", 0.0, 0.0))
            return False
        frame, points = self._perceive()
        tic = time.perf_counter()
        self.trav.recentre((x, y))
        self.trav.update(points)
        self.grid.paste(self.trav)
        local = self.grid.local_map(self.goal_xy_m, self.cfg.goal_radius_m)
        result = navigation_cycle(
            Pose2D(s.t_ns, x, y, yaw),
            local,
            self.dstar,
            self.arcs,
            self.footprint,
            self.cfg.speed_mps,
            current=self.command,
            # the world stands still while the robot computes, so no latency to predict
            # over (the measured compute time made same-seed drives differ)
            latency_s=0.0,
        )
        log.with_map_ms.append((time.perf_counter() - tic) * 1e3)
        log.compute_ms.append(result.compute_s * 1e3)
        log.cycles += 1
        cmd = result.command
        if self.last_xy is not None and self.command.speed_mps > 0:
            self.forward_m += math.hypot(x - self.last_xy[0], y - self.last_xy[1])
        self.last_xy = (x, y)
        if result.arc_index < 0:
            log.blocked += 1
            self.blocked_run += 1
            again = any(math.dist((x, y), b) < BLOCKED_AGAIN_M for b in self.blocked_xy)
            self.blocked_xy.append((x, y))
            again &= self.turns < MAX_TURNS
            turn = self._plan_turn(local, (x, y, yaw)) if again else None
            rev = None if turn is not None else self._reverse(local, Pose2D(s.t_ns, x, y, yaw))
            if turn is not None:
                self.maneuver.extend(turn.segments)
                self.turning = True
                self.turns += 1
                # a dead end found and being left is progress: out of a pocket the way
                # back retraces the way in, past where the rover had been nearest
                self.watchdog.restart()
                self._next_segment(s.t_ns)
                self._record_map(
                    frame, s.t_ns, [("/localization/odometry", _odometry(s.t_ns, T_map_base))]
                )
                return False
            if rev is not None:  # back over the ground it came by
                back_mps = 0.5 * self.cfg.speed_mps
                cmd = CmdArc(s.t_ns, "base_link", -back_mps, -back_mps * rev.curvature_1pm)
                self.backup_until_ns = s.t_ns + round(rev.length_m / back_mps * 1e9)
                self.forward_m -= rev.length_m
        else:
            self.blocked_run = 0
        self._set_command(cmd)
        self._record_map(frame, s.t_ns, [("/localization/odometry", _odometry(s.t_ns, T_map_base))])
        return False

    def _plan_turn(self, local: LocalMap, pose: tuple[float, float, float]) -> Maneuver | None:
        """A multi-point turn over seen ground toward D*'s way (`navigation.maneuver`);
        D* is already synced to `local` by this cycle's `navigation_cycle`."""
        return plan_maneuver(
            local, self.grid.certainty > 0, self.dstar, pose, self.arcs, self.footprint
        )

    def _drop_turn(self) -> None:
        """Forget the multi-point turn being driven, if any (the segment under way keeps
        its command until the caller sets another)."""
        self.maneuver.clear()
        self.turning = False

    def _next_segment(self, t_ns: int) -> None:
        """Start the turn's next segment: forward at the drive speed, reverse at half,
        no navigation cycle until it has been driven. The ground it covers was driven
        or seen, so the reverse budget starts again after it."""
        seg = self.maneuver.popleft()
        v = -0.5 * self.cfg.speed_mps if seg.reverse else self.cfg.speed_mps
        self._set_command(CmdArc(t_ns, "base_link", v, v * seg.curvature_1pm))
        self.backup_until_ns = t_ns + round(seg.length_m / abs(v) * 1e9)
        self.forward_m, self.last_xy = 0.0, None

    def _reverse(self, local: LocalMap, pose: Pose2D) -> Reverse | None:
        """How to back up when every arc is blocked: no farther than the ground just
        driven forward (less `REVERSE_MARGIN_M`, since a reverse strays from a curved
        forward track), straight or on an arc, the reverse after which the best forward
        arc scores least (`navigation.cycle.best_reverse`), up to `backup_max_m`;
        failing that `backup_m` straight if the budget allows and the ground behind
        is passable (`rear_clear`); else None. (Backed blind, a rover whose map had
        no way on reversed 17 m straight into the rocks it had passed, 7 collisions
        on 20 % course 1.)"""
        budget = self.forward_m - REVERSE_MARGIN_M
        limit = min(budget, self.cfg.backup_max_m)
        rev = best_reverse(local, self.dstar, pose, self.arcs, self.footprint, limit)
        if rev is not None:
            return rev
        if budget >= self.cfg.backup_m and rear_clear(
            local, pose, self.footprint, self.cfg.backup_m
        ):
            return Reverse(0.0, self.cfg.backup_m)
        return None

    def _bumper(self, s: WorldState) -> None:
        """The laser virtual bumper on the current arc; a stop marks the return."""
        cmd = self.command
        if cmd.speed_mps <= 0.0:
            return
        scan = self.world.laser_scan()
        event = bumper_event(scan, cmd.speed_mps, cmd.yaw_rate_radps, self.cfg.bumper)
        _, faulty = self._faulty([("/bumper", event)])[0]
        event = faulty if isinstance(faulty, BumperEvent) else event
        out: Records = [("/scan", scan), ("/bumper", event)]
        if event.stop:
            self.log.bumper_stops += 1
            self._drop_turn()
            self.backup_until_ns = 0
            self._set_command(CmdArc(s.t_ns, "base_link", 0.0, 0.0))
            self._block_return(event)
        self._write(out)

    def _block_return(self, event: BumperEvent) -> None:
        """The bumper's nearest return, through the estimated pose, into the grid."""
        T_map_base = self.estimated_T_map_base()
        r = event.nearest_range_m
        if T_map_base is None or self.joint is None or r is None:
            return
        a = float(event.nearest_bearing_rad or 0.0)
        p_laser = np.array([r * math.cos(a), r * math.sin(a), 0.0, 1.0])
        half = self.geom.axle_separation_m / 2
        T = T_map_base @ T_base_front_axle(half, self.joint.positions[4], self.joint.positions[5])
        p_map = T @ self.T_axle_laser @ p_laser
        # marked as perception marks the cells round an obstacle (`cspace_growth_m`)
        reach_m = self.cfg.traversability.patch_reach_m
        self.grid.block(p_map[None, :2], LASER_BLOCK_RADIUS_M + reach_m)

    def _set_command(self, cmd: CmdArc) -> None:
        self.command = cmd
        self._write([("/cmd_arc", cmd)])

    def _faulty(self, records: Records) -> Records:
        """The records as the injected faults make them (a mission's `record_filter`)."""
        return records if self.record_filter is None else self.record_filter(records)

    def _write(self, records: Records) -> None:
        if self.collect:
            self.outbox += records
        if self.bag is None:
            return
        from sunsync.datasets.bags.convert import bag_stamp_ns

        for topic, rec in sorted(records, key=lambda r: int(bag_stamp_ns(r[1]) or 0)):
            self.bag.write(topic, rec)

    def _result(self, ended_by: str, s: WorldState, tick_ns: int) -> ClosedLoopResult:
        log = self.log
        path = np.asarray(log.xy_yaw, dtype=np.float64).reshape(-1, 3)
        driving = np.asarray(log.driving, dtype=np.bool_)
        errs = np.degrees(heading_errors_rad(path[driving], self.goal_xy_m))
        steps = np.hypot(*np.diff(path[:, :2], axis=0).T) if len(path) > 1 else np.zeros(0)
        final = float(np.hypot(*(np.asarray(self.goal_xy_m) - s.position_m[:2])))
        return ClosedLoopResult(
            reached=ended_by == "goal" and final <= self.arrive_m + 0.5,
            ended_by=ended_by,
            final_distance_m=final,
            collisions=self.world.collision_count,
            bumper_stops=log.bumper_stops,
            blocked_cycles=log.blocked,
            cycles=log.cycles,
            mission_s=len(path) * tick_ns / 1e9,
            driving_s=float(driving.sum()) * tick_ns / 1e9,
            distance_m=float(steps.sum()),
            heading_error_deg=float(statistics.fmean(errs)) if errs.size else 0.0,
            heading_errors_deg=errs,
            cycle_compute_ms=np.asarray(log.compute_ms),
            cycle_with_map_ms=np.asarray(log.with_map_ms),
            stereo_ms=np.asarray(log.stereo_ms),
            pose_error_m=np.asarray(log.pose_err_m),
            path_xy_m=path[:, :2],
            setup_s=self.setup_s,
            wall_s=time.perf_counter() - self.wall0,
        )

    def close(self) -> None:
        self.camera.close()
        self.world.close()


def _odometry(t_ns: int, T_map_base: FloatArray) -> Odometry:
    q = Rotation.from_matrix(T_map_base[:3, :3]).as_quat(scalar_first=True)
    p = T_map_base[:3, 3]
    zero = (0.0,) * 36
    return Odometry(
        t_ns,
        "map",
        "base_link",
        (float(p[0]), float(p[1]), float(p[2])),
        (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        zero,
        zero,
    )


def run_closed_loop(
    scenario: Scenario,
    seed: int,
    start_xy_m: tuple[float, float],
    start_yaw_rad: float,
    goal_xy_m: tuple[float, float],
    config: ClosedLoopConfig | None = None,
    course_rocks: Rocks | None = None,
    bag: BagWriter | None = None,
    progress: Callable[[float], None] | None = None,
) -> ClosedLoopResult:
    """Build the world, drive to the goal, close the world."""
    loop = ClosedLoop(
        scenario, seed, start_xy_m, start_yaw_rad, goal_xy_m, config, course_rocks, bag
    )
    try:
        return loop.run(progress)
    finally:
        loop.close()
