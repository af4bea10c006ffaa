"""The online stack: camera → classifier → gait selector → controller @ 26.8 Hz → MBoard link.

``run_stack(config)`` opens everything, runs the control loop on the run's
clock and returns a ``RunSummary``. Each step: take the vision results that
are ready (lockstep: ask for a frame every k steps, apply each frame's result
L steps after it, waiting for it then if need be), let the
selector switch the gait, step the controller, send one motor frame (with
its sensor request), and while the board answers compute the next step's
output if nothing can change it; then read the sensor reply. All recorded.

Computing ahead: the controller never reads the replies (only the watchdog
and the capture do), so step k + 1's output may be computed between step k's
frame and its reply, which in lockstep is while the emulator computes step
k: that much less of each step waits on the other process. It is computed
ahead only if step k + 1's vision cannot change c (``VisionFeed.keeps_gait``:
in lockstep no result is due then); the frame request of step k + 1 still
comes after reply k, as the emulator's picture is its state when it is
taken. Nothing of step k + 1 is recorded or sent before reply k is in and no
stop was found; a stop then (link failures, the stop flag, the capture)
drops the output computed ahead. Real time has the same loop: with a camera
a result ready before step k + 1 starts is applied at that step, so nothing
is computed ahead (the step waits for its deadline anyway); without one the
output is computed in the reply's line time instead of after the deadline.

The loop is ``control_step(parts, step, ahead, meanwhile)`` over
``RunParts``, the run's opened pieces; the step number and the output
computed ahead are all the loop itself carries.

Stops: the duration is reached (exit 0); ``stop`` is set, e.g. by a signal
(128 + its number, 130 for SIGINT); the link fails — a closed port at once,
timeouts or corrupt replies after ``max_link_failures`` in a row (3); the
capture cannot be written, e.g. the disk is full (4). Whatever the reason,
one standing posture is sent if the port still takes it, then nothing more.
Vision failures never stop the legs: the last gait is kept and reported.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import logging
import platform
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amos.camera import open_recovering
from amos.capture import CaptureError, CaptureLogHandler, CommandsRecord, NeuronsRecord, Recorder, SensorsRecord, StopReason
from amos.capture.records import (COMMANDS_TOPIC, DECISION_TOPIC, ERRORS_TOPIC, NEURONS_TOPIC, SENSORS_TOPIC,
                                  SUMMARY_TOPIC)
from amos.capture.live import LiveView, parse_live_address
from amos.control import CONTROL_PERIOD_S, ControlOutput, Controller
from amos.gait import GaitDecision, GaitSelector, load_gait_table
from amos.mboard import MBoardError, MBoardLink
from amos.runtime.classifier import Classifier, ProcessClassifier, VisionWorker
from amos.runtime.clock import LockstepClock, RealtimeClock
from amos.runtime.config import (
    EXIT_CAPTURE_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SAFETY_STOP,
    EXIT_SIGNAL_BASE,
    RunConfig,
    RunSummary,
)
from amos.runtime.pacing import PacedLockstepClock, wait_for_live_client
from amos.runtime.recording import MAX_WARNINGS, RunRecorder
from amos.runtime.safety import LinkWatchdog, standing_posture
from amos.runtime.sched import (
    LoopTuning,
    classifier_placement,
    collector_out_of_loop,
    loop_cores,
    loop_scheduling,
    move_off_loop_core,
)
from amos.runtime.signals import loop_running, signal_of
from amos.runtime.vision_feed import VisionFeed
from amos.version import build_info

log = logging.getLogger(__name__)

__all__ = ["MAX_WARNINGS", "RunParts", "Stop", "control_step", "run_metadata", "run_stack"]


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
        **build_info(),  # amos_version, amos_commit
        "python": platform.python_version(),
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "mcap": getattr(mcap, "__version__", "unknown"),
        "model": str(config.model) if config.model else "none",
        "model_sha256": _file_digest(config.model) if config.model else "",
        "gaits": table_source,
        "clock": config.clock,
        "frame_every": str(config.frame_every),
        "classifier_latency_steps": str(config.classifier_latency_steps),
        "port": config.port,
        "camera": config.camera or "none",
        "walk": config.walk.name.lower(),
        "duration_s": "" if config.duration_s is None else f"{config.duration_s:g}",
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    meta.update(config.metadata)
    return meta


@dataclass(frozen=True)
class Stop:
    """Why the loop ended: exit code, why (enum) and in words, the signal's name if one."""

    exit_code: int
    stop: StopReason
    reason: str
    signal: str | None = None


@dataclass(frozen=True)
class RunParts:
    """A run's opened pieces; ``control_step`` steps them, the loop only counts steps."""

    config: RunConfig
    clock: LockstepClock | RealtimeClock
    controller: Controller
    selector: GaitSelector
    watchdog: LinkWatchdog
    link: MBoardLink
    rec: RunRecorder
    vision: VisionFeed
    stop: threading.Event


def interrupted(stop: threading.Event) -> Stop:
    """The stop for a set ``stop`` flag: by signal N exit 128 + N, else as SIGINT."""
    signum = signal_of(stop)
    if signum is None or signum == signal.SIGINT:
        return Stop(EXIT_INTERRUPTED, StopReason.INTERRUPTED, "interrupted", signal.SIGINT.name if signum else None)
    name = signal.Signals(signum).name
    return Stop(EXIT_SIGNAL_BASE + signum, StopReason.SIGNAL, f"stopped by {name}", name)


def pending_stop(parts: RunParts, step: int, n_steps: int | None) -> Stop | None:
    """A reason to end before ``step``: capture failed, stop flag set, duration reached."""
    if parts.rec.failed is not None:
        return Stop(EXIT_CAPTURE_FAILED, _capture_stop(parts.rec.failed), f"capture failed: {parts.rec.failed}")
    if parts.stop.is_set():
        return interrupted(parts.stop)
    if n_steps is not None and step >= n_steps:
        return Stop(EXIT_OK, StopReason.COMPLETED, f"duration reached ({n_steps} steps)")
    return None


def control_step(
    parts: RunParts,
    step: int,
    ahead: ControlOutput | None = None,
    meanwhile: Callable[[int], ControlOutput | None] | None = None,
) -> tuple[Stop | None, ControlOutput | None]:
    """Step ``step``: wait for its start, vision, its output (``ahead`` if computed already), send, reply, recorded.

    ``meanwhile(step + 1)`` runs between the motor frame and its reply, while
    the board answers; what it returns (the next step's output, or None) is
    returned with the stop, if any. It must not record or send anything.
    """
    parts.clock.wait_for_step(step)
    rec = parts.rec
    rec.at(step, parts.clock.log_time_ns(step))
    parts.vision.poll(step, parts.stop)
    out = ahead if ahead is not None else _output(parts)
    if rec.recording:  # no messages built for nobody; records are encoded as they are (amos.capture.encode_message)
        rec.write(NEURONS_TOPIC, NeuronsRecord.of(step, out))
        rec.write(COMMANDS_TOPIC, CommandsRecord.of(step, out))
    try:
        parts.link.send(out.commands)
    except MBoardError as exc:
        return _link_failed(parts, step, exc), None
    following = meanwhile(step + 1) if meanwhile is not None else None
    try:
        reading = parts.link.receive()
    except MBoardError as exc:
        return _link_failed(parts, step, exc), following
    parts.watchdog.ok()
    rec.flush_bytes()
    if rec.recording:
        rec.write(SENSORS_TOPIC, SensorsRecord.of(step, reading))
    return None, following


def _output(parts: RunParts) -> ControlOutput:
    """The controller's next step with the selector's current c."""
    parts.controller.c = parts.selector.c
    return parts.controller.step()


def _link_failed(parts: RunParts, step: int, exc: MBoardError) -> Stop | None:
    rec = parts.rec
    rec.flush_bytes()
    reason = parts.watchdog.failed(exc)
    rec.write(
        ERRORS_TOPIC,
        {"step": step, "kind": type(exc).__name__, "message": str(exc), "consecutive": parts.watchdog.consecutive},
    )
    rec.event("link", "warning", f"step {step}: {type(exc).__name__}: {exc}")
    if reason is None:
        return None
    rec.at(step + 1, rec.t_ns)
    rec.event("safety", "error", f"safety stop: {reason}")
    return Stop(EXIT_SAFETY_STOP, parts.watchdog.stop or StopReason.LINK_FAILURES, f"safety stop: {reason}")


def run_loop(parts: RunParts, tuning: LoopTuning) -> tuple[Stop, int]:
    """Step until a stop; returns it and the number of steps taken (the collector kept out, per ``tuning``)."""
    config = parts.config
    n_steps = None if config.duration_s is None else max(1, round(config.duration_s / CONTROL_PERIOD_S))
    table = parts.selector.table
    parts.rec.write(
        DECISION_TOPIC,
        GaitDecision(
            table.default_group, table.default_group, table.default_c, table.default_c,
            parts.selector.gait, "", 0.0, 0, f"start: default group {table.default_group} of {table.source}",
        ).to_dict()
        | {"step": 0},
        parts.clock.log_time_ns(0),
    )
    step, ahead = 0, None
    with collector_out_of_loop(tuning) as idle:

        def meanwhile(following: int) -> ControlOutput | None:
            """While the board answers: the collector's turn, and the next step's output if nothing can change it."""
            idle(following)
            if (n_steps is not None and following >= n_steps) or parts.stop.is_set():
                return None
            return _output(parts) if parts.vision.keeps_gait(following) else None

        while (stop := pending_stop(parts, step, n_steps)) is None:
            stop, ahead = control_step(parts, step, ahead, meanwhile)
            step += 1
            if stop is not None:
                break
    return stop, step


def stand(parts: RunParts, steps: int) -> None:
    """Send the standing posture once, if the port still takes it."""
    rec = parts.rec
    rec.at(steps, rec.t_ns)
    try:
        parts.link.write_motors(standing_posture())
        rec.event("safety", "info", "standing posture sent; no more motor frames")
    except MBoardError as exc:
        rec.event("safety", "error", f"could not send the standing posture: {type(exc).__name__}: {exc}")
    rec.flush_bytes()


def _start_vision(parts: RunParts, classifier: Classifier | None, tuning: LoopTuning) -> VisionWorker:
    clock, rec = parts.clock, parts.rec
    worker = VisionWorker(
        open_recovering(parts.config.camera),
        classifier,
        free_running=not clock.lockstep,
        log_time_ns=lambda: clock.log_time_ns(rec.step),
        on_frame=rec.on_frame,
    )
    parts.vision.worker = worker
    worker.start()
    if not clock.lockstep:
        move_off_loop_core(tuning, worker.native_id)
    parts.vision.tally.last_result = time.perf_counter()
    return worker


def _summary(parts: RunParts, stop: Stop, steps: int, times: tuple[float, float],
             classifier: Classifier | None) -> RunSummary:
    """The run's summary; ``times`` are perf_counter at the call's and the loop's start."""
    started, loop_started = times
    config, clock, tally, capture = parts.config, parts.clock, parts.vision.tally, parts.rec.capture
    timing = clock.timing()
    return RunSummary(
        exit_code=stop.exit_code,
        stop=stop.stop,
        stop_reason=stop.reason,
        clock=config.clock,
        steps=steps,
        log_duration_s=steps * CONTROL_PERIOD_S if clock.lockstep else time.perf_counter() - loop_started,
        wall_s=time.perf_counter() - started,
        c=parts.selector.c,
        group=parts.selector.group,
        gait=parts.selector.gait,
        gait_switches=tuple(tally.switches),
        camera_frames=max(tally.frames, parts.vision.worker.frames_read if parts.vision.worker else 0),
        classifications=tally.classifications,
        vision_errors=tally.errors,
        vision_problem=tally.problem,
        link_failures=parts.watchdog.total,
        link=dataclasses.asdict(parts.link.counters),
        timing=timing.to_dict() if timing else None,
        capture=str(capture.path) if capture is not None else None,
        capture_messages=parts.rec.messages() + 1 if capture is not None else 0,  # + summary
        warnings=tuple(parts.rec.warnings),
        signal=stop.signal,
        vision_dropped=dict(tally.dropped),
        classifier_restarts=getattr(classifier, "restarts", 0),
        classifier_deaths=tuple(getattr(classifier, "deaths", ())),
        capture_error=str(parts.rec.failed) if parts.rec.failed is not None else None,
        live=dataclasses.asdict(parts.rec.live.stats) if parts.rec.live is not None else None,
        camera_losses=tally.camera_losses,
        camera_recoveries=tally.camera_recoveries,
        vision_gap_s=parts.vision.vision_gap_s(parts.rec.t_ns) if config.camera is not None else None,
    )


def _close_capture(recorder: Recorder, rec: RunRecorder) -> None:
    """Close a capture the stack opened; a failure (disk full) is kept in ``rec.failed``."""
    try:
        recorder.close()
    except CaptureError as exc:
        log.info("capture could not be closed: %s", exc)
        rec.failed = rec.failed or exc


def _capture_failed(summary: RunSummary, rec: RunRecorder) -> RunSummary:
    """The summary once the capture is closed: a failure found on closing is the run's exit."""
    if rec.failed is None or summary.capture_error is not None:
        return summary
    return dataclasses.replace(summary, exit_code=EXIT_CAPTURE_FAILED, stop=_capture_stop(rec.failed),
                               stop_reason=f"capture failed: {rec.failed}", capture_error=str(rec.failed))


def _capture_stop(error: CaptureError) -> StopReason:
    """DISK_FULL or CAPTURE_ERROR, as the write error says."""
    return getattr(error, "stop", StopReason.CAPTURE_ERROR)


def run_stack(
    config: RunConfig,
    *,
    classifier: Classifier | None = None,
    recorder: Recorder | None = None,
    stop: threading.Event | None = None,
    tuning: LoopTuning | None = None,
    on_live: Callable[[LiveView], None] | None = None,
) -> RunSummary:
    """Run the online stack; returns why and how it ended.

    classifier: an object with ``classify(frame)`` run in the worker thread,
    instead of ``config.model`` classified in a child process.
    recorder: an open Recorder to record into (the caller closes it; the
    stack's TOPICS are registered on it) instead of ``config.record``.
    stop: set it (from any thread or a signal handler) to end the run; a
    ``signals.StopEvent`` also says which signal set it.
    tuning: what keeps a real-time loop steady (default: all of it; the
    classifier niced and the cores split in real time only).
    on_live: called with the live view once it serves (``--live``; the CLI prints its URL).
    Raises AmosError subclasses when something cannot be opened.
    """
    stop = stop or threading.Event()
    tuning = tuning or LoopTuning()
    realtime = config.clock == "realtime"
    started = time.perf_counter()
    table = load_gait_table(config.gaits)
    selector = GaitSelector(table, config.confidence_threshold, config.hysteresis_frames)
    with contextlib.ExitStack() as stack:
        if classifier is None and config.model is not None:  # before the loop's SCHED_FIFO and core:
            # a child started after them inherits both (and, CPU-bound at real-time priority, starves the loop)
            place = classifier_placement(tuning) if realtime else None
            classifier = stack.enter_context(contextlib.closing(ProcessClassifier(config.model, on_start=place)))
        if realtime:
            stack.enter_context(loop_cores(tuning))
        parts, problems = _open(stack, config, selector, recorder, stop)
        if on_live is not None and parts.rec.live is not None:
            on_live(parts.rec.live)
        for problem in problems:
            parts.rec.event("run", "warning", problem)
        if config.camera is not None:
            stack.callback(_start_vision(parts, classifier, tuning).stop)
        loop_running(stop)  # a signal from now on stops the loop (standing posture), no longer start-up
        if config.live_wait_s is not None and parts.rec.live is not None:
            wait_for_live_client(parts.rec.live, config.live_wait_s, stop)
        loop_started = time.perf_counter()
        steps = 0
        try:
            result, steps = run_loop(parts, tuning)
        finally:
            stand(parts, steps)
        summary = _summary(parts, result, steps, (started, loop_started), classifier)
        parts.rec.write(SUMMARY_TOPIC, summary.to_dict())
    return _capture_failed(summary, parts.rec)


def _open(stack: contextlib.ExitStack, config: RunConfig, selector: GaitSelector, recorder: Recorder | None,
          stop: threading.Event) -> tuple[RunParts, list[str]]:
    """Open scheduling, link and capture on ``stack``; the run's parts and the scheduling problems."""
    clock = _clock(config, stop)
    problems = stack.enter_context(loop_scheduling(not clock.lockstep, config.rt_priority))
    rec = RunRecorder()
    link = stack.enter_context(MBoardLink(config.port, timeout=config.link_timeout_s, on_bytes=rec.on_bytes,
                                               lockstep=clock.lockstep))
    if recorder is None and config.record is not None:
        recorder = Recorder(config.record, run_metadata(config, selector.table.source))
        stack.callback(_close_capture, recorder, rec)
    if recorder is not None:
        rec.attach(recorder)
        _log_into(stack, CaptureLogHandler(recorder, lambda: clock.log_time_ns(rec.step)))
    if config.live is not None:
        live = stack.enter_context(LiveView(parse_live_address(config.live)))
        rec.attach_live(live)
        _log_into(stack, CaptureLogHandler(live, lambda: clock.log_time_ns(rec.step)))
    feed = VisionFeed(None, selector, rec, lockstep=clock.lockstep, frame_every=config.frame_every,
                      timeout_s=config.classifier_timeout_s, latency_steps=config.classifier_latency_steps)
    controller = Controller(c=selector.c, walk=config.walk)
    parts = RunParts(config, clock, controller, selector, LinkWatchdog(config.max_link_failures), link, rec, feed, stop)
    return parts, problems


def _clock(config: RunConfig, stop: threading.Event) -> LockstepClock | RealtimeClock:
    """The run's clock: real time, lockstep, or lockstep paced (``--pace``)."""
    if config.clock == "realtime":
        return RealtimeClock()
    return LockstepClock() if config.pace is None else PacedLockstepClock(config.pace, stop)


def _log_into(stack: contextlib.ExitStack, handler: logging.Handler) -> None:
    """The stack's log records go to ``handler`` (/log) until the run ends."""
    logging.getLogger("amos").addHandler(handler)
    stack.callback(logging.getLogger("amos").removeHandler, handler)
