"""The ``rectify`` command line: one small module per subcommand, all thin.

Each subcommand parses its options, calls one library function and prints or writes what
it returns. A :class:`~rectify.errors.RectifyError` becomes one line on stderr and exit
code 2, with no traceback. An interrupt is not a failed verdict (1) nor a bad input (2):
SIGINT (Ctrl-C) exits 130 and SIGTERM 143, as a shell reports them, after the library has
cleaned up on the way out (staging folders, temporary files, worker processes).
"""

from __future__ import annotations

import importlib
import signal
import sys

import click

from rectify.errors import RectifyError

#: The subcommands (module rectify.cli.<name>, its ``command``) and their one-line help.
#: A command's module is imported only when that command runs (or is looked up): the
#: modules pull heavy third-party dependencies (OpenCV, rasterio, ezdxf, reportlab,
#: scipy), and ``rectify --help`` or one command should not wait for all of them.
#: tests/test_cli_lazy.py checks that each line equals the command's own short_help.
COMMANDS = {
    "solve": "Fit the transform from control points; print residuals and verdict.",
    "plan": "Plan a survey: E_GR, design GSD, maximum shooting distance.",
    "image": "Rectify a photo: GeoTIFF, PNG/JPEG + world file, JSON and HTML report.",
    "dxf": "DXF drawing of a rectified facade; or elements of a DXF to GeoJSON/Shapefile.",
    "sheet": "PDF drawing sheet of a rectified facade at scale, with title block and point table.",
    "batch": "Rectify every facade of a project file (parallel, skips what is up to date).",
    "model": "Textured 3D model of the [building]: GLB, COLLADA (SketchUp), OBJ, 3D DXF, preview.",
    "calibrate": "Calibrate a camera from chessboard or ChArUco photos (OpenCV YAML, JSON, Metashape XML).",
    "lines": "Propose horizontal and vertical facade lines from detected line segments.",
    "ortho": "True orthophoto of a facade from a mesh (+ photo) or a coloured point cloud.",
    "targets": "Find and measure the targets of a photo (coded markers, or from 4 seeds).",
    "register": "Register a later photo to an earlier photo-plane and map what changed.",
    "change": "Map what changed between two rectified outputs on the same frame.",
}


class LazyCommands(dict):
    """name -> click command for the names of :data:`COMMANDS`, each command's module
    imported on first access (``cli.commands["image"]``), then kept."""

    def __missing__(self, name):
        if name not in COMMANDS:
            raise KeyError(name)
        command = importlib.import_module(f"rectify.cli.{name}").command
        self[name] = command
        return command

    def get(self, name, default=None):
        try:
            return self[name]
        except KeyError:
            return default

    def __contains__(self, name):
        return name in COMMANDS or dict.__contains__(self, name)

    def _names(self) -> list[str]:
        return list(COMMANDS) + [n for n in dict.__iter__(self) if n not in COMMANDS]

    def __iter__(self):
        return iter(self._names())

    def keys(self):
        return self._names()

    def values(self):
        return [self[n] for n in self]

    def items(self):
        return [(n, self[n]) for n in self]

    def __len__(self):
        return len(self._names())


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C (every ``finally``
    and cleanup runs)."""


def _raise_terminated(signum, frame):
    raise Terminated()


class OneLineUsageError(click.ClickException):
    """A user error click finds itself (an option value of the wrong type, a missing argument,
    an unknown option or command) as rectify's one line on stderr, ``rectify: error: <message>
    (see rectify <cmd> --help)``, exit code 2 -- instead of click's three lines (Usage / Try /
    Error)."""

    exit_code = 2

    def __init__(self, err: click.ClickException, command_path: str = "rectify"):
        super().__init__(" ".join(err.format_message().split("\n")))
        ctx = getattr(err, "ctx", None)  # None for some parser errors (an option without its value)
        self.command_path = command_path if ctx is None else ctx.command_path

    def show(self, file=None) -> None:
        click.echo(f"rectify: error: {self.message} (see {self.command_path} --help)", file=file, err=True)


#: click >= 8.2 shows the help of a group called without a command as this error: kept as it is.
_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


def _one_line(err: click.ClickException, command_path: str = "rectify") -> click.ClickException:
    return err if isinstance(err, (OneLineUsageError, _NO_ARGS_IS_HELP)) else OneLineUsageError(err, command_path)


class RectifyGroup(click.Group):
    """A click group that turns user errors into one line and exit code 2, and signals into
    130 (SIGINT) and 143 (SIGTERM)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.commands = LazyCommands(self.commands)

    def format_commands(self, ctx, formatter):
        """The command list from :data:`COMMANDS`, without importing the commands."""
        rows = [(name, COMMANDS[name]) for name in self.list_commands(ctx) if name in COMMANDS]
        rows += [
            (name, self.commands[name].get_short_help_str()) for name in self.list_commands(ctx) if name not in COMMANDS
        ]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

    def make_context(self, info_name, args, parent=None, **extra):
        """The group's context; an error in the group's own arguments (an unknown option) as one line."""
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.ClickException as err:
            raise _one_line(err) from None

    def invoke(self, ctx):
        old = None
        try:
            old = signal.signal(signal.SIGTERM, _raise_terminated)
        except ValueError:  # not the main thread (an embedding program): leave SIGTERM alone
            pass
        try:
            return super().invoke(ctx)
        except RectifyError as err:
            click.echo(f"rectify: error: {err}", err=True)
            sys.exit(2)
        except click.ClickException as err:  # a subcommand's usage error: one line, exit 2
            raise _one_line(err, " ".join(filter(None, [ctx.command_path, ctx.invoked_subcommand]))) from None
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


def main(argv=None):
    cli.main(args=argv, prog_name="rectify")
