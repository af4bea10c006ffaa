"""MCAP recorder: JSON messages on JSON-schema topics, written by a background thread.

``write`` serialises the message in the caller's thread (so the caller may
reuse its dict) and queues the bytes; a writer thread adds them to the MCAP
chunk and closes the chunk — flushed and fsync'ed — once it spans
``chunk_interval_s`` of log time or ``chunk_interval_s`` of wall time has
passed, so a run that crashes or is killed loses about one second at most.
Chunks are uncompressed: JPEG dominates the size, and a truncated chunk stays
countable by the reader. Safe to call from several threads.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from mcap.writer import CompressionType, Writer

from amos.capture.errors import CaptureError
from amos.capture.schemas import COMPRESSED_IMAGE, TopicSpec

log = logging.getLogger(__name__)

#: Name of the metadata record that holds the run's metadata.
METADATA_NAME = "amos"
#: Chunk size limit; the time limit normally closes chunks first.
_CHUNK_BYTES = 4 * 1024 * 1024
_STOP = object()


@dataclass(frozen=True)
class RecorderStats:
    """Messages accepted by ``write``, messages and chunks in the file so far, deepest backlog."""

    messages: int
    written: int
    chunks: int
    max_queue: int


def _to_json(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def encode_message(message: Mapping[str, Any]) -> bytes:
    """The JSON bytes of a message; numpy arrays and scalars become lists and numbers."""
    return json.dumps(message, separators=(",", ":"), default=_to_json).encode()


class Recorder:
    """Write an MCAP capture: ``register`` topics, ``write`` dicts, ``close`` (or use ``with``).

    ``metadata`` (str → str) is stored as the metadata record named "amos".
    """

    def __init__(
        self,
        path: str | Path,
        metadata: Mapping[str, str],
        *,
        chunk_interval_s: float = 1.0,
    ) -> None:
        bad = {k: v for k, v in metadata.items() if not isinstance(k, str) or not isinstance(v, str)}
        if bad:
            raise CaptureError(f"capture metadata must map str to str, got {bad!r}")
        self.path = Path(path)
        try:
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed by the writer thread
        except OSError as exc:
            raise CaptureError(f"cannot create capture {self.path}: {exc}") from exc
        self._writer = Writer(self._file, chunk_size=_CHUNK_BYTES, compression=CompressionType.NONE)
        self._writer.start(profile="", library="amos")
        self._writer.add_metadata(METADATA_NAME, dict(metadata))
        self._interval_ns = int(chunk_interval_s * 1e9)
        self._interval_s = chunk_interval_s
        self._topics: set[str] = set()
        self._lock = threading.Lock()
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._error: BaseException | None = None
        self._closed = False
        self._accepted = 0
        self._messages = 0
        self._chunks = 0
        self._max_queue = 0
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._thread.start()

    # -- caller side -------------------------------------------------------------------------

    def register(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> None:
        """Add a topic whose messages follow ``json_schema``; a topic registers once."""
        self._check()
        with self._lock:
            if topic in self._topics:
                raise CaptureError(f"topic {topic} is already registered")
            self._topics.add(topic)
        self._queue.put(("topic", topic, schema_name, json.dumps(json_schema).encode()))

    def register_all(self, topics: Mapping[str, TopicSpec]) -> None:
        """Register every topic of a ``topic → TopicSpec`` mapping (e.g. ``TOPICS``)."""
        for topic, spec in topics.items():
            self.register(topic, spec.schema_name, spec.json_schema)

    def write(self, topic: str, message: Mapping[str, Any], log_time_ns: int) -> None:
        """Queue ``message`` on a registered topic at ``log_time_ns``."""
        self._check()
        if topic not in self._topics:
            raise CaptureError(f"topic {topic} is not registered; call register() first")
        try:
            data = encode_message(message)
        except (TypeError, ValueError) as exc:
            raise CaptureError(f"message on {topic} cannot be written as JSON: {exc}") from exc
        with self._lock:
            self._accepted += 1
        self._queue.put(("msg", topic, data, int(log_time_ns)))

    def write_image(
        self, topic: str, jpeg: bytes, log_time_ns: int, frame_id: str = "camera"
    ) -> None:
        """Write a JPEG as ``foxglove.CompressedImage``, registering the topic on first use."""
        with self._lock:
            new = topic not in self._topics
        if new:
            self.register(topic, COMPRESSED_IMAGE.schema_name, COMPRESSED_IMAGE.json_schema)
        sec, nsec = divmod(int(log_time_ns), 1_000_000_000)
        self.write(
            topic,
            {
                "timestamp": {"sec": sec, "nsec": nsec},
                "frame_id": frame_id,
                "data": base64.b64encode(jpeg).decode("ascii"),
                "format": "jpeg",
            },
            log_time_ns,
        )

    @property
    def stats(self) -> RecorderStats:
        return RecorderStats(self._accepted, self._messages, self._chunks, self._max_queue)

    def close(self) -> None:
        """Write what is queued, the summary and the footer; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_STOP)
        self._thread.join()
        if self._error is not None:
            raise CaptureError(f"writing capture {self.path} failed: {self._error}") from self._error

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _check(self) -> None:
        if self._closed:
            raise CaptureError(f"capture {self.path} is closed")
        if self._error is not None:
            raise CaptureError(f"writing capture {self.path} failed: {self._error}")

    # -- writer thread -----------------------------------------------------------------------

    def _run(self) -> None:
        channels: dict[str, int] = {}
        sequence: dict[str, int] = {}
        chunk_start: int | None = None
        last_flush = time.monotonic()
        try:
            while True:
                try:
                    item = self._queue.get(timeout=self._interval_s / 4)
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if item is not None:
                    self._max_queue = max(self._max_queue, self._queue.qsize() + 1)
                    if item[0] == "topic":
                        _, topic, schema_name, schema = item
                        schema_id = self._writer.register_schema(schema_name, "jsonschema", schema)
                        channels[topic] = self._writer.register_channel(topic, "json", schema_id)
                        sequence[topic] = 0
                        continue
                    _, topic, data, log_time = item
                    self._writer.add_message(
                        channels[topic], log_time, data, log_time, sequence[topic]
                    )
                    sequence[topic] += 1
                    self._messages += 1
                    if chunk_start is None:
                        chunk_start = log_time
                if chunk_start is not None and (
                    (item is not None and item[3] - chunk_start >= self._interval_ns)
                    or time.monotonic() - last_flush >= self._interval_s
                ):
                    self._flush()
                    chunk_start, last_flush = None, time.monotonic()
            self._writer.finish()
            self._chunks += chunk_start is not None
        except BaseException as exc:  # reported to the caller by _check/close
            log.error("capture writer failed: %s", exc)
            self._error = exc
        finally:
            self._file.close()

    def _flush(self) -> None:
        self._writer.flush()
        os.fsync(self._file.fileno())
        self._chunks += 1
