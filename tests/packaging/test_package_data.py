"""The data files the packages read at run time are package data, and the packaged topology
is a byte-identical copy of the repository's docker-compose.yml."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

from robots import description
from schemas.export import JSON_DIR
from screwrail.reference import PAPER_TABLE1_PATH
from screwrail.runtime.compose import COMPOSE_FILE, REALTIME_OVERRIDE

ROOT = Path(__file__).resolve().parents[2]

RUNTIME_DATA = (
    COMPOSE_FILE,
    REALTIME_OVERRIDE,
    PAPER_TABLE1_PATH,
    Path(description.__file__).resolve().parent / "data" / "indy7.json",
    *sorted(JSON_DIR.glob("*.json")),
)
"""Every non-code file the packages read (compose topology, Table I, robot model, schemas)."""


def test_the_packaged_topology_is_the_root_compose_file() -> None:
    assert COMPOSE_FILE == ROOT / "screwrail" / "data" / "docker-compose.yml"
    root = (ROOT / "docker-compose.yml").read_bytes()
    assert COMPOSE_FILE.read_bytes() == root, (
        "screwrail/data/docker-compose.yml differs from the root docker-compose.yml (the one "
        "source of the topology): run `make sync-data` and commit the copy")
    assert REALTIME_OVERRIDE.read_bytes() == (ROOT / REALTIME_OVERRIDE.name).read_bytes(), (
        f"screwrail/data/{REALTIME_OVERRIDE.name} differs from the root one: run "
        "`make sync-data` and commit the copy")


def _package_data_patterns() -> dict[str, list[str]]:
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    patterns: dict[str, list[str]] = setuptools["package-data"]
    return patterns


def _is_package_data(path: Path) -> bool:
    rel = path.relative_to(ROOT)
    for package, globs in _package_data_patterns().items():
        for parent in rel.parents:
            if parent == Path("."):
                break
            if package not in ("*", ".".join(parent.parts)):
                continue
            if not (ROOT / parent / "__init__.py").exists():
                continue
            sub = rel.relative_to(parent).as_posix()
            if any(fnmatch.fnmatch(sub, g) and sub.count("/") == g.count("/") for g in globs):
                return True
    return False


def test_every_file_read_at_run_time_is_package_data() -> None:
    assert len(RUNTIME_DATA) > 4
    for path in RUNTIME_DATA:
        assert path.is_file(), path
        assert _is_package_data(path), f"{path.relative_to(ROOT)} is not in package-data"


def test_a_file_outside_the_patterns_is_not_taken_for_package_data() -> None:
    assert not _is_package_data(ROOT / "docker-compose.yml")
    assert not _is_package_data(ROOT / "experiments" / "figures" / "fig8_free_motion_paths.png")
