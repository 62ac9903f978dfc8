"""Terrain: the DEM raster type on the `map` frame's local grid, its loaders
(GeoTIFF, matplotlib's Jacksboro sample), synthetic polar terrain, and DEM
metrics on plain arrays (Horn gradient and slope, GDAL roughness, hillshade).

Grid convention: see `Dem` (row 0 is the south edge)."""

from sunsync.datasets.terrain.dem import Dem, crop, local_crs
from sunsync.datasets.terrain.geotiff import load_geotiff, write_geotiff
from sunsync.datasets.terrain.jacksboro import load_jacksboro
from sunsync.datasets.terrain.metrics import (
    hillshade,
    horn_gradient,
    horn_slope_rad,
    roughness_range_m,
)
from sunsync.datasets.terrain.synthetic import (
    SyntheticTerrain,
    SyntheticTerrainSpec,
    synthetic_polar_terrain,
)

__all__ = [
    "Dem",
    "SyntheticTerrain",
    "SyntheticTerrainSpec",
    "crop",
    "hillshade",
    "horn_gradient",
    "horn_slope_rad",
    "load_geotiff",
    "load_jacksboro",
    "local_crs",
    "roughness_range_m",
    "synthetic_polar_terrain",
    "write_geotiff",
]
