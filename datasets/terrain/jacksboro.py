"""matplotlib's real sample DEM (the Jacksboro fault, Tennessee), resampled to
metres and relocated to a scenario origin."""

from __future__ import annotations

import numpy as np
import pyproj
from matplotlib import cbook
from rasterio.transform import Affine
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import DemError
from sunsync.datasets.terrain.dem import Dem, local_crs
from sunsync.datasets.terrain.geotiff import reproject_to_grid

JACKSBORO_SAMPLE = "jacksboro_fault_dem.npz"


def load_jacksboro(
    body: Body, origin_lat_deg: float, origin_lon_deg: float, cell_size_m: float
) -> Dem:
    """matplotlib's `jacksboro_fault_dem.npz` (344 x 403 int16 metres on a
    1/1200-degree grid, 36.45-36.73 N, 84.41-84.08 W; row 0 is the north row,
    whose latitude the file stores under the key `ymin`) as a `Dem`. The file
    names no datum; WGS84 geographic is assumed (the choice moves the terrain
    by metres, not its shape).

    The raster is first resampled (bilinear) in its *true* metric geometry: an
    AEQD on WGS84 centred at the DEM's own centre, cell centres at multiples of
    `cell_size_m` from that centre, so the terrain keeps its real horizontal
    scale (about 92.6 m north-south by 74.6 m east-west per source cell).

    It is then **relocated**: the same x/y grid is declared to be the local AEQD
    grid of `body` at (origin_lat_deg, origin_lon_deg) (`crs_wkt` is
    `local_crs(body, origin_lat_deg, origin_lon_deg)`), so the DEM's centre sits
    at the map origin. Shapes and heights are Tennessee's; the latitude, and
    hence the lighting, is the scenario's (for example Haughton's, 75.4 N).
    """
    try:
        sample = cbook.get_sample_data(JACKSBORO_SAMPLE)  # an NpzFile for .npz
    except (OSError, ValueError) as exc:
        raise DemError(
            f"cannot open matplotlib's sample {JACKSBORO_SAMPLE}: {exc}; reinstall matplotlib"
        ) from None
    if not isinstance(sample, np.lib.npyio.NpzFile):
        raise DemError(f"matplotlib's sample {JACKSBORO_SAMPLE} did not open as an .npz archive")
    with sample:
        elevation = np.asarray(sample["elevation"], dtype=np.float64)
        dlon_deg = float(sample["dx"])
        dlat_deg = float(sample["dy"])
        west_deg = float(sample["xmin"])
        north_deg = float(sample["ymin"])  # sic: the file's `ymin` is the north edge
    rows, cols = elevation.shape
    centre_lat_deg = north_deg - 0.5 * rows * dlat_deg
    centre_lon_deg = west_deg + 0.5 * cols * dlon_deg
    # Its true geometry: an AEQD at its own centre, on Earth whatever the body.
    true_crs = local_crs(Body.EARTH, centre_lat_deg, centre_lon_deg)
    resampled, origin = reproject_to_grid(
        elevation,
        Affine(dlon_deg, 0.0, west_deg, 0.0, -dlat_deg, north_deg),  # north-up
        pyproj.CRS.from_epsg(4326),
        true_crs,
        float(cell_size_m),
        f"matplotlib sample {JACKSBORO_SAMPLE}",
    )
    relocated_crs = local_crs(body, origin_lat_deg, origin_lon_deg)
    return Dem(
        elevation_m=resampled,
        cell_size_m=float(cell_size_m),
        origin_xy_m=origin,
        crs_wkt=relocated_crs.to_wkt(),
        nodata=~np.isfinite(resampled),
    )
