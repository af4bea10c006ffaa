"""Read an MCAP capture back, tolerating a truncated or partly damaged file.

``read_capture`` walks the file record by record and decodes what it can. A
record cut off by the end of the file (a crashed or killed run) ends the
read: everything before it is kept, and ``lost_bytes`` / ``lost_messages``
say what was dropped. A chunk that cannot be read (CRC mismatch, bad
compressed data) is skipped and listed in ``lost_chunks`` with the log-time
span its header gives. Schema and channel definitions are taken from
wherever they survive — any chunk (the recorder repeats them in every
chunk), the file's top level or its summary section — before any message is
decoded, so a damaged first chunk costs only that chunk's messages.
"""

from __future__ import annotations

import contextlib
import gc
import io
import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterator, Mapping, NamedTuple

import orjson
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, breakup_chunk

from amos.capture.errors import CaptureError

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
# Message record fields before its data: channel id, sequence, log time, publish time.
_MESSAGE_HEAD = struct.Struct("<HIQQ")
_IN_CHUNK = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel}
# Chunk record fields before its records: start, end, uncompressed size, crc.
_CHUNK_HEAD = struct.Struct("<QQQI")
_TOP_LEVEL = {Opcode.MESSAGE: Message, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.METADATA: Metadata}
_SUMMARY = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.CHUNK_INDEX: ChunkIndex}
# Footer record (opcode, length, summary start, summary offset start, crc) and the closing magic.
_FOOTER = struct.Struct("<BQQQI")
_BAD_DATA = (CRCValidationError, McapError, struct.error, UnicodeDecodeError, ValueError,
             zstandard.ZstdError, EOFError, RuntimeError)


class CaptureMessage(NamedTuple):
    """One decoded message: unpacks as ``topic, log_time_ns, message``."""

    topic: str
    log_time_ns: int
    message: dict[str, Any]


@dataclass(frozen=True)
class LostChunk:
    """A chunk that could not be read: where it is, the log times its header gives, why."""

    offset: int
    start_ns: int | None
    end_ns: int | None
    reason: str


@dataclass(frozen=True)
class Capture:
    """A capture's messages (file order), topics, metadata, and what could not be read.

    ``complete``: the footer was reached. ``lost_bytes``: bytes after the last
    readable record (0 when the file was cut on a record boundary).
    ``lost_messages``: complete messages seen in the cut-off chunk (a lower
    bound; its rest is gone). ``lost_chunks``: unreadable chunks, each also
    described in ``problems``.
    """

    path: Path
    messages: tuple[CaptureMessage, ...]
    schemas: Mapping[str, tuple[str, dict[str, Any]]]
    metadata: Mapping[str, Mapping[str, str]]
    complete: bool
    chunks: int
    lost_bytes: int = 0
    lost_messages: int | None = 0
    problems: tuple[str, ...] = field(default=())
    lost_chunks: tuple[LostChunk, ...] = field(default=())
    #: Log-time span (first, last ns) of the cut-off chunk, when its header survived.
    cut_span_ns: tuple[int, int] | None = None

    def __iter__(self) -> Iterator[CaptureMessage]:
        return iter(self.messages)

    def __len__(self) -> int:
        return len(self.messages)

    @property
    def topics(self) -> dict[str, int]:
        """Topic → number of messages read."""
        counts = dict.fromkeys(self.schemas, 0)
        for m in self.messages:
            counts[m.topic] = counts.get(m.topic, 0) + 1
        return counts

    def topic(self, name: str) -> list[CaptureMessage]:
        """The messages of one topic, in file order."""
        return [m for m in self.messages if m.topic == name]


def _chunk_span(body: bytes) -> tuple[int | None, int | None]:
    if len(body) < 16:
        return None, None
    start, end = struct.unpack_from("<QQ", body, 0)
    return start, end


def _count_partial_chunk(content: bytes) -> int:
    """Complete message records inside the available part of a cut-off chunk (zstd or plain).

    At least 1: a chunk is only written with a message in it. (A zstd chunk of
    a second is usually one zstd block, which decodes only whole.)
    """
    return max(1, _count_partial_records(content))


def _count_partial_records(content: bytes) -> int:
    offset = _CHUNK_HEAD.size
    if len(content) < offset + 4:
        return 0
    (n,) = struct.unpack_from("<I", content, offset)
    compression = content[offset + 4 : offset + 4 + n]
    records = content[offset + 4 + n + 8 :]
    if compression == b"zstd":
        try:
            records = zstandard.ZstdDecompressor().decompressobj().decompress(records)
        except zstandard.ZstdError:
            return 0
    elif compression:
        return 0
    count, offset = 0, 0
    while offset + _RECORD_HEAD.size <= len(records):
        opcode, length = _RECORD_HEAD.unpack_from(records, offset)
        offset += _RECORD_HEAD.size + length
        if offset > len(records):
            break
        count += opcode == Opcode.MESSAGE
    return count


@dataclass
class _Walk:
    """What one pass over the file found: record groups in file order, and the losses."""

    groups: dict[int, list[McapRecord]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    lost_chunks: list[LostChunk] = field(default_factory=list)
    chunks: int = 0
    complete: bool = False
    end: int = len(MAGIC)
    lost_messages: int = 0
    cut_span_ns: tuple[int, int] | None = None


def _walk(data: bytes) -> _Walk:
    walk = _Walk()
    offset = len(MAGIC)
    while offset + _RECORD_HEAD.size <= len(data):
        opcode, length = _RECORD_HEAD.unpack_from(data, offset)
        end = offset + _RECORD_HEAD.size + length
        if end > len(data):
            if opcode == Opcode.CHUNK:
                content = data[offset + _RECORD_HEAD.size :]
                walk.lost_messages = _count_partial_chunk(content)
                span = _chunk_span(content)
                walk.cut_span_ns = span if span[0] is not None else None  # type: ignore[assignment]
            break
        body = data[offset + _RECORD_HEAD.size : end]
        try:
            if opcode == Opcode.CHUNK:
                walk.groups[offset] = _read_chunk(body)
                walk.chunks += 1
            elif opcode in _TOP_LEVEL:
                reader = _TOP_LEVEL[opcode]
                stream = ReadDataStream(io.BytesIO(body))
                walk.groups[offset] = [reader.read(stream, length) if opcode == Opcode.MESSAGE else reader.read(stream)]
            elif opcode == Opcode.FOOTER:
                walk.complete = True
                offset = end
                break
        except _BAD_DATA as exc:
            walk.problems.append(f"unreadable record (opcode {opcode:#x}) at byte {offset}: {exc}")
            if opcode == Opcode.CHUNK:
                walk.lost_chunks.append(LostChunk(offset, *_chunk_span(body), str(exc)))
        offset = end
    walk.end = offset
    return walk


def _read_chunk(body: bytes) -> list[McapRecord]:
    chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
    records = _chunk_records(chunk)
    return records if records is not None else breakup_chunk(chunk, validate_crc=True)


def _chunk_records(chunk: Chunk) -> list[McapRecord] | None:
    """The chunk's schemas, channels and messages as mcap's ``breakup_chunk`` gives them, the messages
    cut out with one struct call each rather than a stream read per field (several times faster);
    None for whatever breakup_chunk alone should judge: another compression, a CRC mismatch, a
    record that does not fit."""
    if chunk.compression == "zstd":
        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif not chunk.compression:
        data = chunk.data
    else:
        return None
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        return None
    records: list[McapRecord] = []
    offset, size = 0, len(data)
    while offset < size:
        if offset + _RECORD_HEAD.size > size:
            return None
        opcode, length = _RECORD_HEAD.unpack_from(data, offset)
        start = offset + _RECORD_HEAD.size
        offset = start + length
        if offset > size:
            return None
        if opcode == Opcode.MESSAGE:
            if length < _MESSAGE_HEAD.size:
                return None
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, start)
            records.append(Message(channel_id=channel_id, log_time=log_time, data=data[start + _MESSAGE_HEAD.size:offset],
                                   publish_time=publish_time, sequence=sequence))
        elif opcode in _IN_CHUNK:
            records.append(_IN_CHUNK[opcode].read(ReadDataStream(io.BytesIO(data[start:offset]))))
    return records


def _summary_section(data: bytes) -> list[McapRecord] | None:
    """The summary section's schemas, channels and chunk indexes, if the footer at the end is intact."""
    at = len(data) - len(MAGIC) - _FOOTER.size
    if at < len(MAGIC) or not data.endswith(MAGIC):
        return None
    opcode, length, start, _, _ = _FOOTER.unpack_from(data, at)
    if opcode != Opcode.FOOTER or length != _FOOTER.size - _RECORD_HEAD.size or not len(MAGIC) <= start <= at:
        return None
    records: list[McapRecord] = []
    offset = start
    while start and offset + _RECORD_HEAD.size <= at:
        opcode, length = _RECORD_HEAD.unpack_from(data, offset)
        end = offset + _RECORD_HEAD.size + length
        if end > at:
            break
        if opcode in _SUMMARY:
            try:
                body = data[offset + _RECORD_HEAD.size : end]
                records.append(_SUMMARY[opcode].read(ReadDataStream(io.BytesIO(body))))
            except _BAD_DATA:
                pass
        offset = end
    return records


def _recover(data: bytes, walk: _Walk) -> None:
    """Read the chunks the walk did not reach, at the offsets the summary's chunk indexes give.

    A damaged record length ends the walk early; with the summary intact,
    every chunk after it is still found, and the file counts as complete.
    """
    summary = _summary_section(data)
    if summary is None:
        return
    walk.groups[len(data)] = [r for r in summary if isinstance(r, (Schema, Channel))]
    lost = {c.offset for c in walk.lost_chunks}
    for index in (r for r in summary if isinstance(r, ChunkIndex)):
        offset = index.chunk_start_offset
        if offset in walk.groups or offset in lost:
            continue
        try:
            opcode, length = _RECORD_HEAD.unpack_from(data, offset)
            end = offset + _RECORD_HEAD.size + length
            if opcode != Opcode.CHUNK or end != offset + index.chunk_length:
                raise ValueError(f"no chunk record of {index.chunk_length} bytes there")
            walk.groups[offset] = _read_chunk(data[offset + _RECORD_HEAD.size : end])
            walk.chunks += 1
        except _BAD_DATA as exc:
            walk.problems.append(f"unreadable chunk at byte {offset} (summary index): {exc}")
            walk.lost_chunks.append(LostChunk(offset, index.message_start_time, index.message_end_time, str(exc)))
    if not walk.complete:
        walk.problems.append(f"damaged record at byte {walk.end}: the chunks after it were found by the summary")
        walk.complete, walk.end, walk.lost_messages, walk.cut_span_ns = True, len(data), 0, None


def _decode(walk: _Walk) -> tuple[list[CaptureMessage], dict[int, Schema], dict[int, Channel], dict[str, Any]]:
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    metadata: dict[str, Mapping[str, str]] = {}
    groups = [walk.groups[k] for k in sorted(walk.groups)]  # file order
    for group in groups:
        for record in group:
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                channels.setdefault(record.id, record)
            elif isinstance(record, Metadata):
                metadata[record.name] = MappingProxyType(dict(record.metadata))
    messages: list[CaptureMessage] = []
    for group in groups:
        for record in group:
            if not isinstance(record, Message):
                continue
            channel = channels.get(record.channel_id)
            if channel is None or channel.message_encoding != "json":
                walk.problems.append(f"message on unknown or non-JSON channel {record.channel_id}")
                continue
            try:
                messages.append(CaptureMessage(channel.topic, record.log_time, json_value(record.data)))
            except ValueError as exc:
                walk.problems.append(f"bad JSON on {channel.topic} at {record.log_time}: {exc}")
    return messages, schemas, channels, metadata


@contextlib.contextmanager
def suspended_gc() -> Iterator[None]:
    """The cyclic garbage collector off inside (as it was outside): for code that builds many objects
    and keeps them, which otherwise sets off collections over all of them again and again."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def read_capture(path: str | Path) -> Capture:
    """Read a capture; raises CaptureError only if it is not an MCAP file at all."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CaptureError(f"cannot read capture {path}: {exc}") from exc
    if not data.startswith(MAGIC):
        raise CaptureError(f"{path} is not an MCAP file (bad magic)")
    with suspended_gc():  # its messages hold no cycles, and a collection per few hundred costs as much as the read
        walk = _walk(data)
        _recover(data, walk)
        messages, schemas, channels, metadata = _decode(walk)
    topics = {
        ch.topic: (schemas[ch.schema_id].name if ch.schema_id in schemas else "",
                   _schema_dict(schemas.get(ch.schema_id)))
        for ch in channels.values()
    }
    return Capture(
        path=path,
        messages=tuple(messages),
        schemas=MappingProxyType(topics),
        metadata=MappingProxyType(metadata),
        complete=walk.complete,
        chunks=walk.chunks,
        lost_bytes=0 if walk.complete else len(data) - walk.end,
        lost_messages=0 if walk.complete else walk.lost_messages,
        problems=tuple(walk.problems),
        lost_chunks=tuple(walk.lost_chunks),
        cut_span_ns=None if walk.complete else walk.cut_span_ns,
    )


#: Every byte to a space but digits (to 0) and minus signs: integers that orjson reads as floats (more
#: than 64 bits: 20 digits and more unsigned, 19 after a minus sign) show as runs of zeros.
_DIGIT_RUNS = bytes(ord("0") if ord("0") <= i <= ord("9") else i if i == ord("-") else ord(" ") for i in range(256))
_BIG_INTS = (b"0" * 20, b"-" + b"0" * 19)


def json_value(data: bytes | str) -> Any:
    """``json.loads(data)``, the same value, several times faster: orjson reads what it reads exactly
    (strict JSON in UTF-8, integers within 64 bits; a long run of digits anywhere goes to ``json``),
    ``json`` the rest (NaN and Infinity, which the recorder writes for non-finite numbers; a bigger
    integer; a lone surrogate) and raises its ValueError (``json.JSONDecodeError``) for no JSON."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data
    runs = raw.translate(_DIGIT_RUNS)
    if not any(big in runs for big in _BIG_INTS):
        try:
            return orjson.loads(raw)
        except orjson.JSONDecodeError:
            pass
    return json.loads(data)


def _schema_dict(schema: Schema | None) -> dict[str, Any]:
    if schema is None or schema.encoding != "jsonschema":
        return {}
    try:
        return json.loads(schema.data)
    except ValueError:
        return {}
