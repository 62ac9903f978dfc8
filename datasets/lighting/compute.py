"""Lighting maps of a DEM over time: Sun directions per tile, shadows, normals.

Sun directions and the tiling rule. The Sun's direction in `map` is the same
vector everywhere on the DEM (parallax over 100 km is 7e-7 rad), but a cell's
own horizontal plane tilts against `map`'s by its angular distance from the map
origin, extent / R. Shadows are computed against each cell's local horizontal,
so the Sun direction they use is the `map` vector expressed in a frame whose z
is the local vertical and whose x, y follow the grid's columns and rows there.

- If the DEM subtends at most `MAX_TILE_ANGLE_DEG` = 0.05 deg along each axis
  (its extent / the body's mean radius), one direction serves the whole DEM:
  the one at the DEM's centre (devon-2001: 5 km on Earth, 0.045 deg).
- Otherwise the DEM is cut into a grid of tiles, ceil(angle / 0.05 deg) per
  axis, so that each tile subtends at most 0.05 deg, and each tile gets the
  direction at its centre (a 25 km Earth DEM: 5 x 5 tiles; 5 km on the Moon,
  radius 1737 km: 4 x 4).

A tile's direction: its centre's latitude and longitude come from the DEM's CRS
through pyproj; the Sun vector (one Ephemeris call at `site`, in `site`'s ENU)
goes to body-fixed Cartesian coordinates and back into the tile's frame, which
has z = the tile's local up (the ellipsoid normal on Earth, radial on the Moon's
sphere) and x = `map` east projected onto the tile's horizontal plane. To first
order this is the small-angle offset s' = s + theta x s, theta = (y, -x, 0) / R
for a tile centred at map (x, y): the Sun stands higher by (x s_x + y s_y) / R.

Normals. Horn's 3 x 3 gradient on the DEM with its edge held (so the border
cells get one too) gives each cell's normal in its local frame; it is rotated
into `map` by the cell's own small angle, n_map = n - theta x n, so that
`LightingMaps.cos_incidence` (n_map . s_map) is the incidence on the local
surface. Nodata cells and cells whose window touches nodata get the local up,
and are flagged unreliable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyproj
from numpy.typing import NDArray
from sunsync.datasets.bodies import Body
from sunsync.datasets.lighting.cache import cache_key, cache_path, read_cached, write_cached
from sunsync.datasets.lighting.maps import LightingMaps
from sunsync.datasets.lighting.shadows import (
    EdgeModel,
    LightingError,
    body_radius_m,
    sweep_shadows,
)
from sunsync.datasets.sunlight import Ephemeris, Site, sun_direction_enu
from sunsync.datasets.terrain import Dem, horn_gradient

MAX_TILE_ANGLE_DEG = 0.05


@dataclass(frozen=True, eq=False)
class SunTiles:
    """Sun directions per tile.

    `bounds` (tiles, 4) holds each tile's cell ranges (i0, i1, j0, j1);
    `centres_xy_m` (tiles, 2) their centres in `map`; `directions` (T, tiles, 3)
    the unit Sun vector in each tile's grid-aligned local frame; `sun_enu`
    (T, 3) the Sun in `map`.
    """

    bounds: NDArray[np.int64]
    centres_xy_m: NDArray[np.float64]
    directions: NDArray[np.float64]
    sun_enu: NDArray[np.float64]

    @property
    def n_tiles(self) -> int:
        return int(self.bounds.shape[0])


def tile_counts(dem: Dem, body: Body) -> tuple[int, int]:
    """(tiles along rows, tiles along columns) by the 0.05 deg rule (module doc)."""
    radius = body_radius_m(body)
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    limit = math.radians(MAX_TILE_ANGLE_DEG)
    # 1e-9: an extent of exactly 0.05 deg stays one tile despite round-off.
    n_cols = max(1, math.ceil((xmax - xmin) / radius / limit - 1e-9))
    n_rows = max(1, math.ceil((ymax - ymin) / radius / limit - 1e-9))
    rows, cols = dem.shape
    return min(n_rows, rows), min(n_cols, cols)


def _enu_basis(lat_deg: NDArray[np.float64], lon_deg: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 3, 3): rows east, north, up in body-fixed Cartesian coordinates, for
    geodetic (Earth) or planetocentric (Moon sphere) latitude and longitude."""
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    east = np.stack([-so, co, np.zeros_like(so)], axis=-1)
    north = np.stack([-sl * co, -sl * so, cl], axis=-1)
    up = np.stack([cl * co, cl * so, sl], axis=-1)
    return np.stack([east, north, up], axis=-2)


def _lonlat(
    dem: Dem, x_m: NDArray[np.float64], y_m: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    crs = pyproj.CRS.from_wkt(dem.crs_wkt)
    geodetic = crs.geodetic_crs
    if geodetic is None:
        raise LightingError(
            "the DEM's crs_wkt has no geodetic CRS, so tile latitudes cannot be found; "
            "give the DEM its local_crs(...).to_wkt()"
        )
    transformer = pyproj.Transformer.from_crs(crs, geodetic, always_xy=True)
    lon, lat = transformer.transform(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
    return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)


def _check_times(t_ns: NDArray[np.int64]) -> NDArray[np.int64]:
    t = np.asarray(t_ns)
    if t.ndim != 1 or t.size == 0 or not np.issubdtype(t.dtype, np.integer):
        raise LightingError(
            f"t_ns must be a non-empty 1-D array of integer nanoseconds since the Unix epoch; "
            f"got dtype {t.dtype} and shape {t.shape}"
        )
    return t.astype(np.int64)


def sun_tiles(dem: Dem, site: Site, t_ns: NDArray[np.int64], ephemeris: Ephemeris) -> SunTiles:
    """The tile grid and each tile's Sun direction at each time (module doc)."""
    t = _check_times(t_ns)
    rows, cols = dem.shape
    n_tr, n_tc = tile_counts(dem, site.body)
    i_edges = np.linspace(0, rows, n_tr + 1).round().astype(np.int64)
    j_edges = np.linspace(0, cols, n_tc + 1).round().astype(np.int64)
    ii, jj = np.meshgrid(np.arange(n_tr), np.arange(n_tc), indexing="ij")
    bounds = np.stack(
        [i_edges[ii], i_edges[ii + 1], j_edges[jj], j_edges[jj + 1]], axis=-1
    ).reshape(-1, 4)
    c = dem.cell_size_m
    x0, y0 = dem.origin_xy_m
    cx = x0 + 0.5 * (bounds[:, 2] + bounds[:, 3] - 1) * c
    cy = y0 + 0.5 * (bounds[:, 0] + bounds[:, 1] - 1) * c

    # The Sun in body-fixed Cartesian coordinates, from site's ENU.
    site_enu = sun_direction_enu(ephemeris.sun_position(site, t))  # (T, 3)
    site_basis = _enu_basis(np.array([site.latitude_deg]), np.array([site.longitude_deg]))[0]
    sun_fixed = site_enu @ site_basis  # (T, 3)
    # `map` is ENU at the CRS centre (map (0, 0)).
    lon, lat = _lonlat(dem, np.concatenate([[0.0], cx]), np.concatenate([[0.0], cy]))
    bases = _enu_basis(lat, lon)  # (1 + tiles, 3, 3)
    map_basis, tile_basis = bases[0], bases[1:]
    sun_map = sun_fixed @ map_basis.T  # (T, 3)
    # Each tile's frame: z its up, x `map` east projected on its horizontal.
    up = tile_basis[:, 2]
    east = map_basis[0] - np.einsum("tc,c->t", up, map_basis[0])[:, None] * up
    east /= np.linalg.norm(east, axis=1, keepdims=True)
    north = np.cross(up, east)
    frames = np.stack([east, north, up], axis=1)  # (tiles, 3, 3)
    directions = np.einsum("tkc,nc->ntk", frames, sun_fixed)
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    return SunTiles(
        bounds=bounds,
        centres_xy_m=np.stack([cx, cy], axis=-1),
        directions=directions,
        sun_enu=sun_map / np.linalg.norm(sun_map, axis=-1, keepdims=True),
    )


def surface_normals(dem: Dem, body: Body) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """(normal_enu (rows, cols, 3) float32 in `map`, unreliable (rows, cols)):
    Horn normals with the DEM edge held, rotated by each cell's angular offset."""
    padded = np.pad(dem.elevation_m, 1, mode="edge")
    dzdx, dzdy = horn_gradient(padded, dem.cell_size_m)
    dzdx, dzdy = dzdx[1:-1, 1:-1], dzdy[1:-1, 1:-1]
    bad = ~(np.isfinite(dzdx) & np.isfinite(dzdy))
    dzdx = np.where(bad, 0.0, dzdx)
    dzdy = np.where(bad, 0.0, dzdy)
    local = np.stack([-dzdx, -dzdy, np.ones_like(dzdx)], axis=-1)
    local /= np.linalg.norm(local, axis=-1, keepdims=True)
    radius = body_radius_m(body)
    xx, yy = dem.cell_centres_xy_m()
    nx, ny, nz = local[..., 0], local[..., 1], local[..., 2]
    normal = np.stack(
        [nx + xx * nz / radius, ny + yy * nz / radius, nz - (xx * nx + yy * ny) / radius], axis=-1
    )
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return normal.astype(np.float32), bad | dem.nodata


def unreliable_cells(dem: Dem, edge: EdgeModel) -> NDArray[np.bool_]:
    """Cells whose centre lies within `edge.margin_m` of the DEM's outer edge
    (the "margin" model); none for "flat"."""
    rows, cols = dem.shape
    if edge.kind != "margin" or edge.margin_m <= 0.0:
        return np.zeros((rows, cols), dtype=np.bool_)
    c = dem.cell_size_m
    i = np.arange(rows)
    j = np.arange(cols)
    to_edge_i = (np.minimum(i, rows - 1 - i) + 0.5) * c
    to_edge_j = (np.minimum(j, cols - 1 - j) + 0.5) * c
    return np.asarray(np.minimum.outer(to_edge_i, to_edge_j) < edge.margin_m)


def compute_lighting(
    dem: Dem,
    site: Site,
    t_ns: NDArray[np.int64],
    ephemeris: Ephemeris,
    edge: EdgeModel = EdgeModel("flat"),  # noqa: B008 - frozen, so a safe default
) -> LightingMaps:
    """Shadow and incidence maps of `dem` at each of `t_ns` (module doc).

    `site` is the map origin (the CRS centre): its body sets the radius and the
    ephemeris, its Sun direction is rotated into each tile. Cells are shadowed
    where terrain (with the body's curvature, and the edge model beyond the
    DEM) hides the Sun from their centre, or the Sun is below their horizon.
    """
    t = _check_times(t_ns)
    tiles = sun_tiles(dem, site, t, ephemeris)
    shadowed = sweep_shadows(dem, tiles.directions, tiles.bounds, edge, site.body)
    normal, bad_normal = surface_normals(dem, site.body)
    return LightingMaps(
        t_ns=t,
        sun_enu=tiles.sun_enu,
        shadowed=shadowed,
        normal_enu=normal,
        unreliable=bad_normal | unreliable_cells(dem, edge),
    )


def load_or_compute_lighting(
    dem: Dem,
    site: Site,
    t_ns: NDArray[np.int64],
    ephemeris: Ephemeris,
    cache_dir: Path,
    edge: EdgeModel = EdgeModel("flat"),  # noqa: B008 - frozen, so a safe default
) -> LightingMaps:
    """`compute_lighting`, cached in `cache_dir` (created if missing) as
    lighting-<key>.npz; see `sunsync.datasets.lighting.cache` for the key, the
    atomic write and the recovery from a corrupt file."""
    cache_dir = Path(cache_dir)
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LightingError(
            f"cannot create the lighting cache folder {cache_dir}: {exc}; pass a writable cache_dir"
        ) from None
    t = _check_times(t_ns)
    key = cache_key(dem, site, t, edge)
    path = cache_path(cache_dir, key)
    cached = read_cached(path, key)
    if cached is not None:
        return cached
    maps = compute_lighting(dem, site, t, ephemeris, edge)
    try:
        write_cached(path, key, maps)
    except OSError as exc:
        raise LightingError(f"cannot write the lighting cache file {path}: {exc}") from None
    return maps
