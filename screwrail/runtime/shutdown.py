"""A node process that stops within the supervisor's grace period (10 s, then SIGKILL).

Two things made the operator bridge outlive its SIGTERM here (measured on this machine,
load average 15-27: 2 to 39 s, once more than 20 s):

- the interpreter's finalization after `serve()` had returned: module teardown and full
  garbage collections over every object numpy, pinocchio, mujoco, pydantic and zenoh
  allocated (gdb: the main thread in ``gc_collect_main`` under ``Py_FinalizeEx``), CPU-bound
  and slow on a starved machine. Once `serve()` returned there is nothing left to clean up
  (Zenoh session closed, sockets closed, threads joined), so `exit_process` ends the process
  at once (logs and stdio flushed);
- a shutdown that cannot finish (a thread holding a lock the stop path needs): after a stop
  request the process gets `DEADLINE_S`; past it every thread's stack is logged and the
  process exits with `EXIT_STUCK`, before the supervisor would kill it blind.

Only a process entry point arms the deadline (`enable_deadline`), never code run in a test
process.
"""

from __future__ import annotations

import contextlib
import faulthandler
import logging
import os
import sys
import threading
from typing import NoReturn

log = logging.getLogger(__name__)

DEADLINE_S = 8.0  # [s] after a stop request; the supervisor's grace is 10 s
EXIT_STUCK = 3

_enabled = False
_deadline_s = DEADLINE_S
_armed: threading.Timer | None = None
_lock = threading.Lock()


def exit_process(code: int) -> NoReturn:
    """Flush logging and stdio, then end the process without interpreter finalization."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def enable_deadline(seconds: float = DEADLINE_S) -> None:
    """This process (a node's entry point) may be ended `seconds` after a stop request."""
    global _enabled, _deadline_s
    _enabled, _deadline_s = True, seconds


def stop_requested(service: str) -> None:
    """A stop was requested (signal): start the deadline once, if this process enabled it."""
    global _armed
    with _lock:
        if not _enabled or _armed is not None:
            return
        _armed = threading.Timer(_deadline_s, _stuck, args=(service,))
        _armed.daemon = True
        _armed.start()


def _stuck(service: str) -> None:
    log.error("%s: shutdown not done %.0f s after the stop request; thread stacks follow, "
              "exiting with %d", service, _deadline_s, EXIT_STUCK)
    for h in logging.getLogger().handlers:
        h.flush()
    faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
    exit_process(EXIT_STUCK)
