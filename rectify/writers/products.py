"""Writing the products of one photo-plane: the GeoTIFF, the views, the DXF, the elements
and the reports, overlapped where the work allows.

The longest writes are the GeoTIFF's compression and the resampling itself; both release
the GIL (GDAL and OpenCV work in C++ threads). So:

- :func:`write_resampled` opens the GeoTIFF *before* resampling and hands it each band of
  output rows as soon as the resampler has filled it: DEFLATE of band k runs in a thread
  while band k + 1 is resampled (measured in bench/);
- :func:`write_products` (the data already in memory, e.g. a mosaic) writes the GeoTIFF in
  a thread;
- either way the PNG/JPEG views are encoded in a thread while the reports are written in
  the caller's, the DXF in a thread once the GeoTIFF and the view it shows are complete,
  and the call returns only once every writer has finished, raising what failed. A writer that fails
  leaves no temporary file (:mod:`rectify.atomic`).

A set that is not a photo-plane (a true orthophoto, :mod:`rectify.actions.ortho`) gives its
GeoTIFFs' own tags and CRS name and asks for a world file (:class:`GeoTiffLabels`), and
adds float32 rasters on the same grid (:class:`FloatRaster`), written in a thread too.
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from rectify.formats.geojson import write_geojson
from rectify.formats.report_json import report_from_dict, write_report_json
from rectify.formats.shapefile import write_shapefile
from rectify.formats.world_file import world_file_path, write_world_file
from rectify.report import with_products
from rectify.settings import OutputFormat, RasterSettings
from rectify.writers.dxf import write_facade_dxf
from rectify.writers.float_tif import write_float_geotiff
from rectify.writers.geotiff import GeoTiffWriter, tags_from_report, write_geotiff
from rectify.writers.raster_view import write_view
from rectify.writers.report_html import write_report_html
from rectify.writers.sheet.pdf import write_facade_sheet

__all__ = ["write_products", "write_resampled", "product_warnings", "InThread", "FloatRaster", "GeoTiffLabels"]


@dataclass(frozen=True, eq=False)
class FloatRaster:
    """A float32 GeoTIFF of a quantity on the raster's grid, written beside it as
    ``<stem><suffix>`` (:func:`rectify.writers.float_tif.write_float_geotiff`).

    suffix : e.g. ".depth.tif"; bands : the bands' names; strips : ``strips(rows)`` -> one
    (len(rows), width) float array per band, for a slice of rows; tags : GeoTIFF tags.
    """

    suffix: str
    bands: tuple[str, ...]
    strips: Callable[[slice], Sequence]
    tags: dict = field(default_factory=dict)


@dataclass(frozen=True)
class GeoTiffLabels:
    """What the rasters of a set other than a photo-plane say about themselves (a true
    orthophoto): ``tags`` of the GeoTIFF instead of those of its report, the name of the
    local CRS of every GeoTIFF instead of "facade <stem>", and ``world_file``: a
    ``<stem>.tfw`` beside the GeoTIFF."""

    tags: dict
    crs_name: str
    world_file: bool = False


def product_warnings(valid, raster: RasterSettings) -> list[str]:
    """Warnings about the products themselves: a raster that sees nothing of the photo, a
    DXF without an image underlay."""
    out = []
    if not valid.any():
        out.append("the output raster sees no part of the photo: check the extent")
    if raster.dxf and not raster.views:
        out.append("the DXF has no image underlay: write a PNG or JPEG view too")
    return out


class InThread:
    """``fn(*args, **kwargs)`` run in a thread of its own; :meth:`join` waits and raises what
    it raised, :meth:`wait` waits and returns it (or None)."""

    def __init__(self, fn, *args, **kwargs) -> None:
        self._error: BaseException | None = None

        def run():
            try:
                fn(*args, **kwargs)
            except BaseException as exc:  # handed to the caller by join()
                self._error = exc

        name = getattr(fn, "func", fn).__name__  # a functools.partial names its function
        self._thread = threading.Thread(target=run, name=f"rectify {name}")
        self._thread.start()

    def wait(self) -> BaseException | None:
        self._thread.join()
        return self._error

    def join(self) -> None:
        error = self.wait()
        if error is not None:
            raise error


class _Abort(Exception):
    """Raised inside the streaming GeoTIFF writer when its producer failed: the ``with``
    block of :class:`GeoTiffWriter` then removes the temporary file."""


class _GeoTiffStream:
    """A GeoTIFF written in a thread from bands of rows of ``data`` / ``valid`` as the
    producer reports them complete (:meth:`rows_done`); :meth:`finish` closes it,
    :meth:`abort` drops it. ``join`` / ``wait`` as :class:`InThread`."""

    def __init__(self, path, grid, data, valid, **writer_options) -> None:
        self._rows: queue.SimpleQueue = queue.SimpleQueue()
        count = 1 if data.ndim == 2 else data.shape[2]
        self._thread = InThread(self._write, path, grid, data, valid, count, writer_options)

    def _write(self, path, grid, data, valid, count, options) -> None:
        with GeoTiffWriter(path, grid, count, data.dtype, **options) as writer:
            while (rows := self._rows.get()) is not None:
                if rows is _Abort:
                    raise _Abort()
                writer.write_tile(rows.start, 0, data[rows], valid[rows])

    def rows_done(self, r0: int, r1: int) -> None:
        self._rows.put(slice(r0, r1))

    def finish(self) -> None:
        self._rows.put(None)

    def abort(self) -> None:
        self._rows.put(_Abort)
        self._thread.wait()

    def join(self) -> None:
        self._thread.join()

    def wait(self) -> BaseException | None:
        return self._thread.wait()


def _geotiff_options(stem: str, report: dict, raster: RasterSettings, labels: GeoTiffLabels | None = None) -> dict:
    if labels is not None:
        return dict(tags=labels.tags, crs_name=labels.crs_name, compress=raster.compress, cog=raster.cog)
    return dict(tags=tags_from_report(report), crs_name=f"facade {stem}", compress=raster.compress, cog=raster.cog)


def write_resampled(
    out_dir,
    stem: str,
    resampler,
    grid,
    report: dict,
    raster: RasterSettings,
    *,
    tile: int,
    progress=None,
    side_writers=(),
    **products,
) -> tuple[list[str], object, object]:
    """Resample ``resampler`` (a :class:`rectify.resample.resampler.Resampler` on ``grid``) tile by
    tile, writing the GeoTIFF band by band as the tiles are done, then the other products
    as :func:`write_products` (``products``: its keyword arguments). ``side_writers``:
    callables that write more files (already named in ``report``), run in threads from
    the start.

    Returns (file names as :func:`write_products`, data, valid).
    """
    os.makedirs(out_dir, exist_ok=True)
    data, valid = resampler.empty_output()
    running = [InThread(fn) for fn in side_writers]
    stream = None
    try:
        if OutputFormat.TIF in raster.formats:
            stream = _GeoTiffStream(
                os.path.join(out_dir, f"{stem}.tif"),
                grid,
                data,
                valid,
                **_geotiff_options(stem, report, raster, products.get("labels")),
            )
        resampler.fill(data, valid, tile, on_rows=None if stream is None else stream.rows_done, progress=progress)
    except BaseException:
        if stream is not None:
            stream.abort()
        for w in running:
            w.wait()
        raise
    if stream is not None:
        stream.finish()
    files = write_products(
        out_dir, stem, data, valid, grid, report, raster, geotiff=stream, running=running, **products
    )
    return files, data, valid


class _Writers:
    """The writers of one set of products running in threads. A writer may wait for others
    (the DXF for the GeoTIFF and the view it references); :meth:`wait` waits for all of
    them, :meth:`join` too and then raises the first error."""

    def __init__(self) -> None:
        self._all: list = []

    def add(self, writer):
        self._all.append(writer)
        return writer

    def start(self, fn, *args, after=(), **kwargs) -> InThread:
        """``fn(*args, **kwargs)`` in a thread, once the writers ``after`` (or None) finished."""
        return self.add(InThread(_after, tuple(w for w in after if w is not None), fn, *args, **kwargs))

    def wait(self) -> None:
        for w in self._all:
            w.wait()

    def join(self) -> None:
        errors = [w.wait() for w in self._all]
        for error in errors:
            if error is not None:
                raise error


def _after(first, fn, *args, **kwargs) -> None:
    """``fn(*args, **kwargs)`` once the writers ``first`` have finished without error; the
    first one's error instead, if one raised."""
    for w in first:
        w.join()
    fn(*args, **kwargs)


def _write_views(path, data, valid, grid, formats) -> None:
    for fmt in formats:
        write_view(path(f".{fmt}"), data, valid, grid, fmt)


def _write_floats(path, grid, floats: Sequence[FloatRaster], crs_name: str) -> None:
    for f in floats:
        write_float_geotiff(path(f.suffix), grid, list(f.bands), f.strips, tags=f.tags, crs_name=crs_name)


def _start_rasters(
    writers: _Writers,
    path,
    stem: str,
    data,
    valid,
    grid,
    report: dict,
    raster: RasterSettings,
    geotiff,
    labels: GeoTiffLabels | None = None,
    floats: Sequence[FloatRaster] = (),
):
    """(file names, the GeoTIFF's writer, the views' writer), each None when not asked for:
    the GeoTIFF (``geotiff`` when it is already under way, :func:`write_resampled`) with
    the world file ``labels`` ask for, the ``floats`` rasters, and the PNG/JPEG views with
    their world files, each in a thread."""
    files, views = [], None
    options = _geotiff_options(stem, report, raster, labels)
    if OutputFormat.TIF in raster.formats:
        if geotiff is None:
            geotiff = writers.start(write_geotiff, path(".tif"), grid, data, valid, **options)
        files.append(f"{stem}.tif")
        if labels is not None and labels.world_file:
            write_world_file(path(".tif"), grid.transform)
            files.append(os.path.basename(world_file_path(path(".tif"))))
    if floats:
        writers.start(_write_floats, path, grid, tuple(floats), options["crs_name"])
        files += [f"{stem}{f.suffix}" for f in floats]
    if raster.views:
        views = writers.start(_write_views, path, data, valid, grid, raster.views)
        for fmt in raster.views:
            files += [f"{stem}.{fmt}", os.path.basename(world_file_path(path(f".{fmt}")))]
    return files, geotiff, views


def _write_drawing(path, report: dict, grid, image_path, **kwargs) -> str:
    """:func:`write_facade_dxf` of a report dict, read as a Report in the drawing's own thread."""
    return write_facade_dxf(path, report_from_dict(report), grid, image_path, **kwargs)


def _start_drawing(
    writers: _Writers, path, stem: str, grid, report: dict, raster: RasterSettings, elements, after, underlays=()
) -> list[str]:
    """File names: the DXF, written in a thread once the writers ``after`` (the GeoTIFF
    and the view it shows) are complete, and the elements' GeoJSON and Shapefile,
    written here."""
    files = []
    if raster.dxf:
        view = path(f".{raster.views[0]}") if raster.views else None
        writers.start(
            _write_drawing,
            path(".dxf"),
            report,
            grid,
            view,
            elements=elements,
            units=raster.dxf_units,
            absolute_image_path=raster.dxf_absolute_image_path,
            facade=stem,
            underlays=tuple(underlays),
            after=after,
        )
        files.append(f"{stem}.dxf")
    if elements is not None and len(elements):
        write_geojson(elements, path(".elements.geojson"), name=stem)
        files.append(f"{stem}.elements.geojson")
        files.extend(
            os.path.basename(p) for p in write_shapefile(elements, path("_elements"), crs_name=f"facade {stem}")
        )
    return files


def _write_sheet(path, stem: str, report: dict, data, valid, grid, raster: RasterSettings, elements, gsd) -> list[str]:
    """File names: the PDF drawing sheet, when ``raster`` asks for one and the report has a
    drawing scale (a sheet is drawn at it)."""
    if raster.sheet is None or not (report.get("scale") or {}).get("denominator"):
        return []
    sh = raster.sheet
    write_facade_sheet(
        path(".pdf"),
        report_from_dict(report),
        data,
        valid,
        grid,
        paper=sh.paper,
        orientation=sh.orientation,
        project=sh.project,
        facade=stem,
        elements=elements,
        gsd=gsd,
    )
    return [f"{stem}.pdf"]


def write_products(
    out_dir,
    stem: str,
    data,
    valid,
    grid,
    report: dict,
    raster: RasterSettings,
    *,
    elements=None,
    photo=None,
    camera=None,
    gsd=None,
    extra_sections=(),
    geotiff=None,
    running=(),
    labels: GeoTiffLabels | None = None,
    floats: Sequence[FloatRaster] = (),
    underlays=(),
) -> list[str]:
    """Write the rectified raster and its reports; return the file names listed in the
    written report (``report["raster"]["files"]`` first, then those written here).

    ``<stem>.tif`` (GeoTIFF, tiled, DEFLATE, alpha), ``<stem>.png|.jpg`` + world file,
    ``<stem>.dxf`` (with the view as underlay) and the elements' GeoJSON/Shapefile,
    ``<stem>.report.json`` and ``<stem>.report.html`` in ``out_dir`` (created if needed),
    as ``raster`` (formats, dxf) asks; ``elements`` (rectify.elements.Elements or None) are
    drawn into the DXF and exported as ``<stem>.elements.geojson`` and Shapefile.
    ``photo`` (raw photo array), ``camera`` (BrownCamera or None) and ``gsd`` (GsdMap)
    feed the pictures of the HTML report; ``extra_sections`` are more report sections
    (see :func:`rectify.writers.report_html.write_report_html`). ``geotiff``: the
    GeoTIFF's writer already under way (:func:`write_resampled`), or None to start one;
    ``running``: other writers already under way, waited for as these. ``labels``
    (:class:`GeoTiffLabels`): the GeoTIFFs' tags and CRS name when not the report's, and
    a world file; ``floats``: :class:`FloatRaster` files named after the GeoTIFF;
    ``underlays``: (image path, layer) of more images on ``grid`` for the DXF, already written.
    Every file is written under a temporary name and renamed. ``report`` is not changed:
    the written one is :func:`rectify.report.with_products` of it, the files and
    :func:`product_warnings`.
    """
    os.makedirs(out_dir, exist_ok=True)
    path = lambda ext: os.path.join(out_dir, f"{stem}{ext}")  # noqa: E731
    writers = _Writers()
    for w in (geotiff, *running):
        if w is not None:
            writers.add(w)
    try:  # the side outputs while the GeoTIFF and the views are written (their encoders release the GIL)
        warned = with_products(report, warnings=product_warnings(valid, raster))
        files, geotiff, views = _start_rasters(
            writers, path, stem, data, valid, grid, warned, raster, geotiff, labels, floats
        )
        files += _start_drawing(
            writers, path, stem, grid, warned, raster, elements, after=(geotiff, views), underlays=underlays
        )
        files += _write_sheet(path, stem, warned, data, valid, grid, raster, elements, gsd)
        final = with_products(warned, files + [f"{stem}.report.json", f"{stem}.report.html"])
        write_report_json(path(".report.json"), final)
        write_report_html(
            path(".report.html"),
            final,
            photo=photo,
            camera=camera,
            rectified=(data, valid, grid),
            gsd=gsd,
            title=stem,
            extra_sections=extra_sections,
        )
    except BaseException:
        writers.wait()  # the writers' temporary files are gone before the caller drops the folder
        raise
    writers.join()  # returns once the GeoTIFF, the views and the DXF are complete; raises what they raised
    return list(final["raster"]["files"])
