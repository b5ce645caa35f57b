"""The ``gst`` group finds its commands by module name (runner/cli.py)."""

from __future__ import annotations

import importlib
import subprocess
import sys

from click.testing import CliRunner

from runner.cli import _command_modules, main


def test_every_command_lives_in_the_module_of_its_name():
    # the fast look-up of runner.cli (module NAME, and NAME_* for its group) finds every command
    for name in _command_modules():
        mod = importlib.import_module(f"runner.commands.{name}")
        for cmd in getattr(mod, "COMMANDS", ()):
            assert cmd.name.replace("-", "_") == name, f"runner/commands/{name}.py defines 'gst {cmd.name}'"


def test_a_command_imports_only_its_own_module():
    code = (
        "import sys; from runner.cli import main; "
        "main.get_command(None, 'run'); "
        "print(sorted(m for m in sys.modules if m.startswith('runner.commands.')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['runner.commands.run']"


def test_help_lists_every_command_and_group_extensions_join():
    res = CliRunner().invoke(main, ["--help"])
    assert res.exit_code == 0
    for name in ("batch", "body", "learn", "pose", "run", "transfer"):
        assert f"\n  {name} " in res.output
    res = CliRunner().invoke(main, ["pose", "--help"])
    assert res.exit_code == 0 and "garment" in res.output


def test_unknown_command_is_a_usage_error():
    res = CliRunner().invoke(main, ["no-such-command"])
    assert res.exit_code == 2 and "No such command" in res.output
