"""Epochs in the app: a later photo registered to an earlier plan, its comparison views and
the review of the change polygons (plain, no Streamlit).

The registration is the library's (:func:`rectify.actions.register.register_photo` and
:func:`rectify.actions.register.write_registration`); the reviewed change polygons are
written by the library's writers (:func:`rectify.actions.register.change_elements`, the
GeoJSON writer and the DXF writer). What is here: the plan of an uploaded archive unpacked
inside the session's folder with the project archive's guards and removed once read, the
epoch's files written for the library, the server's folders taken out of the report, the
comparison pictures (swipe, blink, side by side, the polygons drawn over them) and the rows
of the review table. The epoch itself (what the project holds) is
:mod:`rectify.app.epoch_state`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import html
import io
import math
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterator

import cv2
import numpy as np

from rectify.actions.register import PLAN_LAYER, RegisterResult, change_elements, register_photo, write_registration
from rectify.app.elements import facade_to_preview
from rectify.app.epoch_state import FILES, clean_review, clean_settings
from rectify.app.project_zip import safe_extract
from rectify.app.state import safe_file_name
from rectify.atomic import write_bytes_atomic
from rectify.errors import InputFileError
from rectify.formats.geojson import geojson_text
from rectify.formats.report_json import grid_from_report, read_report
from rectify.settings import RegisterSettings
from rectify.writers.dxf import write_facade_dxf
from rectify.writers.raster_view import data_uri

__all__ = [
    "inputs_signature",
    "unpacked_plan",
    "register_epoch",
    "clean_paths",
    "fresh_review",
    "review_rows",
    "review_from_rows",
    "write_reviewed",
    "previews",
    "draw_changes",
    "swipe",
    "blink_html",
    "REVIEW_COLUMNS",
]

#: The review table's columns (the library's figures of each polygon, then the review).
REVIEW_COLUMNS = ("id", "area_m2", "mean_difference", "mean_luminance_change", "X", "Y", "keep", "note")
#: Grey shown where a raster has no photo (nodata) in the comparison pictures.
NODATA_GREY = 232
KEPT_RGB = (230, 30, 30)
DISCARDED_RGB = (150, 150, 150)


# ---------------------------------------------------------------------------- what a registration is made from
def inputs_signature(epoch: dict) -> str:
    """A digest of what the registration of ``epoch`` is made from (plan, files, camera,
    settings; not the review): a result is shown only for the inputs it was made from."""
    h = hashlib.blake2b(digest_size=16)

    def add(value) -> None:
        data = value if isinstance(value, bytes) else repr(value).encode()
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)

    add(str(epoch.get("plan")))
    for key in FILES:
        item = epoch.get(key) or {}
        add(item.get("name"))
        add(item.get("bytes") or b"")
    cam = epoch.get("camera") or {}
    add((cam.get("kind"), cam.get("preset"), cam.get("file_name")))
    add(cam.get("file_bytes") or b"")
    add(sorted(clean_settings(epoch.get("settings")).items()))
    return h.hexdigest()


def _archive_error(message: str, name: str) -> InputFileError:
    """The project archive's guard message, said of the plan archive ``name``."""
    return InputFileError(message.replace("project archive", f"plan archive {name}", 1))


@contextlib.contextmanager
def unpacked_plan(data: bytes, name: str, parent: str, max_bytes: int | None = None) -> Iterator[str]:
    """``with unpacked_plan(zip bytes, file name, folder) as report:`` the plan archive
    unpacked into a new folder inside ``parent`` with the project archive's guards
    (:func:`rectify.app.project_zip.safe_extract`: nothing outside the folder, no links, no
    zip bombs, at most ``max_bytes``); ``report`` is the path of its one
    ``<stem>.report.json``. The folder is removed when the block ends.

    InputFileError (one line naming the archive) for an empty file, a file that is not a zip,
    an archive without a report or with several."""
    if not data:
        raise InputFileError(f"plan archive {name}: the file is empty; upload the zip again")
    if not zipfile.is_zipfile(io.BytesIO(data)):
        raise InputFileError(
            f"plan archive {name}: not a zip file; zip the <stem>.report.json that rectify image wrote "
            "with the GeoTIFF it names"
        )
    os.makedirs(parent, exist_ok=True)
    dest = tempfile.mkdtemp(prefix="plan-", dir=parent)
    try:
        try:
            names = safe_extract(data, dest, max_bytes)
        except InputFileError as e:
            raise _archive_error(str(e), name) from None
        reports = sorted(n for n in names if n.lower().endswith(".report.json") and not n.endswith("/"))
        if len(reports) != 1:
            found = "no <stem>.report.json" if not reports else f"{len(reports)} reports ({', '.join(reports[:3])})"
            raise InputFileError(
                f"plan archive {name}: {found} inside; zip the one report.json of the plan with the GeoTIFF it names"
            )
        yield os.path.join(dest, *reports[0].replace("\\", "/").split("/"))
    finally:
        shutil.rmtree(dest, ignore_errors=True)


def _written(folder: str, item: dict | None, default: str) -> str | None:
    """The epoch's file ``item`` ({"name", "bytes"}) written into ``folder``; its path (None: no file)."""
    if not item:
        return None
    return write_bytes_atomic(os.path.join(folder, safe_file_name(item.get("name") or default, default)), item["bytes"])


def _camera_arg(cam: dict, folder: str) -> str | None:
    """The ``camera`` argument of :func:`register_photo` for a camera choice: None, a preset or a file written."""
    kind = (cam or {}).get("kind", "none")
    if kind == "preset":
        return f"preset:{cam['preset']}"
    if kind == "file":
        return _written(folder, {"name": cam.get("file_name"), "bytes": cam.get("file_bytes") or b""}, "camera.json")
    return None


def clean_paths(value, folders):
    """``value`` (a report: dicts, lists, strings) with every path inside one of ``folders``
    (the server's work folders) reduced to its file name: a downloaded report never shows them."""
    roots = tuple(os.path.join(os.path.abspath(f), "") for f in folders if f)
    if isinstance(value, dict):
        return {k: clean_paths(v, folders) for k, v in value.items()}
    if isinstance(value, list):
        return [clean_paths(v, folders) for v in value]
    if isinstance(value, str) and roots and os.path.isabs(value) and value.startswith(roots):
        return os.path.basename(value)
    return value


def register_epoch(
    epoch: dict,
    plan_report: str,
    work: str,
    *,
    step: Callable[[str], None] = lambda text: None,
    hide=(),
    ties=None,
) -> dict:
    """Register the later photo of ``epoch`` to the plan of ``plan_report`` and write the set
    into a new folder inside ``work``; return {"result": RegisterResult, "out": that folder,
    "names": the files written}. Nothing is left in ``work`` when the library refuses.

    step : called with what is being done (a progress line); hide : more folders whose paths
    are taken out of the report (besides ``work`` and the plan's); ties : the tie finder
    (tests; None: the library's SIFT matcher)."""
    out = tempfile.mkdtemp(prefix="epoch-", dir=work)
    try:
        inp = os.path.join(out, "in")
        os.makedirs(inp)
        photo = _written(inp, epoch["photo"], "later.jpg")
        s = clean_settings(epoch.get("settings"))
        step("Matching tie points between the later photo and the plan, fitting the transform …")
        result = register_photo(
            photo,
            plan_report,
            camera=_camera_arg(epoch.get("camera") or {}, inp),
            points=_written(inp, epoch.get("points"), "check.csv"),
            mask=_written(inp, epoch.get("mask"), "mask.png"),
            settings=RegisterSettings(min_area_m2=s["min_area_m2"], k_mad=s["k_mad"]),
            ties=ties,
            stem=safe_file_name(os.path.splitext(epoch["photo"]["name"])[0], "later"),
        )
        report = clean_paths(result.report, (work, os.path.dirname(os.path.abspath(plan_report)), *hide))
        result = dataclasses.replace(result, report=report)
        step("Writing the registered raster, the change polygons and the report …")
        names = write_registration(result, os.path.join(out, "set"))
        shutil.rmtree(inp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    return {"result": result, "out": os.path.join(out, "set"), "names": names, "folder": out}


# ---------------------------------------------------------------------------- the review
def fresh_review(polygons, old: dict | None = None) -> dict:
    """The review of ``polygons`` (the library's change polygons): every one kept with no
    note, or as ``old`` said for the ids it has (the same registration made again)."""
    old = clean_review(old)
    return {p["id"]: old.get(p["id"], {"keep": True, "note": ""}) for p in polygons}


def review_rows(polygons, review: dict) -> list[dict]:
    """The review table's rows (:data:`REVIEW_COLUMNS`): id, area (m²), mean difference and
    mean luminance change (0-255 levels), centroid X, Y (m), keep, note."""
    rows = []
    for p in polygons:
        r = review.get(p["id"]) or {"keep": True, "note": ""}
        rows.append(
            {
                "id": p["id"],
                "area_m2": round(float(p["area_m2"]), 4),
                "mean_difference": round(float(p["mean_difference"]), 1),
                "mean_luminance_change": round(float(p["mean_luminance_change"]), 1),
                "X": round(float(p["centroid"][0]), 3),
                "Y": round(float(p["centroid"][1]), 3),
                "keep": bool(r["keep"]),
                "note": r["note"],
            }
        )
    return rows


def _note(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    text = str(value)
    return "" if text in ("<NA>", "nan", "None") else text


def review_from_rows(records, polygons) -> dict:
    """The review from the table's records (as ``DataFrame.to_dict("records")`` gives them):
    one entry per polygon of ``polygons``; a record for another id is ignored, a polygon
    without a record is kept."""
    by_id = {str(r.get("id")): r for r in records}
    out = {}
    for p in polygons:
        r = by_id.get(p["id"], {})
        keep = r.get("keep", True)
        keep = True if keep is None or (isinstance(keep, float) and math.isnan(keep)) else bool(keep)
        out[p["id"]] = {"keep": keep, "note": _note(r.get("note")).strip()}
    return clean_review(out)


def write_reviewed(result: RegisterResult, out: str, review: dict) -> dict[str, bytes]:
    """The reviewed change polygons (only the kept ones, with their notes) as
    ``<stem>.reviewed.geojson`` and a ``<stem>.reviewed.dxf`` (both rasters as underlays, the
    kept polygons on the CHANGE layer), written into ``out`` beside the registration's set;
    {file name: bytes}."""
    stem = result.stem
    els = change_elements(result.change, f"{stem} (reviewed)", review)
    files = {f"{stem}.reviewed.geojson": geojson_text(els, name=stem).encode("utf-8")}
    report = read_report(os.path.join(out, f"{stem}.report.json"))
    view = os.path.join(out, f"{stem}.jpg")
    plan_view = os.path.join(out, f"{stem}_plan.jpg")
    dxf = os.path.join(out, f"{stem}.reviewed.dxf")
    write_facade_dxf(
        dxf,
        report,
        grid_from_report(report),
        view if os.path.isfile(view) else None,
        elements=els if len(els) else None,
        facade=stem,
        underlays=((plan_view, PLAN_LAYER),) if os.path.isfile(plan_view) else (),
    )
    with open(dxf, "rb") as fh:
        files[os.path.basename(dxf)] = fh.read()
    return files


# ---------------------------------------------------------------------------- the comparison pictures
def _reduced(image: np.ndarray, valid: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(h, w, 3) uint8 RGB of a BGR raster at ``size`` (w, h), nodata grey."""
    img = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    ok = cv2.resize(valid.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    img[~ok] = NODATA_GREY
    return img


def previews(result: RegisterResult, max_width: int) -> tuple[np.ndarray, np.ndarray]:
    """(plan, later): (h, w, 3) uint8 RGB pictures of the plan and of the registered raster at
    one size (the grid reduced to at most ``max_width`` px wide), pixel on pixel."""
    h, w = result.plan.image.shape[:2]
    f = max(1.0, w / float(max_width))
    size = (max(1, round(w / f)), max(1, round(h / f)))
    return _reduced(result.plan.image, result.plan.valid, size), _reduced(result.data, result.valid, size)


def draw_changes(img: np.ndarray, polygons, raster: dict, review: dict) -> np.ndarray:
    """A copy of the RGB picture ``img`` (a reduction of the grid of ``raster``, the report's
    ``raster`` section) with the change polygons drawn over it: kept ones red with their id,
    discarded ones thin and grey."""
    out = np.ascontiguousarray(img.copy())
    size = (out.shape[1], out.shape[0])
    for p in polygons:
        kept = (review.get(p["id"]) or {}).get("keep", True)
        px = np.round(facade_to_preview(np.asarray(p["coords"], float), size, raster) * 16).astype(np.int32)
        colour = KEPT_RGB if kept else DISCARDED_RGB
        cv2.polylines(out, [px.reshape(-1, 1, 2)], True, colour, 2 if kept else 1, cv2.LINE_AA, 4)
        x, y = (int(c) for c in px.max(axis=0) // 16)
        y0 = int(px[:, 1].min()) // 16
        cv2.putText(
            out,
            p["id"],
            (min(x + 3, size[0] - 30), max(y0 + 12, 12)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            colour,
            1,
            cv2.LINE_AA,
        )
    return out


def swipe(plan: np.ndarray, later: np.ndarray, share: float) -> np.ndarray:
    """The plan left of a vertical line at ``share`` (0..1) of the width, the later raster right
    of it (two pictures of one size), the line drawn."""
    if plan.shape != later.shape:
        raise ValueError(f"swipe of pictures of different sizes {plan.shape} and {later.shape}")
    w = plan.shape[1]
    x = int(round(min(max(float(share), 0.0), 1.0) * w))
    out = later.copy()
    out[:, :x] = plan[:, :x]
    a, b = max(x - 1, 0), min(x + 1, w)
    out[:, a:b] = (255, 255, 255)
    if b - a and w > 2:
        out[:, max(a - 1, 0) : a] = 0
        out[:, b : b + 1] = 0
    return out


def blink_html(plan: np.ndarray, later: np.ndarray, period_s: float = 1.6) -> str:
    """A self-contained HTML block that blinks between the two RGB pictures (a CSS animation:
    the later raster over the plan, shown half of every ``period_s`` seconds)."""
    h, w = plan.shape[:2]
    uri_a = data_uri(cv2.cvtColor(plan, cv2.COLOR_RGB2BGR), "jpg", 88)
    uri_b = data_uri(cv2.cvtColor(later, cv2.COLOR_RGB2BGR), "jpg", 88)
    style = f"position:absolute;left:0;top:0;width:{w}px;height:{h}px"
    return (
        "<style>@keyframes rectify-blink{0%,49.9%{opacity:1}50%,100%{opacity:0}}"
        f".rectify-blink-later{{animation:rectify-blink {period_s:g}s step-end infinite}}</style>"
        f'<div class="rectify-blink" style="position:relative;width:{w}px;height:{h}px;max-width:100%">'
        f'<img alt="plan" src="{html.escape(uri_a)}" style="{style}">'
        f'<img alt="later photo" class="rectify-blink-later" src="{html.escape(uri_b)}" style="{style}">'
        "</div>"
    )
