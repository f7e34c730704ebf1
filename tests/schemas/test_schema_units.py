"""The codec rejects a non-unit `axis` and a `line` that is not unit in the rho metric."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

import schemas as s
from schemas.constraint import UNIT_NORM_TOL

ROBOT = "indy7"


def _wire(msg: s.Message) -> dict[str, Any]:
    return json.loads(s.encode(msg))


def _decode(cls: type[s.Message], d: dict[str, Any]) -> s.Message:
    return s.decode(s.key_for(cls, ROBOT), json.dumps(d).encode())


def _w_norm(line: list[float], rho: float) -> float:
    return math.sqrt(sum((c / rho) ** 2 for c in line[:3]) + sum(c * c for c in line[3:]))


@pytest.mark.parametrize("scale", [1 + 3e-6, 1 - 3e-6, 0.5, 0.0])
def test_non_unit_axis_rejected_with_reason(scale: float, samples) -> None:
    d = _wire(samples[s.ConstraintEstimate])
    d["axis"] = [c * scale for c in d["axis"]]
    with pytest.raises(s.InvalidFieldError) as info:
        _decode(s.ConstraintEstimate, d)
    assert info.value.reason == "non_unit_axis"
    assert info.value.field == "axis"
    assert "non_unit_axis" in str(info.value) and "axis norm" in str(info.value)


@pytest.mark.parametrize("cls", [s.ConstraintEstimate, s.Setpoint], ids=s.type_name)
@pytest.mark.parametrize("scale", [1 + 3e-6, 1 - 3e-6, 10.0])
def test_line_not_unit_in_the_rho_metric_rejected(cls, scale: float, samples) -> None:
    d = _wire(samples[cls])
    assert abs(_w_norm(d["line"], d["rho"]) - 1.0) < 1e-12  # the sample is valid
    d["line"] = [c * scale for c in d["line"]]
    with pytest.raises(s.InvalidFieldError) as info:
        _decode(cls, d)
    assert info.value.reason == "non_unit_line" and info.value.field == "line"


@pytest.mark.parametrize("cls", [s.ConstraintEstimate, s.Setpoint], ids=s.type_name)
def test_line_euclidean_unit_but_not_in_w_rejected(cls, samples) -> None:
    """A line normalised in the Euclidean norm (a common mistake) is not unit in W."""
    d = _wire(samples[cls])
    line = np.array(d["line"])
    d["line"] = list(line / np.linalg.norm(line))
    with pytest.raises(s.InvalidFieldError) as info:
        _decode(cls, d)
    assert info.value.reason == "non_unit_line"


def test_setpoint_line_without_rho_rejected(samples) -> None:
    d = _wire(samples[s.Setpoint])
    d["rho"] = None
    with pytest.raises(s.InvalidFieldError) as info:
        _decode(s.Setpoint, d)
    assert info.value.reason == "non_unit_line" and "rho" in str(info.value)


@pytest.mark.parametrize("decimals", [12, 9])
def test_rounded_unit_fields_accepted(decimals: int, samples) -> None:
    """What a logger or the identifier node (12 decimals) writes still decodes."""
    for cls in (s.ConstraintEstimate, s.Setpoint):
        d = _wire(samples[cls])
        d["line"] = [round(c, decimals) for c in d["line"]]
        if "axis" in d:
            d["axis"] = [round(c, decimals) for c in d["axis"]]
        assert isinstance(_decode(cls, d), cls)


@pytest.mark.parametrize("scale", [1 + 0.5 * UNIT_NORM_TOL, 1 - 0.5 * UNIT_NORM_TOL])
def test_within_tolerance_accepted(scale: float, samples) -> None:
    d = _wire(samples[s.ConstraintEstimate])
    d["axis"] = [c * scale for c in d["axis"]]
    d["line"] = [c * scale for c in d["line"]]
    assert isinstance(_decode(s.ConstraintEstimate, d), s.ConstraintEstimate)


def test_unconstrained_setpoint_needs_no_line(samples) -> None:
    d = _wire(samples[s.Setpoint])
    d["line"] = d["lambda_bar"] = d["rho"] = None
    assert isinstance(_decode(s.Setpoint, d), s.Setpoint)


def test_uncertainty_is_described_as_95_percent_half_widths() -> None:
    schema = s.Uncertainty.model_json_schema()
    text = json.dumps(schema)
    assert "95 %" in text and "sigma-like" not in text
