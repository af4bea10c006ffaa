"""`amos-hil run SCENARIO`: walk a scenario's course with the production stack and check it.

Without ``--port`` the runner starts the emulator (``python -m emulator``) on a
pty with the scenario's course, faults and camera images, and reads its
ground truth; with ``--port`` it drives the real robot (no truth: segments
follow the stack's switches). The stack always runs as its own process,
``python -m amos run ... --record``. Afterwards the runner merges the
stack's capture with the truth (``/emulator/truth``) and the checks
(``/hil/assertions``) into ``runs/<scenario>-<timestamp>/capture.mcap``,
draws ``gait.png`` and prints a table (or ``--json``).

Lockstep runs switch the emulator's wire time off (``--no-wire-time``): the
57600 baud byte times only matter against a wall clock. Real-time runs ask
the stack for SCHED_FIFO (``--rt-priority``) and start the emulator under
SCHED_FIFO at a lower priority (a real board answers on time whatever the
PC does); where that is not permitted they run with normal scheduling and
the runner warns.

Camera images (``[camera] images = "auto"``): the terrain data folder —
``$AMOS_TERRAIN_DATA`` or ``--data``, default ../shared/data/terrain — where
it exists, else textures generated once by ``amos-emulator textures`` into
``models/textures/``. A terrain model is trained when none exists, one per
image source (``models/bench-terrain.npz`` for the real images,
``models/bench-generated.npz`` for the textures): on the first 80 % of each
class's name-sorted files, while the emulator shows the last 20 %.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hil.errors import HilError
from hil.scenario import Scenario, load_scenario

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[1]
SHARED_TERRAIN = ROOT.parent / "shared" / "data" / "terrain"
#: Environment variable naming the terrain image folder (<dir>/<class>/<image>).
DATA_ENV = "AMOS_TERRAIN_DATA"
MODELS_DIR = ROOT / "models"
DEFAULT_RUNS = ROOT / "runs"
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
#: Training images per class for the bench's model (the paper used 39).
TRAIN_PER_CLASS = 40
#: Generated textures per class when the real images are absent (the first 80 % train).
TEXTURES_PER_CLASS = 60
#: The bench model's parameters (amos.vision.TerrainClassifier); chosen with
#: benchmarks/hil_model_select.py: see benchmarks/RESULTS-hil.md.
BENCH_MODEL = {"features": "sift", "max_side": 240}
#: The emulator camera's picture size: the bench model shrinks frames to 240 px
#: anyway, and a quarter of the robot's 640x360 pixels costs a quarter to render,
#: JPEG-code, send and record (benchmarks/RESULTS-hil.md).
CAMERA_SIZE = "320x180"
#: SCHED_FIFO priority asked for in real-time runs (the stack falls back without privilege).
RT_PRIORITY = 50
#: ... and for the emulator in real-time runs, below the loop: a real MBoard answers on time
#: whatever the PC is doing; an emulator starved by other processes would show as loop jitter.
EMULATOR_RT_PRIORITY = 40
#: Seconds to wait for the emulator's "ready" line.
EMULATOR_START_S = 30.0
_TOPIC_TRUTH = "/emulator/truth"
_TOPIC_ASSERT = "/hil/assertions"


class RunnerError(HilError):
    """The bench could not start or finish a run (emulator, stack, model, capture)."""


@dataclass(frozen=True)
class BenchResult:
    """One scenario run: the evaluation plus where its files are."""

    scenario: Scenario
    evaluation: Any  # hil.assertions.Evaluation
    summary: dict[str, Any]
    run_dir: Path
    capture: Path
    diagram: Path
    wall_s: float
    #: Wall seconds of the run's phases (model_s, emulator_start_s, stack_process_s, stack_run_s,
    #: check_s) and CPU seconds of the stack (with its classifier process) and the emulator.
    phases: dict[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return self.evaluation.passed

    def to_dict(self) -> dict[str, Any]:
        ev = self.evaluation
        return {
            "scenario": self.scenario.name,
            "passed": ev.passed,
            "outcome": ev.outcome,
            "segments": [s.to_dict() for s in ev.segments],
            "transitions": [t.to_dict() for t in ev.transitions],
            "loop": ev.loop,
            "checks": [{"name": c.name, "passed": c.passed, "detail": c.detail} for c in ev.checks],
            "failures": [f"{c.name}: {c.detail}" for c in ev.failures],
            "analysis": ev.analysis.to_dict(),
            "capture": str(self.capture),
            "gait_diagram": str(self.diagram),
            "run_dir": str(self.run_dir),
            "wall_s": round(self.wall_s, 3),
            "phases": self.phases,
            "steps": self.summary.get("steps"),
            "warnings": list(self.summary.get("warnings", ())),
        }


# -- models and images -----------------------------------------------------------------------


def _sorted_images(folder: Path) -> list[Path]:
    # The emulator slices each class's name-sorted list; use the same order.
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def link_block(source: Path, dest: Path, lo: float, hi: float) -> Path:
    """Symlink the [lo, hi) fraction of each class of a labelled folder into dest/<class>/."""
    for cls in sorted(p for p in source.iterdir() if p.is_dir()):
        files = _sorted_images(cls)
        a, b = int(lo * len(files)), int(hi * len(files))
        (dest / cls.name).mkdir(parents=True, exist_ok=True)
        for f in files[a:b]:
            target = dest / cls.name / f.name
            if not target.exists():
                target.symlink_to(f.resolve())
    return dest


def _run_tool(cmd: Sequence[str], what: str, timeout: float = 3600) -> subprocess.CompletedProcess:
    log.info("running %s", " ".join(map(str, cmd)))
    proc = subprocess.run(list(map(str, cmd)), capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RunnerError(f"{what} failed (exit {proc.returncode}): {tail}")
    return proc


def terrain_data(data: Path | None = None) -> Path:
    """The terrain image folder: ``data``, else $AMOS_TERRAIN_DATA, else ../shared/data/terrain."""
    if data is not None:
        return Path(data)
    env = os.environ.get(DATA_ENV)
    return Path(env) if env else SHARED_TERRAIN


def image_source(scenario: Scenario, work: Path = MODELS_DIR, data: Path | None = None) -> Path | None:
    """The image folder the emulator shows, or None for no camera.

    "auto": the terrain data folder (see terrain_data) where it exists, else
    textures generated into ``work/textures``.
    """
    images = scenario.camera.images
    if images == "none":
        return None
    folder = terrain_data(data)
    if images == "auto" and folder.is_dir():
        return folder
    if images == "auto":
        log.warning("no terrain images at %s: using generated textures", folder)
    if images in ("auto", "generated"):
        return generated_textures(work / "textures", TEXTURES_PER_CLASS)
    path = Path(images)
    if not path.is_absolute() and scenario.path is not None:
        path = scenario.path.parent / path
    if not path.is_dir():
        raise RunnerError(f"camera.images: {path} is not a folder of <class>/<image>")
    return path


def generated_textures(dest: Path, per_class: int = TEXTURES_PER_CLASS) -> Path:
    """Labelled textures from `amos-emulator textures` (made once per folder)."""
    if not dest.is_dir():
        dest.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=".textures-", dir=dest.parent) as tmp:
            out = Path(tmp) / "out"
            log.warning("generating %d terrain textures per class into %s (once)", per_class, dest)
            _run_tool([sys.executable, "-m", "emulator", "textures", "--out", out, "--per-class", per_class],
                      "amos-emulator textures")
            out.rename(dest)  # a killed run leaves no half-made folder
    return dest


def default_model(images: Path) -> Path:
    """The bench's model file for an image source (one model per source)."""
    images = Path(images).resolve()
    if images == (MODELS_DIR / "textures").resolve():
        name = "generated"
    elif images == SHARED_TERRAIN.resolve():
        name = "terrain"
    else:
        name = f"{images.name}-{hashlib.sha256(str(images).encode()).hexdigest()[:8]}"
    return MODELS_DIR / f"bench-{name}.npz"


def ensure_model(model: Path, images: Path, image_range: str | None) -> Path:
    """Train the terrain model into `model` unless it exists; returns its path.

    Trains BENCH_MODEL on TRAIN_PER_CLASS images, evenly spaced over the part of each class the
    emulator does not show (the block before image_range's start), so the bench
    never classifies a training image.
    """
    if model.is_file():
        return model
    from amos.vision import VisionError
    from amos.vision.training import train_classifier

    model.parent.mkdir(parents=True, exist_ok=True)
    start = float(image_range.partition(":")[0]) if image_range else 0.0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="amos-train-") as tmp:
        data = link_block(images, Path(tmp) / "data", 0.0, start) if start > 0 else images
        log.warning("training the terrain model %s on %s (once)", model, images)
        try:
            classifier, _ = train_classifier(data, train_per_class=TRAIN_PER_CLASS, test_blocks=0,
                                             evaluate_test=False, **BENCH_MODEL)
        except VisionError as exc:
            raise RunnerError(f"cannot train a terrain model on {images}: {exc}") from None
        partial = model.with_suffix(".partial.npz")
        classifier.save(partial)
        partial.replace(model)  # a run killed while training leaves no half-written model
    log.warning("trained %s in %.0f s", model, time.perf_counter() - t0)
    return model


# -- processes ---------------------------------------------------------------------------------


class Emulator:
    """The emulator as a child process; ``start`` returns its start-up lines."""

    def __init__(self, scenario: Scenario, run_dir: Path, images: Path | None, rt_priority: int = 0) -> None:
        self.rt_priority = rt_priority if scenario.mode == "realtime" else 0
        self.course = run_dir / "course.toml"
        self.course.write_text(scenario.course_toml(), encoding="utf-8")
        self.truth = run_dir / "truth.jsonl"
        self.link = run_dir / "tty"
        self.cmd = [
            sys.executable, "-m", "emulator", "--link", str(self.link), "--mode", scenario.mode,
            "--course", str(self.course), "--truth", str(self.truth), "--seed", str(scenario.seed),
        ]
        if scenario.mode == "lockstep":
            # The line's byte times only matter against a wall clock; in lockstep they only slow the run.
            self.cmd.append("--no-wire-time")
        if images is not None:
            self.cmd += ["--camera-port", "0", "--images", str(images), "--camera-size", CAMERA_SIZE]
            if scenario.camera.image_range:
                self.cmd += ["--image-range", scenario.camera.image_range]
        self.stderr_path = run_dir / "emulator.log"
        self.proc: subprocess.Popen | None = None
        self.info: dict[str, str] = {}

    def start(self) -> dict[str, str]:
        self._err = open(self.stderr_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=self._err, text=True,
                                     preexec_fn=_fifo(self.rt_priority) if self.rt_priority else None)
        if self.rt_priority and os.sched_getscheduler(self.proc.pid) != os.SCHED_FIFO:
            log.warning("the emulator runs with normal scheduling (SCHED_FIFO %d not permitted): "
                        "its replies may come late and count as loop jitter", self.rt_priority)
        deadline = time.monotonic() + EMULATOR_START_S
        assert self.proc.stdout is not None
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            key, _, value = line.strip().partition(" ")
            if key == "ready":
                return self.info
            self.info[key] = value
        self.stop()
        err = self.stderr_path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        raise RunnerError(f"the emulator did not start: {err[-1] if err else 'no output'} "
                          f"(command: {' '.join(self.cmd)})")

    def cpu_s(self) -> float | None:
        """CPU seconds (user + system) the running emulator has used so far; None when unknown."""
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (AttributeError, OSError, ValueError, IndexError):
            return None

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if getattr(self, "_err", None) is not None:
            self._err.close()


def _fifo(priority: int):
    """A preexec_fn that puts the child under SCHED_FIFO at priority, if permitted."""

    def apply() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError:
            pass  # the parent sees the policy and warns

    return apply


def run_stack_process(args: Sequence[str], timeout: float) -> dict[str, Any]:
    """Run `python -m amos run ... --json` and return its summary."""
    cmd = [sys.executable, "-m", "amos", "run", *map(str, args), "--json"]
    log.info("stack: %s", " ".join(cmd))
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise RunnerError(f"the stack did not finish within {timeout:.0f} s") from None
    try:
        return json.loads(proc.stdout)
    except json.JSONDecodeError:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RunnerError(f"the stack failed (exit {proc.returncode}): {tail}") from None


# -- capture -----------------------------------------------------------------------------------


def read_truth(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a line cut off when the emulator stopped
    return out


def observation_from(capture: Any, truth: list[dict[str, Any]], summary: dict[str, Any]):
    """An assertions.Observation from the stack's capture and the emulator's truth."""
    from hil.assertions import Observation

    sensors = capture.topic("/mboard/sensors")
    steps_total = int(summary.get("steps") or (sensors[-1].message["step"] + 1 if sensors else 0))
    foot = np.ones((steps_total, 6))
    current = np.zeros(steps_total)
    have = np.zeros(steps_total, dtype=bool)
    for m in sensors:
        s = int(m.message["step"])
        if 0 <= s < steps_total:
            foot[s] = m.message["foot"]
            current[s] = m.message["current_A"]
            have[s] = True
    # a step without a reply (fault) keeps the previous reading
    for s in range(1, steps_total):
        if not have[s] and have[s - 1]:
            foot[s], current[s], have[s] = foot[s - 1], current[s - 1], True
    decisions = tuple(
        (int(m.message["step"]), str(m.message["gait"]), float(m.message["c"]))
        for m in capture.topic("/gait/decision")
    )
    x = None
    if truth:
        xs = np.array([t["x_m"] for t in truth], dtype=np.float64)
        # The state after the motor frame of stack step s (the emulator's frame count s + 1): in
        # lockstep that is the emulator's step s + 1; in real time the emulator steps on its own clock.
        frames = np.array([t.get("frames", t["step"]) for t in truth], dtype=np.float64)
        last = np.flatnonzero(np.diff(np.append(frames, np.inf)) > 0)  # the last row of each frame count
        x = np.interp(np.arange(steps_total) + 1, frames[last], xs[last])
    return Observation(foot=foot, current_A=current, decisions=decisions, summary=summary, x_m=x)


def truth_offset_ns(stack_capture: Any, truth: list[dict[str, Any]]) -> int:
    """What to add to the truth's times (emulator seconds since its start) to put them on the stack's clock.

    Lockstep: 0 (both count control periods from 0). Real time: the stack logs
    wall-clock times; the truth row that first shows frame k + 1 belongs to
    stack step k, and the median difference of their times is the offset.
    """
    steps = {int(m.message["step"]): m.log_time_ns for m in stack_capture.topic("/control/neurons")}
    if not steps or not truth or steps.get(0, 0) < 10**15:  # lockstep log times start at 0
        return 0
    first: dict[int, float] = {}
    for t in truth:
        first.setdefault(int(t.get("frames", -1)), float(t["t_s"]))
    diffs = [steps[k] - first[k + 1] * 1e9 for k in steps if k + 1 in first]
    return int(np.median(diffs)) if diffs else 0


def merge_capture(stack_capture: Any, out: Path, truth: list[dict[str, Any]], checks: dict[str, Any],
                  metadata: dict[str, str]) -> Path:
    """Write the stack's messages, the truth and the checks into one MCAP file."""
    from amos.capture import Recorder

    meta = {}
    for record in stack_capture.metadata.values():
        meta.update(record)
    meta.update(metadata)
    last_ns = max((m.log_time_ns for m in stack_capture.messages), default=0)
    with Recorder(out, meta) as rec:
        for topic, (schema_name, schema) in stack_capture.schemas.items():
            rec.register(topic, schema_name, schema)
        rec.register(_TOPIC_TRUTH, "amos.EmulatorTruth",
                     {"type": "object", "title": "amos.EmulatorTruth",
                      "description": "the emulator's ground truth of one step (never seen by the stack)",
                      "additionalProperties": True})
        rec.register(_TOPIC_ASSERT, "amos.HilAssertions",
                     {"type": "object", "title": "amos.HilAssertions",
                      "description": "the bench's checks of this run", "additionalProperties": True})
        # Truth interleaved by log time, so a cut-off capture still has the truth of the steps it keeps.
        items = [(m.log_time_ns, m.topic, m.message) for m in stack_capture.messages]
        offset = truth_offset_ns(stack_capture, truth)
        items += [(int(round(float(t["t_s"]) * 1e9)) + offset, _TOPIC_TRUTH, t) for t in truth]
        for t_ns, topic, message in sorted(items, key=lambda item: item[0]):
            rec.write(topic, message, t_ns)
        rec.write(_TOPIC_ASSERT, checks, last_ns)
    return out


# -- running -----------------------------------------------------------------------------------


def _run_dir(base: Path, name: str) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for k in range(100):
        path = base / (f"{name}-{stamp}" + (f"-{k}" if k else ""))
        try:
            path.mkdir(parents=True)
            return path
        except FileExistsError:
            continue
    raise RunnerError(f"cannot create a run folder under {base}")


def run_scenario(
    scenario: Scenario | str | Path,
    *,
    port: str | None = None,
    runs_dir: Path = DEFAULT_RUNS,
    model: Path | None = None,
    camera: str | None = None,
    data: Path | None = None,
) -> BenchResult:
    """Run one scenario end to end (see the module docstring) and evaluate it.

    data: the terrain image folder for ``images = "auto"`` (default: see terrain_data).
    """
    from amos.capture import read_capture

    from hil.analysis import plot_gait_diagram
    from hil.assertions import evaluate

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    t0 = time.perf_counter()
    phases: dict[str, float] = {}
    run_dir = _run_dir(Path(runs_dir), scenario.name)
    stack_mcap = run_dir / "stack.mcap"
    emulator = None
    args: list[str] = [
        "--duration", f"{scenario.duration_s:g}", "--clock", scenario.mode,
        "--frame-every", str(scenario.frame_every), "--record", str(stack_mcap),
        "--scenario", scenario.name,
    ]
    if scenario.mode == "realtime":
        args += ["--rt-priority", str(RT_PRIORITY)]
    if scenario.gait_table_path() is not None:
        args += ["--gaits", str(scenario.gait_table_path())]
    try:
        if port is None:
            images = image_source(scenario, data=data)
            if images is not None:
                t = time.perf_counter()
                model = ensure_model(model or default_model(images), images, scenario.camera.image_range)
                phases["model_s"] = time.perf_counter() - t
            t = time.perf_counter()
            emulator = Emulator(scenario, run_dir, images, rt_priority=EMULATOR_RT_PRIORITY)
            info = emulator.start()
            phases["emulator_start_s"] = time.perf_counter() - t
            args += ["--port", info.get("link", str(emulator.link))]
            if images is not None:
                # Lockstep: a snapshot of the state the emulator waits in (the same frame on every run);
                # real time: the MJPEG stream at its frame rate, as a real camera delivers frames.
                source = info.get("snapshot") if scenario.mode == "lockstep" else None
                args += ["--camera", source or info["camera"], "--model", str(model)]
        else:
            args += ["--port", port]
            if camera is not None:
                model = model or default_model(terrain_data(data))
                if not Path(model).is_file():
                    raise RunnerError(f"no terrain model at {model}: train one with `amos vision train` "
                                      "or give --model")
                args += ["--camera", camera, "--model", str(model)]
        budget = scenario.duration_s * (1.5 if scenario.mode == "realtime" else 1.0) + 300
        t = time.perf_counter()
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        summary = run_stack_process(args, timeout=budget)
        phases["stack_process_s"] = time.perf_counter() - t
        phases["stack_run_s"] = float(summary.get("wall_s") or 0.0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the stack and its classifier process
        phases["stack_cpu_s"] = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
    finally:
        if emulator is not None:
            cpu = emulator.cpu_s()
            if cpu is not None:
                phases["emulator_cpu_s"] = cpu
            emulator.stop()
    for warning in summary.get("warnings", ()):
        if "real-time priority" in warning:
            log.warning("%s", warning)
    t = time.perf_counter()
    truth = read_truth(emulator.truth) if emulator is not None else []
    if not stack_mcap.is_file():
        raise RunnerError(f"the stack wrote no capture at {stack_mcap}")
    stack_capture = read_capture(stack_mcap)
    obs = observation_from(stack_capture, truth, summary)
    evaluation = evaluate(scenario, obs)
    if scenario.expect.adaptive_saving_min is not None:  # walks the fixed gaits too (hil.compare)
        from hil.compare import with_saving_check

        evaluation = with_saving_check(evaluation, scenario, obs, port=port, runs_dir=run_dir, model=model, data=data)
    result_stub = {
        "passed": evaluation.passed,
        "checks": [{"name": c.name, "passed": c.passed, "detail": c.detail} for c in evaluation.checks],
        "segments": [s.to_dict() for s in evaluation.segments],
        "transitions": [t.to_dict() for t in evaluation.transitions],
    }
    capture = merge_capture(stack_capture, run_dir / "capture.mcap", truth, result_stub,
                            {"hil_scenario": scenario.name, "hil_passed": str(evaluation.passed).lower(),
                             # the scenario's text, so that `amos-hil replay` can check the capture alone
                             "scenario_toml": scenario.path.read_text(encoding="utf-8") if scenario.path else ""})
    stack_mcap.unlink()
    segments = [(s.start_s, s.terrain) for s in evaluation.segments if s.start_s is not None]
    events = [(t.at_s, f"→{t.to_gait}") for t in evaluation.transitions]
    diagram = plot_gait_diagram(evaluation.analysis.contact, run_dir / "gait.png",
                                title=f"{scenario.name}: {scenario.description}", segments=segments,
                                cycles=evaluation.analysis.cycles, events=events)
    phases["check_s"] = time.perf_counter() - t
    return BenchResult(scenario, evaluation, summary, run_dir, capture, diagram, time.perf_counter() - t0,
                       {k: round(v, 3) for k, v in phases.items()})


def format_table(result: BenchResult) -> str:
    """The human-readable report of a run."""
    ev = result.evaluation
    lines = [f"{result.scenario.name}: {'PASSED' if ev.passed else 'FAILED'} "
             f"(outcome {ev.outcome}, {result.summary.get('steps')} steps, {result.wall_s:.1f} s)", ""]
    lines.append(f"{'segment':<10} {'expected':<9} {'observed':<11} {'duty':>5} {'J/m':>8} {'from s':>7} {'to s':>7}")
    for s in ev.segments:
        def f(v: Any, fmt: str) -> str:
            return format(v, fmt) if isinstance(v, (int, float)) else "-"
        lines.append(f"{s.terrain:<10} {s.expected_gait or '-':<9} {s.observed_gait:<11} {f(s.duty_factor, '5.2f'):>5} "
                     f"{f(s.energy_J_per_m, '8.1f'):>8} {f(s.start_s, '7.1f'):>7} {f(s.stop_s, '7.1f'):>7}")
    if ev.transitions:
        lines += ["", f"{'switch at s':>11}  {'from':<9} {'to':<9} {'cycles after boundary':>21} "
                      f"{'after switch (new/old gait cycles)':>34}"]
        for t in ev.transitions:
            lat = "-" if t.latency_cycles is None else f"{t.latency_cycles:.2f}"
            st = "-" if t.settle_cycles is None else f"{t.settle_cycles:.2f}"
            old = "-" if t.settle_cycles_old is None else f"{t.settle_cycles_old:.2f}"
            lines.append(f"{t.at_s:>11.1f}  {t.from_gait:<9} {t.to_gait:<9} {lat:>21} {st + ' / ' + old:>34}")
    if ev.loop.get("period_ms") is not None:
        lines += ["", f"loop period {ev.loop['period_ms']:.2f} ms, jitter p99 {ev.loop['jitter_p99_ms']:.2f} ms"]
        lines += [f"  warning: {w}" for w in result.summary.get("warnings", ()) if "real-time priority" in w]
    lines += ["", "checks:"]
    lines += [f"  {'ok  ' if c.passed else 'FAIL'} {c.name}: {c.detail}" for c in ev.checks]
    lines += ["", f"capture       {result.capture}", f"gait diagram  {result.diagram}"]
    return "\n".join(lines)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="run a scenario against the emulator or a real robot")
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="scenario TOML (hil/scenarios/*.toml)")
    p.add_argument("--port", help="real robot's serial port; default: start the emulator")
    p.add_argument("--camera", help="with --port: the robot's camera source for the stack")
    p.add_argument("--model", type=Path,
                   help="terrain model (default models/bench-<image source>.npz, trained if missing)")
    p.add_argument("--data", type=Path,
                   help=f"terrain image folder <class>/<image> (default ${DATA_ENV}, else ../shared/data/terrain; "
                        "missing: generated textures)")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help="folder for run captures (default runs/)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    result = run_scenario(args.scenario, port=args.port, runs_dir=args.runs, model=args.model, camera=args.camera,
                          data=args.data)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(format_table(result))
    if not result.passed:
        for c in result.evaluation.failures:
            print(f"amos-hil: {result.scenario.name} failed: {c.name}: {c.detail}", file=sys.stderr)
    return 0 if result.passed else 1
