"""Shadow and incidence maps of a DEM over time, cached to disk."""

from sunsync.datasets.lighting.maps import LightingMaps

__all__ = ["LightingMaps"]
