"""Node framework: what every thin node shares (bus, keys, sequence numbers, counters,
NodeStats, signals, clean shutdown). No math, no control logic.

A node module (services/<svc>/node.py) provides::

    def add_arguments(parser: argparse.ArgumentParser) -> None   # its own flags
    def run(args: argparse.Namespace) -> int                     # blocks until stopped

and usually a `Node` subclass whose handlers are testable on an `InMemoryBus`.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from types import FrameType
from typing import Generic, TypeVar

from schemas import Message, NodeStats, key_for
from screwrail.bus import Bus, Callback
from screwrail.runtime.config import NodeConfig

log = logging.getLogger(__name__)

M = TypeVar("M", bound=Message)


class Node:
    """Base of a thin node: typed publish/subscribe on the robot's keys, counters, stats."""

    def __init__(self, cfg: NodeConfig, bus: Bus) -> None:
        self.cfg = cfg
        self.bus = bus
        self.stop_event = threading.Event()
        self._seq: Counter[str] = Counter()
        self._counters: Counter[str] = Counter()
        self._lock = threading.RLock()  # re-entrant: handlers hold it while counting
        self._stats_thread: threading.Thread | None = None

    # ---- keys and messages -----------------------------------------------------------
    def key(self, cls: type[Message], service: str | None = None) -> str:
        """Concrete key of `cls` for this robot."""
        return key_for(cls, self.cfg.robot, service)

    def next_seq(self, key: str) -> int:
        """Next sequence number on `key` (0, 1, 2, ... per key)."""
        with self._lock:
            n = self._seq[key]
            self._seq[key] = n + 1
            return n

    def publish(self, msg: Message, service: str | None = None) -> None:
        """Publish `msg` on its table key for this robot."""
        self.bus.publish(self.key(type(msg), service), msg)

    def subscribe(
        self,
        cls: type[M],
        handler: Callable[[M], None],
        check: Callable[[M], str | None] | None = None,
    ) -> None:
        """Call `handler` with every valid `cls` message for this robot; `check` (e.g. a
        schemas.robot_limits function) names why a decoded message is still rejected."""

        def cb(key: str, msg: Message) -> None:
            if check is not None:
                why = check(msg)  # type: ignore[arg-type]
                if why is not None:
                    self.reject(key, msg, why)
                    return
            handler(msg)  # type: ignore[arg-type]

        self.bus.subscribe(self.key(cls), cb)

    def reject(self, key: str, msg: Message, why: str, reason: str = "out_of_range") -> None:
        """Count (``rejected.<reason>``) and log (rate-limited) a message refused at the edge."""
        self.count(f"rejected.{reason}")
        if self.bus.stats.should_log(f"node.{reason}.{key}"):
            log.warning("%s: rejected %s seq %d on %s: %s (%d so far)", self.cfg.service,
                        msg.type, msg.seq, key, why, self.counter(f"rejected.{reason}"))

    def subscribe_raw(self, key_expr: str, cb: Callback) -> None:
        """Subscribe to any key expression (telemetry-like nodes)."""
        self.bus.subscribe(key_expr, cb)

    # ---- counters --------------------------------------------------------------------
    def count(self, name: str, n: int = 1) -> None:
        """Add to a node counter (published in NodeStats)."""
        with self._lock:
            self._counters[name] += n

    def counter(self, name: str) -> int:
        with self._lock:
            return self._counters[name]

    def counters(self) -> dict[str, int]:
        """Node counters merged with the bus's (``bus.`` prefix)."""
        with self._lock:
            out = dict(self._counters)
        for k, v in self.bus.stats.counters().items():
            out[f"bus.{k}"] = v
        return out

    def counters_with(self, stage: Mapping[str, int]) -> dict[str, int]:
        """`Node.counters` plus a stage's counters, added name by name (a thin node's
        NodeStats: what its stage counted and what the node and its bus did)."""
        out = Node.counters(self)
        for k, v in stage.items():
            out[k] = out.get(k, 0) + v
        return out

    def stats_message(self, stamp: float) -> NodeStats:
        key = self.key(NodeStats, self.cfg.service)
        return NodeStats(
            seq=self.next_seq(key), stamp=stamp, service=self.cfg.service, counters=self.counters()
        )

    def publish_stats(self) -> None:
        self.publish(self.stats_message(time.monotonic()), self.cfg.service)

    def start_stats(self) -> None:
        """Publish NodeStats every cfg.stats_period_s on a daemon thread until stopped."""

        def loop() -> None:
            try:
                self.publish_stats()  # at once: "this node is up" (simulator --wait-for)
            except Exception:
                log.exception("%s: publishing NodeStats failed", self.cfg.service)
            while not self.stop_event.wait(self.cfg.stats_period_s):
                try:
                    self.publish_stats()
                except Exception:
                    log.exception("%s: publishing NodeStats failed", self.cfg.service)

        self._stats_thread = threading.Thread(target=loop, name="node-stats", daemon=True)
        self._stats_thread.start()

    # ---- lifecycle -------------------------------------------------------------------
    def stop(self) -> None:
        self.stop_event.set()

    def run(self) -> None:
        """Default body: stats until stopped (event-driven nodes do everything in handlers)."""
        self.start_stats()
        self.stop_event.wait()

    def shutdown(self) -> None:
        """Called once after run() returns, before the bus closes."""
        try:
            self.publish_stats()
        except Exception:
            log.debug("final NodeStats not published", exc_info=True)


@contextmanager
def stop_on_signals(stop: Callable[[], None]) -> Iterator[None]:
    """SIGINT/SIGTERM call `stop` (main thread only); previous handlers restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        log.info("signal %s: stopping", signal.Signals(signum).name)
        stop()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def serve(cfg: NodeConfig, make: Callable[[NodeConfig, Bus], Node]) -> int:
    """Open the bus, build the node, run it until SIGINT/SIGTERM, close everything."""
    with cfg.open_bus() as bus:
        node = make(cfg, bus)
        from screwrail.runtime.stack_end import END_LINGER_S, watch_end

        watch_end(bus, cfg.robot, node.stop, END_LINGER_S)
        log.info("%s: connected to %s (robot %s, clock %s)", cfg.service,
                 ",".join(cfg.connect), cfg.robot, cfg.clock)
        with stop_on_signals(node.stop):
            try:
                node.run()
            finally:
                node.shutdown()
    log.info("%s: stopped", cfg.service)
    return 0


@dataclass
class Stamped(Generic[M]):
    """The newest message of one kind, with the receiver's clock at arrival."""

    msg: M
    received: float


class Latest(Generic[M]):
    """Thread-safe holder of the newest message of one kind (receiver-side freshness)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._lock = threading.Lock()
        self._value: Stamped[M] | None = None

    def set(self, msg: M) -> None:
        with self._lock:
            self._value = Stamped(msg, self._clock())

    def get(self) -> Stamped[M] | None:
        with self._lock:
            return self._value

    def fresh(self, max_age_s: float) -> M | None:
        """The message if it arrived within `max_age_s` of the receiver's clock, else None."""
        with self._lock:
            v = self._value
        if v is None or self._clock() - v.received > max_age_s:
            return None
        return v.msg
