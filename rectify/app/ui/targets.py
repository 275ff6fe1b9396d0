"""The app's "Measure all targets": measure, review, accept or reject.

Plain functions (no Streamlit) run the library's automatic measurement
(:func:`rectify.targets.measure.measure_targets`) on the current facade -- the photo in
the raw frame, its camera, and the points rows of :mod:`rectify.app.state` (pixels in
the DISPLAY frame) -- and turn its records into *proposals*: one per point with X, Y,
the measured pixel (display frame), its sigma, the offset from where the fit predicted
it, a status ("found", "suspect", "not found") and the reason. Accepting a proposal
sets the point's pixel through :func:`rectify.app.edits.move_point` (the edit a loupe
click makes), so it goes into the undo history like a click; rejecting leaves the rows
as they are.

:func:`section_targets` is the Streamlit part: the button, the review table, Accept all,
per-point accept / reject and "show in loupe" (the loupe moves onto the target and the
next loupe click moves that point).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import streamlit as st

from rectify.app import edits
from rectify.app import state as sup
from rectify.app.ui.session import LOUPE_PX, camera_of, message, set_rows, ss
from rectify.errors import RectifyError
from rectify.formats.photo import display_to_raw, raw_to_display
from rectify.targets.coded import parse_targets_spec
from rectify.targets.measure import TargetKind, TargetSettings, measure_targets
from rectify.targets.records import FOUND, SUSPECT, TargetCoord

NOT_FOUND = "not found"
#: The coded marker dictionaries offered (any OpenCV name also works through the library).
DICTIONARIES = ("DICT_4X4_50", "DICT_4X4_100", "DICT_5X5_100", "DICT_6X6_250", "DICT_APRILTAG_36H11")
MIN_SEEDS = 4


# ---------------------------------------------------------------------------- plain: inputs
def coords_from_rows(rows) -> list[TargetCoord]:
    """The targets to measure: every row with an id and X, Y (its role kept)."""
    return [
        TargetCoord(r["id"], float(r["X"]), float(r["Y"]), role=r.get("role") or "control", line=i)
        for i, r in enumerate(rows, 1)
        if r.get("id") and r.get("X") is not None and r.get("Y") is not None
    ]


def seeds_from_rows(rows, orientation: int = 1, raw_size=None) -> list[tuple]:
    """The marked rows with X, Y as seeds [(id, u, v, None)] in the RAW frame."""
    marked = [r for r in rows if sup.is_complete(r) and r.get("id")]
    if not marked:
        return []
    uv = np.array([[r["x_px"], r["y_px"]] for r in marked], float)
    if orientation != 1:
        uv = display_to_raw(uv, orientation, *raw_size)
    return [(r["id"], float(u), float(v), None) for r, (u, v) in zip(marked, uv)]


def can_measure(rows, dictionary: str | None, marker_rule: str | None = None) -> tuple[bool, str]:
    """(whether "Measure all targets" can run, why not): coded markers need nothing marked
    but a rule naming a marker's point, uncoded targets need four marked points with X, Y."""
    if not coords_from_rows(rows):
        return False, "the points table has no point with X, Y: import the targets' coordinates first"
    if dictionary and not (marker_rule or "").strip():
        return False, "say which point a marker is: its point id from the marker id, e.g. T{id:02d}"
    n = len(seeds_from_rows(rows))
    if dictionary or n >= MIN_SEEDS:
        return True, ""
    return False, f"mark {MIN_SEEDS - n} more target(s) by hand (4 are needed to predict the others)"


def measure_rows(
    image_raw: np.ndarray,
    rows,
    camera=None,
    *,
    orientation: int = 1,
    raw_size=None,
    dictionary: str | None = None,
    kind: str = "auto",
    marker_rule: str | None = None,
    target_size_m: float | None = None,
    source: str = "photo",
):
    """Measure the targets of ``rows`` on the raw photo ``image_raw``: the library's
    :class:`~rectify.targets.measure.TargetResult` (raw pixels). The marked rows are the
    seeds; ``dictionary`` (e.g. "DICT_4X4_50" or "aruco:DICT_4X4_50") finds coded markers,
    named by ``marker_rule`` (e.g. "T{id:02d}"); ``target_size_m`` is the uncoded targets'
    disc radius in metres (None or 0: measured at the seeds, as ``--target-size``). Raises
    what the library raises."""
    if raw_size is None:
        raw_size = (image_raw.shape[1], image_raw.shape[0])
    settings = TargetSettings(
        kind=kind,
        dictionary=parse_targets_spec(dictionary) if dictionary else None,
        marker_rule=marker_rule or None,
        target_radius_m=target_size_m or None,
    )
    return measure_targets(
        image_raw,
        coords_from_rows(rows),
        camera,
        seeds=seeds_from_rows(rows, orientation, raw_size),
        settings=settings,
        source=source,
    )


# ---------------------------------------------------------------------------- plain: proposals
def _display(uv, orientation: int, raw_size):
    if uv is None:
        return None
    p = np.asarray(uv, float).reshape(1, 2)
    if orientation != 1:
        p = raw_to_display(p, orientation, *raw_size)
    return float(p[0, 0]), float(p[0, 1])


def proposals_from_result(result, rows, orientation: int = 1, raw_size=None) -> list[dict]:
    """One proposal per target of ``result``, pixels in the DISPLAY frame:
    {id, status ("found" / "suspect" / "not found"), kind, source, x_px, y_px, sigma_px,
    dx, dy (from the prediction, px; None without one), predicted ((x, y) px where the fit
    expected it, or None), predicted_sigma_px, reason (why a target was not found: out of
    frame, low contrast, occluded or missing, ...), was (the row's pixel or None),
    decision (None, "accepted" or "rejected")}."""
    if raw_size is None:
        raw_size = tuple(result.image_size)
    current = {r["id"]: ((r["x_px"], r["y_px"]) if sup.is_marked(r) else None) for r in rows}
    out = []
    for rec in result.records:
        status = {FOUND: "found", SUSPECT: "suspect"}.get(rec.status, NOT_FOUND)
        uv = _display(None if rec.u is None else (rec.u, rec.v), orientation, raw_size)
        pred = _display(rec.predicted, orientation, raw_size)
        dx = dy = None
        if uv is not None and pred is not None:
            dx, dy = uv[0] - pred[0], uv[1] - pred[1]
        out.append(
            {
                "id": rec.id,
                "status": status,
                "kind": rec.kind,
                "source": rec.source,
                "x_px": None if uv is None else uv[0],
                "y_px": None if uv is None else uv[1],
                "sigma_px": rec.sigma_px,
                "dx": dx,
                "dy": dy,
                "predicted": pred,
                "predicted_sigma_px": rec.predicted_sigma_px,
                "reason": rec.reason,
                "was": current.get(rec.id),
                "decision": None,
            }
        )
    return out


def accept(rows, proposals, ids=None) -> tuple[list[dict], list[dict]]:
    """(rows, proposals) after accepting: every "found" proposal not yet decided (``ids``
    None: Accept all), or the proposals named in ``ids`` that have a pixel (a suspect
    too, when the user chooses it). Each sets only the point's pixel
    (:func:`rectify.app.edits.move_point`); a point no longer in the table is skipped."""
    want = None if ids is None else set(ids)
    have = {r["id"] for r in rows}
    new = []
    for p in proposals:
        p = dict(p)
        take = (p["status"] == "found" and p["decision"] is None) if want is None else p["id"] in want
        if take and p["x_px"] is not None and p["id"] in have:
            rows = edits.move_point(rows, p["id"], (p["x_px"], p["y_px"]))
            p["decision"] = "accepted"
        new.append(p)
    return rows, new


def reject(proposals, ids) -> list[dict]:
    """The proposals with those of ``ids`` marked rejected (the rows do not change)."""
    ids = set(ids)
    return [{**p, "decision": "rejected"} if p["id"] in ids else dict(p) for p in proposals]


def review_table(proposals) -> list[dict]:
    """The rows of the review table: id, status, dx, dy, sigma (px, from the refinement's
    residuals), reason (why not found) with where it was predicted, decision."""

    def r3(x):
        return None if x is None else round(float(x), 3)

    return [
        {
            "id": p["id"],
            "status": p["status"],
            "dx_px": r3(p["dx"]),
            "dy_px": r3(p["dy"]),
            "sigma_px": r3(p["sigma_px"]),
            "reason": p["reason"] + _predicted_note(p),
            "decision": p["decision"] or "",
        }
        for p in proposals
    ]


def _predicted_note(p: dict) -> str:
    """ " (predicted at x, y px)" for a proposal not found that has a prediction, else ""."""
    pred = p.get("predicted")
    if p["status"] != NOT_FOUND or pred is None:
        return ""
    sig = p.get("predicted_sigma_px")
    return f" (predicted at {pred[0]:.1f}, {pred[1]:.1f} px" + ("" if sig is None else f", sigma {sig:.2f} px") + ")"


def counts(proposals) -> dict:
    return {s: sum(p["status"] == s for p in proposals) for s in ("found", "suspect", NOT_FOUND)}


# ---------------------------------------------------------------------------- Streamlit
def _store(f: dict) -> dict:
    return ss.setdefault("rectify_targets", {}).setdefault(f["id"], {"proposals": [], "notes": []})


def _run_measure(f: dict, pdata: dict, dictionary, kind: str, rule: str, size_m: float = 0.0) -> None:
    """Button callback: measure all targets of the facade, keep the proposals for review
    (judged on the rows as they are at the click, not on the state the button was drawn with)."""
    store = _store(f)
    ok, why = can_measure(f["rows"], dictionary, rule)
    if not ok:
        message("warning", f"Measure all targets: {why}")
        return
    try:
        result = measure_rows(
            pdata["photo"].image,
            f["rows"],
            camera_of(f),
            orientation=f.get("orientation", 1),
            raw_size=tuple(f["raw_size"]),
            dictionary=dictionary,
            kind=kind,
            marker_rule=rule,
            target_size_m=size_m or None,
            source=f.get("photo_name") or "photo",
        )
    except RectifyError as e:
        message("error", f"Measure all targets: {e}")
        return
    store["proposals"] = proposals_from_result(result, f["rows"], f.get("orientation", 1), tuple(f["raw_size"]))
    store["notes"] = list(result.notes)
    c = counts(store["proposals"])
    message(
        "success",
        f"Targets measured: {c['found']} found, {c['suspect']} suspect, {c[NOT_FOUND]} not found. "
        "Review them below, then accept.",
    )


def _accept(f: dict, ids=None) -> None:
    store = _store(f)
    rows, store["proposals"] = accept(f["rows"], store["proposals"], ids)
    if rows != f["rows"]:
        set_rows(f, rows)


def _reject(f: dict, ids) -> None:
    store = _store(f)
    store["proposals"] = reject(store["proposals"], ids)


def _show(f: dict, pdata: dict, pid: str) -> None:
    """The loupe onto the target (its measured pixel, else the point's), and the next
    loupe click moves that point."""
    p = next((p for p in _store(f)["proposals"] if p["id"] == pid), None)
    uv = (p["x_px"], p["y_px"]) if p and p["x_px"] is not None else (p or {}).get("was")
    if uv is None:
        message("info", f"{pid}: no pixel to show; mark it by hand in the loupe")
        return
    sup.place_loupe(f, uv, pdata["size"], ss.get("loupe_zoom", 10), LOUPE_PX)
    f["next"] = pid


def section_targets(f: dict, pdata: dict) -> None:
    """ "Measure all targets", then the review list (accept, reject, show in loupe)."""
    # keyed and stateful: open it stays, whatever a choice inside it reruns or redraws around it
    key = f"targets_panel_{f['id']}"
    opened = bool(_store(f)["proposals"])
    panel = st.expander("Measure all targets automatically", expanded=opened, key=key, on_change="rerun")
    with panel:
        if not panel.open:  # closed: its widgets are not built on every click in the loupe
            return
        c1, c2, c3 = st.columns(3)
        coded = c1.selectbox(
            "Targets",
            ["uncoded (from 4 marked points)"] + [f"coded: {d}" for d in DICTIONARIES],
            key=f"targets_dict_{f['id']}",
        )
        dictionary = coded.split(": ", 1)[1] if coded.startswith("coded: ") else None
        kind = c2.selectbox("Uncoded kind", [k.value for k in TargetKind], key=f"targets_kind_{f['id']}")
        rule = c3.text_input(
            "Point id of marker",
            value="",
            placeholder="T{id:02d}",
            key=f"targets_rule_{f['id']}",
            help="e.g. T{id:02d}: marker 7 is point T07",
            disabled=dictionary is None,
        )
        size_m = st.number_input(
            "Uncoded target radius (m)",
            min_value=0.0,
            value=0.0,
            step=0.005,
            format="%.3f",
            key=f"targets_size_{f['id']}",
            help="the disc's radius, as --target-size; 0: measured at the marked points",
        )
        ok, why = can_measure(f["rows"], dictionary, rule)
        st.button(  # never disabled: what it needs is checked at the click (_run_measure)
            "Measure all targets",
            key=f"targets_measure_{f['id']}",
            type="primary" if ok else "secondary",
            help=why or None,
            on_click=_run_measure,
            args=(f, pdata, dictionary, kind, rule, float(size_m)),
        )
        if why:
            st.caption(why)
        _review(f, pdata)


def _review(f: dict, pdata: dict) -> None:
    store = _store(f)
    props = store["proposals"]
    if not props:
        return
    for note in store["notes"]:
        st.caption(f"note: {note}")
    st.dataframe(pd.DataFrame(review_table(props)), hide_index=True, width="stretch")
    st.button(
        "Accept all found",
        key=f"targets_accept_all_{f['id']}",
        on_click=_accept,
        args=(f,),
        disabled=not any(p["status"] == "found" for p in props if p["decision"] is None),
    )
    pid = st.selectbox("Target", [p["id"] for p in props], key=f"targets_pick_{f['id']}")
    b1, b2, b3 = st.columns(3)
    b1.button("Accept", key=f"targets_accept_{f['id']}", on_click=_accept, args=(f, [pid]))
    b2.button("Reject", key=f"targets_reject_{f['id']}", on_click=_reject, args=(f, [pid]))
    b3.button(
        "Show in loupe",
        key=f"targets_show_{f['id']}",
        on_click=_show,
        args=(f, pdata, pid),
        help="the loupe moves onto the target; a click in the loupe then moves this point",
    )
