"""JSON Schema export: one file per message, ``<type>.json``, stable formatting.

The committed files in `schemas/json/` are the contract for non-Python clients (a C++ robot
driver); tests fail when they drift from the models. Checks JSON Schema cannot express
(unit quaternion norm, the same joint count n in every joint field) are stated in the field
descriptions; ``x-screwrail-joint-fields`` names the fields carrying one value per joint.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from schemas.base import SCHEMA_VERSION, Message
from schemas.keys import spec_for
from schemas.registry import MESSAGE_TYPES, type_name

log = logging.getLogger(__name__)

JSON_DIR = Path(__file__).resolve().parent / "json"
"""Where the committed schemas live."""

DIALECT = "https://json-schema.org/draft/2020-12/schema"


def json_schema(cls: type[Message]) -> dict[str, Any]:
    """The JSON Schema of one message, with its key template and schema version."""
    schema = cls.model_json_schema(mode="validation")
    spec = spec_for(cls)
    joints = {"x-screwrail-joint-fields": list(spec.joints)} if spec.joints else {}
    return {
        "$schema": DIALECT,
        "$id": f"screwrail/{type_name(cls)}/v{SCHEMA_VERSION}",
        "x-screwrail-key": spec.template,
        "x-screwrail-publishers": list(spec.publishers),
        **joints,
        **schema,
    }


def render(cls: type[Message]) -> str:
    """Stable text of `cls`'s schema: sorted keys, 2-space indent, trailing newline."""
    return json.dumps(json_schema(cls), indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def rendered_files() -> dict[str, str]:
    """File name -> text for every message type."""
    return {f"{type_name(cls)}.json": render(cls) for cls in MESSAGE_TYPES}


def export(directory: Path) -> list[Path]:
    """Write every schema into `directory` (created if missing); return the paths written."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in rendered_files().items():
        path = directory / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    log.info("wrote %d JSON Schemas to %s", len(written), directory)
    return written


def drift(directory: Path) -> list[str]:
    """Differences between `directory` and the models: missing, stale or unexpected files."""
    expected = rendered_files()
    problems = []
    for name, text in expected.items():
        path = directory / name
        if not path.exists():
            problems.append(f"{name}: missing")
        elif path.read_text(encoding="utf-8") != text:
            problems.append(f"{name}: differs from the models")
    problems += [
        f"{p.name}: no such message type"
        for p in sorted(directory.glob("*.json"))
        if p.name not in expected
    ]
    return problems
