"""Fixtures of the reliability suite; puts the harness (reliability_harness.py) on sys.path."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reliability_harness import Processes, free_port  # noqa: E402


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Processes]:
    """Children of one test; all stopped (SIGTERM, then SIGKILL) at teardown."""
    p = Processes(tmp_path)
    try:
        yield p
    finally:
        p.stop_all()


@pytest.fixture(scope="module")
def module_procs(tmp_path_factory: pytest.TempPathFactory,
                 request: pytest.FixtureRequest) -> Iterator[Processes]:
    """Children shared by the tests of one module (one stack set up once); stopped at the
    module's end."""
    p = Processes(tmp_path_factory.mktemp(request.module.__name__.rsplit(".", 1)[-1]))
    try:
        yield p
    finally:
        p.stop_all()


@pytest.fixture
def zport() -> int:
    """A free loopback TCP port for the test's router."""
    return free_port()
