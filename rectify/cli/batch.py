"""``rectify batch``: rectify every facade of a project file, in parallel, skipping what is up to date."""

from __future__ import annotations

import importlib.util
import sys

import click

from rectify.batch.project import load_project
from rectify.batch.runner import COVER_FILE, DASK_MISSING, run_project
from rectify.cli.options import force_option
from rectify.cli.output import progress_bar
from rectify.errors import SettingsError
from rectify.writers.numbers import millimetres


def print_summary(run) -> None:
    """The project table: one line per facade, then the errors of failed facades."""
    echo = click.echo
    rows = run.report["facades"]
    width = max([6] + [len(r["id"]) for r in rows])
    vw = max([7] + [len(r["verdict"] or "") for r in rows])  # "not verifiable" widens the column
    echo(
        f"{'facade':<{width}}  {'status':<7} {'photos':>6} {'ctl/chk':>8} {'RMSE ctl':>9} {'RMSE chk':>9} "
        f"{'tol mm':>7} {'verdict':<{vw}} {'GSD met':>7}"
    )
    for r in rows:
        pts = "-" if r["n_control"] is None else f"{r['n_control']}/{r['n_check']}"
        share = "-" if r["share_meeting_design"] is None else f"{100 * r['share_meeting_design']:.0f} %"
        echo(
            f"{r['id']:<{width}}  {r['status']:<7} {r['photos']:>6} {pts:>8} {millimetres(r['rmse_control_m']):>9} "
            f"{millimetres(r['rmse_check_m']):>9} {millimetres(r['tolerance_m']):>7} {r['verdict'] or '-':<{vw}} {share:>7}"
        )
    named: dict[str, list[str]] = {}
    for r in rows:
        if r.get("specification") not in (None, "egr"):
            named.setdefault(r["specification"], []).append(r["id"])
    for name, ids in named.items():
        echo(f"specification {name}: {', '.join(ids)}")
    for r in rows:
        if r["error"]:
            echo(f"rectify: error: facade {r['id']}: {r['error']}", err=True)
    model = run.model
    if model.get("status") not in (None, "none"):
        text = model.get("error") or model.get("note") or ""
        if model.get("files"):
            text = (text + "; " if text else "") + f"{len(model['files'])} files in {run.out_dir}/model"
        echo(f"3D model: {model['status']}" + (f" ({text})" if text else ""), err=model["status"] == "failed")
    for note in run.project.notes:
        echo(f"note: {note}", err=True)
    s = run.report["summary"]
    echo(
        f"{s['facades']} facades: {s['ok']} rectified, {s['skipped']} up to date, {s['failed']} failed; "
        f"project report {run.out_dir}/project.report.html"
    )
    if run.project.settings.sheets:
        echo(f"drawing sheets: {run.out_dir}/<facade>/<facade>.pdf, cover {run.out_dir}/{COVER_FILE}")


@click.command(short_help="Rectify every facade of a project file (parallel, skips what is up to date).")
@click.argument("project_file", metavar="PROJECT.toml")
@click.option(
    "-o",
    "--out",
    "out_dir",
    metavar="OUTDIR",
    help="Output folder (default: [project] output, else 'rectified' beside the project file).",
)
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    metavar="N",
    help="Worker processes (default: all cores; 1 runs in this process).",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    help="Run on a Dask distributed cluster, e.g. tcp://host:8786. Its workers must be able to "
    "import rectify and read the input and output paths.",
)
@click.option(
    "--spec",
    metavar="egr|eckstein-I..IV|din18710-OGL0..5|custom:LENGTH:STAT",
    help="Judge every facade by this survey specification instead of the project file's (see `rectify solve --help`).",
)
@force_option("Redo facades whose inputs and settings have not changed.")
@click.option("--strict", is_flag=True, help="Exit with code 1 when a facade's verdict is 'fail'.")
@click.option("--no-progress", is_flag=True, help="No progress bar (it is off anyway when not on a terminal).")
@click.option("--no-dxf", is_flag=True, help="Do not write the facades' DXF drawings (overrides [project] formats).")
@click.option("--no-sheet", is_flag=True, help="Do not write the PDF drawing sheets (overrides [project] sheet).")
@click.option(
    "--allow-outside",
    is_flag=True,
    help="Allow paths in the project file that lead outside its folder (absolute, '../', '~').",
)
@click.option(
    "--wait",
    is_flag=True,
    help="When another rectify batch is writing to OUTDIR, wait for it instead of exiting with code 2.",
)
def command(
    project_file, out_dir, jobs, scheduler, spec, force, strict, no_progress, no_dxf, no_sheet, allow_outside, wait
):
    """Rectify every facade of PROJECT.toml (schema: see the README, "Project file").

    Writes OUTDIR/<facade>/<facade>.tif, the PNG/JPEG view with its world file, the DXF
    drawing, the PDF drawing sheet (with a scale) and the facade's JSON and HTML reports,
    plus OUTDIR/project.report.json and .html with one row per facade, the sheets' cover
    OUTDIR/project.sheets.pdf, and with a [building] table the 3D model in OUTDIR/model. A facade whose inputs and settings are unchanged since its outputs were
    written is skipped. Exit code 2 when an input is bad or a facade failed (the others
    are still done) or another batch is writing to OUTDIR (see --wait), 1 with --strict
    when a verdict is 'fail' or 'not verifiable', 130 on Ctrl-C and 143 on SIGTERM (nothing half-made is left),
    else 0.
    """
    if jobs is not None and scheduler is not None:
        raise SettingsError("give --jobs (local processes) or --scheduler (a Dask cluster), not both")
    if scheduler is not None and importlib.util.find_spec("distributed") is None:  # before any output is made
        raise SettingsError(DASK_MISSING)
    project = load_project(project_file, allow_outside=allow_outside)
    if spec is not None:
        project = project.with_spec(spec)
    if no_dxf:
        project = project.without_dxf()
    if no_sheet:
        project = project.without_sheet()
    with progress_bar(
        total=len(project.facades), unit="facade", desc="facades", leave=False, disable=True if no_progress else None
    ) as bar:

        def progress(result, done, total):
            bar.set_postfix_str(f"{result.id} {result.status}", refresh=False)
            bar.update(done - bar.n)

        run = run_project(project, out_dir, jobs=jobs, scheduler=scheduler, force=force, progress=progress, wait=wait)
    print_summary(run)
    code = run.exit_code(strict)
    if code:
        sys.exit(code)
