"""The project report page (``OUTDIR/project.report.html``): one row per facade, links to
the facade reports and, when the 3D model was built, its preview picture."""

from __future__ import annotations

import base64
import functools
import html
import os

from rectify.writers.numbers import millimetres

_mm = functools.partial(millimetres, missing="&ndash;")


def _model_preview_html(files, out_dir: str | None) -> str:
    """The 3D model's preview picture, embedded (the page stays one self-contained file)."""
    name = next((f for f in files if f.endswith(".preview.png")), None)
    if name is None or out_dir is None or not os.path.isfile(os.path.join(out_dir, name)):
        return ""
    with open(os.path.join(out_dir, name), "rb") as fh:
        data = base64.b64encode(fh.read()).decode("ascii")
    return (
        f'<figure><img alt="3D model preview" style="max-width:100%" src="data:image/png;base64,{data}">'
        "<figcaption>The textured 3D model (preview)</figcaption></figure>"
    )


def render_project_html(report: dict, out_dir: str | None = None) -> str:
    """A self-contained HTML page: the project table with links to the facade reports and,
    when the 3D model was built, its preview picture (read from ``out_dir``)."""
    esc = lambda v: html.escape("" if v is None else str(v), quote=True)  # noqa: E731
    head = (
        "Facade",
        "Status",
        "Photos",
        "Control",
        "Check",
        "RMSE control mm",
        "RMSE check mm",
        "Tolerance mm",
        "Verdict",
        "GSD mm",
        "Meets design GSD",
        "Auto targets",
        "Report",
    )
    body = []
    for row in report["facades"]:
        share = row["share_meeting_design"]
        link = f'<a href="{esc(row["report_html"])}">report</a>' if row["report_html"] else ""
        if row["report_json"]:
            link += f' &middot; <a href="{esc(row["report_json"])}">json</a>'
        cells = [
            esc(row["id"]) + (" (mosaic)" if row["mosaic"] else ""),
            esc(row["status"]),
            str(row["photos"]),
            esc(row["n_control"]),
            esc(row["n_check"]),
            _mm(row["rmse_control_m"]),
            _mm(row["rmse_check_m"]),
            _mm(row["tolerance_m"]),
            esc(row["verdict"] or ""),
            _mm(row["gsd_m"]),
            "&ndash;" if share is None else f"{100 * share:.0f} %",
            "&ndash;" if row.get("targets_auto") is None else str(row["targets_auto"]),
            link,
        ]
        cls = "failed" if row["status"] == "failed" else ("fail" if row["verdict"] == "fail" else "")
        body.append(f'<tr class="{cls}">' + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
        if row["error"]:
            body.append(f'<tr class="failed"><td></td><td colspan="{len(head) - 1}">{esc(row["error"])}</td></tr>')
    s, p, m = report["summary"], report["project"], report.get("model") or {}
    model = (
        ""
        if m.get("status") in (None, "none")
        else (
            f"<p>3D model: {esc(m['status'])} {esc(m.get('note') or m.get('error') or '')} "
            + " ".join(f'<a href="{esc(f)}">{esc(f)}</a>' for f in m.get("files", []))
            + "</p>"
            + _model_preview_html(m.get("files", []), out_dir)
        )
    )
    notes = "".join(f"<li>{esc(n)}</li>" for n in report.get("notes", []))
    return "".join(
        [
            '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
            f"<title>Project report &ndash; {esc(p['name'])}</title><style>",
            "body{font:14px system-ui,sans-serif;margin:24px;color:#1f2933}table{border-collapse:collapse}",
            "th,td{padding:4px 8px;border-bottom:1px solid #e4e7eb;text-align:right}th{background:#f1f4f7}",
            "td:first-child,td:nth-child(2),th:first-child{text-align:left}tr.fail td{background:#fdecec}",
            "tr.failed td{background:#fde2e2;color:#8a1c1c}.meta{color:#52606d}</style></head><body>",
            f"<h1>Project report &ndash; {esc(p['name'])}</h1>",
            f'<p class="meta">rectify {esc(report["rectify_version"])} &middot; {esc(report["created"])} &middot; '
            f"{esc(p['file'])} &middot; scale {esc(p['scale']) if p['scale'] else '&ndash;'} &middot; "
            f"tolerance {esc(p['tolerance'])}"
            + (f" &middot; specification {esc(p['spec'])}" if p.get("spec") not in (None, "egr") else "")
            + "</p>",
            f"<p>{s['facades']} facades: {s['ok']} rectified, {s['skipped']} up to date, {s['failed']} failed; "
            f"verdict pass {s['pass']}, fail {s['fail']}"
            + (f", not verifiable {s['not_verifiable']}" if s.get("not_verifiable") else "")
            + ".</p>",
            "<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>",
            "".join(body),
            "</table>",
            model,
            f"<ul>{notes}</ul>" if notes else "",
            "</body></html>\n",
        ]
    )
