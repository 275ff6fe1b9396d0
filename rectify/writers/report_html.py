"""The visual report (``<stem>.report.html``): one self-contained page to hand over.

Everything is inside the one file: images are base64 JPEG/PNG ``data:`` URIs, charts
are inline SVG (:mod:`rectify.writers.report_svg`; matplotlib is deliberately not used:
importing it costs about a second on a path that is benchmarked), no script, no
external stylesheet or font. Every string that comes from the user (point ids, file names, warnings) goes
through :func:`html.escape`.

Sections (element ids, linked from the contents line): ``summary`` (verdict and
figures), ``photo`` (points and residual vectors on the photo), ``residuals`` (bar
chart against the tolerance), ``distortion`` (radial curve of the camera),
``rectified`` (the output with its extent and a scale bar), ``gsd`` (GSD map),
``points`` (per-point table), ``warnings``.

The sections drawn from rasters (photo, rectified, GSD map) are in
:mod:`rectify.writers.report_figures`: a 40 MP photo and a 40 MP output together take about 0.1 s.
"""

from __future__ import annotations

import functools
import os
import time

import numpy as np

from rectify import __version__
from rectify.atomic import write_text_atomic
from rectify.writers.numbers import millimetres
from rectify.writers.report_figures import gsd_section, mm_html, num_html, photo_section, rectified_section
from rectify.writers.report_svg import distortion_chart as _distortion
from rectify.writers.report_svg import esc
from rectify.writers.report_svg import finite as _finite
from rectify.writers.report_svg import fitted_points as _points
from rectify.writers.report_svg import residual_chart as _residual_chart
from rectify.writers.shown_points import cap_note, shown_points


# ---------------------------------------------------------------------------- sections
def _basis(report: dict, key: str, factor: float) -> str:
    """Which points an accuracy figure was computed from, recognised by its value."""
    value = report.get(key)
    for role in ("check", "control"):
        rmse = report.get(f"rmse_{role}_m")
        if _finite(value) and _finite(rmse) and abs(value - factor * rmse) <= 1e-9 * max(abs(value), 1e-12):
            return f" of the {role} points"
    return ""


def _transform_row(report: dict) -> tuple[str, str]:
    """The summary's row of the model every figure comes from: the homography, or the resection."""
    if report.get("model") == "resection":
        s0 = report.get("sigma0_px")
        return (
            "Model",
            f"space resection of the camera on the 3D control (every figure of this report is the "
            f"resection's; photo-plane: its wall plane K [r<sub>1</sub> r<sub>2</sub> t]), redundancy r = "
            f"{esc(report.get('redundancy'))}, &sigma;<sub>0</sub> = "
            f"{'&mdash;' if s0 is None else f'{s0:.3f} px'} ({mm_html(report.get('sigma0_m'))} on the facade)",
        )
    return (
        "Transform",
        f"8-parameter projective, redundancy r = {esc(report.get('redundancy'))}, "
        f"&sigma;<sub>0</sub> = {mm_html(report.get('sigma0_m'))}",
    )


def _summary(report: dict, points: list, camera, gsd_summary) -> str:
    img = report.get("image") or {}
    cam = report.get("camera") or {}
    scale = report.get("scale") or {}
    raster = report.get("raster") or {}
    if camera is None:
        dist = "no &mdash; no camera given"
    elif getattr(camera, "has_distortion", False):
        dist = "yes (Brown model)"
    else:
        dist = "no &mdash; the calibration has no distortion terms"
    size = f"{img.get('width', '?')} &times; {img.get('height', '?')} px"
    rows = [
        (
            "Photo",
            f"{esc(os.path.basename(str(img.get('path') or '')) or '(in memory)')} ({size}, "
            f"EXIF orientation {esc(img.get('exif_orientation', 1))}, {esc(report.get('frame', 'raw'))} frame)",
        ),
        ("Control points file", esc(report.get("points_file"))),
        (
            "Camera",
            f"{esc(cam.get('name') or (getattr(camera, 'name', '') if camera else 'none'))}"
            f" &mdash; {'calibrated' if cam.get('calibrated', camera is not None) else 'not calibrated'}"
            + (f"<br><small>{esc(cam.get('note'))}</small>" if cam.get("note") else ""),
        ),
        ("Lens distortion corrected", dist),
        (
            "Points",
            f"{esc(report.get('n_control', len(report.get('control') or [])))} control, "
            f"{esc(report.get('n_check', len(report.get('check') or [])))} check, "
            f"{len(report.get('dropped') or [])} dropped",
        ),
        _transform_row(report),
        ("RMSE control points", mm_html(report.get("rmse_control_m"))),
        (
            "RMSE check points",
            mm_html(report.get("rmse_check_m"))
            if report.get("rmse_check_m") is not None
            else "&mdash; (no check points)",
        ),
        (
            f"CE90 (circular error 90 %, 1.5175 &times; RMSE<sub>r</sub>{_basis(report, 'ce90_m', 1.5175)})",
            mm_html(report.get("ce90_m")),
        ),
        (
            f"NSSDA horizontal accuracy at 95 % (1.7308 &times; RMSE<sub>r</sub>{_basis(report, 'nssda95_m', 1.7308)})",
            mm_html(report.get("nssda95_m")),
        ),
    ]
    if scale:
        rows.append(
            (
                "Drawing scale",
                f"1:{float(scale.get('denominator', float('nan'))):g}, graphical error "
                f"{mm_html(scale.get('graphical_error_m'))}, design GSD {mm_html(scale.get('design_gsd_m'))}",
            )
        )
    rows.append(("Tolerance", f"{mm_html(report.get('tolerance_m'))} &mdash; {esc(report.get('tolerance_rule'))}"))
    if raster:
        ext = raster.get("extent") or []
        rows.append(
            (
                "Rectified raster",
                f"{esc(os.path.basename(str(raster.get('path', ''))))}: "
                f"{esc(raster.get('width'))} &times; {esc(raster.get('height'))} px at GSD "
                f"{mm_html(raster.get('gsd_m'), digits=3)}, extent "
                + ", ".join(num_html(v, 3) for v in ext)
                + " m"
                + (f", {esc(report.get('interpolation'))} interpolation" if report.get("interpolation") else ""),
            )
        )
    if gsd_summary and gsd_summary.get("share_meeting_design") is not None:
        rows.append(
            (
                "Photo resolution (GSD map)",
                f"{100 * gsd_summary['share_meeting_design']:.1f} % of the seen facade meets the design GSD",
            )
        )
    spec = report.get("specification") or {}
    if spec:
        notes = "".join(f"<br>{esc(n)}" for n in spec.get("notes") or ())
        rows.append(("Specification", f"{esc(spec.get('title'))}: {esc(spec.get('text'))}{notes}"))
    cls, text = verdict_banner(report, points)
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    res = report.get("resolution")  # stated as plainly as the geometry's verdict
    res_banner = (
        f'<div class="verdict {"pass" if res["sufficient"] else "fail"}" id="resolution">'
        f"{esc(res['text'][0].upper() + res['text'][1:])}</div>"
        if res
        else ""
    )
    if res:
        for head in ("PASS", "FAIL", "NOT VERIFIABLE"):
            text = text.replace(f"{head} &mdash;", f"{head} for geometry &mdash;")
    return (
        f'<section id="summary"><div class="verdict {cls}" id="verdict">{text}'
        f"<span>{_compared(report)}</span></div>{res_banner}"
        f'<h2>Summary</h2><table class="kv">{body}</table></section>'
    )


def _compared(report: dict) -> str:
    """The banner's small print: the tolerance, or for a named specification its statistic against its threshold."""
    spec = report.get("specification") or {}
    if spec.get("name") in (None, "egr"):
        return f"tolerance {mm_html(report.get('tolerance_m'))}"
    return f"{esc(spec.get('statistic_text'))} {mm_html(spec.get('value_m'))} / {mm_html(spec.get('threshold_m'))}"


def verdict_banner(report: dict, points) -> tuple[str, str]:
    """(CSS class, HTML text) of the verdict banner: what was met, or why there is no verdict."""
    verdict = str(report.get("verdict", "")).lower()
    spec = report.get("specification") or {}
    named = spec.get("name") not in (None, "egr")
    what = esc(spec.get("title")) if named else "the tolerance"
    if verdict == "pass":
        return "pass", f"PASS &mdash; the facade meets {what}"
    if verdict == "not verifiable":
        n = spec.get("n_check", report.get("n_check"))
        return "unknown", (
            f"NOT VERIFIABLE &mdash; {esc(n)} check point{'s' if n != 1 else ''}; "
            f"{what} needs at least {esc(spec.get('min_check', 3))}"
        )
    if verdict == "none":
        return "unknown", "NO VERDICT &mdash; no tolerance (give the drawing scale)"
    n_fail = sum(1 for p in points if p.verdict == "fail")
    if named and spec.get("statistic") != "max":
        return "fail", f"FAIL &mdash; the {esc(spec.get('statistic_text'))} of the check points exceeds {what}"
    if n_fail:
        return "fail", f"FAIL &mdash; {n_fail} point{'s exceed' if n_fail != 1 else ' exceeds'} {what}"
    return "fail", f"FAIL &mdash; the facade does not meet {what}"


def _table(head: list[str], rows: list[list[str]], classes: list[str] | None = None) -> str:
    """A data table; cells are already escaped / formatted."""
    classes = classes or [""] * len(rows)
    return (
        '<table class="data"><tr>'
        + "".join(f"<th>{h}</th>" for h in head)
        + "</tr>"
        + "".join(f'<tr class="{c}">' + "".join(f"<td>{x}</td>" for x in r) + "</tr>" for r, c in zip(rows, classes))
        + "</table>"
    )


def _observations(report: dict) -> list[dict]:
    """The real observations of a rectification from lines (``geometric.observations``), [] otherwise."""
    return list((report.get("geometric") or {}).get("observations") or [])


def _observations_table(report: dict) -> str:
    """The lines and scale of a rectification from lines with their residuals on the facade, and
    the redundancy of that fit (its control points are virtual: zero residuals by construction)."""
    geo = report["geometric"]
    mm = functools.partial(millimetres, digits=2, missing="&mdash;")
    rows = [
        [
            esc(o.get("kind")),
            esc(o.get("id")),
            esc(o.get("direction") or ""),
            mm(o.get("residual")),
            num_html(o["angle_deg"], 3) if "angle_deg" in o else "",
            num_html(o.get("length_m", o.get("measured_m")), 3) if ("length_m" in o or "measured_m" in o) else "",
        ]
        for o in geo["observations"]
    ]
    by = geo.get("redundancy_by") or {}
    note = (
        f"Redundancy of the geometric fit {esc(geo.get('redundancy'))} (lines {esc(by.get('lines'))}, scale "
        f"{esc(by.get('scale'))}). A line's residual is the offset across it between its ends after rectification; "
        "a distance's is its rectified minus its measured length; a corner's its distance from the fitted rectangle."
    )
    return f'<h3 id="observations">Observations of the geometric fit</h3><p class="note">{note}</p>' + _table(
        ["kind", "id", "direction", "residual (mm)", "angle (&deg;)", "length (m)"], rows
    )


def _points_table(report: dict, points: list) -> str:
    rows, classes = [], []
    observed = bool(_observations(report))
    shown = shown_points(points)
    pts = shown.points
    by_photo = any(p.photo is not None for p in pts)  # a mosaic: say which photo each point is on
    mm = functools.partial(millimetres, digits=2, missing="&mdash;")
    for p in pts:
        rows.append(
            [esc(p.id)]
            + ([esc(p.photo)] if by_photo else [])
            + [
                p.role,
                num_html(p.pixel[0], 2),
                num_html(p.pixel[1], 2),
                num_html(p.X, 4),
                num_html(p.Y, 4),
                mm(p.residual[0]),
                mm(p.residual[1]),
                mm(p.residual_m),
                mm(p.loo_residual_m),
                "yes" if p.outlier else "",
                esc(p.verdict),
            ]
        )
        classes.append("fail" if p.verdict == "fail" else "")
    out = [
        '<section id="points"><h2>Points</h2>',
        _observations_table(report) if observed else "",
        f'<p class="note" id="points-cap">{esc(cap_note(shown))}</p>' if shown.capped else "",
        _table(
            ["id"]
            + (["photo"] if by_photo else [])
            + [
                "role",
                "x (px)",
                "y (px)",
                "X (m)",
                "Y (m)",
                "v<sub>X</sub> (mm)",
                "v<sub>Y</sub> (mm)",
                "|v| (mm)",
                "LOO (mm)",
                "outlier",
                "verdict",
            ],
            rows,
            classes,
        ),
    ]
    if report.get("dropped"):
        out += [
            "<h3>Dropped points</h3>",
            _table(["id", "reason"], [[esc(d.get("id")), esc(d.get("reason"))] for d in report["dropped"]]),
        ]
    if report.get("located"):
        sig = lambda v: num_html(v * 1000, 2) if _finite(v) else "&mdash;"  # noqa: E731
        out += [
            "<h3>Located points</h3>",
            _table(
                ["id", "x (px)", "y (px)", "X (m)", "Y (m)", "&sigma;<sub>X</sub> (mm)", "&sigma;<sub>Y</sub> (mm)"],
                [
                    [
                        esc(p.get("id")),
                        num_html(p.get("x_px"), 2),
                        num_html(p.get("y_px"), 2),
                        num_html(p.get("X"), 4),
                        num_html(p.get("Y"), 4),
                        sig(p.get("sigma_X")),
                        sig(p.get("sigma_Y")),
                    ]
                    for p in report["located"]
                ],
            ),
        ]
    return "".join(out) + "</section>"


def _warnings(report: dict) -> str:
    ws = report.get("warnings") or []
    items = "".join(f"<li>{esc(w)}</li>" for w in ws) or "<li class='none'>No warnings.</li>"
    return f'<section id="warnings"><h2>Warnings</h2><ul class="warn">{items}</ul></section>'


_CSS = """
*{box-sizing:border-box}body{margin:0;background:#eef0f3;color:#1f2933;
font:14px/1.5 "Segoe UI",system-ui,-apple-system,Roboto,"DejaVu Sans","Helvetica Neue",Arial,sans-serif}
main{max-width:1120px;margin:24px auto;background:#fff;padding:28px 44px 36px;box-shadow:0 1px 4px rgba(0,0,0,.12)}
header{border-bottom:3px solid #1f2933;padding-bottom:10px;margin-bottom:6px}
h1{font-size:24px;margin:0 0 2px}h2{font-size:18px;margin:30px 0 10px;padding-bottom:4px;border-bottom:1px solid #d5dae1}
h3{font-size:15px;margin:18px 0 6px}.meta{color:#52606d;font-size:12.5px}
nav{font-size:12.5px;margin:8px 0 0}nav a{color:#1d4ed8;text-decoration:none;margin-right:14px}
.verdict{display:flex;justify-content:space-between;align-items:center;color:#fff;font-size:22px;font-weight:700;
padding:14px 20px;border-radius:6px;margin:18px 0 0;letter-spacing:.02em}.verdict span{font-size:14px;font-weight:500}
.verdict.pass{background:#15803d}.verdict.fail{background:#b91c1c}.verdict.unknown{background:#b45309}
table{border-collapse:collapse;width:100%}table.kv th{text-align:left;font-weight:600;color:#3e4c59;width:38%;
padding:5px 10px 5px 0;vertical-align:top}table.kv td{padding:5px 0}table.kv tr{border-bottom:1px solid #edf0f3}
table.data{font-size:12.5px;font-variant-numeric:tabular-nums}table.data th{background:#f1f4f7;text-align:right;
padding:5px 7px;border-bottom:2px solid #cbd2d9;white-space:nowrap}table.data td{text-align:right;padding:3px 7px;
border-bottom:1px solid #edf0f3}table.data td:first-child,table.data th:first-child,table.data td:nth-child(2),table.data th:nth-child(2){text-align:left}
table.data tr.fail td{background:#fdecec}table.data tr.fail td:last-child{color:#b91c1c;font-weight:700}
figure{margin:0}figcaption{color:#52606d;font-size:12.5px;margin-top:6px}svg{display:block;max-width:100%;height:auto}
svg.photo{width:100%;background:#222}
.gsdrow{display:flex;gap:12px;align-items:flex-start}.gsdrow svg.framed{flex:0 1 auto;min-width:0}
svg.legend{flex:0 0 150px;width:150px}
.pt{vector-effect:non-scaling-stroke;stroke-width:1.5px;stroke:#fff}.pt.control{fill:#1d4ed8}
.pt.check{fill:#f97316}.resvec{vector-effect:non-scaling-stroke;stroke-width:2.5px}
.outlier{fill:none;stroke:#dc2626;stroke-width:2.5px;stroke-dasharray:5 3;vector-effect:non-scaling-stroke}
.labels text{fill:#fff;paint-order:stroke;stroke:#000;stroke-width:3px;stroke-linejoin:round;font-weight:600;
vector-effect:non-scaling-stroke}.labels text.bad{fill:#fecaca}
.key svg{display:inline;vertical-align:-2px}.plot{fill:#fbfcfd;stroke:#9aa5b1}.grid{stroke:#e4e7eb}
.tick{font-size:11px;fill:#52606d}.axis{font-size:12px;fill:#1f2933}
.bar.control{fill:#1d4ed8}.bar.check{fill:#ea7a1e}.bar.fail{stroke:#b91c1c;stroke-width:2}.loo{fill:#111}
.tol{stroke:#b91c1c;stroke-width:2;stroke-dasharray:7 4}.tolt{fill:#b91c1c;font-size:12px;font-weight:600}.halo{paint-order:stroke;stroke:#fff;stroke-width:4px;stroke-linejoin:round}
text.bad,b.bad{fill:#b91c1c;color:#b91c1c;font-weight:700}.curve{fill:none;stroke:#1d4ed8;stroke-width:2.2}
.zero{stroke:#7b8794;stroke-width:1}.frame{fill:none;stroke:#3e4c59}.tk{stroke:#3e4c59}
.sbbg{fill:rgba(255,255,255,.85)}.sbt{font-size:12px;font-weight:600}.framed .pt{stroke-width:1px}
.design{stroke:#111;stroke-width:2}.designt{font-size:11px;font-weight:700}
.sw{display:inline-block;width:11px;height:11px;vertical-align:-1px;border-radius:2px}.sw.fail{border:2px solid #b91c1c}
.note{background:#f7f8fa;border-left:4px solid #9aa5b1;padding:8px 12px}ul.warn li{margin:3px 0}
ul.warn li.none{color:#52606d;list-style:none;margin-left:-20px}
footer{margin-top:30px;color:#7b8794;font-size:11.5px;border-top:1px solid #d5dae1;padding-top:8px}
@media print{body{background:#fff}main{box-shadow:none;margin:0;max-width:none;padding:0}
section{break-inside:avoid}nav{display:none}}
"""


def render_report_html(
    report: dict,
    *,
    photo: np.ndarray | None = None,
    camera=None,
    rectified=None,
    gsd=None,
    title: str | None = None,
    extra_sections=(),
) -> str:
    """The report page as a string (see :func:`write_report_html`)."""
    img = report.get("image") or {}
    name = title or os.path.splitext(os.path.basename(str(img.get("path") or report.get("points_file") or "")))[0]
    all_points = _points(report)  # parsed once: a report may hold 100 000 points
    points = all_points
    if _observations(report):  # a line fit's control points are virtual (|v| = 0 by construction): not shown
        points = [p for p in points if p.role != "control"]
    photo_html = photo_section(report, points, photo, camera)
    gsd_html, gsd_summary = gsd_section(gsd, report, None if rectified is None else rectified[1])
    nav = "".join(
        f'<a href="#{k}">{v}</a>'
        for k, v in (
            ("summary", "Summary"),
            ("photo", "Photo"),
            ("residuals", "Residuals"),
            ("distortion", "Distortion"),
            ("rectified", "Rectified"),
            ("gsd", "GSD map"),
            *((a, t) for a, t, _ in extra_sections),
            ("points", "Points"),
            ("warnings", "Warnings"),
        )
    )
    created = report.get("created") or time.strftime("%Y-%m-%dT%H:%M:%S")
    return "".join(
        [
            '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>Rectification report &ndash; {esc(name)}</title><style>{_CSS}</style></head><body><main>",
            f'<header><h1>Rectification report &ndash; {esc(name)}</h1><div class="meta">rectify '
            f"{esc(report.get('rectify_version', __version__))} &middot; {esc(created)} &middot; facade plane "
            f"coordinates X right, Y up, metres</div><nav>{nav}</nav></header>",
            _summary(report, all_points, camera, gsd_summary),
            photo_html,
            _residual_chart(report, points),
            _distortion(camera),
            rectified_section(report, points, rectified),
            gsd_html,
            *(h for _, _, h in extra_sections),
            _points_table(report, points),
            _warnings(report),
            f"<footer>Written by rectify {esc(__version__)}. Residuals are computed &minus; given facade coordinates. "
            f"CE90 and NSSDA figures assume circular normal errors (NSSDA, FGDC-STD-007.3-1998).</footer>",
            "</main></body></html>\n",
        ]
    )


def write_report_html(
    path,
    report: dict,
    *,
    photo: np.ndarray | None = None,
    camera=None,
    rectified=None,
    gsd=None,
    title: str | None = None,
    extra_sections=(),
) -> str:
    """Write the self-contained HTML report; return the path.

    Parameters
    ----------
    path : str or PathLike -- the ``.html`` file, written atomically.
    report : dict -- the solve report (schema in the shared spec); missing keys show as dashes.
    photo : (H, W[, 3]) uint8/uint16 BGR -- the raw photo at full size (reduced here), or None.
    camera : BrownCamera or None -- lens model used for the residual-vector projection and the
        distortion curve; None means no distortion correction.
    rectified : (data (h, w[, 3]), valid (h, w) bool or None[, grid]) or None -- the output raster;
        its extent comes from ``report["raster"]["extent"]`` (else from the optional grid).
    gsd : GsdMap or None -- from :func:`rectify.gsd_map.gsd_map`.
    title : heading; default the photo's file stem.
    extra_sections : (anchor, nav title, ``<section id=anchor>`` html) tuples inserted before
        the points table (the mosaic's contribution map, for one).
    """
    return write_text_atomic(
        path,
        render_report_html(
            report, photo=photo, camera=camera, rectified=rectified, gsd=gsd, title=title, extra_sections=extra_sections
        ),
    )
