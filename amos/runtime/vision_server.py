"""Child process of ``ProcessClassifier``: ``main(model_path)`` serves stdin/stdout.

Protocol (no pickle): the parent writes frames to stdin as a header
(``FRAME_HEADER``: height, width, channels as little-endian uint32) followed
by height·width·channels bytes (uint8, BGR); the child writes one JSON line per
message to stdout: first ``{"ready": true}`` or ``{"error": ...}``, then per
frame ``{"result": {terrain, group, confidence, latency_ms, probabilities}}``
or ``{"error": "..."}``. EOF on stdin ends the child.
"""

from __future__ import annotations

import json
import struct
import sys

FRAME_HEADER = struct.Struct("<III")
#: Largest frame accepted (a 4K BGR picture).
MAX_FRAME_BYTES = 3840 * 2160 * 3


def _send(out, message: dict) -> None:
    out.write(json.dumps(message).encode() + b"\n")
    out.flush()


def serve(model_path: str, inp, out) -> int:
    """Serve frames from ``inp`` until EOF; 0 on EOF, 1 if the model cannot be loaded."""
    import numpy as np

    from amos.vision import load_model

    try:
        model = load_model(model_path)
    except Exception as exc:  # the parent turns this into a VisionError
        _send(out, {"error": f"{type(exc).__name__}: {exc}"})
        return 1
    _send(out, {"ready": True})
    while True:
        header = inp.read(FRAME_HEADER.size)
        if len(header) < FRAME_HEADER.size:
            return 0
        shape = FRAME_HEADER.unpack(header)
        size = shape[0] * shape[1] * shape[2]
        if size > MAX_FRAME_BYTES:
            _send(out, {"error": f"frame {shape} is larger than {MAX_FRAME_BYTES} bytes"})
            return 1
        data = inp.read(size)
        if len(data) < size:
            return 0
        try:
            c = model.classify(np.frombuffer(data, dtype=np.uint8).reshape(shape))
        except Exception as exc:  # one bad frame must not end the process
            _send(out, {"error": f"{type(exc).__name__}: {exc}"})
            continue
        _send(out, {"result": {
            "terrain": c.terrain, "group": c.group, "confidence": float(c.confidence),
            "latency_ms": float(c.latency_ms), "probabilities": {k: float(v) for k, v in c.probabilities.items()},
        }})


def main(model_path: str) -> int:
    """Entry point of the child process."""
    return serve(model_path, sys.stdin.buffer, sys.stdout.buffer)
