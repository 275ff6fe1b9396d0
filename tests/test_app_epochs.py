"""The app's epochs, without Streamlit (rectify.app.epochs, rectify.app.epoch_state): a plan
archive unpacked with the project archive's guards and removed once read, the registration of
a later photo (ties from the truth, tests/register_scene.py) written without the server's
folders in its report, the review of the change polygons written through the library's
writers (a discarded polygon absent, a note present), the comparison pictures, and the
epoch's round trip through the project archive."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import ezdxf
import numpy as np
import pytest
import register_scene as rs

from rectify.actions.register import CHANGE_LAYER, change_elements
from rectify.app import epoch_state as es
from rectify.app import epochs as ae
from rectify.app import project_zip as pz
from rectify.app import state as sup
from rectify.errors import InputFileError
from rectify.formats.geojson import read_geojson
from rectify.register.fit import RegistrationError

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("epochs")
    plan = rs.make_plan(str(d / "plan"))
    photo, cam, s2 = rs.make_later(str(d))
    return {"dir": d, "plan": plan, "photo": photo, "camera": cam, "shot": s2}


def _epoch(scene, **kw) -> dict:
    photo = {"name": "later.png", "bytes": Path(scene["photo"]).read_bytes()}
    camera = {"kind": "file", "file_name": "later_cam.json", "file_bytes": Path(scene["camera"]).read_bytes()}
    return es.new_epoch("plan", photo, camera, **kw)


def _plan_zip(scene, extra: dict | None = None) -> bytes:
    folder = os.path.dirname(scene["plan"])
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.write(scene["plan"], "plan/plan_photo.report.json")
        z.write(os.path.join(folder, "plan_photo.tif"), "plan/plan_photo.tif")
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return buf.getvalue()


@pytest.fixture(scope="module")
def registered(scene, tmp_path_factory):
    work = str(tmp_path_factory.mktemp("work"))
    done = ae.register_epoch(_epoch(scene), scene["plan"], work, ties=rs.truth_ties(scene["shot"]))
    return dict(done, work=work)


# ---------------------------------------------------------------------------- the plan archive
def test_a_plan_archive_is_unpacked_inside_and_removed_once_read(scene, tmp_path):
    parent = tmp_path / "work"
    with ae.unpacked_plan(_plan_zip(scene), "plan.zip", str(parent)) as report:
        assert report.endswith("plan_photo.report.json") and os.path.isfile(report)
        assert Path(report).resolve().is_relative_to(parent.resolve())
        assert os.path.isfile(os.path.join(os.path.dirname(report), "plan_photo.tif"))
    assert list(parent.iterdir()) == []  # removed when the block ends


@pytest.mark.parametrize(
    "data, match",
    [
        (b"", "plan archive p.zip: the file is empty"),
        (b"not a zip at all", "plan archive p.zip: not a zip file"),
    ],
)
def test_an_empty_or_foreign_file_is_refused(tmp_path, data, match):
    with pytest.raises(InputFileError, match=match), ae.unpacked_plan(data, "p.zip", str(tmp_path)):
        pass
    assert list(tmp_path.iterdir()) == []


def test_archives_the_guards_refuse(scene, tmp_path):
    with pytest.raises(InputFileError, match=r"plan archive p\.zip: member '\.\./evil' points outside"):
        with ae.unpacked_plan(_plan_zip(scene, {"../evil": "x"}), "p.zip", str(tmp_path)):
            pass
    with pytest.raises(InputFileError, match=r"plan archive p\.zip: it unpacks to .* MB, more than"):
        with ae.unpacked_plan(_plan_zip(scene), "p.zip", str(tmp_path), max_bytes=1000):
            pass
    two = _plan_zip(scene, {"other.report.json": "{}"})
    with pytest.raises(InputFileError, match=r"plan archive p\.zip: 2 reports \(other\.report\.json, plan/"):
        with ae.unpacked_plan(two, "p.zip", str(tmp_path)):
            pass
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("readme.txt", "no report")
    with pytest.raises(InputFileError, match=r"plan archive p\.zip: no <stem>\.report\.json inside"):
        with ae.unpacked_plan(buf.getvalue(), "p.zip", str(tmp_path)):
            pass
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- the registration
def test_the_registration_is_written_without_the_servers_folders(registered):
    res, out, work = registered["result"], registered["out"], registered["work"]
    assert Path(out).resolve().is_relative_to(Path(work).resolve())
    names = set(registered["names"])
    assert {"later.tif", "later.report.json", "later.report.html", "later_plan.jpg", "later.jpg"} <= names
    assert not os.path.exists(os.path.join(registered["folder"], "in"))  # the inputs written for the library
    text = Path(out, "later.report.json").read_text()
    plan_dir = os.path.dirname(os.path.abspath(res.plan.path))
    assert work not in text and plan_dir not in text
    reg = json.loads(text)["registration"]
    assert reg["plan"] == "plan_photo.report.json" and reg["plan_raster"] == "plan_photo.tif"
    assert work not in Path(out, "later.report.html").read_text()
    assert len(res.change.polygons) >= 3


def test_a_refusal_leaves_nothing_behind(scene, tmp_path):
    def no_ties(image, camera, plan, mask=None):
        return rs.truth_ties(scene["shot"], n=(2, 2), outliers=0)(image, camera, plan, mask)

    with pytest.raises(RegistrationError):
        ae.register_epoch(_epoch(scene), scene["plan"], str(tmp_path), ties=no_ties)
    assert list(tmp_path.iterdir()) == []


def test_the_signature_follows_the_inputs_not_the_review(scene):
    a = _epoch(scene)
    b = _epoch(scene)
    b["review"] = {"C1": {"keep": False, "note": "x"}}
    assert ae.inputs_signature(a) == ae.inputs_signature(b)
    for change in (
        dict(photo={"name": "later.png", "bytes": a["photo"]["bytes"][:-1] + b"\x00"}),
        dict(settings={"k_mad": 7.0, "min_area_m2": None}),
        dict(camera={"kind": "none"}),
        dict(plan="other"),
        dict(mask={"name": "m.png", "bytes": b"1"}),
    ):
        assert ae.inputs_signature(dict(a, **change)) != ae.inputs_signature(a), change


# ---------------------------------------------------------------------------- the review
def test_review_rows_round_trip_and_fresh_reviews(registered):
    polys = registered["result"].change.polygons
    review = ae.fresh_review(polys)
    assert set(review) == {p["id"] for p in polys} and all(r == {"keep": True, "note": ""} for r in review.values())
    rows = ae.review_rows(polys, review)
    assert [r["id"] for r in rows] == [p["id"] for p in polys]
    assert set(rows[0]) == set(ae.REVIEW_COLUMNS)
    assert rows[0]["area_m2"] == pytest.approx(polys[0]["area_m2"], abs=1e-4)
    # as a DataFrame gives them back: a missing note is NaN or <NA>, one record edited
    rows[0].update(keep=False, note=float("nan"))
    rows[1].update(note="  render lost, check  ")
    rows.append({"id": "elsewhere", "keep": False})
    back = ae.review_from_rows(rows, polys)
    assert back[polys[0]["id"]] == {"keep": False, "note": ""}
    assert back[polys[1]["id"]] == {"keep": True, "note": "render lost, check"}
    assert "elsewhere" not in back
    # the same registration again keeps the review of the ids it has
    again = ae.fresh_review(polys, back)
    assert again == back


def test_the_reviewed_polygons_go_through_the_librarys_writers(registered):
    res, out = registered["result"], registered["out"]
    polys = res.change.polygons
    gone, noted = polys[0]["id"], polys[1]["id"]
    review = ae.fresh_review(polys)
    review[gone] = {"keep": False, "note": "a shadow"}
    review[noted] = {"keep": True, "note": "walled up, 2026"}
    files = ae.write_reviewed(res, out, review)
    assert set(files) == {"later.reviewed.geojson", "later.reviewed.dxf"}
    path = Path(out, "later.reviewed.geojson")
    path.write_bytes(files["later.reviewed.geojson"])
    els = read_geojson(path)
    ids = [e.id for e in els]
    assert gone not in ids and len(ids) == len(polys) - 1
    kept = {e.id: e for e in els}
    assert kept[noted].properties["note"] == "walled up, 2026"
    assert all(e.layer == CHANGE_LAYER for e in els)
    assert "note" not in kept[polys[2]["id"]].properties
    np.testing.assert_allclose(kept[noted].coords, np.asarray(polys[1]["coords"], float), atol=1e-9)
    doc = ezdxf.readfile(str(Path(out, "later.reviewed.dxf")))
    change = [e for e in doc.modelspace() if e.dxf.layer == CHANGE_LAYER and e.dxftype() == "LWPOLYLINE"]
    assert len(change) == len(polys) - 1
    layers = {e.dxf.layer for e in doc.modelspace() if e.dxftype() == "IMAGE"}
    assert "PLAN_IMAGE" in layers and len(layers) == 2  # both rasters as underlays


def test_change_elements_without_a_review_are_every_polygon(registered):
    change = registered["result"].change
    els = change_elements(change, "x")
    assert [e.id for e in els] == [p["id"] for p in change.polygons]
    assert all("note" not in e.properties for e in els)
    assert len(change_elements(change, "x", {p["id"]: {"keep": False} for p in change.polygons})) == 0


# ---------------------------------------------------------------------------- the pictures
def test_previews_swipe_blink_and_the_polygons(registered):
    res = registered["result"]
    plan, later = ae.previews(res, 300)
    assert plan.shape == later.shape and plan.shape[1] == 300 and plan.dtype == np.uint8
    h, w = res.plan.image.shape[:2]
    assert plan.shape[0] == round(h * 300 / w)
    cut = ae.swipe(plan, later, 0.25)
    x = 75
    np.testing.assert_array_equal(cut[:, : x - 2], plan[:, : x - 2])
    np.testing.assert_array_equal(cut[:, x + 2 :], later[:, x + 2 :])
    assert (cut[:, x - 1 : x + 1] == 255).all()
    with pytest.raises(ValueError):
        ae.swipe(plan, later[:-1], 0.5)
    polys = res.change.polygons
    review = ae.fresh_review(polys)
    drawn = ae.draw_changes(plan, polys, res.report["raster"], review)
    assert drawn.shape == plan.shape and not np.array_equal(drawn, plan)
    red = (drawn[..., 0] > 200) & (drawn[..., 1] < 80) & (drawn[..., 2] < 80)
    assert red.sum() > 20
    review[polys[0]["id"]]["keep"] = False
    grey = ae.draw_changes(plan, polys[:1], res.report["raster"], review)
    red1 = (grey[..., 0] > 200) & (grey[..., 1] < 80) & (grey[..., 2] < 80)
    assert red1.sum() <= ((plan[..., 0] > 200) & (plan[..., 1] < 80) & (plan[..., 2] < 80)).sum()  # grey, not red
    page = ae.blink_html(plan, later, 1.6)
    assert page.count("<img") == 2 and "@keyframes rectify-blink" in page and "1.6s" in page
    assert page.count("data:image/jpeg;base64,") == 2


def test_clean_paths(tmp_path):
    work = str(tmp_path / "w")
    rep = {"a": os.path.join(work, "x", "p.tif"), "b": [os.path.join(work, "q.json"), "rel/name"], "c": 3}
    assert ae.clean_paths(rep, (work,)) == {"a": "p.tif", "b": ["q.json", "rel/name"], "c": 3}
    assert ae.clean_paths(rep, ()) == rep
    assert ae.clean_paths({"a": work + "2/x"}, (work,)) == {"a": work + "2/x"}  # another folder of that prefix


# ---------------------------------------------------------------------------- the project archive
def test_the_epoch_round_trips_through_the_project_archive(scene, tmp_path):
    p = sup.new_project("epochs")
    f = sup.facade_from_files("south", SAMPLES / "facade.jpg", SAMPLES / "facade_points.csv", SAMPLES / "camera.json")
    ep = _epoch(
        scene,
        plan_upload={"name": "plan.zip", "bytes": _plan_zip(scene)},
        mask={"name": "mask.png", "bytes": b"\x89PNG mask"},
        settings={"k_mad": 8.0, "min_area_m2": 0.02},
    )
    ep["plan"] = "plan.zip"
    ep["review"] = {"C1": {"keep": False, "note": "shadow"}, "C2": {"keep": True, "note": "new render, ☂"}}
    f["epoch"] = ep
    p["facades"]["south"] = f
    g = sup.new_facade("north")
    p["facades"]["north"] = g
    p["current"] = "south"
    loaded, _ = pz.load_project_zip(pz.project_zip_bytes(p), tmp_path / "unpacked")
    back = loaded["facades"]["south"]["epoch"]
    assert back == ep
    assert ae.inputs_signature(back) == ae.inputs_signature(ep)
    assert loaded["facades"]["north"]["epoch"] is None
    # a preset camera and no optional files
    ep2 = es.new_epoch("south", ep["photo"], {"kind": "preset", "preset": "pentax-kx"})
    f["epoch"] = ep2
    loaded, _ = pz.load_project_zip(pz.project_zip_bytes(p), tmp_path / "unpacked2")
    assert loaded["facades"]["south"]["epoch"] == ep2


def test_an_archive_without_its_epochs_photo_is_refused(scene, tmp_path):
    p = sup.new_project("epochs")
    f = sup.new_facade("south")
    f["epoch"] = _epoch(scene)
    p["facades"]["south"] = f
    data = pz.project_zip_bytes(p)
    buf = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(buf, "w") as dst:
        for info in src.infolist():
            if "/photo/" not in info.filename:
                dst.writestr(info, src.read(info))
    with pytest.raises(InputFileError, match="photo of the epoch of facade south .* is missing from the archive"):
        pz.load_project_zip(buf.getvalue(), tmp_path / "u")


def test_clean_review_and_settings():
    assert es.clean_review({"C1": {"keep": 0, "note": None}, 3: {}, "C2": "x"}) == {"C1": {"keep": False, "note": ""}}
    assert es.clean_review(None) == {} and es.clean_review([1]) == {}
    assert es.clean_settings({"k_mad": "nan", "min_area_m2": -1}) == {"k_mad": es.DEFAULT_K_MAD, "min_area_m2": None}
    assert es.clean_settings({"k_mad": 4, "min_area_m2": "0.5"}) == {"k_mad": 4.0, "min_area_m2": 0.5}
