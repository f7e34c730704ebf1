"""The `screwrail` entry point: the command tree, lazy command modules, and help texts that
speak to a user."""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import textwrap
from pathlib import Path
from types import ModuleType

import pytest

from screwrail import cli
from screwrail.runtime.cli import SERVICE_MODULES, service_parser

HEAVY = ("mujoco", "zenoh", "pinocchio", "rerun", "matplotlib", "scipy", "experiments",
         "screwrail.runtime", "services")
"""Modules `screwrail --help` must not load (the runtime, the experiments, the simulator...)."""


def _repository_text() -> ModuleType:
    """tests/test_repository_text.py: the one list of words that speak of how the work was
    organised instead of the product."""
    path = Path(__file__).resolve().with_name("test_repository_text.py")
    spec = importlib.util.spec_from_file_location("repository_text_rules", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _modules_after(code: str) -> set[str]:
    """The modules a fresh interpreter has loaded after running `code`."""
    report = "\nimport json, sys\nprint('\\nMODULES=' + json.dumps(sorted(sys.modules)))\n"
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code) + report],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return set(json.loads(out.stdout.rsplit("MODULES=", 1)[1]))


def _help(argv: list[str]) -> str:
    """Code that runs `screwrail ARGV --help` in-process (its exit caught)."""
    return f"""
from screwrail import cli
try:
    cli.main({[*argv, "--help"]!r})
except SystemExit as exc:
    assert exc.code == 0, exc.code
"""


def _loaded(modules: set[str], names: tuple[str, ...]) -> list[str]:
    return sorted(n for n in names if any(m == n or m.startswith(n + ".") for m in modules))


def test_every_command_is_listed_and_loads() -> None:
    parser = cli.build_parser()
    choices = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert list(choices) == [c.name for c in cli.COMMANDS]
    for command in cli.COMMANDS:
        assert choices[command.name].get_default("handler") is not cli._not_loaded


def test_only_the_chosen_command_is_loaded() -> None:
    parser = cli.build_parser(load=("schemas",))
    choices = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert choices["schemas"].get_default("handler") is not cli._not_loaded
    assert choices["demo"].get_default("handler") is cli._not_loaded


@pytest.mark.parametrize(("argv", "command"), [
    (["demo", "--quick"], "demo"), (["-v", "up"], "up"), (["--", "run", "router"], "run"),
    (["--help"], None), ([], None),
])
def test_the_command_word_is_the_first_argument_that_is_not_a_flag(
        argv: list[str], command: str | None) -> None:
    assert cli._selected(argv) == command


def test_unknown_command_is_a_usage_error() -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["no-such-command"])
    assert exc.value.code == 2


@pytest.mark.slow  # a fresh interpreter per check
def test_top_level_help_loads_no_heavy_module() -> None:
    modules = _modules_after(_help([]))
    assert "screwrail.cli" in modules
    assert _loaded(modules, HEAVY) == []


@pytest.mark.slow  # a fresh interpreter per check
def test_identify_loads_neither_the_simulator_nor_the_bus(tmp_path: Path) -> None:
    """`screwrail identify` runs the batch fit: no MuJoCo, Zenoh, runtime or experiments."""
    not_needed = ("mujoco", "zenoh", "rerun", "matplotlib", "experiments", "screwrail.runtime")
    assert _loaded(_modules_after(_help(["identify"])), not_needed) == []
    modules = _modules_after(f"""
        import math, numpy as np
        from screwrail import cli
        rng = np.random.default_rng(0)
        rows = ["t,x,y,z,qx,qy,qz,qw"]
        for i in range(200):  # a door: 40 deg about z at 0.3 m, 0.2 mm noise
            a = math.radians(40) * i / 199
            x, y = 0.3 * math.cos(a), 0.3 * math.sin(a)
            x, y = x + rng.normal(0, 2e-4), y + rng.normal(0, 2e-4)
            rows.append(f"{{i * 0.02}},{{x}},{{y}},0.4,0,0,{{math.sin(a / 2)}},{{math.cos(a / 2)}}")
        with open({str(tmp_path / "door.csv")!r}, "w") as f:
            f.write("\\n".join(rows) + "\\n")
        assert cli.main(["identify", {str(tmp_path / "door.csv")!r}, "--json"]) == 0
    """)
    assert "services.identifier.identify" in modules
    assert _loaded(modules, not_needed) == []


@pytest.mark.slow  # a fresh interpreter per check
def test_console_entry_point_runs_as_a_process() -> None:
    out = subprocess.run([sys.executable, "-m", "screwrail.cli", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0
    for command in cli.COMMANDS:
        assert command.name in out.stdout


def _parsers() -> list[tuple[str, argparse.ArgumentParser]]:
    """Every `screwrail ...` parser a user can ask for --help: commands, their sub-commands,
    and `run <service>`."""
    found: list[tuple[str, argparse.ArgumentParser]] = []

    def walk(name: str, parser: argparse.ArgumentParser) -> None:
        found.append((name, parser))
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for word, sub in action.choices.items():
                    walk(f"{name} {word}", sub)

    walk("screwrail", cli.build_parser())
    for service in SERVICE_MODULES:
        found.append((f"screwrail run {service}", service_parser(service)))
    return found


def test_every_help_says_what_the_command_does_without_process_talk() -> None:
    rules = _repository_text()
    parsers = _parsers()
    assert len(parsers) > len(cli.COMMANDS) + len(SERVICE_MODULES)
    for name, parser in parsers:
        for line in parser.format_help().splitlines():
            for rule, pattern in rules.PROCESS_VOCABULARY:
                assert not pattern.search(line), f"`{name} --help` [{rule}]: {line.strip()}"
    for command in cli.COMMANDS:
        description = dict(parsers)[f"screwrail {command.name}"].description or ""
        assert len(description.split()) >= 5, f"`screwrail {command.name} --help`: {description}"
