"""Physical limits: every number on the wire is bounded, rejected outside with its reason."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

import schemas as s
from schemas import limits
from schemas.constraint import line_problem
from schemas.export import json_schema

ROOT = Path(__file__).resolve().parents[2]
ROBOT = "indy7"

# Numbers bounded by a norm rule instead of an interval (the codec checks the norm).
UNIT_VECTORS = {("Pose", "quaternion_xyzw"), ("ConstraintEstimate", "axis")}


def key(cls: type[s.Message]) -> str:
    return s.key_for(cls, ROBOT, "controller" if cls is s.NodeStats else None)


def _resolve(schema: dict[str, Any], node: dict[str, Any]) -> dict[str, Any]:
    ref = node.get("$ref")
    if ref is None:
        return node
    return _resolve(schema, schema["$defs"][ref.split("/")[-1]])


def _unbounded(schema: dict[str, Any], node: dict[str, Any], where: tuple[str, str],
               out: list[str]) -> None:
    node = _resolve(schema, node)
    if node.get("type") in ("number", "integer"):
        bounded = "const" in node or ("minimum" in node and "maximum" in node)
        if where not in UNIT_VECTORS and not bounded:
            out.append(".".join(where))
        return
    for option in node.get("anyOf", []):
        _unbounded(schema, option, where, out)
    if "items" in node:
        _unbounded(schema, node["items"], where, out)
    if isinstance(node.get("additionalProperties"), dict):
        _unbounded(schema, node["additionalProperties"], where, out)
    title = node.get("title", where[0])
    for name, prop in node.get("properties", {}).items():
        _unbounded(schema, prop, (title, name), out)


@pytest.mark.parametrize("cls", s.MESSAGE_TYPES, ids=lambda c: c.__name__)
def test_every_number_has_a_stated_range(cls):
    schema = json_schema(cls)
    out: list[str] = []
    _unbounded(schema, schema, (cls.__name__, ""), out)
    assert not out, f"numbers without minimum/maximum in {cls.__name__}: {out}"


def _number_paths(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if isinstance(node, bool):
        return []
    if isinstance(node, float):
        return [path]
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _number_paths(v, (*path, k))]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in _number_paths(v, (*path, i))]
    return []


def _put(d: Any, path: tuple[Any, ...], value: Any) -> None:
    for part in path[:-1]:
        d = d[part]
    d[path[-1]] = value


def _field(path: tuple[Any, ...]) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def _cases(samples: dict[type[s.Message], s.Message]) -> list[tuple[Any, ...]]:
    cases = []
    for cls, msg in samples.items():
        wire = json.loads(s.encode(msg))
        for path in _number_paths(wire):
            limit = limits.limit_at(cls, path)
            if limit is not None:
                cases.append((cls, path, limit))
    return cases


def test_every_float_of_the_samples_has_a_limit(samples):
    """Each float leaf of every sample message is a bounded quantity (or a unit vector)."""
    missing = []
    for cls, msg in samples.items():
        wire = json.loads(s.encode(msg))
        for path in _number_paths(wire):
            unit = "quaternion_xyzw" in path or (cls is s.ConstraintEstimate and path[0] == "axis")
            if limits.limit_at(cls, path) is None and not unit:
                missing.append(f"{cls.__name__}.{_field(path)}")
    assert not missing


def test_out_of_range_values_rejected_with_the_limit_reason(samples):
    cases = _cases(samples)
    assert {c[2] for c in cases} == set(limits.LIMITS), "a limit no sample field exercises"
    for cls, path, limit in cases:
        for value in (limit.high * 1.5 + 1.0, limit.low * 1.5 - 1.0, 1.67e231, -1e308):
            wire = json.loads(s.encode(samples[cls]))
            _put(wire, path, value)
            with pytest.raises(s.InvalidFieldError) as info:
                s.decode(key(cls), json.dumps(wire).encode())
            err = info.value
            assert err.reason == limit.reason, (cls.__name__, path, value, str(err))
            assert err.field == _field(path)
            assert f"[{limit.low:g}, {limit.high:g}]" in err.detail


def test_values_at_the_limits_construct(samples):
    """The interval is closed: both ends are valid values of the field's type."""
    for _cls, path, limit in _cases(samples):
        for value in (limit.low, limit.high):
            wire = json.loads(s.encode(samples[_cls]))
            _put(wire, path, value)
            try:
                s.decode(key(_cls), json.dumps(wire).encode())
            except s.InvalidFieldError as err:  # only a cross-field rule may object
                assert err.reason in ("non_unit_line",), (path, value, str(err))


def test_reasons_are_counter_labels():
    pattern = re.compile(s.base.LABEL_PATTERN)
    assert len(limits.REASONS) == len(limits.LIMITS)
    for reason in limits.REASONS:
        assert pattern.fullmatch(f"rejected.{reason}")


def test_huge_line_component_is_a_schema_error(samples):
    """A line component of 1.67e231 once overflowed `(c / rho) ** 2` in the unit-line rule."""
    wire = json.loads(s.encode(samples[s.ConstraintEstimate]))
    wire["line"][0] = 1.67e231
    with pytest.raises(s.InvalidFieldError) as info:
        s.decode(key(s.ConstraintEstimate), json.dumps(wire).encode())
    assert info.value.reason == "line_out_of_range"


def test_unit_line_rule_never_raises():
    for line, rho in [((1.67e231, 0, 0, 0, 0, 1), 0.1), ((1e300,) * 6, 1e-300), ((0.0,) * 6, 1.0)]:
        problem = line_problem("line", line, rho)
        assert problem is not None and problem.reason == "non_unit_line"
    assert line_problem("line", (0.1, 0, 0, 0, 0, 0), 0.1) is None


def test_docs_table_states_every_limit():
    text = (ROOT / "docs" / "messages.md").read_text()
    section = text.split("## Physical limits", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
        if len(cells) >= 4 and cells[0] in {lim.quantity for lim in limits.LIMITS}:
            rows[cells[0]] = cells
    assert set(rows) == {lim.quantity for lim in limits.LIMITS}
    for lim in limits.LIMITS:
        cells = rows[lim.quantity]
        assert f"{lim.low:g}" in cells[2] and f"{lim.high:g}" in cells[2], cells
        assert lim.reason in cells[3], cells
