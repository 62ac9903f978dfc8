"""Sun direction and distance for a site on the Earth or the Moon at UTC
times, from offline ephemeris kernels; top-of-atmosphere and clear-sky flux."""

from sunsync.datasets.sunlight.ephemeris import Ephemeris, Site, SunPosition, sun_direction_enu
from sunsync.datasets.sunlight.flux import (
    Irradiance,
    clear_sky_irradiance,
    top_of_atmosphere_flux_w_m2,
)

__all__ = [
    "Ephemeris",
    "Irradiance",
    "Site",
    "SunPosition",
    "clear_sky_irradiance",
    "sun_direction_enu",
    "top_of_atmosphere_flux_w_m2",
]
