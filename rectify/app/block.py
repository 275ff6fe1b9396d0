"""Several photos of one facade in the app, adjusted as one block (plain, no Streamlit).

The facade's main photo is photo 1: its points table holds every point's id, role, X, Y and
its photo-1 pixels. The other photos are ``f["block"]``, a list of entries

    {"name": file name, "bytes": the photo, "orientation": EXIF orientation, "raw_size": [w, h],
     "marks": [{"id", "u", "v"}]}

whose marks are pixels of that photo *as displayed* (the frame of the points table), of ids of
the points table (X, Y and role come from there). These functions add and remove photos and
marks, make the library's inputs of the block (:func:`rectify.actions.block.rectify_block`
adjusts it), and turn its solution and report into what the page draws: per photo its tie
points, control marks with their residual vectors, and the tables.
"""

from __future__ import annotations

import math
import os

import numpy as np

from rectify.actions.inputs import PhotoInputs
from rectify.app.state import is_complete, pointset_from_rows, safe_file_name
from rectify.errors import PointsError, SettingsError
from rectify.formats.photo import raw_to_display
from rectify.points import PointSet

__all__ = [
    "photo_names",
    "add_photo",
    "remove_photo",
    "entry_of",
    "markable_ids",
    "set_mark",
    "remove_mark",
    "photo_rows",
    "photo_pointset",
    "block_problem",
    "block_inputs",
    "solution_views",
    "photo_table",
    "pair_table",
    "residual_table",
    "entries_from_state",
]


def photo_names(f: dict) -> list[str]:
    """The facade's photos in block order: the main photo's name, then the others'."""
    main = [f["photo_name"]] if f.get("photo_bytes") else []
    return main + [e["name"] for e in f.get("block") or []]


def add_photo(f: dict, name: str, data: bytes, header) -> dict:
    """Append photo ``name`` (its bytes and ``header`` = (width, height, EXIF orientation)) to the
    block of ``f``; return its entry. SettingsError when the facade has no main photo yet, the file
    is empty, or a photo of that name (the same file name inside the project) is there already."""
    name = os.path.basename(str(name).replace("\\", "/"))
    if not f.get("photo_bytes"):
        raise SettingsError(f"photo {name}: upload the facade's main photo first (section 1); it is photo 1")
    if not data:
        raise SettingsError(f"photo {name}: the file is empty (0 bytes); upload it again")
    taken = {safe_file_name(n).lower() for n in photo_names(f)}
    if safe_file_name(name).lower() in taken:
        raise SettingsError(
            f"photo {name}: a photo of that name is already in the block of facade {f['id']}; give each photo once "
            "(rename the file if it is another photo)"
        )
    w, h, orientation = (int(x) for x in header)
    entry = {"name": name, "bytes": data, "orientation": orientation, "raw_size": [w, h], "marks": []}
    f.setdefault("block", []).append(entry)
    return entry


def entry_of(f: dict, name: str) -> dict:
    """The block entry of photo ``name``; SettingsError naming it when there is none."""
    for e in f.get("block") or []:
        if e["name"] == name:
            return e
    raise SettingsError(f"photo {name} is not in the block of facade {f['id']}")


def remove_photo(f: dict, name: str) -> None:
    """Remove photo ``name`` (and its marks) from the block."""
    entry_of(f, name)
    f["block"] = [e for e in f["block"] if e["name"] != name]


def markable_ids(f: dict) -> list[str]:
    """Ids of the points table that can be marked in another photo: those with X and Y."""
    return [r["id"] for r in f["rows"] if r.get("id") and r.get("X") is not None and r.get("Y") is not None]


def set_mark(f: dict, name: str, pid: str, uv) -> None:
    """Mark point ``pid`` of the points table at ``uv`` (pixels of photo ``name`` as displayed),
    replacing its earlier mark there. PointsError when ``pid`` is not in the table with X, Y,
    or ``uv`` is outside the photo."""
    e = entry_of(f, name)
    pid = str(pid).strip()
    if pid not in markable_ids(f):
        raise PointsError(
            f"point {pid or '(no id)'} is not in the points table with its X, Y: add it there first "
            f"(section 3), then mark it in photo {name}"
        )
    u, v = (float(c) for c in np.asarray(uv, float).reshape(2))
    w, h = _display_size(e)
    if not (math.isfinite(u) and math.isfinite(v) and -0.5 <= u < w - 0.5 and -0.5 <= v < h - 0.5):
        raise PointsError(f"point {pid} at ({u:.1f}, {v:.1f}) is outside photo {name} ({w} x {h} px)")
    e["marks"] = [m for m in e["marks"] if m["id"] != pid] + [{"id": pid, "u": u, "v": v}]


def remove_mark(f: dict, name: str, pid: str) -> None:
    """Remove the mark of ``pid`` from photo ``name`` (nothing when it has none)."""
    e = entry_of(f, name)
    e["marks"] = [m for m in e["marks"] if m["id"] != pid]


def _display_size(e: dict) -> tuple[int, int]:
    w, h = e["raw_size"]
    return (h, w) if int(e.get("orientation") or 1) in (5, 6, 7, 8) else (w, h)


def photo_rows(f: dict, k: int) -> list[dict]:
    """The complete rows (display frame) of photo k of the block (0: the main photo, its table):
    for another photo, the table's rows of its marks with the mark's pixels."""
    if k == 0:
        return [dict(r) for r in f["rows"] if is_complete(r)]
    table = {r["id"]: r for r in f["rows"]}
    out = []
    for m in f["block"][k - 1]["marks"]:
        r = table.get(m["id"])
        if r is not None and r.get("X") is not None and r.get("Y") is not None:
            out.append(dict(r, x_px=float(m["u"]), y_px=float(m["v"])))
    return out


def photo_pointset(f: dict, k: int) -> PointSet:
    """The points of photo k of the block (:func:`photo_rows`) in its RAW frame."""
    name = photo_names(f)[k]
    if k == 0:
        orientation, raw_size = f.get("orientation", 1), f.get("raw_size")
    else:
        orientation, raw_size = f["block"][k - 1]["orientation"], f["block"][k - 1]["raw_size"]
    ps, _ = pointset_from_rows(
        photo_rows(f, k), orientation, raw_size, source=f"photo {name}", plane=f.get("plane") if k == 0 else None
    )
    return ps


def block_problem(f: dict) -> str | None:
    """Why the block of ``f`` cannot be adjusted yet (what to do), or None."""
    if not f.get("photo_bytes"):
        return "Upload the facade's main photo first (section 1): it is photo 1 of the block."
    if not f.get("block"):
        return "Add at least one more photo of this facade that overlaps the main photo."
    if f.get("mode", "points") != "points":
        return "A block is adjusted from control points: switch the mode to control points."
    return None


def block_inputs(f: dict, photos, camera) -> list[PhotoInputs]:
    """The block's photos as the library's inputs, in block order.

    photos : per photo of :func:`photo_names` its (path on the server, decoded
    :class:`rectify.formats.photo.Photo`); camera : the facade's BrownCamera or None (the same
    camera took every photo). The points are in the raw frame (:func:`photo_pointset`)."""
    out = []
    orientations = [f.get("orientation", 1)] + [e["orientation"] for e in f.get("block") or []]
    for k, ((path, photo), orientation) in enumerate(zip(photos, orientations)):
        out.append(
            PhotoInputs(
                points=photo_pointset(f, k),
                camera=camera,
                image_size=(photo.width, photo.height),
                photo=photo,
                image_info={"path": path, "exif_orientation": int(orientation), "points_frame": "display"},
            )
        )
    return out


def solution_views(sol, orientations, raw_sizes) -> list[dict]:
    """What each photo shows of an adjusted block, in its display frame (plain lists).

    sol : the library's :class:`rectify.block.solve.BlockSolution`; orientations, raw_sizes :
    per photo. Per photo: ``ties`` (N, 2) pixels of its tie observations in the fit, ``tie_res_px``
    (N,) their residual lengths (pixels), ``rejected`` (R, 2) tie observations the fit rejected,
    ``control`` [{id, uv (2,), res (2,)}] each control mark with its residual computed - marked
    (pixels), ``check`` [{id, uv}]."""
    fit = sol.fit
    obs = fit.obs
    views = []
    for j, p in enumerate(sol.photos):
        o, (w, h) = int(orientations[j]), raw_sizes[j]
        disp = lambda a, o=o, w=w, h=h: raw_to_display(np.asarray(a, float).reshape(-1, 2), o, w, h)  # noqa: E731
        tie_rows = np.flatnonzero((obs.photo == j) & (obs.kind == "tie"))
        raw = np.array([sol.tracks[int(obs.point_ids[obs.point[i]][1:]) - 1][j] for i in tie_rows], float)
        raw = raw.reshape(-1, 2)
        act = fit.active[tie_rows]
        res = fit.residual_px[tie_rows]
        ctrl_rows = np.flatnonzero((obs.photo == j) & (obs.kind == "control"))
        control = []
        for c, row in zip(p.control, ctrl_rows):
            start = disp([c.u, c.v])[0]
            end = disp(np.array([c.u, c.v]) + fit.residual_px[row])[0]
            control.append({"id": c.id, "uv": start.tolist(), "res": (end - start).tolist()})
        views.append(
            {
                "ties": disp(raw[act]).tolist(),
                "tie_res_px": np.hypot(*res[act].T).tolist() if act.any() else [],
                "rejected": disp(raw[~act]).tolist(),
                "control": control,
                "check": [{"id": c.id, "uv": disp([c.u, c.v])[0].tolist()} for c in p.check],
            }
        )
    return views


def _mm(v) -> float | None:
    return None if v is None else round(float(v) * 1e3, 2)


def _px(v) -> float | None:
    return None if v is None else round(float(v), 3)


def photo_table(report: dict) -> list[dict]:
    """Per photo of a block report: its control and check marks, tie observations and RMS (px)."""
    return [
        {
            "photo": p["name"],
            "control": p["n_control"],
            "check": p["n_check"],
            "tie observations": p["tie_observations"],
            "RMS (px)": _px(p["rms_px"]),
        }
        for p in report["block"]["photos"]
    ]


def pair_table(report: dict) -> list[dict]:
    """The tie points per pair of photos (and the pairs rejected, with why)."""
    t = report["tie_points"]
    rows = [
        {"photos": " – ".join(p["photos"]), "ties": p["ties"], "RMS (px)": _px(p["rms_px"]), "note": ""}
        for p in t["pairs"]
    ]
    rows += [
        {"photos": " – ".join(r["photos"]), "ties": 0, "RMS (px)": None, "note": f"rejected: {r['reason']}"}
        for r in t["rejected_pairs"]
    ]
    return rows


def residual_table(report: dict) -> list[dict]:
    """Control observations (per photo) and check points of a block report: residual (mm), the
    leave-one-out residual of control, the verdict."""
    rows = [
        {
            "id": c["id"],
            "role": "control",
            "photo": c.get("photo"),
            "residual (mm)": _mm(c.get("residual_m")),
            "leave-one-out (mm)": _mm(c.get("loo_residual_m")),
            "verdict": c.get("verdict"),
        }
        for c in report.get("control") or ()
    ]
    checks = {c["id"]: c for c in report["block"].get("check") or ()}
    for c in report.get("check") or ():
        located = checks.get(c["id"], {})
        rows.append(
            {
                "id": c["id"],
                "role": "check",
                "photo": ", ".join(located.get("photos") or [c.get("photo") or ""]),
                "residual (mm)": _mm(c.get("residual_m")),
                "leave-one-out (mm)": None,
                "verdict": c.get("verdict"),
            }
        )
    return rows


def entries_from_state(items, read_member, fid: str) -> list[dict]:
    """The block entries of facade ``fid`` from a project archive's state (its ``block`` list,
    each with ``photo`` the member path of the photo); ``read_member(path, what)`` reads a member.
    SettingsError naming the facade for an entry that is not one."""
    out: list[dict] = []
    for item in items or []:
        if not isinstance(item, dict) or not isinstance(item.get("name"), str):
            raise SettingsError(f"project archive: a block photo of facade {fid} has no name")
        name = item["name"]
        size = item.get("raw_size")
        if not (isinstance(size, list) and len(size) == 2 and all(isinstance(s, int) and s > 0 for s in size)):
            raise SettingsError(f"project archive: block photo {name} of facade {fid} has no valid raw_size")
        orientation = item.get("orientation")
        marks = []
        for m in item.get("marks") or []:
            try:
                marks.append({"id": str(m["id"]), "u": float(m["u"]), "v": float(m["v"])})
            except (KeyError, TypeError, ValueError):
                raise SettingsError(
                    f"project archive: a mark in block photo {name} of facade {fid} is not one"
                ) from None
        if name in {e["name"] for e in out}:
            raise SettingsError(f"project archive: block photo {name} of facade {fid} appears twice")
        out.append(
            {
                "name": name,
                "bytes": read_member(item.get("photo"), f"block photo {name} of facade {fid}"),
                "orientation": orientation if orientation in range(1, 9) else 1,
                "raw_size": [int(s) for s in size],
                "marks": marks,
            }
        )
    return out
