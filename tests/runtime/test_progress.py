"""`screwrail up`'s progress: the pure formatting and state, and the terminal / plain choice
on a real pseudo-terminal (python's pty) against a pipe."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest

from schemas import ConstraintEstimate, NodeStats, SafetyEvent
from screwrail.runtime.progress import (
    IDENTIFYING,
    SIM_DT_S,
    WAITING,
    Progress,
    ProgressState,
    progress_text,
    status_line,
)
from services.telemetry.synthetic import DoorSession, door_messages

REPO = Path(__file__).resolve().parents[2]


def stats(step: int, service: str = "simulator") -> NodeStats:
    return NodeStats(seq=step, stamp=0.0, service=service,
                     counters={"sim_step": step, "steps": step})


def test_progress_text_reads_phase_time_ratio_and_rate() -> None:
    p = Progress("demonstrate + identify", sim_s=2.5, wall_s=10.0, steps=2500,
                 steps_per_s=250.4, protective_stops=0, elapsed_s=12.0)
    assert progress_text(p) == ("demonstrate + identify; 2.50 s simulated in 10.0 s wall "
                                "(0.25x), 250 steps/s, step 2500")
    stopped = Progress("constrained (C4)", 1.0, 2.0, 1000, 500.0, protective_stops=2)
    assert progress_text(stopped).endswith("step 1000, 2 protective stop(s)")
    assert progress_text(Progress(WAITING, 0.0, 0.0, 0, 0.0, 0, 7.4)) == f"{WAITING} (7 s)"


def test_status_line_fits_the_terminal_and_redraws_in_place() -> None:
    assert status_line("abc", 80) == "\rabc\x1b[K"
    cut = status_line("x" * 100, 40)
    assert cut.startswith("\r") and cut.endswith("\x1b[K")
    body = cut[1:-3]
    assert len(body) == 39 and body.endswith("…")  # the last column stays free


def test_state_follows_the_simulator_estimate_and_stops() -> None:
    state = ProgressState(started=100.0, after_mode="C4")
    assert state.snapshot(101.0).phase == WAITING
    state.on_message(102.0, stats(0))  # up, not stepping yet
    state.on_message(102.0, stats(5, service="controller"))  # not the simulator's
    assert state.snapshot(102.5).steps == 0
    state.on_message(103.0, stats(200))
    state.on_message(105.0, stats(1200))
    p = state.snapshot(105.0)
    assert p.phase == IDENTIFYING
    assert p.steps == 1200 and p.sim_s == pytest.approx(1200 * SIM_DT_S)
    assert p.steps_per_s == pytest.approx(500.0)  # (1200 - 200) steps in 2 s
    assert p.wall_s == pytest.approx(2.0 + 200 / 500.0)  # since the (estimated) first step
    assert p.elapsed_s == pytest.approx(5.0)
    messages = [m for _, m, _ in door_messages(DoorSession(duration_s=1.0))]
    estimate = next(m for m in messages if isinstance(m, ConstraintEstimate))
    event = next(m for m in messages if isinstance(m, SafetyEvent))
    state.on_message(106.0, estimate)
    state.on_message(106.0, event.model_copy(update={"kind": "protective_stop"}))
    state.on_message(106.0, event)  # a haptic warning: not a stop
    p = state.snapshot(106.0)
    assert p.phase == "constrained (C4)" and p.protective_stops == 1


CHILD = """
import logging, sys, time
from schemas import NodeStats
from screwrail.runtime.progress import ProgressDisplay, ProgressState
logging.basicConfig(level=logging.INFO, format="%(name)s %(message)s")
state = ProgressState(time.monotonic())
display = ProgressDisplay(state.snapshot, sys.stderr, every_s=0.3)
display.start()
t0 = time.monotonic()
step = 0
while time.monotonic() - t0 < 2.0:
    step += 50
    state.on_message(time.monotonic(), NodeStats(seq=step, stamp=0.0, service="simulator",
                                                 counters={"sim_step": step}))
    if step == 1000:
        logging.getLogger("stack").info("a line of the stack's output")
    time.sleep(0.05)
display.stop()
"""


def _run_on_pty(argv: list[str], timeout: float) -> tuple[int, bytes]:
    """Run `argv` with stdin/stdout/stderr on a new pseudo-terminal (200 columns); its
    output and exit code."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 50, 200, 0, 0))
    proc = subprocess.Popen(argv, cwd=REPO, stdin=slave, stdout=slave, stderr=slave,
                            env=dict(os.environ, COLUMNS="200"))
    os.close(slave)
    out = bytearray()
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 1.0)
            if not ready:
                if proc.poll() is not None:
                    break
                continue
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
        rc = proc.wait(timeout=max(deadline - time.monotonic(), 1.0))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
    return rc, bytes(out)


@pytest.mark.slow
def test_a_terminal_gets_one_line_redrawn_and_a_pipe_gets_plain_lines() -> None:
    rc, out = _run_on_pty([sys.executable, "-c", CHILD], timeout=60)
    text = out.decode(errors="replace")
    assert rc == 0, text
    redraws = text.count("\rscrewrail up: demonstrate + identify;")
    assert redraws >= 2, text  # redrawn in place (every 0.5 s for 2 s)
    assert "\x1b[K" in text
    assert "progress: " not in text  # no plain lines on a terminal
    # the log line scrolls above the status line: erased first, on a line of its own
    assert "\r\x1b[Kstack a line of the stack's output\r\n" in text, text
    # at the end the last state stays as a plain line
    final = text.rstrip().rsplit("\r\x1b[K", 1)[1]
    assert final.startswith("screwrail up: demonstrate + identify; "), repr(final)
    assert "\r" not in final and "\x1b" not in final

    piped = subprocess.run([sys.executable, "-c", CHILD], cwd=REPO, capture_output=True,
                           text=True, timeout=60, check=True)
    lines = piped.stderr.splitlines()
    plain = [ln for ln in lines if ln.startswith("screwrail.runtime.progress progress: ")]
    assert len(plain) >= 3, piped.stderr  # every 0.3 s for 2 s
    assert "\r" not in piped.stderr and "\x1b" not in piped.stderr
    assert "stack a line of the stack's output" in lines


@pytest.mark.slow
def test_up_on_a_terminal_shows_the_stack_stepping(tmp_path: Path) -> None:
    """`screwrail up` itself, on a real pseudo-terminal: its in-place line follows the
    simulator's steps from the bus."""
    rc, out = _run_on_pty([sys.executable, "-m", "screwrail.runtime.cli", "up", "--steps",
                           "1500", "--scenario", "door_short", "--out", str(tmp_path / "out")],
                          timeout=400)
    text = out.decode(errors="replace")
    assert rc == 0, text[-3000:]
    drawn = [part.split("\x1b[K")[0] for part in text.split("\rscrewrail up: ")[1:]]
    stepping = [d for d in drawn if "steps/s, step " in d]
    assert stepping, text[-3000:]
    assert int(stepping[-1].rsplit("step ", 1)[1].split()[0].rstrip(",")) >= 1000
    assert "simulator stopped at step 1500" in text
