"""Geodetic coordinates to and from the `map` frame (ENU at the scenario origin).

Through body-fixed Cartesian coordinates (ECEF on Earth, WGS84; a sphere on the
Moon), so the conversion has no singularity near the poles the way a
latitude/longitude-difference approximation does. pyproj does the ellipsoid.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np
import pyproj
from numpy.typing import ArrayLike, NDArray
from sunsync.datasets.bodies import BODY_CONSTANTS, Body

FloatArray = NDArray[np.float64]


def _geodetic_crs(body: Body) -> pyproj.CRS:
    if body is Body.EARTH:
        return pyproj.CRS.from_epsg(4979)  # WGS84 lat, lon, ellipsoidal height
    radius = BODY_CONSTANTS[body].mean_radius_m
    return pyproj.CRS.from_proj4(f"+proj=longlat +R={radius} +no_defs +type=crs")


def _cartesian_crs(body: Body) -> pyproj.CRS:
    if body is Body.EARTH:
        return pyproj.CRS.from_epsg(4978)  # WGS84 ECEF
    radius = BODY_CONSTANTS[body].mean_radius_m
    return pyproj.CRS.from_proj4(f"+proj=geocent +R={radius} +units=m +no_defs +type=crs")


@dataclass(frozen=True)
class EnuFrame:
    """The `map` frame: ENU tangent at (latitude_deg, longitude_deg, altitude_m) on `body`."""

    body: Body
    latitude_deg: float
    longitude_deg: float
    altitude_m: float = 0.0

    # The transformers, rotation and origin are built once per frame (building a
    # pyproj transformer costs ~1 ms; an online fuser converts fixes every keyframe).
    # They are caches, not state: equality, hashing and pickling see only the fields.

    @functools.cached_property
    def _forward(self) -> pyproj.Transformer:
        geo, cart = _geodetic_crs(self.body), _cartesian_crs(self.body)
        return pyproj.Transformer.from_crs(geo, cart, always_xy=True)

    @functools.cached_property
    def _inverse(self) -> pyproj.Transformer:
        geo, cart = _geodetic_crs(self.body), _cartesian_crs(self.body)
        return pyproj.Transformer.from_crs(cart, geo, always_xy=True)

    @functools.cached_property
    def _rotation(self) -> FloatArray:
        """Rows are the east, north, up unit vectors in body-fixed Cartesian coordinates."""
        lat, lon = np.radians(self.latitude_deg), np.radians(self.longitude_deg)
        sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
        return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])

    @functools.cached_property
    def _origin_cartesian(self) -> FloatArray:
        x, y, z = self._forward.transform(self.longitude_deg, self.latitude_deg, self.altitude_m)
        return np.array([x, y, z], dtype=np.float64)

    def __getstate__(self) -> dict[str, object]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def to_enu(
        self, latitude_deg: ArrayLike, longitude_deg: ArrayLike, altitude_m: ArrayLike
    ) -> FloatArray:
        """Geodetic to ENU metres, shape (N, 3)."""
        x, y, z = self._forward.transform(
            np.asarray(longitude_deg, dtype=np.float64),
            np.asarray(latitude_deg, dtype=np.float64),
            np.asarray(altitude_m, dtype=np.float64),
        )
        d = np.stack([x, y, z], axis=-1) - self._origin_cartesian
        return np.asarray(d @ self._rotation.T, dtype=np.float64)

    def to_geodetic(self, enu_m: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """ENU metres (N, 3) to (latitude_deg, longitude_deg, altitude_m)."""
        cart = np.asarray(enu_m, dtype=np.float64) @ self._rotation + self._origin_cartesian
        lon, lat, alt = self._inverse.transform(cart[..., 0], cart[..., 1], cart[..., 2])
        return np.asarray(lat), np.asarray(lon), np.asarray(alt)
