"""A Sun table: Sun direction and clear-sky irradiance on a regular time grid,
computed once per mission and interpolated, so that planners and worlds that
evaluate many candidate schedules call the ephemeris once."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sunsync.datasets.sunlight.ephemeris import Ephemeris, Site, sun_direction_enu
from sunsync.datasets.sunlight.flux import clear_sky_irradiance

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SunSample:
    sun_enu: FloatArray  # (..., 3) unit vectors
    direct_normal_w_m2: FloatArray  # unscaled model
    diffuse_horizontal_w_m2: FloatArray

    def shadowed(self, where: ArrayLike) -> SunSample:
        """The sample with the direct beam removed where terrain shadows the rover
        (diffuse light remains on Earth; the Moon's diffuse term is already zero)."""
        dark = np.asarray(where, dtype=bool)
        return SunSample(
            self.sun_enu, np.where(dark, 0.0, self.direct_normal_w_m2), self.diffuse_horizontal_w_m2
        )


@dataclass(frozen=True)
class SunTable:
    t_ns: NDArray[np.int64]  # regular grid
    sun_enu: FloatArray  # (N, 3)
    direct_normal_w_m2: FloatArray
    diffuse_horizontal_w_m2: FloatArray

    @classmethod
    def build(
        cls, ephemeris: Ephemeris, site: Site, start_ns: int, end_ns: int, step_s: float = 60.0
    ) -> SunTable:
        """Tabulate [start_ns, end_ns] every `step_s`. The Sun moves 0.25 deg a minute, so
        linear interpolation of a 60 s table is good to about 1e-5 rad."""
        n = int(np.ceil((end_ns - start_ns) / (step_s * 1e9))) + 1
        t = start_ns + np.round(np.arange(n) * step_s * 1e9).astype(np.int64)
        pos = ephemeris.sun_position(site, t)
        irr = clear_sky_irradiance(site, t, pos)
        return cls(t, sun_direction_enu(pos), irr.direct_normal_w_m2, irr.diffuse_horizontal_w_m2)

    def at(self, t_ns: ArrayLike) -> SunSample:
        """Interpolated at any times inside the table (any shape)."""
        t = np.asarray(t_ns, dtype=np.int64)
        if t.size and (t.min() < self.t_ns[0] or t.max() > self.t_ns[-1]):
            raise ValueError("time outside the Sun table; build it over the whole mission")
        x = (t - self.t_ns[0]).astype(np.float64)
        xp = (self.t_ns - self.t_ns[0]).astype(np.float64)
        enu = np.stack([np.interp(x, xp, self.sun_enu[:, k]) for k in range(3)], axis=-1)
        enu /= np.linalg.norm(enu, axis=-1, keepdims=True)
        return SunSample(
            enu,
            np.interp(x, xp, self.direct_normal_w_m2),
            np.interp(x, xp, self.diffuse_horizontal_w_m2),
        )
