"""Synthetic 4-facade box used by the tests of rectify/model/* (imported by the other
tests/test_model_*.py files), and checks that the synthetic ground truth itself is right.

The box: footprint 12 m x 8 m (corners (0, 0), (12, 0), (12, 8), (0, 8), counter-clockwise
from above), height 6 m. Each wall has a synthetic *rectified* facade raster made
directly (no photo pipeline): an :class:`~rectify.grid.OutputGrid` whose extent is a bit
larger than the wall, and an image with quadrant targets at known facade (X, Y).
The east facade is deliberately narrower than its wall (X 1.0 to 6.0 of 0 to 8 m) and has
a corner without photo (valid = False), so grey must show there.

Truth is computed here independently of the library: for wall k running from corner P_i
to P_j, a facade point (X, Y) sits at (E, N) = P_i + (X - x_offset) (P_j - P_i)/|P_j - P_i|,
Z = Y.
"""

from __future__ import annotations

import numpy as np
from affine import Affine

from rectify.grid import OutputGrid
from rectify.model.building import Building
from rectify.model.raster import FacadeRaster
from rectify.synthetic import facade_texture, find_targets

FOOTPRINT = [[0.0, 0.0], [12.0, 0.0], [12.0, 8.0], [0.0, 8.0]]
HEIGHT = 6.0
PPM = 50.0  # raster pixels per metre: GSD 2 cm
GSD = 1.0 / PPM
RADIUS_M = 0.15  # target radius
IDS = ("south", "east", "north", "west")
#: facade extent of each raster (x0, y0, x1, y1) metres; the east one is narrower than its wall
EXTENTS = {
    "south": (-0.2, -0.1, 12.3, 6.2),
    "east": (1.0, -0.1, 6.0, 6.2),
    "north": (-0.3, -0.2, 12.2, 6.1),
    "west": (-0.1, -0.1, 8.2, 6.3),
}


def wall_targets(fid: str) -> dict:
    """Target id -> facade (X, Y) metres, irregularly placed inside the wall (and raster)."""
    x0, _, x1, _ = EXTENTS[fid]
    lo, hi = max(0.0, x0) + 0.6, min(x1, 12.0 if fid in ("south", "north") else 8.0) - 0.6
    frac = [(0.07, 0.12), (0.93, 0.17), (0.51, 0.49), (0.13, 0.83), (0.77, 0.88), (0.33, 0.61)]
    return {
        f"{fid[0].upper()}{k + 1}": (lo + fx * (hi - lo), 0.5 + fy * (HEIGHT - 1.0)) for k, (fx, fy) in enumerate(frac)
    }


def make_raster(fid: str, seed: int = 0):
    """(image BGR uint8, valid (H, W) bool, OutputGrid, targets dict) of one synthetic facade."""
    x0, y0, x1, y1 = EXTENTS[fid]
    tex_targets = {k: (X - x0, Y - y0) for k, (X, Y) in wall_targets(fid).items()}
    tex = facade_texture(
        x1 - x0, y1 - y0, px_per_m=PPM, seed=seed, targets=tex_targets, target_radius_m=RADIUS_M, labels=False
    )
    grid = OutputGrid(Affine.translation(x0, y1) @ Affine.scale(GSD, -GSD), tex.image.shape[1], tex.image.shape[0])
    valid = np.ones(grid.shape, bool)
    if fid == "east":
        valid[:40, -60:] = False  # top-right corner without photo (0.8 m x 1.2 m)
    image = tex.image.copy()
    image[~valid] = 0  # as rectify's GeoTIFF writer stores it
    return image, valid, grid, wall_targets(fid)


def box_table(**over) -> dict:
    table = {
        "footprint": FOOTPRINT,
        "height": HEIGHT,
        "wall": [{"facade": fid, "edge": [k, (k + 1) % 4]} for k, fid in enumerate(IDS)],
    }
    table.update(over)
    return table


def box(max_texture_px: int = 8192, **kw):
    """(Building, {facade id: FacadeRaster}, {facade id: targets}) of the synthetic box."""
    building = Building.from_table(box_table(), set(IDS), "box.toml")
    rasters, targets = {}, {}
    for seed, fid in enumerate(IDS):
        image, valid, grid, tg = make_raster(fid, seed)
        rasters[fid] = FacadeRaster((image, valid, grid))
        targets[fid] = tg
    return building, rasters, targets


def facade_to_site(fid: str, XY, x_offset: float = 0.0) -> np.ndarray:
    """Independent truth: facade (N, 2) metres of wall ``fid`` -> site (N, 3) (E, N, Z)."""
    k = IDS.index(fid)
    Pi, Pj = np.array(FOOTPRINT[k]), np.array(FOOTPRINT[(k + 1) % 4])
    t = (Pj - Pi) / np.linalg.norm(Pj - Pi)
    XY = np.asarray(XY, float).reshape(-1, 2)
    EN = Pi + (XY[:, :1] - x_offset) * t
    return np.column_stack([EN, XY[:, 1]])


def locate_in_texture(image, uv, radius_px) -> np.ndarray:
    """Measure quadrant targets in a texture near uv (N, 2) (corner based, v down):
    returns their (col, row) pixel-centre positions, NaN where not found."""
    h, w = image.shape[:2]
    approx = np.asarray(uv, float) * [w, h] - 0.5
    return find_targets(image, approx, radius_px, strict=False)


def barycentric_uv(vertices, triangles, uv, P) -> np.ndarray:
    """uv (N, 2) at site points P (N, 3) lying on a planar mesh (vertices (V, 3),
    triangles (T, 3), uv (V, 2)), by barycentric interpolation in the containing triangle."""
    out = np.full((len(P), 2), np.nan)
    for n, p in enumerate(np.asarray(P, float)):
        for tri in triangles:
            a, b, c = vertices[tri]
            m = np.column_stack([b - a, c - a])
            lam, res, *_ = np.linalg.lstsq(m, p - a, rcond=None)
            l1, l2 = lam
            if l1 >= -1e-9 and l2 >= -1e-9 and l1 + l2 <= 1 + 1e-9 and np.linalg.norm(m @ lam - (p - a)) < 1e-6:
                out[n] = (1 - l1 - l2) * uv[tri[0]] + l1 * uv[tri[1]] + l2 * uv[tri[2]]
                break
    return out


# ---- the ground truth itself -----------------------------------------------------------
def test_synthetic_targets_are_where_stated():
    """Targets measured in the synthetic raster sit at the stated facade XY (< 0.1 px)."""
    for fid in IDS:
        image, valid, grid, targets = make_raster(fid)
        XY = np.array(list(targets.values()))
        colrow = grid.xy_to_colrow(XY)
        found = find_targets(image, colrow, RADIUS_M * PPM)
        assert np.abs(found - colrow).max() < 0.1, fid


def test_facade_to_site_truth():
    np.testing.assert_allclose(facade_to_site("south", [[0, 0], [12, 6]]), [[0, 0, 0], [12, 0, 6]])
    np.testing.assert_allclose(facade_to_site("east", [[0, 0], [8, 6]]), [[12, 0, 0], [12, 8, 6]])
    np.testing.assert_allclose(facade_to_site("north", [[0, 0], [12, 6]]), [[12, 8, 0], [0, 8, 6]])
    np.testing.assert_allclose(facade_to_site("west", [[0, 0], [8, 6]]), [[0, 8, 0], [0, 0, 6]])
