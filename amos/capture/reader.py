"""Read an MCAP capture back, tolerating a truncated or partly corrupt file.

``read_capture`` walks the file record by record. A record cut off by the end
of the file (a crashed or killed run) ends the read: everything before it is
kept, and ``lost_bytes`` / ``lost_messages`` say what was dropped. A chunk
whose CRC does not match is skipped and reported in ``problems``.
"""

from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterator, Mapping, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, breakup_chunk

from amos.capture.errors import CaptureError

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
# Chunk record fields before its records: start, end, uncompressed size, crc.
_CHUNK_HEAD = struct.Struct("<QQQI")


class CaptureMessage(NamedTuple):
    """One decoded message: unpacks as ``topic, log_time_ns, message``."""

    topic: str
    log_time_ns: int
    message: dict[str, Any]


@dataclass(frozen=True)
class Capture:
    """A capture's messages (file order), topics, metadata, and what could not be read.

    ``complete``: the footer was reached. ``lost_bytes``: bytes after the last
    readable record. ``lost_messages``: complete messages seen in the cut-off
    chunk (a lower bound; its rest is gone), or None if that chunk is compressed.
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


def _count_partial_chunk(content: bytes) -> int | None:
    """Complete message records inside the available part of a cut-off chunk."""
    offset = _CHUNK_HEAD.size
    if len(content) < offset + 4:
        return 0
    (n,) = struct.unpack_from("<I", content, offset)
    compression = content[offset + 4 : offset + 4 + n]
    offset += 4 + n + 8  # compression string, records length
    if compression:
        return None
    count = 0
    while offset + _RECORD_HEAD.size <= len(content):
        opcode, length = _RECORD_HEAD.unpack_from(content, offset)
        offset += _RECORD_HEAD.size + length
        if offset > len(content):
            break
        count += opcode == Opcode.MESSAGE
    return count


class _State:
    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.messages: list[CaptureMessage] = []
        self.metadata: dict[str, Mapping[str, str]] = {}
        self.problems: list[str] = []
        self.chunks = 0

    def take(self, record: object) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record
        elif isinstance(record, Metadata):
            self.metadata[record.name] = MappingProxyType(dict(record.metadata))
        elif isinstance(record, Message):
            channel = self.channels.get(record.channel_id)
            if channel is None or channel.message_encoding != "json":
                self.problems.append(f"message on unknown or non-JSON channel {record.channel_id}")
                return
            try:
                message = json.loads(record.data)
            except ValueError as exc:
                self.problems.append(f"bad JSON on {channel.topic} at {record.log_time}: {exc}")
                return
            self.messages.append(CaptureMessage(channel.topic, record.log_time, message))


def read_capture(path: str | Path) -> Capture:
    """Read a capture; raises CaptureError only if it is not an MCAP file at all."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CaptureError(f"cannot read capture {path}: {exc}") from exc
    if not data.startswith(MAGIC):
        raise CaptureError(f"{path} is not an MCAP file (bad magic)")
    state = _State()
    offset, complete, lost_messages = len(MAGIC), False, 0
    while offset < len(data):
        if offset + _RECORD_HEAD.size > len(data):
            break
        opcode, length = _RECORD_HEAD.unpack_from(data, offset)
        end = offset + _RECORD_HEAD.size + length
        if end > len(data):
            if opcode == Opcode.CHUNK:
                lost_messages = _count_partial_chunk(data[offset + _RECORD_HEAD.size :])
            break
        stream = ReadDataStream(io.BytesIO(data[offset + _RECORD_HEAD.size : end]))
        try:
            if opcode == Opcode.CHUNK:
                chunk = Chunk.read(stream)
                for record in breakup_chunk(chunk, validate_crc=True):
                    state.take(record)
                state.chunks += 1
            elif opcode == Opcode.MESSAGE:
                state.take(Message.read(stream, length))
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA):
                reader = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.METADATA: Metadata}
                state.take(reader[opcode].read(stream))
            elif opcode == Opcode.FOOTER:
                complete = True
                offset = end
                break
        except (CRCValidationError, McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
            state.problems.append(f"unreadable record (opcode {opcode:#x}) at byte {offset}: {exc}")
        offset = end
    lost_bytes = 0 if complete else len(data) - offset
    schemas = {
        ch.topic: (
            state.schemas[ch.schema_id].name if ch.schema_id in state.schemas else "",
            _schema_dict(state.schemas.get(ch.schema_id)),
        )
        for ch in state.channels.values()
    }
    return Capture(
        path=path,
        messages=tuple(state.messages),
        schemas=MappingProxyType(schemas),
        metadata=MappingProxyType(state.metadata),
        complete=complete,
        chunks=state.chunks,
        lost_bytes=lost_bytes,
        lost_messages=lost_messages if not complete else 0,
        problems=tuple(state.problems),
    )


def _schema_dict(schema: Schema | None) -> dict[str, Any]:
    if schema is None or schema.encoding != "jsonschema":
        return {}
    try:
        return json.loads(schema.data)
    except ValueError:
        return {}
