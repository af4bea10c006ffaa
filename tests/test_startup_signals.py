"""Start-up obeys Ctrl-C: a blocking open ends at once on SIGINT or SIGTERM, with one line and 128 + N.

Real processes: `python -m amos run` blocked opening a gait table that is a
FIFO nobody writes, or a camera URL whose server accepts and never answers.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from amos.exit_codes import EXIT_SIGNAL_BASE

pytest.importorskip("emulator.serve")
from test_runtime_emulator import emulator  # noqa: E402,F401 - the emulator fixture

#: The issue's bound: the process is gone this long after the signal.
ENDS_S = 1.0


def _wait_blocked(proc: subprocess.Popen, wchan: str, timeout_s: float = 60.0) -> None:
    """Until the process sleeps in kernel function ``wchan`` (e.g. opening a FIFO)."""
    deadline = time.monotonic() + timeout_s
    while Path(f"/proc/{proc.pid}/wchan").read_text() != wchan:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"never blocked in {wchan}"
        time.sleep(0.05)


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_gait_table_that_never_opens_ends_on_a_signal(tmp_path: Path, sig: int) -> None:
    fifo = tmp_path / "gaits.toml"
    os.mkfifo(fifo)
    proc = subprocess.Popen([sys.executable, "-m", "amos", "run", "--port", "nowhere", "--gaits", str(fifo),
                             "--duration", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_blocked(proc, "wait_for_partner")  # in open(): a FIFO's reader waits for a writer
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=ENDS_S)
    assert proc.returncode == EXIT_SIGNAL_BASE + sig
    assert _one_line(err) == f"amos: {signal.Signals(sig).name} during start-up: stopped before the loop started"


def test_without_a_signal_the_fifo_is_read_like_a_file(tmp_path: Path) -> None:
    """Positive control: the FIFO is a gait table source like any other, so the block above was the open."""
    fifo = tmp_path / "gaits.toml"
    os.mkfifo(fifo)
    proc = subprocess.Popen([sys.executable, "-m", "amos", "run", "--port", "nowhere", "--gaits", str(fifo),
                             "--duration", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_blocked(proc, "wait_for_partner")
    fifo.write_text("x = " + "[" * 40 + "1" + "]" * 40 + "\n")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert _one_line(err).startswith(f"amos: error: gait table {fifo}: nests 40 levels deep")


class SilentServer:
    """A TCP server that accepts connections and never answers (an IP camera hung after accept)."""

    def __init__(self) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.accepted = threading.Event()
        self.conns: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.sock.getsockname()[1]}/stream.mjpg"

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            self.accepted.set()

    def close(self) -> None:
        self.sock.close()
        for conn in self.conns:
            conn.close()


@pytest.fixture
def silent_camera():
    server = SilentServer()
    yield server
    server.close()


def test_a_camera_that_never_answers_ends_on_sigint(emulator, silent_camera: SilentServer) -> None:
    emu = emulator("--no-wire-time")
    proc = subprocess.Popen([sys.executable, "-m", "amos", "run", "--clock", "lockstep", "--port", str(emu.link),
                             "--camera", silent_camera.url, "--duration", "5"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert silent_camera.accepted.wait(60), proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=ENDS_S)
    assert proc.returncode == EXIT_SIGNAL_BASE + signal.SIGINT
    assert _one_line(err) == "amos: SIGINT during start-up: stopped before the loop started"


def test_a_camera_that_never_answers_is_an_error_after_its_timeout(emulator, silent_camera: SilentServer) -> None:
    """Without a signal the open gives up on its own (the read timeout), naming the camera."""
    emu = emulator("--no-wire-time")
    done = subprocess.run([sys.executable, "-m", "amos", "run", "--clock", "lockstep", "--port", str(emu.link),
                           "--camera", silent_camera.url, "--duration", "5"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 1
    assert _one_line(done.stderr).startswith(f"amos: error: cannot open camera stream {silent_camera.url}")


@pytest.mark.parametrize("address, warned", [("0.0.0.0:0", True), ("127.0.0.1:0", False), ("0", False)])
def test_live_off_loopback_prints_one_warning_naming_what_is_exposed(address: str, warned: bool) -> None:
    done = subprocess.run([sys.executable, "-m", "amos", "run", "--port", "nowhere", "--live", address,
                           "--duration", "1"], capture_output=True, text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    warnings = [line for line in lines if line.startswith("amos: warning: ")]
    assert len(warnings) == (1 if warned else 0), lines
    if warned:
        assert "the camera" in warnings[0] and "motor commands" in warnings[0] and address in warnings[0]
    assert lines[-1].startswith("amos: error: ")  # then the port, which is not there

