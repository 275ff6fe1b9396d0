"""The app's epochs section: a later photo registered to an earlier plan, compared by swipe,
blink or side by side, and its change polygons reviewed and downloaded.

The plan is one of the project's facades rectified in this session (its report and raster
in the session's folder) or an uploaded archive of a ``<stem>.report.json`` with its
raster. "Register" is one library call (:func:`rectify.app.epochs.register_epoch`: the
library's ``register_photo`` and ``write_registration``); only when it succeeds does the
epoch (:mod:`rectify.app.epoch_state`) enter the project, so a refusal leaves the project as
it was. The review (keep, note) is project data, undoable and saved with the project; the
registration's result is derived and kept in ``ss["rectify_epochs"]`` for the inputs it
was made from.
"""

from __future__ import annotations

import os
import shutil

import pandas as pd
import streamlit as st

from rectify.app.downloads import MIME, download_label
from rectify.app.epoch_state import new_epoch
from rectify.app.epochs import (
    blink_html,
    draw_changes,
    fresh_review,
    inputs_signature,
    previews,
    register_epoch,
    review_from_rows,
    review_rows,
    swipe,
    unpacked_plan,
    write_reviewed,
)
from rectify.app.ui.session import PREVIEW_PX, clean_text, folder, new_upload, project, ss, wkey
from rectify.errors import RectifyError, SettingsError

UPLOAD = "\x00upload"  # the plan select's entry for an uploaded plan archive
VIEWS = ("Swipe", "Blink", "Side by side")
PHOTO_TYPES = ["jpg", "jpeg", "png", "tif", "tiff"]


def _plan_report(fid: str) -> str | None:
    """The report of facade ``fid``'s photo-plane rectified in this session, or None."""
    res = ss["rectify_results"].get(fid)
    if not res:
        return None
    path = os.path.join(ss["rectify_workdir"], fid, "out", f"{fid}.report.json")
    return path if os.path.isfile(path) else None


def _upload(label: str, key: str, types=None, help=None) -> dict | None:
    """{"name", "bytes"} of the file in uploader ``key`` (None: none, or an empty one, said)."""
    up = st.file_uploader(label, type=types, key=wkey(key), help=help)
    if up is None:
        return None
    data = up.getvalue()
    if not data:
        if new_upload(key, up):
            st.error(f"{label}: {up.name} is empty (0 bytes); upload it again.")
        return None
    return {"name": up.name, "bytes": data}


def _camera_choice(f: dict, ep: dict | None) -> dict | None:
    """The later photo's camera: the facade's, none, or a calibration file (uploaded, or the
    epoch's); None while a file is chosen but not uploaded."""
    kinds = {
        "facade": f"The camera of facade {f['id']}",
        "none": "No calibration",
        "file": "Its own lens model (upload it)",
    }
    old = (ep or {}).get("camera") or f["camera"]
    index = 0 if old == f["camera"] else (1 if old.get("kind") == "none" else 2)
    kind = st.radio(
        "Camera of the later photo", list(kinds), format_func=kinds.get, index=index, key=wkey(f"epoch_cam_{f['id']}")
    )
    if kind == "facade":
        return dict(f["camera"])
    if kind == "none":
        return {"kind": "none"}
    up = _upload("Calibration of the later photo", f"epoch_cam_up_{f['id']}")
    if up is not None:
        return {"kind": "file", "file_name": up["name"], "file_bytes": up["bytes"]}
    return dict(old) if old.get("kind") == "file" and old.get("file_bytes") else None


def _candidate(f: dict, ep: dict | None) -> tuple[dict | None, str]:
    """(the epoch the widgets describe, or None; what is missing). A file not uploaded
    again is the epoch's own (after a restore the Register button makes it again)."""
    fid = f["id"]
    plans = [k for k in project()["facades"] if _plan_report(k)]
    options = plans + [UPLOAD]
    old_plan = UPLOAD if (ep or {}).get("plan_upload") else (ep or {}).get("plan")
    default = old_plan if old_plan in options else (fid if fid in plans else options[0])
    choice = st.selectbox(
        "Plan: the earlier photo-plane",
        options,
        index=options.index(default),
        format_func=lambda k: (
            "an uploaded plan (zip of its report.json and raster)"
            if k == UPLOAD
            else f"facade {k}, rectified in this session"
        ),
        key=wkey(f"epoch_plan_{fid}_{'|'.join(plans)}"),  # a new facade rectified: the select starts again
    )
    plan_upload = None
    if choice == UPLOAD:
        plan_upload = _upload(
            "Plan archive (zip of <stem>.report.json and the GeoTIFF it names)", f"epoch_plan_up_{fid}", ["zip"]
        ) or (ep or {}).get("plan_upload")
    c1, c2 = st.columns(2)
    with c1:
        photo = _upload("Later photo (same facade, another day)", f"epoch_photo_{fid}", PHOTO_TYPES) or (ep or {}).get(
            "photo"
        )
    with c2:
        camera = _camera_choice(f, ep)
    with st.expander("Mask, check points and change threshold (optional)"):
        m1, m2 = st.columns(2)
        with m1:
            mask = _upload("Mask (photo's size, nonzero where tie points may be)", f"epoch_mask_{fid}", PHOTO_TYPES)
            points = _upload("Check points measured again (id, x_px, y_px, X, Y)", f"epoch_points_{fid}", ["csv"])
        old_s = (ep or {}).get("settings") or {}
        with m2:
            k_mad = st.number_input(
                "Change threshold K (median + K × 1.4826 MAD)",
                min_value=1.0,
                max_value=50.0,
                value=float(old_s.get("k_mad") or 6.0),
                step=0.5,
                key=wkey(f"epoch_kmad_{fid}"),
            )
            area = st.number_input(
                "Smallest change kept, m² (0: 64 plan pixels)",
                min_value=0.0,
                value=float(old_s.get("min_area_m2") or 0.0),
                format="%.4f",
                key=wkey(f"epoch_area_{fid}"),
            )
    if choice == UPLOAD and plan_upload is None:
        return None, ("Upload the plan archive." if plans else "Rectify a facade (section 5) or upload a plan archive.")
    if photo is None:
        return None, "Upload the later photo."
    if camera is None:
        return None, "Upload the calibration of the later photo."
    cand = new_epoch(
        plan_upload["name"] if plan_upload else choice,
        photo,
        camera,
        plan_upload=plan_upload,
        mask=mask or (ep or {}).get("mask"),
        points=points or (ep or {}).get("points"),
        settings={"k_mad": k_mad, "min_area_m2": area or None},
    )
    return cand, ""


def _run(f: dict, cand: dict) -> None:
    """Register ``cand``; on success it becomes the facade's epoch (the review kept for the
    same inputs), on a refusal the page says why in one line and the project is unchanged."""
    fid = f["id"]
    work = folder(fid, "epoch")
    refused = None
    with st.status("Registering the later photo to the plan …", expanded=True) as status:
        try:
            if cand.get("plan_upload"):
                status.write("Unpacking the plan archive …")
                up = cand["plan_upload"]
                with unpacked_plan(up["bytes"], up["name"], work, ss["rectify_workspace"].budget_left()) as unpacked:
                    done = register_epoch(cand, unpacked, work, step=status.write)
            else:
                report = _plan_report(cand["plan"])
                if report is None:
                    raise SettingsError(f"facade {cand['plan']} is not rectified in this session: rectify it first")
                done = register_epoch(cand, report, work, step=status.write)
        except Exception as e:  # a RectifyError is the library's one line; anything else is a bug, said so
            text = clean_text(e) if isinstance(e, RectifyError) else f"unexpected {type(e).__name__}: {clean_text(e)}"
            status.update(label="Registration refused", state="error", expanded=False)
            refused = f"Register: {text}"
        else:
            status.update(label="Registered", state="complete", expanded=False)
    if refused:  # beside the collapsed status, where it is seen
        st.error(refused)
        return
    old = f.get("epoch")
    same = old is not None and inputs_signature(old) == inputs_signature(cand)
    cand["review"] = fresh_review(done["result"].change.polygons, (old or {}).get("review") if same else None)
    f["epoch"] = cand
    prev = ss["rectify_epochs"].get(fid)
    if prev:
        shutil.rmtree(prev["folder"], ignore_errors=True)
    ss["rectify_epochs"][fid] = dict(done, sig=inputs_signature(cand))
    ed = ss["rectify_editor"].setdefault(("epoch", fid), {"ver": 0})
    ed["ver"] += 1
    ed.pop("base", None)
    st.rerun()  # the whole page from the new project (the sidebar's Save, drawn first, too)


def section_epochs(f: dict) -> None:
    """Epochs: a later photo of facade ``f`` on an earlier plan (module docstring)."""
    ss.setdefault("rectify_epochs", {})
    st.subheader("Epochs: compare with an earlier plan")
    st.caption(
        "A later photo on the grid of an earlier photo-plane, registered by tie points (no new control): "
        "what changed is mapped as polygons to review, keep or discard, and download."
    )
    ep = f.get("epoch")
    cand, missing = _candidate(f, ep)
    clicked = st.button("Register", type="primary", disabled=cand is None, key=f"epoch_register_{f['id']}")
    if clicked and cand is not None:
        _run(f, cand)  # a success starts the page again
    elif missing:
        st.caption(missing)
    if ep:
        _result(f, ep)


def _result(f: dict, ep: dict) -> None:
    fid = f["id"]
    done = ss["rectify_epochs"].get(fid)
    if done is None or done["sig"] != inputs_signature(ep):
        st.info(
            f"Later photo **{ep['photo']['name']}** on plan **{ep['plan']}** ({len(ep['review'])} change polygons "
            "reviewed): press Register to show it again."
        )
        return
    res = done["result"]
    r, c = res.report["registration"], res.report["change"]
    st.success(
        f"Registered to {ep['plan']}: {r['ties']['stable']} of {r['ties']['n']} ties, sigma0 "
        f"{r['sigma0_px']:.2f} plan px ({1000 * r['sigma0_m']:.2f} mm), "
        f"{100 * r['overlap']['share_of_plan']:.0f} % of the plan covered; {c['n']} change polygons "
        f"({c['changed_area_m2']:.3f} m², threshold {c['threshold']:.1f} levels)."
    )
    for note in res.report.get("notes") or ():
        st.caption(note)
    views_box = st.container()
    review = _review(f, ep, res)
    with views_box:
        _views(fid, done, res, review)
    _downloads(fid, done, res, review)


def _views(fid: str, done: dict, res, review: dict) -> None:
    """Swipe, blink or side by side, the change polygons drawn over the plan and the later raster."""
    if "previews" not in done:
        done["previews"] = previews(res, int(ss.get("preview_width", PREVIEW_PX)))
    plan, later = done["previews"]
    raster, polys = res.report["raster"], res.change.polygons
    plan_d, later_d = draw_changes(plan, polys, raster, review), draw_changes(later, polys, raster, review)
    view = st.radio("Compare", VIEWS, horizontal=True, key=f"epoch_view_{fid}")
    if view == "Swipe":
        share = st.slider(
            "Swipe: the plan left of the line, the later photo right of it", 0, 100, 50, key=f"epoch_swipe_{fid}"
        )
        st.image(swipe(plan_d, later_d, share / 100.0), caption=f"Swipe at {share} %: plan | later photo")
    elif view == "Blink":
        st.html(blink_html(plan_d, later_d))
        st.caption("Blink: the plan and the later photo in turn, every 0.8 s.")
    else:
        c1, c2 = st.columns(2)
        c1.image(plan_d, caption="Plan")
        c2.image(later_d, caption="Later photo, registered")


def _review(f: dict, ep: dict, res) -> dict:
    """The review table: the library's figures per polygon, Keep and Note (project data)."""
    fid = f["id"]
    polys = res.change.polygons
    st.markdown("**Review of the change polygons**: untick *keep* to discard one, add a note to any.")
    if not polys:
        st.caption("No change polygons: nothing to review.")
        return ep["review"]
    ed = ss["rectify_editor"].setdefault(("epoch", fid), {"ver": 0})
    ed.setdefault("base", review_rows(polys, ep["review"]))
    key = wkey(f"epoch_review_{fid}_{ed['ver']}")
    edited = st.data_editor(
        pd.DataFrame(ed["base"]).astype({"note": "string"}),
        key=key,
        on_change=_review_edited,
        args=(fid, key),
        hide_index=True,
        width="stretch",
        disabled=["id", "area_m2", "mean_difference", "mean_luminance_change", "X", "Y"],
        column_config={
            "area_m2": st.column_config.NumberColumn("area (m²)", format="%.3f"),
            "mean_difference": st.column_config.NumberColumn("mean difference", format="%.1f"),
            "mean_luminance_change": st.column_config.NumberColumn("luminance change", format="%.1f"),
            "X": st.column_config.NumberColumn("X (m)", format="%.3f"),
            "Y": st.column_config.NumberColumn("Y (m)", format="%.3f"),
            "keep": st.column_config.CheckboxColumn("keep"),
            "note": st.column_config.TextColumn("note"),
        },
    )
    ep["review"] = review_from_rows(edited.to_dict("records"), polys)
    return ep["review"]


def _review_edited(fid: str, key: str) -> None:
    """Callback of the review table: its edit goes into the project before the page is drawn
    again (the sidebar's Save, drawn first, holds it too)."""
    ep = project()["facades"][fid].get("epoch")
    ed = ss["rectify_editor"].get(("epoch", fid))
    if not ep or not ed or "base" not in ed:
        return
    rows = [dict(r) for r in ed["base"]]
    for i, change in (ss.get(key) or {}).get("edited_rows", {}).items():
        if 0 <= int(i) < len(rows):
            rows[int(i)].update(change)
    ep["review"] = review_from_rows(rows, ed["base"])


def _downloads(fid: str, done: dict, res, review: dict) -> None:
    """The registered GeoTIFF, the reviewed polygons (GeoJSON, DXF) and the registration's reports."""
    key = repr(sorted(review.items()))
    if done.get("review_key") != key:
        try:
            done["reviewed"] = write_reviewed(res, done["out"], review)
        except RectifyError as e:
            st.error(f"Reviewed changes: {clean_text(e)}")
            return
        done["review_key"] = key
    stem = res.stem
    files = {}
    for name in (f"{stem}.tif", f"{stem}.report.json", f"{stem}.report.html"):
        path = os.path.join(done["out"], name)
        if os.path.isfile(path):
            if name not in done.setdefault("files", {}):
                with open(path, "rb") as fh:
                    done["files"][name] = fh.read()
            files[name] = done["files"][name]
    files.update(done["reviewed"])
    kept = sum(1 for r in review.values() if r["keep"])
    st.markdown(f"**Epoch downloads** ({kept} of {len(res.change.polygons)} change polygons kept)")
    cols = st.columns(3)
    for i, (name, data) in enumerate(files.items()):
        ext = os.path.splitext(name)[1].lower()
        cols[i % 3].download_button(
            f"{download_label(name)} ({name})",
            data,
            file_name=name,
            mime=MIME.get(ext, "application/octet-stream"),
            key=f"dl_epoch_{fid}_{name}",
            on_click="ignore",
        )
