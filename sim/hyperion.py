"""Hyperion as a pybullet multibody (section 2.1, Table 1; frames of ARCHITECTURE.md).

The rover is written as a URDF from the scenario's `RoverParams` and loaded
into a pybullet client:

- `base_link` (the rear body) is the URDF root. Its origin is on the centre line,
  halfway between the rear axle and the steering pivot, at axle height; x
  forward, y left, z up. The rear wheels hang on the rigid rear axle at
  x = -L/2, y = +/- B/2.
- The front axle turns about the steering pivot at x = +L/2 on two PASSIVE joints
  (section 2.2, Fig. 4): `axle_yaw` (z, +/-45 deg, the travel stops of Table 4's
  90 deg range; the limit switch trips at the stop) above `axle_roll` (x). No
  steering actuator: the axle turns only because its wheels are driven at
  different speeds (Fig. 6).
- Four driven wheels under velocity control with a torque limit, as the Galil
  PID velocity loops (section 2.3). pybullet's velocity motor is a constraint that
  reaches the target speed within a step when the torque suffices.
- The sensor mast (stereo pair, laser) sits on `front_axle`.

Masses add to Table 1's 156 kg; their split, the body box and the wheel width are
*assumed*. Track width and wheel radius come from the scenario (both *assumed*
there: 1.8 m overall width less a tyre; a 26-inch mountain-bike wheel).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.rover import RoverParams
from sunsync.sim.sensors import WHEELS

FloatArray = NDArray[np.float64]

# Mass split of Table 1's 156 kg (assumed): body with panel, batteries and
# electronics; front axle with its mast; steering yoke; wheels.
WHEEL_MASS_KG = 4.0  # mountain-bike wheel with hub motor mount and tyre (assumed)
YOKE_MASS_KG = 4.0  # the yaw bearing's yoke between body and roll joint (assumed)
FRONT_AXLE_MASS_KG = 26.0  # axle beam, sensor mast, cameras, laser (assumed)
WHEEL_WIDTH_M = 0.10  # 26 x 2.5 inch knobby tyre, rounded (assumed)
BODY_SIZE_M = (1.8, 1.0, 0.45)  # rear body box: length, width, height (assumed)
BODY_BOTTOM_ABOVE_AXLE_M = 0.12  # ground clearance = wheel radius + this (assumed)
AXLE_BEAM_M = (0.12, 0.10)  # front axle beam cross-section (x, z) (assumed)
# Wheel torque limit (assumed): 156 kg on the 15 deg slopes of section 2.9.1 needs
# m g sin(15 deg) r = 131 N m over four wheels; twice that per wheel, rounded.
MAX_WHEEL_TORQUE_NM = 70.0
# Wheel-to-wheel spread of the tyres' rolling radius (assumed): mountain-bike tyres
# of one make at one nominal pressure differ by a few tenths of a millimetre to a
# millimetre in rolling radius (casing, bead seat, pressure, load); 0.1 % of 0.33 m
# is 0.3 mm. It makes a "straight" command curve gently, as real rovers do.
TYRE_RADIUS_SIGMA = 0.001
# Tyre on compacted fine soil (section 3.1.1), dry: Coulomb friction 0.8 (assumed,
# between the 0.6-0.9 reported for rubber on firm dry soil).
WHEEL_SOIL_FRICTION = 0.8
# Steering pivot bearing: Coulomb friction torque of the loaded yaw bearing
# (assumed: ~40 kg on the front axle, 0.1 m bearing radius, friction 0.05 ->
# about 2 N m, doubled for seals). The yaw joint's only resistance besides the
# tyres' scrub.
PIVOT_FRICTION_NM = 4.0
ROLL_FRICTION_NM = 2.0  # roll bearing (assumed, as the pivot's but less loaded)
# Mast sensor mounts in `front_axle` (xyz m; the mast is on the axle, section 2.5):
STEREO_MOUNT_M = (0.15, 0.0, 1.5)  # ~1.5 m above ground at a 0.33 m axle height
LASER_MOUNT_M = (0.25, 0.0, 0.45)  # low on the mast, looking ahead (assumed)
# Collision groups: terrain and rocks collide only with the rover (static bodies
# that overlap, as an embedded rock and its heightfield, must not be paired, or
# the broadphase pays for every such pair every step) and with rays (Bullet's
# rays are group 1); the rover is not seen by rays.
RAY_COLLISION_GROUP = 1
ROVER_COLLISION_GROUP = 2
ROCK_COLLISION_GROUP = 4
TERRAIN_COLLISION_GROUP = 8
WORLD_COLLISION_GROUP = TERRAIN_COLLISION_GROUP | ROCK_COLLISION_GROUP
WORLD_COLLISION_MASK = ROVER_COLLISION_GROUP | RAY_COLLISION_GROUP


@dataclass(frozen=True)
class HyperionBody:
    """A loaded rover: its body id and joint / link indices (link index = joint index)."""

    client: int
    body_id: int
    wheel_joints: tuple[int, int, int, int]  # FL FR RL RR, as WHEELS
    axle_yaw_joint: int
    axle_roll_joint: int
    front_axle_link: int
    wheel_radius_m: float
    max_axle_angle_rad: float


def _inertia_box(m: float, sx: float, sy: float, sz: float) -> str:
    ixx = m * (sy**2 + sz**2) / 12.0
    iyy = m * (sx**2 + sz**2) / 12.0
    izz = m * (sx**2 + sy**2) / 12.0
    return f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'


def _wheel_link(name: str, r: float) -> str:
    m, w = WHEEL_MASS_KG, WHEEL_WIDTH_M
    # A rim-heavy wheel: axial inertia m r^2 * 0.8, the others half of that.
    iyy = 0.8 * m * r**2
    ixx = 0.55 * iyy  # strictly above half, so the triangle inequality holds in floats
    return f"""
  <link name="{name}">
    <inertial><mass value="{m}"/>
      <inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{ixx:.6g}" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="{r}" length="{w}"/></geometry></collision>
  </link>"""


def tyre_radii_m(rover: RoverParams, rng: np.random.Generator) -> FloatArray:
    """Each wheel's true rolling radius (FL FR RL RR): the nominal radius, varied
    wheel to wheel by TYRE_RADIUS_SIGMA (casing, pressure and load differ). The
    controller and odometry know only the nominal radius."""
    r = rover.geometry.wheel_radius_m
    return np.asarray(r * (1.0 + TYRE_RADIUS_SIGMA * rng.standard_normal(4)))


def _wheel_joint(name: str, parent: str, xyz: tuple[float, float, float]) -> str:
    return f"""
  <joint name="{name}_joint" type="continuous">
    <parent link="{parent}"/><child link="{name}"/>
    <origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/><axis xyz="0 1 0"/>
  </joint>"""


def hyperion_urdf(rover: RoverParams, tyre_radii_m: FloatArray | None = None) -> str:
    """The rover's URDF text (see the module docstring); `tyre_radii_m` (FL FR RL
    RR) default to the nominal radius."""
    g = rover.geometry
    L, B, r = g.axle_separation_m, g.track_width_m, g.wheel_radius_m
    radii = np.full(4, r) if tyre_radii_m is None else np.asarray(tyre_radii_m)
    body_kg = rover.mass_kg - 4 * WHEEL_MASS_KG - YOKE_MASS_KG - FRONT_AXLE_MASS_KG
    if body_kg <= 0.0:
        raise ValueError(f"rover mass_kg={rover.mass_kg} is below the assumed parts' masses")
    sx, sy, sz = BODY_SIZE_M
    bz = BODY_BOTTOM_ABOVE_AXLE_M + sz / 2
    ax, az = AXLE_BEAM_M
    beam_y = B - WHEEL_WIDTH_M - 0.04
    lim = g.max_axle_angle_rad
    links = [
        f"""
  <link name="base_link">
    <inertial><origin xyz="0 0 {bz}"/><mass value="{body_kg}"/>{_inertia_box(body_kg, sx, sy, sz)}
    </inertial>
    <collision><origin xyz="0 0 {bz}"/><geometry><box size="{sx} {sy} {sz}"/></geometry>
    </collision>
  </link>
  <link name="steering_yoke">
    <inertial><mass value="{YOKE_MASS_KG}"/>{_inertia_box(YOKE_MASS_KG, 0.2, 0.2, 0.1)}</inertial>
  </link>
  <link name="front_axle">
    <inertial><origin xyz="0 0 0.3"/><mass value="{FRONT_AXLE_MASS_KG}"/>
      {_inertia_box(FRONT_AXLE_MASS_KG, 0.3, beam_y, 0.8)}</inertial>
    <collision><geometry><box size="{ax} {beam_y} {az}"/></geometry></collision>
  </link>""",
        *(_wheel_link(name, float(rw)) for name, rw in zip(WHEELS, radii, strict=True)),
    ]
    joints = [
        f"""
  <joint name="axle_yaw" type="revolute">
    <parent link="base_link"/><child link="steering_yoke"/>
    <origin xyz="{L / 2} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="{-lim}" upper="{lim}" effort="0" velocity="10"/>
  </joint>
  <joint name="axle_roll" type="revolute">
    <parent link="steering_yoke"/><child link="front_axle"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="0" velocity="10"/>
  </joint>""",
        _wheel_joint(WHEELS[0], "front_axle", (0.0, B / 2, 0.0)),
        _wheel_joint(WHEELS[1], "front_axle", (0.0, -B / 2, 0.0)),
        _wheel_joint(WHEELS[2], "base_link", (-L / 2, B / 2, 0.0)),
        _wheel_joint(WHEELS[3], "base_link", (-L / 2, -B / 2, 0.0)),
    ]
    body = "".join(links) + "".join(joints)
    return f'<?xml version="1.0"?>\n<robot name="hyperion">{body}\n</robot>\n'


def load_hyperion(
    client: int,
    rover: RoverParams,
    position_m: tuple[float, float, float],
    quat_xyzw: tuple[float, float, float, float],
    rolling_resistance: float,
    tyre_radii_m: FloatArray | None = None,
) -> HyperionBody:
    """Write the URDF to a temporary file, load it at `position_m` (base_link in
    map), make the axle joints passive (bearing friction only) and set the tyre
    contact: WHEEL_SOIL_FRICTION, and Bullet rolling friction (a torque of
    coefficient x normal force, so a length) `rolling_resistance x wheel radius`,
    which is the rolling-resistance force c_rr N acting at the tyre's radius."""
    import pybullet as pb  # deferred: the kinematic world never needs it

    fd, path = tempfile.mkstemp(suffix=".urdf", prefix="hyperion-")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(hyperion_urdf(rover, tyre_radii_m))
        body = pb.loadURDF(
            path,
            basePosition=position_m,
            baseOrientation=quat_xyzw,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
    finally:
        os.unlink(path)
    names = {
        pb.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
        for j in range(pb.getNumJoints(body, physicsClientId=client))
    }
    wheels = tuple(names[f"{w}_joint"] for w in WHEELS)
    yaw, roll = names["axle_yaw"], names["axle_roll"]
    for joint, friction in ((yaw, PIVOT_FRICTION_NM), (roll, ROLL_FRICTION_NM)):
        # A velocity motor held at zero with a small force limit is Coulomb friction.
        pb.setJointMotorControl2(
            body,
            joint,
            pb.VELOCITY_CONTROL,
            targetVelocity=0.0,
            force=friction,
            physicsClientId=client,
        )
    r = rover.geometry.wheel_radius_m
    for link in (-1, *range(pb.getNumJoints(body, physicsClientId=client))):
        pb.setCollisionFilterGroupMask(
            body, link, ROVER_COLLISION_GROUP, WORLD_COLLISION_GROUP, physicsClientId=client
        )
    for w in wheels:
        pb.changeDynamics(
            body,
            w,
            lateralFriction=WHEEL_SOIL_FRICTION,
            rollingFriction=rolling_resistance * r,
            spinningFriction=0.0,
            physicsClientId=client,
        )
    return HyperionBody(
        client=client,
        body_id=body,
        wheel_joints=(wheels[0], wheels[1], wheels[2], wheels[3]),
        axle_yaw_joint=yaw,
        axle_roll_joint=roll,
        front_axle_link=roll,
        wheel_radius_m=r,
        max_axle_angle_rad=rover.geometry.max_axle_angle_rad,
    )


def set_wheel_speeds(body: HyperionBody, wheel_radps: np.ndarray) -> None:
    """Velocity targets for the four wheel loops (FL FR RL RR), torque-limited."""
    import pybullet as pb

    pb.setJointMotorControlArray(
        body.body_id,
        list(body.wheel_joints),
        pb.VELOCITY_CONTROL,
        targetVelocities=[float(w) for w in wheel_radps],
        forces=[MAX_WHEEL_TORQUE_NM] * 4,
        physicsClientId=body.client,
    )
