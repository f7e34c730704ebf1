"""Reference figures shipped with the package.

`paper_table1.json` is Table I of Kim et al. (RA-L 2024), the identification results on the
real Indy7, as printed (lengths in cm). It is package data, so an installed package (a
Docker image, a wheel) reads it from here; `tests/test_reference.py` checks it against the
paper's values written out in the test.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

DATA_DIR = Path(__file__).resolve().parent / "data"
PAPER_TABLE1_PATH = DATA_DIR / "paper_table1.json"


@lru_cache(maxsize=1)
def paper_table1() -> dict[str, Any]:
    """The paper's Table I as stored: {'about', 'rows': [...], 'paper_errors_summary'}."""
    data: dict[str, Any] = json.loads(PAPER_TABLE1_PATH.read_text())
    return data
