"""A capture whose file system fills up: a clear CaptureWriteError (stop reason disk-full), no
writer-thread traceback, and what was written before stays readable.

The full disk is real: a child process with a file-size limit (RLIMIT_FSIZE; the kernel then
fails writes past it with EFBIG, as it fails them with ENOSPC on a full disk), and /dev/full.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from amos.capture import CaptureWriteError, Recorder, StopReason, read_capture

LIMIT = 60_000
CHILD = """
import json, resource, signal, sys
from amos.capture import TOPICS, CaptureError, Recorder
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
rec = Recorder(sys.argv[1], {{"scenario": "full"}}, chunk_interval_s=0.2)
rec.register_all(TOPICS)
written, error = 0, None
try:
    for step in range(200_000):
        rec.write("/control/commands", {{"step": step, "c": 0.19, "noise": str(step * 7919)[::-1] * 20}},
                  step * 37_200_000)
        written = step + 1
        if step % 50 == 0 and rec.failure is not None:
            break
    rec.close()
except CaptureError as exc:
    error = exc
print(json.dumps({{"written": written, "failure": str(rec.failure), "raised": type(error).__name__,
                  "message": str(error), "stop": getattr(error, "stop", None)}}))
"""


def test_a_full_disk_is_a_clear_error_and_the_capture_stays_readable(tmp_path):
    path = tmp_path / "full.mcap"
    proc = subprocess.run([sys.executable, "-c", CHILD.format(limit=LIMIT), str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    out = json.loads(proc.stdout)
    assert out["raised"] == "CaptureWriteError" and out["stop"] == StopReason.DISK_FULL.value
    assert "no space left for the capture" in out["message"] and out["failure"] == out["message"]
    assert proc.stderr.count("\n") == 1  # the recorder's one log line
    assert path.stat().st_size <= LIMIT
    cap = read_capture(path)
    steps = [m.message["step"] for m in cap.topic("/control/commands")]
    assert not cap.complete and len(steps) > 100 and steps == list(range(len(steps)))
    assert len(steps) < out["written"]


def test_dev_full_fails_at_the_first_flush():
    rec = Recorder("/dev/full", {}, chunk_interval_s=0.05)
    rec.register("/x", "X", {"type": "object"})
    deadline, t = time.monotonic() + 30, 0
    while rec.failure is None and time.monotonic() < deadline:
        rec.write("/x", {"t": t}, t * 1_000_000)
        t += 1
        if t % 100 == 0:
            time.sleep(0.01)
    assert rec.failure is not None and rec.failure.disk_full and rec.failure.stop is StopReason.DISK_FULL
    with pytest.raises(CaptureWriteError, match="no space left"):
        rec.write("/x", {"t": t}, t * 1_000_000)
    with pytest.raises(CaptureWriteError, match="no space left"):
        rec.close()
