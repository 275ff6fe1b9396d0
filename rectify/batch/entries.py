"""What a project file holds once read: its settings, cameras, facades and photos (frozen
dataclasses with absolute paths), made by :func:`rectify.batch.project.load_project`."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

from rectify.errors import SettingsError
from rectify.settings import DEFAULT_FORMATS, RasterSettings, SheetSettings, SolveSettings, SurfaceSettings
from rectify.specs import Spec

__all__ = ["ProjectSettings", "CameraEntry", "PhotoEntry", "FacadeEntry", "Project"]


@dataclass(frozen=True)
class ProjectSettings:
    """The ``[project]`` table.

    name : the project's name; output : absolute path of the default output folder
    solve : the :class:`~rectify.settings.SolveSettings` of every facade (its ``gsd_m`` is
        None: a "K gsd" tolerance refers to each facade's output GSD)
    raster : the :class:`~rectify.settings.RasterSettings` of every facade before its own
        ``gsd`` and ``extent`` (:meth:`Project.raster_settings`); its formats, DXF and sheet
        follow ``formats``, ``sheet`` and ``paper`` (set here when the settings are made)
    formats : as given; None means the defaults of ``rectify image``
        (rectify.settings.DEFAULT_FORMATS) plus "dxf" (the CAD drawing, rectify.writers.dxf)
        and "pdf" (the drawing sheet)
    points_frame : the frame of the points files' pixels unless a photo says otherwise
    sheet, paper : the PDF drawing sheets and their paper
    """

    name: str
    output: str
    solve: SolveSettings = SolveSettings()
    raster: RasterSettings = RasterSettings()
    formats: tuple[str, ...] | None = None
    points_frame: str = "display"
    sheet: bool = True
    paper: str = "A3"

    def __post_init__(self):
        raster_formats = tuple(f for f in self.formats if f not in ("dxf", "pdf")) if self.formats else DEFAULT_FORMATS
        raster = dataclasses.replace(
            self.raster,
            formats=raster_formats,
            dxf=self.dxf,
            sheet=SheetSettings(self.paper, project=self.name) if self.sheets else None,
        )
        object.__setattr__(self, "raster", raster)  # frozen

    @property
    def dxf(self) -> bool:
        """Whether each facade also gets its DXF drawing ``<id>.dxf``."""
        return self.formats is None or "dxf" in self.formats

    @property
    def sheets(self) -> bool:
        """Whether each facade gets its PDF drawing sheet ``<id>.pdf`` (and the project a cover)."""
        return self.sheet and (self.formats is None or "pdf" in self.formats)


@dataclass(frozen=True)
class CameraEntry:
    """A ``[[camera]]``: ``file`` (absolute path) or ``preset`` (lower-case name)."""

    id: str
    file: str | None = None
    preset: str | None = None

    @property
    def spec(self) -> str:
        """What :func:`rectify.formats.camera_files.read_camera` takes: the path or ``preset:NAME``."""
        return self.file if self.file is not None else f"preset:{self.preset}"


@dataclass(frozen=True)
class PhotoEntry:
    """A ``[[facade.photo]]``: absolute paths; ``camera`` is a camera id or None."""

    image: str
    points: str | None
    camera: str | None = None
    points_frame: str | None = None
    coords: str | None = None  # instead of points: targets measured on the photo
    targets: str | None = None  # with coords: "aruco:DICT_..." (coded markers)
    seed: str | None = None  # with coords: hand-marked seeds of uncoded targets
    target_size: float | None = None  # with coords: the uncoded targets' disc radius, metres
    plane: tuple[str, ...] | None = None  # control points that define the wall plane (None: robust fit)


@dataclass(frozen=True)
class FacadeEntry:
    """A ``[[facade]]``. extent : (x0, y0, x1, y1) metres or None; gsd_m : metres or None;
    blend : how a mosaic's photos are blended (None: rectify.mosaic's default); spec : the
    facade's survey specification (None: the project's); block : several photos are adjusted
    as one block with tie points (rectify.block), False: each alone, montaged."""

    id: str
    photos: tuple[PhotoEntry, ...]
    extent: tuple[float, float, float, float] | None = None
    gsd_m: float | None = None
    roof: bool = False
    blend: str | None = None
    mesh: str | None = None
    cloud: str | None = None
    spec: Spec | None = None  # this facade's survey specification (None: the project's)
    planes: str | None = None  # a stepped wall: the parts' GeoJSON (read and checked at load)
    surface: SurfaceSettings | None = None  # a developed cylinder or cone
    block: bool = True
    plan: str | None = None  # an earlier photo-plane's report: the photo is registered to it

    @property
    def is_mosaic(self) -> bool:
        return len(self.photos) > 1


@dataclass(frozen=True)
class Project:
    """A loaded project file.

    path : absolute path of the project file; root : its folder (paths were relative to it)
    building : the ``[building]`` table validated by rectify.model (a Building), or None when absent
    building_table : the raw ``[building]`` table or None
    """

    path: str
    settings: ProjectSettings
    cameras: tuple[CameraEntry, ...]
    facades: tuple[FacadeEntry, ...]
    building: object | None = None
    building_table: dict | None = None
    notes: tuple[str, ...] = ()

    @property
    def root(self) -> str:
        return os.path.dirname(self.path)

    @property
    def facade_ids(self) -> tuple[str, ...]:
        return tuple(f.id for f in self.facades)

    def camera(self, camera_id: str | None) -> CameraEntry | None:
        if camera_id is None:
            return None
        return next(c for c in self.cameras if c.id == camera_id)

    def facade(self, facade_id: str) -> FacadeEntry:
        for f in self.facades:
            if f.id == facade_id:
                return f
        raise SettingsError(f"{self.path}: no facade {facade_id!r}; facades: {', '.join(self.facade_ids)}")

    def camera_spec(self, photo: PhotoEntry) -> str | None:
        cam = self.camera(photo.camera)
        return None if cam is None else cam.spec

    def without_dxf(self) -> Project:
        """This project with "dxf" taken out of its output formats (the raster formats kept)."""
        s = self.settings
        formats = tuple(f for f in (s.formats or (*DEFAULT_FORMATS, "pdf")) if f != "dxf")
        return dataclasses.replace(self, settings=dataclasses.replace(s, formats=formats))

    def without_sheet(self) -> Project:
        """This project without the PDF drawing sheets (``rectify batch --no-sheet``)."""
        return dataclasses.replace(self, settings=dataclasses.replace(self.settings, sheet=False))

    def with_spec(self, spec: str) -> Project:
        """This project judged by ``spec`` on every facade (``rectify batch --spec``): SettingsError
        naming the value when it is unknown or not defined at the project's scale."""
        solve = dataclasses.replace(self.settings.solve, spec=Spec.parse(spec))
        facades = tuple(dataclasses.replace(f, spec=None) for f in self.facades)
        return dataclasses.replace(self, settings=dataclasses.replace(self.settings, solve=solve), facades=facades)

    def solve_settings(self, facade: FacadeEntry) -> SolveSettings:
        """The :class:`rectify.settings.SolveSettings` of one facade: the project's, with the
        facade's own specification when it has one."""
        solve = self.settings.solve
        return solve if facade.spec is None else dataclasses.replace(solve, spec=facade.spec)

    def raster_settings(self, facade: FacadeEntry) -> RasterSettings:
        """The :class:`rectify.settings.RasterSettings` of one facade: the project's, with the
        facade's own extent and, when it has one, its gsd."""
        raster = self.settings.raster
        gsd = facade.gsd_m if facade.gsd_m is not None else raster.gsd_m
        return dataclasses.replace(raster, gsd_m=gsd, extent=facade.extent)
