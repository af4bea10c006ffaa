"""Sensor replies: golden vectors, errors, ranges, and the foot-contact preprocessing."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amos.mboard import REPLY_LEN, ProtocolError, SensorReading, decode_reply

FIELDS = ("foot", "ir", "ultrasonic", "ldr", "inclinometer")


def replies(fixtures_dir):
    return json.loads((fixtures_dir / "mboard/sensor_replies.json").read_text())


@pytest.mark.parametrize("name", ["typical", "all_zero_channels", "all_ff_channels"])
def test_decode_matches_hand_computed_values(fixtures_dir, name):
    vec = next(v for v in replies(fixtures_dir)["vectors"] if v["name"] == name)
    frame = bytes.fromhex(vec["reply_hex"])
    reading = decode_reply(frame)
    assert reading.raw.dtype == np.uint8 and reading.raw.shape == (32,)
    assert reading.raw.tobytes() == frame[:32]
    for field in FIELDS:
        np.testing.assert_allclose(getattr(reading, field), vec[field], atol=1e-6, err_msg=field)
    assert reading.current_A == pytest.approx(vec["current_A"], abs=1e-6)
    assert reading.power_W == pytest.approx(5 * vec["current_A"], abs=1e-5)


def test_typical_vector_channels_are_in_the_reply(fixtures_dir):
    vec = next(v for v in replies(fixtures_dir)["vectors"] if v["name"] == "typical")
    raw = decode_reply(bytes.fromhex(vec["reply_hex"])).raw
    for ch, value in vec["channels"].items():
        assert raw[int(ch) - 1] == value, ch


def test_each_foot_channel_lands_on_its_leg():
    # channels 9..14 are R2, L2, R1, L1, R0, L0; leg order is R0 R1 R2 L0 L1 L2
    order = {9: 2, 10: 5, 11: 1, 12: 4, 13: 0, 14: 3}
    for ch, leg in order.items():
        frame = bytearray(REPLY_LEN)
        frame[ch - 1] = 255
        foot = decode_reply(bytes(frame)).foot
        assert foot[leg] == 1.0 and np.count_nonzero(foot) == 1, ch


def test_each_ir_channel_lands_on_its_leg():
    order = {27: 0, 28: 1, 30: 2, 25: 3, 26: 4, 18: 5}
    for ch, leg in order.items():
        frame = bytearray(REPLY_LEN)
        frame[ch - 1] = 255
        ir = decode_reply(bytes(frame)).ir
        assert ir[leg] == 1.0 and np.count_nonzero(ir) == 1, ch


@pytest.mark.parametrize("name", ["bad_sync", "short"])
def test_bad_replies_raise_protocol_error(fixtures_dir, name):
    vec = next(v for v in replies(fixtures_dir)["bad"] if v["name"] == name)
    with pytest.raises(ProtocolError):
        decode_reply(bytes.fromhex(vec["reply_hex"]))


def test_reading_is_immutable():
    reading = decode_reply(bytes(REPLY_LEN))
    with pytest.raises(ValueError):
        reading.foot[0] = 1.0
    with pytest.raises(AttributeError):
        reading.current_A = 0.0  # type: ignore[misc]


@settings(max_examples=300)
@given(st.binary(min_size=32, max_size=32))
def test_any_channel_bytes_decode_into_documented_ranges(channels):
    reading = decode_reply(channels + b"\x00")
    assert isinstance(reading, SensorReading)
    assert np.all((reading.foot >= 0) & (reading.foot <= 1))
    assert np.all((reading.ir >= 0) & (reading.ir <= 1))
    assert np.all(reading.ultrasonic >= 0)
    assert -67.6 < reading.current_A < 67.1
    for field in FIELDS:
        assert getattr(reading, field).dtype == np.float64


@settings(max_examples=300)
@given(st.binary(max_size=40))
def test_decode_reply_of_any_bytes_raises_only_protocol_error(data):
    try:
        reading = decode_reply(data)
    except ProtocolError:
        assert len(data) != REPLY_LEN or data[-1] != 0
        return
    assert len(data) == REPLY_LEN and data[-1] == 0 and reading.raw.tobytes() == data[:32]
