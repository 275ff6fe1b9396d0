"""What one photo's action reads from disk, as data.

:class:`PhotoInputs` (:func:`load_inputs`): the control points, the camera and the photo (or
its size) of one facade photo, in the raw sensor frame. :class:`GeometricInputs`
(:func:`read_geometric_inputs`): the lines, marked points and measured distances of a
rectification without control points, in the raw frame too -- the app builds the same data
from its tables (:mod:`rectify.app.geometric`), so that both call one solve
(:func:`rectify.actions.solve.geometric_solution`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from rectify import geometric as geo
from rectify.camera import BrownCamera
from rectify.errors import SettingsError
from rectify.formats import photo as photo_io
from rectify.formats import read_points
from rectify.formats.camera_files import read_camera
from rectify.formats.lines_csv import read_distances, read_lines
from rectify.formats.photo import lines_to_raw, pixels_to_raw, points_to_raw
from rectify.formats.points_csv import read_locate_pixels, read_pixels
from rectify.geometric.inputs import FacadeLine, KnownDistance, KnownRectangle, MeasuredDistance
from rectify.points import PointSet
from rectify.settings import PointsFrame, choice
from rectify.targets.run import points_from_targets

#: Frames a points file can be in (:class:`rectify.settings.PointsFrame`). "display": as a
#: viewer shows the photo (EXIF orientation applied) — what a person marking points saw,
#: the default; "raw": the stored pixel grid, in which the calibration is defined.
POINT_FRAMES = tuple(PointsFrame)


@dataclass(frozen=True)
class PhotoInputs:
    """Everything read from disk for one photo, converted to the raw sensor frame.

    points : PointSet in raw photo pixels (None for a geometric rectification, which has
    no control points); camera : BrownCamera | None (not yet fitted to
    the photo size); image_size : raw (width, height); photo : decoded Photo or None;
    locate : (id, u, v, depth_m) raw pixels to locate, depth_m metres off the wall plane, or
    None; image_info : path, orientation and
    the frame the points were given in, for the report.
    """

    points: PointSet | None
    camera: BrownCamera | None
    image_size: tuple[int, int]
    photo: photo_io.Photo | None = None
    locate: list[tuple[str, float, float, float]] | None = None
    image_info: dict = field(default_factory=dict)


def load_inputs(
    points_path,
    camera_spec=None,
    *,
    image_path=None,
    size=None,
    locate_path=None,
    decode_image: bool = True,
    points_frame: str = "display",
    auto_targets=None,
    plane_ids=None,
    fit_plane: bool = True,
) -> PhotoInputs:
    """Read the points, the camera and the photo (or its size) of one facade photo.

    points_frame : "display" (default) or "raw", the frame the pixel coordinates of the
        points and locate files are in; display-frame points are rotated into the raw
        frame using the photo's EXIF orientation (a no-op for photos without one).
    decode_image : False reads only the photo's header (size, orientation).
    auto_targets : a :class:`rectify.targets.run.AutoTargets` instead of ``points_path``: the
        control points are measured on the photo (decoded for it in any case); the report's
        ``image.targets`` says how many were found automatically and which were not used.
    plane_ids : ids of the control points that define the facade plane of points surveyed
        in E, N, H (``--plane``); None: a robust fit to the control points decides.
    fit_plane : False keeps points surveyed in E, N, H without a facade plane (``--surface``).
    Inputs are only read, never modified.
    """
    if plane_ids is not None and auto_targets is not None:
        raise SettingsError("--plane names points of --points; targets measured on the photo have no E, N, H")
    points_frame = choice(PointsFrame, points_frame, "points frame")
    if image_path is None and size is None:
        raise SettingsError("give the photo (--image PHOTO) or its size (--size WIDTHxHEIGHT)")
    photo = None
    orientation, notes = 1, ()  # type: tuple[int, tuple[str, ...]]
    if image_path is not None:
        if decode_image:
            photo = photo_io.read_photo(image_path)
            width, height, orientation, notes = photo.width, photo.height, photo.exif_orientation, photo.notes
        else:
            width, height, orientation, notes = photo_io.read_header_notes(image_path)
        if size is not None and tuple(size) != (width, height):
            raise SettingsError(
                f"--size {size[0]}x{size[1]} does not match the photo {image_path} "
                f"({width}x{height}); leave --size out when the photo is given"
            )
    else:
        width, height = (int(x) for x in size)

    camera = None if camera_spec is None else read_camera(camera_spec, image_size=(width, height))
    targets = None
    if auto_targets is not None:
        if image_path is None:
            raise SettingsError("targets are measured on the photo: give it (--image PHOTO)")
        points, targets = points_from_targets(
            photo or photo_io.read_photo(image_path), auto_targets, camera, frame=points_frame
        )  # raw pixels
    else:
        points = None if points_path is None else read_points(points_path, plane_ids=plane_ids, fit_plane=fit_plane)
    locate = read_locate_pixels(locate_path) if locate_path else None
    if points_frame == "display" and orientation != 1:
        points = points if auto_targets is not None else points and points_to_raw(points, orientation, width, height)
        if locate:  # the pixels turn with the photo; their depth stays
            raw = pixels_to_raw([p[:3] for p in locate], orientation, width, height)
            locate = [(*r, p[3]) for r, p in zip(raw, locate)]
    info = {
        "path": None if image_path is None else os.fspath(image_path),
        "exif_orientation": int(orientation),
        "points_frame": points_frame,
    }
    if targets is not None:
        info["targets"] = targets
    if notes:  # what reading the photo noticed (a broken EXIF block, decoder messages): the report's notes
        info["notes"] = list(notes)
    return PhotoInputs(
        points=points, camera=camera, image_size=(width, height), photo=photo, locate=locate, image_info=info
    )


@dataclass(frozen=True)
class GeometricInputs:
    """A rectification without control points (rectify.geometric), as data in the RAW photo frame.

    pixels : (id, u, v) raw px of the marked points (line ends need none)
    lines : FacadeLine list (lines mode), with its ``scale``: a KnownDistance list, one
        KnownDistance or a KnownRectangle; None in distances mode
    distances : MeasuredDistance list (trilateration of ``pixels`` instead of lines), or None
    check : optional PointSet (raw px) whose points are all used as check points (lines mode)
    line_sigma_px : the lines' end point sigma (px)
    orientation : EXIF orientation of the photo ("up" is up as displayed)
    source : where the lines or the distances come from, for messages (a file, "lines table")
    """

    pixels: list[tuple[str, float, float]] = field(default_factory=list)
    lines: list[FacadeLine] | None = None
    scale: list[KnownDistance] | KnownDistance | KnownRectangle | None = None
    distances: list[MeasuredDistance] | None = None
    check: PointSet | None = None
    line_sigma_px: float = 1.0
    orientation: int = 1
    source: str = ""


def read_geometric_inputs(
    inputs: PhotoInputs,
    *,
    pixels_path=None,
    lines_path=None,
    distances: tuple[str, ...] = (),
    rectangle: str | None = None,
    distances_path=None,
    line_sigma_px: float = 1.0,
    check_path=None,
) -> GeometricInputs:
    """Read the files of a geometric rectification into :class:`GeometricInputs` (raw frame).

    pixels_path : CSV id,x_px,y_px of the marked points (line ends need none)
    lines_path : CSV of lines (id,x1_px,y1_px,x2_px,y2_px,direction h|v), with a scale from
        ``distances`` ("A,B,12.30[,sigma]" texts) or ``rectangle`` ("P1,P2,P3,P4,W,H")
    distances_path : CSV from,to,distance_m[,sigma_m] (trilateration instead of lines)
    check_path : optional points CSV whose points are all used as check points
    The pixels are in the frame of ``inputs.image_info["points_frame"]`` (display: rotated
    into the raw frame by the photo's EXIF orientation).
    """
    w, h = inputs.image_size
    orientation = inputs.image_info.get("exif_orientation", 1)
    display = inputs.image_info.get("points_frame", "display") == "display" and orientation != 1
    pixels = read_pixels(pixels_path) if pixels_path else []
    if display and pixels:
        pixels = pixels_to_raw(pixels, orientation, w, h)
    if lines_path and distances_path:
        raise SettingsError("give either --lines or --distances, not both")
    if lines_path:
        lines = read_lines(lines_path)
        if display:
            lines = lines_to_raw(lines, orientation, w, h)
        if rectangle and distances:
            raise SettingsError("scale the lines either by --distance or by --rectangle, not both")
        scale: list[KnownDistance] | KnownRectangle
        if rectangle:
            scale = geo.parse_rectangle(rectangle, pixels)
        elif distances:
            scale = [geo.parse_known_distance(t, pixels) for t in distances]
        else:
            raise SettingsError(
                "lines fix the shape only: give a known length (--distance A,B,METRES) or a "
                "rectangle of known size (--rectangle P1,P2,P3,P4,WIDTH,HEIGHT)"
            )
        check = None
        if check_path:
            check = read_points(check_path, min_control=0)
            if display:
                check = points_to_raw(check, orientation, w, h)
        return GeometricInputs(pixels, lines, scale, None, check, line_sigma_px, orientation, source=lines_path)
    if distances_path:
        if not pixels:
            raise SettingsError("--distances needs the marked points (--pixels id,x_px,y_px)")
        measured = read_distances(distances_path)
        return GeometricInputs(pixels, distances=measured, orientation=orientation, source=distances_path)
    raise SettingsError("give control points (--points), lines (--lines) or distances (--distances)")
