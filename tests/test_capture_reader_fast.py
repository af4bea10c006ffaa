"""The capture reader's fast paths read what the slow ones read: orjson where it is exact, json for the
rest; chunks cut up with struct, mcap's breakup_chunk for what it alone judges; no collector runs."""

from __future__ import annotations

import dataclasses
import gc
import io
import json
import math

import orjson
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mcap.data_stream import ReadDataStream
from mcap.records import Chunk
from mcap.stream_reader import breakup_chunk

from amos.capture import TOPICS, Recorder, read_capture
from amos.capture.reader import MAGIC, _RECORD_HEAD, _chunk_records, json_value, suspended_gc

# A value past 64 bits (orjson alone reads it as a float), NaN as json writes it, a lone surrogate.
EDGES = ["18446744073709551616", "-9223372036854775809", "[123456789012345678901234567890]", "NaN",
         '{"x": -Infinity}', '"\\ud800"', '{"a": 1, "a": 2}', "-0.0", "1e-400", '"\\u00e9\\u0000"', "[]"]


def _same(a, b) -> bool:
    return type(a) is type(b) and repr(a) == repr(b)


def test_orjson_alone_would_read_a_big_integer_as_a_float():
    assert isinstance(orjson.loads("18446744073709551616"), float)  # what json_value guards against


@pytest.mark.parametrize("text", EDGES)
def test_json_value_reads_as_json_does(text):
    assert _same(json_value(text), json.loads(text))
    assert _same(json_value(text.encode()), json.loads(text.encode()))


@pytest.mark.parametrize("bad", ["", "{", "[1,]", "\ufeff[1]", "nul"])
def test_json_value_refuses_what_json_refuses(bad):
    with pytest.raises(json.JSONDecodeError):
        json.loads(bad)
    with pytest.raises(json.JSONDecodeError):
        json_value(bad)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-(2**80), max_value=2**80) | st.floats() | st.text(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=4),
    max_leaves=12)


@given(json_values)
def test_json_value_reads_any_json_as_json_does(value):
    text = json.dumps(value)
    expected = json.loads(text)
    got = json_value(text.encode())
    assert json.dumps(got) == json.dumps(expected)
    assert repr(got) == repr(expected) or _has_nan(expected)  # nan != nan, so repr for the rest


def _has_nan(value) -> bool:
    if isinstance(value, float):
        return math.isnan(value)
    items = value.values() if isinstance(value, dict) else value if isinstance(value, list) else ()
    return any(_has_nan(v) for v in items)


def _chunks(path) -> list[Chunk]:
    data = path.read_bytes()
    offset, chunks = len(MAGIC), []
    while offset + _RECORD_HEAD.size <= len(data):
        opcode, length = _RECORD_HEAD.unpack_from(data, offset)
        body = data[offset + _RECORD_HEAD.size: offset + _RECORD_HEAD.size + length]
        if opcode == 0x06:  # chunk
            chunks.append(Chunk.read(ReadDataStream(io.BytesIO(body))))
        offset += _RECORD_HEAD.size + length
    return chunks


@pytest.mark.parametrize("compress", [True, False])
def test_chunks_cut_up_as_breakup_chunk_does(tmp_path, compress):
    path = tmp_path / "run.mcap"
    with Recorder(path, {"scenario": "unit"}, chunk_interval_s=0.5, compress=compress) as rec:
        rec.register_all(TOPICS)
        for step in range(60):
            rec.write("/control/commands", {"step": step, "c": 0.19, "big": 2**70, "nan": float("nan")}, step * 37_200_000)
    chunks = _chunks(path)
    assert len(chunks) >= 2 and {c.compression for c in chunks} == {"zstd" if compress else ""}
    for chunk in chunks:
        assert _chunk_records(chunk) == breakup_chunk(chunk, validate_crc=True)
    messages = read_capture(path).topic("/control/commands")
    assert [m.message["big"] for m in messages] == [2**70] * 60  # exact, through json
    assert all(m.message["nan"] is None or math.isnan(m.message["nan"]) for m in messages)


def test_a_chunk_the_fast_path_cannot_judge_goes_to_breakup_chunk(tmp_path):
    path = tmp_path / "run.mcap"
    with Recorder(path, {"scenario": "unit"}, compress=False) as rec:
        rec.register_all(TOPICS)
        rec.write("/control/commands", {"step": 0}, 0)
    (chunk,) = _chunks(path)
    cut = dataclasses.replace(chunk, uncompressed_crc=0, data=chunk.data[:-3])  # no CRC, the last record cut short
    assert _chunk_records(cut) is None
    assert _chunk_records(dataclasses.replace(chunk, uncompressed_crc=chunk.uncompressed_crc ^ 1)) is None
    assert _chunk_records(chunk) == breakup_chunk(chunk, validate_crc=True)  # positive control


def test_suspended_gc_restores_the_collector():
    assert gc.isenabled()
    with suspended_gc():
        assert not gc.isenabled()
    assert gc.isenabled()
    gc.disable()
    try:
        with suspended_gc():
            pass
        assert not gc.isenabled()  # off before, off after
    finally:
        gc.enable()
