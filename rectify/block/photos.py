"""The photos of a block as the adjustment sees them: a name, a fitted camera and the
undistorted pixels of the control and check points each photo holds (0, 1 or more)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rectify.camera import BrownCamera
from rectify.points import PointSet
from rectify.solution import DEFAULT_SIGMA_M, DEFAULT_SIGMA_PX


@dataclass(frozen=True, eq=False)
class BlockPhoto:
    """One photo of a block.

    name : its stem (unique in the block); camera : fitted to ``size`` (width, height);
    points : its PointSet (raw pixels, facade metres; any number of control points);
    control_uu, check_uu : (N, 2), (M, 2) undistorted pixels of its control and check points.
    """

    name: str
    camera: BrownCamera
    size: tuple[int, int]
    points: PointSet

    @property
    def control(self):
        return self.points.control

    @property
    def check(self):
        return self.points.check

    @property
    def control_ids(self) -> list[str]:
        return [p.id for p in self.points.control]

    @property
    def control_uu(self) -> np.ndarray:
        c = self.points.control
        return self.camera.undistort(self.points.uv("control"), ids=[p.id for p in c]) if c else np.zeros((0, 2))

    @property
    def check_uu(self) -> np.ndarray:
        c = self.points.check
        return self.camera.undistort(self.points.uv("check"), ids=[p.id for p in c]) if c else np.zeros((0, 2))

    def control_sigmas(self) -> tuple[np.ndarray, np.ndarray]:
        """(N,) stated sigma_px (pixels) and (N,) sigma_m (metres) of its control points, defaults filled."""
        c = self.points.control
        s_px = np.array([DEFAULT_SIGMA_PX if p.sigma_px is None else p.sigma_px for p in c], float)
        s_m = np.array([DEFAULT_SIGMA_M if p.sigma_m is None else p.sigma_m for p in c], float)
        return s_px, s_m
