"""The packaged reference data equals the project's shared data it was copied from."""

from __future__ import annotations

import json
from pathlib import Path

from screwrail.reference import PAPER_TABLE1_PATH, paper_table1

SHARED_TABLE1 = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "paper_table1.json"


def test_paper_table1_has_the_eight_rows() -> None:
    rows = paper_table1()["rows"]
    assert [r["id"] for r in rows] == list(range(1, 9))
    assert {r["type"] for r in rows} == {"prismatic", "revolute", "helical"}


def test_packaged_copy_matches_shared_data() -> None:
    assert SHARED_TABLE1.exists(), f"shared data not found at {SHARED_TABLE1}"
    assert json.loads(PAPER_TABLE1_PATH.read_text()) == json.loads(SHARED_TABLE1.read_text())
