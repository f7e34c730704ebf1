"""The live view in a real browser: `screwrail up --viewer web` prints a URL; Chromium opens
it; within 10 s of the viewer's first frame its time advances, and the arm in the 3-D scene
moves whenever telemetry's recording of the same run says the stack's arm moved; the
identified constraint is drawn in the scene as soon as the viewer has reached the
identifier's estimate.

Debian's Chromium, driven by Playwright with the system browser (Playwright cannot fetch its
own here), headless, software WebGL (SwiftShader). The web viewer needs 30-40 s under
software rendering before its first frame, so the page is opened first and every wait is on
a condition with a bound. What the page shows is observed, not assumed: screenshots (the 3-D
scene's pixels, the constraint's colour in it) and the page's UI tree (the viewer's time
cursor, its latency, the events view's rows). Every bound is scaled by the machine's load
(`_scale`); the load is printed with the measurements. Outside CI a missing browser
skips with how to install it; under CI=true it fails.
"""

from __future__ import annotations

import base64
import io
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

CORES = os.cpu_count() or 1
MAX_SCALE = 8.0


def _scale() -> float:
    """Factor on every bound below: the load per core now (the larger of the 1- and 5-minute
    load averages; 1 on an idle machine, at most `MAX_SCALE`). The software-rendered viewer
    gets about 1/scale of a core, and its frames and its replay of the stream slow down in
    proportion (measured: 5-15 s per frame at 6-7 per core), so fixed bounds either fail
    under load or wait far too long on an idle machine."""
    return min(MAX_SCALE, max(1.0, max(os.getloadavg()[:2]) / CORES))


# the bounds below add up to ~720 s at scale 1 (URL, first frame, watching, the UI tree);
# each ends as soon as its condition holds, and each is scaled when it starts
pytestmark = [pytest.mark.slow, pytest.mark.timeout(int(180 + 600 * MAX_SCALE))]

CHROMIUM = os.environ.get("SCREWRAIL_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
    "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]
URL_TIMEOUT_S = 180.0
"""[s] `screwrail up` prints the URL once the viewer's ports accept connections."""
FIRST_FRAME_TIMEOUT_S = 240.0
"""[s] The viewer's first frame with data: 30-40 s idle under software GL (x `_scale()`)."""
LIVE_S = 10.0
"""[s] After the viewer's first frame, the arm is seen moving within this (x `_scale()`);
so is the constraint once the viewer shows the estimate's row in the events view."""
MOVING_FOR_S = 30.0
"""[s] How long the scene is watched at least."""
VISIBLE_RAD = 0.02
"""[rad] A joint motion the 3-D scene shows: at ~1 m of reach, 2 cm or a few pixels of the
arm's outline (the scene counts as changed from 1e-3 of its region, ~440 px)."""
ESTIMATE_TIMEOUT_S = 180.0
"""[s] For the viewer to reach the identifier's estimate after its first frame (x scale):
the viewer replays the stream from its start, the estimate is at ~5.7 s of simulated time."""
CONSTRAINT_RGB = (230, 40, 40)
"""The constraint's colour (axis and path; services/telemetry/core.py)."""
CONSTRAINT_TOLERANCE = 12
"""Per channel: the lines are drawn unlit in their colour; the TCP frame's red x axis and
the arm's colours differ by more (none of the scene's pixels is this close before the
estimate, measured)."""
CONSTRAINT_PIXELS = 40
"""[px] The axis arrow (0.2 m) and the path polyline together cover several hundred."""
DRAWN_COLOURS = 1500
"""Distinct colours of a page that shows the viewer with a recording: its loading and welcome
screens have about 300-960 (measured on screenshots of both), the panels with data 3000+."""
SCENE = (slice(60, 560), slice(0, 880))
"""[px] The 3-D view's region of a 1600 x 1000 page (rows, columns) in the default layout."""
TEXT_TIMEOUT_S = 120.0
"""[s] For the blueprint's names and entity paths to appear in the page's UI tree."""
FRAME_WAIT_S = 20.0
"""[s] Longest wait for one reply of the UI tree (the viewer answers at its next frame)."""
ENTITY_VIEWS = ("contact force",)
"""Views (name prefixes) whose entity tree is opened in the blueprint panel and checked: its
entities exist from the first wrench on (the estimate's only once the identifier published).
Each level of the tree costs a round of clicks and a frame: one view keeps it short."""
GET_TREE = bytes([0xA7]) + b"GetTree"
"""The egui inspection request "GetTree" (MessagePack, unit variant as its name): the page's
AccessKit tree, i.e. every text and widget the viewer draws into its canvas."""
# The viewer's page keeps its WebHandle in window._handle; `inspect` answers an egui
# inspection request (egui_inspection's protocol, MessagePack) with the AccessKit tree of the
# current frame (it waits for the next frame: none within the bound -> null). The reply goes
# back to Python as base64.
TREE_JS = """async ([request, timeout_ms]) => {
  const t = await Promise.race([window._handle.inspect(new Uint8Array(request)),
                                new Promise((done) => setTimeout(() => done(null), timeout_ms))]);
  if (t === null) return null;
  let s = "";
  for (let i = 0; i < t.length; i += 8192) {
    s += String.fromCharCode(...t.subarray(i, i + 8192));
  }
  return btoa(s);
}"""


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


def _constraint_pixels(img: np.ndarray) -> int:
    """Pixels of the 3-D scene in the constraint's colour."""
    d = np.abs(img[SCENE].astype(int) - np.array(CONSTRAINT_RGB))
    return int(np.sum(np.all(d <= CONSTRAINT_TOLERANCE, axis=2)))


def _joint_track(rrd: Path) -> tuple[np.ndarray, np.ndarray]:
    """The arm's joint positions the stack recorded (sim_time [s], q [rad] per row), read from
    telemetry's own file of the same run."""
    import rerun.chunk as rrc

    from services.telemetry import paths

    rows: list[tuple[float, list[float]]] = []
    for chunk in rrc.RrdReader(rrd).stream().to_chunks():
        if chunk.entity_path != f"/{paths.JOINT_Q}" or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        times = batch.column(paths.SIM_TIME).cast("int64").to_pylist()
        rows += [(t * 1e-9, q) for t, q in zip(times, batch.column("Scalars:scalars")
                                                .to_pylist(), strict=True) if q is not None]
    rows.sort(key=lambda r: r[0])
    return np.array([t for t, _ in rows]), np.array([q for _, q in rows])


def _arm_moved(track: tuple[np.ndarray, np.ndarray], t0: float, t1: float) -> bool:
    """Whether the recorded arm moved visibly (`VISIBLE_RAD`) between sim times t0 and t1."""
    times, q = track
    span = q[(times >= t0) & (times <= t1)]
    return len(span) > 1 and float(np.max(np.abs(span - span[0]))) > VISIBLE_RAD


def _load() -> str:
    return "load " + " ".join(f"{v:.1f}" for v in os.getloadavg()) + f" on {CORES} cores"


_TIME = re.compile(r"^\+?(-?\d+(?:\.[\d\s]*)?)s$")
_LATENCY = re.compile(r"^([\d.]+) ?(ms|s) latency$")


def _cursor(nodes: list[tuple[str, str, tuple[float, ...]]]) -> float | None:
    """The viewer's time cursor [s of sim_time]: the time panel's field (e.g. "+0.310 000s"),
    the lowest time-like text on the page (the events view's time column is above it)."""
    times = [(b[1], t) for _, t, b in nodes if _TIME.match(t)]
    if not times:
        return None
    m = _TIME.match(max(times)[1])
    assert m is not None
    return float(re.sub(r"\s", "", m.group(1)))


def _latency(texts: list[str]) -> float | None:
    """The viewer's own latency display [s] ("157.4 s latency"), when it shows one."""
    for t in texts:
        m = _LATENCY.match(t)
        if m:
            return float(m.group(1)) * (1e-3 if m.group(2) == "ms" else 1.0)
    return None


def _unpack(data: bytes, i: int = 0) -> tuple[Any, int]:
    """One MessagePack value from data[i:] (the types egui's inspection replies use)."""
    t = data[i]
    i += 1
    if t <= 0x7F or t >= 0xE0:
        return (t if t <= 0x7F else t - 0x100), i
    if 0xA0 <= t <= 0xBF:
        return data[i:i + (t & 0x1F)].decode(), i + (t & 0x1F)
    if 0x80 <= t <= 0x9F:
        n, t = t & 0x0F, (0xDE if t <= 0x8F else 0xDC)
    elif t in (0xDC, 0xDD, 0xDE, 0xDF, 0xD9, 0xDA, 0xDB, 0xC4, 0xC5, 0xC6):
        fmt = {0xD9: ">B", 0xC4: ">B", 0xDA: ">H", 0xC5: ">H", 0xDC: ">H", 0xDE: ">H"}.get(t, ">I")
        n = struct.unpack_from(fmt, data, i)[0]
        i += struct.calcsize(fmt)
        if t in (0xD9, 0xDA, 0xDB):
            return data[i:i + n].decode(), i + n
        if t in (0xC4, 0xC5, 0xC6):
            return bytes(data[i:i + n]), i + n
    else:
        simple = {0xC0: None, 0xC2: False, 0xC3: True}
        if t in simple:
            return simple[t], i
        fmt = {0xCA: ">f", 0xCB: ">d", 0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q",
               0xD0: ">b", 0xD1: ">h", 0xD2: ">i", 0xD3: ">q"}[t]
        return struct.unpack_from(fmt, data, i)[0], i + struct.calcsize(fmt)
    if t in (0xDC, 0xDD):
        out = []
        for _ in range(n):
            v, i = _unpack(data, i)
            out.append(v)
        return out, i
    items: dict[Any, Any] = {}
    for _ in range(n):
        k, i = _unpack(data, i)
        items[k if not isinstance(k, list) else tuple(k)], i = _unpack(data, i)
    return items, i


def _ui(page: Any) -> list[tuple[str, str, tuple[float, ...]]]:
    """The page's UI as the viewer draws it: (role, text, bounds [px]) of every AccessKit node
    with a label or a value (buttons, tab and view titles, tree rows, text-log cells)."""
    encoded = page.evaluate(TREE_JS, [list(GET_TREE), int(1000 * FRAME_WAIT_S)])
    if encoded is None:  # the viewer drew no frame within the bound (busy ingesting)
        return []
    reply, _ = _unpack(base64.b64decode(encoded))
    update = reply["Tree"][2]  # [step, pixels_per_point, TreeUpdate | None]
    out = []
    for _, node in (update[0] if update else []):
        role, props = node[0], node[-1] if isinstance(node[-1], dict) else {}
        text = props.get("label") or props.get("value")
        if isinstance(text, str):
            out.append((role, text, tuple(props.get("bounds") or (0.0, 0.0, 0.0, 0.0))))
    return out


def _blueprint_views() -> dict[str, list[str]]:
    """The default blueprint's views: name -> entity paths (its contents, without '+ ')."""
    from services.telemetry.blueprint import default_blueprint

    views: dict[str, list[str]] = {}
    todo: list[Any] = [default_blueprint().root_container]
    while todo:
        item = todo.pop()
        if hasattr(item, "class_identifier"):
            views[item.name] = [c.removeprefix("+ ") for c in item.contents or []]
        else:
            todo += list(item.contents)
    return views


def _open_entity_trees(page: Any, views: dict[str, list[str]], deadline: float
                       ) -> tuple[dict[str, set[str]], list[str]]:
    """Open the blueprint panel and, row by row, the entity trees of the `ENTITY_VIEWS` in
    it (clicking their disclosure triangles, the lowest first so the rows above stay put),
    until each shows its entities' names or the deadline. (view -> names shown, all texts)."""
    page.evaluate("() => window._handle.override_panel_state('blueprint', 'expanded')")
    targets = {name: {p.rsplit("/", 1)[1] for p in paths} for name, paths in views.items()
               if name.startswith(ENTITY_VIEWS)}
    shown: dict[str, set[str]] = {name: set() for name in targets}
    texts: list[str] = []
    while time.monotonic() < deadline:
        nodes = _ui(page)
        texts = [t for _, t, _ in nodes]
        pane = next((b for r, t, b in nodes if r == "pane" and t == "Blueprint panel"), None)
        if pane is None:
            time.sleep(1.0)
            continue
        rows = sorted((b[1], r, t, b) for r, t, b in nodes
                      if pane[0] <= b[0] and b[2] <= pane[2] and pane[1] <= b[1] < pane[3])
        heads = [y for y, r, t, _ in rows if r == "button" and (t in views or "container" in t)]
        clicks = []
        for name in targets:
            y0 = next((y for y, r, t, _ in rows if r == "button" and t == name), None)
            if y0 is None:
                continue
            y1 = min([y for y in heads if y > y0] or [pane[3]])
            below = [(y, r, t, b) for y, r, t, b in rows if y0 <= y < y1]
            shown[name] = {t for _, r, t, _ in below if r == "button"} & targets[name]
            if shown[name] != targets[name]:
                clicks += [b for _, r, t, b in below if r == "disclosureTriangle"
                           and t == "Expand"]
        if all(shown[n] == targets[n] for n in targets):
            break
        for b in sorted(clicks, key=lambda b: -b[1]):
            page.mouse.click((b[0] + b[2]) / 2, (b[1] + b[3]) / 2)
        time.sleep(1.0)
    return shown, texts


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


def test_the_live_view_draws_the_moving_arm_and_the_constraint(
        stack: tuple[subprocess.Popen[str], str, Path]) -> None:
    from playwright.sync_api import sync_playwright

    proc, url, folder = stack
    assert url.startswith("http://127.0.0.1:"), url  # loopback by default
    shots = folder / "shots"
    shots.mkdir()
    print(f"live view: {_load()} at the start")
    with sync_playwright() as pw:
        # launch() starts the browser on a new, empty profile of its own (--user-data-dir)
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        opened = time.monotonic()
        page.goto(url, wait_until="commit", timeout=60_000)
        deadline = opened + FIRST_FRAME_TIMEOUT_S * _scale()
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
                (shots / "first.png").write_bytes(png)
                break
            (shots / "waiting.png").write_bytes(png)
            time.sleep(2.0)
        assert first is not None, (f"the viewer drew no recording within the bound (colours "
                                   f"per screenshot {seen}; last in {shots}; {_load()})")
        # from the first frame on: screenshots and the UI tree, one pair every ~2 s, until the
        # arm was seen moving, the constraint drawn, and the scene watched MOVING_FOR_S
        t_first = time.monotonic()
        first_frame_s = t_first - opened
        scale = _scale()
        live_s = LIVE_S * scale
        cursor0 = _cursor(_ui(page))
        prev = first[SCENE]
        changed = compared = 0
        moving_at = estimate_at = drawn_at = None
        samples: list[tuple[float, float | None, float | None, int]] = []
        steps: list[tuple[float | None, float | None, bool]] = []  # (from, to, scene changed)
        advanced_at = None
        end = t_first + max(ESTIMATE_TIMEOUT_S * scale + live_s, MOVING_FOR_S)
        after = cursor0  # the viewer's time read just after the last screenshot
        while time.monotonic() < end:
            before = _cursor(_ui(page))  # the screenshot shows this time or a later one
            png = _shot(page)
            if png is None:
                continue
            img = _image(png)
            nodes = _ui(page)
            now = time.monotonic() - t_first
            texts = [t for _, t, _ in nodes]
            cursor = _cursor(nodes)
            cursor0 = cursor if cursor0 is None else cursor0
            compared += 1
            moved = bool(np.mean(np.any(img[SCENE] != prev, axis=2)) > 1e-3)
            changed += moved
            prev = img[SCENE]
            pixels = _constraint_pixels(img)
            samples.append((round(now, 1), cursor, _latency(texts), pixels))
            # between the last screenshot and this one, the viewer showed at least the span
            # (time just after the last, time just before this one)
            steps.append((after, before, moved))
            after = cursor
            if advanced_at is None and None not in (cursor, cursor0) and (
                    cursor > cursor0):  # type: ignore[operator]
                advanced_at = now
            if moving_at is None and moved and None not in (cursor, cursor0) and (
                    cursor > cursor0):  # type: ignore[operator]
                moving_at = now
                (shots / "moving.png").write_bytes(png)
            if estimate_at is None and any(t.startswith("constraint #") for t in texts):
                estimate_at = now  # the estimate's row: the viewer's cursor has reached it
            if drawn_at is None and estimate_at is not None and pixels >= CONSTRAINT_PIXELS:
                drawn_at = now
                (shots / "constraint.png").write_bytes(png)
            if advanced_at is None and now > live_s:
                break  # the viewer's time stands still: no use waiting for the estimate
            if estimate_at is not None and drawn_at is None and now > estimate_at + live_s:
                break
            if drawn_at is not None and now >= MOVING_FOR_S and (
                    moving_at is not None or now >= drawn_at + live_s):
                break
            time.sleep(2.0)
        print(f"live view: first frame {first_frame_s:.1f} s after the page opened; after "
              f"it, the viewer's time advancing at {advanced_at} s, the arm moving at "
              f"{moving_at} s, the estimate's row at {estimate_at} s, "
              f"the constraint drawn at {drawn_at} s; {changed} of {compared} screenshots "
              f"changed; bounds x {scale:.2f}; {_load()} at the end")
        print("live view: (s after the first frame, viewer time [s], viewer latency [s], "
              f"constraint pixels): {samples}")
        # the blueprint's text, read from the page's UI tree: every view's name; the text
        # log's entity path column; the entity names in the blueprint panel's view trees
        views = _blueprint_views()
        deadline = time.monotonic() + TEXT_TIMEOUT_S * _scale()
        texts = []
        while time.monotonic() < deadline:
            texts = [t for _, t, _ in _ui(page)]
            if set(views) <= set(texts) and "/robot/status" in texts:
                break
            time.sleep(2.0)
        shown, tree_texts = _open_entity_trees(page, views, deadline)
        (shots / "entities.png").write_bytes(_shot(page) or b"")
        browser.close()
    keep = os.environ.get("SCREWRAIL_SCREENSHOTS")  # e.g. docs/images, for the docs
    if keep:
        for shot in shots.iterdir():
            shutil.copy(shot, Path(keep) / f"live_view_{shot.name}")
    assert advanced_at is not None and advanced_at <= live_s, (
        f"the viewer's time did not advance within {live_s:.0f} s of its first frame: "
        f"{samples}")
    # the arm in the page moves when the stack's arm moved: between two screenshots whose
    # viewer times span a visible motion in telemetry's recording of the same run, the scene
    # changed (the default task's arm is still before ~2 s of simulated time: a first frame
    # there shows no motion until the viewer's replay gets past it)
    proc.wait(URL_TIMEOUT_S * _scale())  # its recording is complete once it ended
    track = _joint_track(folder / "out" / "stack.rrd")
    spans = [(a, b, moved) for a, b, moved in steps
             if None not in (a, b) and b > a and _arm_moved(track, a, b)]  # type: ignore
    assert spans, f"the viewer's times never spanned a motion of the arm: {samples}"
    unseen = [(a, b) for a, b, moved in spans if not moved]
    assert not unseen, (f"the arm moved between these viewer times [s] but the 3-D scene did "
                        f"not change: {unseen}; {samples}")
    assert estimate_at is not None, (
        f"the viewer did not reach the identifier's estimate within "
        f"{ESTIMATE_TIMEOUT_S * scale:.0f} s of its first frame: {samples}")
    assert drawn_at is not None and drawn_at - estimate_at <= live_s, (
        f"the constraint was not drawn in the 3-D scene within {live_s:.0f} s of the "
        f"estimate's row: {samples}")
    missing = sorted(set(views) - set(texts))
    assert not missing, f"views of the blueprint not in the page: {missing}; page: {texts}"
    events = next(paths for name, paths in views.items() if name == "events")
    logged = [t for t in texts if t.startswith("/") and t in events]
    assert "/robot/status" in logged, f"the events view shows no entity paths: {texts}"
    for name, names in shown.items():
        want = {p.rsplit("/", 1)[1] for p in views[name]}
        assert names == want, (f"view {name!r} shows {sorted(names)} of {sorted(want)} in "
                               f"the blueprint panel; page: {tree_texts}")
