"""Every third-party module that the packages, the tests or the benchmarks import is
declared in pyproject.toml: the packages' imports as dependencies, the tests' and benchmarks'
as dependencies or the ``dev`` extra."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from collections.abc import Iterator
from functools import cache, lru_cache
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("screwrail", "se3", "schemas", "robots", "services", "experiments", "drivers")
TOOLS = ("tests", "bench", "examples")

# modules whose distribution metadata does not list them (installed under a prefix)
KNOWN_DISTRIBUTIONS = {"pinocchio": "pin"}


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_name(spec: str) -> str:
    match = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", spec)
    assert match, spec
    return _normal(match.group(0))


def _declared() -> tuple[set[str], set[str]]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = {_requirement_name(s) for s in project["dependencies"]}
    dev = {_requirement_name(s) for s in project["optional-dependencies"]["dev"]}
    return runtime, dev


def _files(folders: tuple[str, ...]) -> list[Path]:
    return sorted(p for f in folders for p in (ROOT / f).rglob("*.py")
                  if "__pycache__" not in p.parts)


def _imports(path: Path) -> Iterator[tuple[str, int]]:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0], node.lineno


def _local_names() -> set[str]:
    """First-party packages and the tests' helper modules (imported by file name)."""
    names = set(PACKAGES) | set(TOOLS)
    names |= {p.stem for p in _files(PACKAGES + TOOLS)}
    return names


@lru_cache(maxsize=4)
def _third_party(folders: tuple[str, ...]) -> dict[str, list[str]]:
    local = _local_names()
    found: dict[str, list[str]] = {}
    for path in _files(folders):
        for module, line in _imports(path):
            if module in sys.stdlib_module_names or module in local:
                continue
            found.setdefault(module, []).append(f"{path.relative_to(ROOT)}:{line}")
    return found


@cache
def _provides(distribution: str) -> frozenset[str]:
    """The top-level modules an installed distribution provides (empty when not installed)."""
    try:
        dist = metadata.distribution(distribution)
    except metadata.PackageNotFoundError:
        return frozenset()
    tops = set((dist.read_text("top_level.txt") or "").split())
    for file in dist.files or ():
        first = file.parts[0]
        if first.endswith((".dist-info", ".data")) or first == "..":
            continue
        tops.add(first.removesuffix(".py") if len(file.parts) == 1 else first)
    tops |= {m for m, d in KNOWN_DISTRIBUTIONS.items() if _normal(d) == distribution}
    return frozenset(tops)


def _missing(modules: dict[str, list[str]], declared: set[str]) -> dict[str, list[str]]:
    provided = set().union(*(_provides(d) for d in declared))
    return {m: where[:3] for m, where in modules.items() if m not in provided}


def test_a_module_of_an_undeclared_distribution_is_missing() -> None:
    runtime, _ = _declared()
    assert _missing({"psutil": ["x.py:1"]}, runtime) == {"psutil": ["x.py:1"]}
    assert _missing({"yaml": ["x.py:1"], "zenoh": ["x.py:2"]}, runtime) == {}


def test_the_scan_sees_the_known_imports() -> None:
    """The scan is not empty: it finds the imports every part of the tree is built on."""
    assert {"numpy", "mujoco", "zenoh", "pinocchio", "pydantic"} <= set(_third_party(PACKAGES))
    assert {"pytest", "numpy"} <= set(_third_party(TOOLS))


def test_package_imports_are_dependencies() -> None:
    runtime, _ = _declared()
    missing = _missing(_third_party(PACKAGES), runtime)
    assert not missing, f"imported by the packages but not in [project] dependencies: {missing}"


def test_test_and_bench_imports_are_declared() -> None:
    runtime, dev = _declared()
    missing = _missing(_third_party(TOOLS), runtime | dev)
    assert not missing, f"imported by tests/bench/examples but not declared: {missing}"
