"""Streaming reply decoder: framing, resync, counters, any-input safety."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from amos.mboard import REPLY_LEN, ProtocolError, ReplyDecoder, decode_reply

#: A reply whose channels contain no 0x00, so it can be found after garbage.
REPLY = bytes(range(1, 33)) + b"\x00"
nonzero_channels = st.binary(min_size=32, max_size=32).map(lambda b: bytes(x or 1 for x in b))
garbage = st.binary(max_size=50).map(lambda b: bytes(x or 0xAA for x in b))


def raws(readings):
    return [r.raw.tobytes() for r in readings]


def test_aligned_replies_in_one_chunk_and_byte_by_byte():
    replies = [bytes([k] * 32) + b"\x00" for k in (0, 7, 255)]
    stream = b"".join(replies)
    whole = ReplyDecoder()
    assert raws(whole.feed(stream)) == [r[:32] for r in replies]
    single = ReplyDecoder()
    got = [r for b in stream for r in single.feed(bytes([b]))]
    assert raws(got) == [r[:32] for r in replies]
    assert whole.counters.frames == 3 and whole.counters.resyncs == 0
    assert whole.counters.bytes_dropped == 0 and whole.buffered == 0


def test_garbage_before_a_reply_is_dropped_and_reported():
    dropped = []
    dec = ReplyDecoder(on_drop=dropped.append)
    junk = b"\x55\x66\x77\x88\x99"
    readings = dec.feed(junk + REPLY)
    assert raws(readings) == [REPLY[:32]]
    assert b"".join(dropped) == junk
    assert dec.counters.resyncs == 1 and dec.counters.bytes_dropped == len(junk)


def test_a_reply_with_a_wrong_sync_byte_yields_nothing():
    dec = ReplyDecoder()
    assert dec.feed(bytes(range(1, 34))) == []
    assert dec.counters.resyncs == 1 and dec.buffered == 32
    assert dec.bytes_needed == 1


def test_partial_reply_waits_and_reset_drops_it():
    dec = ReplyDecoder()
    assert dec.feed(REPLY[:20]) == []
    assert dec.bytes_needed == 13
    assert dec.reset() == 20
    assert dec.counters.bytes_dropped == 20 and dec.buffered == 0
    assert raws(dec.feed(REPLY)) == [REPLY[:32]]


def test_documented_limit_zero_channel_after_garbage_is_misframed():
    # Channel 10 is 0x00: with 23 stray bytes in front, that 0x00 is the 33rd
    # byte and is taken for the sync. The decoder cannot know (no checksum).
    reply = bytearray(REPLY)
    reply[9] = 0
    dec = ReplyDecoder()
    got = dec.feed(b"\x11" * 23 + bytes(reply))
    assert len(got) == 1 and got[0].raw.tobytes() != bytes(reply[:32])


@settings(max_examples=200)
@given(st.lists(st.tuples(garbage, nonzero_channels), max_size=5))
def test_recovers_every_reply_from_garbage_between_them(parts):
    stream = b"".join(g + ch + b"\x00" for g, ch in parts)
    dec = ReplyDecoder()
    got = dec.feed(stream)
    assert raws(got) == [ch for _, ch in parts]
    assert dec.counters.bytes_dropped == sum(len(g) for g, _ in parts)
    assert dec.counters.resyncs == sum(1 for g, _ in parts if g)


@settings(max_examples=300)
@given(st.binary(max_size=300), st.lists(st.integers(1, 40), max_size=20))
def test_any_stream_any_chunking_decodes_the_same_and_accounts_for_every_byte(data, cuts):
    whole = ReplyDecoder()
    try:
        expected = raws(whole.feed(data))
    except ProtocolError:  # the codec's own error is the only one allowed
        expected = None
    chunked = ReplyDecoder()
    got, pos = [], 0
    for n in cuts + [len(data)]:
        got += raws(chunked.feed(data[pos:pos + n]))
        pos += n
    assert expected is None or got == expected
    c = chunked.counters
    assert c.frames * REPLY_LEN + c.bytes_dropped + chunked.buffered == len(data)
    assert chunked.buffered < REPLY_LEN
    for raw in got:
        decode_reply(raw + b"\x00")


def test_readings_match_decode_reply():
    frame = bytes(np.arange(32, dtype=np.uint8) * 7) + b"\x00"
    (reading,) = ReplyDecoder().feed(frame)
    ref = decode_reply(frame)
    assert np.array_equal(reading.foot, ref.foot) and reading.current_A == ref.current_A
