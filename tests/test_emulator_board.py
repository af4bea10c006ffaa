"""Board side, in process: protocol state machine, wiring, sensor encoding."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emulator.board import (
    MAX_REQUEST_JUNK,
    BoardProtocol,
    Garbage,
    Junk,
    ReceivedMotorFrame,
    BoardProtocolError,
    SensorRequest,
)
from emulator.joints import LEG_NAMES, MOTOR_KINDS, MOTOR_NAMES, command_to_degrees
from emulator.sensors import FOOT_FULL_SCALE_N, SensorEncoder, SensorReply, current_to_byte
from emulator.wiring import (
    BYTE_AT_MINUS,
    BYTE_AT_PLUS,
    PORTS,
    bytes_to_commands,
    bytes_to_degrees,
    commands_to_ports,
    positions_of,
)

REQUEST = b"\x02\x00"


def frame(ports: bytes) -> bytes:
    return b"\x01" + ports + b"\x00"


def neutral_ports() -> bytes:
    return commands_to_ports(np.zeros(19))


# --- reference decoding of sensor channels (amos2.md section 3), test side only ---
FOOT_SCALING = {"R0": (13, 15, 75), "R1": (11, 60, 60), "R2": (9, 30, 80),
                "L0": (14, 40, 60), "L1": (12, 30, 100), "L2": (10, 40, 70)}


def ref_foot(reply: bytes) -> np.ndarray:
    return np.array([np.clip((reply[ch - 1] - off) / span, 0, 1)
                     for ch, off, span in (FOOT_SCALING[leg] for leg in LEG_NAMES)])


def ref_current(reply: bytes) -> float:
    return (reply[28] * 5 / 256 - 2.5) / 0.037


# ---------------------------------------------------------------- protocol


def test_motor_frame_and_request_parse():
    proto = BoardProtocol()
    ports = neutral_ports()
    events = proto.receive_data(frame(ports) + REQUEST)
    assert events == [ReceivedMotorFrame(ports, 34), SensorRequest(36)]


def test_frame_split_across_calls():
    proto = BoardProtocol()
    data = frame(neutral_ports())
    assert proto.receive_data(data[:10]) == []
    assert proto.receive_data(data[10:33]) == []
    assert proto.receive_data(data[33:]) == [ReceivedMotorFrame(data[1:33], 34)]
    assert proto.receive_data(b"\x02") == []
    assert proto.receive_data(b"\x00") == [SensorRequest(36)]


def test_request_junk_tolerated_then_frame_parses():
    """The original driver's 100-byte request buffer: only the request counts."""
    proto = BoardProtocol()
    junk = bytes([0x02, 0x00] * 10) + bytes(range(3, 90))  # looks like requests, is junk
    buffer = (REQUEST + junk)[:100]
    events = proto.receive_data(buffer)
    assert events == [SensorRequest(2), Junk(98, 100)]
    # the next write is a real frame
    data = frame(neutral_ports())
    assert proto.receive_data(data) == [ReceivedMotorFrame(data[1:33], 134)]


def test_junk_ends_when_the_line_goes_idle():
    proto = BoardProtocol()
    assert proto.receive_data(REQUEST + b"\x07\x07") == [SensorRequest(2), Junk(2, 4)]
    assert proto.skipping_junk
    proto.line_idle()
    assert proto.receive_data(REQUEST) == [SensorRequest(6)]


def test_without_line_idle_a_second_request_inside_the_junk_window_is_junk():
    """The test above must be able to fail: line_idle is what re-arms requests."""
    proto = BoardProtocol()
    proto.receive_data(REQUEST)
    assert proto.receive_data(REQUEST) == [Junk(2, 4)]


def test_frame_right_after_request_in_one_write():
    proto = BoardProtocol()
    data = frame(neutral_ports())
    assert proto.receive_data(REQUEST + data) == [SensorRequest(2), ReceivedMotorFrame(data[1:33], 36)]


def test_bad_frame_terminator_resyncs():
    proto = BoardProtocol()
    good = frame(neutral_ports())
    bad = good[:-1] + b"\x05"
    events = proto.receive_data(bad + good + REQUEST)
    assert [type(e) for e in events] == [Garbage, ReceivedMotorFrame, SensorRequest]
    assert events[0].n_bytes == 34
    assert events[1].ports == good[1:33]


def test_zero_inside_frame_rejects_early():
    """A lost byte shortens a frame: the next request must not wait behind it."""
    proto = BoardProtocol()
    short = frame(neutral_ports())[:20] + b"\x00"
    events = proto.receive_data(short + REQUEST)
    assert events[-1] == SensorRequest(len(short) + 2)
    assert sum(e.n_bytes for e in events if isinstance(e, Garbage)) == len(short)


def test_reply_format():
    proto = BoardProtocol()
    channels = np.arange(1, 33, dtype=np.uint8)
    out = proto.reply(channels)
    assert len(out) == 33 and out[-1] == 0 and out[:32] == bytes(range(1, 33))
    with pytest.raises(BoardProtocolError):
        proto.reply(np.zeros(31, dtype=np.uint8))
    with pytest.raises(BoardProtocolError):
        proto.reply(np.full(32, 300))


@settings(max_examples=200, deadline=None)
@given(chunks=st.lists(st.binary(max_size=120), max_size=12))
def test_random_bytes_never_crash_and_all_bytes_accounted(chunks):
    proto = BoardProtocol()
    total = 0
    accounted = 0
    for chunk in chunks:
        total += len(chunk)
        for ev in proto.receive_data(chunk):
            if isinstance(ev, ReceivedMotorFrame):
                assert len(ev.ports) == 32 and 0 not in ev.ports
                accounted += 34
            elif isinstance(ev, SensorRequest):
                accounted += 2
            else:
                assert ev.n_bytes > 0
                accounted += ev.n_bytes
            assert ev.end <= total
    # whatever is not yet accounted for is a possibly-incomplete message (< 34 bytes)
    assert 0 <= total - accounted < 34
    assert proto.bytes_received == total


@settings(max_examples=100, deadline=None)
@given(prefix=st.binary(max_size=80), commands=st.lists(
    st.floats(-1, 1, allow_nan=False), min_size=19, max_size=19))
def test_valid_frame_after_garbage_is_found(prefix, commands):
    """After any garbage, a frame followed by a request is recovered within two tries."""
    proto = BoardProtocol()
    ports = commands_to_ports(np.array(commands))
    proto.receive_data(prefix)
    proto.line_idle()
    events = proto.receive_data(frame(ports) + REQUEST)
    if not any(isinstance(e, ReceivedMotorFrame) for e in events):
        # the garbage ended in a partial frame that swallowed ours: a resend recovers
        proto.line_idle()
        events = proto.receive_data(frame(ports) + REQUEST)
    frames = [e for e in events if isinstance(e, ReceivedMotorFrame)]
    assert frames and frames[-1].ports == ports


def test_junk_budget_is_bounded():
    proto = BoardProtocol()
    proto.receive_data(REQUEST + bytes(MAX_REQUEST_JUNK))
    assert not proto.skipping_junk
    assert proto.receive_data(REQUEST) == [SensorRequest(102)]


# ---------------------------------------------------------------- wiring


def test_ports_are_a_permutation_of_used_ports():
    assert len(set(PORTS.tolist())) == 19 and PORTS.min() >= 1 and PORTS.max() <= 32
    assert dict(zip(MOTOR_NAMES, PORTS.tolist()))["BJ"] == 1
    assert dict(zip(MOTOR_NAMES, PORTS.tolist()))["CR1"] == 30


def _sender_commands(commands: list[float]) -> np.ndarray:
    m = np.array(commands, dtype=np.float64)
    ctr = np.array([k == "CTr" for k in MOTOR_KINDS])
    return np.clip(np.where(ctr, m - 0.1, m), -1, 1)


def _golden_frames(fixtures_dir):
    path = fixtures_dir / "mboard" / "motor_frames.json"
    return json.loads(path.read_text())["vectors"]


def test_golden_motor_frames_decode(fixtures_dir):
    for vec in _golden_frames(fixtures_dir):
        raw = bytes.fromhex(vec["frame_hex"])
        events = BoardProtocol().receive_data(raw)
        assert len(events) == 1 and isinstance(events[0], ReceivedMotorFrame), vec["name"]
        ports = events[0].ports
        expected_bytes = [vec["motor_bytes"][n] for n in MOTOR_NAMES]
        assert positions_of(ports).tolist() == expected_bytes, vec["name"]
        m_sent = _sender_commands(vec["commands"])
        step = 2.0 / np.abs(BYTE_AT_PLUS - BYTE_AT_MINUS)
        assert np.all(np.abs(bytes_to_commands(ports) - m_sent) <= step), vec["name"]
        # and our own sender-side encoding reproduces the golden frame exactly
        assert b"\x01" + commands_to_ports(m_sent) + b"\x00" == raw, vec["name"]


def test_swapped_port_shows_as_wrong_posture():
    """A wiring error (TR0 and TL0 swapped) must change the decoded angles."""
    m = np.zeros(19)
    m[MOTOR_NAMES.index("TR0")] = 0.8
    ports = bytearray(commands_to_ports(m))
    a, b = PORTS[MOTOR_NAMES.index("TR0")] - 1, PORTS[MOTOR_NAMES.index("TL0")] - 1
    ports[a], ports[b] = ports[b], ports[a]
    good = bytes_to_degrees(commands_to_ports(m))
    assert not np.allclose(bytes_to_degrees(bytes(ports)), good, atol=5)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=19, max_size=19))
def test_encode_decode_round_trip_within_one_byte(commands):
    m = np.array(commands)
    back = bytes_to_commands(commands_to_ports(m))
    step = 2.0 / np.abs(BYTE_AT_PLUS - BYTE_AT_MINUS)
    assert np.all(np.abs(back - m) <= step)
    assert np.allclose(bytes_to_degrees(commands_to_ports(m)), command_to_degrees(back))


# ---------------------------------------------------------------- sensors


def _reading(force=(0.0,) * 6, current=0.0, pitch=0.0, step=0):
    return SensorReply(step=step, foot_force_N=np.array(force, float), current_A=current, pitch_deg=pitch)


def test_feet_down_and_up_decode_with_the_reference_scaling():
    enc = SensorEncoder(seed=3)
    force = np.array([20.0, 0.0, 20.0, 0.0, 20.0, 0.0])  # R0 R2 L1 down
    for step in range(20):
        raw = bytes(enc.encode(_reading(force, step=step)))
        f = ref_foot(raw)
        assert np.all(f[force > 0] > 0.95) and np.all(f[force == 0] < 0.05)


def test_partial_force_is_proportional():
    enc = SensorEncoder()
    raw = bytes(enc.encode(_reading([FOOT_FULL_SCALE_N / 2] * 6)))
    assert np.allclose(ref_foot(raw), 0.5, atol=0.04)


@pytest.mark.parametrize("amps", [0.0, 1.5, 4.0, 12.0, -3.0])
def test_current_round_trip(amps):
    raw = bytes(SensorEncoder().encode(_reading(current=amps)))
    assert abs(ref_current(raw) - amps) <= 2 * 5 / 256 / 0.037  # ±1 byte noise + rounding


def test_current_clips_to_a_byte():
    assert current_to_byte(1000.0) == 255 and current_to_byte(-1000.0) == 1


def test_inclinometer_follows_pitch():
    enc = SensorEncoder()
    up = bytes(enc.encode(_reading(pitch=10.0)))
    down = bytes(enc.encode(_reading(pitch=-10.0)))
    assert up[6] > down[6] + 30


def test_reply_channels_plausible_and_deterministic():
    enc = SensorEncoder(seed=1)
    a = enc.encode(_reading(step=5))
    assert a.dtype == np.uint8 and a.shape == (32,) and a.min() >= 1
    assert np.array_equal(a, SensorEncoder(seed=1).encode(_reading(step=5)))
    raw = bytes(a)
    assert raw[0] >= 132 and raw[1] >= 132  # ultrasonic: nothing in range
    assert raw[23] == 255  # free 5 V input


def test_golden_sensor_replies_match_test_side_decoding(fixtures_dir):
    """Pins the test-side reference decoding used above to the hand-made vectors."""
    path = fixtures_dir / "mboard" / "sensor_replies.json"
    for vec in json.loads(path.read_text())["vectors"]:
        raw = bytes.fromhex(vec["reply_hex"])
        assert np.allclose(ref_foot(raw), vec["foot"], atol=1e-6), vec["name"]
        assert abs(ref_current(raw) - vec["current_A"]) < 1e-6, vec["name"]


@settings(max_examples=100, deadline=None)
@given(force=st.lists(st.floats(-50, 500, allow_nan=False), min_size=6, max_size=6),
       current=st.floats(-1e4, 1e4, allow_nan=False), pitch=st.floats(-180, 180, allow_nan=False),
       step=st.integers(0, 10**9))
def test_any_state_encodes_to_a_valid_reply(force, current, pitch, step):
    channels = SensorEncoder(seed=2).encode(_reading(force, current, pitch, step))
    reply = BoardProtocol().reply(channels)
    assert len(reply) == 33 and reply.index(0) == 32  # the sync byte is the only zero


@settings(max_examples=300, deadline=None)
@given(chunks=st.lists(st.one_of(st.just("frame"), st.just("request"), st.just("idle"), st.binary(max_size=40),
                                 st.integers(0, 33)), max_size=16))
def test_a_lone_frame_or_request_parses_as_the_general_path_parses_it(chunks):
    """receive_data's shortcut for a write that is exactly one message (BoardProtocol._alone) gives
    the events and state of the byte loop, whatever came before (partial frames, junk, garbage)."""
    good = frame(neutral_ports())
    fast, slow = BoardProtocol(), BoardProtocol()
    slow._alone = lambda data: None  # this one always takes the byte loop
    for chunk in chunks:
        if chunk == "idle":
            fast.line_idle()
            slow.line_idle()
            continue
        data = good if chunk == "frame" else REQUEST if chunk == "request" else (
            good[:chunk] if isinstance(chunk, int) else chunk)
        assert fast.receive_data(data) == slow.receive_data(data)
        assert (fast.bytes_received, fast.skipping_junk) == (slow.bytes_received, slow.skipping_junk)


def test_the_shortcut_is_taken_for_a_lone_frame_and_a_lone_request():
    """The comparison above must compare two paths: the shortcut answers these writes itself."""
    proto = BoardProtocol()
    assert proto._alone(frame(neutral_ports())) == [ReceivedMotorFrame(neutral_ports(), 34)]
    proto.line_idle()
    assert proto._alone(REQUEST) == [SensorRequest(36)]
    assert proto._alone(frame(neutral_ports())[:-1] + b"\x05") is None
