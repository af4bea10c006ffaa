"""A model file classified in a child process (``amos.runtime.vision_server``), restarted if it dies.

``ProcessClassifier.classify`` blocks the calling (worker) thread only: the
frame goes to the child's stdin as a header and raw bytes, the answer comes
back as one JSON line. A frame the child refuses (too large, bad shape) is a
``FrameDropped``; the child carries on. If the child dies anyway, the call
raises ``ClassifierDied`` with its real cause (exit code or signal, the tail
of its stderr), and the next call after a backoff (``RESTART_BACKOFF_S``,
doubling up to ``MAX_RESTART_BACKOFF_S``, reset by a good answer) starts a
new child; until then calls raise ``ClassifierDown`` at once, so the loop
keeps the last gait.

The child's log records (JSON lines on its stderr) are re-emitted here on
logger ``amos.classifier`` (``CHILD_LOGGER``), marked ``classifier_process``,
so the stack's handlers (/log) record them; each answer waits until the
records the child wrote before it are re-emitted.
"""

from __future__ import annotations

import collections
import json
import logging
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from amos.runtime.vision_server import FRAME_HEADER
from amos.vision.errors import VisionError

log = logging.getLogger(__name__)

#: First wait before restarting a dead classifier process; doubles per failed restart.
RESTART_BACKOFF_S = 0.5
#: Longest wait between restarts (a child that dies at once keeps costing little).
MAX_RESTART_BACKOFF_S = 30.0
#: Lines of the child's stderr kept to explain its death.
STDERR_TAIL_LINES = 8
#: The logger the child's records are re-emitted on.
CHILD_LOGGER = "amos.classifier"
#: Longest wait for the child's records written before an answer.
LOG_CATCH_UP_S = 1.0

# Not "-m amos.runtime.vision_server": this package imports that module already.
_CHILD = "import sys; from amos.runtime.vision_server import run_child; run_child(sys.argv[1], int(sys.argv[2]))"


class FrameDropped(VisionError):
    """The classifier process refused one frame (``kind`` says why) and carries on."""

    def __init__(self, message: str, kind: str) -> None:
        super().__init__(message)
        self.kind = kind


class ClassifierDied(VisionError):
    """The classifier process died; the message holds its cause."""

    kind = "classifier died"


class ClassifierDown(VisionError):
    """The classifier process is dead and waits for its restart."""

    kind = "classifier down"


def _longer(backoff_s: float) -> float:
    return min(max(2 * backoff_s, RESTART_BACKOFF_S), MAX_RESTART_BACKOFF_S)


def child_record(line: str) -> logging.LogRecord | None:
    """The log record of one JSON line of the child's stderr, or None for any other line."""
    try:
        entry = json.loads(line).get("log") if line.startswith("{") else None
        record = logging.makeLogRecord({
            "name": CHILD_LOGGER, "levelno": int(entry["level"]), "levelname": logging.getLevelName(int(entry["level"])),
            "msg": str(entry["message"]), "pathname": str(entry["file"]), "lineno": int(entry["line"]),
            "classifier_logger": str(entry["name"]), "classifier_process": True,
        })
    except (ValueError, TypeError, KeyError, AttributeError):
        return None
    record.filename = Path(record.pathname).name
    return record


class _Child:
    """One classifier child process; its stderr is drained: log records re-emitted, other lines a short tail."""

    def __init__(self, model_path: Path, start_timeout_s: float, on_start: Callable[[int], None] | None) -> None:
        self._logger = logging.getLogger(CHILD_LOGGER)
        self._logged = 0
        self._caught_up = threading.Condition()
        self.process = subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(model_path), str(self._logger.getEffectiveLevel())],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        )
        if on_start is not None:
            on_start(self.process.pid)
        self._tail: collections.deque[str] = collections.deque(maxlen=STDERR_TAIL_LINES)
        self._drain = threading.Thread(target=self._read_stderr, name="classifier-stderr", daemon=True)
        self._drain.start()
        self._start_timeout_s = start_timeout_s
        self._hello: dict[str, Any] | None = None

    @property
    def hello(self) -> dict[str, Any]:
        """The child's first message, once it has loaded the model (or failed to); waits for it
        (killing a child that takes longer than the start timeout)."""
        if self._hello is None:
            ready = threading.Timer(self._start_timeout_s, self.process.kill)
            ready.start()
            try:
                self._hello = self.read()
            finally:
                ready.cancel()
        return self._hello

    def _read_stderr(self) -> None:
        for line in self.process.stderr:
            text = line.decode("utf-8", "replace").rstrip()
            record = child_record(text)
            if record is not None:
                self._logger.handle(record)
                with self._caught_up:
                    self._logged += 1
                    self._caught_up.notify_all()
            elif text:
                self._tail.append(text)
                log.debug("classifier process: %s", text)

    def read(self) -> dict[str, Any]:
        """The child's next message, once the records it logged before it are re-emitted."""
        line = self.process.stdout.readline()
        message = json.loads(line) if line else {}
        logged = int(message.get("logged", 0))
        with self._caught_up:
            self._caught_up.wait_for(lambda: self._logged >= logged, LOG_CATCH_UP_S)
        return message

    def ask(self, frame: np.ndarray) -> tuple[dict[str, Any], str]:
        """The child's answer to one frame ({} if it is gone) and the pipe error, if any."""
        try:
            self.process.stdin.write(FRAME_HEADER.pack(*frame.shape) + frame.tobytes())
            self.process.stdin.flush()
            return self.read(), ""
        except (OSError, ValueError) as exc:
            return {}, f"{type(exc).__name__}: {exc}"

    def cause(self) -> str:
        """Why the child ended: its exit code or signal and the tail of its stderr."""
        try:
            code = self.process.wait(2.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            code = self.process.wait()
            how = "stopped answering and was killed"
        else:
            how = (f"killed by {signal.Signals(-code).name}" if code < 0 and -code in signal.valid_signals()
                   else f"exit code {code}")
        self._drain.join(1.0)
        tail = " | ".join(self._tail)
        return f"{how}; stderr: {tail}" if tail else f"{how}; no stderr"

    def close(self) -> None:
        for stream in (self.process.stdin, self.process.stdout):
            try:
                stream.close()
            except OSError:
                pass
        try:
            self.process.wait(2.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self._drain.join(1.0)
        self.process.stderr.close()


class ProcessClassifier:
    """``classify(frame)`` by a child process that loads ``model_path``; restarted if it dies.

    deaths: the cause of each death, in order; restarts: restarts that
    loaded the model. on_start(pid) is called for every child started (the
    runtime lowers its priority and moves it off the loop's core).
    wait=False returns once the first child is started: it loads the model
    while the caller goes on, and ``ready()`` (or the first ``classify``)
    waits for it then and raises as the constructor would have.
    """

    def __init__(self, model_path: Path, start_timeout_s: float = 120.0, *,
                 restart_backoff_s: float = RESTART_BACKOFF_S,
                 on_start: Callable[[int], None] | None = None, wait: bool = True) -> None:
        from amos.vision.classification import Classification  # before the loop freezes the collector

        self._classification = Classification
        self._model_path = Path(model_path)
        self._start_timeout_s = start_timeout_s
        self._on_start = on_start
        self._first_backoff_s = restart_backoff_s
        self._backoff_s = restart_backoff_s
        self._restart_at = 0.0
        self.deaths: list[str] = []
        self.restarts = 0
        self._child: _Child | None = self._spawn()
        self._loaded = False
        if wait:
            self.ready()

    def ready(self) -> None:
        """Wait until the first child has loaded the model; raises VisionError if it could not."""
        if self._loaded or self._child is None:
            return
        try:
            self._check_loaded(self._child)
        except VisionError:
            self._child = None
            raise
        self._loaded = True

    @property
    def _process(self) -> subprocess.Popen:
        """The current child process (tests kill it); raises if none runs."""
        if self._child is None:
            raise VisionError("no classifier process is running")
        return self._child.process

    def _spawn(self) -> _Child:
        try:
            return _Child(self._model_path, self._start_timeout_s, self._on_start)
        except OSError as exc:
            raise VisionError(f"cannot start the classifier process: {exc}") from exc

    def _check_loaded(self, child: _Child) -> _Child:
        if child.hello.get("ready") is not True:
            reason = child.hello.get("error") or child.cause()
            child.close()
            raise VisionError(f"cannot load terrain model {self._model_path} in the classifier process: {reason}")
        return child

    def _start(self) -> _Child:
        return self._check_loaded(self._spawn())

    def classify(self, frame_bgr: np.ndarray) -> Any:
        self.ready()
        child = self._child if self._child is not None else self._restart()
        frame = np.ascontiguousarray(frame_bgr, dtype=np.uint8)
        if frame.ndim == 2:
            frame = frame[:, :, None]
        answer, problem = child.ask(frame)
        if "result" in answer:
            self._backoff_s = self._first_backoff_s
            return self._classification(**answer["result"])
        if answer:
            if "dropped" in answer:
                raise FrameDropped(answer["error"], answer["dropped"])
            raise VisionError(answer["error"])
        raise self._died(child, problem)

    def _died(self, child: _Child, problem: str) -> ClassifierDied:
        cause = child.cause() + (f"; {problem}" if problem else "")
        child.close()
        self._child = None
        self.deaths.append(cause)
        self._restart_at = time.monotonic() + self._backoff_s
        log.error("classifier process died (%s); restarting in %.1f s", cause, self._backoff_s)
        return ClassifierDied(f"the classifier process died ({cause}); restarting in {self._backoff_s:.1f} s")

    def _restart(self) -> _Child:
        wait = self._restart_at - time.monotonic()
        if wait > 0:
            raise ClassifierDown(f"the classifier process is down ({self.deaths[-1]}); restart in {wait:.1f} s")
        try:
            self._child = self._start()
        except VisionError as exc:
            self._backoff_s = _longer(self._backoff_s)
            self._restart_at = time.monotonic() + self._backoff_s
            raise ClassifierDown(f"{exc}; next restart in {self._backoff_s:.1f} s") from exc
        self.restarts += 1
        self._backoff_s = _longer(self._backoff_s)
        log.warning("classifier process restarted (%d restart(s))", self.restarts)
        return self._child

    def close(self) -> None:
        if self._child is not None:
            self._child.close()
            self._child = None
