"""The vision worker: camera frame → terrain classification, in a thread beside the loop.

Free-running (real time): the worker reads and classifies frames as fast as it
can; the loop polls the results and never waits. On request (lockstep): the
loop asks for one frame every k steps and waits only until the frame is taken
(``wait_taken``: the emulator's state is in the picture); the classification
runs while the loop goes on, and the loop waits for its result at the step it
is due (``amos.runtime.vision_feed``), so the classifier's rate and latency are
fixed in simulated time.

A camera or classifier failure becomes a ``VisionResult`` with ``error`` set
and ``kind`` saying what failed; the worker carries on with the next frame.

A model file is classified in a child process (``ProcessClassifier``): a
classifier in a thread of the loop's own process holds the GIL for most of
each frame, and every time the loop comes back from a serial read it may wait
for the GIL behind it, for as long as the OS leaves the classifier thread off
the CPU (tens of ms on a busy machine). The worker thread then only moves
frames and results (``amos.runtime.classifier_process``).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from amos.camera import Camera, CameraError, CameraFrame
from amos.runtime.classifier_process import ProcessClassifier

__all__ = ["Classifier", "ProcessClassifier", "VisionResult", "VisionWorker", "error_kind"]

log = logging.getLogger(__name__)

#: Pause after a failed frame in free-running mode, so a dead source does not spin.
ERROR_BACKOFF_S = 0.2
_STOP = object()


class Classifier(Protocol):
    """What the worker calls (``amos.vision.TerrainClassifier``)."""

    def classify(self, frame_bgr: Any) -> Any: ...


@dataclass(frozen=True)
class VisionResult:
    """One frame's outcome; exactly one of classification / error is set unless ``ended``.

    frame: camera frame index (-1 if none was read); request_step: the step
    that asked for it (lockstep) or None; log_time_ns: when the frame was
    taken on the run's clock; done_at: perf_counter when the result was ready;
    kind: with ``error``, why the frame was dropped (``error_kind``).
    """

    frame: int
    request_step: int | None
    log_time_ns: int
    done_at: float
    classification: Any = None
    error: str | None = None
    ended: bool = False
    kind: str | None = None


def error_kind(exc: BaseException) -> str:
    """A short reason for a dropped frame: the exception's ``kind``, "camera" or "classifier error"."""
    kind = getattr(exc, "kind", None)
    if isinstance(kind, str):
        return kind
    return "camera" if isinstance(exc, CameraError) else "classifier error"


class VisionWorker:
    """Owns the camera and the classifier in a daemon thread.

    on_frame(frame, log_time_ns) is called in the worker for every frame read
    (the runtime records it). classifier None: frames are read and passed on
    but not classified.
    """

    def __init__(
        self,
        camera: Camera,
        classifier: Classifier | None,
        *,
        free_running: bool,
        log_time_ns: Callable[[], int],
        on_frame: Callable[[CameraFrame, int], None] | None = None,
    ) -> None:
        self._camera = camera
        self._classifier = classifier
        self._free_running = free_running
        self._log_time_ns = log_time_ns
        self._on_frame = on_frame
        self._requests: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._results: queue.SimpleQueue[VisionResult] = queue.SimpleQueue()
        self._taken: queue.SimpleQueue[int] = queue.SimpleQueue()  # on request: the step of each frame read
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="vision-worker", daemon=True)
        #: What the worker waits for now: "camera", "classifier" or None (between frames).
        self.stage: str | None = None
        #: Frames read so far (a lockstep run may end before the last ones' results are due).
        self.frames_read = 0

    @property
    def camera_description(self) -> str:
        return self._camera.description

    def start(self) -> None:
        self._thread.start()

    @property
    def native_id(self) -> int | None:
        """The worker thread's OS id once started (for its CPU affinity)."""
        return self._thread.native_id

    def request(self, step: int, log_time_ns: int) -> None:
        """Ask for one frame and its classification (on-request mode)."""
        self._requests.put((step, log_time_ns))

    def poll(self) -> list[VisionResult]:
        """Every result ready now, oldest first; never blocks."""
        results = []
        while True:
            try:
                results.append(self._results.get_nowait())
            except queue.Empty:
                return results

    def wait(self, timeout_s: float, stop: threading.Event | None = None) -> VisionResult | None:
        """The next result, or None after ``timeout_s`` (or once ``stop`` is set)."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                return self._results.get(timeout=min(left, 0.1))
            except queue.Empty:
                if stop is not None and stop.is_set():
                    return None
        return None

    def wait_taken(self, step: int, timeout_s: float, stop: threading.Event | None = None) -> bool:
        """Wait until the frame requested at ``step`` is read (or failed to be); False after ``timeout_s``,
        once ``stop`` is set or once the thread has ended. Signals of requests given up on are passed over."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                taken = self._taken.get(timeout=min(left, 0.1))
            except queue.Empty:
                if (stop is not None and stop.is_set()) or not self.running:
                    return False
                continue
            if taken == step:
                return True
        return False

    @property
    def running(self) -> bool:
        """False once the thread has ended (the camera ended, or ``stop``): no request is answered then."""
        return self._thread.is_alive()

    def stop(self, join_timeout_s: float = 2.0) -> bool:
        """Stop the thread; False if it is stuck (in the classifier) past the timeout."""
        self._stop.set()
        self._requests.put(_STOP)
        if self._thread.is_alive():
            self._thread.join(join_timeout_s)
        alive = self._thread.is_alive()
        if not alive:
            self._camera.close()
        return not alive

    def _run(self) -> None:
        while not self._stop.is_set():
            if self._free_running:
                step, log_time = None, self._log_time_ns()
            else:
                item = self._requests.get()
                if item is _STOP:
                    return
                step, log_time = item
            result = self._one_frame(step, log_time)
            self._results.put(result)
            if result.ended:
                return
            if result.error is not None and self._free_running:
                self._stop.wait(ERROR_BACKOFF_S)

    def _one_frame(self, step: int | None, log_time: int) -> VisionResult:
        index = -1
        try:
            self.stage = "camera"
            try:
                frame = self._camera.read()
            finally:
                self.stage = None
                if step is not None:  # on request: the loop may go on
                    self._taken.put(step)
            if frame is None:
                return VisionResult(-1, step, log_time, time.perf_counter(), ended=True)
            index = frame.index
            self.frames_read += 1
            if self._on_frame is not None:
                self._on_frame(frame, log_time)
            if self._classifier is None:
                return VisionResult(index, step, log_time, time.perf_counter())
            self.stage = "classifier"
            classification = self._classifier.classify(frame.image)
        except Exception as exc:  # any failure of camera or classifier: report, keep the gait
            self.stage = None
            log.warning("vision failed on frame %d: %s: %s", index, type(exc).__name__, exc)
            error = f"{type(exc).__name__}: {exc}"
            return VisionResult(index, step, log_time, time.perf_counter(), error=error, kind=error_kind(exc))
        self.stage = None
        return VisionResult(index, step, log_time, time.perf_counter(), classification)


