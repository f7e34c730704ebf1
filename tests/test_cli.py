"""The `screwrail` entry point: every registered sub-command module loads and parses."""

from __future__ import annotations

import subprocess
import sys

import pytest

from screwrail import cli


def test_every_command_module_registers() -> None:
    parser = cli.build_parser()
    choices = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert {"run", "up", "schemas"} <= set(choices)


def test_unknown_command_is_a_usage_error() -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["no-such-command"])
    assert exc.value.code == 2


def test_console_entry_point_runs_as_a_process() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "screwrail.cli", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0
    assert "schemas" in out.stdout
