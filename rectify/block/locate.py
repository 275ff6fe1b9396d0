"""Points located by the adjusted photos of a block, the photos held fixed: check points seen
in one or several photos (with their sigma), and ties whose every observation was rejected
(tested as a whole)."""

from __future__ import annotations

import numpy as np


def intersect(transforms, seen) -> tuple[np.ndarray, float]:
    """(XY (2,), sum of squared whitened residuals) of a point seen as [(photo, undistorted
    pixel (2,), sigma_px)], the photos fixed (Gauss-Newton from the mean of its mapped pixels)."""
    XY = np.mean([transforms[j](u[None])[0] for j, u, _ in seen], axis=0)
    Gs = [np.linalg.inv(transforms[j].params) for j, _, _ in seen]
    r = np.zeros(0)
    for _ in range(10):
        r = np.concatenate([(_project(G, XY) - u) / s for G, (_, u, s) in zip(Gs, seen)])
        B = np.vstack([_dproj_dxy(G, XY) / s for G, (_, _, s) in zip(Gs, seen)])
        step = np.linalg.lstsq(B, -r, rcond=None)[0]
        XY = XY + step
        if np.linalg.norm(step) < 1e-12:
            break
    r = np.concatenate([(_project(G, XY) - u) / s for G, (_, u, s) in zip(Gs, seen)])
    return XY, float(r @ r)


def locate_points(transforms, sightings: dict[str, list[tuple[int, np.ndarray, float]]]) -> dict:
    """Facade positions of points seen in one or several photos (check points), the photos fixed.

    transforms : per photo its adjusted :class:`~rectify.homography.ProjectiveTransform` (with
    covariance); sightings : id -> [(photo, undistorted pixel (2,), sigma_px)]. Returns id -> (XY (2,),
    cov (2, 2) m^2): the pixels' stated precision propagated through the adjusted photos, plus
    the photos' own covariance at the point (averaged as if the photos were independent; the
    ties correlate them, so this is an upper bound for several photos).
    """
    out = {}
    for pid, seen in sightings.items():
        XY, _ = intersect(transforms, seen)
        B = np.vstack([_dproj_dxy(np.linalg.inv(transforms[j].params), XY) / s for j, _, s in seen])
        cov = np.linalg.inv(B.T @ B)
        for j, u, _s in seen:
            c = transforms[j].locate(u[None])[1]
            if c is not None:
                cov = cov + c[0] / len(seen) ** 2
        out[pid] = (XY, cov)
    return out


def _project(G: np.ndarray, XY: np.ndarray):
    p = G @ np.array([XY[0], XY[1], 1.0])
    return p[:2] / p[2]


def _dproj_dxy(G: np.ndarray, XY: np.ndarray) -> np.ndarray:
    p = G @ np.array([XY[0], XY[1], 1.0])
    u = p[:2] / p[2]
    return (G[:2, :2] - u[:, None] * G[2:3, :2]) / p[2]
