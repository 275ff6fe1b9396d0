"""A facade that is not one plane, in the app (plain, no Streamlit): its surface kept in the
facade dict, the stepped parts drawn on the rectified preview, and what the library needs and
reports of them.

``f["surface"]`` (:func:`new_surface`) is plain data, so it is undone, autosaved and kept in
the project zip like every other edit:

- ``kind`` : "plane" | "stepped" | "cylinder" | "cone";
- ``parts`` : the stepped parts, ``[{"id", "depth_m", "polygon": [[X, Y], ...]}]`` in the
  wall's facade metres (the frame of the rectified preview), ``depth_m`` metres in front of
  the wall, positive towards the camera; ``open`` : the id of the part still being drawn
  (None: the next click starts a new part, at ``depth``);
- ``axis``, ``zero``, ``max_incidence`` : the cylinder's or cone's options (``--axis``,
  ``--zero``, ``--max-incidence``).

The parts reach the library as the GeoJSON ``--planes`` reads (:func:`planes_data` through
:func:`rectify.formats.geojson.parts_from_geojson`, the same checks and messages), and the
project zip holds them as that file (:func:`rectify.formats.geojson.planes_geojson_text`),
named by the project key ``planes``.
"""

from __future__ import annotations

import math

import numpy as np

from rectify.actions.inputs import PhotoInputs
from rectify.actions.surfaces import develop_image, rectify_stepped
from rectify.app.survey3d import enh_of
from rectify.errors import PointsError, SettingsError
from rectify.formats.geojson import part_feature, parts_from_geojson
from rectify.formats.photo import display_to_raw
from rectify.geometry import points_in_polygon
from rectify.points import ControlPoint, PointSet
from rectify.settings import AxisMode, RasterSettings, SolveSettings, SurfaceKind, SurfaceSettings
from rectify.spatial.development import solve_development
from rectify.surface.stepped import SteppedPart

__all__ = [
    "SURFACE_KINDS",
    "AXIS_MODES",
    "new_surface",
    "surface_of",
    "clean_surface",
    "is_developable",
    "rectified_kind",
    "next_part_id",
    "add_part_vertex",
    "close_part",
    "edit_parts",
    "planes_data",
    "parts_of",
    "surface_settings",
    "developable_points",
    "part_residuals",
    "fit_lines",
    "project_keys",
    "rectify_surface",
    "check_development",
    "surface_from_batch",
]

#: The choices of the facade's surface: one plane, a stepped wall, or a developable surface.
SURFACE_KINDS = ("plane", "stepped", *(str(k) for k in SurfaceKind if k != SurfaceKind.PLANE))
AXIS_MODES = tuple(str(a) for a in AxisMode)
_DEFAULT_INCIDENCE = SurfaceSettings().max_incidence_deg


def new_surface() -> dict:
    """The surface of a new facade: one plane, no parts, the CLI's defaults."""
    return {
        "kind": "plane",
        "parts": [],
        "open": None,
        "depth": 0.0,
        "axis": "auto",
        "zero": "",
        "max_incidence": _DEFAULT_INCIDENCE,
    }


def surface_of(f: dict) -> dict:
    """The facade's surface dict (made, with every key, for a facade that has none yet)."""
    s = f.get("surface")
    if not isinstance(s, dict):
        s = f["surface"] = new_surface()
    for k, v in new_surface().items():
        s.setdefault(k, v)
    return s


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def clean_surface(data) -> dict:
    """A surface dict from untrusted data (the project zip's state): unknown kinds and values
    fall back to the defaults, parts keep only ids, finite depths and [X, Y] corners."""
    s = new_surface()
    if not isinstance(data, dict):
        return s
    if data.get("kind") in SURFACE_KINDS:
        s["kind"] = data["kind"]
    if data.get("axis") in AXIS_MODES:
        s["axis"] = data["axis"]
    if isinstance(data.get("zero"), (str, int, float)) and not isinstance(data.get("zero"), bool):
        s["zero"] = str(data["zero"])
    m = _number(data.get("max_incidence"))
    s["max_incidence"] = m if m is not None else _DEFAULT_INCIDENCE
    s["depth"] = _number(data.get("depth")) or 0.0
    for p in data.get("parts") or []:
        if not isinstance(p, dict) or not isinstance(p.get("id"), str) or _number(p.get("depth_m")) is None:
            continue
        corners = [
            [float(c[0]), float(c[1])]
            for c in p.get("polygon") or []
            if isinstance(c, list) and len(c) == 2 and all(_number(v) is not None for v in c)
        ]
        s["parts"].append({"id": p["id"], "depth_m": float(p["depth_m"]), "polygon": corners})
    ids = {p["id"] for p in s["parts"]}
    s["open"] = data.get("open") if data.get("open") in ids else None
    return s


def is_developable(f: dict) -> bool:
    return surface_of(f)["kind"] in ("cylinder", "cone")


def rectified_kind(f: dict) -> str:
    """What *Rectify* runs for the facade: its surface's kind, but "plane" for a stepped facade
    with no closed part yet (the wall's photo-plane, to draw the parts on)."""
    s = surface_of(f)
    if s["kind"] == "stepped" and not any(p["id"] != s["open"] for p in s["parts"]):
        return "plane"
    return s["kind"]


def next_part_id(parts, head: str = "P") -> str:
    """The first free id P1, P2, ... of the parts."""
    used, k = {p["id"] for p in parts}, 1
    while f"{head}{k}" in used:
        k += 1
    return f"{head}{k}"


def add_part_vertex(s: dict, XY, part_id: str | None = None) -> dict:
    """Copy of surface ``s`` with a corner (X, Y metres) added to the open part; with no part
    open, a new one (``part_id`` or the next free id) at ``s["depth"]`` starts with it."""
    X, Y = (float(c) for c in np.asarray(XY, float).reshape(2))
    out = clean_surface(s)
    d = out["depth"]
    if out["open"] is None:
        pid = (part_id or "").strip() or next_part_id(out["parts"])
        if pid in {p["id"] for p in out["parts"]}:
            raise SettingsError(f"part id {pid!r} is used already; give the new part another id")
        out["parts"].append({"id": pid, "depth_m": d, "polygon": []})
        out["open"] = pid
    part = next(p for p in out["parts"] if p["id"] == out["open"])
    part["polygon"].append([X, Y])
    return out


def close_part(s: dict, source: str = "stepped parts") -> tuple[dict, str]:
    """(copy of ``s`` with its open part closed, what was closed): the part is checked as
    ``--planes`` checks a feature (ElementsError naming it: too few corners, crossing edges,
    no area), and stays open when it fails."""
    out = clean_surface(s)
    if out["open"] is None:
        raise SettingsError("no part is being drawn: click the rectified preview at the part's corners first")
    part = next(p for p in out["parts"] if p["id"] == out["open"])
    parts_from_geojson(planes_data([part]), source)
    out["open"] = None
    return out, f"part {part['id']} ({len(part['polygon'])} corners, depth {part['depth_m']:+.3f} m)"


def move_part_corner(s: dict, part_id: str, index: int, XY, source: str = "stepped parts") -> dict:
    """Copy of surface ``s`` with corner ``index`` of part ``part_id`` moved to (X, Y) metres. A
    closed part is checked again as :func:`close_part` checks it (ElementsError naming it:
    crossing edges, no area); ``s`` is unchanged when it fails."""
    X, Y = (float(c) for c in np.asarray(XY, float).reshape(2))
    out = clean_surface(s)
    part = next(p for p in out["parts"] if p["id"] == part_id)
    part["polygon"][index] = [X, Y]
    if part_id != out["open"]:
        parts_from_geojson(planes_data([part]), source)
    return out


def edit_parts(s: dict, records, index) -> dict:
    """Copy of ``s`` after the parts table was edited: ``records`` (rows {id, depth_m}) are the
    rows kept, ``index`` their positions in ``s["parts"]`` (deleted rows are gone); the ids
    and depths are taken from the table, the corners stay."""
    out = clean_surface(s)
    kept = []
    for rec, i in zip(records, index):
        if not 0 <= int(i) < len(out["parts"]):
            continue
        part = dict(out["parts"][int(i)])
        pid = rec.get("id")
        if isinstance(pid, str) and pid.strip():
            part["id"] = pid.strip()
        d = _number(rec.get("depth_m"))
        if d is not None:
            part["depth_m"] = d
        kept.append(part)
    seen = {p["id"] for p in kept}
    if len(seen) != len(kept):
        raise SettingsError("parts table: two parts have the same id; ids must be unique")
    was_open = next((p for p in out["parts"] if p["id"] == out["open"]), None)
    out["parts"] = kept
    out["open"] = next((p["id"] for p in kept if was_open is not None and p["polygon"] == was_open["polygon"]), None)
    return out


def planes_data(parts) -> dict:
    """The GeoJSON FeatureCollection (a dict) of part dicts, as ``--planes`` reads it."""
    return {
        "type": "FeatureCollection",
        "features": [part_feature(SteppedPart(p["id"], np.array(p["polygon"], float), p["depth_m"])) for p in parts],
    }


def parts_of(f: dict) -> tuple[SteppedPart, ...]:
    """The closed parts of a stepped facade, read as ``--planes`` reads its file (ElementsError
    naming the part for a bad one, or when there is none)."""
    s = surface_of(f)
    done = [p for p in s["parts"] if p["id"] != s["open"]]
    return parts_from_geojson(planes_data(done), f"facade {f['id']}: stepped parts")


def surface_settings(f: dict) -> SurfaceSettings:
    """The :class:`SurfaceSettings` of a developable facade (the CLI's ``--surface``, ``--axis``,
    ``--zero``, ``--max-incidence``)."""
    s = surface_of(f)
    zero = str(s.get("zero") or "").strip() or None
    return SurfaceSettings(kind=s["kind"], axis=s["axis"], zero=zero, max_incidence_deg=s["max_incidence"])


def developable_points(rows, orientation: int = 1, raw_size=None, source: str = "points table") -> PointSet:
    """The complete rows (display frame) as a PointSet in the RAW frame, in E, N, H without a
    facade plane (as ``load_inputs(..., fit_plane=False)`` reads a file); PointsError naming a
    point without E, N, H."""
    pts = []
    for i, r in enumerate(rows, 1):
        if r.get("x_px") is None or r.get("y_px") is None or not r.get("id"):
            continue
        enh = enh_of(r)
        if enh is None:
            raise PointsError(
                f"{source}, row {i}: point {r['id']} has no E, N, H; a cylinder or cone is fitted to points "
                "surveyed in E, N, H: give every marked point its E, N, H"
            )
        u, v = r["x_px"], r["y_px"]
        if orientation != 1:
            u, v = display_to_raw([[u, v]], orientation, *raw_size)[0]
        pts.append(
            ControlPoint(r["id"], float(u), float(v), 0.0, 0.0, role=r.get("role") or "control", line=i, enh=enh)
        )
    return PointSet(tuple(pts), source=source)


def part_residuals(report: dict) -> list[dict]:
    """Per part of a stepped report (and the wall): its depth, area and the control and check
    points whose X, Y lie in it, with their RMS and largest residual (mm)."""
    surf = report.get("surface") or {}
    pts = [p for p in list(report.get("control") or []) + list(report.get("check") or []) if p.get("X") is not None]
    XY = np.array([(p["X"], p["Y"]) for p in pts], float).reshape(-1, 2)
    owner = np.full(len(pts), -1)
    parts = sorted(surf.get("parts") or [], key=lambda p: p["depth_m"])  # the nearer part wins, as the surface
    for k, p in enumerate(parts):
        owner[points_in_polygon(XY, np.array(p["polygon"], float))] = k
    rows = []
    for k, (pid, depth, area) in enumerate([(p["id"], p["depth_m"], p.get("area_m2")) for p in parts]):
        rows.append(_residual_row(pid, depth, area, [pts[i] for i in np.flatnonzero(owner == k)]))
    rows.append(_residual_row("wall", 0.0, None, [pts[i] for i in np.flatnonzero(owner == -1)]))
    return rows


def _residual_row(pid: str, depth: float, area, pts) -> dict:
    res = np.array([p["residual_m"] for p in pts if _number(p.get("residual_m")) is not None], float)
    return {
        "part": pid,
        "depth (m)": float(depth),
        "area (m²)": None if area is None else float(area),
        "points": ", ".join(p["id"] for p in pts) or "—",
        "RMS (mm)": float(np.sqrt(np.mean(res**2)) * 1e3) if res.size else None,
        "max (mm)": float(res.max() * 1e3) if res.size else None,
    }


def fit_lines(section: dict) -> list[str]:
    """What the app says of a cylinder's or cone's fit (the report's ``surface`` section)."""
    mm = lambda v: "—" if v is None else f"{v * 1e3:.1f} mm"  # noqa: E731
    kind = section.get("type")
    out = [
        f"Fitted {kind}: radius {section['radius_m']:.4f} m (σ {mm(section.get('sigma_radius_m'))}), "
        f"axis {section['axis_mode']} (tilt {section['axis_tilt_deg']:.3f}°), σ0 {mm(section.get('sigma0_m'))}, "
        f"RMS of the control from the surface {mm(section.get('rms_from_surface_m'))}"
    ]
    if kind == "cone":
        out.append(f"Half-angle {section['half_angle_deg']:.3f}°")
    axis_point = section.get("axis_point_enh_m")
    if axis_point:
        out.append("Axis point E, N, H " + ", ".join(f"{v:.3f}" for v in axis_point) + " m")
    arc = section.get("developed") or {}
    if arc.get("arc_deg"):
        a0, a1 = arc["arc_deg"]
        out.append(
            f"Developed {a0:.1f}° to {a1:.1f}° from the zero line ({arc['arc_m']:.3f} m of arc), where the view is "
            f"within {arc['max_incidence_deg']:g}° of the wall's normal"
        )
    if section.get("verdict"):
        out.append(
            f"On the development: verdict {str(section['verdict']).upper()}, RMSE control "
            f"{mm(section.get('rmse_control_m'))}, check {mm(section.get('rmse_check_m'))} (section 4 judges the "
            "points as one plane)"
        )
    out += [str(n) for n in section.get("notes") or ()]
    return out


def project_keys(f: dict, planes_path: str | None) -> dict:
    """The ``[[facade]]`` keys of the project file for the facade's surface (``planes`` the path
    of its parts' GeoJSON inside the project, when it has parts)."""
    s = surface_of(f)
    if s["kind"] == "stepped" and planes_path:
        return {"planes": planes_path}
    if s["kind"] not in ("cylinder", "cone"):
        return {}
    keys: dict = {"surface": s["kind"]}
    if s["axis"] != "auto":
        keys["axis"] = s["axis"]
    zero = str(s.get("zero") or "").strip()
    if zero:
        keys["zero"] = zero
    if s["max_incidence"] != _DEFAULT_INCIDENCE:
        keys["max_incidence"] = float(s["max_incidence"])
    return keys


def surface_from_batch(parts, surface: SurfaceSettings | None) -> dict:
    """The surface dict of a facade read from a project file: its ``planes`` parts
    (:class:`SteppedPart` sequence or None) or its ``surface`` settings."""
    s = new_surface()
    if parts:
        s["kind"] = "stepped"
        s["parts"] = [{"id": p.id, "depth_m": p.depth_m, "polygon": p.polygon.tolist()} for p in parts]
    elif surface is not None and surface.developable:
        s.update(
            kind=str(surface.kind),
            axis=str(surface.axis),
            zero="" if surface.zero is None else str(surface.zero),
            max_incidence=surface.max_incidence_deg,
        )
    return s


def rectify_surface(
    f: dict, inputs: PhotoInputs, out_dir, raster: RasterSettings, settings: SolveSettings, elements=None
) -> dict:
    """Rectify a stepped facade (:func:`rectify.actions.surfaces.rectify_stepped`, its closed
    parts) or develop a cylinder or cone (:func:`rectify.actions.surfaces.develop_image`, with
    ``inputs.points`` from :func:`developable_points`) into ``out_dir``; return the report."""
    s = surface_of(f)
    if f.get("mode", "points") != "points":
        raise SettingsError(f"a {s['kind']} facade is solved from control points: choose the control points mode")
    if s["kind"] == "stepped":
        source = f"facade {f['id']}: stepped parts"
        return rectify_stepped(
            inputs, out_dir, raster, settings, parts_of(f), parts_source=source, elements=elements, stem=f["id"]
        )
    return develop_image(inputs, out_dir, raster, settings, surface_settings(f), elements=elements, stem=f["id"])


def check_development(f: dict, camera, settings: SolveSettings) -> dict:
    """The fit of the facade's cylinder or cone to its marked points (the report's ``surface``
    figures, before any resampling) with the development's ``verdict`` and ``rmse_control_m``,
    ``rmse_check_m``: the fit and the resection as ``rectify image --surface`` makes them, so a
    refusal is the library's (too few or badly spread control, no calibration)."""
    points = developable_points(f["rows"], f.get("orientation", 1), f.get("raw_size"))
    dev = solve_development(points, camera, tuple(f["raw_size"]), settings, surface_settings(f))
    rms = {}
    for role in ("control", "check"):
        res = np.array([r.residual_m for r in dev.results_of(role) if np.isfinite(r.residual_m)], float)
        rms[role] = float(np.sqrt(np.mean(res**2))) if res.size else None
    return dict(dev.fit.to_dict(), verdict=dev.verdict, rmse_control_m=rms["control"], rmse_check_m=rms["check"])
