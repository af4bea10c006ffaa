"""Streaming reply decoder: bytes in as they arrive, SensorReadings out.

Framing rule: a reply is 33 bytes whose last byte is 0x00. The decoder looks
at the 33rd buffered byte; if it is 0x00 the 33 bytes are a reply, otherwise
it drops bytes from the front until the next 0x00 sits 33rd (the earliest
alignment that can be a reply) and counts one resync per lost alignment.

Limits: the protocol has no start byte in replies and no checksum, and channel
bytes may be 0x00, so after stray bytes a reply that contains 0x00 channel
bytes can be misframed (a 0x00 channel taken for the sync), and a reply whose
sync was lost cannot be told from one whose last channel is 0x00. Frames that
stay aligned are always decoded right. The link reduces the risk by emptying
the decoder and the input before each request, as the board only ever sends a
reply after a request.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from amos.mboard.codec import SYNC
from amos.mboard.sensors import REPLY_LEN, SensorReading, decode_reply

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class DecoderCounters:
    """Replies decoded, alignments lost, and bytes dropped (stray, or by reset())."""

    frames: int = 0
    resyncs: int = 0
    bytes_dropped: int = 0


class ReplyDecoder:
    """Finds 33-byte replies in a byte stream; never raises on any input.

    ``on_drop(data)``, if given, is called with every run of bytes dropped.
    The buffer never holds more than 32 bytes between calls.
    """

    def __init__(self, on_drop: Callable[[bytes], None] | None = None) -> None:
        self._buf = bytearray()
        self._on_drop = on_drop
        self._aligned = True
        self._frames = 0
        self._resyncs = 0
        self._dropped = 0

    @property
    def counters(self) -> DecoderCounters:
        return DecoderCounters(self._frames, self._resyncs, self._dropped)

    @property
    def buffered(self) -> int:
        """Bytes held that may start a reply."""
        return len(self._buf)

    @property
    def bytes_needed(self) -> int:
        """Bytes that would complete a reply at the current alignment (≥ 1)."""
        return max(1, REPLY_LEN - len(self._buf))

    def feed(self, data: bytes) -> list[SensorReading]:
        """Add received bytes; return the replies they complete, oldest first."""
        buf = self._buf
        buf += data
        readings: list[SensorReading] = []
        while len(buf) >= REPLY_LEN:
            if buf[REPLY_LEN - 1] == SYNC:
                readings.append(decode_reply(bytes(buf[:REPLY_LEN])))
                del buf[:REPLY_LEN]
                self._frames += 1
                self._aligned = True
                continue
            nxt = buf.find(SYNC, REPLY_LEN)
            self._drop((nxt if nxt >= 0 else len(buf)) - (REPLY_LEN - 1))
            if self._aligned:
                self._resyncs += 1
                self._aligned = False
        return readings

    def reset(self) -> int:
        """Drop the buffered bytes (counted as dropped); return how many."""
        n = len(self._buf)
        self._drop(n)
        self._aligned = True
        return n

    def _drop(self, n: int) -> None:
        if n <= 0:
            return
        dropped = bytes(self._buf[:n])
        del self._buf[:n]
        self._dropped += n
        log.debug("dropped %d bytes: %s", n, dropped.hex())
        if self._on_drop is not None:
            self._on_drop(dropped)
