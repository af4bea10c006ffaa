"""The serial link to an MBoard: a thin loop around the codec over pyserial.

Opens whatever the user names — ``/dev/ttyUSB0``, a pty path, or a pyserial
URL (``loop://``, ``socket://host:port``) — at 57600 8N1. Not thread-safe: one
control loop owns a link.

One step is ``send`` (the motor frame and the sensor request in one write)
then ``receive`` (``exchange`` does both); the caller may work in between.
Reading a reply: empty the input (stale bytes are dropped and counted), send
the request, feed what arrives to a ReplyDecoder until it yields a reply. If
the sync byte was wrong the decoder realigns on the bytes that keep coming; if
the line goes quiet for ``timeout`` after a bad or truncated reply, or replies
keep arriving misaligned for ``timeout``, the request is repeated, at most
``max_rerequests`` times. Silence after a request raises LinkTimeout at once;
a vanished port (EOF, EIO from a closed pty peer, unplugged adapter) raises
LinkClosed.

Lockstep (``lockstep=True``, against the emulator in lockstep): the run has no
deadline, so ``timeout`` is simulated time. The emulator answers each request
at once with its reply (33 bytes, a bad one repeated at once), or with a
lockstep notice that the reply is late by so many ms of simulated time (the
reply follows) or will not come; a notice at or beyond ``timeout`` is a
LinkTimeout, as the same lateness is in real time. The line itself is given
LOCKSTEP_WAIT_S, which no loaded host reaches: only a stopped board is that quiet.
A notice is honoured on a real-time link too (a real-time stack against a
lockstep emulator); a real board never sends one.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

import numpy as np
import serial

from amos.mboard.codec import SENSOR_REQUEST, encode_motors
from amos.mboard.errors import LinkClosed, LinkSyncError, LinkTimeout, PortOpenError
from amos.mboard.sensors import REPLY_LEN, SensorReading
from amos.mboard.stream import ReplyDecoder

log = logging.getLogger(__name__)

#: The board's line settings (reference §3).
BAUDRATE = 57600
#: Most stale bytes thrown away before one request (about 0.7 s of line time).
MAX_DISCARD = 4096
#: Lockstep: seconds of wall time a silent line is waited for (a lockstep board is never silent).
LOCKSTEP_WAIT_S = 10.0
#: Lockstep notice from the emulator: 33 ASCII bytes, ``#lockstep late   300.0 ms`` or
#: ``#lockstep no reply`` padded with spaces, then a newline (never 0x00, which ends every reply).
#: The emulator writes them with its own code (emulator.faults.lockstep_notice).
NOTICE_PREFIX = b"#lockstep "


@dataclass(frozen=True, slots=True)
class LinkCounters:
    """What the link has done since it was opened.

    frames_sent: motor frames written; requests: sensor requests written
    (re-requests included); replies: valid replies returned; resyncs: requests
    whose reply had a wrong sync byte or was cut short; timeouts: requests or
    writes that got no answer in time; bytes_dropped: stale or stray bytes
    thrown away.
    """

    frames_sent: int = 0
    requests: int = 0
    replies: int = 0
    resyncs: int = 0
    timeouts: int = 0
    bytes_dropped: int = 0


class MBoardLink:
    """One open serial connection to an MBoard (or anything that speaks like one).

    port: device path, pty path, or pyserial URL. timeout: seconds to wait for
    a reply (and for a write to complete). max_rerequests: extra requests after
    a reply with a wrong sync byte. on_bytes(direction, data) is called with
    "tx" / "rx" and every chunk written or read, stale bytes included.
    write_pause_s: sleep before and after each motor write (the original driver
    slept 10 ms; 0 here because the runtime paces the loop). lockstep: the
    board is the emulator in lockstep and ``timeout`` is simulated time (see
    the module docstring).
    """

    def __init__(
        self,
        port: str,
        timeout: float = 0.2,
        max_rerequests: int = 3,
        on_bytes: Callable[[str, bytes], None] | None = None,
        write_pause_s: float = 0.0,
        lockstep: bool = False,
    ) -> None:
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
        if max_rerequests < 0:
            raise ValueError(f"max_rerequests must be ≥ 0, got {max_rerequests}")
        if write_pause_s < 0:
            raise ValueError(f"write_pause_s must be ≥ 0, got {write_pause_s}")
        self.port = port
        self._timeout = timeout
        self._max_rerequests = max_rerequests
        self._on_bytes = on_bytes
        self._write_pause_s = write_pause_s
        self._lockstep = lockstep
        wait = LOCKSTEP_WAIT_S if lockstep else timeout
        self._decoder = ReplyDecoder()
        self._frames_sent = self._requests = self._replies = 0
        self._resyncs = self._timeouts = self._discarded = 0
        try:
            self._serial = serial.serial_for_url(
                port,
                baudrate=BAUDRATE,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=wait,
                write_timeout=wait,
                exclusive=True,
            )
        except (serial.SerialException, ValueError, OSError) as exc:
            raise PortOpenError(f"cannot open MBoard port {port!r}: {exc}") from exc
        self._closed = False
        log.info("opened MBoard link on %s at %d 8N1", port, BAUDRATE)

    # -- public API ---------------------------------------------------------

    @property
    def counters(self) -> LinkCounters:
        return LinkCounters(
            frames_sent=self._frames_sent,
            requests=self._requests,
            replies=self._replies,
            resyncs=self._resyncs,
            timeouts=self._timeouts,
            bytes_dropped=self._discarded + self._decoder.counters.bytes_dropped,
        )

    def write_motors(self, commands: np.ndarray) -> None:
        """Send one motor frame for 19 commands (motor order, float64 (19,))."""
        self._write_frame(encode_motors(commands))

    def _write_frame(self, frame: bytes) -> None:
        """Write one encoded motor frame, with the write pauses around it."""
        if self._write_pause_s:
            time.sleep(self._write_pause_s)
        self._write(frame)
        self._frames_sent += 1
        if self._write_pause_s:
            time.sleep(self._write_pause_s)

    def read_sensors(self) -> SensorReading:
        """Request and return one sensor reply, re-requesting on a wrong sync byte."""
        self._request()
        return self.receive()

    def exchange(self, commands: np.ndarray) -> SensorReading:
        """One control step: ``send`` the motor frame and the sensor request, then ``receive`` the reply."""
        self.send(commands)
        return self.receive()

    def send(self, commands: np.ndarray) -> None:
        """Write one step's motor frame and its sensor request; ``receive`` reads the reply.

        Without write pauses the frame and the request go out in one write:
        the same bytes on the line, one system call (and one wake-up of the
        board's reader) fewer. Between ``send`` and ``receive`` the caller may
        work while the board answers (a lockstep emulator computes its step).
        """
        frame = encode_motors(commands)
        if self._write_pause_s:
            self._write_frame(frame)
            frame = b""
        self._request(frame)

    def receive(self) -> SensorReading:
        """The reply to the request just written (``send``), re-requesting on a wrong sync byte."""
        for attempt in range(self._max_rerequests + 1):
            if attempt:
                self._request()
            reading = self._await_reply()
            if reading is not None:
                self._replies += 1
                return reading
            self._resyncs += 1
            log.warning("bad or truncated reply on %s, re-requesting", self.port)
        raise LinkSyncError(
            f"no reply with a valid sync byte from {self.port} after "
            f"{self._max_rerequests + 1} requests: check the baud rate (57600) and wiring"
        )

    def _request(self, frame: bytes = b"") -> None:
        """Empty the input and the decoder, then write ``frame`` (a motor frame, or nothing) and a request."""
        self._discard_input()
        self._decoder.reset()
        self._write(frame + SENSOR_REQUEST)
        if frame:
            self._frames_sent += 1
        self._requests += 1

    def close(self) -> None:
        """Close the port; later calls raise LinkClosed. Safe to call twice."""
        if not self._closed:
            self._closed = True
            self._serial.close()

    def __enter__(self) -> MBoardLink:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- internals ----------------------------------------------------------

    def _await_reply(self) -> SensorReading | None:
        """The reply to the request just sent; None if it was bad or cut short."""
        deadline = None if self._lockstep else time.monotonic() + self._timeout
        resyncs_before = self._decoder.counters.resyncs
        received = 0
        while True:
            needed = self._decoder.bytes_needed
            data = self._read(needed)
            if received == 0 and data.startswith(NOTICE_PREFIX):  # never a reply: it does not end in 0x00
                self._on_notice(data)
                continue  # late, but within the timeout: the reply follows
            received += len(data)
            readings = self._decoder.feed(data)
            if readings:
                if len(readings) > 1 or self._decoder.counters.resyncs > resyncs_before:
                    self._resyncs += 1
                return readings[-1]
            if len(data) < needed:  # the line was quiet for `timeout`
                if received == 0:
                    self._timeouts += 1
                    if self._lockstep:
                        raise LinkTimeout(f"no reply from the lockstep board on {self.port} within "
                                          f"{LOCKSTEP_WAIT_S} s: it answers at once, so it has stopped")
                    raise LinkTimeout(
                        f"no reply from the board on {self.port} within {self._timeout} s: "
                        "is it powered and connected?"
                    )
                return None
            if self._lockstep and received >= REPLY_LEN:  # the board's whole answer, and no reply in it
                return None
            if deadline is not None and time.monotonic() > deadline:
                return None

    def _on_notice(self, notice: bytes) -> None:
        """Act on a lockstep notice: LinkTimeout if the reply is not there within ``timeout`` (simulated)."""
        text = notice.decode("ascii", "replace").strip()
        words = text.split()
        try:
            late_s = float(words[2]) / 1000 if words[1] == "late" else float("inf")
        except (IndexError, ValueError):
            late_s = float("inf")  # not a lateness: nothing will come
        if late_s < self._timeout:
            log.debug("%s: within the %g s timeout", text, self._timeout)
            return
        self._timeouts += 1
        detail = "the board will not reply" if late_s == float("inf") else f"the reply is {late_s * 1000:g} ms late"
        raise LinkTimeout(f"no reply from the board on {self.port} within {self._timeout} s of simulated time "
                          f"(lockstep: {detail})")

    def _discard_input(self) -> None:
        # Loop: some backends (socket://) report only "something is waiting".
        # The cap keeps a babbling line from holding the loop forever.
        discarded = 0
        while discarded < MAX_DISCARD and (pending := self._in_waiting()):
            discarded += len(self._read(min(pending, MAX_DISCARD - discarded)))
        self._discarded += discarded

    def _check_open(self) -> None:
        if self._closed:
            raise LinkClosed(f"MBoard link on {self.port} is closed")

    def _in_waiting(self) -> int:
        self._check_open()
        try:
            return int(self._serial.in_waiting)
        except (serial.SerialException, OSError) as exc:
            raise LinkClosed(f"MBoard port {self.port} went away: {exc}") from exc

    def _read(self, n: int) -> bytes:
        self._check_open()
        try:
            data = self._serial.read(n)
        except (serial.SerialException, OSError) as exc:
            raise LinkClosed(f"MBoard port {self.port} went away while reading: {exc}") from exc
        if data and self._on_bytes is not None:
            self._on_bytes("rx", data)
        return data

    def _write(self, data: bytes) -> None:
        self._check_open()
        try:
            self._serial.write(data)
        except serial.SerialTimeoutException as exc:
            self._timeouts += 1
            raise LinkTimeout(
                f"write to {self.port} did not complete within {self._timeout} s: "
                "is the other end reading?"
            ) from exc
        except (serial.SerialException, OSError) as exc:
            raise LinkClosed(f"MBoard port {self.port} went away while writing: {exc}") from exc
        if self._on_bytes is not None:
            self._on_bytes("tx", data)
