"""The online stack: camera → classifier → gait selector → controller @ 26.8 Hz → MBoard link.

``run_stack(config)`` opens everything, runs the control loop on the run's
clock and returns a ``RunSummary``. Each step: take the vision results that
are ready (lockstep: ask for a frame every k steps and wait for it), let the
selector switch the gait, step the controller, exchange one motor frame and
one sensor reply with the board, record it all.

Stops: the duration is reached (exit 0); ``stop`` is set, e.g. by SIGINT
(130); the link fails — a closed port at once, timeouts or corrupt replies
after ``max_link_failures`` in a row (2). Whatever the reason, one standing
posture is sent if the port still takes it, then nothing more. Vision
failures never stop the legs: the last gait is kept and reported.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import logging
import platform
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

import amos
from amos.camera import CameraFrame, open_camera
from amos.capture import TOPICS, Recorder
from amos.capture.live import LiveView, parse_live_address
from amos.control import CONTROL_PERIOD_S, MOTOR_NAMES, Controller, ControlOutput
from amos.gait import GaitDecision, GaitSelector, load_gait_table
from amos.mboard import MBoardError, MBoardLink, SensorReading
from amos.runtime.classifier import Classifier, ProcessClassifier, VisionResult, VisionWorker
from amos.runtime.clock import LockstepClock, RealtimeClock
from amos.runtime.config import EXIT_INTERRUPTED, EXIT_OK, EXIT_SAFETY_STOP, RunConfig, RunSummary
from amos.runtime.safety import LinkWatchdog, standing_posture
from amos.runtime.sched import loop_scheduling

log = logging.getLogger(__name__)

#: At most this many distinct warnings are kept in the summary (all go to /run/events).
MAX_WARNINGS = 20


def _file_digest(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def run_metadata(config: RunConfig, table_source: str) -> dict[str, str]:
    """The capture's metadata: scenario, versions, model, gait table and run settings."""
    import cv2
    import mcap

    meta = {
        "scenario": config.scenario,
        "amos_version": amos.__version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "mcap": getattr(mcap, "__version__", "unknown"),
        "model": str(config.model) if config.model else "none",
        "model_sha256": _file_digest(config.model) if config.model else "",
        "gaits": table_source,
        "clock": config.clock,
        "frame_every": str(config.frame_every),
        "port": config.port,
        "camera": config.camera or "none",
        "walk": config.walk.name.lower(),
        "duration_s": "" if config.duration_s is None else f"{config.duration_s:g}",
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    meta.update(config.metadata)
    return meta


def _neurons(step: int, out: ControlOutput) -> dict[str, Any]:
    return {
        "step": step,
        "c": out.c,
        "walk": out.walk.name.lower(),
        "cpg": out.cpg.tolist(),
        "pcpg": out.pcpg.tolist(),
        "psn": out.psn.tolist(),
        "premotor": dataclasses.asdict(out.premotor),
    }


def _commands(step: int, out: ControlOutput) -> dict[str, Any]:
    return {"step": step, "c": out.c, "commands": dict(zip(MOTOR_NAMES, out.commands.tolist()))}


def _sensors(step: int, r: SensorReading) -> dict[str, Any]:
    return {
        "step": step,
        "foot": r.foot.tolist(),
        "ir": r.ir.tolist(),
        "ultrasonic": r.ultrasonic.tolist(),
        "ldr": r.ldr.tolist(),
        "inclinometer": r.inclinometer.tolist(),
        "current_A": float(r.current_A),
    }


class _Run:
    """State of one run; ``run_stack`` builds it, runs ``loop`` and returns ``summary``."""

    def __init__(self, config: RunConfig, selector: GaitSelector, stop: threading.Event) -> None:
        self.config = config
        self.selector = selector
        self.recorder: Recorder | None = None
        self.live: LiveView | None = None
        self.stop = stop
        self.clock = LockstepClock() if config.clock == "lockstep" else RealtimeClock()
        self.controller = Controller(c=selector.c, walk=config.walk)
        self.watchdog = LinkWatchdog(config.max_link_failures)
        self.link: MBoardLink | None = None
        self.worker: VisionWorker | None = None
        self.step = 0
        self.t_ns = 0
        self.tx = bytearray()
        self.rx = bytearray()
        self.switches: list[dict[str, Any]] = []
        self.warnings: list[str] = []
        self.frames = 0
        self.classifications = 0
        self.vision_errors = 0
        self.vision_problem: str | None = None
        self.camera_ended = False
        self.pending = False
        self.silent = False
        self.last_result = time.perf_counter()

    # -- recording -------------------------------------------------------------------------

    def write(self, topic: str, message: dict[str, Any], t_ns: int | None = None) -> None:
        t_ns = self.t_ns if t_ns is None else t_ns
        if self.recorder is not None:
            self.recorder.write(topic, message, t_ns)
        if self.live is not None:
            self.live.write(topic, message, t_ns)

    def event(self, source: str, level: str, message: str) -> None:
        getattr(log, level)("%s: %s", source, message)
        if level != "info" and len(self.warnings) < MAX_WARNINGS and message not in self.warnings:
            self.warnings.append(message)
        self.write("/run/events", {"step": self.step, "source": source, "level": level, "message": message})

    def on_bytes(self, direction: str, data: bytes) -> None:
        (self.tx if direction == "tx" else self.rx).extend(data)

    def flush_bytes(self) -> None:
        for topic, buf in (("/mboard/tx", self.tx), ("/mboard/rx", self.rx)):
            if buf:
                self.write(topic, {"step": self.step, "length": len(buf), "hex": buf.hex()})
                buf.clear()

    def on_frame(self, frame: CameraFrame, log_time_ns: int) -> None:
        """Called in the vision worker for every frame read."""
        if self.recorder is not None:
            self.recorder.write_image("/camera/image", frame.jpeg_bytes(), log_time_ns)
        if self.live is not None:
            self.live.write_image("/camera/image", frame.jpeg_bytes(), log_time_ns)

    # -- vision ------------------------------------------------------------------------------

    def start_vision(self, classifier: Classifier | None) -> None:
        camera = open_camera(self.config.camera)
        self.worker = VisionWorker(
            camera,
            classifier,
            free_running=not self.clock.lockstep,
            log_time_ns=lambda: self.clock.log_time_ns(self.step),
            on_frame=self.on_frame,
        )
        self.worker.start()
        self.last_result = time.perf_counter()

    def vision(self) -> None:
        if self.worker is None:
            return
        results = self.worker.poll()
        if self.clock.lockstep:
            if results:
                self.pending = False
            if self.step % self.config.frame_every == 0 and not (self.pending or self.camera_ended):
                self.worker.request(self.step, self.t_ns)
                result = self.worker.wait(self.config.classifier_timeout_s, self.stop)
                self.pending = result is None
                results += [result] if result is not None else []
        for result in results:
            self.take(result)
        waited = time.perf_counter() - self.last_result
        if not self.silent and not self.camera_ended and waited > self.config.classifier_timeout_s:
            self.silent = True
            self.vision_problem = f"no classification for {waited:.1f} s"
            self.event("vision", "warning", f"classifier silent for {waited:.1f} s; keeping gait {self.selector.gait} (c={self.selector.c:g})")

    def take(self, result: VisionResult) -> None:
        self.last_result = time.perf_counter()
        if self.silent:
            self.silent = False
            self.event("vision", "info", "classifier answers again")
        if result.ended:
            self.camera_ended = True
            self.event("camera", "warning", f"camera ended after {self.frames} frame(s); keeping gait {self.selector.gait} (c={self.selector.c:g})")
            return
        self.frames = max(self.frames, result.frame + 1)
        if result.error is not None:
            self.vision_errors += 1
            self.vision_problem = result.error
            self.event("vision", "warning", f"frame {result.frame}: {result.error}; keeping gait {self.selector.gait} (c={self.selector.c:g})")
            return
        cls = result.classification
        if cls is None:
            return
        self.classifications += 1
        self.write(
            "/vision/classification",
            {
                "step": self.step,
                "frame": result.frame,
                "terrain": cls.terrain,
                "group": cls.group,
                "confidence": float(cls.confidence),
                "latency_ms": float(cls.latency_ms),
                "probabilities": {k: float(v) for k, v in cls.probabilities.items()},
            },
            result.log_time_ns,
        )
        decision = self.selector.update(cls)
        if decision is not None:
            self.switch(decision, result)

    def switch(self, decision: GaitDecision, result: VisionResult) -> None:
        """Record a switch; the summary also gets how long the result waited to be applied."""
        record = decision.to_dict() | {"step": self.step}
        self.write("/gait/decision", record)
        age_ms = (time.perf_counter() - result.done_at) * 1e3
        self.switches.append(record | {"frame": result.frame, "result_age_ms": age_ms})

    # -- the loop ---------------------------------------------------------------------------

    def loop(self) -> tuple[int, str]:
        config = self.config
        n_steps = None if config.duration_s is None else max(1, round(config.duration_s / CONTROL_PERIOD_S))
        table = self.selector.table
        self.write(
            "/gait/decision",
            GaitDecision(
                table.default_group, table.default_group, table.default_c, table.default_c,
                self.selector.gait, "", 0.0, 0, f"start: default group {table.default_group} of {table.source}",
            ).to_dict()
            | {"step": 0},
            self.clock.log_time_ns(0),
        )
        while True:
            if self.stop.is_set():
                return EXIT_INTERRUPTED, "interrupted"
            if n_steps is not None and self.step >= n_steps:
                return EXIT_OK, f"duration reached ({n_steps} steps)"
            self.clock.wait_for_step(self.step)
            self.t_ns = self.clock.log_time_ns(self.step)
            self.vision()
            self.controller.c = self.selector.c
            out = self.controller.step()
            self.write("/control/neurons", _neurons(self.step, out))
            self.write("/control/commands", _commands(self.step, out))
            try:
                reading = self.link.exchange(out.commands)
            except MBoardError as exc:
                self.flush_bytes()
                reason = self.watchdog.failed(exc)
                self.write(
                    "/mboard/errors",
                    {"step": self.step, "kind": type(exc).__name__, "message": str(exc), "consecutive": self.watchdog.consecutive},
                )
                self.event("link", "warning", f"step {self.step}: {type(exc).__name__}: {exc}")
                if reason is not None:
                    self.step += 1
                    self.event("safety", "error", f"safety stop: {reason}")
                    return EXIT_SAFETY_STOP, f"safety stop: {reason}"
            else:
                self.watchdog.ok()
                self.flush_bytes()
                self.write("/mboard/sensors", _sensors(self.step, reading))
            self.step += 1

    def stand(self) -> None:
        """Send the standing posture once, if the port still takes it."""
        try:
            self.link.write_motors(standing_posture())
            self.event("safety", "info", "standing posture sent; no more motor frames")
        except MBoardError as exc:
            self.event("safety", "error", f"could not send the standing posture: {type(exc).__name__}: {exc}")
        self.flush_bytes()


def run_stack(
    config: RunConfig,
    *,
    classifier: Classifier | None = None,
    recorder: Recorder | None = None,
    stop: threading.Event | None = None,
) -> RunSummary:
    """Run the online stack; returns why and how it ended.

    classifier: an object with ``classify(frame)`` run in the worker thread,
    instead of ``config.model`` classified in a child process.
    recorder: an open Recorder to record into (the caller closes it; the
    stack's TOPICS are registered on it) instead of ``config.record``.
    stop: set it (from any thread or a signal handler) to end the run.
    Raises AmosError subclasses when something cannot be opened.
    """
    stop = stop or threading.Event()
    started = time.perf_counter()
    table = load_gait_table(config.gaits)
    selector = GaitSelector(table, config.confidence_threshold, config.hysteresis_frames)
    with contextlib.ExitStack() as stack:
        if classifier is None and config.model is not None:
            process = ProcessClassifier(config.model)
            stack.callback(process.close)
            classifier = process
        run = _Run(config, selector, stop)
        problems = stack.enter_context(loop_scheduling(not run.clock.lockstep, config.rt_priority))
        link = stack.enter_context(MBoardLink(config.port, timeout=config.link_timeout_s, on_bytes=run.on_bytes))
        run.link = link
        if recorder is None and config.record is not None:
            recorder = stack.enter_context(Recorder(config.record, run_metadata(config, table.source)))
        if recorder is not None:
            recorder.register_all(TOPICS)
            run.recorder = recorder
        if config.live is not None:
            run.live = stack.enter_context(LiveView(parse_live_address(config.live)))
            run.live.register_all(TOPICS)
        for problem in problems:
            run.event("run", "warning", problem)
        if config.camera is not None:
            run.start_vision(classifier)
            stack.callback(run.worker.stop)
        loop_started = time.perf_counter()
        try:
            exit_code, reason = run.loop()
        finally:
            run.stand()
        loop_s = time.perf_counter() - loop_started
        timing = run.clock.timing()
        summary = RunSummary(
            exit_code=exit_code,
            stop_reason=reason,
            clock=config.clock,
            steps=run.step,
            log_duration_s=run.step * CONTROL_PERIOD_S if run.clock.lockstep else loop_s,
            wall_s=time.perf_counter() - started,
            c=selector.c,
            group=selector.group,
            gait=selector.gait,
            gait_switches=tuple(run.switches),
            camera_frames=run.frames,
            classifications=run.classifications,
            vision_errors=run.vision_errors,
            vision_problem=run.vision_problem,
            link_failures=run.watchdog.total,
            link=dataclasses.asdict(link.counters),
            timing=timing.to_dict() if timing else None,
            capture=str(recorder.path) if recorder is not None else None,
            capture_messages=recorder.stats.messages + 1 if recorder is not None else 0,  # + summary
            warnings=tuple(run.warnings),
        )
        run.write("/run/summary", summary.to_dict())
    return summary
