"""Survey project files: a building's facades, photos and cameras in one TOML file.

:func:`load_project` reads a project file (TOML, :mod:`tomllib`) into frozen dataclasses
and validates it strictly: an unknown key, a value of the wrong type, a file that does not
exist, a photo naming an undefined camera, two facades with the same id, or a facade id
that is unsafe as a file name is an error (:class:`~rectify.errors.SettingsError`, or
:class:`~rectify.errors.InputFileError` for files) that names the project file, the table
and the key. Paths are relative to the project file's folder. Nothing is decoded here:
photos, points and calibrations are read when a facade is rectified (rectify.batch.runner), so a
broken photo fails only its own facade.

The schema, as documented for users, is :data:`SCHEMA_MARKDOWN` (also returned by
:func:`schema_markdown`).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
import tomllib
from dataclasses import dataclass

from rectify.errors import InputFileError, SettingsError
from rectify.formats.camera_files import PRESETS
from rectify.formats.text import excerpt, read_text
from rectify.model.building import Building
from rectify.paper import parse_paper
from rectify.settings import (
    DEFAULT_FORMATS,
    Antialias,
    Blend,
    Compression,
    Interpolation,
    OutputFormat,
    PointsFrame,
    RasterSettings,
    SheetSettings,
    SolveSettings,
)
from rectify.targets.coded import marker_dictionary, parse_targets_spec
from rectify.tolerance import ToleranceRule, graphical_error_m, parse_scale

SCHEMA_MARKDOWN = """\
### Project file (`rectify batch PROJECT.toml`)

A project is one TOML file. Paths in it are relative to the folder of the project file
and must stay inside it: an absolute path, `../` that climbs out, `~` or a symbolic link
leading out is refused unless `[project] allow_outside = true` or `rectify batch
--allow-outside` says so (a project received from someone else then cannot read or
write files elsewhere on your disk).
Every key is checked: a misspelt key, a value of the wrong type, a missing file, a photo
naming an undefined camera or two facades with the same id stop the run before any work,
with a message naming the file, the table and the key.

```toml
[project]
name = "Case study"          # optional; default: the project file's name
scale = "1:50"               # drawing scale; needed unless a gsd is given
# graphical_error_mm = 0.2   # 0.1-0.2; E_GR = this x scale denominator
# tolerance = "egr"          # "egr", "2.5gsd", "12mm" or a number in metres
# gsd = 0.005                # output pixel size in metres (default: design GSD = E_GR / 2)
# interpolation = "cubic"    # nearest | linear | cubic | lanczos
# antialias = "auto"         # auto | on | off
# formats = ["tif", "jpg", "dxf", "pdf"]  # any of tif, png, jpg, dxf, pdf (default: `rectify image`'s + dxf + pdf)
# sheet = true               # the PDF drawing sheet per facade and the cover project.sheets.pdf
# paper = "A3"               # paper of the sheets: A0..A4 or "WxHmm"
# compress = "deflate"       # GeoTIFF compression: deflate | lzw | zstd | jpeg | none
# cog = false                # write Cloud-Optimised GeoTIFFs with overviews
# drop_outliers = false      # exclude control points flagged as blunders and refit
# alpha = 0.001              # significance level of the blunder test
# points_frame = "display"   # display | raw: frame of the pixel coordinates in points files
# margin = 0.05              # automatic extent: control/check points plus this share
# allow_large = false        # allow outputs beyond the size limit
# output = "rectified"       # output folder when `-o` is not given
# allow_outside = false      # allow paths outside the project folder (absolute, "../", "~")

[[camera]]
id = "dslr"
file = "cameras/pentax.xml"  # a calibration file (OpenCV YAML/XML, Metashape XML, ...)
# preset = "pentax-kx"       # ... or a preset instead of a file

[[facade]]
id = "south"                 # letters, digits, "_", "-", "."; names the output folder and files
# extent = [0, 0, 12, 8]     # x0, y0, x1, y1 in facade metres (default: automatic)
# gsd = 0.01                 # this facade's output pixel size (overrides [project] gsd)
# roof = false               # a roof plane (for the 3D model)
# blend = "feather"          # mosaics: feather | multiband
# mesh = "3d/south.ply"      # also a true orthophoto from a mesh (coloured by the photo) ...
# cloud = "3d/south.laz"     # ... or from a coloured point cloud (E, N, H points needed)

[[facade.photo]]             # one photo: a single-photo facade; several: a mosaic
image = "photos/south_1.jpg"
points = "points/south_1.csv"
camera = "dslr"              # a [[camera]] id; leave it out for no distortion correction
# points_frame = "raw"       # overrides [project] points_frame for this photo
# coords = "targets.csv"     # instead of points: target coordinates, measured on the photo,
# targets = "aruco:DICT_4X4_50"  # ... coded markers found with no click,
# seed = "seed/south_1.csv"  # ... or uncoded targets from four marked by hand

# [building]                 # optional: the 3D box model (see `rectify model`)
```

| table | key | type | default | meaning |
| --- | --- | --- | --- | --- |
| `[project]` | `name` | string | file name | title of the project report |
| | `scale` | string or number | none | drawing scale `1:N`; sets E_GR and the design GSD |
| | `graphical_error_mm` | number | 0.2 | graphical error of the drawing, 0.05-0.5 mm |
| | `tolerance` | string or number | `"egr"` | `"egr"`, `"K gsd"` (e.g. `"2.5gsd"`), a length (`"12mm"`) or metres |
| | `gsd` | number | design GSD | output pixel size in metres |
| | `interpolation` | string | `"cubic"` | `nearest`, `linear`, `cubic`, `lanczos` |
| | `antialias` | string | `"auto"` | `auto`, `on`, `off` |
| | `formats` | list of strings | `rectify image`'s, `dxf` and `pdf` | any of `tif`, `png`, `jpg`, `dxf` (the CAD drawing), `pdf` (the drawing sheet) |
| | `sheet` | boolean | true | the PDF drawing sheet `<id>.pdf` at the scale (needs `scale`) and the cover `project.sheets.pdf` |
| | `paper` | string | `"A3"` | paper of the sheets: `A0`..`A4` or `"WxHmm"` (split over numbered sheets when too big) |
| | `compress` | string | `"deflate"` | GeoTIFF compression: `deflate`, `lzw`, `zstd`, `jpeg`, `none` (README: who reads which) |
| | `cog` | boolean | false | Cloud-Optimised GeoTIFFs with overviews |
| | `drop_outliers` | boolean | false | exclude flagged blunders and refit |
| | `alpha` | number | 0.001 | significance level of the blunder test |
| | `points_frame` | string | `"display"` | `display` (as a viewer shows the photo) or `raw` |
| | `margin` | number | 0.05 | margin of the automatic extent |
| | `allow_large` | boolean | false | allow outputs larger than the size limit |
| | `output` | string (path) | `"rectified"` | output folder when `-o` is not given |
| | `allow_outside` | boolean | false | allow paths that lead outside the project folder (also `--allow-outside`) |
| `[[camera]]` | `id` | string | required | referred to by `[[facade.photo]] camera` |
| | `file` | string (path) | | calibration file; exactly one of `file` and `preset` |
| | `preset` | string | | `canon-eos-100d`, `pentax-kx`, `huawei-p20-pro`, `xiaomi-mi-4k` |
| `[[facade]]` | `id` | string | required | unique (also ignoring case); letters, digits, `_ - .` |
| | `extent` | 4 numbers | automatic | `[x0, y0, x1, y1]` in facade metres, outer pixel edges |
| | `gsd` | number | `[project] gsd` | this facade's output pixel size in metres |
| | `roof` | boolean | false | the facade is a roof plane (3D model) |
| | `blend` | string | `"feather"` | a mosaic's seams: `feather` or `multiband` |
| | `mesh` | string (path) | none | facade mesh (PLY, OBJ, GLB; E, N, H): also writes `<id>.ortho.*`, the true orthophoto coloured by the photo |
| | `cloud` | string (path) | none | coloured point cloud (LAS, LAZ, E57, PLY): also writes `<id>.ortho.*` |
| `[[facade.photo]]` | `image` | string (path) | required | the photo |
| | `points` | string (path) | required (or `coords`) | control/check points (CSV or QGIS `.points`) |
| | `coords` | string (path) | none | instead of `points`: target coordinates, measured on the photo (`rectify targets`) |
| | `targets` | string | none | with `coords`: coded markers, `"aruco:DICT_4X4_50"` (any OpenCV dictionary) |
| | `seed` | string (path) | none | with `coords`: four or more uncoded targets marked by hand, `id,x_px,y_px` |
| | `camera` | string | none | a `[[camera]]` id; none: no distortion correction |
| | `points_frame` | string | `[project] points_frame` | frame of this photo's points |
| `[building]` | | table | none | checked by the 3D model (`rectify model`) |

`rectify batch` writes, for every facade, `OUTDIR/<id>/<id>.tif`, the view (`.png` or
`.jpg` with its world file), the CAD drawing `<id>.dxf` (the view as its underlay) and
`<id>.report.json` / `.report.html`; for the project `OUTDIR/project.report.json` and
`OUTDIR/project.report.html` (one row per facade); with a `[building]` table the 3D model
in `OUTDIR/model/`.
"""


def schema_markdown() -> str:
    """The project file schema as Markdown (for the README)."""
    return SCHEMA_MARKDOWN


# Choices checked here so that a typo stops the run before any facade is processed, with
# the file and key named (the enums of rectify.settings).
INTERPOLATIONS = tuple(m.value for m in Interpolation)
ANTIALIAS = tuple(m.value for m in Antialias)
RASTER_FORMATS = tuple(m.value for m in OutputFormat)
FORMATS = RASTER_FORMATS + ("dxf", "pdf")
POINT_FRAMES = tuple(m.value for m in PointsFrame)
BLENDS = tuple(m.value for m in Blend)  # rectify.mosaic.rectify_mosaic(blend=...)
DEFAULT_OUTPUT = "rectified"

#: Facade ids name folders and files on every platform: a conservative portable set.
_SAFE_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")
_WINDOWS_DEVICES = {"con", "prn", "aux", "nul", *(f"com{i}" for i in range(1, 10)), *(f"lpt{i}" for i in range(1, 10))}
#: Names in the output folder that belong to the project, not to a facade.
RESERVED_IDS = ("model", "project.report.json", "project.report.html", "project.sheets.pdf")


# ---------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class ProjectSettings:
    """The ``[project]`` table. Lengths in metres except ``graphical_error_mm``.

    output : absolute path of the default output folder.
    formats : None means the defaults of ``rectify image`` (rectify.settings.DEFAULT_FORMATS)
        plus "dxf" (the CAD drawing, rectify.writers.dxf).
    """

    name: str
    output: str
    scale: str | None = None
    graphical_error_mm: float = 0.2
    tolerance: str = "egr"
    gsd_m: float | None = None
    interpolation: str | None = None
    antialias: str = "auto"
    formats: tuple[str, ...] | None = None
    drop_outliers: bool = False
    alpha: float = 0.001
    points_frame: str = "display"
    margin: float = 0.05
    allow_large: bool = False
    sheet: bool = True
    paper: str = "A3"
    compress: str = "deflate"
    cog: bool = False

    @property
    def dxf(self) -> bool:
        """Whether each facade also gets its DXF drawing ``<id>.dxf``."""
        return self.formats is None or "dxf" in self.formats

    @property
    def sheets(self) -> bool:
        """Whether each facade gets its PDF drawing sheet ``<id>.pdf`` (and the project a cover)."""
        return self.sheet and (self.formats is None or "pdf" in self.formats)

    def solve_settings(self) -> SolveSettings:
        """The :class:`rectify.settings.SolveSettings` of every facade (gsd is the raster's)."""
        return SolveSettings(
            scale=self.scale,
            graphical_error_mm=self.graphical_error_mm,
            tolerance=self.tolerance,
            drop_outliers=self.drop_outliers,
            alpha=self.alpha,
        )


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


@dataclass(frozen=True)
class FacadeEntry:
    """A ``[[facade]]``. extent : (x0, y0, x1, y1) metres or None; gsd_m : metres or None;
    blend : how a mosaic's photos are blended (None: rectify.mosaic's default)."""

    id: str
    photos: tuple[PhotoEntry, ...]
    extent: tuple[float, float, float, float] | None = None
    gsd_m: float | None = None
    roof: bool = False
    blend: str | None = None
    mesh: str | None = None
    cloud: str | None = None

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

    def raster_settings(self, facade: FacadeEntry) -> RasterSettings:
        """The :class:`rectify.settings.RasterSettings` of one facade."""
        s = self.settings
        return RasterSettings(
            gsd_m=facade.gsd_m if facade.gsd_m is not None else s.gsd_m,
            extent=facade.extent,
            interpolation=s.interpolation,
            antialias=s.antialias,
            formats=tuple(f for f in s.formats if f not in ("dxf", "pdf")) if s.formats else tuple(DEFAULT_FORMATS),
            margin=s.margin,
            force=s.allow_large,
            dxf=s.dxf,
            compress=s.compress,
            cog=s.cog,
            sheet=SheetSettings(s.paper, project=s.name) if s.sheets else None,
        )


# ---------------------------------------------------------------------------- paths
@dataclass(frozen=True)
class ProjectRoot:
    """The folder that a project's paths are relative to, and how far they may reach.

    outside : paths may lead anywhere (``--allow-outside`` or ``allow_outside = true``);
    confine : the project came from someone else (the app's upload): every path must
    resolve inside ``folder`` -- symbolic links followed -- and ``allow_outside`` is refused.
    """

    folder: str
    outside: bool = False
    confine: bool = False

    def leaves(self, value: str, full: str) -> str | None:
        """Why the path ``value`` (``full`` once joined to the folder) leads outside, or None."""
        if value.startswith("~"):
            return "starts with '~' (a home folder), outside the project folder"
        if os.path.isabs(value) or os.path.splitdrive(value)[0]:
            return "is an absolute path, outside the project folder"
        if not _inside(full, os.path.normpath(self.folder)):
            return "climbs out of the project folder with '..'"
        if not _inside(os.path.realpath(full), os.path.realpath(self.folder)):
            return "leads out of the project folder through a symbolic link"
        return None


def _inside(path: str, folder: str) -> bool:
    return os.path.commonpath([path, folder]) == folder


# ---------------------------------------------------------------------------- strict tables
_REQUIRED = object()


class _StrictTable:
    """One TOML table read strictly: unknown keys are refused as soon as it is opened,
    each value is type-checked when taken. ``where`` names the table in messages."""

    def __init__(self, data, where: str, file: str, keys: tuple[str, ...]):
        if not isinstance(data, dict):
            raise SettingsError(f"{file}: {where} must be a table, got {_kind(data)}")
        self.data, self.where, self.file = data, where, file
        for key in data:
            if key not in keys:
                close = difflib.get_close_matches(key, keys, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise SettingsError(
                    f"{file}: {where}: unknown key {excerpt(key, 40)}{hint}; valid keys: {', '.join(keys)}"
                )

    def error(self, key: str, text: str) -> SettingsError:
        return SettingsError(f"{self.file}: {self.where} key {key!r}: {text}")

    def _get(self, key, default):
        if key not in self.data:
            if default is _REQUIRED:
                raise SettingsError(f"{self.file}: {self.where}: the key {key!r} is required")
            return default, False
        return self.data[key], True

    def string(self, key, default=_REQUIRED, choices: tuple[str, ...] | None = None):
        value, given = self._get(key, default)
        if not given:
            return value
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f"expected a non-empty string, got {_kind(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"{value!r} is not one of {', '.join(choices)}")
        return value

    def boolean(self, key, default=False) -> bool:
        value, given = self._get(key, default)
        if given and not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {_kind(value)}")
        return value

    def number(self, key, default=_REQUIRED, positive: bool = True):
        value, given = self._get(key, default)
        if not given:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"expected a number, got {_kind(value)}")
        if positive and not value > 0:
            raise self.error(key, f"must be positive, got {value}")
        return float(value)

    def text_or_number(self, key, default=_REQUIRED):
        """A string, or a number kept as its text (scale 50, tolerance 0.012)."""
        value, given = self._get(key, default)
        if not given:
            return value
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.error(key, f"expected a string or a number, got {_kind(value)}")
        return value if isinstance(value, str) else repr(value)

    def path(self, key, root: ProjectRoot, default=_REQUIRED, must_exist: bool = True):
        if key not in self.data:
            return self._get(key, default)[0]
        value = self.string(key)
        full = os.path.normpath(os.path.join(root.folder, os.path.expanduser(value) if root.outside else value))
        why = None if root.outside else root.leaves(value, full)
        if why:
            fix = (
                "an uploaded project may only name its own files"
                if root.confine
                else "move the file into the project folder, or allow it with `allow_outside = true` in "
                "[project] or `rectify batch --allow-outside`"
            )
            raise InputFileError(f"{self.file}: {self.where} key {key!r}: {excerpt(value, 60)} {why}; {fix}")
        if must_exist and not os.path.isfile(full):
            what = "is a folder, not a file" if os.path.isdir(full) else "does not exist"
            raise InputFileError(
                f"{self.file}: {self.where} key {key!r}: {excerpt(value, 60)} {what} (looked for {full}; "
                "paths are relative to the project file's folder)"
            )
        return full

    def array_of_tables(self, key, header: str) -> list:
        value, given = self._get(key, [])
        if not given:
            return []
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, f"expected an array of tables (write {header} for each entry), got {_kind(value)}")
        return value


def _kind(value) -> str:
    names = {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }
    text = names.get(type(value), type(value).__name__)
    if isinstance(value, (bool, int, float)) or (isinstance(value, str) and len(value) < 40):
        text += f" ({value!r})"
    return text


# ---------------------------------------------------------------------------- loader
def load_project(path: str | os.PathLike, *, allow_outside: bool = False, confine: bool = False) -> Project:
    """Read and validate a project file; return a :class:`Project` with absolute paths.

    Every path must stay inside the project file's folder (see :class:`ProjectRoot`)
    unless ``allow_outside`` (``rectify batch --allow-outside``) or the project's own
    ``[project] allow_outside = true``; with ``confine`` (a project uploaded to the app)
    nothing may lead out, symbolic links included, whatever the project says.

    Raises InputFileError (the project file or a file it names is missing or unreadable)
    and SettingsError (not TOML, unknown key, wrong type or value, undefined camera,
    duplicate or unsafe facade id), each naming the file, the table and the key. The
    ``[building]`` table is validated by ``rectify.model.building.Building.from_table``
    when that module exists (its errors propagate); otherwise it is kept as a dict.
    """
    path = os.path.abspath(os.fspath(path))
    file = os.fspath(path)
    text = read_text(
        path, "project", content_error=SettingsError, hint="give the .toml file of the project (UTF-8 text)"
    )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SettingsError(f"{file}: not valid TOML: {err}") from None
    except (ValueError, RecursionError) as err:  # a 4,300-digit integer; arrays nested too deeply
        raise SettingsError(
            f"{file}: cannot be read as a project ({str(err).split(':')[0] or type(err).__name__}); fix the file"
        ) from None
    top = _StrictTable(data, "the top level", file, ("project", "camera", "facade", "building"))
    ptable = _StrictTable(data.get("project", {}), "[project]", file, _PROJECT_KEYS)
    own = ptable.boolean("allow_outside")
    if own and confine:
        raise ptable.error("allow_outside", "an uploaded project may only name its own files; remove the key")
    root = ProjectRoot(os.path.dirname(path), outside=(allow_outside or own) and not confine, confine=confine)
    settings = _settings(ptable, file, root)
    cameras = _cameras(top.array_of_tables("camera", "[[camera]]"), file, root)
    facades = _facades(top.array_of_tables("facade", "[[facade]]"), file, root, {c.id for c in cameras}, settings)
    notes: list[str] = []
    building = table = None
    if "building" in data:
        table = data["building"]
        if not isinstance(table, dict):
            raise SettingsError(f"{file}: [building] must be a table, got {_kind(table)}")
        building, note = _building(table, facades, file)
        if note:
            notes.append(note)
    return Project(
        path=path,
        settings=settings,
        cameras=cameras,
        facades=facades,
        building=building,
        building_table=table,
        notes=tuple(notes),
    )


_PROJECT_KEYS = (
    "name",
    "scale",
    "graphical_error_mm",
    "tolerance",
    "gsd",
    "interpolation",
    "antialias",
    "formats",
    "drop_outliers",
    "alpha",
    "points_frame",
    "margin",
    "allow_large",
    "output",
    "allow_outside",
    "sheet",
    "paper",
    "compress",
    "cog",
)


def _settings(t: _StrictTable, file: str, root: ProjectRoot) -> ProjectSettings:
    name = t.string("name", os.path.splitext(os.path.basename(file))[0])
    scale = t.text_or_number("scale", None)
    if scale is not None:
        _checked(t, "scale", parse_scale, scale)
    ge = t.number("graphical_error_mm", 0.2)
    _checked(t, "graphical_error_mm", graphical_error_m, 1.0, ge)
    tolerance = t.text_or_number("tolerance", "egr")
    _checked(t, "tolerance", ToleranceRule.parse, tolerance)
    formats = None
    if "formats" in t.data:
        value = t.data["formats"]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise t.error("formats", f"expected a non-empty array of strings, got {_kind(value)}")
        bad = [v for v in value if v not in FORMATS]
        if bad:
            raise t.error("formats", f"{', '.join(map(repr, bad))}: choose from {', '.join(FORMATS)}")
        if not set(value) & set(RASTER_FORMATS):
            raise t.error("formats", f"give at least one raster format ({', '.join(RASTER_FORMATS)}) besides dxf")
        formats = tuple(dict.fromkeys(value))
    alpha = t.number("alpha", 0.001)
    if not alpha < 0.5:
        raise t.error("alpha", f"a significance level must be below 0.5, got {alpha}")
    margin = t.number("margin", 0.05, positive=False)
    if margin < 0:
        raise t.error("margin", f"must not be negative, got {margin}")
    output = t.path("output", root, os.path.join(root.folder, DEFAULT_OUTPUT), must_exist=False)
    return ProjectSettings(
        name=name,
        output=output,
        scale=scale,
        graphical_error_mm=ge,
        tolerance=tolerance,
        gsd_m=t.number("gsd", None),
        interpolation=t.string("interpolation", None, INTERPOLATIONS),
        antialias=t.string("antialias", "auto", ANTIALIAS),
        formats=formats,
        drop_outliers=t.boolean("drop_outliers"),
        alpha=alpha,
        points_frame=t.string("points_frame", "display", POINT_FRAMES),
        margin=margin,
        allow_large=t.boolean("allow_large"),
        **_output_keys(t),
    )


def _output_keys(t: _StrictTable) -> dict:
    """The sheet, paper, compress and cog keys of ``[project]`` (issue 15)."""
    paper = t.string("paper", "A3")
    _checked(t, "paper", parse_paper, paper)
    return dict(
        sheet=t.boolean("sheet", True),
        paper=paper,
        compress=t.string("compress", "deflate", tuple(m.value for m in Compression)),
        cog=t.boolean("cog"),
    )


def _checked(t: _StrictTable, key: str, fn, *args):
    try:
        return fn(*args)
    except SettingsError as err:
        raise t.error(key, str(err)) from None


def _cameras(tables: list, file: str, root: ProjectRoot) -> tuple[CameraEntry, ...]:
    out: list[CameraEntry] = []
    for k, data in enumerate(tables, 1):
        ident = data.get("id") if isinstance(data.get("id"), str) else None
        t = _StrictTable(
            data, f"[[camera]] #{k}" + (f" (id {ident!r})" if ident else ""), file, ("id", "file", "preset")
        )
        cid = t.string("id")
        if any(c.id == cid for c in out):
            raise t.error("id", f"camera id {cid!r} is defined twice; give each [[camera]] its own id")
        if ("file" in data) == ("preset" in data):
            raise SettingsError(
                f"{file}: {t.where}: give exactly one of the keys 'file' (a calibration file) "
                "and 'preset' (a camera preset)"
            )
        preset = None
        if "preset" in data:
            preset = t.string("preset").strip().lower()
            preset = preset[len("preset:") :] if preset.startswith("preset:") else preset
            if preset not in PRESETS:
                raise t.error("preset", f"unknown camera preset {preset!r}; presets: {', '.join(PRESETS)}")
        out.append(CameraEntry(id=cid, file=t.path("file", root, None), preset=preset))
    return tuple(out)


def check_facade_id(fid: str) -> str | None:
    """Why ``fid`` cannot name a facade's output folder and files, or None when it can."""
    if not _SAFE_ID.match(fid):
        return (
            "use 1-64 letters, digits, '_', '-' or '.', starting with a letter or digit "
            "(it names the output folder and files)"
        )
    if fid.endswith("."):
        return "it must not end with '.' (Windows drops the dot from file names)"
    if fid.split(".")[0].lower() in _WINDOWS_DEVICES:
        return f"{fid.split('.')[0]!r} is a reserved device name on Windows"
    if fid.lower() in RESERVED_IDS:
        return f"{fid!r} is reserved for the project's own outputs ({', '.join(RESERVED_IDS)})"
    return None


def _facades(
    tables: list, file: str, root: ProjectRoot, camera_ids: set[str], settings: ProjectSettings
) -> tuple[FacadeEntry, ...]:
    if not tables:
        raise SettingsError(f"{file}: no [[facade]]: add at least one facade with its [[facade.photo]]")
    out: list[FacadeEntry] = []
    seen: dict[str, str] = {}
    for k, data in enumerate(tables, 1):
        ident = data.get("id") if isinstance(data.get("id"), str) else None
        where = f"[[facade]] #{k}" + (f" (id {ident!r})" if ident else "")
        t = _StrictTable(data, where, file, ("id", "extent", "gsd", "roof", "blend", "photo", "mesh", "cloud"))
        fid = t.string("id")
        why = check_facade_id(fid)
        if why:
            raise t.error("id", f"{fid!r} cannot be a facade id: {why}")
        if fid.lower() in seen:
            other = seen[fid.lower()]
            same = "the same id" if other == fid else f"ids that differ only in case ({other!r})"
            raise t.error("id", f"{fid!r}: two facades have {same}; output folders would clash")
        seen[fid.lower()] = fid
        extent = None
        if "extent" in data:
            value = data["extent"]
            if (
                not isinstance(value, list)
                or len(value) != 4
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
            ):
                raise t.error("extent", f"expected four numbers [x0, y0, x1, y1] in metres, got {_kind(value)}")
            x0, y0, x1, y1 = (float(v) for v in value)
            if not (x1 > x0 and y1 > y0):
                raise t.error("extent", f"[{x0:g}, {y0:g}, {x1:g}, {y1:g}] must have x1 > x0 and y1 > y0")
            extent = (x0, y0, x1, y1)
        gsd = t.number("gsd", None)
        if settings.scale is None and settings.gsd_m is None and gsd is None:
            raise SettingsError(
                f'{file}: {where}: no output pixel size: give [project] scale (e.g. "1:50"), '
                "[project] gsd or this facade's gsd (metres)"
            )
        photos = tuple(
            _photo(p, f"{where} [[facade.photo]] #{j}", file, root, camera_ids)
            for j, p in enumerate(t.array_of_tables("photo", "[[facade.photo]]"), 1)
        )
        if not photos:
            raise SettingsError(f"{file}: {where}: no [[facade.photo]]; add the photo with its image and points")
        blend = t.string("blend", None, BLENDS)
        if blend is not None and len(photos) < 2:
            raise t.error("blend", "applies to a mosaic (a facade with several [[facade.photo]]); remove it")
        mesh, cloud = t.path("mesh", root, None), t.path("cloud", root, None)
        if mesh and cloud:
            raise t.error("cloud", "give a mesh or a cloud for the orthophoto, not both")
        out.append(
            FacadeEntry(
                id=fid,
                photos=photos,
                extent=extent,
                gsd_m=gsd,
                roof=t.boolean("roof"),
                blend=blend,
                mesh=mesh,
                cloud=cloud,
            )
        )
    return tuple(out)


def _photo(data, where: str, file: str, root: ProjectRoot, camera_ids: set[str]) -> PhotoEntry:
    t = _StrictTable(data, where, file, ("image", "points", "camera", "points_frame", "coords", "targets", "seed"))
    camera = t.string("camera", None)
    if camera is not None and camera not in camera_ids:
        defined = ", ".join(sorted(camera_ids)) or "none defined"
        raise t.error(
            "camera",
            f"no [[camera]] with id {camera!r} (cameras: {defined}); define it or "
            "leave 'camera' out for no distortion correction",
        )
    coords, targets, seed = t.path("coords", root, None), t.string("targets", None), t.path("seed", root, None)
    if coords is None and (targets is not None or seed is not None):
        raise t.error(
            "targets" if targets is not None else "seed",
            "goes with 'coords' (the targets' coordinates); add coords = \"targets.csv\"",
        )
    if coords is not None:
        if "points" in t.data:
            raise t.error(
                "points", "give 'points' (marked points) or 'coords' (targets measured on the photo), not both"
            )
        if targets is None and seed is None:
            raise t.error(
                "coords",
                'say how the targets are found: targets = "aruco:DICT_4X4_50" (coded '
                'markers) or seed = "seed.csv" (four or more marked by hand)',
            )
        if targets is not None:
            _checked(t, "targets", lambda spec: marker_dictionary(parse_targets_spec(spec)), targets)
        return PhotoEntry(
            image=t.path("image", root),
            points=None,
            camera=camera,
            points_frame=t.string("points_frame", None, POINT_FRAMES),
            coords=coords,
            targets=targets,
            seed=seed,
        )
    return PhotoEntry(
        image=t.path("image", root),
        points=t.path("points", root),
        camera=camera,
        points_frame=t.string("points_frame", None, POINT_FRAMES),
    )


def _building(table: dict, facades: tuple[FacadeEntry, ...], file: str):
    """(Building, note): the table checked by rectify.model; an error in it propagates."""
    return Building.from_table(table, [f.id for f in facades], file, roof_ids=[f.id for f in facades if f.roof]), None


__all__ = [
    "SCHEMA_MARKDOWN",
    "schema_markdown",
    "load_project",
    "Project",
    "ProjectSettings",
    "CameraEntry",
    "FacadeEntry",
    "PhotoEntry",
    "ProjectRoot",
    "check_facade_id",
]
