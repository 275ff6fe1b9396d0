"""Survey project files: a building's facades, photos and cameras in one TOML file.

:func:`load_project` reads a project file (TOML, :mod:`tomllib`) into frozen dataclasses
and validates it strictly: an unknown key, a value of the wrong type, a file that does not
exist, a photo naming an undefined camera, two facades with the same id, or a facade id
that is unsafe as a file name is an error (:class:`~rectify.errors.SettingsError`, or
:class:`~rectify.errors.InputFileError` for files) that names the project file, the table
and the key. Paths are relative to the project file's folder. Nothing is decoded here:
photos, points and calibrations are read when a facade is rectified (rectify.batch.runner), so a
broken photo fails only its own facade.

The ``[project]`` table becomes a :class:`ProjectSettings`: the
:class:`~rectify.settings.SolveSettings` and :class:`~rectify.settings.RasterSettings`
every facade shares, built and checked at load, plus the project's own keys. The schema
and the strict reading of the tables are :mod:`rectify.batch.project_file`'s.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib

from rectify.batch.entries import CameraEntry, FacadeEntry, PhotoEntry, Project, ProjectSettings
from rectify.batch.project_file import ProjectRoot, StrictTable, kind_of, not_a_file
from rectify.errors import InputFileError, SettingsError
from rectify.formats.camera_files import PRESETS
from rectify.formats.geojson import read_planes_geojson
from rectify.formats.text import read_text
from rectify.model.building import Building
from rectify.paper import parse_paper
from rectify.settings import (
    Antialias,
    AxisMode,
    Blend,
    Compression,
    Interpolation,
    OutputFormat,
    PointsFrame,
    RasterSettings,
    SolveSettings,
    SurfaceKind,
    SurfaceSettings,
)
from rectify.targets.coded import marker_dictionary, parse_targets_spec

# Choices checked here so that a typo stops the run before any facade is processed, with
# the file and key named (the enums of rectify.settings).
INTERPOLATIONS = tuple(m.value for m in Interpolation)
ANTIALIAS = tuple(m.value for m in Antialias)
RASTER_FORMATS = tuple(m.value for m in OutputFormat)
FORMATS = RASTER_FORMATS + ("dxf", "pdf")
POINT_FRAMES = tuple(m.value for m in PointsFrame)
COMPRESSIONS = tuple(m.value for m in Compression)
BLENDS = tuple(m.value for m in Blend)  # rectify.mosaic.rectify_mosaic(blend=...)
DEFAULT_OUTPUT = "rectified"

#: Facade ids name folders and files on every platform: a conservative portable set.
_SAFE_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")
_WINDOWS_DEVICES = {"con", "prn", "aux", "nul", *(f"com{i}" for i in range(1, 10)), *(f"lpt{i}" for i in range(1, 10))}
#: Names in the output folder that belong to the project, not to a facade.
RESERVED_IDS = ("model", "project.report.json", "project.report.html", "project.sheets.pdf")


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
    if os.path.lexists(path) and not os.path.isfile(path) and not os.path.isdir(path):
        # a FIFO would block the read, a device never end: say what it is instead
        raise InputFileError(f"{file}: the project file {not_a_file(path)} (give the .toml file of the project)")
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
    top = StrictTable(data, "the top level", file, ("project", "camera", "facade", "building"))
    ptable = StrictTable(data.get("project", {}), "[project]", file, _PROJECT_KEYS)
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
            raise SettingsError(f"{file}: [building] must be a table, got {kind_of(table)}")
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
    "spec",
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


def _settings(t: StrictTable, file: str, root: ProjectRoot) -> ProjectSettings:
    name = t.string("name", os.path.splitext(os.path.basename(file))[0])
    solve = _solve_settings(t)
    formats = None
    if "formats" in t.data:
        value = t.data["formats"]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise t.error("formats", f"expected a non-empty array of strings, got {kind_of(value)}")
        bad = [v for v in value if v not in FORMATS]
        if bad:
            raise t.error("formats", f"{', '.join(map(repr, bad))}: choose from {', '.join(FORMATS)}")
        if not set(value) & set(RASTER_FORMATS):
            raise t.error("formats", f"give at least one raster format ({', '.join(RASTER_FORMATS)}) besides dxf")
        formats = tuple(dict.fromkeys(value))
    margin = t.number("margin", 0.05, positive=False)
    if margin < 0:
        raise t.error("margin", f"must not be negative, got {margin}")
    output = t.path("output", root, os.path.join(root.folder, DEFAULT_OUTPUT), must_exist=False)
    raster = RasterSettings(
        gsd_m=t.number("gsd", None),
        interpolation=t.string("interpolation", None, INTERPOLATIONS),
        antialias=t.string("antialias", "auto", ANTIALIAS),
        margin=margin,
        force=t.boolean("allow_large"),
        compress=t.string("compress", "deflate", COMPRESSIONS),
        cog=t.boolean("cog"),
    )
    points_frame = t.string("points_frame", "display", POINT_FRAMES)
    paper = t.string("paper", "A3")
    t.checked("paper", parse_paper, paper)
    return ProjectSettings(
        name=name,
        output=output,
        solve=solve,
        raster=raster,
        formats=formats,
        points_frame=points_frame,
        sheet=t.boolean("sheet", True),
        paper=paper,
    )


def _solve_settings(t: StrictTable) -> SolveSettings:
    """The solve keys of ``[project]``, each checked by :meth:`SolveSettings.from_values` alone
    so that an error names its key."""
    values = {
        "scale": t.text_or_number("scale", None),
        "graphical_error_mm": t.number("graphical_error_mm", None),
        "tolerance": t.text_or_number("tolerance", None),
    }
    for key, value in values.items():
        t.checked(key, SolveSettings.from_values, **{key: value})
    spec = t.string("spec", None)
    if spec is not None:  # checked with the scale and tolerance it goes with
        values["spec"] = t.checked("spec", SolveSettings.from_values, **values, spec=spec).spec
    alpha = t.number("alpha", 0.001)
    if not alpha < 0.5:
        raise t.error("alpha", f"a significance level must be below 0.5, got {alpha}")
    return SolveSettings.from_values(**values, drop_outliers=t.boolean("drop_outliers"), alpha=alpha)


def _cameras(tables: list, file: str, root: ProjectRoot) -> tuple[CameraEntry, ...]:
    out: list[CameraEntry] = []
    for k, data in enumerate(tables, 1):
        ident = data.get("id") if isinstance(data.get("id"), str) else None
        t = StrictTable(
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
        t = StrictTable(data, where, file, _FACADE_KEYS)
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
                raise t.error("extent", f"expected four numbers [x0, y0, x1, y1] in metres, got {kind_of(value)}")
            x0, y0, x1, y1 = (float(v) for v in value)
            if not (x1 > x0 and y1 > y0):
                raise t.error("extent", f"[{x0:g}, {y0:g}, {x1:g}, {y1:g}] must have x1 > x0 and y1 > y0")
            extent = (x0, y0, x1, y1)
        gsd = t.number("gsd", None)
        if settings.solve.scale is None and settings.raster.gsd_m is None and gsd is None:
            raise SettingsError(
                f'{file}: {where}: no output pixel size: give [project] scale (e.g. "1:50"), '
                "[project] gsd or this facade's gsd (metres)"
            )
        plane = t.point_ids("plane", None)
        plan = t.path("plan", root, None)
        photos = tuple(
            _photo(p, f"{where} [[facade.photo]] #{j}", file, root, camera_ids, plane, points_needed=plan is None)
            for j, p in enumerate(t.array_of_tables("photo", "[[facade.photo]]"), 1)
        )
        if plan is not None and len(photos) != 1:
            raise t.error("plan", f"registers one photo to the plan; this facade has {len(photos)} [[facade.photo]]")
        if not photos:
            raise SettingsError(f"{file}: {where}: no [[facade.photo]]; add the photo with its image and points")
        blend = t.string("blend", None, BLENDS)
        if blend is not None and len(photos) < 2:
            raise t.error("blend", "applies to a mosaic (a facade with several [[facade.photo]]); remove it")
        block = t.boolean("block", True)
        if "block" in data and len(photos) < 2:
            raise t.error("block", "applies to a facade with several [[facade.photo]]; remove it")
        mesh, cloud = t.path("mesh", root, None), t.path("cloud", root, None)
        if mesh and cloud:
            raise t.error("cloud", "give a mesh or a cloud for the orthophoto, not both")
        spec = t.string("spec", None)
        if spec is not None:  # checked against the project's scale and tolerance
            spec = t.checked("spec", dataclasses.replace, settings.solve, spec=spec).spec
        planes, surface = _surface_keys(t, root, photos, bool(mesh or cloud))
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
                spec=spec,
                planes=planes,
                surface=surface,
                block=block,
                plan=plan,
            )
        )
    return tuple(out)


_FACADE_KEYS: tuple[str, ...] = (
    "id",
    "extent",
    "gsd",
    "roof",
    "blend",
    "block",
    "photo",
    "mesh",
    "cloud",
    "plane",
    "plan",
)
_FACADE_KEYS += ("spec",)
_FACADE_KEYS += ("planes", "surface", "axis", "zero", "max_incidence")


def _surface_keys(
    t: StrictTable, root: ProjectRoot, photos, three_d: bool
) -> tuple[str | None, SurfaceSettings | None]:
    """(planes path, SurfaceSettings) of a facade's ``planes`` / ``surface``, ``axis``, ``zero``,
    ``max_incidence`` keys; the planes file is read here, so that a bad one stops the load."""
    planes = t.path("planes", root, None)
    kind = t.string("surface", None, tuple(SurfaceKind))
    extra = [k for k in ("axis", "zero", "max_incidence") if k in t.data]
    if extra and kind not in (SurfaceKind.CYLINDER, SurfaceKind.CONE):
        raise t.error(extra[0], 'goes with surface = "cylinder" or "cone"')
    surface = None
    if kind is not None and kind != SurfaceKind.PLANE:
        zero = t.data.get("zero")
        if zero is not None and (isinstance(zero, bool) or not isinstance(zero, (str, int, float))):
            raise t.error("zero", f"expected a control point id or an azimuth in degrees, got {kind_of(zero)}")
        surface = t.checked(
            "surface",
            SurfaceSettings,
            kind=kind,
            axis=t.string("axis", "auto", tuple(AxisMode)),
            zero=zero,
            max_incidence_deg=t.number("max_incidence", 75.0),
        )
    if (planes or surface) and (len(photos) > 1 or three_d):
        key = "planes" if planes else "surface"
        raise t.error(key, "applies to a facade of one photo without mesh or cloud")
    if planes and surface:
        raise t.error("planes", "a stepped wall is a plane with parts: leave 'surface' out")
    if surface is not None and any(p.points is None or p.plane for p in photos):
        raise t.error("surface", "develops a curved wall from 'points' in E, N, H: no 'coords', no 'plane'")
    if planes:
        read_planes_geojson(planes)
    return planes, surface


def _photo(
    data,
    where: str,
    file: str,
    root: ProjectRoot,
    camera_ids: set[str],
    plane: tuple[str, ...] | None = None,
    points_needed: bool = True,
) -> PhotoEntry:
    """One ``[[facade.photo]]``; ``plane`` is the facade's, which the photo's own overrides;
    ``points`` may be left out when ``points_needed`` is False (a photo registered to a plan,
    whose points are check points)."""
    t = StrictTable(
        data,
        where,
        file,
        ("image", "points", "camera", "points_frame", "coords", "targets", "seed", "target_size", "plane"),
    )
    plane = t.point_ids("plane", plane)
    camera = t.string("camera", None)
    if camera is not None and camera not in camera_ids:
        defined = ", ".join(sorted(camera_ids)) or "none defined"
        raise t.error(
            "camera",
            f"no [[camera]] with id {camera!r} (cameras: {defined}); define it or "
            "leave 'camera' out for no distortion correction",
        )
    coords, targets, seed = t.path("coords", root, None), t.string("targets", None), t.path("seed", root, None)
    target_size = t.number("target_size", None)
    if coords is None and (targets is not None or seed is not None or target_size is not None):
        raise t.error(
            "targets" if targets is not None else "seed" if seed is not None else "target_size",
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
        if "plane" in t.data:
            raise t.error("plane", "names points surveyed in E, N, H of 'points'; targets in 'coords' have none")
        if targets is not None:
            t.checked("targets", lambda spec: marker_dictionary(parse_targets_spec(spec)), targets)
        return PhotoEntry(
            image=t.path("image", root),
            points=None,
            camera=camera,
            points_frame=t.string("points_frame", None, POINT_FRAMES),
            coords=coords,
            targets=targets,
            seed=seed,
            target_size=target_size,
        )
    return PhotoEntry(
        image=t.path("image", root),
        points=t.path("points", root) if points_needed else t.path("points", root, None),
        camera=camera,
        points_frame=t.string("points_frame", None, POINT_FRAMES),
        plane=plane,
    )


def _building(table: dict, facades: tuple[FacadeEntry, ...], file: str):
    """(Building, note): the table checked by rectify.model; an error in it propagates."""
    return Building.from_table(table, [f.id for f in facades], file, roof_ids=[f.id for f in facades if f.roof]), None


__all__ = ["load_project", "check_facade_id"]
