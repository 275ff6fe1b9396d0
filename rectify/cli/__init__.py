"""The ``rectify`` command line: one small module per subcommand, all thin.

Each subcommand parses its options, calls one library function and prints or writes what
it returns. A :class:`~rectify.errors.RectifyError` becomes one line on stderr and exit
code 2, with no traceback.
"""
from __future__ import annotations

import sys

import click

from rectify.cli import batch, calibrate, dxf, image, lines, model, ortho, plan, sheet, solve, targets
from rectify.errors import RectifyError


class RectifyGroup(click.Group):
    """A click group that turns user errors into one line and exit code 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except RectifyError as err:
            click.echo(f"rectify: error: {err}", err=True)
            sys.exit(2)


@click.group(cls=RectifyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rectify")
def cli():
    """Metric photo-planes of building facades from single photos."""


for _module in (solve, plan, image, dxf, sheet, batch, model, calibrate, lines, ortho, targets):
    cli.add_command(_module.command, _module.__name__.rsplit(".", 1)[1])


def main(argv=None):
    cli.main(args=argv, prog_name="rectify")
