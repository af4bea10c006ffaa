"""The capture's message encoder (orjson) writes what ``json`` wrote: the same values, valid against
each topic's JSON schema (jsonschema, a real validator), for records and for plain messages."""

from __future__ import annotations

import json
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from jsonschema import Draft202012Validator

from amos.capture import CommandsRecord, NeuronsRecord, SensorsRecord, encode_message
from amos.capture.records import _json
from amos.control import MOTOR_NAMES, Controller

from test_capture_records import EXAMPLES


def reference(message) -> bytes:
    """The encoder before orjson: ``json`` with compact separators, numpy as lists and numbers."""
    if hasattr(message, "to_message"):
        message = message.to_message()
    return json.dumps(message, separators=(",", ":"), default=_json).encode()


def same_values(a, b) -> bool:
    """Equal JSON values, NaN equal to NaN, and a float never equal to an int of the same value."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(same_values(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(same_values(x, y) for x, y in zip(a, b))
    return a == b


floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
leaves = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), floats, st.text(max_size=8),
                   floats.map(np.float64), st.integers(-1000, 1000).map(np.int64))
messages = st.recursive(
    leaves,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4),
                            st.lists(st.floats(allow_nan=False, width=64), max_size=6).map(np.array)),
    max_leaves=12,
)


@given(st.dictionaries(st.text(max_size=6), messages, max_size=5))
def test_any_message_reads_back_as_the_json_encoders(message) -> None:
    assert same_values(json.loads(encode_message(message)), json.loads(reference(message)))


def test_messages_orjson_cannot_write_as_json_does_go_through_json() -> None:
    for message in ({"current_A": float("nan")}, {"step": 2**70}, {1: 2.0}, {"x": None, "y": 1e-05}):
        assert encode_message(message) == reference(message)
    assert math.isnan(json.loads(encode_message({"current_A": float("nan")}))["current_A"])  # not null


def test_text_is_utf8_and_floats_read_back_exactly() -> None:
    message = {"message": "gravel → floor", "v": [1.5212603486793025e-05, -0.0, 5e-324, 1e22, 0.1]}
    data = encode_message(message)
    assert "→".encode() in data
    assert same_values(json.loads(data), message)


@given(st.integers(0, 10_000), st.floats(0.0, 0.3), st.lists(st.floats(-1.0, 1.0, width=64), min_size=19, max_size=19))
def test_loop_records_follow_their_schemas_and_read_back_as_before(step, c, commands) -> None:
    record = CommandsRecord(step, c, dict(zip(MOTOR_NAMES, commands)))
    message = json.loads(encode_message(record))
    Draft202012Validator(CommandsRecord.SCHEMA).validate(message)
    assert same_values(message, json.loads(reference(record)))
    assert CommandsRecord.from_message(message).to_message() == record.to_message()


def test_every_records_example_and_a_real_controller_step_encode_as_before() -> None:
    out = Controller(c=0.19).step()
    records = [*EXAMPLES.values(), NeuronsRecord.of(3, out), CommandsRecord.of(3, out),
               SensorsRecord(3, np.ones(6), np.zeros(6), np.zeros(2), np.zeros(3), np.zeros(2), 2.5)]
    for record in records:
        message = json.loads(encode_message(record))
        Draft202012Validator(type(record).SCHEMA).validate(message)
        assert same_values(message, json.loads(reference(record))), type(record).__name__
        assert same_values(message, json.loads(encode_message(record.to_message())))
