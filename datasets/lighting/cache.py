"""The disk cache of lighting maps (`compute.load_or_compute_lighting` uses it),
keyed by everything they depend on.

The key is a SHA-256 over the DEM (elevation and nodata bytes, cell size,
origin, CRS), the times, the site, the edge model and `ALGORITHM_VERSION`
(bump it whenever the computed maps would change). A file is written to a
temporary name in the cache folder and moved into place with os.replace, so a
reader never sees half a file; a file that cannot be read back (truncated,
corrupt, another key or shape) is recomputed and rewritten, not fatal.
`shadowed` is stored bit-packed (np.packbits along the columns).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from sunsync.datasets.lighting.maps import LightingMaps
from sunsync.datasets.lighting.shadows import EdgeModel
from sunsync.datasets.sunlight import Site
from sunsync.datasets.terrain import Dem

ALGORITHM_VERSION = "lighting-sweep-1"


def cache_key(dem: Dem, site: Site, t_ns: np.ndarray, edge: EdgeModel) -> str:
    """Hex SHA-256 of everything the maps depend on."""
    h = hashlib.sha256()
    h.update(ALGORITHM_VERSION.encode())
    h.update(repr(dem.shape).encode())
    h.update(np.ascontiguousarray(dem.elevation_m).tobytes())
    h.update(np.ascontiguousarray(dem.nodata).tobytes())
    h.update(repr((float(dem.cell_size_m), tuple(map(float, dem.origin_xy_m)))).encode())
    h.update(dem.crs_wkt.encode())
    h.update(np.ascontiguousarray(np.asarray(t_ns, dtype=np.int64)).tobytes())
    h.update(repr(site).encode())
    h.update(repr(edge).encode())
    return h.hexdigest()


def read_cached(path: Path, key: str) -> LightingMaps | None:
    """The maps in `path`, or None if it is missing or unusable."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None
            t_ns = data["t_ns"]
            rows, cols = (int(v) for v in data["shape"])
            packed = data["shadowed_bits"]
            shadowed = np.unpackbits(packed, axis=-1, count=cols).astype(np.bool_)
            normal = data["normal_enu"]
            maps = LightingMaps(
                t_ns=t_ns,
                sun_enu=data["sun_enu"],
                shadowed=shadowed,
                normal_enu=normal,
                unreliable=data["unreliable"],
            )
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    expected = (t_ns.shape[0], rows, cols)
    if (
        maps.shadowed.shape != expected
        or maps.normal_enu.shape != (rows, cols, 3)
        or maps.unreliable.shape != (rows, cols)
        or maps.sun_enu.shape != (t_ns.shape[0], 3)
    ):
        return None
    return maps


def write_cached(path: Path, key: str, maps: LightingMaps) -> None:
    rows, cols = maps.normal_enu.shape[:2]
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(
                f,
                key=np.array(key),
                shape=np.array([rows, cols], dtype=np.int64),
                t_ns=maps.t_ns,
                sun_enu=maps.sun_enu,
                shadowed_bits=np.packbits(maps.shadowed, axis=-1),
                normal_enu=maps.normal_enu,
                unreliable=maps.unreliable,
            )
        os.chmod(tmp_name, 0o644)  # mkstemp makes it 0600
        os.replace(tmp_name, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise


def cache_path(cache_dir: Path, key: str) -> Path:
    return Path(cache_dir) / f"lighting-{key[:32]}.npz"
