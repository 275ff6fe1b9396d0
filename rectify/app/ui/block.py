"""The block section of the app's page: more photos of one facade, adjusted together.

Upload more photos of the facade (the main photo is photo 1), pick one, click its view to
open a loupe and click there to mark the selected point of the points table in it; then
"Adjust the block" runs :func:`rectify.actions.block.rectify_block` (the library's block
solve: ties, adjustment, mosaic) into the session's work folder and shows each photo with its
tie points and control marks (residual vectors), the per-photo and per-pair tables, the control
and check residuals, the block's sigma map, the mosaic preview, the verdict and the downloads.
The photos and their marks are the facade's ``block`` (:mod:`rectify.app.block`), so they are
undone, autosaved and saved in the project zip like every other edit.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd
import streamlit as st

from rectify.actions.block import rectify_block
from rectify.app import block as app_block
from rectify.app import state as sup
from rectify.app.ui.marking import rgb8
from rectify.app.ui.outputs import download_buttons, raster_preview, sheet_settings, verdict_words
from rectify.app.ui.session import (
    LOUPE_PX,
    OVERVIEW_PX,
    PREVIEW_PX,
    camera_of,
    clean_text,
    folder,
    message,
    new_upload,
    project,
    settings_kwargs,
    ss,
    wkey,
)
from rectify.atomic import write_bytes_atomic
from rectify.errors import RectifyError
from rectify.formats.photo import apply_orientation, read_header, read_photo
from rectify.settings import RasterSettings, SolveSettings
from rectify.writers import staging

try:  # the click component; without it the photos are only shown
    from streamlit_image_coordinates import streamlit_image_coordinates as image_clicks
except ImportError:  # pragma: no cover
    image_clicks = None

VIEW_PX = OVERVIEW_PX  # CSS width of a block photo's view while marking: beside the loupe at 1366 x 768
ZOOM = 10
TIE, CONTROL, CHECK, REJECTED = (22, 163, 74), (29, 78, 216), (194, 65, 12), (220, 38, 38)


def _key(f: dict) -> str:
    return f"{f['id']}#block"


# ---------------------------------------------------------------------------- photos of the block
def block_photo_data(f: dict, k: int, pdata: dict) -> dict:
    """Photo k of the block decoded (k = 0: the main photo's ``pdata``), cached per photo:
    {path, photo, display, overview, size (display w, h)}."""
    if k == 0:
        return pdata
    e = f["block"][k - 1]
    key = ("block", f["id"], e["name"], len(e["bytes"]))
    cache = ss["rectify_cache"].get(key)
    if cache is None:
        path = os.path.join(folder(f["id"], "block", f"photo{k}"), sup.safe_file_name(e["name"], "photo.jpg"))
        write_bytes_atomic(path, e["bytes"])
        photo = read_photo(path)
        display = apply_orientation(photo.image, photo.exif_orientation)
        cache = {
            "path": path,
            "photo": photo,
            "display": display,
            "overview": sup.overview_image(display),
            "size": (display.shape[1], display.shape[0]),
        }
        ss["rectify_cache"][key] = cache
    return cache


def take_block_photos(f: dict, uploads) -> None:
    """New uploads join the block; a photo that cannot be read or is there already is refused by
    name. After a new upload the page is drawn again: the sidebar's Save (drawn first) then holds
    the photo, and the message of a refusal is shown at the top."""
    joined = False
    for up in uploads or ():
        if not new_upload(f"block_{f['id']}_{up.name}", up):
            continue
        data, joined = up.getvalue(), True
        try:
            path = os.path.join(folder(f["id"], "block", "upload"), sup.safe_file_name(up.name, "photo.jpg"))
            write_bytes_atomic(path, data)
            header = read_header(path) if data else (0, 0, 1)
            os.remove(path)
            app_block.add_photo(f, up.name, data, header)
        except RectifyError as e:
            message("error", f"Block: {clean_text(e)}; the block is unchanged.")
        except Exception as e:  # a decoder's error on a file that is not a photo
            message("error", f"Block: photo {up.name}: cannot read it ({type(e).__name__}); the block is unchanged.")
    if joined:
        st.rerun()


# ---------------------------------------------------------------------------- drawing
def draw_view(img: np.ndarray, to_img, marks, view=None, scale: float = 1.0, photo_w: float = 1.0) -> np.ndarray:
    """An RGB copy of ``img`` with the marks [{id, uv, role}] and, after an adjustment, the
    photo's ``view`` (:func:`rectify.app.block.solution_views`): tie points, rejected ties and
    control residual vectors, the longest drawn 6 % of the photo's width ``photo_w`` (px) long.

    to_img : callable (N, 2) photo px as displayed -> (N, 2) pixels of ``img``."""
    out = np.ascontiguousarray(img.copy())
    r = max(3, int(round(5 * scale)))
    if view:
        for uv in to_img(np.array(view["ties"], float).reshape(-1, 2)):
            cv2.circle(out, _int(uv), max(2, r // 2), TIE, -1, cv2.LINE_AA)
        for uv in to_img(np.array(view["rejected"], float).reshape(-1, 2)):
            cv2.drawMarker(out, _int(uv), REJECTED, cv2.MARKER_TILTED_CROSS, 2 * r, 1)
        longest = max((float(np.hypot(*c["res"])) for c in view["control"]), default=0.0)
        gain = 0.06 * photo_w / longest if longest > 0 else 0.0
        for c in view["control"]:
            a, b = to_img(np.array([c["uv"], np.add(c["uv"], gain * np.array(c["res"]))], float))
            cv2.arrowedLine(out, _int(a), _int(b), REJECTED, 2, cv2.LINE_AA, 0, 0.25)
    for m in marks:
        p = _int(to_img(np.array([m["uv"]], float))[0])
        colour = CHECK if m["role"] == "check" else CONTROL
        cv2.circle(out, p, 2 * r, colour, 2, cv2.LINE_AA)
        cv2.putText(
            out, m["id"], (p[0] + 2 * r + 2, p[1] - 2 * r), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA
        )
    return out


def _int(p) -> tuple[int, int]:
    return int(round(float(p[0]))), int(round(float(p[1])))


def marks_of(f: dict, k: int) -> list[dict]:
    """The marks of photo k (display px) with their roles, to draw."""
    return [{"id": r["id"], "uv": [r["x_px"], r["y_px"]], "role": r["role"]} for r in app_block.photo_rows(f, k)]


# ---------------------------------------------------------------------------- marking
def mark_photo(f: dict, k: int, data: dict, pid: str | None) -> None:
    """The view of photo k (a click opens the loupe there) and the loupe (a click marks ``pid``)."""
    W, H = data["size"]
    ov = data["overview"]
    to_ov = lambda uv: sup.photo_to_display(uv, (ov.shape[1], ov.shape[0]), (W, H))  # noqa: E731
    name = app_block.photo_names(f)[k]
    loupes = ss.setdefault("rectify_block_loupe", {})
    loupe = loupes.get((f["id"], name))
    shown = draw_view(ov, to_ov, marks_of(f, k), scale=ov.shape[1] / VIEW_PX, photo_w=W)
    shown = cv2.resize(shown, (VIEW_PX, round(shown.shape[0] * VIEW_PX / shown.shape[1])), interpolation=cv2.INTER_AREA)
    left, right = st.columns([VIEW_PX + 10, LOUPE_PX + 40])
    with left:
        st.caption(f"Block photo {k + 1}: **{name}** ({W} × {H} px). Click it to open the loupe there.")
        if image_clicks is None:
            st.image(shown)
            return
        key = f"block_view_{f['id']}_{k}_{name}"
        click = sup.take_click(ss["rectify_clicks"], key, image_clicks(shown, key=key, image_format="JPEG"))
        if click:
            centre = sup.display_to_photo(click[:2], click[2:], (W, H))[0]
            lp = sup.loupe_window(centre, (W, H), n=LOUPE_PX // ZOOM, k=ZOOM)
            loupes[(f["id"], name)] = lp
            st.rerun()
    with right:
        if loupe is None:
            st.info("Click the photo to open the loupe; a click in the loupe marks the selected point.")
            return
        big = sup.enlarge(rgb8(sup.loupe_crop(data["display"], loupe)), loupe.k, grid=True)
        to_lp = lambda uv: sup.photo_to_loupe(uv, (loupe.size, loupe.size), loupe)  # noqa: E731
        big = draw_view(big, to_lp, marks_of(f, k), scale=1.5, photo_w=W)
        key = f"block_loupe_{f['id']}_{k}_{loupe.x0}_{loupe.y0}"
        value = image_clicks(big, width=loupe.size, key=key, image_format="PNG", png_compression_level=1)
        st.caption(f"Block loupe: {loupe.n} × {loupe.n} photo px from ({loupe.x0}, {loupe.y0}), enlarged {loupe.k}×")
        click = sup.take_click(ss["rectify_clicks"], key, value)
        if click and pid:
            uv = sup.loupe_to_photo(click[:2], click[2:], loupe)[0]
            try:
                app_block.set_mark(f, name, pid, uv)
            except RectifyError as e:
                message("error", f"Block: {clean_text(e)}")
            else:
                ss["rectify_block_next"] = _next_id(f, k, pid)
            st.rerun()


def _next_id(f: dict, k: int, pid: str) -> str:
    """The point to mark after ``pid`` in photo k: the next id of the table not marked there."""
    ids = app_block.markable_ids(f)
    done = {m["id"] for m in f["block"][k - 1]["marks"]}
    after = ids[ids.index(pid) + 1 :] + ids[: ids.index(pid)] if pid in ids else ids
    return next((i for i in after if i not in done), pid)


def marks_box(f: dict, k: int) -> None:
    """The marks of photo k and the buttons that remove one, or the photo."""
    e = f["block"][k - 1]
    if e["marks"]:
        st.caption(f"Marked in {e['name']}: {', '.join(m['id'] for m in e['marks'])}")
        st.dataframe(
            pd.DataFrame([{"id": m["id"], "x_px": round(m["u"], 2), "y_px": round(m["v"], 2)} for m in e["marks"]]),
            hide_index=True,
        )
        c1, c2 = st.columns([2, 1])
        gone = c1.selectbox("Mark to remove", [m["id"] for m in e["marks"]], key=f"block_rm_pick_{f['id']}_{k}")
        if c2.button("Remove mark", key=f"block_rm_mark_{f['id']}_{k}"):
            app_block.remove_mark(f, e["name"], gone)
            st.rerun()
    else:
        st.caption(f"No point marked in {e['name']} yet: its ties to the other photos still join it to the block.")
    if st.button(f"Remove photo {e['name']} from the block", key=f"block_rm_photo_{f['id']}_{k}"):
        app_block.remove_photo(f, e["name"])
        ss["rectify_results"].pop(_key(f), None)
        st.rerun()


# ---------------------------------------------------------------------------- the section
def section_block(f: dict, pdata: dict | None) -> None:
    """The block section of facade ``f`` (``pdata``: its main photo decoded, or None)."""
    st.subheader("Block · several photos of this facade")
    st.caption(
        "More overlapping photos of this facade, adjusted together with photo 1 (the main photo): tie points join "
        "them, so a photo needs few control points of its own, or none."
    )
    ups = st.file_uploader(
        "More photos of this facade (overlapping; the main photo is photo 1)",
        type=["jpg", "jpeg", "png", "tif", "tiff"],
        accept_multiple_files=True,
        key=wkey(f"block_up_{f['id']}"),
    )
    take_block_photos(f, ups)
    problem = app_block.block_problem(f)
    if problem or pdata is None:
        st.info(problem or "Upload the facade's main photo first (section 1).")
        return
    names = app_block.photo_names(f)
    c1, c2 = st.columns(2)
    pick = c1.selectbox("Photo to mark", names[1:], key=f"block_pick_{f['id']}")
    k = names.index(pick)
    ids = app_block.markable_ids(f)
    pid_key = f"block_pid_{f['id']}"
    if ss.get("rectify_block_next") in ids:
        ss[pid_key] = ss.pop("rectify_block_next")
    pid = c2.selectbox("Point to mark (from the points table)", ids, key=pid_key) if ids else None
    if not ids:
        c2.info("Add the points with their X, Y to the points table (section 3) to mark them here.")
    try:
        data = block_photo_data(f, k, pdata)
    except RectifyError as e:
        st.error(f"Block: photo {pick}: {clean_text(e)}")
        return
    mark_photo(f, k, data, pid)
    marks_box(f, k)
    adjust_box(f, pdata)


def adjust_box(f: dict, pdata: dict) -> None:
    """The "Adjust the block" button and what the last adjustment gave."""
    if st.button("Adjust the block", type="primary", key=f"block_adjust_{f['id']}"):
        bar = st.progress(0.0, text="Adjusting the block (tie points, adjustment, mosaic) …")
        t0 = time.perf_counter()
        try:
            res = run_block(f, pdata, lambda done, total: bar.progress(min(done / max(total, 1), 1.0)))
            res["seconds"] = time.perf_counter() - t0
        except RectifyError as e:
            res = {"error": clean_text(e)}
        except Exception as e:  # a bug, but the facade's work must survive it
            res = {"error": f"unexpected {type(e).__name__}: {clean_text(e)}"}
        bar.empty()
        ss["rectify_results"][_key(f)] = res
    res = ss["rectify_results"].get(_key(f))
    if res:
        show_block(f, pdata, res)


def run_block(f: dict, pdata: dict, progress) -> dict:
    """Adjust the facade's block with the library, its products staged into the session's work
    folder; return {"report", "files", "views", "preview", "picture"}."""
    names = app_block.photo_names(f)
    decoded = [block_photo_data(f, k, pdata) for k in range(len(names))]
    inputs = app_block.block_inputs(f, [(d["path"], d["photo"]) for d in decoded], camera_of(f))
    kw = settings_kwargs(f)
    gsd = kw.pop("gsd_m")
    fmts: Any = project()["settings"].get("formats") or ("tif", "jpg")  # names, checked by RasterSettings
    raster = RasterSettings(
        gsd_m=gsd,
        extent=tuple(f["extent"]) if f.get("extent") else None,
        formats=tuple(fmts),
        sheet=sheet_settings(),
    )
    out, stem = folder(f["id"], "block_out"), f"{f['id']}_block"
    held: dict = {}
    with staging.staged_outputs(out, stem) as stage:
        report = rectify_block(
            inputs,
            stage,
            raster,
            SolveSettings.from_values(**kw),
            stem=stem,
            progress=progress,
            solved=lambda sol: held.update(sol=sol),
        )
    orientations = [f.get("orientation", 1)] + [e["orientation"] for e in f["block"]]
    sizes = [tuple(f["raw_size"])] + [tuple(e["raw_size"]) for e in f["block"]]
    views = app_block.solution_views(held["sol"], orientations, sizes)
    files = {n: Path(out, n).read_bytes() for n in report["raster"]["files"] if Path(out, n).is_file()}
    shown = [n for n in (f"{stem}.jpg", f"{stem}.png", f"{stem}.tif") if n in files]
    preview = raster_preview(os.path.join(out, shown[0])) if shown else None
    picture = files.get((report["block"].get("picture") or {}).get("file") or "")
    return {
        "report": report,
        "files": files,
        "views": views,
        "preview": preview,
        "picture": picture,
        "names": names,
        "sig": block_sig(f),
    }


def block_sig(f: dict) -> str:
    """What an adjustment of the block of ``f`` depends on, comparable across reruns."""
    return repr([app_block.photo_rows(f, k) for k in range(len(app_block.photo_names(f)))])


def tie_caption(name: str, view: dict) -> str:
    """What a photo's drawing shows, with its tie residuals (median and largest, px)."""
    res = np.asarray(view["tie_res_px"], float)
    spread = f", residuals median {np.median(res):.2f} px, largest {res.max():.2f} px" if len(res) else ""
    return (
        f"{name}: {len(view['ties'])} tie points (green){spread}; {len(view['rejected'])} rejected (red ×); "
        "control marks with their residual vectors (red, enlarged)."
    )


def show_block(f: dict, pdata: dict, res: dict) -> None:
    """The last adjustment: its refusal, or the verdict, the tables, each photo with its ties,
    the block picture (sigma map), the mosaic preview and the downloads."""
    if "error" in res:
        st.error(f"Block: {res['error']}")
        st.caption("Nothing was written and the photos, marks and points are as they were.")
        return
    r, t, b = res["report"], res["report"]["tie_points"], res["report"]["block"]
    s0 = "–" if b["sigma0"] is None else f"{b['sigma0']:.2f}"
    rms = "–" if t["rms_px"] is None else f"{t['rms_px']:.2f} px"
    st.success(
        f"Block adjusted in {res.get('seconds', 0):.1f} s: {b['n_photos']} photos, {t['count']} tie points "
        f"({t['observations']} observations, RMS {rms}), σ0 {s0}, redundancy {b['redundancy']}; "
        f"verdict {verdict_words(f, r)}."
    )
    if res.get("sig") != block_sig(f):
        st.warning("The photos or points changed since this adjustment: adjust the block again.")
    for w in r.get("warnings") or ():
        st.caption(w)
    c1, c2 = st.columns(2)
    c1.markdown("**Per photo**")
    c1.dataframe(pd.DataFrame(app_block.photo_table(r)), hide_index=True)
    c2.markdown("**Tie points per pair**")
    c2.dataframe(pd.DataFrame(app_block.pair_table(r)), hide_index=True)
    st.markdown("**Control and check residuals**")
    st.dataframe(pd.DataFrame(app_block.residual_table(r)), hide_index=True)
    tabs = st.tabs(res["names"])
    for k, (tab, view) in enumerate(zip(tabs, res["views"])):
        with tab:
            data = block_photo_data(f, k, pdata) if k <= len(f.get("block") or ()) else None
            if data is None:
                continue
            W, H = data["size"]
            ov = data["overview"]
            to_ov = lambda uv, ov=ov, W=W, H=H: sup.photo_to_display(uv, (ov.shape[1], ov.shape[0]), (W, H))  # noqa: E731
            drawn = draw_view(ov, to_ov, marks_of(f, k), view, scale=ov.shape[1] / PREVIEW_PX, photo_w=W)
            st.image(drawn, width=PREVIEW_PX)
            st.caption(tie_caption(res["names"][k], view))
    c1, c2 = st.columns(2)
    if res.get("picture"):
        c1.image(res["picture"], caption="The block: footprints, ties, control, check points and the σ map")
    if res.get("preview") is not None:
        c2.image(res["preview"], caption="Mosaic preview")
    st.markdown("**Downloads**")
    download_buttons(res["files"], f["id"], "block")
