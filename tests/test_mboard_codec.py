"""Motor-frame codec: golden vectors, errors, and invariants (hypothesis)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from amos.mboard import (
    MOTOR_FRAME_LEN,
    MOTOR_NAMES,
    MOTOR_PORTS,
    SENSOR_REQUEST,
    UNUSED_PORT_BYTE,
    ProtocolError,
    decode_motor_frame,
    encode_motors,
)

GOLDEN = "mboard/motor_frames.json"
USED_PORTS = {p.port for p in MOTOR_PORTS}
CTR = np.array([p.ctr for p in MOTOR_PORTS])
STEP = np.array([2.0 / abs(p.byte_at_plus1 - p.byte_at_minus1) for p in MOTOR_PORTS])

any_commands = arrays(np.float64, 19, elements=st.floats(allow_nan=False, allow_infinity=True))
in_range = arrays(np.float64, 19, elements=st.floats(-1.0, 1.0))


def golden(fixtures_dir):
    return json.loads((fixtures_dir / GOLDEN).read_text())["vectors"]


def test_golden_vectors_cover_the_required_cases(fixtures_dir):
    names = {v["name"] for v in golden(fixtures_dir)}
    assert {"all_zero", "all_minus_one", "all_plus_one", "mixed"} <= names


@pytest.mark.parametrize("name", ["all_zero", "all_minus_one", "all_plus_one", "mixed"])
def test_encode_matches_hand_computed_frame(fixtures_dir, name):
    vec = next(v for v in golden(fixtures_dir) if v["name"] == name)
    frame = encode_motors(np.array(vec["commands"]))
    assert frame.hex() == vec["frame_hex"]
    # the per-motor bytes in the fixture sit on the motor's port
    for p in MOTOR_PORTS:
        assert frame[p.port] == vec["motor_bytes"][p.name], p.name


def test_frame_layout_and_unused_ports():
    frame = encode_motors(np.zeros(19))
    assert len(frame) == MOTOR_FRAME_LEN == 34
    assert frame[0] == 0x01 and frame[-1] == 0x00
    for port in range(1, 33):
        if port not in USED_PORTS:
            assert frame[port] == UNUSED_PORT_BYTE
    assert len(USED_PORTS) == 19
    assert SENSOR_REQUEST == b"\x02\x00"


def test_motor_table_is_in_project_motor_order():
    assert MOTOR_NAMES == (
        "TR0", "TR1", "TR2", "TL0", "TL1", "TL2", "CR0", "CR1", "CR2", "CL0", "CL1", "CL2",
        "FR0", "FR1", "FR2", "FL0", "FL1", "FL2", "BJ",
    )


def test_ctr_offset_is_applied_before_clipping():
    m = np.zeros(19)
    m[MOTOR_NAMES.index("CR0")] = 1.05  # → 0.95 after offset, not clipped to 1
    m[MOTOR_NAMES.index("TR0")] = 1.05  # → clipped to 1
    frame = encode_motors(m)
    assert frame[23] == int(0.975 * 244 + 6)  # 243
    assert frame[22] == 6


def test_out_of_range_and_infinite_commands_clip():
    big = encode_motors(np.full(19, 7.0))
    assert big == encode_motors(np.full(19, np.inf)) == encode_motors(np.ones(19) + 0.1)
    assert encode_motors(np.full(19, -np.inf)) == encode_motors(-np.ones(19))


def test_nan_command_names_the_motor():
    m = np.zeros(19)
    m[MOTOR_NAMES.index("FL1")] = np.nan
    with pytest.raises(ProtocolError, match="FL1"):
        encode_motors(m)


@pytest.mark.parametrize("shape", [(18,), (20,), (19, 1), ()])
def test_wrong_number_of_commands(shape):
    with pytest.raises(ProtocolError, match="19"):
        encode_motors(np.zeros(shape))


@pytest.mark.parametrize(
    "frame, match",
    [
        (b"\x01" + b"\x80" * 32, "34 bytes"),
        (b"\x02" + b"\x80" * 32 + b"\x00", "starts"),
        (b"\x01" + b"\x80" * 33, "ends"),
        (b"\x01" + b"\x80" * 5 + b"\x00" + b"\x80" * 26 + b"\x00", "port 6"),
    ],
)
def test_decode_rejects_malformed_frames(frame, match):
    with pytest.raises(ProtocolError, match=match):
        decode_motor_frame(frame)


def test_decode_golden_frames_gives_back_the_commands(fixtures_dir):
    for vec in golden(fixtures_dir):
        decoded = decode_motor_frame(bytes.fromhex(vec["frame_hex"]))
        sent = np.clip(np.array(vec["commands"]) - 0.1 * CTR, -1, 1) + 0.1 * CTR
        assert np.all(np.abs(decoded.commands - sent) <= STEP + 1e-12), vec["name"]
        assert decoded.positions.tolist() == list(bytes.fromhex(vec["frame_hex"])[1:-1])


@settings(max_examples=300)
@given(any_commands)
def test_no_zero_byte_inside_any_encoded_frame(m):
    frame = encode_motors(m)
    assert len(frame) == 34 and frame[0] == 1 and frame[-1] == 0
    assert 0 not in frame[1:-1]


@settings(max_examples=300)
@given(in_range)
def test_encode_decode_agree_on_every_port(m):
    decoded = decode_motor_frame(encode_motors(m))
    expected = np.clip(m - 0.1 * CTR, -1.0, 1.0) + 0.1 * CTR
    err = np.abs(decoded.commands - expected)
    assert np.all(err <= STEP + 1e-12), dict(zip(MOTOR_NAMES, err))


@settings(max_examples=200)
@given(st.binary(min_size=0, max_size=40))
def test_decode_motor_frame_raises_only_protocol_error(data):
    try:
        decoded = decode_motor_frame(data)
    except ProtocolError:
        return
    assert decoded.positions.shape == (32,) and decoded.commands.shape == (19,)
