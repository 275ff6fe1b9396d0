"""Read and write camera calibrations; the format is detected from the content.

Readers (:func:`read_camera`):

- ``preset:NAME`` — the four cameras of Table 1 of the method paper (:data:`PRESETS`).
- OpenCV FileStorage YAML (starts with ``%YAML``), XML (root ``<opencv_storage>``) or JSON
  (an object with ``camera_matrix``): nodes ``camera_matrix`` (3x3) and
  ``distortion_coefficients`` with 4, 5, 8, 12 or 14 terms (k1 k2 p1 p2 [k3 [k4 k5 k6
  [s1 s2 s3 s4 [τx τy]]]]). The rational, thin-prism and tilt terms must be zero.
  ``image_width``/``image_height`` give the size; without them pass ``image_size``.
- Metashape calibration XML (``<calibration>`` with ``<f>``), see :func:`metashape_to_camera`.
- Older Agisoft Lens / PhotoScan XML (``<calibration>`` with ``<fx>``), see
  :func:`agisoft_lens_to_camera`.
- rectify's own JSON, ``{"format": "rectify-camera", "version": 1, ...}``
  (:meth:`BrownCamera.to_dict`).

Writers (:func:`write_camera`): ``json``, ``opencv-yaml``, ``opencv-xml``, ``metashape-xml``.
Files are written to a temporary name in the target folder and renamed into place.

Files are untrusted (the app may run on a shared server): XML is parsed with defusedxml
(entity declarations are refused), files are size-capped (:mod:`rectify.formats.text`),
nothing read is evaluated.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import defusedxml
import defusedxml.ElementTree as SafeET
import numpy as np

from rectify.atomic import write_bytes_atomic
from rectify.bounds import MAX_IMAGE_SIDE_PX, NumberOutOfBounds, check_bounded, json_int
from rectify.camera import BrownCamera, check_focal
from rectify.errors import CameraError, InputFileError, OutputError
from rectify.formats.text import MAX_TEXT_BYTES, excerpt, read_capped_bytes

#: Largest calibration file read: the cap of every text input. A calibration is a few kB,
#: an OpenCV file with per-view extrinsics a few hundred.
MAX_FILE_BYTES = MAX_TEXT_BYTES
WRITE_FORMATS = ("json", "opencv-yaml", "opencv-xml", "metashape-xml")
READ_FORMATS = (
    "preset:NAME",
    "rectify camera JSON",
    "OpenCV FileStorage YAML/XML/JSON",
    "Metashape calibration XML",
    "Agisoft Lens / PhotoScan calibration XML",
)
_EXTENSIONS = {".json": "json", ".yml": "opencv-yaml", ".yaml": "opencv-yaml", ".xml": "opencv-xml"}

# ---------------------------------------------------------------------------- presets
# Table 1 of the method paper (reference/003): Agisoft Lens reports, so an absolute
# principal point and Agisoft Lens' tangential convention (see agisoft_lens_to_camera).
# name: (width, height, f_px, cx, cy, k1, k2, k3, P1, P2, pixel_um, focal_mm)
_TABLE1 = {
    "pentax-kx": (4288, 2848, 2860, 1944.79, 1325.43, -0.095007, 0.119014, -0.250438, 0.000683, 0.000335, 5.49, 18.0),
    "huawei-p20-pro": (
        7296,
        5472,
        9700,
        3797.32,
        2783.57,
        0.139159,
        -0.722893,
        -1.369630,
        -0.000434,
        0.001312,
        1.00,
        3.95,
    ),
    "canon-eos-100d": (
        3872,
        2592,
        2831,
        1938.57,
        1329.66,
        -0.092700,
        0.069329,
        -0.026744,
        0.000487,
        0.000146,
        4.29,
        18.0,
    ),
    "xiaomi-mi-4k": (3840, 2160, 2532, 2004.76, 1482.53, 0.120684, -0.188559, 0.009318, -0.000698, 0.001328, 4.54, 3.5),
}


def agisoft_lens_to_camera(p: dict, width: int, height: int, name: str = "") -> BrownCamera:
    """Agisoft Lens / PhotoScan parameters -> BrownCamera.

    Agisoft Lens 0.4 manual: x' = x(1 + K1 r² + K2 r⁴ + K3 r⁶) + P2 (r² + 2x²) + 2 P1 x y,
    y' = y(1 + ...) + P1 (r² + 2y²) + 2 P2 x y, u = cx + x' fx + y' skew, v = cy + y' fy.
    That is OpenCV's tangential convention, so P1, P2 map to p1, p2 unchanged. The manual
    does not state its pixel origin; we take (cx, cy) as OpenCV pixel coordinates with
    no half-pixel shift (a decision: the difference is 0.5 px of principal point, far
    below the principal point's own calibration uncertainty). ``p`` keys: fx, fy, cx, cy
    and optionally skew, k1, k2, k3, k4, p1, p2.
    """
    return BrownCamera(
        width=width,
        height=height,
        fx=p["fx"],
        fy=p["fy"],
        cx=p["cx"],
        cy=p["cy"],
        k1=p.get("k1", 0.0),
        k2=p.get("k2", 0.0),
        k3=p.get("k3", 0.0),
        k4=p.get("k4", 0.0),
        p1=p.get("p1", 0.0),
        p2=p.get("p2", 0.0),
        skew=p.get("skew", 0.0),
        name=name,
    )


def metashape_to_camera(p: dict, width: int, height: int, name: str = "") -> BrownCamera:
    """Metashape frame-camera parameters -> BrownCamera.

    Metashape manual, appendix "Camera models", frame camera: x' = x(1 + K1 r² + ... + K4 r⁸)
    + P1 (r² + 2x²) + 2 P2 x y, y' = y(1 + ...) + P2 (r² + 2y²) + 2 P1 x y,
    u = w/2 + cx + x'(f + B1) + y' B2, v = h/2 + cy + y' f, with the centre of the
    top-left pixel at (0.5, 0.5). Hence fx = f + B1, fy = f, skew = B2,
    cx_cv = w/2 + cx - 0.5, cy_cv = h/2 + cy - 0.5, and P1/P2 swap: p1 = P2, p2 = P1.
    ``p`` keys: f and optionally cx, cy, b1, b2, k1..k4, p1, p2 (Metashape's names).
    """
    g = lambda k: p.get(k, 0.0)  # noqa: E731 - Metashape omits parameters it did not fit
    return BrownCamera(
        width=width,
        height=height,
        fx=p["f"] + g("b1"),
        fy=p["f"],
        cx=width / 2.0 + g("cx") - 0.5,
        cy=height / 2.0 + g("cy") - 0.5,
        k1=g("k1"),
        k2=g("k2"),
        k3=g("k3"),
        k4=g("k4"),
        p1=g("p2"),
        p2=g("p1"),
        skew=g("b2"),
        name=name,
    )


def camera_to_metashape(camera: BrownCamera) -> dict:
    """Inverse of :func:`metashape_to_camera`: Metashape's parameter names and frame."""
    return {
        "width": camera.width,
        "height": camera.height,
        "f": camera.fy,
        "cx": camera.cx + 0.5 - camera.width / 2.0,
        "cy": camera.cy + 0.5 - camera.height / 2.0,
        "b1": camera.fx - camera.fy,
        "b2": camera.skew,
        "k1": camera.k1,
        "k2": camera.k2,
        "k3": camera.k3,
        "k4": camera.k4,
        "p1": camera.p2,
        "p2": camera.p1,
    }


def _make_preset(key: str) -> BrownCamera:
    w, h, f, cx, cy, k1, k2, k3, P1, P2, pix_um, focal = _TABLE1[key]
    cam = agisoft_lens_to_camera(
        dict(fx=f, fy=f, cx=cx, cy=cy, k1=k1, k2=k2, k3=k3, p1=P1, p2=P2), w, h, name=f"preset:{key}"
    )
    return dataclasses.replace(cam, pixel_size_mm=pix_um / 1000.0, focal_mm=focal)


PRESETS: dict[str, BrownCamera] = {key: _make_preset(key) for key in _TABLE1}


def _preset(name: str) -> BrownCamera:
    key = name.strip().lower()
    if key not in PRESETS:
        raise InputFileError(
            f"unknown camera preset {name!r}; valid presets: " + ", ".join(f"preset:{k}" for k in PRESETS)
        )
    return PRESETS[key]


# ---------------------------------------------------------------------------- reading
def read_camera(spec: str | os.PathLike, image_size: tuple[int, int] | None = None) -> BrownCamera:
    """A camera from ``"preset:NAME"`` (case-insensitive) or a calibration file.

    spec : "preset:NAME" or a path; the file format is detected from its content
    image_size : (width, height) in pixels, used only when the file does not state the
        calibrated image size (OpenCV files may lack image_width/image_height)
    returns : BrownCamera whose ``name`` is the preset or file path (JSON keeps its own name)
        and whose ``source`` is the file

    Raises InputFileError (missing, unreadable, too large, unknown format) and
    CameraError (malformed or unsupported content), naming the file.
    """
    if isinstance(spec, str) and spec.strip().lower().startswith("preset:"):
        return _preset(spec.strip()[len("preset:") :])
    path = Path(spec)
    return dataclasses.replace(_read_file(path, image_size), source=str(path))


def _read_file(path: Path, image_size: tuple[int, int] | None) -> BrownCamera:
    """The camera of a calibration file, format detected from its content (see read_camera)."""
    data = read_capped_bytes(
        path,
        "calibration",
        max_bytes=MAX_FILE_BYTES,
        hint=f"for a preset write preset:NAME, one of {', '.join(PRESETS)}",
    )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = ""  # not UTF-8: no format's head matches, so the file is reported as unknown
    head = text.lstrip()[:200]
    if head.startswith("%YAML"):
        return _from_filestorage(text, path, image_size)
    if head.startswith("{"):
        try:
            obj = json.loads(text, parse_constant=lambda c: _bad_constant(path, c), parse_int=json_int)
        except NumberOutOfBounds as err:
            raise CameraError(f"{path}: the JSON holds {err}; no calibration value needs that, fix the file") from None
        except RecursionError:
            raise CameraError(f"{path}: the JSON is nested too deeply to be a calibration") from None
        except json.JSONDecodeError as err:
            raise CameraError(f"{path}: invalid JSON at line {err.lineno}, column {err.colno}: {err.msg}") from None
        if isinstance(obj, dict) and "camera_matrix" in obj and "format" not in obj:
            return _from_filestorage(text, path, image_size)
        cam = BrownCamera.from_dict(obj, source=str(path))
        return cam if cam.name else dataclasses.replace(cam, name=str(path))
    if head.startswith("<"):
        root = _parse_xml(data, path)
        if root.tag == "opencv_storage":
            if not head.startswith("<?xml"):  # OpenCV detects XML by its declaration
                text = '<?xml version="1.0"?>\n' + text
            return _from_filestorage(text, path, image_size)
        if root.tag == "calibration":
            return _from_agisoft_xml(root, path)
        raise InputFileError(
            f"{path}: XML with root <{root.tag}> is not a known calibration format; "
            f"supported: {', '.join(READ_FORMATS)}"
        )
    raise InputFileError(
        f"{path}: unknown calibration format (content not recognised); supported: {', '.join(READ_FORMATS)}"
    )


def _bad_constant(path: Path, constant: str):
    raise CameraError(f"{path}: the JSON holds {constant}, not a finite number; fix the file")


def _parse_xml(data: bytes, path: Path) -> ET.Element:
    try:
        return SafeET.fromstring(data)
    except defusedxml.DefusedXmlException as err:
        raise CameraError(
            f"{path}: the XML declares entities or external references ({type(err).__name__}); "
            f"calibration files never need them, refusing it as unsafe"
        ) from None
    except ET.ParseError as err:
        line, col = getattr(err, "position", (0, 0))
        raise CameraError(f"{path}: malformed XML at line {line}, column {col}: {err}") from None


def _number(path: Path, key: str, text: str | None) -> float:
    """Parse one numeric value from an XML element text; CameraError naming key and file."""
    s = (text or "").strip()
    try:
        val = float(s)
    except ValueError:
        raise CameraError(f"{path}: <{key}> must be a number, got {excerpt(s, 40)}") from None
    if not math.isfinite(val):
        raise CameraError(f"{path}: <{key}> is {excerpt(s, 40)}, not a finite number; fix the calibration file")
    return val


def _pixels(path: Path, key: str, text: str | None) -> int:
    """Parse an image side (a positive whole number of pixels) from an XML element text;
    CameraError naming key and file."""
    val = _number(path, key, text)
    if val != int(val) or val <= 0:
        s = (text or "").strip()
        raise CameraError(f"{path}: <{key}> must be a positive whole number of pixels, got {excerpt(s, 40)}")
    return int(check_bounded(val, MAX_IMAGE_SIDE_PX, f"{path}: <{key}>", CameraError, unit="px"))


_LENS_PARAMS = ("fx", "fy", "cx", "cy", "skew", "k1", "k2", "k3", "k4", "p1", "p2")
_METASHAPE_PARAMS = ("f", "cx", "cy", "b1", "b2", "k1", "k2", "k3", "k4", "p1", "p2", "p3", "p4")
_XML_METADATA = ("date", "covariance", "residuals", "meta", "label")  # carry no model terms


def _from_agisoft_xml(root: ET.Element, path: Path) -> BrownCamera:
    """Metashape (``<f>``) or Agisoft Lens / PhotoScan (``<fx>``) ``<calibration>`` XML."""
    children: dict[str, ET.Element] = {}
    for child in root:
        if child.tag in children:
            raise CameraError(f"{path}: element <{child.tag}> appears twice in <calibration>")
        children[child.tag] = child
    if "f" in children and "fx" in children:
        raise CameraError(
            f"{path}: <calibration> has both <f> (Metashape) and <fx> (Agisoft Lens); cannot tell which model it is"
        )
    params: tuple[str, ...]
    required: tuple[str, ...]
    if "f" in children:
        kind, params, required = "Metashape", _METASHAPE_PARAMS, ("f",)
    elif "fx" in children:
        kind, params, required = "Agisoft Lens", _LENS_PARAMS, ("fx", "fy", "cx", "cy")
    else:
        raise CameraError(f"{path}: <calibration> has neither <f> (Metashape) nor <fx> (Agisoft Lens)")
    allowed = set(params) | set(_XML_METADATA) | {"projection", "width", "height", "resolution"}
    for tag in children:
        if tag not in allowed:
            raise CameraError(
                f"{path}: unknown element <{tag}> in the {kind} calibration; rectify does not "
                f"know what it means and will not drop it silently (known: "
                f"{', '.join(sorted(allowed))})"
            )
    proj = children.get("projection")
    if proj is not None and (proj.text or "").strip().lower() != "frame":
        raise CameraError(
            f"{path}: projection {excerpt((proj.text or '').strip(), 40)} is not supported; rectify "
            f"handles frame (pinhole) cameras only"
        )
    if "width" in children and "height" in children:
        width = _pixels(path, "width", children["width"].text)
        height = _pixels(path, "height", children["height"].text)
    elif "resolution" in children:  # Metashape project files: <resolution width=".." height=".."/>
        res = children["resolution"]
        width = _pixels(path, "resolution width", res.get("width"))
        height = _pixels(path, "resolution height", res.get("height"))
    else:
        raise CameraError(
            f"{path}: the {kind} calibration has no <width> and <height>; add them (the "
            f"image size the calibration was made for)"
        )
    for key in required:
        if key not in children:
            raise CameraError(f"{path}: the {kind} calibration has no <{key}>")
    p = {key: _number(path, key, children[key].text) for key in params if key in children}
    for key in ("f", "fx", "fy"):  # named as the file names them, before they are combined
        if key in p:
            check_focal(p[key], width, height, f"{path}: <{key}>")
    if kind == "Metashape":
        check_focal(p["f"] + p.get("b1", 0.0), width, height, f"{path}: <f> + <b1> (the focal length along x)")
        for key in ("p3", "p4"):
            if p.get(key, 0.0) != 0.0:
                raise CameraError(
                    f"{path}: Metashape term {key.upper()} = {p[key]!r} (tangential multiplier) "
                    f"is not supported; recalibrate without P3/P4 or fix them to zero"
                )
        convert = metashape_to_camera
    else:
        convert = agisoft_lens_to_camera
    try:
        return convert(p, width, height, name=str(path))
    except CameraError as err:
        raise CameraError(f"{path}: {err}") from None


# OpenCV coefficient order and the CALIB_* flag that produced each group we cannot model
_OPENCV_EXTRA = (
    (5, 8, "rational terms k4, k5, k6 (CALIB_RATIONAL_MODEL)"),
    (8, 12, "thin-prism terms s1..s4 (CALIB_THIN_PRISM_MODEL)"),
    (12, 14, "tilt terms tau_x, tau_y (CALIB_TILTED_MODEL)"),
)


def _fs_numbers(node, key: str, path: Path) -> tuple[np.ndarray, tuple[int, int] | None]:
    """Numbers of an opencv-matrix map or a plain sequence node; (values, (rows, cols) or None)."""
    shape = None
    data = node
    if node.isMap():
        rows, cols, data = node.getNode("rows"), node.getNode("cols"), node.getNode("data")
        if not (rows.isInt() and cols.isInt() and data.isSeq()):
            raise CameraError(f"{path}: node {key!r} is not an opencv-matrix (rows, cols, data)")
        shape = (int(rows.real()), int(cols.real()))
    elif not node.isSeq():
        raise CameraError(f"{path}: node {key!r} must be a matrix or a list of numbers")
    vals = []
    for i in range(data.size()):
        item = data.at(i)
        if not (item.isInt() or item.isReal()):
            raise CameraError(f"{path}: element {i} of {key!r} is not a number")
        vals.append(item.real())
    arr = np.array(vals, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise CameraError(f"{path}: {key!r} contains NaN or infinity; fix the calibration file")
    if shape is not None and shape[0] * shape[1] != arr.size:
        raise CameraError(f"{path}: {key!r} declares {shape[0]}x{shape[1]} but holds {arr.size} numbers")
    return arr, shape


def _fs_first(fs, names: tuple[str, ...]):
    for name in names:
        node = fs.getNode(name)
        if not node.isNone():
            return name, node
    return None, None


def _from_filestorage(text: str, path: Path, image_size) -> BrownCamera:
    """OpenCV FileStorage (YAML, XML or JSON) with camera_matrix and distortion_coefficients."""
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as err:  # the binding wraps parse errors in SystemError
        cause = err.__cause__ if err.__cause__ is not None else err
        msg = str(cause).strip().splitlines()[-1] if str(cause).strip() else type(err).__name__
        raise CameraError(f"{path}: OpenCV cannot parse this FileStorage file: {msg}") from None
    if not fs.isOpened() or not fs.root().isMap():
        raise CameraError(f"{path}: OpenCV cannot parse this FileStorage file")
    try:
        kname, knode = _fs_first(fs, ("camera_matrix", "cameraMatrix"))
        if knode is None:
            raise CameraError(
                f"{path}: no 'camera_matrix' node; an OpenCV calibration needs camera_matrix "
                f"and distortion_coefficients"
            )
        K, _ = _fs_numbers(knode, kname, path)
        if K.size != 9:
            raise CameraError(f"{path}: {kname!r} must be 3x3, it holds {K.size} numbers")
        K = K.reshape(3, 3)
        scale = max(abs(K[0, 0]), abs(K[1, 1]), 1.0)
        if abs(K[2, 2] - 1.0) > 1e-9 or max(abs(K[1, 0]), abs(K[2, 0]), abs(K[2, 1])) > 1e-9 * scale:
            raise CameraError(f"{path}: {kname!r} is not a camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
        dname, dnode = _fs_first(fs, ("distortion_coefficients", "dist_coeffs", "distCoeffs"))
        if dnode is None:
            raise CameraError(
                f"{path}: no 'distortion_coefficients' node (write [0, 0, 0, 0, 0] for a lens without distortion)"
            )
        D, _ = _fs_numbers(dnode, dname, path)
        if D.size not in (4, 5, 8, 12, 14):
            raise CameraError(f"{path}: {dname!r} has {D.size} terms; OpenCV uses 4, 5, 8, 12 or 14")
        D = np.concatenate([D, np.zeros(14 - D.size)])
        for lo, hi, what in _OPENCV_EXTRA:
            if np.any(D[lo:hi] != 0.0):
                raise CameraError(
                    f"{path}: non-zero {what} = {D[lo:hi].tolist()} are not supported; "
                    f"recalibrate with the standard 5-term model (k1 k2 p1 p2 k3)"
                )
        size = []
        for key in ("image_width", "image_height"):
            node = fs.getNode(key)
            if node.isNone():
                break
            val = node.real() if node.isInt() or node.isReal() else math.nan
            if not math.isfinite(val) or val != int(val) or val <= 0:
                raise CameraError(
                    f"{path}: {key!r} must be a positive whole number of pixels, got {excerpt(str(val), 40)}"
                )
            size.append(int(check_bounded(val, MAX_IMAGE_SIDE_PX, f"{path}: {key!r}", CameraError, unit="px")))
    finally:
        fs.release()
    if len(size) != 2:
        if image_size is None:
            raise CameraError(
                f"{path}: the calibration does not say which image size it belongs to "
                f"(no image_width/image_height); add these nodes or give the photo size "
                f"(image_size=(width, height))"
            )
        size = [int(image_size[0]), int(image_size[1])]
    for (i, j), key in (((0, 0), "fx"), ((1, 1), "fy")):
        check_focal(K[i, j], size[0], size[1], f"{path}: {kname} {key} (element [{i}, {j}])")
    try:
        return BrownCamera(
            width=size[0],
            height=size[1],
            fx=K[0, 0],
            fy=K[1, 1],
            cx=K[0, 2],
            cy=K[1, 2],
            skew=K[0, 1],
            k1=D[0],
            k2=D[1],
            p1=D[2],
            p2=D[3],
            k3=D[4],
            name=str(path),
        )
    except CameraError as err:
        raise CameraError(f"{path}: {err}") from None


# ---------------------------------------------------------------------------- writing
def _to_filestorage(camera: BrownCamera, fmt: str, path: Path) -> bytes:
    if camera.k4 != 0.0 or camera.skew != 0.0:
        raise CameraError(
            f"{path}: camera {camera.name!r} has k4 (r^8) = {camera.k4!r} or skew = "
            f"{camera.skew!r}, which OpenCV files cannot hold (OpenCV's k4 is a rational "
            f"term); write json or metashape-xml instead"
        )
    ext = ".yml" if fmt == "opencv-yaml" else ".xml"
    fs = cv2.FileStorage(ext, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("image_width", camera.width)
    fs.write("image_height", camera.height)
    fs.write("camera_matrix", camera.K)
    fs.write("distortion_coefficients", camera.dist_opencv.reshape(5, 1))
    return fs.releaseAndGetString().encode("utf-8")


def _to_metashape_xml(camera: BrownCamera) -> bytes:
    p = camera_to_metashape(camera)
    root = ET.Element("calibration")
    ET.SubElement(root, "projection").text = "frame"
    for key in ("width", "height", "f", "cx", "cy", "b1", "b2", "k1", "k2", "k3", "k4", "p1", "p2"):
        # repr gives the shortest text that reads back to the same float
        ET.SubElement(root, key).text = str(p[key]) if key in ("width", "height") else repr(float(p[key]))
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def write_camera(camera: BrownCamera, path: str | os.PathLike, fmt: str | None = None) -> Path:
    """Write ``camera`` to ``path`` atomically (temporary name in the same folder, then rename).

    fmt : one of WRITE_FORMATS; None infers it from the extension (.json, .yml/.yaml,
        .xml -> opencv-xml; use fmt="metashape-xml" for Metashape).
    returns : the path written.
    Raises OutputError for an unknown format or an unwritable path, CameraError when the
    format cannot hold the model (k4 or skew in an OpenCV file).
    """
    path = Path(path)
    if fmt is None:
        fmt = _EXTENSIONS.get(path.suffix.lower())
        if fmt is None:
            raise OutputError(
                f"{path}: cannot tell the calibration format from the extension "
                f"{path.suffix!r}; give one of: {', '.join(WRITE_FORMATS)}"
            )
    if fmt not in WRITE_FORMATS:
        raise OutputError(f"{path}: unknown calibration format {fmt!r}; supported: {', '.join(WRITE_FORMATS)}")
    if fmt == "json":
        data = (json.dumps(camera.to_dict(), indent=2) + "\n").encode("utf-8")
    elif fmt == "metashape-xml":
        data = _to_metashape_xml(camera)
    else:
        data = _to_filestorage(camera, fmt, path)
    write_bytes_atomic(path, data)  # temp name + rename, normal file permissions
    return path
