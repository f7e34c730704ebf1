"""The message bus every node talks through: a small protocol, a Zenoh and an in-memory bus.

    from screwrail.bus import ZenohBus, InMemoryBus
    with ZenohBus.connect("tcp/127.0.0.1:7447") as bus:
        bus.subscribe("screwrail/indy7/state/joint", lambda key, msg: ...)
        bus.publish("screwrail/indy7/cmd/torque", TorqueCommand(...))

Payloads are encoded and decoded by `schemas.codec` (one place for the wire format). A payload
that does not decode is counted under ``rejected.<SchemaError.reason>``, logged (rate-limited)
and dropped: the callback only ever sees a valid message of the key's type. A bus opened for
a robot states its joint count (``joints``): a joint state or torque command of another
count is refused (``rejected.wrong_joint_count``). Any other
exception out of the decoder (a defect: the codec raises only SchemaError) is counted under
``rejected.decoder_error``, logged with its traceback and dropped the same way: nothing a
peer sends leaves the bus. An exception raised by a callback is counted (``callback_errors``)
and logged; it never kills the bus.

Callbacks of `ZenohBus` run on Zenoh's threads; `InMemoryBus` delivers synchronously inside
`publish` (deterministic; what unit tests of node logic use).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Protocol, Self

from schemas import MAX_JOINTS, Message, SchemaError, decode, encode, resolve

log = logging.getLogger(__name__)

Callback = Callable[[str, Message], None]
"""(concrete key, decoded message) -> None."""

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where the router listens and clients connect unless configured (loopback only)."""


_LOG_EVERY_S = 5.0


class Subscription(Protocol):
    """Handle of one subscription."""

    def close(self) -> None:
        """Stop delivering to this subscription's callback."""


class Bus(Protocol):
    """What a node needs from the transport."""

    stats: BusStats
    joints: int | None
    """The joint count of the robot this bus serves, checked on every decode (None: any)."""

    def publish(self, key: str, msg: Message) -> None:
        """Encode `msg` (schemas.codec) and send it on the concrete `key`."""

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Send raw bytes on any key (fault injection and tests only)."""

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        """Deliver every valid message on keys matching `key_expr` to `callback`."""

    def close(self) -> None:
        """Undeclare everything and close the session; idempotent."""

    def __enter__(self) -> Self: ...

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None: ...


@dataclass
class BusStats:
    """Thread-safe counters of one bus (published as part of a node's NodeStats)."""

    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _c: Counter[str] = field(default_factory=Counter)
    _last_log: dict[str, float] = field(default_factory=dict, repr=False)

    def add(self, name: str, n: int = 1) -> None:
        """Add `n` to counter `name`."""
        with self._lock:
            self._c[name] += n

    def get(self, name: str) -> int:
        """Current value of counter `name` (0 if never counted)."""
        with self._lock:
            return self._c[name]

    def counters(self) -> dict[str, int]:
        """Snapshot: published, received, rejected.<reason>, callback_errors."""
        with self._lock:
            return dict(self._c)

    def rejected(self) -> dict[str, int]:
        """Rejections by SchemaError.reason."""
        with self._lock:
            return {k[9:]: v for k, v in self._c.items() if k.startswith("rejected.")}

    def should_log(self, what: str) -> bool:
        """Rate limit for warnings of one kind (at most one per 5 s)."""
        now = time.monotonic()
        with self._lock:
            last = self._last_log.get(what)
            if last is not None and now - last < _LOG_EVERY_S:
                return False
            self._last_log[what] = now
            return True


def check_joints(joints: int | None) -> int | None:
    """`joints` if it is None or a joint count 1..MAX_JOINTS, else a ValueError."""
    if joints is not None and (isinstance(joints, bool) or not isinstance(joints, int)
                               or not 1 <= joints <= MAX_JOINTS):
        raise ValueError(f"a robot's joint count is 1..{MAX_JOINTS}, got {joints!r}")
    return joints


class _BusBase:
    """Decode-and-dispatch shared by both buses."""

    def __init__(self, joints: int | None = None) -> None:
        self.stats = BusStats()
        self.joints = check_joints(joints)
        self._closed = False

    def _deliver(self, key: str, payload: bytes, callback: Callback) -> None:
        self.stats.add("received")
        try:
            msg = decode(key, payload, joints=self.joints)
        except SchemaError as exc:
            self.stats.add(f"rejected.{exc.reason}")
            if self.stats.should_log(f"rejected.{exc.reason}"):
                log.warning(
                    "rejected payload on %s: %s (%d so far with this reason)",
                    key,
                    exc,
                    self.stats.get(f"rejected.{exc.reason}"),
                )
            return
        except Exception:  # belt and braces: a decoder defect drops the payload, counted
            self.stats.add("rejected.decoder_error")
            if self.stats.should_log("rejected.decoder_error"):
                log.exception("decoder failed on a payload on %s (%d so far)", key,
                              self.stats.get("rejected.decoder_error"))
            return
        try:
            callback(key, msg)
        except Exception:
            self.stats.add("callback_errors")
            if self.stats.should_log("callback_errors"):
                log.exception("callback for %s failed on a %s message", key, msg.type)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:  # pragma: no cover - overridden
        self._closed = True


# ---- key expressions -------------------------------------------------------------------


def key_matches(key_expr: str, key: str) -> bool:
    """Zenoh key-expression match of a concrete `key`: ``*`` = one chunk, ``**`` = any number.

    Only whole-chunk wildcards (what this project uses); ``$*`` sub-chunk wildcards are not
    supported and match literally.
    """
    return _match(key_expr.split("/"), key.split("/"))


def _match(pat: Sequence[str], parts: Sequence[str]) -> bool:
    if not pat:
        return not parts
    head = pat[0]
    if head == "**":
        return any(_match(pat[1:], parts[i:]) for i in range(len(parts) + 1))
    if not parts:
        return False
    if head == "*" or head == parts[0]:
        return _match(pat[1:], parts[1:])
    return False


# ---- in memory ------------------------------------------------------------------------


class _MemorySubscription:
    def __init__(self, bus: InMemoryBus, key_expr: str, callback: Callback) -> None:
        self._bus = bus
        self.key_expr = key_expr
        self.callback = callback

    def close(self) -> None:
        self._bus._unsubscribe(self)


class InMemoryBus(_BusBase):
    """A bus inside one process: `publish` encodes, then decodes and calls every matching
    subscriber synchronously, in subscription order (deterministic). Several nodes may share
    one instance. Re-entrant: a callback may publish. `joints`: as `ZenohBus`."""

    def __init__(self, joints: int | None = None) -> None:
        super().__init__(joints)
        self._subs: list[_MemorySubscription] = []
        self._lock = threading.RLock()

    def publish(self, key: str, msg: Message) -> None:
        resolve(key)  # same key check as ZenohBus: unknown keys raise UnknownKeyError
        self.publish_raw(key, encode(msg))

    def publish_raw(self, key: str, payload: bytes) -> None:
        if self._closed:
            raise RuntimeError("publish on a closed InMemoryBus")
        self.stats.add("published")
        with self._lock:
            targets = [s for s in self._subs if key_matches(s.key_expr, key)]
        for sub in targets:
            self._deliver(key, bytes(payload), sub.callback)

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        sub = _MemorySubscription(self, key_expr, callback)
        with self._lock:
            self._subs.append(sub)
        return sub

    def _unsubscribe(self, sub: _MemorySubscription) -> None:
        with self._lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def close(self) -> None:
        with self._lock:
            self._subs.clear()
        self._closed = True


# ---- Zenoh ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ZenohSettings:
    """How to open a Zenoh session.

    mode: "client" (every service) or "router" (`screwrail run router`) or "peer".
    connect: endpoints to connect to (clients: the router's).
    listen: endpoints to listen on (router: loopback by default; clients: none).
    connect_timeout_s: how long a client keeps trying to reach the router before failing.
    config_file: optional json5 Zenoh config loaded first (e.g. access control, TLS); the
        fields above are then inserted over it.
    """

    mode: str = "client"
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    listen: tuple[str, ...] = ()
    connect_timeout_s: float = 10.0
    config_file: str | None = None
    extra: tuple[tuple[str, str], ...] = ()
    """(path, json5 value) pairs inserted last, e.g. ("transport/auth/usrpwd/user", '"ctl"')."""

    def to_config(self) -> Any:
        """The zenoh.Config these settings describe."""
        import zenoh

        cfg = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        cfg.insert_json5("mode", json.dumps(self.mode))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        if self.mode == "client":
            ms = int(self.connect_timeout_s * 1000)
            cfg.insert_json5("connect/timeout_ms", json.dumps({"client": ms}))
        for path, value in self.extra:
            cfg.insert_json5(path, value)
        return cfg


def split_endpoints(text: str) -> tuple[str, ...]:
    """``"tcp/a:1,tcp/b:2"`` -> ("tcp/a:1", "tcp/b:2")."""
    return tuple(e.strip() for e in text.split(",") if e.strip())


class _ZenohSubscription:
    def __init__(self, bus: ZenohBus, sub: Any) -> None:
        self._bus = bus
        self._sub = sub
        self._closed = False

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._sub.undeclare()
            except Exception:  # session already closed
                log.debug("undeclare after session close", exc_info=True)


class ZenohBus(_BusBase):
    """A bus over one Zenoh session (client of a router by default).

    Publishers are declared once per key: motion-path keys (KeySpec.realtime) are express
    (no batching) at Priority.REAL_TIME; other keys are batched at Priority.DATA. All are
    reliable with congestion control BLOCK: in paced lock-step a dropped torque command would
    stall the loop for the fault limit, and the freshness rules (not drops) handle lateness.

    `joints`: the joint count of the robot the session serves; a joint state or torque command
    of another count is refused on receipt (None: any count, as a recorder of several robots).
    """

    def __init__(self, settings: ZenohSettings = ZenohSettings(),
                 joints: int | None = None) -> None:
        import zenoh

        super().__init__(joints)
        self.settings = settings
        self._zenoh = zenoh
        try:
            self.session = zenoh.open(settings.to_config())
        except zenoh.ZError as exc:
            raise ConnectionError(
                f"cannot open a Zenoh {settings.mode} session (connect={list(settings.connect)}, "
                f"listen={list(settings.listen)}): {exc}"
            ) from exc
        self._lock = threading.Lock()
        self._publishers: dict[str, Any] = {}
        self._subs: list[_ZenohSubscription] = []
        self.drop_when_congested = False
        """Publishers declared from now on drop instead of blocking when the link is
        congested: a real-time loop's observers take the newest message, and a blocked put
        would hold the loop's process (set by the real-time driver before it publishes)."""

    @classmethod
    def connect(cls, endpoints: str | Iterable[str] = DEFAULT_ENDPOINT,
                joints: int | None = None, **kw: Any) -> ZenohBus:
        """A client session connected to the router at `endpoints` (comma-separated ok), for a
        robot of `joints` joints (None: any); `kw` are `ZenohSettings` fields."""
        eps = split_endpoints(endpoints) if isinstance(endpoints, str) else tuple(endpoints)
        return cls(ZenohSettings(mode="client", connect=eps, **kw), joints=joints)

    def _publisher(self, key: str) -> Any:
        pub = self._publishers.get(key)
        if pub is not None:
            return pub
        z = self._zenoh
        try:
            fast = resolve(key).spec.realtime
        except SchemaError:
            fast = False  # publish_raw on a key outside the table
        with self._lock:
            pub = self._publishers.get(key)
            if pub is None:
                pub = self.session.declare_publisher(
                    key,
                    express=fast,
                    priority=z.Priority.REAL_TIME if fast else z.Priority.DATA,
                    congestion_control=(z.CongestionControl.DROP if self.drop_when_congested
                                        else z.CongestionControl.BLOCK),
                )
                self._publishers[key] = pub
        return pub

    def publish(self, key: str, msg: Message) -> None:
        resolve(key)
        self.publish_raw(key, encode(msg))

    def publish_raw(self, key: str, payload: bytes) -> None:
        if self._closed:
            raise RuntimeError(f"publish on {key} after the bus was closed")
        self._publisher(key).put(payload)
        self.stats.add("published")

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        def on_sample(sample: Any) -> None:
            self._deliver(str(sample.key_expr), sample.payload.to_bytes(), callback)

        sub = _ZenohSubscription(self, self.session.declare_subscriber(key_expr, on_sample))
        with self._lock:
            self._subs.append(sub)
        return sub

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with self._lock:
            subs, self._subs = self._subs, []
            pubs, self._publishers = list(self._publishers.values()), {}
        for s in subs:
            s.close()
        for p in pubs:
            try:
                p.undeclare()
            except Exception:
                log.debug("publisher undeclare failed", exc_info=True)
        self.session.close()


def open_router(listen: Iterable[str] = (DEFAULT_ENDPOINT,), **kw: Any) -> Any:
    """Open a Zenoh session in router mode listening on `listen`; returns the session."""
    import zenoh

    settings = ZenohSettings(mode="router", connect=(), listen=tuple(listen), **kw)
    try:
        return zenoh.open(settings.to_config())
    except zenoh.ZError as exc:
        raise ConnectionError(f"cannot start a Zenoh router on {list(listen)}: {exc}") from exc
