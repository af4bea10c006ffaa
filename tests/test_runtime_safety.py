"""However `amos run` ends — a signal, a full disk — the legs get the standing posture and the capture stays readable.

Every run here is `python -m amos run` as a real subprocess against the real
MBoard emulator on a pty; the last motor frame is read both from the
capture's tx bytes and from the emulator's ground truth.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from amos.capture import read_capture
from amos.mboard import encode_motors
from amos.runtime import RunConfig, RunError, standing_posture
from amos.runtime.config import EXIT_CAPTURE_FAILED, EXIT_SIGNAL_BASE

from emulator.wiring import bytes_to_degrees
from test_runtime_emulator import emulator  # noqa: F401 - the emulator fixture

STANDING = encode_motors(standing_posture())
#: The standing posture as the emulator decodes the frame (0x01, 32 port bytes, end byte).
STANDING_DEG = bytes_to_degrees(STANDING[1:33])
AMOS_RUN = [sys.executable, "-m", "amos", "run", "--clock", "lockstep", "--link-timeout", "1"]


def _truth(path: Path) -> list[dict]:
    lines = path.read_text().splitlines() if path.exists() else []
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            break  # the line being written
    return out


def _wait_for_steps(path: Path, steps: int, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(_truth(path)) < steps:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run did not get going"
        time.sleep(0.05)


def _last_frame_in_truth(path: Path, frames_sent: int) -> dict:
    """The emulator's record after the run's last motor frame (it may still be reading it)."""
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        truth = _truth(path)
        if truth and truth[-1]["frames"] >= frames_sent:
            return truth[-1]
        time.sleep(0.05)
    raise AssertionError(f"the emulator saw {truth[-1]['frames'] if truth else 0} of {frames_sent} frames")


def _assert_stood(capture: Path, truth: Path, summary: dict) -> None:
    cap = read_capture(capture)
    assert cap.complete and not cap.problems
    assert cap.topic("/run/summary")[0].message["exit_code"] == summary["exit_code"]
    last_tx = bytes.fromhex(cap.topic("/mboard/tx")[-1].message["hex"])
    assert last_tx == STANDING
    record = _last_frame_in_truth(truth, summary["link"]["frames_sent"])
    assert record["frames"] == summary["link"]["frames_sent"]
    assert np.allclose(record["command_deg"], STANDING_DEG, atol=1e-5)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT])
def test_stop_signal_stands_the_robot_and_closes_the_capture(emulator, tmp_path, sig):
    truth, capture = tmp_path / "truth.jsonl", tmp_path / "run.mcap"
    emu = emulator("--truth", str(truth))
    proc = subprocess.Popen(
        [*AMOS_RUN, "--port", str(emu.link), "--duration", "600", "--record", str(capture), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    _wait_for_steps(truth, 30, proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_SIGNAL_BASE + sig, err
    assert "Traceback" not in err
    summary = json.loads(out)
    name = signal.Signals(sig).name
    assert summary["stop_reason"] == f"stopped by {name}" and summary["signal"] == name
    assert 30 <= summary["steps"] < 600 / 0.0372
    _assert_stood(capture, truth, summary)


def test_a_second_signal_does_not_cut_the_shutdown_short(emulator, tmp_path):
    """TERM, HUP, QUIT and INT at once: the first handled is the reason, the legs still stand.

    (The kernel hands pending signals over lowest number first, so which one
    is "first" is its choice; the others arrive during the shutdown.)
    """
    truth, capture = tmp_path / "truth.jsonl", tmp_path / "run.mcap"
    emu = emulator("--truth", str(truth))
    proc = subprocess.Popen(
        [*AMOS_RUN, "--port", str(emu.link), "--duration", "600", "--record", str(capture), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    _wait_for_steps(truth, 30, proc)
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGINT):
        proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    summary = json.loads(out)
    assert summary["signal"] in ("SIGTERM", "SIGHUP", "SIGQUIT", "SIGINT")
    assert proc.returncode == EXIT_SIGNAL_BASE + signal.Signals[summary["signal"]], err
    assert err.count("during shutdown") == 3 and "Traceback" not in err
    _assert_stood(capture, truth, summary)


def test_full_disk_is_one_line_and_the_legs_stand(emulator, tmp_path):
    """/dev/full answers every write with ENOSPC: exit 4, one line, standing posture."""
    truth = tmp_path / "truth.jsonl"
    emu = emulator("--truth", str(truth))
    result = subprocess.run(
        [*AMOS_RUN, "--port", str(emu.link), "--duration", "600", "--record", "/dev/full", "--json"],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == EXIT_CAPTURE_FAILED, result.stderr
    assert "Traceback" not in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("amos: capture failed") and "No space left on device" in last
    summary = json.loads(result.stdout)
    assert summary["exit_code"] == EXIT_CAPTURE_FAILED and 0 < summary["steps"] < 600 / 0.0372
    record = _last_frame_in_truth(truth, summary["link"]["frames_sent"])
    assert np.allclose(record["command_deg"], STANDING_DEG, atol=1e-5)


def _can_mount_tmpfs(tmp_path: Path) -> bool:
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    probe = tmp_path / "probe"
    probe.mkdir()
    ok = subprocess.run(["unshare", "-m", "mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(probe)],
                        capture_output=True).returncode == 0
    probe.rmdir()
    return ok


def test_disk_filling_up_mid_run_keeps_what_was_written_readable(emulator, tmp_path):
    """A 128 KiB tmpfs (own mount namespace) fills up during the run: the chunks before stay readable."""
    if not _can_mount_tmpfs(tmp_path):
        pytest.skip("needs root and unshare to mount a small tmpfs")
    truth, small, kept = tmp_path / "truth.jsonl", tmp_path / "small", tmp_path / "kept.mcap"
    small.mkdir()
    emu = emulator("--truth", str(truth))
    run = " ".join([*AMOS_RUN, "--port", str(emu.link), "--duration", "600", "--record", str(small / "run.mcap"),
                    "--json"])
    script = f"mount -t tmpfs -o size=128k tmpfs {small} && {{ {run}; rc=$?; cp {small}/run.mcap {kept}; exit $rc; }}"
    result = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == EXIT_CAPTURE_FAILED, result.stderr
    assert "Traceback" not in result.stderr
    summary = json.loads(result.stdout)
    assert summary["stop_reason"].startswith("capture failed") and summary["capture_error"]
    cap = read_capture(kept)
    assert not cap.complete and cap.topics["/control/commands"] >= 27  # at least the first second
    steps = [m.message["step"] for m in cap.topic("/control/commands")]
    assert steps == list(range(len(steps))) and len(steps) <= summary["steps"]
    record = _last_frame_in_truth(truth, summary["link"]["frames_sent"])
    assert np.allclose(record["command_deg"], STANDING_DEG, atol=1e-5)


@pytest.mark.parametrize(
    ("change", "flag"),
    [
        ({"link_timeout_s": 1e12}, "--link-timeout"),
        ({"link_timeout_s": float("nan")}, "--link-timeout"),
        ({"classifier_timeout_s": -1.0}, "--classifier-timeout"),
        ({"duration_s": 1e300}, "--duration"),
        ({"duration_s": float("inf")}, "--duration"),
        ({"confidence_threshold": 1.5}, "--confidence"),
        ({"hysteresis_frames": 0}, "--hysteresis"),
        ({"max_link_failures": 10**9}, "--max-link-failures"),
        ({"frame_every": 10**9}, "--frame-every"),
        ({"classifier_latency_steps": -1}, "--classifier-latency-steps"),
        ({"classifier_latency_steps": 10**9}, "--classifier-latency-steps"),
        ({"port": ""}, "--port"),
    ],
)
def test_absurd_run_settings_are_refused_with_the_flag_named(change, flag):
    with pytest.raises(RunError, match=flag):
        RunConfig(**({"port": "loop://"} | change))
    RunConfig(port="loop://", link_timeout_s=10.0, duration_s=86400.0, frame_every=1000,
              classifier_latency_steps=0)  # the limits' good side


def test_cli_refuses_a_link_timeout_that_would_overflow(tmp_path):
    result = subprocess.run([*AMOS_RUN, "--port", str(tmp_path / "tty"), "--link-timeout", "1e12"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and "--link-timeout" in result.stderr
