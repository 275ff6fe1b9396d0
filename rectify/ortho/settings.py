"""Settings of ``rectify ortho``: true orthophotos from a mesh or a cloud (frozen, checked
when made, like the pipeline's own in :mod:`rectify.settings`)."""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

from rectify.bounds import MAX_FACADE_M, bound_text
from rectify.errors import SettingsError
from rectify.grid import DEFAULT_MAX_PIXELS
from rectify.settings import OutputFormat, PointsFrame, RasterSettings, SolveSettings, choice


class OrthoSource(enum.StrEnum):
    """The 3D data a true orthophoto is made of: a triangle mesh or a coloured point cloud."""

    MESH = "mesh"
    CLOUD = "cloud"


class PlaneMode(enum.StrEnum):
    """How the facade frame of a true orthophoto is found: from ``--plane`` (three point ids
    or nine numbers), fitted to the points (``--plane-from-points``) or to the mesh/cloud
    (``--plane-fit``), or given by the caller (a project's photo-plane: the plane of its points)."""

    PLANE = "plane"
    FROM_POINTS = "from-points"
    FIT = "fit"
    GIVEN = "given"


#: Rasters of ``rectify ortho``: the GeoTIFF and the PNG view, the underlay of its drawing.
ORTHO_FORMATS = (OutputFormat.TIF, OutputFormat.PNG)
#: Cloud orthophotos fill holes up to about twice this many pixels wide.
DEFAULT_FILL_GAP_PX = 2
#: Memory the cloud hole filling may take for its structuring element, bytes: a square of
#: (2 g + 1)² bytes for ``--fill-gap g`` (the grid-sized buffers it shares with the splat).
FILL_GAP_MEMORY_BYTES = 1e9


#: The largest ``--fill-gap`` whose structuring element fits :data:`FILL_GAP_MEMORY_BYTES`.
MAX_FILL_GAP_PX = (math.isqrt(int(FILL_GAP_MEMORY_BYTES)) - 1) // 2


def check_fill_gap_memory(gap_px: int) -> None:
    """SettingsError naming ``--fill-gap`` when the (2 g + 1)² bytes of the hole filling's
    structuring element exceed :data:`FILL_GAP_MEMORY_BYTES`."""
    need = float(2 * gap_px + 1) ** 2
    if need > FILL_GAP_MEMORY_BYTES:
        raise SettingsError(
            f"--fill-gap {gap_px}: filling holes that wide needs {need / 1e9:.3g} GB, above the budget of "
            f"{FILL_GAP_MEMORY_BYTES / 1e9:g} GB; give at most --fill-gap {MAX_FILL_GAP_PX}"
        )


def _ortho_raster() -> RasterSettings:
    return RasterSettings(formats=ORTHO_FORMATS)


@dataclass(frozen=True)
class OrthoSettings:
    """Options of ``rectify ortho`` (see its help), checked when made.

    mesh, cloud : the 3D data (E, N, H metres), exactly one of them
    photo, camera, points : the photo that colours a mesh, its calibration and the 3D points
        (``id,E,N,H[,x_px,y_px][,role]``; pixels in ``points_frame``)
    plane : ``--plane`` text, "P1,P2,P3" (point ids of ``points``) or nine numbers E,N,H x 3
    plane_mode : :class:`PlaneMode`; None: from ``plane`` and the two flags below, exactly
        one of which is given. :attr:`PlaneMode.GIVEN` when the caller passes the frame.
    plane_from_points, plane_fit : ``--plane-from-points`` / ``--plane-fit`` (init only: they
        make ``plane_mode``)
    solve : :class:`SolveSettings` -- the drawing scale (``--scale``, whose design GSD is the
        output GSD when ``raster.gsd_m`` is not given), graphical error, and the significance
        level of the photo resection's blunder test
    raster : :class:`RasterSettings` -- output GSD (exactly one of it and the scale), extent
        in facade metres (None: the data's; within ±:data:`rectify.bounds.MAX_FACADE_M`), the
        size limit (``force``) and how the files are
        written (formats, default :data:`ORTHO_FORMATS`; compression; the DXF)
    fill_gap_px : cloud hole filling, pixels (0: none; at most :data:`MAX_FILL_GAP_PX`, whose
        structuring element fits :data:`FILL_GAP_MEMORY_BYTES`)
    chunk_points : points read at a time from a cloud (None: the reader's default)
    visibility : mesh + photo, test what the camera sees (False only for comparison)
    max_pixels : size limit of the output grid
    require_cover : the data must cover ``raster.extent`` (False: uncovered parts are nodata)

    Raises SettingsError naming the option when made with values that cannot be used.
    """

    mesh: str | None = None
    cloud: str | None = None
    photo: str | None = None
    camera: str | None = None
    points: str | None = None
    points_frame: PointsFrame = PointsFrame.DISPLAY
    plane: str | None = None
    plane_mode: PlaneMode | None = None
    plane_from_points: dataclasses.InitVar[bool] = False
    plane_fit: dataclasses.InitVar[bool] = False
    solve: SolveSettings = dataclasses.field(default_factory=SolveSettings)
    raster: RasterSettings = dataclasses.field(default_factory=_ortho_raster)
    fill_gap_px: int = DEFAULT_FILL_GAP_PX
    chunk_points: int | None = None
    visibility: bool = True
    max_pixels: float = DEFAULT_MAX_PIXELS
    require_cover: bool = True

    def __post_init__(self, plane_from_points: bool, plane_fit: bool):
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731  (frozen)
        if bool(self.mesh) == bool(self.cloud):
            raise SettingsError("give exactly one of --mesh FILE or --cloud FILE")
        put("points_frame", choice(PointsFrame, self.points_frame, "--points-frame"))
        put("plane_mode", _plane_mode(self.plane_mode, self.plane, plane_from_points, plane_fit))
        three_ids = self.plane_mode is PlaneMode.PLANE and len((self.plane or "").split(",")) == 3
        if (self.plane_mode is PlaneMode.FROM_POINTS or three_ids) and not self.points:
            raise SettingsError("--plane-from-points and --plane A,B,C (point ids) need --points")
        if self.photo and not (self.mesh and self.camera and self.points):
            raise SettingsError(
                "--photo colours a mesh: it needs --mesh, --camera and --points (3D control "
                "points with x_px, y_px marked on the photo)"
            )
        if (self.raster.gsd_m is None) == (self.solve.scale is None):
            raise SettingsError("give exactly one of --gsd METRES or --scale 1:N")
        if isinstance(self.fill_gap_px, bool) or not isinstance(self.fill_gap_px, int) or self.fill_gap_px < 0:
            raise SettingsError(f"--fill-gap {self.fill_gap_px}: must be 0 or more pixels")
        check_fill_gap_memory(self.fill_gap_px)
        _check_ortho_extent(self.raster.extent)

    @property
    def source_kind(self) -> OrthoSource:
        return OrthoSource.MESH if self.mesh else OrthoSource.CLOUD

    @property
    def source(self) -> str:
        """The path of the mesh or the cloud."""
        return str(self.mesh or self.cloud)

    def gsd(self) -> float:
        """The output pixel size in metres: ``raster.gsd_m``, else the design GSD of the scale."""
        if self.raster.gsd_m is not None:
            return self.raster.gsd_m
        gsd = self.solve.design_gsd_m()
        assert gsd is not None  # __post_init__: a scale when there is no GSD
        return gsd


def _check_ortho_extent(extent) -> None:
    """SettingsError naming ``--extent`` for a coordinate beyond :data:`rectify.bounds.MAX_FACADE_M`."""
    if extent is not None and not all(abs(v) <= MAX_FACADE_M for v in extent):
        raise SettingsError(
            f"--extent {','.join(f'{v:g}' for v in extent)}: facade coordinates must lie within "
            f"±{bound_text(MAX_FACADE_M, 'm')}; give the extent in facade metres"
        )


def _plane_mode(mode, plane: str | None, from_points: bool, fit: bool) -> PlaneMode:
    """The one way of finding the frame that ``mode`` and the options ask for; SettingsError
    when they ask for none or several."""
    if mode is not None and choice(PlaneMode, mode, "plane mode") is PlaneMode.GIVEN:
        return PlaneMode.GIVEN  # the caller's frame: the plane options are not used
    flags = ((PlaneMode.PLANE, bool(plane)), (PlaneMode.FROM_POINTS, from_points), (PlaneMode.FIT, fit))
    asked = {m for m, on in flags if on} | ({PlaneMode(mode)} if mode is not None else set())
    if len(asked) != 1 or (asked == {PlaneMode.PLANE} and not plane):
        raise SettingsError("give exactly one of --plane P1,P2,P3, --plane-from-points or --plane-fit")
    return asked.pop()
