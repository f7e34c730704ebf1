"""One table of environment variables: read in one module, documented once, nothing else."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from screwrail.bus import DEFAULT_ENDPOINT
from screwrail.runtime import compose
from screwrail.runtime.environment import (
    BY_NAME,
    VARIABLES,
    SettingError,
    env,
    env_float,
    env_int,
    markdown,
)
from screwrail.runtime.scenarios import DEFAULT_SCENARIO
from services.operator_bridge.server import DEFAULT_PORT

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("screwrail", "services", "drivers", "experiments", "robots", "schemas", "se3")
READERS = ("env", "env_int", "env_float")
SYSTEM_VARIABLES = {"DISPLAY", "WAYLAND_DISPLAY", "PYTHONPATH"}
"""Read from the system, not settings of the stack."""


def _sources() -> list[Path]:
    return [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]


def _environ_reads(tree: ast.AST) -> list[tuple[int, str]]:
    """`os.environ.get(...)`, `os.environ[...]`, `os.getenv(...)` in a module."""
    reads = ("os.environ.get(", "os.getenv(", "os.environ[")
    return [(node.lineno, ast.unparse(node)) for node in ast.walk(tree)
            if isinstance(node, ast.Call | ast.Subscript)
            and ast.unparse(node).startswith(reads)]


def _reader_names(tree: ast.AST) -> list[str]:
    """The literal names passed to env/env_int/env_float, and the module constants passed."""
    constants = {t.id: n.value.value for n in ast.walk(tree) if isinstance(n, ast.Assign)
                 and isinstance(n.value, ast.Constant) and isinstance(n.value.value, str)
                 for t in n.targets if isinstance(t, ast.Name)}
    names = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in READERS and node.args):
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                names.append(arg.value)
            elif isinstance(arg, ast.Name) and arg.id in constants:
                names.append(constants[arg.id])
            else:
                names.append(f"<not a literal: {ast.unparse(arg)}>")
    return names


def test_no_module_reads_the_environment_but_the_table() -> None:
    offenders = []
    for path in _sources():
        if path.name == "environment.py":
            continue
        for line, text in _environ_reads(ast.parse(path.read_text(encoding="utf-8"))):
            if not any(repr(name) in text for name in SYSTEM_VARIABLES):
                offenders.append(f"{path.relative_to(ROOT)}:{line}: {text}")
    assert not offenders, "read the variable through screwrail.runtime.environment:\n" + \
        "\n".join(offenders)


def test_every_variable_read_is_in_the_table_and_every_entry_is_read() -> None:
    read = {name for path in _sources() if path.name != "environment.py"
            for name in _reader_names(ast.parse(path.read_text(encoding="utf-8")))}
    assert read <= set(BY_NAME), f"not in the table: {sorted(read - set(BY_NAME))}"
    assert set(BY_NAME) <= read, f"in the table, read nowhere: {sorted(set(BY_NAME) - read)}"
    assert len(BY_NAME) == len(VARIABLES), "a variable is in the table twice"


@pytest.mark.parametrize("name", ["docker-compose.yml", "docker-compose.realtime.yml",
                                  "docker-compose.driver.yml"])
def test_every_variable_compose_sets_is_in_the_table(name: str) -> None:
    doc = compose.load_compose(ROOT / name)
    keys = {str(k) for svc in doc["services"].values() for k in (svc.get("environment") or {})}
    assert keys <= set(BY_NAME), f"{name} sets {sorted(keys - set(BY_NAME))}, not in the table"


def test_the_document_is_the_table() -> None:
    expected = markdown(compose.variable_defaults(ROOT / "docker-compose.yml"))
    shown = (ROOT / "docs" / "environment.md").read_text(encoding="utf-8")
    assert shown == expected, "regenerate: python -m screwrail.runtime.environment > " \
        "docs/environment.md"


def test_the_table_agrees_with_the_constants_it_names() -> None:
    assert env("SCREWRAIL_SCENARIO", {}) == DEFAULT_SCENARIO
    assert env_int("OPERATOR_PORT", {}) == DEFAULT_PORT
    assert env("ZENOH_CONNECT", {}) == DEFAULT_ENDPOINT == env("ZENOH_LISTEN", {})


def test_unset_or_empty_is_the_default_and_a_bad_number_names_the_variable() -> None:
    assert env("SIM_PLANT_CLOCK", {}) == env("SIM_PLANT_CLOCK", {"SIM_PLANT_CLOCK": ""}) == "wall"
    assert env("SIM_PLANT_CLOCK", {"SIM_PLANT_CLOCK": "ticks"}) == "ticks"
    assert env_int("SIM_MAX_STEPS", {"SIM_MAX_STEPS": " 12 "}) == 12
    assert env_float("SUMMARY_TIMEOUT_S", {}) == 1800.0
    with pytest.raises(SettingError, match=r"SIM_MAX_STEPS='ten': expected an integer"):
        env_int("SIM_MAX_STEPS", {"SIM_MAX_STEPS": "ten"})
    with pytest.raises(SettingError, match=r"SUMMARY_TIMEOUT_S='x': expected a number"):
        env_float("SUMMARY_TIMEOUT_S", {"SUMMARY_TIMEOUT_S": "x"})
    with pytest.raises(KeyError):
        env("NOT_A_SETTING", {})
