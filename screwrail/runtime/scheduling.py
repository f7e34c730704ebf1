"""Real-time scheduling of a service process, asked for by its environment.

``SCREWRAIL_RT_PRIORITY=N`` (N > 0): `screwrail run <service>` puts its threads at
SCHED_FIFO N before the service starts any of its own, so every thread it starts later
(Zenoh's included) inherits the policy — priority inversion with a normal-priority Zenoh thread is
what made FIFO on the loop thread alone not enough (docs/performance.md). `screwrail up
--rt-priority N` sets it for the motion path (simulator, controller, router by default).
Never raises: without the permission (not root, no CAP_SYS_NICE, a container without
SYS_NICE) it logs and the service runs with normal scheduling.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping

from screwrail.runtime.environment import env

log = logging.getLogger(__name__)

RT_PRIORITY_VARIABLE = "SCREWRAIL_RT_PRIORITY"
MOTION_PATH = ("simulator", "controller", "router")
"""The services on the state -> torque loop (the ones `up --rt-priority` raises by default)."""


def requested_priority(environ: Mapping[str, str]) -> int:
    """The SCHED_FIFO priority asked for (0: none). Raises ValueError for a bad value."""
    text = env(RT_PRIORITY_VARIABLE, environ).strip()
    if not text:
        return 0
    try:
        priority = int(text)
    except ValueError as exc:
        raise ValueError(f"{RT_PRIORITY_VARIABLE} must be an integer, got {text!r}") from exc
    if not 0 <= priority <= 99:
        raise ValueError(f"{RT_PRIORITY_VARIABLE} must be in 0..99, got {priority}")
    return priority


def set_fifo(priority: int, whole_process: bool = True) -> str:
    """SCHED_FIFO `priority` for every thread of the process now (threads started later
    inherit it) or, without `whole_process`, for the calling thread. 0: leave scheduling
    alone. Never raises: not permitted -> a warning and normal scheduling. Returns what is in
    effect, e.g. ``"SCHED_FIFO 50 (all threads)"`` or ``"normal"``."""
    if priority <= 0:
        return "normal"
    tids = [0]
    if whole_process:
        try:  # imports may have started threads already (OpenBLAS's workers)
            tids = [int(t) for t in os.listdir("/proc/self/task")]
        except OSError:
            log.warning("no /proc/self/task: SCHED_FIFO for the calling thread only")
    try:
        for tid in tids:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:  # a thread that ended meanwhile
                continue
    except (OSError, AttributeError) as exc:  # PermissionError is an OSError
        log.warning("SCHED_FIFO %d not permitted (%s): normal scheduling", priority, exc)
        return "normal"
    return f"SCHED_FIFO {priority}" + (" (all threads)" if whole_process else "")


def apply_requested_scheduling(environ: Mapping[str, str]) -> str:
    """SCHED_FIFO for every thread of the process now (and so for every thread started
    later) if `environ` asks for it; returns what is in effect."""
    try:
        priority = requested_priority(environ)
    except ValueError as exc:
        log.error("%s: normal scheduling", exc)
        return "normal"
    effect = set_fifo(priority)
    if effect != "normal":
        log.info("%s (threads started from now on inherit it)", effect)
    return effect
