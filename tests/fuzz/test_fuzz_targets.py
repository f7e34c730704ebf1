"""Fuzz targets of every edge parser: the checked-in corpus replays without an escape
(deterministic), each escape ever found stays fixed, and atheris runs each target briefly.

Longer runs: ``.venv/bin/python -m bench.fuzz --seconds 300`` (docs in bench/fuzz.py).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench import fuzz

REPO = Path(__file__).resolve().parents[2]
HAVE_ATHERIS = importlib.util.find_spec("atheris") is not None
ATHERIS_SECONDS = 3


@pytest.mark.parametrize("name", fuzz.TARGET_NAMES)
def test_corpus_replays_without_escape(name: str) -> None:
    files = fuzz.corpus_files(name)
    assert len(files) >= 2, f"the seed corpus of {name} is missing"
    escapes = fuzz.replay(name, files)
    assert not escapes, [(p.name, e.kind, e.detail) for p, e in escapes]


def test_generated_seeds_are_the_checked_in_ones() -> None:
    """`python -m bench.fuzz --write-seeds` reproduces the corpus's seed-* files."""
    for name, files in fuzz.seeds().items():
        folder = fuzz.CORPUS_ROOT / name
        assert {p.name for p in folder.glob("seed-*")} == set(files), name
        for fname, data in files.items():
            assert (folder / fname).read_bytes() == data, f"{name}/{fname}"


def test_an_escape_is_reported_with_its_kind() -> None:
    """The harness's judgement: a documented outcome passes, anything else is an escape."""
    target = fuzz.make_compose()
    assert fuzz.run_one(target, b"services: {}\n") is None
    assert fuzz.run_one(target, b"\xff\xfe") is None  # ComposeError: not UTF-8

    def broken(data: bytes) -> None:
        raise ZeroDivisionError("float division by zero")

    esc = fuzz.run_one(broken, b"x")
    assert esc is not None and esc.kind.startswith("ZeroDivisionError")


def test_regression_line_component_is_a_schema_error() -> None:
    """Once an OverflowError in the unit-line rule; now `line_out_of_range`."""
    import schemas as s

    data = (fuzz.CORPUS_ROOT / "codec" / "escape-line-component-1.67e231").read_bytes()
    key = s.key_for(s.KEYS[data[0]].message, "indy7")
    with pytest.raises(s.InvalidFieldError) as info:
        s.decode(key, data[1:])
    assert info.value.reason == "line_out_of_range"


@pytest.mark.slow  # the CLI in a subprocess
def test_regression_identify_rejects_a_coordinate_out_of_range() -> None:
    """Once a ZeroDivisionError and exit 1; now exit 2 with the line and column named."""
    path = fuzz.CORPUS_ROOT / "demonstration" / "escape-coordinate-1.1e95"
    proc = subprocess.run(
        [sys.executable, "-m", "services.identifier.cli", "identify", str(path)],
        cwd=REPO, capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("screwrail identify: error: line 6: column 'x' out of range")
    assert proc.stdout == ""


def test_regression_angle_quantile_of_a_tiny_covariance_is_finite() -> None:
    """Eigenvalues whose squares underflow once divided by zero."""
    from services.identifier.screw_params import angle_quantile

    for ev in ([1e-170, 1e-171], [1e-170, 0.0], [1e150, 1e149], [2.0, 1.0]):
        q = angle_quantile(np.diag(ev), 0.95)
        assert np.isfinite(q) and q > 0.0
        assert q == pytest.approx(np.sqrt(max(ev)) * angle_quantile(
            np.diag(np.asarray(ev) / max(ev)), 0.95), rel=1e-12)
    assert angle_quantile(np.zeros((2, 2)), 0.95) == 0.0
    # one unit-variance component: the 95 % quantile of |x| is the normal 1.96
    assert angle_quantile(np.diag([1.0, 0.0]), 0.95) == pytest.approx(1.96, abs=0.01)


@pytest.mark.slow  # atheris in a subprocess, for seconds
@pytest.mark.skipif(not HAVE_ATHERIS, reason="atheris is not installed (pip install atheris)")
@pytest.mark.parametrize("name", fuzz.TARGET_NAMES)
def test_atheris_finds_no_escape_in_a_short_run(name: str, tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "bench.fuzz", "--seconds", str(ATHERIS_SECONDS), "--target", name,
         "--out", str(tmp_path)],
        cwd=REPO, capture_output=True, text=True, timeout=240, check=False,
    )
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["worker_exit"] == 0, result.get("worker_log")
    assert result["inputs"] > 0
    assert result["escapes"] == 0, result["escape_kinds"]
    assert proc.returncode == 0
