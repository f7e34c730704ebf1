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


@pytest.fixture
def zport() -> int:
    """A free loopback TCP port for the test's router."""
    return free_port()
