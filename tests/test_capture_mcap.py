"""MCAP recorder and tolerant reader: real files, the mcap library's own reader."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from amos.capture import TOPICS, CaptureError, Recorder, read_capture
from amos.version import build_info

STEP_NS = 37_200_000
TINY_JPEG = bytes.fromhex("ffd8ffe000104a46494600010100000100010000ffd9")


def _record(path, steps=100, chunk_interval_s=1.0, compress=True):
    with Recorder(path, {"scenario": "unit", "model": "none"}, chunk_interval_s=chunk_interval_s,
                  compress=compress) as rec:
        rec.register_all(TOPICS)
        rec.register("/hil/assertions", "hil.Assertion", {"type": "object", "properties": {"ok": {"type": "boolean"}}})
        for step in range(steps):
            t = step * STEP_NS
            rec.write("/control/commands", {"step": step, "c": 0.19, "commands": {"TR0": np.float64(0.5)}}, t)
            rec.write("/control/neurons", {"step": step, "cpg": np.array([0.1, 0.2])}, t)
            if step % 10 == 0:
                rec.write_image("/camera/image", TINY_JPEG, t)
        rec.write("/hil/assertions", {"ok": True}, steps * STEP_NS)
    return rec


def test_capture_opens_with_the_mcap_reader_and_holds_the_topics(tmp_path):
    path = tmp_path / "run.mcap"
    rec = _record(path)
    assert rec.stats.messages == rec.stats.written == 100 * 2 + 10 + 1
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic: ch for ch in summary.channels.values()}
        assert set(TOPICS) | {"/hil/assertions"} == set(topics)
        for ch in topics.values():
            assert ch.message_encoding == "json"
            assert summary.schemas[ch.schema_id].encoding == "jsonschema"
        assert summary.schemas[topics["/camera/image"].schema_id].name == "foxglove.CompressedImage"
        # About one chunk per second of log time: 100 steps = 3.7 s.
        assert 3 <= summary.statistics.chunk_count <= 6
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["amos"] == {"scenario": "unit", "model": "none"} | build_info()  # which code wrote it
        images = [json.loads(m.data) for _, ch, m in reader.iter_messages(topics=["/camera/image"])]
    assert len(images) == 10
    assert images[1]["timestamp"] == {"sec": 0, "nsec": 10 * STEP_NS} and images[1]["format"] == "jpeg"


def test_read_capture_round_trip(tmp_path):
    path = tmp_path / "run.mcap"
    _record(path)
    cap = read_capture(path)
    assert cap.complete and cap.lost_bytes == 0 and cap.lost_messages == 0 and not cap.problems
    assert cap.topics["/control/commands"] == 100 and cap.topics["/mboard/tx"] == 0
    topic, t, msg = cap.topic("/control/neurons")[3]
    assert (topic, t, msg) == ("/control/neurons", 3 * STEP_NS, {"step": 3, "cpg": [0.1, 0.2]})
    assert cap.metadata["amos"]["scenario"] == "unit"
    assert cap.schemas["/hil/assertions"][0] == "hil.Assertion"


@settings(max_examples=40, deadline=None)
@given(cut=st.floats(min_value=0.02, max_value=0.999))
def test_truncated_capture_reads_up_to_the_last_complete_chunk(tmp_path_factory, cut):
    full_path = tmp_path_factory.getbasetemp() / "full.mcap"
    if not full_path.exists():
        _record(full_path, steps=200)
    data = full_path.read_bytes()
    full = read_capture(full_path)
    cut_path = tmp_path_factory.mktemp("cut") / "cut.mcap"
    size = int(len(data) * cut)
    cut_path.write_bytes(data[:size])
    part = read_capture(cut_path)
    assert not part.complete
    assert part.messages == full.messages[: len(part.messages)]
    if size in _record_ends(data):  # cut between two records: nothing is half-read
        assert part.lost_bytes == 0
    else:
        assert 0 < part.lost_bytes <= size
    assert len(part.messages) + part.lost_messages <= len(full.messages)
    # What is lost beyond the cut is at most one chunk and its indexes (or the summary).
    with open(full_path, "rb") as f:
        summary = make_reader(f).get_summary()
    largest = max(ci.chunk_length + ci.message_index_length for ci in summary.chunk_indexes)
    data_end = max(ci.chunk_start_offset + ci.chunk_length + ci.message_index_length for ci in summary.chunk_indexes)
    assert part.lost_bytes <= largest or size > data_end


def _record_ends(data: bytes) -> set[int]:
    """The offsets where one of the file's records ends (the magic and every top-level record)."""
    ends, offset = {8}, 8
    while offset + 9 <= len(data):
        _, length = struct.unpack_from("<BQ", data, offset)
        offset += 9 + length
        ends.add(offset)
    return ends


def test_cut_on_a_record_boundary_loses_no_bytes_but_is_not_complete(tmp_path):
    """The flaky draw's case (cut 0.9507 landed between two summary records): nothing half-read."""
    path = tmp_path / "run.mcap"
    _record(path, steps=200)
    data = path.read_bytes()
    full = read_capture(path)
    for end in sorted(_record_ends(data))[1:-1:7]:
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:end])
        part = read_capture(cut)
        assert not part.complete and part.lost_bytes == 0 and part.lost_messages == 0
        assert part.messages == full.messages[: len(part.messages)]


def test_truncated_capture_loses_about_one_second(tmp_path):
    path = tmp_path / "run.mcap"
    _record(path, steps=270)  # 10 s of log time
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 3 // 4])
    full, part = read_capture(path), read_capture(cut)
    last_full = full.topic("/control/commands")[-1].log_time_ns
    last_kept = part.topic("/control/commands")[-1].log_time_ns
    cut_time = last_full * 3 / 4
    assert cut_time - last_kept <= 1.1e9
    assert part.lost_messages > 0


def test_killed_writer_leaves_readable_chunks(tmp_path):
    """A capture never closed (process killed) is readable up to its flushed chunks."""
    import subprocess
    import sys

    path = tmp_path / "killed.mcap"
    code = (
        "import sys, time\n"
        "from amos.capture import Recorder, TOPICS\n"
        f"rec = Recorder({str(path)!r}, {{'scenario': 'kill'}})\n"
        "rec.register_all(TOPICS)\n"
        "for step in range(100):\n"
        "    rec.write('/control/commands', {'step': step}, step * 37_200_000)\n"
        "time.sleep(2.0)\n"
        "import os; os._exit(9)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=False, timeout=60)
    cap = read_capture(path)
    assert not cap.complete
    steps = [m.message["step"] for m in cap.topic("/control/commands")]
    # The last ~second (≤ 27 steps) may still be in the open chunk; a wall-time flush
    # normally writes it too while the process sleeps.
    assert steps == list(range(len(steps))) and len(steps) >= 100 - 28


def test_recorder_rejects_bad_use(tmp_path):
    with pytest.raises(CaptureError, match="str to str"):
        Recorder(tmp_path / "a.mcap", {"n": 3})
    with pytest.raises(CaptureError, match="cannot create"):
        Recorder(tmp_path / "no" / "dir.mcap", {})
    with Recorder(tmp_path / "b.mcap", {}) as rec:
        with pytest.raises(CaptureError, match="not registered"):
            rec.write("/x", {}, 0)
        rec.register("/x", "X", {"type": "object"})
        with pytest.raises(CaptureError, match="already registered"):
            rec.register("/x", "X", {"type": "object"})
        with pytest.raises(CaptureError, match="JSON"):
            rec.write("/x", {"v": object()}, 0)
    with pytest.raises(CaptureError, match="closed"):
        rec.write("/x", {}, 0)


def test_reader_rejects_foreign_file(tmp_path):
    path = tmp_path / "x.mcap"
    path.write_bytes(b"not an mcap file at all")
    with pytest.raises(CaptureError, match="not an MCAP"):
        read_capture(path)


def test_corrupt_chunk_is_skipped_and_reported(tmp_path):
    path = tmp_path / "run.mcap"
    _record(path, steps=100, compress=False)  # the step numbers are found in the file's bytes
    data = bytearray(path.read_bytes())
    needle = b'"step":40,'
    at = data.find(needle)
    data[at + 8] = ord("7")  # 40 -> 47 inside the chunk: its CRC no longer matches
    path.write_bytes(bytes(data))
    cap = read_capture(path)
    assert cap.complete and any("unreadable" in p for p in cap.problems)
    steps = [m.message["step"] for m in cap.topic("/control/commands")]
    # The whole second chunk (about steps 27..53) is dropped, nothing else.
    assert set(range(30, 50)).isdisjoint(steps) and steps[0] == 0 and steps[-1] == 99
    assert len(steps) >= 100 - 28
