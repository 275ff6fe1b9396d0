"""The app's autosaves and browser identities (rectify.app.autosave, rectify.app.identity)."""

from __future__ import annotations

import copy
import os
import time
import zipfile

import pytest

from rectify.app import identity
from rectify.app import state as sup
from rectify.app.autosave import AutosaveStore, describe, has_content
from rectify.app.project_zip import STATE_FILE, project_zip_bytes


def _project(name="h", photo="front.jpg", points=1):
    p = sup.new_project(name)
    f = sup.new_facade("f1")
    f["rows"] = [
        {"id": f"A{k}", "X": 1.0 + k, "Y": 1.0, "role": "control", "x_px": 1.0, "y_px": 1.0 + k} for k in range(points)
    ]
    f["photo_name"] = photo
    p["facades"]["f1"], p["current"] = f, "f1"
    return p


@pytest.fixture
def data(tmp_path, monkeypatch):
    monkeypatch.setenv("RECTIFY_APP_DATA", str(tmp_path))
    return tmp_path


def test_tokens_are_random_valid_and_hashed_into_the_folder_name():
    a, b = identity.new_token(), identity.new_token()
    assert a != b and identity.valid_token(a) and len(a) >= 22
    for bad in (None, "", "short", "../../etc/passwd" * 3, "a" * 65, 12345):
        assert not identity.valid_token(bad)
    folder = identity.owner_folder(a)
    assert len(folder) == 32 and a not in folder and folder == identity.owner_folder(a)
    with pytest.raises(ValueError):
        identity.owner_folder("../x")
    script = identity.cookie_script(a)
    assert f"{identity.COOKIE}={a}" in script and "SameSite=Strict" in script and "</script>" in script


def test_password_is_compared_exactly(monkeypatch):
    monkeypatch.delenv("RECTIFY_APP_PASSWORD", raising=False)
    assert identity.password_required() is None
    monkeypatch.setenv("RECTIFY_APP_PASSWORD", "façade-1:50")
    assert identity.password_required() == "façade-1:50"
    assert identity.password_ok("façade-1:50", "façade-1:50")
    assert not identity.password_ok("façade-1:5", "façade-1:50") and not identity.password_ok(None, "x")


def test_each_owner_sees_only_its_own_autosaves(data):
    alice, bob = AutosaveStore(identity.new_token()), AutosaveStore(identity.new_token())
    pa, pb = _project("alice's"), _project("bob's")
    alice.write(pa, project_zip_bytes, None)
    bob.write(pb, project_zip_bytes, None)
    assert [s["name"] for s in alice.list()] == ["alice's"]
    assert [s["name"] for s in bob.list()] == ["bob's"]
    assert alice.folder != bob.folder and alice.folder.parent == data / "autosave"


def test_all_autosaves_are_listed_with_photo_points_and_time(data):
    store = AutosaveStore(identity.new_token())
    for k in range(8):
        store.write(_project(f"p{k}", photo=f"photo{k}.jpg", points=k + 1), project_zip_bytes, None)
    saves = store.list()
    assert len(saves) == 8  # all of them, not the newest five
    s = next(s for s in saves if s["name"] == "p3")
    assert s["photos"] == ["photo3.jpg"] and s["points"] == 4 and s["facades"] == 1
    text = describe(s)
    assert (
        "p3" in text and "photo3.jpg" in text and "4 points" in text and time.strftime("%d %b", s["modified"]) in text
    )


def test_a_uid_is_never_a_path_and_junk_is_skipped(data):
    store = AutosaveStore(identity.new_token())
    p = _project()
    p["uid"] = "../../etc/passwd"
    saved = store.write(p, project_zip_bytes, None)
    assert saved.path.parent == store.folder and saved.path.name == "etcpasswd.zip"
    (store.folder / "junk.zip").write_bytes(b"not a zip")
    with zipfile.ZipFile(store.folder / "hostile.zip", "w") as z:
        z.writestr(STATE_FILE, b'{"name": "x", "facades": 5}')
    assert [(a["uid"], a["name"]) for a in store.list()] == [("etcpasswd", "h")]
    assert store.list(exclude_uid="etcpasswd") == []


def test_older_work_never_overwrites_newer_work(data):
    """Tab 1 saves, tab 2 loads an older copy of the same project (same uid) and edits it: tab
    2's work gets a uid of its own and tab 1's newer autosave stays as it was."""
    store = AutosaveStore(identity.new_token())
    tab1 = _project(points=2)
    first = store.write(tab1, project_zip_bytes, None)
    older_copy = copy.deepcopy(tab1)  # same uid, as from a zip saved before the next edit
    tab1["facades"]["f1"]["rows"].append({"id": "NEW", "X": 9.0, "Y": 9.0, "role": "control", "x_px": 5.0, "y_px": 5.0})
    os.utime(first.path, ns=(first.signature[0] - 10**9, first.signature[0] - 10**9))
    newer = store.write(tab1, project_zip_bytes, store.signature(tab1["uid"]))  # tab 1 goes on: same file
    assert not newer.forked and newer.path == first.path
    older_copy["settings"] = {**older_copy["settings"], "scale": "1:20"}
    fork = store.write(older_copy, project_zip_bytes, None)  # tab 2 has not saved this project yet
    assert fork.forked and fork.path != newer.path and older_copy["uid"] != tab1["uid"]
    names = {s["uid"]: s["points"] for s in store.list()}
    assert names == {tab1["uid"]: 3, older_copy["uid"]: 2}


def test_nothing_is_saved_for_an_empty_project():
    assert not has_content(sup.new_project()) and has_content(_project())
