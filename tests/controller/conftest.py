"""Shared fixtures of the controller tests; lets tests import the closed-loop harness."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: long closed-loop runs (still part of the suite)")
