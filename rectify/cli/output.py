"""Readable terminal output of a solve report (the report dict of rectify.solution)."""

from __future__ import annotations

import functools
import heapq
import sys
from typing import Literal

import click

from rectify.spatial.relief import summary_line
from rectify.writers.numbers import millimetres

_mm = functools.partial(millimetres, width=6)


class _NoBar:
    """What a disabled tqdm bar does: counts, draws nothing."""

    n, total = 0, None

    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc) -> Literal[False]:
        return False

    def update(self, k: int = 1) -> None:
        self.n += k

    def set_postfix_str(self, *args, **kwargs) -> None:
        pass


def progress_bar(*, disable: bool | None = None, **kwargs):
    """A tqdm progress bar on a terminal (``disable=None``: only when stderr is one, as tqdm
    decides), else a stand-in that draws nothing; tqdm is imported only for a real bar
    (its import reads package metadata: ~60 ms of every run otherwise)."""
    if disable or (disable is None and not sys.stderr.isatty()):
        return _NoBar()
    from tqdm import tqdm  # third-party, ~60 ms: only when a bar is drawn

    return tqdm(disable=disable, **kwargs)


#: Up to this many points, the table lists every point (control, dropped, check); above it,
#: a summary and the :data:`WORST_LISTED` largest residuals (the JSON report has them all).
FULL_TABLE_MAX = 100
WORST_LISTED = 20


def _px(e: dict) -> str:
    """The ``|v| px`` cell of a resection's table (its observations are photo pixels)."""
    v = e.get("residual_px")
    return f" {'' if v is None else f'{v:.2f}':>7}"


def _control_row(e: dict, px: bool = False) -> str:
    flag = "OUTLIER" if e["outlier"] else ""
    if e["verdict"] == "fail":
        flag = (flag + " over tolerance").strip()
    return (
        f"{e['id']:<12} {'control':<8} {_mm(e['residual_x_m']):>7} {_mm(e['residual_y_m']):>7} "
        f"{_mm(e['residual_m']):>7}{_px(e) if px else ''} {_mm(e['loo_residual_m']):>7}  {flag}"
    )


def _dropped_row(e: dict, px: bool = False) -> str:
    cells = f"{'':>7} {'':>7} {'':>7}" + (f" {'':>7}" if px else "")
    return f"{e['id']:<12} {'dropped':<8} {cells} {_mm(e['loo_residual_m']):>7}  blunder"


def _check_row(e: dict, px: bool = False) -> str:
    flag = "over tolerance" if e["verdict"] == "fail" else ""
    return (
        f"{e['id']:<12} {'check':<8} {_mm(e['residual_x_m']):>7} {_mm(e['residual_y_m']):>7} "
        f"{_mm(e['residual_m']):>7}{_px(e) if px else ''} {'':>7}  {flag}"
    )


_ROWS = {"control": _control_row, "dropped": _dropped_row, "check": _check_row}


def _size(e: dict, role: str) -> float:
    """How large a point's error is, for ranking: |v|, or for a dropped point its
    leave-one-out residual (it has no residual in the final fit)."""
    x = e["loo_residual_m"] if role == "dropped" else e["residual_m"]
    return float("-inf") if x is None else x


def point_table(r: dict) -> list[str]:
    """The lines of the residual table: every point (control, dropped, check) when there are
    at most :data:`FULL_TABLE_MAX`, else a summary line, the :data:`WORST_LISTED` largest
    residuals (largest first) and a line saying how many more the JSON report lists."""
    roles = ("control", "dropped", "check")
    px = r.get("model") == "resection"  # a resection's residuals in photo pixels too
    header = (
        f"{'id':<12} {'role':<8} {'vX mm':>7} {'vY mm':>7} {'|v| mm':>7}"
        + (f" {'|v| px':>7}" if px else "")
        + f" {'LOO mm':>7}  flag"
    )
    n = sum(len(r[role]) for role in roles)
    if n <= FULL_TABLE_MAX:
        return [header] + [_ROWS[role](e, px) for role in roles for e in r[role]]
    worst = heapq.nlargest(
        WORST_LISTED, ((_size(e, role), role, e) for role in roles for e in r[role]), key=lambda t: t[0]
    )
    over = sum(1 for role in ("control", "check") for e in r[role] if e["verdict"] == "fail")
    flagged = sum(1 for e in r["control"] if e["outlier"])
    summary = (
        f"{n:,} points: {over:,} over tolerance, {flagged:,} flagged OUTLIER, {len(r['dropped']):,} dropped; "
        f"the {len(worst)} largest residuals:"
    )
    more = f"... {n - len(worst):,} more points in the JSON report (--json REPORT.json)"
    return [summary, header] + [_ROWS[role](e, px) for _, role, e in worst] + [more]


def observation_table(geo: dict) -> list[str]:
    """The lines of the observation table of a rectification from lines (the report's
    ``geometric`` section): each line's offset across it after rectification (and its angle),
    each distance's rectified minus measured length, each rectangle corner's misfit."""
    out = [f"{'id':<12} {'kind':<8} {'v mm':>7} {'deg':>7} {'len m':>7}"]
    for o in geo["observations"]:
        kind = f"line {o['direction']}" if o["kind"] == "line" else o["kind"]
        deg = f"{o['angle_deg']:.3f}" if "angle_deg" in o else ""
        length = o.get("length_m", o.get("measured_m"))
        out.append(
            f"{o['id']:<12} {kind:<8} {_mm(o['residual']):>7} {deg:>7} {'' if length is None else f'{length:.3f}':>7}"
        )
    return out


def _print_fit(r: dict) -> None:
    """The residual table and the fit's redundancy, sigma0 and RMSE: of the points, or for a
    rectification from lines of its observations (its control points are virtual, exact by
    construction) and its check points."""
    echo = click.echo
    geo = r.get("geometric") or {}
    if not geo.get("observations"):
        echo("\n".join(point_table(r)))
        echo("")
        if r.get("sigma0_px") is not None:  # a resection: sigma0 is in pixels, and its facade-metre figure
            echo(
                f"redundancy {r['redundancy']}, sigma0 {r['sigma0_px']:.3f} px "
                f"({_mm(r['sigma0_m']).strip()} mm on the facade)"
            )
        else:
            echo(f"redundancy {r['redundancy']}, sigma0 {_mm(r['sigma0_m']).strip()} mm")
        line = f"RMSE control {_mm(r['rmse_control_m']).strip()} mm"
        if r["rmse_check_m"] is not None:
            line += f", check {_mm(r['rmse_check_m']).strip()} mm"
        echo(line)
        return
    echo("\n".join(observation_table(geo)))
    if r["check"]:
        echo("")
        echo("\n".join(point_table(dict(r, control=[], dropped=[]))))
    echo("")
    by = geo.get("redundancy_by") or {}
    s = geo.get("sigma_px_estimated")
    sigma = "" if s is None else f", marking sigma {s:.2f} px (stated {geo['sigma_px']:g} px)"
    echo(f"redundancy {geo['redundancy']} (lines {by.get('lines')}, scale {by.get('scale')}){sigma}")
    if r["rmse_check_m"] is not None:
        echo(f"RMSE check {_mm(r['rmse_check_m']).strip()} mm")


def _plane_line(plane: dict, r: dict) -> str:
    """Which points defined the facade plane, and the control points off it (a report's ``plane``)."""
    ids = set(plane["defined_by"])
    off = [e["id"] for e in r["control"] if e["id"] not in ids and e.get("out_of_plane_m") is not None]
    how = "given by --plane" if plane.get("method") == "given" else plane.get("method", "fit")
    line = f"plane: {how}, from {', '.join(plane['defined_by'])}"
    return line + (f"; control points off it, not in the plane fit: {', '.join(off)}" if off else "")


#: The ``model`` line above the residual table.
_MODELS = {
    "homography": "homography: the 8-parameter projective transform of the facade plane",
    "resection": "resection: the camera resected on the 3D control; every figure below is the resection's, "
    "the photo-plane is its wall plane K [r1 r2 t]",
}


def print_solution(r: dict) -> None:
    """Print the residual table (:func:`point_table`, or :func:`observation_table` for a
    rectification from lines), the statistics and the verdict of a solve report."""
    echo = click.echo
    cam = r["camera"]
    obs = (r.get("geometric") or {}).get("observations")
    if obs:  # a fit from lines: its control points are virtual, say what was observed
        n_lines = sum(o["kind"] == "line" for o in obs)
        echo(f"lines   {r['points_file']}  ({n_lines} lines, {len(obs) - n_lines} scale, {r['n_check']} check)")
    else:
        echo(f"points  {r['points_file']}  ({r['n_control']} control, {r['n_check']} check)")
    echo(f"camera  {cam['name'] or '-'}: {cam['note']}")
    if r.get("model"):
        echo(f"model   {_MODELS.get(r['model'], r['model'])}")
    echo("")
    _print_fit(r)
    echo(
        f"CE90 {_mm(r['ce90_m']).strip()} mm, NSSDA 95 % {_mm(r['nssda95_m']).strip()} mm "
        f"(from {r['accuracy_from']} points, assuming circular normal errors)"
    )
    for loc in r["located"]:
        if loc["X"] is None:
            echo(f"located {loc['id']}: not on the facade ({loc.get('note', '')})")
            continue
        sx = "-" if loc["sigma_X"] is None else f"{loc['sigma_X'] * 1e3:.1f}"
        sy = "-" if loc["sigma_Y"] is None else f"{loc['sigma_Y'] * 1e3:.1f}"
        at = f" at depth {loc['depth_m']:+.3f} m" if loc.get("depth_m") else ""
        echo(f"located {loc['id']}{at}: X {loc['X']:.4f} m, Y {loc['Y']:.4f} m (sigma {sx} / {sy} mm)")
    plane = r.get("plane")
    if plane and plane.get("defined_by"):
        echo(_plane_line(plane, r))
    if r.get("resection"):
        s = r["resection"]
        if "resection" in s:
            h, k = s["homography"]["rmse_check_m"], s["resection"]["rmse_check_m"]
            echo(
                f"3D control: {s['used']} used; check RMSE homography {_mm(h).strip()} mm, "
                f"resection {_mm(k).strip()} mm"
                + (" (the homography's only for comparison)" if s["used"] == "resection" else "")
            )
    if r.get("relief"):
        echo(summary_line(r["relief"]))
    for w in r["warnings"] + r.get("notes", []):
        echo(f"warning: {w}", err=True)
    echo(verdict_line(r))


def verdict_line(r: dict) -> str:
    """The verdict, with the statistic compared and its threshold (the report's ``specification``)."""
    if r["verdict"] == "none":
        return "verdict: none (no tolerance: give --scale 1:N or --tolerance as a length)"
    res = r.get("resolution")  # with a raster: does the photo resolve the drawing scale?
    geometry = " for geometry" if res else ""
    spec = r.get("specification") or {}
    said = spec.get("text") or f"tolerance {r['tolerance_rule']}"  # a report read back from an older run
    return f"verdict: {r['verdict'].upper()}{geometry} ({said})" + (f"; {res['text']}" if res else "")
