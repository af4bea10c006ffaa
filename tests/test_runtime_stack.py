"""The online stack end to end against a real pty peer: normal runs, safety paths, capture."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import tty
from pathlib import Path

import numpy as np
import pytest

from amos.capture import read_capture
from amos.control import Walk
from amos.mboard import PortOpenError, encode_motors
from amos.runtime import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SAFETY_STOP,
    RunConfig,
    RunError,
    run_stack,
    standing_posture,
)

ROOT = Path(__file__).resolve().parents[1]
REPLY = bytes([100] * 32 + [0])
#: The emulator's lockstep notice for a reply that will not come (pinned in test_mboard_link).
NO_REPLY = b"#lockstep no reply              \n"


class PtyBoard:
    """A board on a real pty: answers sensor requests, logs motor frames, can misbehave.

    mode "ok": always answer; "silent": stop answering after ``answers`` replies;
    "corrupt": after ``answers`` replies, answer with a wrong sync byte;
    "hangup": close the master after ``answers`` replies; "drop": leave the requests
    numbered in ``drop`` (0-based) unanswered. It stands in for the emulator in
    lockstep: a request it leaves unanswered gets the lockstep notice "no reply"
    (amos.mboard.link), as the emulator's does, and the link times out at once.
    """

    def __init__(self, mode: str = "ok", answers: int = 10**9) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self.mode, self.answers = mode, answers
        self.frames: list[bytes] = []
        self.replies = 0
        self.requests = 0
        self.drop: set[int] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            buf += data
            while True:
                if buf[:1] == b"\x01" and len(buf) >= 34:
                    self.frames.append(buf[:34])
                    buf = buf[34:]
                elif buf[:2] == b"\x02\x00":
                    buf = buf[2:]
                    self._answer()
                elif len(buf) >= 2 and buf[:1] not in (b"\x01", b"\x02"):
                    buf = buf[1:]
                else:
                    break

    def _answer(self) -> None:
        self.requests += 1
        if self.requests - 1 in self.drop:
            os.write(self.master, NO_REPLY)
            return
        if self.replies < self.answers:
            self.replies += 1
            os.write(self.master, REPLY)
        elif self.mode == "silent":
            os.write(self.master, NO_REPLY)
        elif self.mode == "corrupt":
            os.write(self.master, REPLY[:-1] + b"\x07")
        elif self.mode == "hangup":
            self._stop.set()
            os.close(self.master)

    def settle(self, frames: int, timeout_s: float = 10.0) -> None:
        """Wait until this board thread has read ``frames`` motor frames (or the timeout)."""
        deadline = time.monotonic() + timeout_s
        while len(self.frames) < frames and time.monotonic() < deadline:
            time.sleep(0.01)

    def close(self) -> None:
        self._stop.set()
        for fd in (self._slave, self.master):
            try:
                os.close(fd)
            except OSError:
                pass


@pytest.fixture
def board():
    boards = []

    def make(mode="ok", answers=10**9):
        boards.append(PtyBoard(mode, answers))
        return boards[-1]

    yield make
    for b in boards:
        b.close()


def test_lockstep_run_without_camera_walks_with_the_default_gait(board, tmp_path):
    b = board()
    capture = tmp_path / "run.mcap"
    summary = run_stack(RunConfig(port=b.path, clock="lockstep", duration_s=1.0, record=capture, scenario="plain"))
    assert summary.exit_code == EXIT_OK and summary.steps == 27 and summary.c == 0.19
    assert summary.gait == "tripod" and summary.link["replies"] == 27 and summary.link_failures == 0
    b.settle(28)  # the last frame may still be in the pty when run_stack returns
    assert len(b.frames) == 28  # 27 steps + the standing posture at the end
    assert b.frames[-1] == encode_motors(standing_posture())
    cap = read_capture(capture)
    assert cap.complete and cap.metadata["amos"]["scenario"] == "plain"
    assert cap.metadata["amos"]["clock"] == "lockstep"
    counts = cap.topics
    assert counts["/control/commands"] == counts["/mboard/sensors"] == counts["/mboard/rx"] == 27
    assert counts["/mboard/tx"] == 28 and counts["/run/summary"] == 1
    times = [m.log_time_ns for m in cap.topic("/control/commands")]
    t0 = times[0]  # the run's wall-clock start: lockstep log times are anchored in the present
    assert abs(t0 - time.time_ns()) < 600e9
    assert times == [t0 + k * 37_200_000 for k in range(27)]
    tx = cap.topic("/mboard/tx")[3].message
    assert bytes.fromhex(tx["hex"]) == b.frames[3] + b"\x02\x00"
    summary_msg = cap.topic("/run/summary")[0].message
    assert summary_msg["exit_code"] == 0 and summary_msg["steps"] == 27
    # Every message uses only the fields its topic's JSON schema names.
    for m in cap:
        schema = cap.schemas[m.topic][1]
        if schema.get("additionalProperties") is not True:
            assert set(m.message) <= set(schema["properties"]), m.topic
    assert cap.schemas["/control/commands"][0] == "amos.MotorCommands"


def test_standing_posture_keeps_feet_down_and_joints_in_range():
    from amos.control import commands_to_degrees

    posture = standing_posture()
    degrees = commands_to_degrees(posture)
    assert posture.shape == (19,) and np.all(np.abs(posture) <= 1)
    assert np.allclose(degrees[6:12], 45.0)  # CTr at the bottom of its walking range
    assert degrees[18] == 0.0


def test_link_timeout_stops_the_legs_with_a_reason(board):
    b = board("silent", answers=5)
    summary = run_stack(RunConfig(port=b.path, clock="lockstep", duration_s=10.0, link_timeout_s=0.05))
    assert summary.exit_code == EXIT_SAFETY_STOP
    assert "3 consecutive link failures" in summary.stop_reason and "LinkTimeout" in summary.stop_reason
    assert summary.steps == 5 + 3
    time.sleep(0.1)
    # One standing posture after the last step, then nothing.
    assert len(b.frames) == summary.steps + 1
    assert b.frames[-1] == encode_motors(standing_posture())


def test_corrupt_replies_stop_the_legs(board):
    b = board("corrupt", answers=2)
    summary = run_stack(RunConfig(port=b.path, clock="lockstep", duration_s=10.0, link_timeout_s=0.05))
    assert summary.exit_code == EXIT_SAFETY_STOP and "LinkSyncError" in summary.stop_reason
    assert summary.steps == 2 + 3 and summary.link["resyncs"] > 0


def test_peer_hangup_stops_at_once(board):
    b = board("hangup", answers=4)
    summary = run_stack(RunConfig(port=b.path, clock="lockstep", duration_s=10.0, link_timeout_s=0.05))
    assert summary.exit_code == EXIT_SAFETY_STOP
    assert summary.steps == 5 and "link closed" in summary.stop_reason
    assert any("could not send the standing posture" in w for w in summary.warnings)


def test_failures_below_the_limit_are_survived(board):
    """Two timeouts in a row, limit three: the run goes on (the safety stop's negative case)."""
    b = board("drop")
    b.drop = {3, 4}
    summary = run_stack(RunConfig(port=b.path, clock="lockstep", duration_s=1.0, link_timeout_s=0.05))
    assert summary.exit_code == EXIT_OK and summary.steps == 27
    assert summary.link_failures == 2 and summary.link["timeouts"] == 2


def test_dead_port_is_a_clear_error(tmp_path):
    with pytest.raises(PortOpenError, match="cannot open MBoard port"):
        run_stack(RunConfig(port=str(tmp_path / "ttyNONE"), clock="lockstep", duration_s=1.0))
    result = subprocess.run(
        [sys.executable, "-m", "amos", "run", "--port", str(tmp_path / "ttyNONE"), "--duration", "1"],
        capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 1
    assert result.stderr.count("\n") == 1 and "cannot open MBoard port" in result.stderr


def test_bad_configuration_is_refused():
    with pytest.raises(RunError, match="--model needs --camera"):
        RunConfig(port="loop://", model=Path("m.model"))
    with pytest.raises(RunError, match="clock"):
        RunConfig(port="loop://", clock="fast")
    with pytest.raises(RunError, match="frame-every"):
        RunConfig(port="loop://", frame_every=0)


def test_sigint_stops_cleanly_and_closes_the_capture(board, tmp_path):
    b = board()
    capture = tmp_path / "int.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "amos", "run", "--port", b.path, "--record", str(capture), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 30
    while len(b.frames) < 20 and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == EXIT_INTERRUPTED, err
    summary = json.loads(out)
    assert summary["stop_reason"] == "interrupted" and summary["steps"] >= 20
    cap = read_capture(capture)
    assert cap.complete and cap.topic("/run/summary")[0].message["exit_code"] == 130
    assert b.frames[-1] == encode_motors(standing_posture())


def test_cli_json_summary_and_walk(board):
    b = board()
    result = subprocess.run(
        [sys.executable, "-m", "amos", "run", "--port", b.path, "--clock", "lockstep",
         "--duration", "0.5", "--walk", "stop", "--json"],
        capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["steps"] == 13 and summary["clock"] == "lockstep" and summary["gait"] == "tripod"


def test_realtime_run_reports_its_timing(board):
    b = board()
    summary = run_stack(RunConfig(port=b.path, clock="realtime", duration_s=0.4, walk=Walk.FORWARD))
    assert summary.exit_code == EXIT_OK and summary.steps == 11
    assert summary.timing is not None and summary.timing["steps"] == 11
