"""The ``rectify`` command line: one small module per subcommand, all thin.

Each subcommand parses its options, calls one library function and prints or writes what
it returns. A :class:`~rectify.errors.RectifyError` becomes one line on stderr and exit
code 2, with no traceback. An interrupt is not a failed verdict (1) nor a bad input (2):
SIGINT (Ctrl-C) exits 130 and SIGTERM 143, as a shell reports them, after the library has
cleaned up on the way out (staging folders, temporary files, worker processes).
"""
from __future__ import annotations

import signal
import sys

import click

from rectify.cli import batch, calibrate, dxf, image, lines, model, ortho, plan, sheet, solve, targets
from rectify.errors import RectifyError


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C (every ``finally``
    and cleanup runs)."""


def _raise_terminated(signum, frame):
    raise Terminated()


class RectifyGroup(click.Group):
    """A click group that turns user errors into one line and exit code 2, and signals into
    130 (SIGINT) and 143 (SIGTERM)."""

    def invoke(self, ctx):
        old = None
        try:
            old = signal.signal(signal.SIGTERM, _raise_terminated)
        except ValueError:   # not the main thread (an embedding program): leave SIGTERM alone
            pass
        try:
            return super().invoke(ctx)
        except RectifyError as err:
            click.echo(f"rectify: error: {err}", err=True)
            sys.exit(2)
        except Terminated:
            click.echo("rectify: terminated", err=True)
            sys.exit(128 + signal.SIGTERM)
        except KeyboardInterrupt:
            click.echo("rectify: interrupted", err=True)
            sys.exit(128 + signal.SIGINT)
        finally:
            if old is not None:
                signal.signal(signal.SIGTERM, old)


@click.group(cls=RectifyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rectify")
def cli():
    """Metric photo-planes of building facades from single photos."""


for _module in (solve, plan, image, dxf, sheet, batch, model, calibrate, lines, ortho, targets):
    cli.add_command(_module.command, _module.__name__.rsplit(".", 1)[1])


def main(argv=None):
    cli.main(args=argv, prog_name="rectify")
