"""The physics world: Hyperion in pybullet (DIRECT) on tiled rover-scale terrain
with rocks, seeded and bit-for-bit reproducible.

Time: fixed-step physics while driving (PHYSICS_DT_S, 50 Hz; Bullet's contacts and
velocity motors are implicit constraints, stable at this step for the 4 kg wheels,
and Table 4's step response came out the same at 100 Hz and 50 Hz within the fit
scatter, 2.6-3.8 s both), none while parked: `park` only advances the clock
(power is integrated by `sim.power_truth`, 1 Hz, no physics). Collisions follow
the issue's rule: any contact of a non-wheel link with terrain or a rock, or of a
wheel with a rock taller than 20 cm; each new contacting pair is one collision.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.records import Contact, LaserScan, Rock, RockList
from sunsync.datasets.scenarios import Scenario, load_terrain
from sunsync.datasets.terrain import Dem, write_geotiff
from sunsync.sim.ground import refine_ground
from sunsync.sim.hyperion import (
    LASER_MOUNT_M,
    WORLD_COLLISION_GROUP,
    HyperionBody,
    load_hyperion,
    set_wheel_speeds,
    tyre_radii_m,
)
from sunsync.sim.rocks import Rocks
from sunsync.sim.tiles import TileManager, TileSpec

FloatArray = NDArray[np.float64]

PHYSICS_DT_S = 0.02  # fixed physics step while driving (see the module docstring)
SOLVER_ITERATIONS = 20  # pybullet's default is 50; 20 holds the wheel joints at 100 Hz
SETTLE_S = 1.5  # the rover is dropped onto the ground and settles this long at start
CONTACT_CHECK_STEPS = 2  # collisions are checked every 2nd step (25 Hz)
TRUTH_EVERY_STEPS = 1  # true state for the sensors at 50 Hz (the IMU's rate)
ROCK_COLLISION_HEIGHT_M = 0.20  # a wheel touching a taller rock is a collision (issue 4)
START_CLEAR_RADIUS_M = 3.0  # no rock of the world's own within this of the start (assumed)
LIMIT_SWITCH_MARGIN_RAD = np.radians(0.5)  # the switch trips within 0.5 deg of the stop
BODY_NAMES = ("base_link", "steering_yoke", "front_axle")
# The laser's rays are cast in stages, each ray on only while it has not hit: Bullet's
# heightfield ray test costs in proportion to the ray's length, and most rays meet the
# ground within 12 m. A 181-ray scan to 30 m: 4.4 ms in one stage, 2.1 ms in these
# (session 12, /tmp script). A ray that grazes the ground can come out hit in one and
# missed in the other, as it does between neighbouring rays: its hit is within floating
# point of a tangent.
LASER_STAGES_M = (6.0, 12.0)


@dataclass(frozen=True)
class LaserParams:
    """A planar scanner on the mast, pitched down to see the ground ahead (the
    laser virtual bumper of section 2.6). FOV, resolution and range are the
    issue's configurables; the defaults are *assumed* (a SICK-class scanner)."""

    fov_rad: float = np.radians(180.0)
    resolution_rad: float = np.radians(1.0)
    range_min_m: float = 0.1
    range_max_m: float = 30.0
    pitch_down_rad: float = np.radians(8.0)  # the beam meets flat ground ~3.5 m ahead
    rate_hz: float = 5.0
    frame_id: str = "laser"


@dataclass(frozen=True)
class WorldState:
    """The rover's true state in `map` (base_link) and its joints."""

    t_ns: int
    position_m: FloatArray  # base_link origin
    quat_wxyz: FloatArray
    rpy_rad: FloatArray  # roll, pitch, yaw (ZYX)
    linear_velocity_mps: FloatArray  # in map
    angular_velocity_radps: FloatArray  # in map
    axle_yaw_rad: float
    axle_roll_rad: float
    axle_yaw_rate_radps: float
    wheel_angle_rad: FloatArray  # FL FR RL RR, cumulative
    wheel_radps: FloatArray
    wheel_torque_nm: FloatArray  # applied by the wheel motors
    limit_switch: bool


@dataclass
class _Collisions:
    count: int = 0
    touching: frozenset[tuple[int, int, int]] = frozenset()
    records: list[Contact] = field(default_factory=list)


class PhysicsWorld:
    """A scenario's terrain in pybullet, with rocks and the Hyperion rover.

    `start_xy_m` defaults to the scenario's mission start; the rover points
    along `start_yaw_rad` (ENU). The area within `clear_radius_m` of the start
    has no rocks, so the rover is not dropped onto one."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int,
        *,
        start_ns: int | None = None,
        start_xy_m: tuple[float, float] | None = None,
        start_yaw_rad: float = 0.0,
        tiles: TileSpec | None = None,
        laser: LaserParams | None = None,
        dem: Dem | None = None,
        clear_radius_m: float = START_CLEAR_RADIUS_M,
    ) -> None:
        import pybullet as pb

        self.scenario = scenario
        self.seed = int(seed)
        self.tile_spec = TileSpec() if tiles is None else tiles
        self.laser = LaserParams() if laser is None else laser
        self.dem = load_terrain(scenario).dem if dem is None else dem
        self.t_ns = int(scenario.mission.start_window_open_ns if start_ns is None else start_ns)
        xy = scenario.mission.start_xy_m if start_xy_m is None else start_xy_m
        self.client = pb.connect(pb.DIRECT)
        pb.setGravity(0.0, 0.0, -_gravity(scenario), physicsClientId=self.client)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=PHYSICS_DT_S,
            numSolverIterations=SOLVER_ITERATIONS,
            deterministicOverlappingPairs=0,
            physicsClientId=self.client,
        )
        self.tiles = TileManager(
            self.client, self.dem, self.seed, self.tile_spec, (xy[0], xy[1]), clear_radius_m
        )
        self.tiles.update(*xy)
        geom = scenario.rover.geometry
        z0 = self._ground_z(xy[0], xy[1]) + geom.wheel_radius_m + 0.05
        quat = Rotation.from_euler("z", start_yaw_rad).as_quat()  # x y z w
        self.rover: HyperionBody = load_hyperion(
            self.client,
            scenario.rover,
            (float(xy[0]), float(xy[1]), z0),
            (float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
            scenario.true.rolling_resistance,
            tyre_radii_m(scenario.rover, np.random.default_rng([self.seed, 3])),
        )
        self._base_com_offset_m = np.array(
            pb.getDynamicsInfo(self.rover.body_id, -1, physicsClientId=self.client)[3]
        )
        self.wheel_target_radps = np.zeros(4)
        self._collisions = _Collisions()
        self._steps = 0
        set_wheel_speeds(self.rover, self.wheel_target_radps)
        for _ in range(round(SETTLE_S / PHYSICS_DT_S)):
            pb.stepSimulation(physicsClientId=self.client)
        self._collisions = _Collisions()  # settling contacts are not collisions

    # --- driving -----------------------------------------------------------------

    def set_wheel_speeds(self, wheel_radps: NDArray[np.float64]) -> None:
        """Velocity targets of the four wheel loops (FL FR RL RR, rad/s)."""
        w = np.asarray(wheel_radps, dtype=np.float64).reshape(4)
        self.wheel_target_radps = w.copy()
        set_wheel_speeds(self.rover, w)

    def step(self, dt_s: float) -> list[WorldState]:
        """Advance `dt_s` (rounded to whole physics steps) with the current wheel
        targets; tiles are updated and collisions checked along the way. Returns
        the true state every TRUTH_EVERY_STEPS steps (for the sensor models)."""
        import pybullet as pb

        n = max(round(dt_s / PHYSICS_DT_S), 1)
        if abs(n * PHYSICS_DT_S - dt_s) > 1e-9:
            raise ValueError(
                f"PhysicsWorld.step dt_s={dt_s} is not a whole number of {PHYSICS_DT_S} s "
                "physics steps; use a multiple"
            )
        states: list[WorldState] = []
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)
            self._steps += 1
            self.t_ns += round(PHYSICS_DT_S * 1e9)
            if self._steps % CONTACT_CHECK_STEPS == 0:
                self._check_collisions()
            if self._steps % TRUTH_EVERY_STEPS == 0:
                states.append(self.state())
        pos, _ = pb.getBasePositionAndOrientation(self.rover.body_id, physicsClientId=self.client)
        if self.tiles.update(pos[0], pos[1]):
            self._collisions.touching = frozenset()
        return states

    def park(self, dt_s: float) -> None:
        """Parked: no physics, only the clock advances (the caller integrates power)."""
        self.t_ns += round(float(dt_s) * 1e9)

    # --- state -------------------------------------------------------------------

    def state(self) -> WorldState:
        import pybullet as pb

        c, b = self.client, self.rover.body_id
        pos, q = pb.getBasePositionAndOrientation(b, physicsClientId=c)
        lin, ang = pb.getBaseVelocity(b, physicsClientId=c)
        joints = pb.getJointStates(
            b,
            [*self.rover.wheel_joints, self.rover.axle_yaw_joint, self.rover.axle_roll_joint],
            physicsClientId=c,
        )
        angle = np.array([j[0] for j in joints])
        rate = np.array([j[1] for j in joints])
        torque = np.array([j[3] for j in joints])
        x, y, z, w = q
        axle = float(angle[4])
        # pybullet reports the base's centre of mass; base_link is its URDF frame
        com_to_link = _quat_rotate(x, y, z, w, self._base_com_offset_m)
        return WorldState(
            t_ns=self.t_ns,
            position_m=np.array(pos) - com_to_link,
            quat_wxyz=np.array([w, x, y, z]),
            rpy_rad=rpy_from_quat_xyzw(x, y, z, w),
            linear_velocity_mps=np.array(lin),
            angular_velocity_radps=np.array(ang),
            axle_yaw_rad=axle,
            axle_roll_rad=float(angle[5]),
            axle_yaw_rate_radps=float(rate[4]),
            wheel_angle_rad=angle[:4],
            wheel_radps=rate[:4],
            wheel_torque_nm=torque[:4],
            limit_switch=bool(abs(axle) >= self.rover.max_axle_angle_rad - LIMIT_SWITCH_MARGIN_RAD),
        )

    def link_pose(self, link: int) -> tuple[FloatArray, FloatArray]:
        """(position, R_map_link) of a rover link's frame (its joint frame, the URDF origin)."""
        import pybullet as pb

        s = pb.getLinkState(
            self.rover.body_id, link, computeForwardKinematics=1, physicsClientId=self.client
        )
        return np.array(s[4]), Rotation.from_quat(s[5]).as_matrix()

    # --- laser -------------------------------------------------------------------

    def laser_rays(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The scan's beam angles, its origin in `map` and the beams' unit directions
        in `map` (N, 3), at the rover's present pose."""
        p = self.laser
        n = round(p.fov_rad / p.resolution_rad) + 1
        angles = -p.fov_rad / 2 + np.arange(n) * p.resolution_rad
        axle_pos, r_axle = self.link_pose(self.rover.front_axle_link)
        r_laser = r_axle @ Rotation.from_euler("y", p.pitch_down_rad).as_matrix()
        origin = axle_pos + r_axle @ np.asarray(LASER_MOUNT_M)
        dirs = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(n)]) @ r_laser.T
        return (
            np.asarray(angles, dtype=np.float64),
            np.asarray(origin, dtype=np.float64),
            np.asarray(dirs, dtype=np.float64),
        )

    def laser_scan(self) -> LaserScan:
        """One planar scan from the mast (`rayTestBatch`, rays skip the rover)."""
        import pybullet as pb

        p = self.laser
        angles, origin, dirs = self.laser_rays()
        ranges = np.full(len(dirs), np.inf)
        todo = np.arange(len(dirs))
        near_m = p.range_min_m
        for far_m in (*(r for r in LASER_STAGES_M if near_m < r < p.range_max_m), p.range_max_m):
            hits = pb.rayTestBatch(
                (origin + near_m * dirs[todo]).tolist(),
                (origin + far_m * dirs[todo]).tolist(),
                collisionFilterMask=WORLD_COLLISION_GROUP,
                physicsClientId=self.client,
            )
            frac = np.array([h[2] for h in hits])
            hit = np.array([h[0] >= 0 for h in hits], dtype=bool)
            ranges[todo[hit]] = near_m + frac[hit] * (far_m - near_m)
            todo, near_m = todo[~hit], far_m
            if todo.size == 0:
                break
        return LaserScan(
            t_ns=self.t_ns,
            frame_id=p.frame_id,
            angle_min_rad=float(angles[0]),
            angle_max_rad=float(angles[-1]),
            angle_increment_rad=float(p.resolution_rad),
            time_increment_s=0.0,
            scan_time_s=1.0 / p.rate_hz,
            range_min_m=p.range_min_m,
            range_max_m=p.range_max_m,
            ranges_m=ranges.astype(np.float32),
            intensities=np.zeros(0, dtype=np.float32),
        )

    # --- collisions ----------------------------------------------------------------

    def _check_collisions(self) -> None:
        import pybullet as pb

        wheels = set(self.rover.wheel_joints)
        now: set[tuple[int, int, int]] = set()
        fresh: list[Contact] = []
        names = {-1: "base_link", self.rover.axle_yaw_joint: "steering_yoke"}
        names[self.rover.front_axle_link] = "front_axle"
        for cp in pb.getContactPoints(bodyA=self.rover.body_id, physicsClientId=self.client):
            link, other, other_link = int(cp[3]), int(cp[2]), int(cp[4])
            rock_h = self.tiles.rock_height_m(other)
            if link in wheels and (rock_h is None or rock_h <= ROCK_COLLISION_HEIGHT_M):
                continue  # a wheel on the ground or on a rock it may climb
            key = (link, other, other_link)
            if key in now:
                continue
            now.add(key)
            if key in self._collisions.touching:
                continue
            name_a = names.get(link, f"wheel_{link}")
            name_b = "terrain" if rock_h is None else f"rock_{other}"
            fresh.append(
                Contact(
                    t_ns=self.t_ns,
                    frame_id="map",
                    body_a=name_a,
                    body_b=name_b,
                    position_m=(float(cp[5][0]), float(cp[5][1]), float(cp[5][2])),
                    normal=(float(cp[7][0]), float(cp[7][1]), float(cp[7][2])),
                    normal_force_n=float(cp[9]),
                    penetration_m=float(max(-cp[8], 0.0)),
                )
            )
        self._collisions.touching = frozenset(now)
        self._collisions.count += len(fresh)
        self._collisions.records.extend(fresh)

    @property
    def collision_count(self) -> int:
        return self._collisions.count

    def take_collisions(self) -> list[Contact]:
        """The collisions since the last call (for `/ground_truth/collisions`)."""
        out, self._collisions.records = self._collisions.records, []
        return out

    # --- ground truth --------------------------------------------------------------

    @property
    def rocks(self) -> Rocks:
        """The rocks of the loaded tiles."""
        return self.tiles.loaded_rocks()

    def rock_records(self) -> RockList:
        """`/ground_truth/rocks`: the loaded rocks as cylinders (centre at half height)."""
        r = self.rocks
        return RockList(
            self.t_ns,
            "map",
            tuple(
                Rock(
                    int(i),
                    (float(c[0]), float(c[1]), float(c[2] + h / 2)),
                    float(2 * rad),
                    float(h),
                )
                for i, (c, h, rad) in enumerate(
                    zip(r.centres_m, r.heights_m, r.radii_m, strict=True)
                )
            ),
        )

    def heightmap(self, centre_xy_m: tuple[float, float], size_m: float) -> Dem:
        """The true ground (without rocks) on the physics grid, a square of
        `size_m` about `centre_xy_m`; the same heights the heightfield tiles hold."""
        return ground_square(self.dem, self.tile_spec, self.seed, centre_xy_m, size_m)

    def export_heightmap(self, path: str, centre_xy_m: tuple[float, float], size_m: float) -> Dem:
        """`heightmap` written as a GeoTIFF in the map CRS (atomic)."""
        dem = self.heightmap(centre_xy_m, size_m)
        write_geotiff(dem, path)
        return dem

    def _ground_z(self, x_m: float, y_m: float) -> float:
        """Terrain height under (x, y), by a vertical ray against the loaded tiles."""
        import pybullet as pb

        hit = pb.rayTest([x_m, y_m, 1e4], [x_m, y_m, -1e4], physicsClientId=self.client)[0]
        if hit[0] < 0:
            return float(self.heightmap((x_m, y_m), 1.0).elevation_m.mean())
        return float(hit[3][2])

    def close(self) -> None:
        import pybullet as pb

        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> PhysicsWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def ground_square(
    dem: Dem, spec: TileSpec, seed: int, centre_xy_m: tuple[float, float], size_m: float
) -> Dem:
    """The world's true ground (without rocks) on the physics grid of `spec`, a square
    of `size_m` about `centre_xy_m`: a pure function of the DEM, the spec and the seed,
    so another process holding them computes the same heights."""
    c = spec.cell_size_m
    n = max(round(size_m / c), 1) + 1
    i0 = np.floor((centre_xy_m[0] - size_m / 2) / c)
    j0 = np.floor((centre_xy_m[1] - size_m / 2) / c)
    return refine_ground(dem, (float(i0 * c), float(j0 * c)), (n, n), c, seed, spec.detail)


def rpy_from_quat_xyzw(x: float, y: float, z: float, w: float) -> FloatArray:
    """(roll, pitch, yaw) of ZYX Euler angles from a unit quaternion (scipy's
    Rotation.as_euler("ZYX") reversed, without its per-call overhead)."""
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def _quat_rotate(x: float, y: float, z: float, w: float, v: FloatArray) -> FloatArray:
    """v rotated by the unit quaternion (x, y, z, w): v + w t + u x t, t = 2 u x v
    (written out: np.cross costs ~0.3 ms a call, this is called every physics step)."""
    a, b, c = float(v[0]), float(v[1]), float(v[2])
    tx, ty, tz = 2.0 * (y * c - z * b), 2.0 * (z * a - x * c), 2.0 * (x * b - y * a)
    return np.array(
        [
            a + w * tx + (y * tz - z * ty),
            b + w * ty + (z * tx - x * tz),
            c + w * tz + (x * ty - y * tx),
        ]
    )


def _gravity(scenario: Scenario) -> float:
    from sunsync.datasets.bodies import BODY_CONSTANTS

    return float(BODY_CONSTANTS[scenario.site.body].gravity_mps2)
