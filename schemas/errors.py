"""The one exception family of the message layer.

Every rejection at the edge raises a `SchemaError` subclass. Each carries a short, stable
`reason` string (nodes count rejections by it), the offending `field` as a dotted path
(``pose.quaternion_xyzw``, ``q[3]``; empty when the whole payload is at fault), the Zenoh
`key` and the expected `message_type` when known.
"""

from __future__ import annotations


class SchemaError(Exception):
    """Root of every message-layer error."""

    reason: str = "schema_error"

    def __init__(
        self,
        detail: str,
        *,
        field: str = "",
        key: str = "",
        message_type: str = "",
        reason: str | None = None,
    ) -> None:
        self.detail = detail
        self.field = field
        self.key = key
        self.message_type = message_type
        if reason is not None:
            self.reason = reason
        super().__init__(self._compose())

    def _compose(self) -> str:
        where = ".".join(p for p in (self.message_type, self.field) if p)
        text = f"{where}: {self.detail}" if where else self.detail
        if self.key:
            text += f" (key {self.key!r})"
        return f"[{self.reason}] {text}"


class DecodeError(SchemaError):
    """The payload is not a JSON object (garbage bytes, invalid UTF-8, an array, ...)."""

    reason = "invalid_json"


class PayloadTooLargeError(SchemaError):
    """The payload exceeds `schemas.codec.MAX_PAYLOAD_BYTES`."""

    reason = "too_large"


class UnknownVersionError(SchemaError):
    """`schema_version` is missing from the wire or is not one this code understands."""

    reason = "unknown_version"


class WrongTypeError(SchemaError):
    """The payload's `type` discriminator is not the one the key carries."""

    reason = "wrong_type"


class InvalidFieldError(SchemaError):
    """A field is invalid: NaN/Inf, wrong vector length, non-unit quaternion, missing, ..."""

    reason = "invalid_value"


class UnknownKeyError(SchemaError):
    """The key expression is not in `schemas.keys.KEYS`, or a key part is malformed."""

    reason = "unknown_key"
