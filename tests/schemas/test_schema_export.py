"""JSON Schema export: committed files match the models; payloads validate against them."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

import schemas as s
from schemas.export import JSON_DIR, drift, rendered_files
from screwrail.cli import main

REPO = Path(__file__).resolve().parents[2]


def test_committed_schemas_match_the_models():
    problems = drift(JSON_DIR)
    assert not problems, (
        f"schemas/json drifted from the models: {problems}; "
        "run `screwrail schemas export schemas/json` and commit"
    )


def test_one_file_per_message_type():
    assert sorted(rendered_files()) == sorted(f"{s.type_name(c)}.json" for c in s.MESSAGE_TYPES)


def test_cli_export_writes_stable_files(tmp_path):
    assert main(["schemas", "export", str(tmp_path)]) == 0
    first = {p.name: p.read_text() for p in tmp_path.iterdir()}
    assert first == rendered_files()
    assert main(["schemas", "export", str(tmp_path)]) == 0
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == first
    assert main(["schemas", "export", "--check", str(tmp_path)]) == 0


def test_cli_check_detects_drift(tmp_path):
    main(["schemas", "export", str(tmp_path)])
    path = tmp_path / "joint_state.json"
    schema = json.loads(path.read_text())
    del schema["properties"]["sim_step"]
    path.write_text(json.dumps(schema))
    (tmp_path / "old_message.json").write_text("{}")
    assert main(["schemas", "export", "--check", str(tmp_path)]) == 1
    assert sorted(drift(tmp_path)) == [
        "joint_state.json: differs from the models",
        "old_message.json: no such message type",
    ]


def _validator(cls: type[s.Message]) -> jsonschema.Draft202012Validator:
    schema = json.loads((JSON_DIR / f"{s.type_name(cls)}.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("cls", s.MESSAGE_TYPES, ids=s.type_name)
def test_encoded_messages_satisfy_their_schema(cls, samples):
    validator = _validator(cls)
    validator.validate(json.loads(s.encode(samples[cls])))
    for other_cls, other in samples.items():
        if other_cls is not cls:
            assert not validator.is_valid(json.loads(s.encode(other))), other_cls


@pytest.mark.parametrize(
    ("cls", "edit"),
    [
        (s.JointState, lambda d: d.update(schema_version=2)),
        (s.JointState, lambda d: d.pop("type")),
        (s.JointState, lambda d: d.pop("schema_version")),
        (s.JointState, lambda d: d["q"].extend([0.0] * s.MAX_JOINTS)),
        (s.JointState, lambda d: d.update(extra=1)),
        (s.TcpState, lambda d: d["pose"]["quaternion_xyzw"].pop()),
        (s.NodeStats, lambda d: d["counters"].update({"bad key": 1})),
    ],
)
def test_schema_rejects_what_the_codec_rejects(cls, edit, samples):
    d = json.loads(s.encode(samples[cls]))
    edit(d)
    assert not _validator(cls).is_valid(d)
    with pytest.raises(s.SchemaError):
        s.decode_as(cls, json.dumps(d).encode())


@pytest.mark.parametrize("cls", [s.JointState, s.TorqueCommand], ids=s.type_name)
def test_schema_names_the_joint_fields_and_their_count(cls):
    """The joint fields (the key table's) carry 1..MAX_JOINTS values, and the schema says so."""
    schema = json.loads((JSON_DIR / f"{s.type_name(cls)}.json").read_text())
    fields = list(s.spec_for(cls).joints)
    assert fields and schema["x-screwrail-joint-fields"] == fields
    for name in fields:
        prop = schema["properties"][name]
        assert (prop["minItems"], prop["maxItems"]) == (1, s.MAX_JOINTS), prop
    assert "joint count" in schema["properties"][fields[0]]["description"]


def test_joint_count_agreement_is_the_codecs_check(samples):
    """JSON Schema cannot say that q, dq and tau_measured have the same length: the
    description states it and the codec refuses a message where they differ."""
    d = json.loads(s.encode(samples[s.JointState]))
    d["dq"] = d["dq"][:-1]
    assert _validator(s.JointState).is_valid(d)
    assert "same n" in _validator(s.JointState).schema["properties"]["q"]["description"]
    with pytest.raises(s.InvalidFieldError) as info:
        s.decode_as(s.JointState, json.dumps(d).encode())
    assert (info.value.reason, info.value.field) == ("wrong_length", "dq")


def test_docs_list_every_key_and_type():
    text = (REPO / "docs" / "messages.md").read_text()
    for spec in s.KEYS:
        assert f"`{spec.template}`" in text, spec.template
        assert f"`{s.type_name(spec.message)}`" in text, spec.message
        assert spec.message.__name__ in text
