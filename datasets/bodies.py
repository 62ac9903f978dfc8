"""Planetary bodies a site can stand on, with the constants every subsystem
shares (radius for the local grid and horizon curvature, gravity for
locomotion power)."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Body(enum.Enum):
    """The body a site is on. Ephemeris support: Earth and Moon (see README)."""

    EARTH = "earth"
    MOON = "moon"


@dataclass(frozen=True)
class BodyConstants:
    mean_radius_m: float
    gravity_mps2: float


# IAU/IUGG mean radii; standard gravity for Earth, 1.62 m/s^2 for the Moon.
BODY_CONSTANTS: dict[Body, BodyConstants] = {
    Body.EARTH: BodyConstants(mean_radius_m=6_371_008.8, gravity_mps2=9.80665),
    Body.MOON: BodyConstants(mean_radius_m=1_737_400.0, gravity_mps2=1.62),
}
