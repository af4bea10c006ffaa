"""Camera → real terrain classifier → gait selector inside the running stack (real images, pty board)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import pytest

from amos import vision
from amos.capture import read_capture
from amos.runtime import EXIT_OK, RunConfig, run_stack
from amos.runtime.sched import LoopTuning

from test_runtime_stack import PtyBoard


@pytest.fixture
def pty_board():
    b = PtyBoard()
    yield b
    b.close()


def _folder(tmp_path: Path, files: list[Path]) -> Path:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, src in enumerate(files):
        shutil.copy(src, folder / f"{i:03d}.jpg")
    return folder


@pytest.mark.parametrize("latency", [0, 1, 5])
def test_sustained_terrain_switches_the_gait_and_one_wrong_frame_does_not(trained, pty_board, tmp_path, latency):
    model, sure = trained
    # gravel, grass (one wrong frame), then gravel x3: one switch stiff → rough, at the 4th frame (step 16),
    # applied `latency` steps after that frame was taken.
    folder = _folder(tmp_path, sure["gravel"][:1] + sure["grass"][:1] + sure["gravel"][1:4])
    capture = tmp_path / "run.mcap"
    config = RunConfig(
        port=pty_board.path, camera=str(folder), clock="lockstep", frame_every=4, classifier_latency_steps=latency,
        duration_s=1.0, hysteresis_frames=3, confidence_threshold=0.5, record=capture,
    )
    summary = run_stack(config, classifier=model)
    assert summary.exit_code == EXIT_OK and summary.classifications == 5
    assert [s["group"] for s in summary.gait_switches] == ["rough"]
    switch = summary.gait_switches[0]
    assert switch["step"] == 16 + latency and switch["frame"] == 4 and switch["c"] == 0.06
    assert "3 consecutive" in switch["reason"]
    assert summary.c == 0.06 and summary.gait == "tetrapod"
    assert "camera ended" in " ".join(summary.warnings)
    cap = read_capture(capture)
    assert cap.metadata["amos"]["classifier_latency_steps"] == str(latency)
    cs = [m.message["c"] for m in cap.topic("/control/commands")]
    # The switch takes effect on the step its classification is applied at: the frame's step + latency.
    assert cs[:16 + latency] == [0.19] * (16 + latency) and cs[16 + latency:] == [0.06] * (27 - 16 - latency)
    images = cap.topic("/camera/image")
    t0 = cap.topic("/control/commands")[0].log_time_ns  # step 0: the run's wall-clock start
    assert len(images) == 5 and images[0].log_time_ns == t0 and images[1].log_time_ns == t0 + 4 * 37_200_000
    import base64
    assert base64.b64decode(images[2].message["data"]) == (folder / "002.jpg").read_bytes()
    decisions = [m.message for m in cap.topic("/gait/decision")]
    assert decisions[0]["reason"].startswith("start") and decisions[1]["group"] == "rough"
    cls = cap.topic("/vision/classification")
    assert [m.message["terrain"] for m in cls] == ["gravel", "grass", "gravel", "gravel", "gravel"]
    # Each classification is stamped with its frame's time and names the step it was applied at.
    assert [m.message["step"] for m in cls] == [4 * k + latency for k in range(5)]
    assert [m.log_time_ns - t0 for m in cls] == [4 * k * 37_200_000 for k in range(5)]


def test_lockstep_runs_are_repeatable(trained, tmp_path):
    model, sure = trained
    folder = _folder(tmp_path, sure["gravel"][:6])
    outputs = []
    for i in range(2):
        board = PtyBoard()
        try:
            capture = tmp_path / f"r{i}.mcap"
            run_stack(
                RunConfig(port=board.path, camera=str(folder), clock="lockstep", frame_every=2,
                          duration_s=0.5, hysteresis_frames=2, record=capture),
                classifier=model,
            )
        finally:
            board.close()
        cap = read_capture(capture)
        t0 = cap.topic("/control/commands")[0].log_time_ns  # log times count from the run's wall-clock start
        outputs.append(
            [(m.topic, m.log_time_ns - t0, m.message) for m in cap
             if m.topic in ("/control/commands", "/gait/decision", "/mboard/tx")]
        )
    assert outputs[0] == outputs[1]


class FailingAfter:
    """A real classifier that raises on every frame after the first ``n`` (fault injection)."""

    def __init__(self, model, n: int) -> None:
        self.model, self.n, self.calls = model, n, 0

    def classify(self, frame):
        self.calls += 1
        if self.calls > self.n:
            raise RuntimeError("GPU fell off")
        return self.model.classify(frame)


def test_classifier_exception_keeps_the_last_gait(trained, pty_board, tmp_path):
    model, sure = trained
    folder = _folder(tmp_path, sure["gravel"][:8])
    summary = run_stack(
        RunConfig(port=pty_board.path, camera=str(folder), clock="lockstep", frame_every=2,
                  duration_s=0.6, hysteresis_frames=2),
        classifier=FailingAfter(model, 2),
    )
    assert summary.exit_code == EXIT_OK
    assert summary.classifications == 2 and summary.vision_errors == 6
    assert summary.c == 0.06 and summary.gait == "tetrapod"
    assert "GPU fell off" in summary.vision_problem
    assert any("keeping gait tetrapod" in w for w in summary.warnings)


class Hanging:
    """A classifier that never answers (until released)."""

    def __init__(self) -> None:
        self.release = threading.Event()

    def classify(self, frame):
        self.release.wait(30)
        raise RuntimeError("released")


def test_silent_classifier_is_reported_and_the_legs_keep_walking(trained, pty_board, tmp_path):
    _, sure = trained
    hanging = Hanging()
    folder = _folder(tmp_path, sure["gravel"][:3])
    try:
        summary = run_stack(
            RunConfig(port=pty_board.path, camera=str(folder), clock="lockstep", frame_every=2,
                      duration_s=1.0, classifier_timeout_s=0.3),
            classifier=hanging,
        )
    finally:
        hanging.release.set()
    assert summary.exit_code == EXIT_OK and summary.steps == 27
    assert summary.classifications == 0 and summary.c == 0.19
    assert "no classification" in summary.vision_problem
    assert any("classifier silent" in w for w in summary.warnings)


class Late:
    """A real classifier whose every answer comes ``delay_s`` late (slower than the loop waits)."""

    def __init__(self, model, delay_s: float) -> None:
        self.model, self.delay_s = model, delay_s

    def classify(self, frame):
        time.sleep(self.delay_s)
        return self.model.classify(frame)


def test_a_result_given_up_on_switches_the_gait_at_the_step_it_is_taken(trained, pty_board, tmp_path):
    # Each result comes 0.3 s after its frame, the loop waits 0.05 s for it (paced at real time, a
    # frame every 3 steps), so each is given up on and taken at whatever step it comes: that step's
    # commands must already use the new c (the loop computes a step's output ahead only when no
    # result can be taken before it). 4 s of walk: room for the first result on a loaded host.
    model, sure = trained
    folder = _folder(tmp_path, sure["gravel"][:6])
    capture = tmp_path / "late.mcap"
    summary = run_stack(
        RunConfig(port=pty_board.path, camera=str(folder), clock="lockstep", pace=1.0, frame_every=3,
                  duration_s=4.0, hysteresis_frames=1, classifier_timeout_s=0.05, record=capture),
        classifier=Late(model, 0.3),
    )
    assert summary.exit_code == EXIT_OK and summary.classifications >= 1
    assert summary.group == "rough" and "no classification" in summary.vision_problem
    cap = read_capture(capture)
    decisions = [m.message for m in cap.topic("/gait/decision")]
    assert [d["group"] for d in decisions[1:]] == ["rough"]
    switch = decisions[1]["step"]
    cs = [m.message["c"] for m in cap.topic("/control/commands")]
    assert cs[:switch] == [0.19] * switch and cs[switch:] == [0.06] * (len(cs) - switch)


@pytest.mark.realtime  # wall clock: a loaded host cannot promise it (pyproject: left out by default)
def test_realtime_vision_never_blocks_the_loop(trained, pty_board, tmp_path):
    model, sure = trained
    folder = _folder(tmp_path, sure["gravel"][:8])
    summary = run_stack(
        RunConfig(port=pty_board.path, camera=str(folder), clock="realtime", duration_s=1.5, hysteresis_frames=2),
        classifier=model,
    )
    assert summary.exit_code == EXIT_OK and summary.steps == 40
    assert summary.classifications >= 2 and summary.group == "rough"


def test_cli_with_a_model_file(trained, pty_board, tmp_path):
    model, sure = trained
    path = tmp_path / "terrain.model"
    model.save(path)
    folder = _folder(tmp_path, sure["gravel"][:4])
    capture = tmp_path / "cli.mcap"
    result = subprocess.run(
        [sys.executable, "-m", "amos", "run", "--port", pty_board.path, "--camera", str(folder),
         "--model", str(path), "--clock", "lockstep", "--frame-every", "2", "--hysteresis", "2",
         "--duration", "0.5", "--record", str(capture), "--json"],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    meta = read_capture(capture).metadata["amos"]
    assert meta["model"] == str(path) and len(meta["model_sha256"]) == 64
    assert '"group": "rough"' in result.stdout


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])  # lockstep: the classifier starts before the loop's imports
def test_cli_with_a_broken_model_file_is_a_clear_error(pty_board, tmp_path, clock):
    path = tmp_path / "broken.model"
    path.write_bytes(b"this is not a model")
    result = subprocess.run(
        [sys.executable, "-m", "amos", "run", "--port", pty_board.path, "--camera", str(tmp_path),
         "--model", str(path), "--duration", "0.5", "--clock", clock],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 1
    assert result.stderr.count("\n") == 1 and "cannot load terrain model" in result.stderr


def test_process_classifier_matches_the_model_and_survives_bad_frames(trained, tmp_path):
    from amos.runtime.classifier import ProcessClassifier

    model, sure = trained
    path = tmp_path / "terrain.model"
    model.save(path)
    image = cv2.imread(str(sure["gravel"][0]))
    remote = ProcessClassifier(path)
    try:
        got = remote.classify(image)
        want = vision.load_model(path).classify(image)
        assert (got.terrain, got.group) == (want.terrain, want.group) == ("gravel", "rough")
        assert got.confidence == pytest.approx(want.confidence)
        assert got.probabilities == pytest.approx(want.probabilities)
        with pytest.raises(vision.VisionError):
            remote.classify(image[:0])  # an empty frame: the child reports it and goes on
        assert remote.classify(image).terrain == "gravel"
        remote._process.kill()
        remote._process.wait()
        with pytest.raises(vision.VisionError, match="died"):
            remote.classify(image)
    finally:
        remote.close()


@pytest.mark.realtime  # wall clock: a loaded host cannot promise it (pyproject: left out by default)
def test_realtime_run_with_a_model_file_and_real_time_priority(trained, pty_board, tmp_path):
    import os

    model, sure = trained
    path = tmp_path / "terrain.model"
    model.save(path)
    folder = _folder(tmp_path, sure["gravel"][:6])
    policy = os.sched_getscheduler(0)
    summary = run_stack(
        RunConfig(port=pty_board.path, camera=str(folder), model=path, clock="realtime", duration_s=2.0,
                  hysteresis_frames=2, rt_priority=10),
        # not niced: on a host loaded by other tests a niced classifier may not get through 6 frames in 2 s
        tuning=LoopTuning(classifier_nice=0),
    )
    assert os.sched_getscheduler(0) == policy  # restored after the run
    assert summary.exit_code == EXIT_OK and summary.classifications == 6
    assert summary.group == "rough" and not [w for w in summary.warnings if "priority" in w]


def test_camera_without_a_model_records_frames_and_keeps_the_default_gait(trained, pty_board, tmp_path):
    _, sure = trained
    folder = _folder(tmp_path, sure["gravel"][:3])
    capture = tmp_path / "cam.mcap"
    summary = run_stack(RunConfig(port=pty_board.path, camera=str(folder), clock="lockstep", frame_every=3,
                                  duration_s=0.5, record=capture))
    assert summary.camera_frames == 3 and summary.classifications == 0 and summary.c == 0.19
    topics = read_capture(capture).topics
    assert topics["/camera/image"] == 3 and topics["/vision/classification"] == 0


def test_the_camera_ending_while_results_are_in_flight_keeps_their_steps(trained, pty_board, tmp_path):
    model, sure = trained
    folder = _folder(tmp_path, sure["gravel"][:3])  # frames at steps 0, 2, 4; the camera ends at step 6
    summary = run_stack(
        RunConfig(port=pty_board.path, camera=str(folder), clock="lockstep", frame_every=2,
                  classifier_latency_steps=5, duration_s=0.6, hysteresis_frames=2, classifier_timeout_s=3.0,
                  record=tmp_path / "run.mcap"),
        classifier=model,
    )
    assert summary.exit_code == EXIT_OK and summary.steps == 16
    assert summary.classifications == 3 and summary.vision_problem is None, summary.vision_problem
    steps = [m.message["step"] for m in read_capture(tmp_path / "run.mcap").topic("/vision/classification")]
    assert steps == [5, 7, 9]  # each frame's class 5 steps after it, though the camera ended in between
    assert [w for w in summary.warnings if "camera ended" in w] and not [w for w in summary.warnings if "silent" in w]
