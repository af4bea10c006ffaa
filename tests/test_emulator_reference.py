"""The emulator's results stay the same bit for bit: a recorded run replayed against today's code.

`fixtures/emulator/reference-stream.npz` holds a run recorded from the code
before the lockstep speed work: the motor frames (the production controller
walking a tripod, then a tetrapod gait, over every terrain group, with a stuck
servo and some garbage on the line), the 33-byte sensor reply to each, the
truth lines the emulator wrote, and a digest of the body's full-precision
state after each step of the same frames driven in-process. The test replays
the frames through a real emulator process on a pty (lockstep, with and
without wire time) and through `Robot` in-process, and compares.

Re-record (only when a change is meant to change the physics):
``PYTHONPATH=. .venv/bin/python tests/test_emulator_reference.py --record``
"""

from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import serial

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "fixtures" / "emulator" / "reference-stream.npz"
COURSE_TOML = """\
[[segment]]
terrain = "floor"
length_m = 0.25
[[segment]]
terrain = "sand"
length_m = 0.25
[[segment]]
terrain = "gravel"
length_m = 0.25
[[segment]]
terrain = "grass"
length_m = 0.25
[[segment]]
terrain = "pavement"
length_m = 5.0
"""
ARGS = ("--seed", "5", "--stuck-servo", "FL2@11.5")
SEED = 5
STEPS = 400
REQUEST = b"\x02\x00"


def garbage_before(step: int) -> bytes:
    """Bytes that start no message, sent before some steps' frames (exercises the resync)."""
    return b"\xff\x13\x02\x07" if step % 53 == 7 else b""


def run_process(frames: np.ndarray, wire_time: bool) -> tuple[np.ndarray, list[str]]:
    """Replies (N, 33) uint8 and truth lines of the frames (N, 34) sent through a real emulator."""
    with tempfile.TemporaryDirectory() as tmp:
        course, link, truth = Path(tmp) / "course.toml", Path(tmp) / "tty", Path(tmp) / "truth.jsonl"
        course.write_text(COURSE_TOML, encoding="utf-8")
        cmd = [sys.executable, "-m", "emulator", "--link", str(link), "--course", str(course),
               "--truth", str(truth), *ARGS, *([] if wire_time else ["--no-wire-time"])]
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            while (line := proc.stdout.readline().strip()) != "ready":
                assert line, f"emulator exited: {proc.wait()} {proc.stderr.read()}"
            replies = []
            with serial.Serial(str(link), 57600, timeout=5) as port:
                for step, frame in enumerate(frames):
                    port.write(garbage_before(step) + frame.tobytes() + REQUEST)
                    replies.append(np.frombuffer(port.read(33), dtype=np.uint8))
                    assert replies[-1].size == 33, f"short reply at step {step}"
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.communicate(timeout=10)
        return np.array(replies), truth.read_text(encoding="utf-8").splitlines()


def state_digest(state) -> bytes:
    """16 bytes of sha256 over a BodyState's numbers at full precision."""
    scalars = np.array([state.t_s, state.x_m, state.z_m, state.pitch_deg, state.speed_m_s,
                        state.current_A, state.energy_J], dtype=np.float64)
    parts = [scalars, state.foot_force_N, state.joint_deg, state.sinkage_m,
             np.asarray(state.foot_on_ground, dtype=np.float64)]
    return hashlib.sha256(b"".join(np.ascontiguousarray(p, dtype=np.float64).tobytes() for p in parts)).digest()[:16]


def run_in_process(frames: np.ndarray) -> np.ndarray:
    """Digests (N, 16) uint8 of the body's state after each frame, driven without a pty."""
    from emulator.body import CONTROL_PERIOD_S, Robot
    from emulator.course import parse_course
    from emulator.wiring import bytes_to_degrees

    robot = Robot(parse_course(COURSE_TOML), seed=SEED)
    digests = []
    for frame in frames:
        robot.set_targets(bytes_to_degrees(frame[1:-1].tobytes()))
        robot.step(CONTROL_PERIOD_S)
        digests.append(np.frombuffer(state_digest(robot.state), dtype=np.uint8))
    return np.array(digests)


def controller_frames() -> np.ndarray:
    """Motor frames (STEPS, 34) uint8 of the production controller: tripod, then tetrapod."""
    from amos.control import Controller
    from amos.mboard.codec import encode_motors

    controller = Controller(c=0.19)
    for _ in range(200):
        controller.step()
    frames = []
    for step in range(STEPS):
        if step == STEPS // 2:
            controller.c = 0.06
        frames.append(np.frombuffer(encode_motors(controller.step().commands), dtype=np.uint8))
    return np.array(frames)


def record() -> None:
    frames = controller_frames()
    replies, truth = run_process(frames, wire_time=False)
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(FIXTURE, frames=frames, replies=replies, truth=np.array(truth),
                        digests=run_in_process(frames))
    print(f"recorded {len(frames)} steps to {FIXTURE} ({FIXTURE.stat().st_size} bytes)")


@pytest.fixture(scope="module")
def reference():
    with np.load(FIXTURE) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("wire_time", [False, True], ids=["no-wire-time", "wire-time"])
def test_a_run_through_the_pty_replies_and_writes_truth_as_recorded(reference, wire_time):
    frames = reference["frames"]
    replies, truth = run_process(frames, wire_time)
    assert len(truth) == len(frames)
    diff = np.flatnonzero((replies != reference["replies"]).any(axis=1))
    assert diff.size == 0, f"replies differ from step {diff[:1]} on ({diff.size} steps)"
    for step, (line, ref_line) in enumerate(zip(truth, reference["truth"], strict=True)):
        got, want = json.loads(line), json.loads(str(ref_line))
        assert {k: got[k] for k in want} == want, f"truth differs at step {step + 1}"


def test_the_body_steps_the_recorded_frames_to_the_same_state_bit_for_bit(reference):
    digests = run_in_process(reference["frames"])
    diff = np.flatnonzero((digests != reference["digests"]).any(axis=1))
    assert diff.size == 0, f"the body's state differs from step {diff[:1]} on ({diff.size} steps)"


def test_the_check_sees_a_change_of_the_physics(reference, monkeypatch):
    import emulator.contact

    monkeypatch.setattr(emulator.contact, "FOOT_DAMPING_N_S_M", emulator.contact.FOOT_DAMPING_N_S_M * (1 + 1e-12))
    digests = run_in_process(reference["frames"][:60])
    assert (digests != reference["digests"][:60]).any()


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit(__doc__)
    record()
