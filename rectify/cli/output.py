"""Readable terminal output of a solve report (the report dict of rectify.solve)."""
from __future__ import annotations

import functools

import click

from rectify.writers.numbers import millimetres


_mm = functools.partial(millimetres, width=6)


def print_solution(r: dict) -> None:
    """Print the residual table, the statistics and the verdict of a solve report."""
    echo = click.echo
    cam = r["camera"]
    echo(f"points  {r['points_file']}  ({r['n_control']} control, {r['n_check']} check)")
    echo(f"camera  {cam['name'] or '-'}: {cam['note']}")
    echo("")
    echo(f"{'id':<12} {'role':<8} {'vX mm':>7} {'vY mm':>7} {'|v| mm':>7} {'LOO mm':>7}  flag")
    for e in r["control"]:
        flag = "OUTLIER" if e["outlier"] else ""
        if e["verdict"] == "fail":
            flag = (flag + " over tolerance").strip()
        echo(f"{e['id']:<12} {'control':<8} {_mm(e['residual_x_m']):>7} {_mm(e['residual_y_m']):>7} "
             f"{_mm(e['residual_m']):>7} {_mm(e['loo_residual_m']):>7}  {flag}")
    for e in r["dropped"]:
        echo(f"{e['id']:<12} {'dropped':<8} {'':>7} {'':>7} {'':>7} {_mm(e['loo_residual_m']):>7}  blunder")
    for e in r["check"]:
        flag = "over tolerance" if e["verdict"] == "fail" else ""
        echo(f"{e['id']:<12} {'check':<8} {_mm(e['residual_x_m']):>7} {_mm(e['residual_y_m']):>7} "
             f"{_mm(e['residual_m']):>7} {'':>7}  {flag}")
    echo("")
    s0 = r["sigma0_m"]
    echo(f"redundancy {r['redundancy']}, sigma0 {_mm(s0).strip()} mm")
    line = f"RMSE control {_mm(r['rmse_control_m']).strip()} mm"
    if r["rmse_check_m"] is not None:
        line += f", check {_mm(r['rmse_check_m']).strip()} mm"
    echo(line)
    echo(f"CE90 {_mm(r['ce90_m']).strip()} mm, NSSDA 95 % {_mm(r['nssda95_m']).strip()} mm "
         f"(from {r['accuracy_from']} points, assuming circular normal errors)")
    for loc in r["located"]:
        if loc["X"] is None:
            echo(f"located {loc['id']}: not on the facade ({loc.get('note', '')})")
            continue
        sx = "-" if loc["sigma_X"] is None else f"{loc['sigma_X'] * 1e3:.1f}"
        sy = "-" if loc["sigma_Y"] is None else f"{loc['sigma_Y'] * 1e3:.1f}"
        echo(f"located {loc['id']}: X {loc['X']:.4f} m, Y {loc['Y']:.4f} m (sigma {sx} / {sy} mm)")
    for w in r["warnings"] + r.get("notes", []):
        echo(f"warning: {w}", err=True)
    if r["verdict"] == "none":
        echo("verdict: none (no tolerance: give --scale 1:N or --tolerance as a length)")
    else:
        echo(f"verdict: {r['verdict'].upper()} (tolerance {r['tolerance_rule']})")
