"""The live view in a real browser: `screwrail up --viewer web` prints a URL; Chromium opens
it and the 3-D scene draws the stack while the arm moves.

Debian's Chromium, driven by Playwright with the system browser (Playwright cannot fetch its
own here), headless, software WebGL (SwiftShader). The web viewer needs 30-40 s under
software rendering before its first frame, so the page is opened first and every wait is on
a condition with a bound. Outside CI a missing browser skips with how to install it; under
CI=true it fails.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.slow

CHROMIUM = os.environ.get("SCREWRAIL_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
    "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]
URL_TIMEOUT_S = 180.0
"""[s] `screwrail up` prints the URL once the viewer's ports accept connections."""
FIRST_FRAME_TIMEOUT_S = 240.0
"""[s] The viewer's first frame with data: 30-40 s idle under software GL, more under load."""
MOVING_FOR_S = 30.0
"""[s] How long the scene is watched while the arm moves."""
DRAWN_COLOURS = 1500
"""Distinct colours of a page that shows the viewer with a recording: its loading and welcome
screens have about 300-960 (measured on screenshots of both), the panels with data 3000+."""
SCENE = (slice(60, 560), slice(0, 880))
"""[px] The 3-D view's region of a 1600 x 1000 page (rows, columns) in the default layout."""


def _missing_browser() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install -e '.[dev]')"
    if not Path(CHROMIUM).exists():
        return (f"no Chromium at {CHROMIUM}: as root `apt-get install chromium` (or `make "
                "ci-deps`), or set SCREWRAIL_CHROMIUM to a Chromium binary")
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def _shot(page: Any) -> bytes | None:
    """A screenshot, or None when the browser could not take one (a software-rendered page
    that is busy drawing refuses now and then: "Unable to capture screenshot")."""
    from playwright.sync_api import Error

    for _ in range(5):
        try:
            return bytes(page.screenshot(timeout=120_000))
        except Error:
            time.sleep(1.0)
    return None


def _colours(img: np.ndarray) -> int:
    return len(np.unique(img.reshape(-1, 3), axis=0))


@pytest.fixture
def stack(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], str, Path]]:
    """`screwrail up --viewer web` on the default whole task, in an empty folder."""
    why = _missing_browser()
    if why is not None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"the browser test cannot run: {why}")
        pytest.skip(why)
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "config"),
               XDG_DATA_HOME=str(tmp_path / "data"))
    rerun = Path(sys.executable).with_name("rerun")
    subprocess.run([str(rerun), "analytics", "disable"], env=env, check=True,
                   capture_output=True, timeout=60)
    web, grpc = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "screwrail.cli", "up", "--viewer", "web", "--viewer-port",
           str(web), "--viewer-grpc-port", str(grpc), "--out", str(tmp_path / "out")]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, bufsize=1)
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + URL_TIMEOUT_S
        url = ""
        lines: list[str] = []
        while not url and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            lines.append(line)
            m = re.search(r"live view at (http://\S+)", line)
            url = m.group(1) if m else ""
        assert url, "no URL printed:\n" + "".join(lines[-30:])
        # drain the rest of the output so the stack never blocks on a full pipe
        drain = subprocess.Popen(["cat"], stdin=proc.stdout, stdout=subprocess.DEVNULL)
        yield proc, url, tmp_path
        drain.kill()
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_the_live_view_draws_the_moving_arm(
        stack: tuple[subprocess.Popen[str], str, Path]) -> None:
    from playwright.sync_api import sync_playwright

    proc, url, folder = stack
    assert url.startswith("http://127.0.0.1:"), url  # loopback by default
    shots = folder / "shots"
    shots.mkdir()
    with sync_playwright() as pw:
        # launch() starts the browser on a new, empty profile of its own (--user-data-dir)
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        page.goto(url, wait_until="commit", timeout=60_000)
        deadline = time.monotonic() + FIRST_FRAME_TIMEOUT_S
        first: np.ndarray | None = None
        seen: list[int] = []
        while time.monotonic() < deadline:
            png = _shot(page)
            if png is None:
                continue
            img = _image(png)
            seen.append(_colours(img))
            if seen[-1] > DRAWN_COLOURS:
                first = img
                break
            (shots / "waiting.png").write_bytes(png)
            time.sleep(2.0)
        assert first is not None, (f"the viewer drew no recording within the bound (colours "
                                   f"per screenshot {seen}; last in {shots})")
        (shots / "first.png").write_bytes(_shot(page) or b"")
        changed, compared = 0, 0
        prev = first[SCENE]
        end = time.monotonic() + MOVING_FOR_S
        while time.monotonic() < end and proc.poll() is None:
            time.sleep(2.0)
            png = _shot(page)
            if png is None:
                continue
            cur = _image(png)[SCENE]
            compared += 1
            changed += int(np.mean(np.any(cur != prev, axis=2)) > 1e-3)
            prev = cur
        (shots / "moving.png").write_bytes(_shot(page) or b"")
        browser.close()
    keep = os.environ.get("SCREWRAIL_SCREENSHOTS")  # e.g. docs/images, for the docs
    if keep:
        for shot in shots.iterdir():
            shutil.copy(shot, Path(keep) / f"live_view_{shot.name}")
    assert compared >= 3, f"the stack ended before the scene could be watched ({compared})"
    assert changed >= 1, f"the 3-D scene never changed in {compared} screenshots 2 s apart"

