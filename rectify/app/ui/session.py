"""The app's session: the project kept in ``st.session_state`` and what derives from it.

``rectify_project`` holds the project (facades with photo bytes, camera choice, points
rows in the DISPLAY frame, elements, loupe; see :mod:`rectify.app.state`); everything
else under ``rectify_*`` is derived from it and rebuilt when missing: the decoded photo
and camera (``rectify_cache``), the handled clicks and uploads (``rectify_clicks``), the
results (``rectify_results``, ``rectify_batch``), the table editors (``rectify_editor``),
the work folder (``rectify_workdir``), the messages for the next run (``rectify_msgs``)
and a pending facade switch (``rectify_switch_to``).

Also the helpers every section of the page uses: errors shown as messages, new uploads.
Streamlit only: the maths and the file formats are the library's.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import tempfile

import streamlit as st

from rectify.app import identity
from rectify.app import state as sup
from rectify.app.autosave import AutosaveStore, has_content
from rectify.app.history import History, snapshot, still_valid
from rectify.app.project_zip import project_zip_bytes
from rectify.app.workspace import Workspace, sweep_orphans
from rectify.atomic import write_bytes_atomic
from rectify.errors import RectifyError
from rectify.formats.photo import apply_orientation, read_photo

ss = st.session_state
_SWEPT: list = []  # once per server process: the work folders a stopped server left behind
ROLES = ("control", "check", "off")
LOUPE_PX = 400  # CSS px of the loupe; n x k ~ this
OVERVIEW_PX = 560  # default CSS width of the overview
PREVIEW_PX = 860  # default CSS width of the rectified preview: whole in the main column at 1366 x 768
ZOOMS = (4, 6, 8, 10, 12, 16, 20)


def init_state() -> None:
    if "rectify_project" not in ss:
        ss["rectify_project"] = sup.new_project()
    if not ss["rectify_project"]["facades"]:
        ss["rectify_project"]["facades"]["facade1"] = sup.new_facade("facade1")
        ss["rectify_project"]["current"] = "facade1"
    for key in ("rectify_cache", "rectify_clicks", "rectify_results", "rectify_editor"):
        ss.setdefault(key, {})
    if "rectify_workspace" not in ss:  # removed with the session (rectify.app.workspace)
        if not _SWEPT:
            _SWEPT.append(sweep_orphans())
        ss["rectify_workspace"] = Workspace()
        ss["rectify_workdir"] = ss["rectify_workspace"].path
    ss.setdefault("rectify_msgs", [])
    ss.setdefault("rectify_gen", 0)
    if "rectify_history" not in ss:
        ss["rectify_history"] = History()
        ss["rectify_history"].reset(ss["rectify_project"])


# ---------------------------------------------------------------------------- the project is the truth
def wkey(name: str) -> str:
    """The key of a widget that shows a value of the project: it changes with the load
    generation, so that after a load, an undo or a restore the widget is new and shows the
    project's value (the browser's leftover value of the old widget is never sent back)."""
    return f"{name}~{ss.get('rectify_gen', 0)}"


def replaced() -> None:
    """The project was replaced from outside its widgets (load, undo, redo, restore): every
    widget and table editor restarts from it; a facade's rectified result stays only while the
    facade has the inputs it was made from."""
    ss["rectify_gen"] = ss.get("rectify_gen", 0) + 1
    ss["rectify_editor"] = {}
    ss["rectify_results"] = still_valid(ss.get("rectify_results") or {}, project())
    ss.pop("rectify_form", None)


def undo() -> None:
    """Button callback: one step back in the edits of points and settings."""
    if ss["rectify_history"].undo(project()):
        replaced()
        message("info", "Undone.")


def redo() -> None:
    """Button callback: the step undone last, again."""
    if ss["rectify_history"].redo(project()):
        replaced()
        message("info", "Redone.")


def save_box() -> dict:
    """{"project": the project as the last run left it}, kept current by :func:`record_edits`.
    The downloads made at their click (the sidebar's Save, the points' exports) read it: a
    fragment's run (sections 2-4) never redraws them, so bytes made when they were drawn
    would be stale."""
    return ss.setdefault("rectify_save_box", {"project": project()})


def record_edits() -> None:
    """End of a run: the project's edits go into the undo history, and the project as the
    screen shows it -- after an undo or a redo too -- into the autosave when it differs from
    what was saved last (:mod:`rectify.app.autosave`; nothing is written before there is
    something to lose)."""
    p = project()
    save_box()["project"] = p
    ss["rectify_history"].record(p)
    snap = snapshot(p)
    if snap == ss.get("rectify_saved_snap") or (ss.get("rectify_saved_snap") is None and not has_content(p)):
        return
    with shown_errors("Autosave"):
        saved = autosaves().write(p, project_zip_bytes, ss.get("rectify_autosave_sig"))
        ss["rectify_autosave_sig"], ss["rectify_saved_snap"] = saved.signature, snapshot(p)
        if saved.forked:
            message("info", "Newer work of this project is autosaved already: this tab's work is saved as a copy.")


def saved_as(signature, project_now: dict) -> None:
    """The project was just restored from (or is) the autosave with ``signature``: later
    autosaves continue that file instead of forking a copy."""
    ss["rectify_autosave_sig"], ss["rectify_saved_snap"] = signature, snapshot(project_now)


def owner() -> str:
    """This browser's identity (:mod:`rectify.app.identity`): from its cookie, else a new one,
    which :func:`keep_owner_cookie` stores in the browser at the end of the run."""
    token = ss.get("rectify_owner")
    if not identity.valid_token(token):
        token = st.context.cookies.get(identity.COOKIE)
        if not identity.valid_token(token):
            token = identity.new_token()
        ss["rectify_owner"] = token
    return str(token)


def keep_owner_cookie() -> None:
    """Store (renew) this browser's identity in its cookie, once per session."""
    if not ss.get("rectify_cookie_set"):
        st.html(identity.cookie_script(owner()), unsafe_allow_javascript=True)
        ss["rectify_cookie_set"] = True


def autosaves() -> AutosaveStore:
    """This browser's autosaves."""
    return AutosaveStore(owner())


def access_granted() -> bool:
    """The password gate of a served app ($RECTIFY_APP_PASSWORD): True when there is none or
    it was given in this session; otherwise the page asks for it."""
    expected = identity.password_required()
    if expected is None or ss.get("rectify_access"):
        return True
    st.title("rectify")
    typed = st.text_input("Password of this rectify server", type="password", key="rectify_password")
    if typed and identity.password_ok(typed, expected):
        ss["rectify_access"] = True
        ss.pop("rectify_password", None)
        st.rerun()
    if typed:
        st.error("That is not the password of this server.")
    return False


def project() -> dict:
    return ss["rectify_project"]


def facade() -> dict:
    p = project()
    if p["current"] not in p["facades"]:
        p["current"] = next(iter(p["facades"]))
    return p["facades"][p["current"]]


def folder(fid: str, *parts: str) -> str:
    path = os.path.join(ss["rectify_workdir"], fid, *parts)
    os.makedirs(path, exist_ok=True)
    return path


def set_rows(f: dict, rows: list[dict]) -> None:
    """Replace the points of ``f`` from outside the table: the editor restarts from them."""
    f["rows"] = rows
    ed = ss["rectify_editor"].setdefault(f["id"], {"ver": 0})
    ed["ver"] += 1
    ed["base"] = [dict(r) for r in rows]


def message(kind: str, text: str) -> None:
    """A message for the next run (callbacks run before the page is drawn)."""
    if (kind, clean_text(text)) not in ss["rectify_msgs"]:
        ss["rectify_msgs"].append((kind, clean_text(text)))


def clean_text(text) -> str:
    """A message without the server's work folder (its temporary paths mean nothing to the user)."""
    text = str(text)
    work = ss.get("rectify_workdir")
    if work:
        text = re.sub(re.escape(work) + r"[/\\]?(?:[^\s'\"/\\]+[/\\])*", "", text)
    return re.sub(re.escape(tempfile.gettempdir()) + r"[/\\](?:[^\s'\"/\\]+[/\\])*", "", text)


@contextlib.contextmanager
def shown_errors(what: str):
    """Library errors as a readable message in the page, never a traceback."""
    try:
        yield
    except RectifyError as e:
        st.error(f"{what}: {clean_text(e)}")
    except Exception as e:  # a bug, but the half-done facade must survive it
        st.error(f"{what}: unexpected {type(e).__name__}: {clean_text(e)}")


def settings_kwargs(f: dict) -> dict:
    s = project()["settings"]
    return {
        "scale": s.get("scale") or None,
        "graphical_error_mm": float(s.get("graphical_error_mm") or 0.2),
        "tolerance": s.get("tolerance") or "egr",
        "spec": s.get("spec") or "egr",
        "gsd_m": f.get("gsd_m") or s.get("gsd_m") or None,
    }


# ---------------------------------------------------------------------------- derived: photo, camera, uploads
def photo_data(f: dict) -> dict | None:
    """Decoded photo, its display-frame image and overview (cached per photo)."""
    if not f.get("photo_bytes"):
        return None
    f.setdefault("photo_token", secrets.token_hex(8))
    cache = ss["rectify_cache"].get(f["id"])
    if cache and cache["token"] == f["photo_token"]:
        return cache

    path = os.path.join(folder(f["id"], "photo", f["photo_token"]), sup.safe_file_name(f["photo_name"] or "photo.jpg"))
    write_bytes_atomic(path, f["photo_bytes"])
    photo = read_photo(path)
    display = apply_orientation(photo.image, photo.exif_orientation)
    f["orientation"], f["raw_size"] = int(photo.exif_orientation), [photo.width, photo.height]
    cache = {
        "token": f["photo_token"],
        "photo": photo,
        "path": path,
        "display": display,
        "overview": sup.overview_image(display),
        "size": (display.shape[1], display.shape[0]),
    }
    ss["rectify_cache"][f["id"]] = cache
    return cache


def camera_of(f: dict):
    """The facade's BrownCamera or None (none chosen, or the calibration not uploaded yet)."""
    cam = f["camera"]
    if cam.get("kind") == "file" and not cam.get("file_bytes"):
        return None
    key = (
        cam.get("kind"),
        cam.get("preset"),
        cam.get("file_name"),
        len(cam.get("file_bytes") or b""),
        tuple(f.get("raw_size") or ()),
    )
    cached = ss["rectify_cache"].get(("camera", f["id"]))
    if cached and cached[0] == key:
        return cached[1]
    value = sup.camera_from_choice(cam, f.get("raw_size"), folder(f["id"], "camera"))
    ss["rectify_cache"][("camera", f["id"])] = (key, value)
    return value


def new_upload(key: str, upload) -> bool:
    """True once per newly uploaded file of ``key`` (an uploader keeps returning its file)."""
    if upload is None:
        return False
    ident = getattr(upload, "file_id", None) or (upload.name, upload.size)
    if ss["rectify_clicks"].get(("upload", key)) == ident:
        return False
    ss["rectify_clicks"][("upload", key)] = ident
    return True
