"""Solar flux at a site: top of atmosphere, and clear-sky direct and diffuse.

- Top of atmosphere: the solar constant scaled by the inverse square of the
  Sun's distance. 1361 W/m^2 is the total solar irradiance at 1 AU measured
  by SORCE/TIM (Kopp & Lean 2011, GRL 38, L01706), adopted by IAU 2015
  Resolution B3 as the nominal 1361 W/m^2.
- Earth: the Ineichen-Perez clear-sky model (Ineichen & Perez 2002, Solar
  Energy 73(3)) as implemented by pvlib, with pvlib's offline monthly Linke
  turbidity climatology (Remund et al. 2003) unless a turbidity is given.
- Moon: airless, so the direct beam is the top-of-atmosphere flux and there is
  no diffuse sky.

Both are zero with the Sun's centre below the horizon. `scale` multiplies both
components: a scenario's flux factor (on Devon Island the measured flux was
higher than the models predicted).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import EphemerisError
from sunsync.datasets.sunlight.ephemeris import Site, SunPosition

# Mean surface temperature for the refraction correction, as SPA's default
# (Reda & Andreas 2008, NREL/TP-560-34302, eq. 42); refraction near the
# horizon changes by ~3% per 10 K, which moves DNI by far less than turbidity.
_REFRACTION_TEMPERATURE_C = 12.0
# SPA's refraction at the horizon (deg), the value pvlib passes by default.
_HORIZON_REFRACTION_DEG = 0.5667


@dataclass(frozen=True)
class Irradiance:
    """Clear-sky flux at N times; every array has shape (N,)."""

    direct_normal_w_m2: NDArray[np.float64]  # on a plane facing the Sun
    diffuse_horizontal_w_m2: NDArray[np.float64]  # sky diffuse on a horizontal plane


def top_of_atmosphere_flux_w_m2(
    distance_au: ArrayLike, solar_constant_w_m2: float = 1361.0
) -> NDArray[np.float64]:
    """Flux on a plane facing the Sun outside any atmosphere at `distance_au`:
    `solar_constant_w_m2 / distance_au**2`."""
    d = np.asarray(distance_au, dtype=np.float64)
    return np.asarray(solar_constant_w_m2 / (d * d), dtype=np.float64)


def _earth_clear_sky(
    site: Site,
    t_ns: NDArray[np.int64],
    elevation_rad: NDArray[np.float64],
    dni_extra_w_m2: NDArray[np.float64],
    linke_turbidity: float | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ineichen-Perez DNI and DHI for times with the Sun above the horizon."""
    import pandas as pd
    from pvlib import atmosphere, clearsky, spa

    pressure_pa = atmosphere.alt2pres(site.elevation_m)
    geometric_deg = np.degrees(elevation_rad)
    # Ineichen takes the apparent (refracted) zenith: SPA's refraction, eq. 42.
    apparent_deg = geometric_deg + spa.atmospheric_refraction_correction(
        pressure_pa / 100.0, _REFRACTION_TEMPERATURE_C, geometric_deg, _HORIZON_REFRACTION_DEG
    )
    apparent_zenith_deg = 90.0 - apparent_deg
    if linke_turbidity is None:
        times = pd.DatetimeIndex(np.asarray(t_ns, dtype=np.int64).astype("datetime64[ns]"))
        with warnings.catch_warnings():
            # pvlib 0.16 still reads DatetimeIndex.dayofyear, deprecated in pandas 3.
            warnings.filterwarnings("ignore", message=r".*dayofyear is deprecated")
            turbidity = clearsky.lookup_linke_turbidity(
                times.tz_localize("UTC"), site.latitude_deg, site.longitude_deg
            ).to_numpy(dtype=np.float64)
    else:
        turbidity = np.full(elevation_rad.shape, float(linke_turbidity))
    airmass = atmosphere.get_absolute_airmass(
        atmosphere.get_relative_airmass(apparent_zenith_deg), pressure_pa
    )
    sky = clearsky.ineichen(
        apparent_zenith_deg,
        airmass,
        turbidity,
        altitude=site.elevation_m,
        dni_extra=dni_extra_w_m2,
    )
    dni = np.asarray(sky["dni"], dtype=np.float64)
    dhi = np.asarray(sky["dhi"], dtype=np.float64)
    return dni, dhi


def clear_sky_irradiance(
    site: Site,
    t_ns: NDArray[np.int64],
    position: SunPosition,
    scale: float = 1.0,
    linke_turbidity: float | None = None,
) -> Irradiance:
    """Clear-sky direct-normal and diffuse-horizontal flux at `site` for the
    Sun `position` computed at the same times `t_ns`, times `scale`; zero
    while the Sun's centre is below the horizon."""
    t = np.atleast_1d(np.asarray(t_ns, dtype=np.int64))
    elevation = np.asarray(position.elevation_rad, dtype=np.float64)
    if t.shape != elevation.shape:
        raise EphemerisError(
            f"t_ns has shape {t.shape} but position.elevation_rad has shape "
            f"{elevation.shape}; pass the times the SunPosition was computed for"
        )
    toa = top_of_atmosphere_flux_w_m2(position.distance_au)
    up = elevation > 0.0
    dni = np.zeros(elevation.shape, dtype=np.float64)
    dhi = np.zeros(elevation.shape, dtype=np.float64)
    if site.body is Body.EARTH:
        if up.any():
            dni[up], dhi[up] = _earth_clear_sky(
                site, t[up], elevation[up], toa[up], linke_turbidity
            )
    elif site.body is Body.MOON:
        dni[up] = toa[up]  # airless: the beam arrives whole, and no sky glows
    else:
        raise EphemerisError(
            f"Site.body={site.body!r} has no flux model; use Body.EARTH or Body.MOON"
        )
    return Irradiance(direct_normal_w_m2=dni * scale, diffuse_horizontal_w_m2=dhi * scale)
