"""The board side of the MBoard v2 serial protocol as a pure state machine.

Like h11's `Connection`, `BoardProtocol` owns no file descriptor:
`receive_data(bytes)` turns the bytes the host sent into events and `reply()`
turns sensor channels into the bytes to send back. Nothing in here sleeps,
reads or writes; the pty loop in emulator.serve is a thin shell around it.

Wire format (amos2.md, section 3):

- motor frame, 34 bytes: 0x01, 32 port bytes (never 0x00), 0x00;
- sensor request: 0x02 0x00, possibly followed in the same write by junk
  (the original driver wrote a whole 100-byte buffer);
- sensor reply, 33 bytes: 32 channel bytes, then 0x00.

Resync: a byte that does not start a complete, well-formed message is dropped
as garbage and parsing restarts at the next byte, so one corrupted byte costs
at most the message it hit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from emulator.errors import EmulatorError

MOTOR_START = 0x01
SENSOR_START = 0x02
SYNC = 0x00
N_PORTS = 32
N_CHANNELS = 32
#: 0x01, one byte per port, 0x00.
MOTOR_FRAME_LEN = 2 + N_PORTS
#: 0x02 0x00.
REQUEST_LEN = 2
#: One byte per channel, then 0x00.
REPLY_LEN = N_CHANNELS + 1
#: Bytes after a sensor request that are skipped as junk: the original driver
#: sent its request as a 100-byte buffer, of which only the first 2 mean anything.
MAX_REQUEST_JUNK = 100 - REQUEST_LEN
_SYNC_BYTE = bytes([SYNC])
_REQUEST_BYTES = bytes([SENSOR_START, SYNC])


class BoardProtocolError(EmulatorError):
    """The board side was used wrongly (not raised for bad bytes from the host)."""


@dataclass(frozen=True)
class ReceivedMotorFrame:
    """A well-formed motor frame. `ports`: the 32 port bytes; `end`: stream offset after it."""

    ports: bytes
    end: int


@dataclass(frozen=True)
class SensorRequest:
    """A sensor request (0x02 0x00). `end`: stream offset after it."""

    end: int


@dataclass(frozen=True)
class Garbage:
    """`n_bytes` bytes that started no well-formed message, ending at stream offset `end`."""

    n_bytes: int
    end: int


@dataclass(frozen=True)
class Junk:
    """`n_bytes` bytes skipped after a sensor request (the driver's buffer tail)."""

    n_bytes: int
    end: int


Event = ReceivedMotorFrame | SensorRequest | Garbage | Junk


class BoardProtocol:
    """Bytes from the host in, events out; sensor channels in, reply bytes out.

    Stream offsets count every byte ever passed to `receive_data`, so a caller
    that knows when each byte arrived knows when each event completed.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._offset = 0  # stream offset of self._buf[0]
        self._junk_left = 0

    @property
    def bytes_received(self) -> int:
        """Stream offset after the last byte passed in (buffered bytes included)."""
        return self._offset + len(self._buf)

    @property
    def skipping_junk(self) -> bool:
        """Whether bytes now would be skipped as the tail of a sensor request."""
        return self._junk_left > 0

    def line_idle(self) -> None:
        """Tell the machine the host has stopped sending: a request's junk tail is over."""
        self._junk_left = 0

    def receive_data(self, data: bytes) -> list[Event]:
        """Feed bytes from the host; return the events they complete, in order."""
        if not self._buf and not self._junk_left:
            alone = self._alone(data)
            if alone is not None:
                return alone
        buf = self._buf
        buf += data
        events: list[Event] = []
        garbage = junk = 0
        i = 0

        def flush(at: int) -> None:
            nonlocal garbage, junk
            if junk:
                events.append(Junk(junk, self._offset + at))
            if garbage:
                events.append(Garbage(garbage, self._offset + at))
            garbage = junk = 0

        while i < len(buf):
            head = buf[i]
            if head == MOTOR_START:
                status = _frame_status(buf, i)
                if status is None:
                    break  # wait for the rest of the frame
                if status:
                    flush(i)
                    i += MOTOR_FRAME_LEN
                    events.append(ReceivedMotorFrame(bytes(buf[i - N_PORTS - 1 : i - 1]), self._offset + i))
                    self._junk_left = 0
                    continue
            elif head == SENSOR_START and not self._junk_left:
                if i + 1 == len(buf):
                    break  # wait for the second byte
                if buf[i + 1] == SYNC:
                    flush(i)
                    i += REQUEST_LEN
                    events.append(SensorRequest(self._offset + i))
                    self._junk_left = MAX_REQUEST_JUNK
                    continue
            if self._junk_left:
                self._junk_left -= 1
                if garbage:
                    flush(i)
                junk += 1
            else:
                if junk:
                    flush(i)
                garbage += 1
            i += 1
        flush(i)
        del buf[:i]
        self._offset += i
        return events

    def _alone(self, data: bytes) -> list[Event] | None:
        """With nothing buffered and no junk to skip, data that is exactly one request or one
        well-formed frame (what a host sends in one write): the loop's events and state, without
        the loop; else None."""
        if data == _REQUEST_BYTES:
            self._offset += REQUEST_LEN
            self._junk_left = MAX_REQUEST_JUNK
            return [SensorRequest(self._offset)]
        if len(data) == MOTOR_FRAME_LEN and data[0] == MOTOR_START and data.find(_SYNC_BYTE, 1) == N_PORTS + 1:
            self._offset += MOTOR_FRAME_LEN
            return [ReceivedMotorFrame(bytes(data[1:-1]), self._offset)]
        return None

    def reply(self, channels: np.ndarray | bytes) -> bytes:
        """The 33 reply bytes for sensor channels 1..32 (shape (32,), values 0..255)."""
        if isinstance(channels, bytes):
            if len(channels) != N_CHANNELS:
                raise BoardProtocolError(f"a reply carries {N_CHANNELS} channels, got shape ({len(channels)},)")
            return channels + _SYNC_BYTE
        raw = np.asarray(bytearray(channels) if isinstance(channels, bytes) else channels)
        if raw.shape != (N_CHANNELS,):
            raise BoardProtocolError(f"a reply carries {N_CHANNELS} channels, got shape {raw.shape}")
        if raw.dtype != np.uint8 and (raw.min() < 0 or raw.max() > 255):
            raise BoardProtocolError("sensor channels must be bytes (0..255)")
        return raw.astype(np.uint8).tobytes() + _SYNC_BYTE


def _frame_status(buf: bytearray, i: int) -> bool | None:
    """For buf[i] == 0x01: True if a well-formed frame starts there, False if
    none can, None if more bytes are needed to tell."""
    end = i + MOTOR_FRAME_LEN - 1  # index of the closing 0x00
    zero = buf.find(SYNC, i + 1, end + 1)
    if zero == end:
        return True
    if zero != -1:
        return False
    return None if len(buf) <= end else False
