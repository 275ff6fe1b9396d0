"""What the app's download buttons call each file and the MIME type they send (plain, no Streamlit)."""

from __future__ import annotations

import os

__all__ = ["MIME", "LABELS", "SUFFIX_LABELS", "download_label"]

MIME = {
    ".tif": "image/tiff",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".html": "text/html",
    ".json": "application/json",
    ".csv": "text/csv",
    ".dxf": "image/vnd.dxf",
    ".geojson": "application/geo+json",
    ".glb": "model/gltf-binary",
    ".zip": "application/zip",
}
LABELS = {
    ".tif": "GeoTIFF",
    ".png": "PNG",
    ".jpg": "JPEG",
    ".pgw": "PNG world file",
    ".jgw": "JPEG world file",
    ".tfw": "TIFF world file",
    ".dxf": "DXF drawing",
    ".html": "HTML report",
    ".json": "JSON report",
    ".csv": "points CSV",
    ".points": "QGIS .points",
    ".geojson": "elements GeoJSON",
    ".glb": "3D model GLB",
    ".dae": "3D model COLLADA",
    ".obj": "3D model OBJ",
    ".zip": "archive",
    ".pdf": "PDF drawing sheet",
}


#: Files whose kind the extension does not tell (several GeoTIFFs of one run).
SUFFIX_LABELS = (
    (".relief.tif", "relief allowance map GeoTIFF"),
    (".sigma.tif", "sigma map GeoTIFF"),
    (".difference.tif", "difference GeoTIFF"),
    (".gsd.tif", "GSD map GeoTIFF"),
    (".elements.geojson", "elements GeoJSON"),
    (".planes.geojson", "stepped parts GeoJSON"),
    (".reviewed.geojson", "reviewed changes GeoJSON"),
    (".reviewed.dxf", "reviewed changes DXF"),
)


def download_label(name: str) -> str:
    """What a download button calls file ``name``: its kind, told apart from the others of its
    extension (the photo-plane's GeoTIFF is "GeoTIFF", its relief map is not)."""
    low = name.lower()
    for suffix, what in SUFFIX_LABELS:
        if low.endswith(suffix):
            return what
    ext = os.path.splitext(low)[1]
    return LABELS.get(ext, ext)
