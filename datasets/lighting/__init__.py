"""Shadow and incidence maps of a DEM over time, cached to disk."""

from sunsync.datasets.lighting.cache import ALGORITHM_VERSION, cache_key
from sunsync.datasets.lighting.compute import (
    MAX_TILE_ANGLE_DEG,
    SunTiles,
    compute_lighting,
    load_or_compute_lighting,
    sun_tiles,
    surface_normals,
    tile_counts,
)
from sunsync.datasets.lighting.export import export_geotiff_stack
from sunsync.datasets.lighting.maps import LightingMaps
from sunsync.datasets.lighting.shadows import (
    EdgeModel,
    LightingError,
    brute_force_shadows,
    sweep_shadows,
)

__all__ = [
    "ALGORITHM_VERSION",
    "MAX_TILE_ANGLE_DEG",
    "EdgeModel",
    "LightingError",
    "LightingMaps",
    "SunTiles",
    "brute_force_shadows",
    "cache_key",
    "compute_lighting",
    "export_geotiff_stack",
    "load_or_compute_lighting",
    "sun_tiles",
    "surface_normals",
    "sweep_shadows",
    "tile_counts",
]
