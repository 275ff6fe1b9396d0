"""The project file's format: its schema as documented for users, and the strict reading of its tables.

:data:`SCHEMA_MARKDOWN` is the schema (also returned by :func:`schema_markdown`, for the
README). :class:`StrictTable` reads one TOML table: an unknown key is refused when the
table is opened, each value is type-checked when taken, and every error names the
project file, the table and the key. :class:`ProjectRoot` says how far the project's
paths may reach. :mod:`rectify.batch.project` builds the project from these.
"""

from __future__ import annotations

import difflib
import errno
import math
import os
import stat
from dataclasses import dataclass

from rectify.errors import InputFileError, SettingsError
from rectify.formats.text import excerpt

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
# spec = "egr"               # survey specification: egr | eckstein-III | din18710-OGL3 | "custom:15mm:rmse"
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
# block = true               # several photos: adjusted as one block with tie points; false: each alone
# mesh = "3d/south.ply"      # also a true orthophoto from a mesh (coloured by the photo) ...
# cloud = "3d/south.laz"     # ... or from a coloured point cloud (E, N, H points needed)
# plane = ["W1", "W3", "W6"] # points in E, N, H: the control points that define the wall plane
# spec = "din18710-OGL3"     # this facade's survey specification (overrides [project] spec)
# planes = "south.planes.geojson"  # a stepped wall: parts with depth_m in front of it (one photo)
# surface = "cylinder"       # a round tower (or "cone"), developed from points in E, N, H (one photo)
# plan = "2024/south/south.report.json"  # a re-survey: register the photo to this earlier plan

[[facade.photo]]             # one photo: a single-photo facade; several: a block (or a montage)
image = "photos/south_1.jpg"
points = "points/south_1.csv"
camera = "dslr"              # a [[camera]] id; leave it out for no distortion correction
# points_frame = "raw"       # overrides [project] points_frame for this photo
# coords = "targets.csv"     # instead of points: target coordinates, measured on the photo,
# targets = "aruco:DICT_4X4_50"  # ... coded markers found with no click,
# seed = "seed/south_1.csv"  # ... or uncoded targets from four marked by hand
# target_size = 0.05         # ... the uncoded targets' disc radius, metres (default: measured at the seeds)
# plane = ["W1", "W3", "W6"] # overrides the facade's plane for this photo

# [building]                 # optional: the 3D box model (see `rectify model`)
```

| table | key | type | default | meaning |
| --- | --- | --- | --- | --- |
| `[project]` | `name` | string | file name | title of the project report |
| | `scale` | string or number | none | drawing scale `1:N`; sets E_GR and the design GSD |
| | `graphical_error_mm` | number | 0.2 | graphical error of the drawing, 0.05-0.5 mm |
| | `tolerance` | string or number | `"egr"` | `"egr"`, `"K gsd"` (e.g. `"2.5gsd"`), a length (`"12mm"`) or metres |
| | `spec` | string | `"egr"` | survey specification the verdict is judged by (README, "Survey specifications"): `egr`, `eckstein-I`..`eckstein-IV`, `din18710-OGL0`..`din18710-OGL5`, `custom:LENGTH:STATISTIC`; not with a `tolerance` other than `egr` |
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
| | `block` | boolean | true | several photos are adjusted as one block (tie points, a few control points for all; a photo may hold 0, 1 or more); `false`: each photo is solved alone with its own 4+ control points and the results montaged |
| | `mesh` | string (path) | none | facade mesh (PLY, OBJ, GLB; E, N, H): also writes `<id>.ortho.*`, the true orthophoto coloured by the photo |
| | `cloud` | string (path) | none | coloured point cloud (LAS, LAZ, E57, PLY): also writes `<id>.ortho.*` |
| | `plane` | list of strings | robust fit | points in E, N, H: ids of 3 or more control points on the wall that define the facade plane (default: a robust fit to the control points) |
| | `spec` | string | `[project] spec` | this facade's survey specification (checked against `[project] scale`) |
| | `planes` | string (path) | none | a stepped wall: GeoJSON polygons in facade metres with `depth_m` (parts in front of the wall, or set back); one photo |
| | `surface` | string | `"plane"` | `cylinder` or `cone`: a curved wall fitted to the control points in E, N, H and developed; one photo |
| | `axis` | string | `"auto"` | with `surface`: `auto`, `vertical` or `free` |
| | `zero` | string or number | azimuth 0 | with `surface`: the development's zero line, a control point id or an azimuth in degrees |
| | `max_incidence` | number | 75 | with `surface`: developed where the view meets the wall within this angle of its normal (degrees) |
| | `plan` | string (path) | none | an earlier plan's `<stem>.report.json`: the facade's one photo is registered to it by tie points (`rectify register`, on the plan's grid; its `points`, optional, are check points) |
| `[[facade.photo]]` | `image` | string (path) | required | the photo |
| | `points` | string (path) | required (or `coords`) | control/check points (CSV or QGIS `.points`) |
| | `coords` | string (path) | none | instead of `points`: target coordinates, measured on the photo (`rectify targets`) |
| | `targets` | string | none | with `coords`: coded markers, `"aruco:DICT_4X4_50"` (any OpenCV dictionary) |
| | `seed` | string (path) | none | with `coords`: four or more uncoded targets marked by hand, `id,x_px,y_px` |
| | `target_size` | number (m) | measured at the seeds | with `coords`: radius of the uncoded targets' disc, metres (as `--target-size`) |
| | `camera` | string | none | a `[[camera]]` id; none: no distortion correction |
| | `points_frame` | string | `[project] points_frame` | frame of this photo's points |
| | `plane` | list of strings | the facade's `plane` | this photo's wall points that define the facade plane |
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


class StrictTable:
    """One TOML table read strictly: unknown keys are refused as soon as it is opened,
    each value is type-checked when taken. ``where`` names the table in messages."""

    def __init__(self, data, where: str, file: str, keys: tuple[str, ...]):
        if not isinstance(data, dict):
            raise SettingsError(f"{file}: {where} must be a table, got {kind_of(data)}")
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

    def checked(self, key: str, fn, *args, **kwargs):
        """``fn(*args, **kwargs)``, its SettingsError re-raised naming the file, this table and ``key``."""
        try:
            return fn(*args, **kwargs)
        except SettingsError as err:
            raise self.error(key, str(err)) from None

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
            raise self.error(key, f"expected a non-empty string, got {kind_of(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"{value!r} is not one of {', '.join(choices)}")
        return value

    def point_ids(self, key, default=_REQUIRED):
        """A list of 3 or more distinct, non-empty point ids, as a tuple (``plane``)."""
        value, given = self._get(key, default)
        if not given:
            return value
        if not isinstance(value, list) or not all(isinstance(v, str) and v.strip() for v in value):
            raise self.error(key, f'expected a list of point ids such as ["W1", "W3", "W6"], got {kind_of(value)}')
        ids = tuple(v.strip() for v in value)
        again = next((i for k, i in enumerate(ids) if i in ids[:k]), None)
        if again is not None:
            raise self.error(key, f"names point {again!r} twice; name each wall point once")
        if len(ids) < 3:
            raise self.error(key, f"names {len(ids)} point(s); name at least 3 control points on the wall")
        return ids

    def boolean(self, key, default=False) -> bool:
        value, given = self._get(key, default)
        if given and not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {kind_of(value)}")
        return value

    def number(self, key, default=_REQUIRED, positive: bool = True):
        value, given = self._get(key, default)
        if not given:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"expected a number, got {kind_of(value)}")
        if positive and not value > 0:
            raise self.error(key, f"must be positive, got {value}")
        return float(value)

    def text_or_number(self, key, default=_REQUIRED):
        """A string, or a number kept as its text (scale 50, tolerance 0.012)."""
        value, given = self._get(key, default)
        if not given:
            return value
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.error(key, f"expected a string or a number, got {kind_of(value)}")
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
            what = not_a_file(full)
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
            raise self.error(key, f"expected an array of tables (write {header} for each entry), got {kind_of(value)}")
        return value


def not_a_file(full: str) -> str:
    """What ``full``, which is not a regular file, is instead: a folder, a symbolic link
    that loops or leads nowhere, a device, a FIFO, a socket, or nothing at all."""
    try:
        st = os.stat(full)
    except OSError as err:
        if err.errno == errno.ELOOP:
            return "is a symbolic link that loops (it leads back to itself); point it at the file"
        if os.path.islink(full):
            return f"is a symbolic link to {excerpt(os.readlink(full), 60)}, which does not exist"
        return "does not exist"
    if stat.S_ISDIR(st.st_mode):
        return "is a folder, not a file"
    kind = (
        "a device"
        if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
        else "a FIFO (named pipe)"
        if stat.S_ISFIFO(st.st_mode)
        else "a socket"
        if stat.S_ISSOCK(st.st_mode)
        else "not a regular file"
    )
    return f"is {kind}, not a regular file; name the file itself"


def kind_of(value) -> str:
    """How a value read from TOML is named in messages: "a string ('x')", "an array" ..."""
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
