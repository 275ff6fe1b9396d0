"""The command group loads only the invoked command's module (rectify/cli/__init__.py)."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

from helpers import invoke

from rectify.cli import COMMANDS, cli

HEAVY = ("ezdxf", "rasterio", "reportlab", "scipy", "cv2", "matplotlib", "trimesh")

PROBE = """
import json, sys
from rectify.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {heavy} or m.startswith('rectify.cli.'))))
"""


def _modules_after(*args) -> set[str]:
    """The heavy third-party and rectify.cli.* modules imported by ``rectify ARGS`` (own process)."""
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(heavy=set(HEAVY)), *args],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    ).stdout
    return set(json.loads(out.strip().splitlines()[-1]))


def test_help_imports_no_command_and_no_heavy_dependency():
    loaded = _modules_after("--help")
    assert not loaded, loaded


def test_one_command_loads_only_its_module():
    loaded = _modules_after("plan", "--help")
    assert {m for m in loaded if m.startswith("rectify.cli.")} <= {
        "rectify.cli.plan",
        "rectify.cli.options",
        "rectify.cli.output",
    }, loaded
    assert "rectify.cli.plan" in loaded


def test_the_table_is_each_commands_own_help():
    for name, short in COMMANDS.items():
        command = importlib.import_module(f"rectify.cli.{name}").command
        assert command.short_help == short, name
        assert cli.commands[name] is command and name in cli.commands
    assert list(cli.commands) == list(COMMANDS) and len(cli.commands) == len(COMMANDS)
    result = invoke(cli, "--help")
    assert result.exit_code == 0
    for name in COMMANDS:
        assert f"  {name} " in result.output


def test_unknown_command_is_a_usage_error():
    result = invoke(cli, "imagee")
    assert result.exit_code == 2 and "No such command" in result.output
