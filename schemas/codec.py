"""Wire codec: pydantic JSON (UTF-8), validated on decode, for every key.

One format for every topic: pydantic's Rust JSON path does encode+decode of a JointState in
about 6 µs p50 with full validation (bench/codec.py), well inside the 20 µs aim, so no binary
format is needed and the JSON Schemas in `schemas/json/` are the whole contract.

Decoding is strict (no type coercion: ``"1"`` is not a number, ``true`` is not 1). Every
number must lie in its quantity's physical range (`schemas.limits`; a value outside is
rejected with the limit's reason, e.g. ``position_out_of_range``). Every rejection raises a
`schemas.errors.SchemaError` subclass naming the field, and nothing else leaves `decode`:
an unexpected failure of a check is reported with reason ``check_failed``, never as a bare
exception. After the schema,
decoding checks the rules across fields that JSON Schema cannot express
(`Message.wire_problem`: unit `axis`, `line` unit in the ρ metric) and the joint count: the
joint fields of a message (`KeySpec.joints`: JointState's q, dq, tau_measured, TorqueCommand's
tau) carry the same n values (reason ``wrong_length``), and when the receiver states the joint
count of the robot it serves (``joints=n``; a bus opened for a robot passes it), a message of
another n is refused (reason ``wrong_joint_count``): a 7-joint command never reaches a 6-joint
arm. Encoding checks none of these, so in-process code may still build such a message (e.g.
to test a consumer's handling).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any, TypeVar

from pydantic import ValidationError

from schemas.base import Message
from schemas.errors import (
    DecodeError,
    InvalidFieldError,
    PayloadTooLargeError,
    SchemaError,
    UnknownVersionError,
    WrongTypeError,
)
from schemas.keys import ResolvedKey, joint_fields, resolve
from schemas.limits import limit_at
from schemas.registry import type_name

MAX_PAYLOAD_BYTES = 64 * 1024
"""Largest payload encoded or decoded [bytes]; larger frames are rejected unread."""

M = TypeVar("M", bound=Message)

_REASON_BY_PYDANTIC_TYPE = {
    "finite_number": "non_finite",
    "too_short": "wrong_length",
    "too_long": "wrong_length",
    "non_unit_quaternion": "non_unit_quaternion",
    "missing": "missing_field",
    "extra_forbidden": "unexpected_field",
}

_HEADER_FIELDS = ("schema_version", "type")

_JOINT_FIELDS: dict[type[Message], tuple[str, ...]] = {}
"""joint_fields(cls) by message class, filled on first use."""

# pydantic error types of a number outside its Field(ge=..., le=...) interval
_RANGE_ERRORS = frozenset({"greater_than", "greater_than_equal", "less_than", "less_than_equal"})


def encode(msg: Message) -> bytes:
    """Serialise a validated message to UTF-8 JSON bytes."""
    if not isinstance(msg, Message):
        raise TypeError(f"encode() takes a schemas Message, got {type(msg).__name__}")
    payload = msg.__pydantic_serializer__.to_json(msg)
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise PayloadTooLargeError(
            f"encoded size {len(payload)} B exceeds {MAX_PAYLOAD_BYTES} B",
            message_type=msg.type,
        )
    return payload


def decode(key: str, payload: bytes | bytearray | memoryview, *,
           joints: int | None = None) -> Message:
    """Decode a payload received on `key`; the key decides which message type is accepted.

    `joints`: the joint count of the robot the receiver serves; a message with joint fields
    of another length is refused (None: any count 1..MAX_JOINTS, the same in every field).
    With Zenoh: ``decode(str(sample.key_expr), sample.payload.to_bytes(), joints=6)``.
    """
    resolved = resolve(key)
    return _checked(resolved, _validate(resolved.spec.message, payload, key, joints))


def decode_as(cls: type[M], payload: bytes | bytearray | memoryview, *, key: str = "",
              joints: int | None = None) -> M:
    """Decode a payload that must be a `cls` message: the typed variant of `decode`.

    When `key` is given it must be a key carrying `cls` (else `WrongTypeError`).
    """
    if not key:
        return _validate(cls, payload, "", joints)
    resolved = resolve(key)
    if resolved.spec.message is not cls:
        raise WrongTypeError(
            f"decode_as({cls.__name__}) on a key carrying {resolved.spec.message.__name__}",
            key=key,
            message_type=type_name(resolved.spec.message),
            reason="wrong_key",
        )
    msg = _validate(cls, payload, key, joints)
    _checked(resolved, msg)
    return msg


def _checked(resolved: ResolvedKey, msg: Message) -> Message:
    """Key-level rules: a per-service key's message names the same service."""
    if resolved.service is not None:
        got = getattr(msg, "service", None)
        if got != resolved.service:
            raise InvalidFieldError(
                f"service {got!r} differs from the key's {resolved.service!r}",
                field="service",
                key=resolved.key,
                message_type=type_name(resolved.spec.message),
            )
    return msg


def _validate(cls: type[M], payload: bytes | bytearray | memoryview, key: str,
              joints: int | None = None) -> M:
    expected = type_name(cls)
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise DecodeError(
            f"payload must be bytes, got {type(payload).__name__}",
            key=key,
            message_type=expected,
            reason="not_bytes",
        )
    size = payload.nbytes if isinstance(payload, memoryview) else len(payload)
    if size > MAX_PAYLOAD_BYTES:
        raise PayloadTooLargeError(
            f"payload of {size} B exceeds {MAX_PAYLOAD_BYTES} B",
            key=key,
            message_type=expected,
        )
    data = payload.tobytes() if isinstance(payload, memoryview) else payload
    try:
        msg = cls.__pydantic_validator__.validate_json(data, strict=True)
    except ValidationError as exc:
        raise _translate(exc.errors(include_url=False), key, expected, cls) from None
    except (ValueError, RecursionError) as exc:  # defensive: parser limits
        raise DecodeError(f"unreadable payload: {exc}", key=key, message_type=expected) from None
    except Exception as exc:  # defensive: nothing but a SchemaError leaves the codec
        raise DecodeError(
            f"unreadable payload: {type(exc).__name__}: {exc}", key=key, message_type=expected,
            reason="check_failed",
        ) from None
    missing = [f for f in _HEADER_FIELDS if f not in msg.model_fields_set]
    if missing:
        error = UnknownVersionError if missing[0] == "schema_version" else InvalidFieldError
        raise error(
            "field required on the wire",
            field=missing[0],
            key=key,
            message_type=expected,
            reason="missing_field",
        )
    try:
        problem = msg.wire_problem()
    except Exception as exc:  # defensive: the limits keep the rules' arithmetic finite
        raise InvalidFieldError(
            f"cross-field check failed: {type(exc).__name__}: {exc}", key=key,
            message_type=expected, reason="check_failed",
        ) from None
    if problem is not None:
        raise InvalidFieldError(
            problem.detail, field=problem.field, key=key, message_type=expected,
            reason=problem.reason,
        )
    fields = _JOINT_FIELDS.get(cls)
    if fields is None:
        fields = _JOINT_FIELDS[cls] = joint_fields(cls)
    if fields:  # the common case costs a len() per joint field
        n = len(getattr(msg, fields[0]))
        wrong = joints is not None and n != joints
        for name in fields[1:]:
            wrong = wrong or len(getattr(msg, name)) != n
        if wrong:
            _check_joints(msg, fields, joints, key, expected)
    return msg  # type: ignore[no-any-return]


def _check_joints(msg: Message, fields: tuple[str, ...], joints: int | None, key: str,
                  expected: str) -> None:
    """Every joint field carries the same n values; n is the robot's when `joints` is given.

    A field whose length differs from the others' (the most common length; a tie goes to the
    first field) is named."""
    lengths = {name: len(getattr(msg, name)) for name in fields}
    n = Counter(lengths.values()).most_common(1)[0][0]
    for name, got in lengths.items():
        if got != n:
            others = ", ".join(f for f in fields if lengths[f] == n)
            raise InvalidFieldError(
                f"{got} values, but {others} {'has' if ',' not in others else 'have'} {n}: "
                "every joint field carries one value per joint", field=name, key=key,
                message_type=expected, reason="wrong_length")
    if joints is not None and n != joints:
        raise InvalidFieldError(
            f"{n} joints, but this receiver's robot has {joints}", field=fields[0], key=key,
            message_type=expected, reason="wrong_joint_count")


def _field_path(loc: Sequence[int | str]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else part
    return out


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _translate(
    errors: Sequence[Any], key: str, expected: str, cls: type[Message]
) -> SchemaError:
    """Map pydantic errors to one SchemaError: version, then type, then the first field."""
    for err in errors:
        if err["type"] == "json_invalid":
            return DecodeError(
                f"invalid JSON: {err.get('ctx', {}).get('error', err['msg'])}",
                key=key,
                message_type=expected,
            )
        if not err["loc"]:
            return DecodeError(
                f"payload must be a JSON object: {err['msg']}",
                key=key,
                message_type=expected,
                reason="not_an_object",
            )
    for err in errors:
        if tuple(err["loc"]) == ("schema_version",):
            return UnknownVersionError(
                f"{err['msg']} (got {_short(err.get('input'))})",
                field="schema_version",
                key=key,
                message_type=expected,
            )
    for err in errors:
        if tuple(err["loc"]) == ("type",):
            return WrongTypeError(
                f"this key carries {expected!r} messages, got type {_short(err.get('input'))}",
                field="type",
                key=key,
                message_type=expected,
            )
    first = errors[0]
    extra = f"; and {len(errors) - 1} more" if len(errors) > 1 else ""
    limit = limit_at(cls, first["loc"]) if first["type"] in _RANGE_ERRORS else None
    if limit is not None:
        return InvalidFieldError(
            f"{limit.describe(first.get('input'))}{extra}",
            field=_field_path(first["loc"]),
            key=key,
            message_type=expected,
            reason=limit.reason,
        )
    shown = "" if first["type"] == "missing" else f" (got {_short(first.get('input'))})"
    return InvalidFieldError(
        f"{first['msg']}{shown}{extra}",
        field=_field_path(first["loc"]),
        key=key,
        message_type=expected,
        reason=_REASON_BY_PYDANTIC_TYPE.get(first["type"], "invalid_value"),
    )
