"""Hyperion's steering controller (Fig. 6, section 2.3): an (arc radius, speed)
command to four wheel speeds, for a passive articulated front axle.

- The arc's desired axle angle comes from Fig. 7 (`axle_angle_for_curvature`;
  the radius is R_robot of ARCHITECTURE.md, straight when infinite).
- Fig. 7 sets the no-slip wheel speeds: the front wheels from the DESIRED axle
  angle (which servos the free axle toward it), the rear wheels from the ACTUAL
  one, so the rigid rear axle does not fight the chassis
  (`datasets.rover.wheel_speeds_radps`).
- Fig. 6's proportional term: delta_omega = gain x (desired - actual axle angle),
  added to the front wheel outside the arc and subtracted from the one inside. A
  positive (leftward) error speeds the right front wheel, which turns the axle
  left, whichever way the arc bends.
- Backwards the chassis pushes the free axle away from its angle, as a trailer
  jack-knifes ("the steering instability that must be controlled in order to drive
  backwards", section 4.2). The proportional term then takes `reverse_gain_radps_per_rad`.

The controller runs at CONTROL_RATE_HZ. It is robot software: it sees the
measured axle angle, never the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.rover import RoverGeometry, axle_angle_for_curvature, wheel_speeds_radps

FloatArray = NDArray[np.float64]

# The steering loop's update rate (assumed; section 2.3 gives none): 25 Hz, two
# physics steps of the simulator, fast against the axle's ~3 s time constant.
CONTROL_RATE_HZ = 25.0
# Fig. 6's proportional gain, wheel rad/s per rad of axle error. Chosen, as section
# 2.3 says the term "is increased to improve the steering response": with it the
# simulated step response at 0.3 m/s has Table 4's time constant (3.2 s measured,
# 3.31 s in the paper). Physically modest: a 0.1 rad error adds +/-0.05 rad/s, i.e.
# the front wheels differ by 3.3 cm/s at a 30 cm/s drive, so the Fig. 7 feed-forward
# still dominates and the tyres are not made to skid.
DEFAULT_GAIN_RADPS_PER_RAD = 0.5
# The same term when reversing (assumed; the paper gives no value). Measured in the
# physics world at 0.15 m/s backwards (`tests/sim/test_reverse_steering.py`): with
# 0.5 a straight reverse begun at a 41 deg lock ended at 4.2 deg after 2.4 m, and a
# 2.5 m-radius reverse arc traced a 4.3 m radius; with 2.0, under 3 deg and within
# 0.25 m. Forward, 0.5 keeps Table 4's time constant.
DEFAULT_REVERSE_GAIN_RADPS_PER_RAD = 2.0


@dataclass(frozen=True)
class SteeringCommand:
    """An arc: R_robot in metres (signed, positive left; inf is straight) and speed."""

    arc_radius_m: float
    speed_mps: float


@dataclass(frozen=True)
class SteeringController:
    geometry: RoverGeometry
    gain_radps_per_rad: float = DEFAULT_GAIN_RADPS_PER_RAD
    reverse_gain_radps_per_rad: float = DEFAULT_REVERSE_GAIN_RADPS_PER_RAD
    rate_hz: float = CONTROL_RATE_HZ

    def desired_axle_angle_rad(self, arc_radius_m: float) -> float:
        """Fig. 7's axle angle for the arc, clipped to the yaw joint's range."""
        curvature = 0.0 if np.isinf(arc_radius_m) else 1.0 / float(arc_radius_m)
        theta = float(axle_angle_for_curvature(curvature, self.geometry.axle_separation_m))
        limit = self.geometry.max_axle_angle_rad
        return float(np.clip(theta, -limit, limit))

    def wheel_speeds_radps(self, command: SteeringCommand, actual_axle_rad: float) -> FloatArray:
        """The four wheel speeds (FL FR RL RR, rad/s) for `command` at the measured
        axle angle."""
        desired = self.desired_axle_angle_rad(command.arc_radius_m)
        wheels = np.array(
            wheel_speeds_radps(command.speed_mps, desired, actual_axle_rad, self.geometry),
            dtype=np.float64,
        )
        gain = (
            self.gain_radps_per_rad if command.speed_mps >= 0.0 else self.reverse_gain_radps_per_rad
        )
        delta = gain * (desired - actual_axle_rad)
        wheels[0] -= delta  # front left
        wheels[1] += delta  # front right
        return wheels
