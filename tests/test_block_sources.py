"""The photos of a block decoded when a step needs them (rectify.block.sources): a block run
from its files never holds more than two full-resolution photo arrays at once (an instrument
on the photo reader and the grey conversion, the two places a full-resolution array comes
from), gives the same ties as the photos held in memory, and SIFT's image of a colour JPEG
comes from libjpeg's reduced decode, never from the full one."""

from __future__ import annotations

import weakref

import cv2
import numpy as np
import pytest
from block_scene import block_photos, rendered, write_block
from refusal import assert_refused, run_cli

from rectify.block import ties as tp
from rectify.block.solve import solve_block
from rectify.block.sources import PhotoSource
from rectify.formats import photo as photo_io
from rectify.formats.camera_files import write_camera


class Alive:
    """How many arrays of at least ``pixels`` pixels, returned by the wrapped functions, are
    alive at once (each watched until it is freed: a view of it keeps it alive)."""

    def __init__(self, pixels: int):
        self.pixels, self.alive, self.peak, self.seen = pixels, 0, 0, 0
        self._watched: set[int] = set()

    def _freed(self, key: int) -> None:
        self.alive -= 1
        self._watched.discard(key)

    def watch(self, arr) -> None:
        if not isinstance(arr, np.ndarray) or arr.ndim < 2 or arr.shape[0] * arr.shape[1] < self.pixels:
            return
        if id(arr) in self._watched:  # the same array returned again (a grey photo's grey)
            return
        self._watched.add(id(arr))
        weakref.finalize(arr, self._freed, id(arr))
        self.alive += 1
        self.seen += 1
        self.peak = max(self.peak, self.alive)

    def wrap(self, fn, pick=lambda r: r):
        def wrapped(*args, **kw):
            out = fn(*args, **kw)
            self.watch(pick(out))
            return out

        return wrapped


def instrument(monkeypatch, pixels: int) -> Alive:
    alive = Alive(pixels)
    monkeypatch.setattr(photo_io, "read_photo", alive.wrap(photo_io.read_photo, lambda p: p.image))
    monkeypatch.setattr(tp, "to_gray", alive.wrap(tp.to_gray))
    return alive


@pytest.fixture(scope="module")
def scene_files(tmp_path_factory):
    tex, shots, imgs = rendered()
    folder = tmp_path_factory.mktemp("stream")
    photos = block_photos(shots)
    paths, csvs = write_block(folder / "in", imgs, photos)
    cam = str(folder / "in" / "cam.yml")
    write_camera(shots[0].camera, cam)
    return folder, shots, imgs, photos, paths, csvs, cam


def test_a_block_from_files_holds_at_most_two_full_resolution_photos(scene_files, monkeypatch):
    folder, shots, imgs, photos, paths, csvs, cam = scene_files
    h, w = imgs[0].shape[:2]
    alive = instrument(monkeypatch, h * w)
    args = ["image", *paths]
    for c in csvs:
        args += ["--points", c]
    result, _ = run_cli(*args, "--camera", cam, "--gsd", "0.02", "--format", "tif", "--no-dxf", "-o", folder / "out")
    assert result.exit_code == 0, result.output + result.stderr
    assert alive.seen >= len(paths)  # the instrument saw every photo decoded
    assert alive.peak <= 2, f"{alive.peak} full-resolution arrays of {len(paths)} photos alive at once"


def test_a_block_from_files_gives_the_ties_of_the_photos_in_memory(scene_files):
    folder, shots, imgs, photos, paths, csvs, cam = scene_files
    held = solve_block(photos, imgs)
    streamed = solve_block(photos, [PhotoSource(p.size, path=path) for p, path in zip(photos, paths)])
    assert len(streamed.tracks) == len(held.tracks) > 100
    for a, b in zip(held.tracks, streamed.tracks):
        assert a.keys() == b.keys()
        for j in a:
            np.testing.assert_array_equal(a[j], b[j])  # PNG is lossless: the same pixels, the same ties
    assert streamed.fit.sigma0 == pytest.approx(held.fit.sigma0, rel=1e-12)


def test_sift_on_a_colour_jpeg_never_decodes_it_in_full(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    w, h = 4600, 3000  # SIFT's image is 2000 px wide: libjpeg decodes at 1/2
    noise = cv2.resize(rng.integers(0, 255, (h // 16, w // 16, 3), dtype=np.uint8), (w, h), cv2.INTER_CUBIC)
    path = str(tmp_path / "big.jpg")
    cv2.imwrite(path, noise, [cv2.IMWRITE_JPEG_QUALITY, 95])
    expected = tp.reduced(tp.to_gray(cv2.imread(path)), (w, h))
    alive = instrument(monkeypatch, (w // 2 + 1) * (h // 2 + 1) + 1)  # anything larger than the 1/2 decode
    small = PhotoSource((w, h), path=path).reduced_gray()
    assert alive.seen == 0
    assert small.shape == expected.shape == (round(h / 2.3), 2000)
    # the DCT-scaled decode and the box average of the full decode agree to a few grey levels
    assert np.abs(small.astype(int) - expected.astype(int)).mean() < 2.0


def test_a_photo_cut_short_is_refused_when_it_is_first_decoded(scene_files, tmp_path):
    folder, shots, imgs, photos, paths, csvs, cam = scene_files
    cut = tmp_path / "p2.png"
    data = open(paths[1], "rb").read()
    cut.write_bytes(data[: len(data) // 2])
    args = ["image", paths[0], str(cut), *paths[2:]]
    for c in csvs:
        args += ["--points", c]
    out = tmp_path / "out"
    assert_refused([*args, "--camera", cam, "--gsd", "0.02", "-o", out], cut, "incomplete")
    assert not out.exists()
