"""Child process of ``ProcessClassifier``: ``main(model_path)`` serves stdin/stdout.

Protocol (no pickle): the parent writes frames to stdin as a header
(``FRAME_HEADER``: height, width, channels as little-endian uint32) followed
by height·width·channels bytes (uint8, BGR); the child writes one JSON line per
message to stdout: first ``{"ready": true}`` or ``{"error": ...}``, then per
frame ``{"result": {terrain, group, confidence, latency_ms, probabilities}}``,
``{"error": "..."}`` (the classifier failed on it) or ``{"error": "...",
"dropped": reason}`` (refused unread: "frame too large" over
``MAX_FRAME_BYTES``, "bad frame" for a shape that is no picture). No frame
ends the process: its bytes are skipped and the next header read. EOF on
stdin ends the child; the stop signals (SIGINT, SIGTERM, SIGHUP, SIGQUIT)
are ignored, since the parent owns the shutdown and closes stdin.

The child's log records go to stderr as one JSON line each (``log_line``:
``{"log": {level, name, message, file, line}}``) at the level the parent
gives; every stdout message carries ``logged``, the number of records written
so far, so the parent re-emits them before it acts on the answer. Anything
else on stderr (a crash's traceback) is plain text.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import struct
import sys
from typing import NoReturn

FRAME_HEADER = struct.Struct("<III")
#: Largest frame accepted (a 4K BGR picture).
MAX_FRAME_BYTES = 3840 * 2160 * 3
#: Channels a frame may have: grey, BGR, BGRA.
CHANNELS = (1, 3, 4)
#: Bytes skipped per read when dropping a frame.
_SKIP_BLOCK = 1 << 20

log = logging.getLogger("amos.classifier")


class JsonLineHandler(logging.Handler):
    """Writes each record to ``stream`` as one JSON line (``log_line``) and counts them."""

    def __init__(self, stream, level: int) -> None:
        super().__init__(level)
        self.stream = stream
        self.written = 0

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.stream.write(log_line(record) + "\n")
            self.stream.flush()
            self.written += 1
        except Exception:
            self.handleError(record)


def log_line(record: logging.LogRecord) -> str:
    """One record as the JSON line the parent reads from the child's stderr."""
    return json.dumps({"log": {"level": record.levelno, "name": record.name, "message": record.getMessage(),
                               "file": record.pathname, "line": int(record.lineno or 0)}})


def _send(out, message: dict, logged: JsonLineHandler | None) -> None:
    out.write(json.dumps(message | {"logged": logged.written if logged else 0}).encode() + b"\n")
    out.flush()


def refusal(shape: tuple[int, int, int]) -> tuple[str, str] | None:
    """(reason, message) if a frame of this shape is not classified, else None."""
    height, width, channels = shape
    if height == 0 or width == 0 or channels not in CHANNELS:
        return "bad frame", f"frame {shape} is not a picture (height, width > 0, channels {CHANNELS})"
    if height * width * channels > MAX_FRAME_BYTES:
        return "frame too large", f"frame {shape} is larger than {MAX_FRAME_BYTES} bytes; dropped"
    return None


def _skip(inp, size: int) -> bool:
    """Read and forget ``size`` bytes; False at EOF."""
    while size > 0:
        block = inp.read(min(size, _SKIP_BLOCK))
        if not block:
            return False
        size -= len(block)
    return True


def serve(model_path: str, inp, out, logged: JsonLineHandler | None = None) -> int:
    """Serve frames from ``inp`` until EOF; 0 on EOF, 1 if the model cannot be loaded.

    logged: the handler that writes the child's records (its count goes into each answer).
    """
    import numpy as np

    from amos.vision import load_model

    try:
        model = load_model(model_path)
    except Exception as exc:  # the parent turns this into a VisionError
        _send(out, {"error": f"{type(exc).__name__}: {exc}"}, logged)
        return 1
    log.info("terrain model %s loaded", model_path)
    _send(out, {"ready": True}, logged)
    first = True
    while True:
        header = inp.read(FRAME_HEADER.size)
        if len(header) < FRAME_HEADER.size:
            return 0
        shape = FRAME_HEADER.unpack(header)
        size = shape[0] * shape[1] * shape[2]
        refused = refusal(shape)
        if refused is not None:
            if not _skip(inp, size):
                return 0
            log.warning("%s", refused[1])
            _send(out, {"error": refused[1], "dropped": refused[0]}, logged)
            continue
        data = inp.read(size)
        if len(data) < size:
            return 0
        try:
            c = model.classify(np.frombuffer(data, dtype=np.uint8).reshape(shape))
        except Exception as exc:  # one bad frame must not end the process
            log.warning("classifying a frame failed: %s: %s", type(exc).__name__, exc)
            _send(out, {"error": f"{type(exc).__name__}: {exc}"}, logged)
            continue
        if first:
            log.info("first frame %dx%dx%d classified as %s in %.0f ms", *shape, c.terrain, c.latency_ms)
            first = False
        _send(out, {"result": {
            "terrain": c.terrain, "group": c.group, "confidence": float(c.confidence),
            "latency_ms": float(c.latency_ms), "probabilities": {k: float(v) for k, v in c.probabilities.items()},
        }}, logged)


def main(model_path: str, level: int = logging.INFO) -> int:
    """Entry point of the child process; its log records at ``level`` and above go to stderr as JSON."""
    logged = JsonLineHandler(sys.stderr, level)
    root = logging.getLogger()
    root.addHandler(logged)
    root.setLevel(level)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(sig, signal.SIG_IGN)
    return serve(model_path, sys.stdin.buffer, sys.stdout.buffer, logged)


def run_child(model_path: str, level: int) -> NoReturn:
    """``main`` as the child process runs it: its streams flushed, it ends with main's code without the
    interpreter's teardown, which with scikit-learn loaded takes some 0.4 s that the stack waits for
    when it closes the classifier (a crash still raises, with its traceback on stderr)."""
    code = main(model_path, level)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
