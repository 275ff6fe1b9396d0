"""Float32 GeoTIFFs of quantities on a facade grid: relief allowance, depth, point density.

One file, one or more named float32 bands, ``nodata = NaN``, the same grid transform,
local engineering CRS, creation options and tags as :mod:`rectify.writers.geotiff`
(the image), so the rasters overlay the photo-plane exactly in QGIS. Bands come from a
function called per strip of rows, so a large grid never sits in memory twice:

    write_float_geotiff(path, grid, ["allowance_m", "per_10cm_m"],
                        lambda rows: relief.rasters(grid, rows), tags={...})

Written under a temporary name and renamed (:mod:`rectify.atomic`).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Sequence

import numpy as np

from rectify import __version__
from rectify.atomic import atomic_path
from rectify.errors import OutputError
from rectify.spatial.relief import section_rasters
from rectify.writers.geotiff import FACADE_CRS_NOTE, TILE, local_crs

__all__ = ["write_float_geotiff", "relief_geotiff", "relief_geotiff_from_section"]

_OPTIONS = dict(
    tiled=True,
    blockxsize=TILE,
    blockysize=TILE,
    compress="ZSTD",
    zstd_level=1,
    predictor=3,
    num_threads="ALL_CPUS",
    bigtiff="IF_SAFER",
    interleave="band",
)


def write_float_geotiff(
    path,
    grid,
    names: Sequence[str],
    strips: Callable[[slice], Sequence[np.ndarray]],
    *,
    tags: dict | None = None,
    crs_name: str | None = "facade plane",
    strip_rows: int = 2 * TILE,
) -> str:
    """Write ``len(names)`` float32 bands; ``strips(slice(r0, r1))`` returns one (r1-r0, width)
    array per band. Returns the path. Raises OutputError when the file cannot be written."""
    import rasterio  # heavy (GDAL): imported where a raster is written
    from rasterio.windows import Window

    path = os.fspath(path)
    profile = dict(
        driver="GTiff",
        width=int(grid.width),
        height=int(grid.height),
        count=len(names),
        dtype="float32",
        transform=grid.transform,
        nodata=float("nan"),
        **_OPTIONS,
    )
    if crs_name is not None:
        profile["crs"] = local_crs(crs_name)
    all_tags = {
        "rectify_version": __version__,
        "facade_crs": FACADE_CRS_NOTE,
        "TIFFTAG_SOFTWARE": f"rectify {__version__}",
    }
    all_tags.update({str(k): str(v) for k, v in (tags or {}).items() if v is not None})
    try:
        with contextlib.ExitStack() as stack:
            tmp = stack.enter_context(atomic_path(path))
            ds = stack.enter_context(rasterio.open(tmp, "w", **profile))
            for i, name in enumerate(names, start=1):
                ds.set_band_description(i, name)
            ds.update_tags(**all_tags)
            for r0 in range(0, grid.height, strip_rows):
                r1 = min(grid.height, r0 + strip_rows)
                bands = strips(slice(r0, r1))
                buf = np.stack([np.asarray(b, np.float32) for b in bands])
                if buf.shape != (len(names), r1 - r0, grid.width):
                    raise ValueError(f"strip has shape {buf.shape}, expected {(len(names), r1 - r0, grid.width)}")
                ds.write(buf, window=Window(0, r0, grid.width, r1 - r0))
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc}") from exc
    return path


def relief_geotiff(path, grid, relief, tags: dict | None = None, crs_name: str | None = "facade plane") -> str:
    """The relief allowance map: band 1 allowance (metres off the plane still within
    tolerance, capped at D), band 2 displacement per 10 cm of relief (metres)."""
    t = {
        "quantity": "relief allowance",
        "distance_to_plane_m": relief.D,
        "foot_point_m": "%.4f,%.4f" % relief.pose.foot_xy,
        "tolerance_m": relief.tolerance_m,
        "formula": "allowance = tolerance x D / rho; displacement = rho x depth / D",
    }
    t.update(tags or {})
    return write_float_geotiff(
        path,
        grid,
        ["relief allowance (m)", "displacement per 10 cm of relief (m)"],
        lambda rows: relief.rasters(grid, rows),
        tags=t,
        crs_name=crs_name,
    )


def relief_geotiff_from_section(path, grid, section: dict | None, crs_name: str | None = "facade plane") -> str | None:
    """The relief allowance map of a report's ``relief`` section on ``grid`` (bands as
    :func:`relief_geotiff`); None, and nothing written, when the pose is unknown."""
    if not section or not section.get("pose_known"):
        return None
    t = {
        "quantity": "relief allowance",
        "distance_to_plane_m": section["distance_m"],
        "foot_point_m": "%.4f,%.4f" % tuple(section["foot_point_m"]),
        "tolerance_m": section["tolerance_m"],
        "formula": "allowance = tolerance x D / rho; displacement = rho x depth / D",
    }
    return write_float_geotiff(
        path,
        grid,
        ["relief allowance (m)", "displacement per 10 cm of relief (m)"],
        lambda rows: section_rasters(section, grid, rows),
        tags=t,
        crs_name=crs_name,
    )
