"""The dataflow in code: ONE table mapping each Zenoh key expression to its message type.

Keys are ``screwrail/{robot}/<suffix>``; the stats key's suffix is ``stats/{service}``.
`publishers` lists the services allowed to publish on a key (the router's access control is
generated from it); `subscribers` documents who reads it. "simulator" stands for whatever
drives the robot (MuJoCo here, a real robot driver elsewhere); "supervisor" is the
`screwrail` CLI or an experiment runner.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

from schemas.base import SERVICE_NAME_PATTERN, Message
from schemas.constraint import ConstraintEstimate, Setpoint
from schemas.errors import UnknownKeyError
from schemas.registry import type_name
from schemas.robot import JointState, TcpState, TorqueCommand, Wrench
from schemas.sim import SimGroundTruth
from schemas.supervision import ControllerMode, NodeStats, SafetyEvent
from schemas.teleop import HapticFeedback, OperatorCommand

PREFIX = "screwrail"
ROBOT_ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"
_ROBOT_RE = re.compile(ROBOT_ID_PATTERN)
_SERVICE_RE = re.compile(SERVICE_NAME_PATTERN)

SERVICES: tuple[str, ...] = (
    "simulator",
    "controller",
    "reshaper",
    "identifier",
    "operator_bridge",
    "telemetry",
    "summary",
    "supervisor",
)
"""Service roles appearing in the table."""

ANY_SERVICE = "{service}"
"""Publisher placeholder: the service named in the key itself."""


@dataclass(frozen=True)
class KeySpec:
    """One row of the dataflow table."""

    suffix: str
    """Key after ``screwrail/{robot}/``; may contain ``{service}``."""
    message: type[Message]
    publishers: tuple[str, ...]
    subscribers: tuple[str, ...]
    rate: str
    """Nominal publication rate, for documentation and sanity checks."""
    realtime: bool = False
    """On the 1 kHz motion path: publish express (unbatched) with real-time priority."""
    joints: tuple[str, ...] = ()
    """Fields carrying one value per joint of the robot: n = its joint count (1..MAX_JOINTS,
    `schemas.base`), the same n in each; a receiver that states its robot's n refuses
    another (`schemas.codec.decode`, reason ``wrong_joint_count``)."""

    @property
    def template(self) -> str:
        """Full key template, e.g. ``screwrail/{robot}/state/joint``."""
        return f"{PREFIX}/{{robot}}/{self.suffix}"

    @property
    def per_service(self) -> bool:
        """True when the key contains a ``{service}`` part."""
        return "{service}" in self.suffix


KEYS: tuple[KeySpec, ...] = (
    KeySpec("state/joint", JointState, ("simulator",),
            ("controller", "telemetry", "summary"), "1 kHz", realtime=True,
            joints=("q", "dq", "tau_measured")),
    KeySpec("state/wrench", Wrench, ("simulator",),
            ("controller", "identifier", "telemetry", "summary"), "1 kHz", realtime=True),
    KeySpec("state/tcp", TcpState, ("controller",),
            ("identifier", "operator_bridge", "telemetry", "summary"), "1 kHz", realtime=True),
    KeySpec("cmd/torque", TorqueCommand, ("controller",),
            ("simulator", "telemetry", "summary"), "1 kHz", realtime=True, joints=("tau",)),
    KeySpec("operator/command", OperatorCommand, ("operator_bridge",),
            ("reshaper", "identifier", "telemetry", "summary"), "50 Hz"),
    KeySpec("operator/haptic", HapticFeedback, ("controller",),
            ("operator_bridge", "telemetry", "summary"), "on event"),
    KeySpec("reshaper/setpoint", Setpoint, ("reshaper",),
            ("controller", "telemetry", "summary"), "50 Hz"),
    KeySpec("identifier/constraint", ConstraintEstimate, ("identifier",),
            ("reshaper", "controller", "telemetry", "summary"), "on each refit"),
    KeySpec("controller/mode", ControllerMode, ("supervisor", "operator_bridge"),
            ("controller", "simulator", "telemetry", "summary"), "on change"),
    KeySpec("events/safety", SafetyEvent, ("controller", "simulator"),
            ("operator_bridge", "telemetry", "summary", "supervisor"), "on event"),
    KeySpec("sim/ground_truth", SimGroundTruth, ("simulator",),
            ("telemetry", "summary", "supervisor"), "1 kHz (sim only)"),
    KeySpec("stats/{service}", NodeStats, (ANY_SERVICE,),
            ("telemetry", "summary", "supervisor"), "1 Hz"),
)

_BY_MESSAGE: dict[type[Message], KeySpec] = {s.message: s for s in KEYS}
_BY_SUFFIX: dict[str, KeySpec] = {s.suffix: s for s in KEYS if not s.per_service}
_STATS = _BY_MESSAGE[NodeStats]


@dataclass(frozen=True)
class ResolvedKey:
    """A concrete key split into its table row and parts."""

    key: str
    spec: KeySpec
    robot: str
    service: str | None

    @property
    def publishers(self) -> tuple[str, ...]:
        """Services allowed to publish on this concrete key."""
        return tuple(
            self.service if p == ANY_SERVICE and self.service else p for p in self.spec.publishers
        )


def spec_for(message: type[Message]) -> KeySpec:
    """The table row of a message class."""
    try:
        return _BY_MESSAGE[message]
    except KeyError:
        raise UnknownKeyError(f"{message.__name__} has no key in schemas.keys.KEYS") from None


def joint_fields(message: type[Message]) -> tuple[str, ...]:
    """The fields of `message` that carry one value per joint (none for most messages)."""
    spec = _BY_MESSAGE.get(message)
    return spec.joints if spec is not None else ()


def _check_part(value: str, regex: re.Pattern[str], what: str) -> None:
    if not regex.fullmatch(value):
        raise UnknownKeyError(f"{what} {value!r} does not match {regex.pattern}", field=what)


def key_for(message: type[Message], robot: str, service: str | None = None) -> str:
    """The concrete key for `message` on `robot` (``service`` only for per-service keys)."""
    spec = spec_for(message)
    _check_part(robot, _ROBOT_RE, "robot")
    if spec.per_service:
        if service is None:
            raise UnknownKeyError(f"key {spec.template!r} needs a service name", field="service")
        _check_part(service, _SERVICE_RE, "service")
        return spec.template.format(robot=robot, service=service)
    if service is not None:
        raise UnknownKeyError(f"key {spec.template!r} takes no service name", field="service")
    return spec.template.format(robot=robot)


def subscription_for(message: type[Message], robot: str = "*") -> str:
    """A key expression matching `message` on `robot` (default any robot, any service)."""
    if robot != "*":
        _check_part(robot, _ROBOT_RE, "robot")
    spec = spec_for(message)
    return f"{PREFIX}/{robot}/{spec.suffix.replace('{service}', '*')}"


def all_keys_for(robot: str) -> str:
    """A key expression matching every key of `robot` (what telemetry subscribes to)."""
    _check_part(robot, _ROBOT_RE, "robot")
    return f"{PREFIX}/{robot}/**"


@lru_cache(maxsize=1024)
def resolve(key: str) -> ResolvedKey:
    """Split a concrete key into its table row, robot id and service; UnknownKeyError if none."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != PREFIX:
        raise UnknownKeyError(f"not a {PREFIX}/{{robot}}/... key", key=key)
    robot = parts[1]
    if not _ROBOT_RE.fullmatch(robot):
        raise UnknownKeyError(f"robot id {robot!r} does not match {ROBOT_ID_PATTERN}", key=key)
    suffix = "/".join(parts[2:])
    spec = _BY_SUFFIX.get(suffix)
    if spec is not None:
        return ResolvedKey(key, spec, robot, None)
    if len(parts) == 4 and parts[2] == "stats":
        if not _SERVICE_RE.fullmatch(parts[3]):
            raise UnknownKeyError(
                f"service {parts[3]!r} does not match {SERVICE_NAME_PATTERN}", key=key
            )
        return ResolvedKey(key, _STATS, robot, parts[3])
    known = ", ".join(s.suffix for s in KEYS)
    raise UnknownKeyError(f"unknown key suffix {suffix!r}; known: {known}", key=key)


def message_type_for(key: str) -> type[Message]:
    """The message class carried by a concrete key."""
    return resolve(key).spec.message


def type_name_for(key: str) -> str:
    """The `type` discriminator carried by a concrete key."""
    return type_name(message_type_for(key))
