"""Fuzz: random bytes and mutated valid payloads never raise anything but SchemaError."""

from __future__ import annotations

import json
import random
from typing import Any

import pytest

import schemas as s

ROBOT = "indy7"
ODD_VALUES: list[Any] = [
    None, True, False, 0, -1, 2**64, 1e308, -0.0, 1.5, "", "x", "NaN", [], [1.0] * 7, {},
    {"type": "joint_state"}, [[0.0]], "\u0000", 10**400,
]

TOKENS = [b"NaN", b"-Infinity", b"1e999", b'"', b"{", b"]", b",", b"null"]


def _mutate_bytes(rng: random.Random, payload: bytes) -> bytes:
    data = bytearray(payload)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(4)
        i = rng.randrange(len(data) + 1)
        if op == 0 and data:  # flip a byte
            data[min(i, len(data) - 1)] = rng.randrange(256)
        elif op == 1:  # insert bytes
            data[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        elif op == 2 and data:  # delete a span
            del data[i : i + rng.randint(1, 8)]
        else:  # splice in JSON-ish tokens
            data[i:i] = rng.choice(TOKENS)
    return bytes(data)


def _mutate_json(rng: random.Random, node: Any) -> Any:
    """Replace, delete or add one entry somewhere in a decoded JSON tree."""
    if isinstance(node, dict) and node:
        k = rng.choice(list(node))
        op = rng.randrange(4)
        if op == 0:
            del node[k]
        elif op == 1:
            node[k] = rng.choice(ODD_VALUES)
        elif op == 2:
            node[rng.choice(["extra", k + "_", "type"])] = rng.choice(ODD_VALUES)
        else:
            node[k] = _mutate_json(rng, node[k])
    elif isinstance(node, list) and node:
        i = rng.randrange(len(node))
        op = rng.randrange(3)
        if op == 0:
            node.pop(i)
        elif op == 1:
            node[i] = rng.choice(ODD_VALUES)
        else:
            node.append(rng.choice(ODD_VALUES))
    else:
        return rng.choice(ODD_VALUES)
    return node


def _decode_or_schema_error(key: str, payload: bytes) -> s.Message | None:
    try:
        msg = s.decode(key, payload)
    except s.SchemaError as err:
        assert err.reason and isinstance(err.field, str)
        return None
    # Whatever is accepted is a valid message that survives a round trip.
    assert s.decode(key, s.encode(msg)) == msg
    return msg


@pytest.mark.parametrize("seed", range(4))
def test_random_bytes_only_schema_errors(seed):
    rng = random.Random(seed)
    keys = [s.key_for(c, ROBOT, "controller" if c is s.NodeStats else None)
            for c in s.MESSAGE_TYPES]
    for _ in range(500):
        payload = bytes(rng.randrange(256) for _ in range(rng.randint(0, 300)))
        assert _decode_or_schema_error(rng.choice(keys), payload) is None


@pytest.mark.parametrize("cls", s.MESSAGE_TYPES, ids=s.type_name)
def test_mutated_payloads_only_schema_errors(cls, samples, key_for_msg):
    rng = random.Random(s.type_name(cls))
    msg = samples[cls]
    key = key_for_msg(msg)
    payload = s.encode(msg)
    rejected = 0
    for _ in range(300):
        rejected += _decode_or_schema_error(key, _mutate_bytes(rng, payload)) is None
        tree = _mutate_json(rng, json.loads(payload))
        text = json.dumps(tree, allow_nan=True).encode()
        rejected += _decode_or_schema_error(key, text) is None
    assert rejected > 300  # the mutations mostly hit something
