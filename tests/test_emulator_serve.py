"""The emulator end to end: a subprocess behind a real pty, driven with raw bytes."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import serial

from emulator.faults import lockstep_notice
from emulator.joints import LEG_NAMES, LIMITS_DEG, MOTOR_NAMES, degrees_to_command
from emulator.wiring import commands_to_ports

ROOT = Path(__file__).resolve().parents[1]
REQUEST = b"\x02\x00"
STAND_DEG = np.array([25.0, -5.0, -35.0] * 2 + [45.0] * 6 + [-125.0] * 6 + [0.0])
#: One byte step of the coarsest servo, in degrees, plus servo tracking slack.
ANGLE_TOL_DEG = 2.0
FOOT_SCALING = {"R0": (13, 15, 75), "R1": (11, 60, 60), "R2": (9, 30, 80),
                "L0": (14, 40, 60), "L1": (12, 30, 100), "L2": (10, 40, 70)}


def frame_for(deg: np.ndarray) -> bytes:
    return b"\x01" + commands_to_ports(degrees_to_command(deg)) + b"\x00"


def reply_feet(reply: bytes) -> np.ndarray:
    """Foot contact per leg (LEG_NAMES order) with the reference scaling."""
    return np.array([np.clip((reply[ch - 1] - off) / span, 0, 1)
                     for ch, off, span in (FOOT_SCALING[leg] for leg in LEG_NAMES)])


class Emulator:
    """`python -m emulator` as a subprocess; parses its start-up lines."""

    def __init__(self, tmp_path: Path, *args: str, wire_time: bool = False, connect: bool = True) -> None:
        self.link = tmp_path / "ttyAMOS"
        self.truth_path = tmp_path / "truth.jsonl"
        cmd = [sys.executable, "-m", "emulator", "--link", str(self.link), "--truth", str(self.truth_path),
               *([] if wire_time else ["--no-wire-time"]), *args]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: dict[str, str] = {}
        while True:
            line = self.proc.stdout.readline()
            if not line:
                raise AssertionError(f"emulator exited: {self.proc.wait()} {self.proc.stderr.read()}")
            if line.strip() == "ready":
                break
            key, _, value = line.strip().partition(" ")
            self.lines[key] = value
        self.port = serial.Serial(self.lines["link"], 57600, timeout=2) if connect else None

    def exchange(self, frame: bytes | None = None) -> bytes:
        self.port.write((frame or b"") + REQUEST)
        return self.port.read(33)

    def truth(self) -> list[dict]:
        return [json.loads(line) for line in self.truth_path.read_text().splitlines()]

    def stop(self, sig: int = signal.SIGTERM) -> tuple[int, str, str]:
        if self.port is not None:
            self.port.close()
        self.proc.send_signal(sig)
        out, err = self.proc.communicate(timeout=10)
        return self.proc.returncode, out, err


@pytest.fixture
def emulator(tmp_path):
    started: list[Emulator] = []

    def start(*args: str, **kwargs) -> Emulator:
        emu = Emulator(tmp_path, *args, **kwargs)
        started.append(emu)
        return emu

    yield start
    for emu in started:
        if emu.proc.poll() is None:
            emu.proc.kill()
            emu.proc.wait()


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "emulator", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=30)


# ---------------------------------------------------------------- start, stop


def test_startup_lines_and_sigterm_cleanup(emulator):
    emu = emulator("--camera-port", "0")
    assert Path(emu.lines["link"]).is_symlink()
    assert os.path.realpath(emu.lines["link"]) == emu.lines["pty"]
    assert emu.lines["mode"] == "lockstep" and emu.lines["wire_time"] == "off"
    assert emu.lines["camera"].endswith("/stream.mjpg") and emu.lines["snapshot"].endswith("/frame.jpg")
    assert emu.lines["truth"] == str(emu.truth_path)
    reply = emu.exchange(frame_for(STAND_DEG))
    assert len(reply) == 33 and reply[-1] == 0
    code, out, err = emu.stop(signal.SIGTERM)
    assert code == 0, err
    assert out.strip() == "stopped 1"
    assert not emu.link.exists() and not emu.link.is_symlink()
    assert "Traceback" not in err


def test_sigint_exits_cleanly_too(emulator):
    emu = emulator()
    code, out, _ = emu.stop(signal.SIGINT)
    assert code == 0 and out.strip() == "stopped 0" and not emu.link.is_symlink()


def test_wire_time_mode_serves_no_faster_than_the_line(emulator):
    emu = emulator(wire_time=True)
    assert emu.lines["wire_time"] == "on"
    emu.exchange(frame_for(STAND_DEG))
    t0 = time.perf_counter()
    for _ in range(10):
        reply = emu.exchange(frame_for(STAND_DEG))
        assert len(reply) == 33 and reply[-1] == 0
    # a lower bound the emulator guarantees: 34 + 2 + 33 bytes of 10 bits at 57600 baud per step
    assert time.perf_counter() - t0 >= 10 * 69 * 10 / 57600
    assert len(emu.truth()) == 11


@pytest.mark.parametrize("args, words", [
    (["--terrain", "lava"], "unknown terrain"),
    (["--stuck-servo", "XY9"], "unknown servo"),
    (["--stuck-servo", "FR1@later"], "not a time"),
    (["--corrupt-rate", "2"], "corrupt_rate"),
    (["--image-range", "0.9:0.2", "--camera-port", "0"], "image-range"),
])
def test_bad_options_give_one_clear_line(tmp_path, args, words):
    res = run_cli("--link", str(tmp_path / "tty"), *args)
    assert res.returncode != 0
    assert words in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "tty").exists()


@pytest.mark.parametrize("text, words", [
    ("[[segment]]\nterrain = 'sand'\n", "length_m"),
    ("[[segment]\n", "not valid TOML"),
    ("[[segment]]\nterrain='sand'\nlength_m=1\n[faults]\ndrop_rate='x'\n", "drop_rate must be a number"),
    ("[[segment]]\nterrain='sand'\nlength_m=1\n[faults]\nstuck_servo=['FR1@-1']\n", "stuck servo"),
    ("[[segment]]\nterrain='sand'\nlength_m=1\n[faults]\nbogus=1\n", "unknown key"),
])
def test_malformed_course_is_a_clear_error(tmp_path, text, words):
    course = tmp_path / "course.toml"
    course.write_text(text)
    res = run_cli("--link", str(tmp_path / "tty"), "--course", str(course))
    assert res.returncode != 0
    assert words in res.stderr and "Traceback" not in res.stderr


# ---------------------------------------------------------------- posture, feet


def test_posture_follows_commands(emulator):
    emu = emulator()
    rng = np.random.default_rng(5)
    ctr = np.array([name[0] == "C" for name in MOTOR_NAMES])
    # legs up (CTr near its top), so no servo carries the body and every one can track
    targets = [np.clip(np.where(ctr, rng.uniform(68, 75, 19), STAND_DEG + rng.uniform(-12, 12, 19)),
                       LIMITS_DEG[:, 0], LIMITS_DEG[:, 1]) for _ in range(2)]
    for target, other in zip(targets, targets[::-1]):
        for _ in range(30):
            emu.exchange(frame_for(target))
        last = emu.truth()[-1]
        # the angles the board decoded are the ones commanded, within one byte step ...
        assert np.allclose(last["command_deg"], target, atol=1.0)
        # ... and the servos got there
        error = np.abs(np.array(last["joint_deg"]) - target)
        assert np.all(error < ANGLE_TOL_DEG), error
        assert np.abs(np.array(last["joint_deg"]) - other).mean() > 2 * ANGLE_TOL_DEG
    assert last["step"] == 60 and last["frames"] == 60


def test_feet_touch_down_where_the_legs_are_lowered(emulator):
    emu = emulator()
    ctr = {leg: MOTOR_NAMES.index(f"C{leg[0]}{leg[1]}") for leg in LEG_NAMES}
    for lifted in (("R0", "R2", "L1"), ("L0", "L2", "R1")):
        pose = STAND_DEG.copy()
        for leg in lifted:
            pose[ctr[leg]] = 75.0  # CTr up: foot off the ground
        for _ in range(25):
            reply = emu.exchange(frame_for(pose))
        down = np.array([leg not in lifted for leg in LEG_NAMES])
        truth = emu.truth()[-1]
        assert np.array(truth["foot_on_ground"]).tolist() == down.tolist()
        force = np.array(truth["foot_force_N"])
        assert np.all(force[down] > 2.0) and np.all(force[~down] == 0.0)
        feet = reply_feet(reply)
        assert np.all(feet[down] >= 0.05) and np.all(feet[~down] < 0.05)


def test_garbage_and_junk_do_not_derail_the_board(emulator):
    emu = emulator()
    rng = np.random.default_rng(0)
    emu.port.write(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
    emu.port.write(b"\x01" * 40 + b"\x00")  # ends any partial frame
    time.sleep(0.2)
    emu.port.reset_input_buffer()  # whatever the garbage happened to ask for
    before = len(emu.truth())
    # the original driver's 100-byte request buffer, junk and all
    emu.port.write(frame_for(STAND_DEG))
    emu.port.write((REQUEST + bytes(rng.integers(0, 256, 98, dtype=np.uint8)))[:100])
    reply = emu.port.read(33)
    assert len(reply) == 33 and reply[-1] == 0
    assert emu.exchange(frame_for(STAND_DEG))[-1] == 0
    assert len(emu.truth()) == before + 2
    assert emu.truth()[-1]["garbage_bytes"] > 1000
    assert emu.proc.poll() is None


# ---------------------------------------------------------------- time


def test_realtime_mode_steps_on_its_own(emulator):
    emu = emulator("--mode", "realtime")
    assert emu.lines["mode"] == "realtime"
    deadline = time.monotonic() + 60  # however loaded the host: three steps without a frame
    while emu.truth_path.read_text().count("\n") < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    reply = emu.exchange()
    assert reply[-1] == 0
    steps = emu.truth()
    assert len(steps) >= 3 and steps[-1]["frames"] == 0


def test_lockstep_is_deterministic(tmp_path, emulator):
    replies = []
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        emu = Emulator(tmp_path / run, "--seed", "3")
        replies.append([emu.exchange(frame_for(STAND_DEG + 10 * np.sin(k / 3))) for k in range(15)])
        assert emu.stop()[0] == 0
    assert replies[0] == replies[1]
    assert (tmp_path / "a" / "truth.jsonl").read_text() == (tmp_path / "b" / "truth.jsonl").read_text()


# ---------------------------------------------------------------- camera


def _snapshot(url: str) -> np.ndarray:
    import urllib.request

    with urllib.request.urlopen(url, timeout=5) as resp:
        return cv2.imdecode(np.frombuffer(resp.read(), np.uint8), cv2.IMREAD_COLOR)


def test_camera_snapshot_is_the_current_state(tmp_path, emulator):
    from emulator.camera import CAMERA_AHEAD_M, CameraRenderer, CameraView, TextureImages

    course = tmp_path / "course.toml"  # the camera looks past the floor onto the grass
    course.write_text("[[segment]]\nterrain='floor'\nlength_m=0.2\n[[segment]]\nterrain='grass'\nlength_m=5\n")
    emu = emulator("--camera-port", "0", "--course", str(course))
    for _ in range(5):
        emu.exchange(frame_for(STAND_DEG))
    got = _snapshot(emu.lines["snapshot"])
    last = emu.truth()[-1]
    assert last["terrain"] == "floor" and last["camera_terrain"] == "grass"
    view = CameraView(5, last["x_m"] + CAMERA_AHEAD_M, last["speed_m_s"], "grass")
    want = CameraRenderer(TextureImages(seed=0)).render(view)
    assert got.shape == (360, 640, 3)
    assert np.abs(got.astype(int) - want).mean() < 4
    other = CameraRenderer(TextureImages(seed=0)).render(CameraView(5, view.x_m, 0.0, "floor"))
    assert np.abs(got.astype(int) - other).mean() > 20
    cap = cv2.VideoCapture(emu.lines["camera"], cv2.CAP_FFMPEG)
    try:
        ok, frame = cap.read()
        assert ok and frame.shape == (360, 640, 3)
    finally:
        cap.release()


def test_camera_shows_the_held_out_slice_of_an_image_folder(terrain_dir, emulator):
    from emulator.camera import CAMERA_AHEAD_M, CameraRenderer, CameraView, FolderImages

    emu = emulator("--camera-port", "0", "--terrain", "gravel", "--images", str(terrain_dir),
                   "--image-range", "0.8:1.0")
    got = _snapshot(emu.lines["snapshot"])
    view = CameraView(0, CAMERA_AHEAD_M, 0.0, "gravel")
    shown = CameraRenderer(FolderImages(terrain_dir, (0.8, 1.0))).render(view)
    unseen = CameraRenderer(FolderImages(terrain_dir, (0.0, 0.8))).render(view)
    assert np.abs(got.astype(int) - shown).mean() < 4
    assert np.abs(got.astype(int) - unseen).mean() > 10


# ---------------------------------------------------------------- faults


def test_corrupt_rate_corrupts_some_replies(emulator):
    emu = emulator("--corrupt-rate", "0.02", "--seed", "1")
    emu.port.timeout = 0.2
    replies = [emu.exchange() for _ in range(60)]
    full = [r for r in replies if len(r) == 33]
    values, counts = np.unique(np.array([list(r) for r in full]), axis=0, return_counts=True)
    clean = values[counts.argmax()]
    assert clean[-1] == 0 and counts.max() >= 15  # most replies arrive intact (no step: all equal)
    assert len(values) >= 4  # ... and some do not


def test_no_faults_means_identical_replies(emulator):
    emu = emulator()
    assert len({emu.exchange() for _ in range(30)}) == 1


def test_drop_rate_one_leaves_requests_unanswered_but_steps(emulator):
    """In lockstep the board says at once that no reply comes (lockstep_notice); in realtime it is silent."""
    emu = emulator("--drop-rate", "1")
    assert emu.exchange(frame_for(STAND_DEG)) == lockstep_notice(None)
    assert emu.exchange(frame_for(STAND_DEG)) == lockstep_notice(None)
    assert len(emu.truth()) == 2 and emu.proc.poll() is None
    emu.stop()
    emu = emulator("--drop-rate", "1", "--mode", "realtime")
    emu.port.timeout = 0.3
    assert emu.exchange(frame_for(STAND_DEG)) == b""


def test_a_request_corrupted_on_the_line_gets_a_no_reply_notice_in_lockstep(emulator):
    """Every byte corrupted: no request reaches the board, and the host is told so at once (not left waiting)."""
    emu = emulator("--corrupt-rate", "1")
    emu.port.timeout = 5
    started = time.monotonic()
    assert emu.exchange() == lockstep_notice(None)
    assert time.monotonic() - started < 4


def test_course_faults_table_and_flag_override(tmp_path, emulator):
    course = tmp_path / "course.toml"
    course.write_text("[[segment]]\nterrain = 'sand'\nlength_m = 5\n[faults]\ndrop_rate = 1.0\n")
    emu = emulator("--course", str(course))
    assert emu.exchange() == lockstep_notice(None)
    assert emu.stop()[0] == 0
    emu = emulator("--course", str(course), "--drop-rate", "0")
    assert emu.exchange()[-1] == 0


def test_late_reply_is_a_notice_then_the_reply_at_once_in_lockstep(emulator):
    emu = emulator("--late-rate", "1", "--late-ms", "400")
    emu.port.timeout = 5
    started = time.monotonic()
    emu.port.write(REQUEST)
    assert emu.port.read(33) == lockstep_notice(0.4)
    reply = emu.port.read(33)
    assert len(reply) == 33 and reply[-1] == 0 and time.monotonic() - started < 0.4 + 3


def test_late_reply_comes_late_in_realtime(emulator):
    emu = emulator("--late-rate", "1", "--late-ms", "400", "--mode", "realtime")
    emu.port.timeout = 0.1
    emu.port.write(REQUEST)
    early = emu.port.read(33)
    emu.port.timeout = 3
    rest = emu.port.read(33 - len(early))
    assert len(early) == 0 and len(rest) == 33 and rest[-1] == 0


def test_stuck_servo_holds_its_angle(emulator):
    emu = emulator("--stuck-servo", "FR1@0.3")
    a = STAND_DEG.copy()
    b = STAND_DEG.copy()
    fr1, fr0 = MOTOR_NAMES.index("FR1"), MOTOR_NAMES.index("FR0")
    b[fr1] += 20
    b[fr0] += 20
    for _ in range(10):  # 0.372 s: sticks before the 10th step
        emu.exchange(frame_for(a))
    for _ in range(20):
        emu.exchange(frame_for(b))
    truth = emu.truth()
    assert truth[-1]["stuck"] == ["FR1"] and truth[5]["stuck"] == []
    assert abs(truth[-1]["joint_deg"][fr1] - a[fr1]) < ANGLE_TOL_DEG  # held
    assert abs(truth[-1]["joint_deg"][fr0] - b[fr0]) < ANGLE_TOL_DEG  # the neighbour moved


def test_disconnect_makes_the_port_vanish(emulator):
    emu = emulator("--disconnect-at", "0.3")
    with pytest.raises(serial.SerialException):
        for _ in range(20):
            reply = emu.exchange(frame_for(STAND_DEG))
            if len(reply) < 33:  # the pty closed under a pending read
                emu.exchange(frame_for(STAND_DEG))
    assert emu.proc.stdout.readline().startswith("disconnected 0.3")
    assert not emu.link.is_symlink()
    assert len(emu.truth()) == 9  # 9 · 0.0372 s ≥ 0.3 s
    code, out, _ = emu.stop()
    assert code == 0 and out.strip() == "stopped 9"


def test_raw_os_open_client_and_control_characters(emulator):
    """Bytes a cooked tty would eat or rewrite (CR, ^C, XON/XOFF, ^D, DEL) reach the board intact."""
    from emulator.wiring import PORTS, bytes_to_degrees

    emu = emulator(connect=False)  # no pyserial: the tty settings are the board's own
    ports = bytearray(commands_to_ports(degrees_to_command(STAND_DEG)))
    for motor, value in zip(("TR0", "TL0", "TR1", "TL1", "FL1", "BJ"), (0x0D, 0x0A, 0x11, 0x13, 0x7F, 0x03)):
        ports[PORTS[MOTOR_NAMES.index(motor)] - 1] = value
    fd = os.open(emu.lines["link"], os.O_RDWR | os.O_NOCTTY)
    try:
        os.write(fd, b"\x01" + bytes(ports) + b"\x00" + REQUEST)
        reply = b""
        while len(reply) < 33 and select.select([fd], [], [], 2.0)[0]:
            reply += os.read(fd, 33 - len(reply))
    finally:
        os.close(fd)
    assert len(reply) == 33 and reply[-1] == 0
    assert np.allclose(emu.truth()[-1]["command_deg"], bytes_to_degrees(bytes(ports)), atol=1e-5)
    assert emu.proc.poll() is None


# ---------------------------------------------------------------- floods, signals, one emulator per link


def test_a_flood_fills_the_receive_buffer_the_rest_is_dropped_and_counted(emulator):
    emu = emulator(wire_time=True)
    flood = bytes(range(3, 256)) * (2**20 // 253)  # 1 MiB that starts no message
    emu.port.write(flood)
    # The board answers again once its buffer has drained (a frame that met a full buffer is lost).
    reply = b""
    for _ in range(20):
        reply = emu.exchange(frame_for(STAND_DEG))
        if len(reply) == 33:
            break
    assert len(reply) == 33 and reply[-1] == 0
    last = emu.truth()[-1]
    assert last["rx_dropped_bytes"] > len(flood) - 100_000  # the line carried at most a few seconds of it
    assert last["garbage_bytes"] + last["rx_dropped_bytes"] >= len(flood)
    code, out, err = emu.stop(signal.SIGTERM)
    assert code == 0 and out.strip().endswith(f"stopped {last['step']}")
    assert "receive buffer" in err and "Traceback" not in err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_a_long_wait_for_a_reply(emulator, sig):
    """Realtime, where a late reply is really held back (in lockstep lateness is a notice, no wait)."""
    emu = emulator("--late-rate", "1", "--late-ms", "10000", "--mode", "realtime")  # every reply ten seconds late
    while not emu.truth_path.read_text():  # the board is stepping
        time.sleep(0.01)
    emu.port.write(REQUEST)
    time.sleep(0.3)  # the board now holds the reply back
    emu.port.close()
    emu.port = None
    emu.proc.send_signal(sig)
    out, err = emu.proc.communicate(timeout=5)  # before the reply would have gone out
    assert emu.proc.returncode == 0 and out.strip().startswith("stopped "), err
    assert not emu.link.is_symlink()


def test_a_second_emulator_on_the_same_link_is_refused(emulator):
    first = emulator()
    second = run_cli("--link", str(first.link), "--no-wire-time")
    assert second.returncode == 1
    assert second.stderr.count("\n") == 1 and "another emulator" in second.stderr
    assert str(first.proc.pid) in second.stderr and "Traceback" not in second.stderr
    assert os.path.realpath(first.link) == first.lines["pty"]  # the link still leads to the first one
    assert len(first.exchange(frame_for(STAND_DEG))) == 33
    code, _, _ = first.stop()
    assert code == 0 and not list(first.link.parent.glob(".ttyAMOS*"))  # lock released and removed
    again = emulator()  # the link is free again
    assert len(again.exchange(frame_for(STAND_DEG))) == 33


def test_the_truth_draws_the_body_legs_and_ground(emulator):
    from emulator.body import FOOT_RADIUS_M, HIP_X_M

    emu = emulator("--terrain", "gravel")
    for k in range(30):
        emu.exchange(frame_for(STAND_DEG + 10 * np.sin(k / 4)))
    for t in emu.truth()[-5:]:
        legs = np.array(t["legs_xz"])
        assert legs.shape == (6, 4, 2)
        # The TC joints sit on the rigid torso: front to hind is the hip spacing, tilted by the pitch.
        spacing = np.linalg.norm(legs[0, 0] - legs[2, 0])
        assert spacing == pytest.approx(HIP_X_M[0] - HIP_X_M[2], abs=2e-6)
        tilt = np.degrees(np.arctan2(*(legs[0, 0] - legs[2, 0])[::-1]))
        assert tilt == pytest.approx(t["pitch_deg"], abs=0.01)
        ground = np.array(t["ground_xz"])
        assert ground[0, 0] <= t["x_m"] - 0.4 and ground[-1, 0] >= t["x_m"] + 0.4
        assert np.all(np.diff(ground[:, 0]) > 0) and len(ground) > 2  # gravel: stones, not one flat line
        for leg in range(6):
            foot = legs[leg, 3]
            gap = foot[1] - FOOT_RADIUS_M - np.interp(foot[0], ground[:, 0], ground[:, 1])
            if t["foot_on_ground"][leg]:
                assert -0.03 < gap < 0.004  # on (or sunk into) the ground
            else:
                assert gap > -0.004


def test_textures_appear_whole_even_with_two_writers(tmp_path):
    out = tmp_path / "textures"
    cmd = [sys.executable, "-m", "emulator", "textures", "--out", str(out), "--per-class", "4",
           "--classes", "floor,sand,grass"]
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    seen = set()
    while any(p.poll() is None for p in procs):
        if out.is_dir():
            seen.add(len(list(out.glob("*/*.jpg"))))
    results = [p.communicate(timeout=60) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    assert seen <= {12}  # never a half-made folder
    files = sorted(out.glob("*/*.jpg"))
    assert len(files) == 12 and all(cv2.imread(str(f)) is not None for f in files)
    assert [p.name for p in tmp_path.iterdir()] == ["textures"]  # no temporary folder left
