"""The loop's side of vision: take the worker's results, count them, let the selector switch.

Real time: every result that is ready is taken, the loop never waits; the
latency is the wall clock's own.
Lockstep: one frame is asked for every ``frame_every`` steps; the loop waits
until the frame is taken, never for its classification then. The result of
the frame taken at step k is applied at step k + ``latency_steps`` exactly (the
classifier latency in control steps, as on the robot, where the classifier is
never waited for): it is held if it is in early, waited for (at most
``classifier_timeout_s``) if it is not. With ``latency_steps`` 0 the loop waits
for each frame's result at the frame's own step. A result given up on (timed
out) stops the requests until some result comes, and is applied when it comes.
Errors and dropped frames keep the last gait; they are counted by kind and
reported as events, never raised.

A lost camera (amos.camera.RecoveringCamera reopens it) is one "camera"
event when it goes and one when it is back; the reads that fail while it is
away are only counted. The longest stretch of log time without a good
result (a frame read and, with a classifier, classified) is the run's
vision gap (``vision_gap_s``).
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

from amos.capture.records import CLASSIFICATION_TOPIC, DECISION_TOPIC
from amos.gait import GaitDecision, GaitSelector
from amos.runtime.classifier import VisionResult, VisionWorker
from amos.runtime.recording import RunRecorder


@dataclass
class VisionTally:
    """What vision did so far; ``last_result`` is perf_counter of the last result."""

    last_result: float
    frames: int = 0
    classifications: int = 0
    errors: int = 0
    problem: str | None = None
    dropped: Counter[str] = field(default_factory=Counter)
    switches: list[dict[str, Any]] = field(default_factory=list)
    camera_ended: bool = False
    pending: bool = False
    silent: bool = False
    camera_losses: int = 0
    camera_recoveries: int = 0
    lost_at_ns: int | None = None
    last_good_ns: int | None = None
    max_gap_ns: int = 0


class VisionFeed:
    """Results of ``worker`` into ``selector``, recorded on ``rec``."""

    def __init__(self, worker: VisionWorker | None, selector: GaitSelector, rec: RunRecorder, *,
                 lockstep: bool, frame_every: int, timeout_s: float, latency_steps: int = 1) -> None:
        self.worker = worker
        self.selector = selector
        self.rec = rec
        self.lockstep = lockstep
        self.frame_every = frame_every
        self.timeout_s = timeout_s
        self.latency_steps = latency_steps
        self.tally = VisionTally(time.perf_counter())
        self._inflight: deque[int] = deque()  # lockstep: steps of the frames whose results are not applied yet
        self._held: dict[int, VisionResult] = {}  # their results in so far, by step
        self._gave_up = False  # lockstep: a request was given up on, its result is taken whenever it comes

    def keeping(self) -> str:
        return f"keeping gait {self.selector.gait} (c={self.selector.c:g})"

    def keeps_gait(self, step: int) -> bool:
        """True if ``poll(step)`` cannot change the selector's c, so step ``step``'s output can be computed now.

        Lockstep: no result is due by ``step`` (with ``latency_steps`` 0 a
        frame step's own result is) and no request was ever given up on (its
        result is taken whenever it comes). Real time: never while there is a
        worker, as each result is taken at the first step after it is ready.
        """
        if self.worker is None:
            return True
        if not self.lockstep or self._gave_up:
            return False
        if self.latency_steps == 0 and step % self.frame_every == 0:
            return False
        return not self._inflight or self._inflight[0] + self.latency_steps > step

    def poll(self, step: int, stop: threading.Event) -> None:
        """Take what is ready (lockstep: ask for this step's frame, apply the results due now)."""
        if self.worker is None:
            return
        if self.tally.last_good_ns is None:  # the gap counts from the loop's first step
            self.tally.last_good_ns = self.rec.t_ns
        for result in self.worker.poll():
            self._arrived(result)
        if self.lockstep:
            self._lockstep(step, stop)
        self._check_silence()

    def _arrived(self, result: VisionResult) -> None:
        """A result from the worker: held until its step is due (lockstep), else taken now."""
        if not self.lockstep:
            self.take(result)
            return
        self.tally.pending = False
        if result.request_step is not None and result.request_step in self._inflight:
            self._held[result.request_step] = result
        else:  # given up on earlier: applied as it comes
            self.take(result)

    def _lockstep(self, step: int, stop: threading.Event) -> None:
        tally, worker = self.tally, self.worker
        if step % self.frame_every == 0 and not (tally.pending or tally.camera_ended) and worker.running:
            worker.request(step, self.rec.t_ns)
            self._inflight.append(step)
            if not worker.wait_taken(step, self.timeout_s, stop):
                if worker.running or stop.is_set():
                    self._give_up()
                    return
                self._inflight.pop()  # the camera ended before this frame: the earlier results still come
        while self._inflight and self._inflight[0] + self.latency_steps <= step:
            due = self._inflight[0]
            while due not in self._held:
                result = worker.wait(self.timeout_s, stop)
                if result is None:
                    self._give_up()
                    return
                self._arrived(result)
            self._inflight.popleft()
            self.take(self._held.pop(due))

    def _give_up(self) -> None:
        """No answer within the timeout: no more requests until one comes; what is in is applied now."""
        self.tally.pending = True
        self._gave_up = True
        self._inflight.clear()
        for due in sorted(self._held):
            self.take(self._held.pop(due))

    def _check_silence(self) -> None:
        tally = self.tally
        waited = time.perf_counter() - tally.last_result
        if not tally.silent and not tally.camera_ended and waited > self.timeout_s:
            tally.silent = True
            if self.worker is not None and self.worker.stage == "camera":
                camera = self.worker.camera_description
                tally.problem = f"{camera} gave no frame for {waited:.1f} s"
                self.rec.event("camera", "warning", f"{camera} silent for {waited:.1f} s; {self.keeping()}")
                return
            tally.problem = f"no classification for {waited:.1f} s"
            self.rec.event("vision", "warning", f"classifier silent for {waited:.1f} s; {self.keeping()}")

    def vision_gap_s(self, end_ns: int) -> float:
        """The longest log time without a good result, from the loop's first step up to ``end_ns``."""
        tally = self.tally
        last = tally.last_good_ns if tally.last_good_ns is not None else end_ns
        return max(tally.max_gap_ns, end_ns - last) / 1e9

    def take(self, result: VisionResult) -> None:
        tally = self.tally
        tally.last_result = time.perf_counter()
        if tally.silent:
            tally.silent = False
            self.rec.event("vision", "info", "vision answers again")
        if result.ended:
            tally.camera_ended = True
            self.rec.event("camera", "warning", f"camera ended after {tally.frames} frame(s); {self.keeping()}")
            return
        tally.frames = max(tally.frames, result.frame + 1)
        if result.error is not None:
            tally.errors += 1
            tally.dropped[result.kind or "classifier error"] += 1
            if result.kind == "camera down":  # counted; the loss was the event
                return
            tally.problem = result.error
            if result.kind == "camera lost":
                tally.camera_losses += 1
                tally.lost_at_ns = result.log_time_ns
                self.rec.event("camera", "warning", f"{result.error}; {self.keeping()}")
                return
            self.rec.event("vision", "warning", f"frame {result.frame}: {result.error}; {self.keeping()}")
            return
        self._good(result)
        if result.classification is not None:
            self._classified(result)

    def _good(self, result: VisionResult) -> None:
        """A frame read (and classified, with a classifier): the vision gap closes, a lost camera is back."""
        tally = self.tally
        tally.max_gap_ns = max(tally.max_gap_ns, result.log_time_ns - tally.last_good_ns)
        tally.last_good_ns = result.log_time_ns
        if tally.lost_at_ns is not None:
            away_s = (result.log_time_ns - tally.lost_at_ns) / 1e9
            tally.lost_at_ns = None
            tally.camera_recoveries += 1
            camera = self.worker.camera_description if self.worker is not None else "the camera"
            self.rec.event("camera", "info", f"{camera} back after {away_s:.1f} s; vision resumes")

    def _classified(self, result: VisionResult) -> None:
        cls = result.classification
        self.tally.classifications += 1
        self.rec.write(
            CLASSIFICATION_TOPIC,
            {
                "step": self.rec.step,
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
            self._switch(decision, result)

    def _switch(self, decision: GaitDecision, result: VisionResult) -> None:
        """Record a switch; the summary also gets how long the result waited to be applied."""
        record = decision.to_dict() | {"step": self.rec.step}
        self.rec.write(DECISION_TOPIC, record)
        age_ms = (time.perf_counter() - result.done_at) * 1e3
        self.tally.switches.append(record | {"frame": result.frame, "result_age_ms": age_ms})
