"""The serial link against a scripted board on a real pty (and pyserial URLs)."""

from __future__ import annotations

import os
import select
import socket
import threading
import time

import numpy as np
import pytest

from amos.mboard import (
    LinkClosed,
    LinkSyncError,
    LinkTimeout,
    MBoardLink,
    PortOpenError,
    decode_reply,
    encode_motors,
)

pytestmark = pytest.mark.timeout(30)

REPLY = bytes(range(1, 33)) + b"\x00"
REPLY2 = bytes(range(101, 133)) + b"\x00"
BAD_SYNC = bytes(range(1, 34))
CLOSE = object()  # script action: close the board's end


class Board:
    """Board side of a connection: answers each sensor request (0x02 0x00) with
    the next scripted action — bytes to send, None for silence, or CLOSE — and
    keeps the motor frames it receives; `on_motor` bytes are sent after each.
    `delay_s`: how long each answer is held back (a board on a loaded host)."""

    def __init__(self, read, write, close, fileno, script, on_motor=b"", delay_s=0.0):
        self._read, self._write, self._close, self._fd = read, write, close, fileno
        self.script = list(script)
        self.on_motor = on_motor
        self.delay_s = delay_s
        self.motor_frames: list[bytes] = []
        self.requests = 0
        self.motor_reply_sent = threading.Event()
        self._stop = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        buf = bytearray()
        while not self._stop.is_set():
            if not select.select([self._fd], [], [], 0.02)[0]:
                continue
            try:
                data = self._read(1024)
            except OSError:
                return
            if not data:
                return
            buf += data
            while buf:
                if buf[0] == 0x01:
                    if len(buf) < 34:
                        break
                    self.motor_frames.append(bytes(buf[:34]))
                    del buf[:34]
                    if self.on_motor:
                        self._write(self.on_motor)
                    self.motor_reply_sent.set()
                elif buf[0] == 0x02:
                    if len(buf) < 2:
                        break
                    del buf[:2]
                    self.requests += 1
                    action = self.script.pop(0) if self.script else None
                    if action is CLOSE:
                        self.close()
                        return
                    if action:
                        time.sleep(self.delay_s)
                        self._write(action)
                else:
                    del buf[:1]

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()

    def stop(self) -> None:
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(2)
        self.close()


@pytest.fixture
def pty_board():
    """Factory: a Board on the master side of a fresh pty; yields (board, slave path)."""
    made = []

    def make(script, on_motor=b"", delay_s=0.0):
        master, slave = os.openpty()
        board = Board(
            lambda n: os.read(master, n), lambda b: os.write(master, b),
            lambda: os.close(master), master, script, on_motor, delay_s,
        )
        made.append((board, slave))
        return board, os.ttyname(slave)

    yield make
    for board, slave in made:
        board.stop()
        os.close(slave)


def test_exchange_sends_the_frame_and_returns_the_reply(pty_board):
    board, path = pty_board([REPLY, REPLY2])
    seen = []
    cmds = np.linspace(-1, 1, 19)
    with MBoardLink(path, on_bytes=lambda d, b: seen.append((d, b))) as link:
        first = link.exchange(cmds)
        second = link.exchange(np.zeros(19))
        c = link.counters
    assert first.raw.tobytes() == REPLY[:32] and second.raw.tobytes() == REPLY2[:32]
    assert np.array_equal(first.foot, decode_reply(REPLY).foot)
    assert board.motor_frames == [encode_motors(cmds), encode_motors(np.zeros(19))]
    assert (c.frames_sent, c.requests, c.replies, c.resyncs, c.timeouts, c.bytes_dropped) == (
        2, 2, 2, 0, 0, 0)
    tx = [b for d, b in seen if d == "tx"]  # one write per step: the frame and the request together
    rx = b"".join(b for d, b in seen if d == "rx")
    assert tx == [encode_motors(cmds) + b"\x02\x00", encode_motors(np.zeros(19)) + b"\x02\x00"]
    assert rx == REPLY + REPLY2


def test_many_steps_in_a_row(pty_board):
    board, path = pty_board([REPLY] * 50)
    with MBoardLink(path) as link:
        for k in range(50):
            assert link.exchange(np.full(19, k / 50)).raw[0] == 1
        assert link.counters.replies == 50 and link.counters.resyncs == 0
    assert len(board.motor_frames) == 50


def test_garbage_before_the_reply_is_dropped_without_a_rerequest(pty_board):
    junk = b"\x55\x66\x77\x88\x99\xaa\xbb"
    board, path = pty_board([junk + REPLY])
    with MBoardLink(path, timeout=0.5) as link:
        reading = link.read_sensors()
        c = link.counters
    assert reading.raw.tobytes() == REPLY[:32]
    assert (c.requests, c.replies, c.resyncs, c.bytes_dropped) == (1, 1, 1, len(junk))


def test_stale_bytes_before_the_request_are_thrown_away(pty_board):
    stale = b"\x33" * 40
    board, path = pty_board([REPLY], on_motor=stale)
    rx = []
    with MBoardLink(path, on_bytes=lambda d, b: rx.append(b) if d == "rx" else None) as link:
        link.write_motors(np.zeros(19))
        assert board.motor_reply_sent.wait(2)
        time.sleep(0.05)  # let the pty deliver the stale bytes before the request
        reading = link.read_sensors()
        c = link.counters
    assert reading.raw.tobytes() == REPLY[:32]
    assert c.bytes_dropped == len(stale) and c.replies == 1
    assert b"".join(rx) == stale + REPLY  # the recorder sees the dropped bytes too


def test_bad_sync_is_rerequested(pty_board):
    board, path = pty_board([BAD_SYNC, REPLY])
    with MBoardLink(path, timeout=0.1) as link:
        reading = link.read_sensors()
        c = link.counters
    assert reading.raw.tobytes() == REPLY[:32]
    assert (c.requests, c.replies, c.resyncs, c.timeouts) == (2, 1, 1, 0)
    assert board.requests == 2


def test_truncated_reply_is_rerequested(pty_board):
    board, path = pty_board([REPLY[:20], REPLY2])
    with MBoardLink(path, timeout=0.1) as link:
        assert link.read_sensors().raw.tobytes() == REPLY2[:32]
        assert link.counters.requests == 2 and link.counters.bytes_dropped == 20


def test_rerequests_are_bounded(pty_board):
    board, path = pty_board([BAD_SYNC] * 10)
    with MBoardLink(path, timeout=0.05, max_rerequests=2) as link:
        with pytest.raises(LinkSyncError, match="3 requests"):
            link.read_sensors()
        assert link.counters.requests == 3 and link.counters.resyncs == 3
    assert board.requests == 3


def test_silence_raises_link_timeout(pty_board):
    board, path = pty_board([None])
    with MBoardLink(path, timeout=0.05) as link:
        with pytest.raises(LinkTimeout, match="no reply"):
            link.read_sensors()
        assert link.counters.timeouts == 1 and link.counters.requests == 1


# -- lockstep: the emulator's notices, judged in simulated time ------------------------------------------

#: The lockstep notices as bytes (pinned here for both sides: emulator.faults writes them, the link reads them).
LATE_300 = b"#lockstep late   300.0 ms       \n"
LATE_50 = b"#lockstep late    50.0 ms       \n"
NO_REPLY = b"#lockstep no reply              \n"


def test_the_emulator_writes_the_notices_the_link_reads():
    from emulator.faults import lockstep_notice

    assert (lockstep_notice(0.3), lockstep_notice(0.05), lockstep_notice(None)) == (LATE_300, LATE_50, NO_REPLY)


@pytest.mark.parametrize("notice, detail", [(NO_REPLY, "will not reply"), (LATE_300, "300 ms late")],
                         ids=["no-reply", "late"])
def test_lockstep_notice_beyond_the_timeout_is_a_timeout_at_once(pty_board, notice, detail):
    board, path = pty_board([notice + REPLY if notice == LATE_300 else notice, REPLY2])
    with MBoardLink(path, timeout=0.2, lockstep=True) as link:
        started = time.monotonic()
        with pytest.raises(LinkTimeout, match=f"within 0.2 s of simulated time.*{detail}"):
            link.read_sensors()
        assert time.monotonic() - started < 5  # not the wall-clock wait for a silent line
        assert link.read_sensors().raw.tobytes() == REPLY2[:32]  # a late reply's bytes were stale: dropped
        c = link.counters
    assert (c.timeouts, c.replies) == (1, 1)


def test_lockstep_notice_within_the_timeout_is_a_reply(pty_board):
    board, path = pty_board([LATE_50 + REPLY])
    with MBoardLink(path, timeout=0.2, lockstep=True) as link:
        assert link.read_sensors().raw.tobytes() == REPLY[:32]
        assert link.counters.timeouts == 0
    board, path = pty_board([LATE_50 + REPLY])
    with MBoardLink(path, timeout=0.04, lockstep=True) as link:  # the same lateness against a shorter timeout
        with pytest.raises(LinkTimeout, match="50 ms late"):
            link.read_sensors()
    board, path = pty_board([NO_REPLY])
    with MBoardLink(path, timeout=0.2) as link:  # a real-time link honours a notice too
        with pytest.raises(LinkTimeout, match="will not reply"):
            link.read_sensors()


def test_lockstep_waits_out_host_load_but_not_a_stopped_board(pty_board, monkeypatch):
    """A reply later than the real-time timeout (host load) is taken; a silent lockstep board is a timeout."""
    import amos.mboard.link as link_module

    board, path = pty_board([REPLY], delay_s=0.3)
    with MBoardLink(path, timeout=0.05, lockstep=True) as link:
        assert link.read_sensors().raw.tobytes() == REPLY[:32]
    monkeypatch.setattr(link_module, "LOCKSTEP_WAIT_S", 0.1)
    board, path = pty_board([None])
    with MBoardLink(path, timeout=0.05, lockstep=True) as link:
        with pytest.raises(LinkTimeout, match="lockstep board .* it has stopped"):
            link.read_sensors()


def test_lockstep_bad_reply_is_rerequested_without_waiting_for_quiet(pty_board):
    board, path = pty_board([BAD_SYNC, REPLY])
    with MBoardLink(path, timeout=0.2, lockstep=True) as link:
        started = time.monotonic()
        assert link.read_sensors().raw.tobytes() == REPLY[:32]
        assert time.monotonic() - started < 5 and link.counters.resyncs == 1


def test_closed_peer_raises_link_closed_not_a_hang(pty_board):
    board, path = pty_board([REPLY, CLOSE])
    with MBoardLink(path, timeout=5.0) as link:
        assert link.exchange(np.zeros(19)).raw[0] == 1
        with pytest.raises(LinkClosed, match="went away"):
            link.exchange(np.zeros(19))
        with pytest.raises(LinkClosed):
            link.exchange(np.zeros(19))


def test_closed_link_refuses_use():
    with MBoardLink("loop://") as link:
        pass
    link.close()  # twice is fine
    with pytest.raises(LinkClosed, match="closed"):
        link.write_motors(np.zeros(19))


def test_loop_url_echo_is_not_a_reply():
    with MBoardLink("loop://", timeout=0.05, max_rerequests=1) as link:
        with pytest.raises(LinkSyncError):
            link.read_sensors()
        assert link.counters.requests == 2


def test_socket_url_talks_to_a_board():
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    boards = []

    def accept():
        conn, _ = server.accept()
        boards.append(Board(conn.recv, conn.sendall, conn.close, conn.fileno(), [REPLY, CLOSE]))

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    try:
        with MBoardLink(f"socket://127.0.0.1:{port}", timeout=2.0) as link:
            assert link.exchange(np.zeros(19)).raw.tobytes() == REPLY[:32]
            with pytest.raises(LinkClosed):
                link.exchange(np.zeros(19))
        t.join(2)
        assert boards[0].motor_frames[0] == encode_motors(np.zeros(19))
    finally:
        for b in boards:
            b.stop()
        server.close()


@pytest.mark.parametrize("port", ["/dev/does-not-exist-amos", "nosuchscheme://x", "socket://127.0.0.1:1"])
def test_unopenable_port_raises_port_open_error(port):
    with pytest.raises(PortOpenError, match="cannot open"):
        MBoardLink(port)


@pytest.mark.parametrize("kwargs", [{"timeout": 0}, {"max_rerequests": -1}, {"write_pause_s": -1}])
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        MBoardLink("loop://", **kwargs)


def test_peer_that_never_reads_gives_a_write_timeout_not_a_hang():
    master, slave = os.openpty()
    try:
        with MBoardLink(os.ttyname(slave), timeout=0.05) as link:
            with pytest.raises(LinkTimeout, match="did not complete"):
                for _ in range(100_000):  # the pty buffer holds a few hundred frames
                    link.write_motors(np.zeros(19))
            assert link.counters.timeouts == 1 and link.counters.frames_sent > 0
    finally:
        os.close(master)
        os.close(slave)
