"""The run's capture: the stack's MCAP plus the emulator's truth, the marks and the bench's checks
(the observation the checks read from it: hil.check.observation).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from amos.capture import ASSERTIONS_TOPIC, NEURONS_TOPIC, TRUTH_TOPIC
from hil.errors import HilError
from hil.bench.jsonl import read_json_lines
from hil.bench.marks import MARK_SCHEMA
from hil.check.observation import MARKS_TOPIC



class TruthError(HilError):
    """An emulator run without its whole ground truth: the bench cannot judge it."""


def read_truth(path: Path) -> list[dict[str, Any]]:
    """The emulator's truth rows (one JSON object a line; a last line cut off as it stopped is dropped).

    Raises TruthError when the file is missing, empty or damaged: an emulator run is never
    judged without its truth.
    """
    try:
        rows, damaged = read_json_lines(path)
    except (OSError, UnicodeDecodeError) as exc:
        raise TruthError(f"the emulator's truth {path} cannot be read ({exc}): the run is not judged") from None
    out = []
    for k, row in rows:
        if damaged and damaged[0] < k:
            break
        if not isinstance(row, dict) or not isinstance(row.get("x_m"), (int, float)):
            raise TruthError(f"the emulator's truth {path} is damaged at line {k} (no body position x_m): "
                             "the run is not judged")
        out.append(row)
    if damaged:
        raise TruthError(f"the emulator's truth {path} is damaged at line {damaged[0]}: the run is not judged")
    if not out:
        raise TruthError(f"the emulator's truth {path} is empty: the run is not judged")
    return out


def check_truth_covers(truth: Sequence[dict[str, Any]], steps: int, path: Path) -> None:
    """Raise TruthError unless the truth reaches the stack's last step (its frame count).

    A motor frame corrupted on the line is no frame to the board, so the world does not step for it;
    each such frame leaves garbage bytes on the line, which the board counts (``garbage_bytes``). So the
    truth may fall short of the stack's steps by at most that many frames, and by none on a clean line.
    """
    last = max(truth, key=lambda row: int(row.get("frames", row.get("step", 0)) or 0))
    frames = int(last.get("frames", last.get("step", 0)) or 0)
    corrupted = int(last.get("garbage_bytes") or 0)
    if frames + corrupted < steps:
        lost = f" ({corrupted} garbage bytes on the line)" if corrupted else ""
        raise TruthError(f"the emulator's truth {path} ends at frame {frames} of the stack's {steps} steps{lost}: "
                         "the run is not judged")


class TruthTail:
    """The emulator's truth file read as it grows: ``new_rows()`` gives the rows appended since the
    last call (a cut-off last line waits for the next call)."""

    def __init__(self, truth: Path) -> None:
        self.truth = truth
        self._offset, self._pending = 0, ""

    def new_rows(self) -> list[dict[str, Any]]:
        try:
            with self.truth.open(encoding="utf-8") as f:
                f.seek(self._offset)
                self._pending += f.read()
                self._offset = f.tell()
        except FileNotFoundError:
            return []
        *lines, self._pending = self._pending.split("\n")
        return [json.loads(line) for line in lines if line.strip()]


class StopPoint:
    """Where a walk stops, told while it goes on (from another thread): ``x_m`` is None until ``set``."""

    def __init__(self) -> None:
        self.x_m: float | None = None
        self._told = threading.Event()

    def set(self, x_m: float) -> None:
        self.x_m = x_m
        self._told.set()

    def wait(self) -> float:
        """The distance, once told."""
        self._told.wait()
        assert self.x_m is not None
        return self.x_m


class BodyReached:
    """Called while a run goes on: True once the emulator's truth file shows the body at or past ``x_m``
    (a StopPoint: once it is told, at or past that distance)."""

    def __init__(self, truth: Path, x_m: float | StopPoint) -> None:
        self.tail, self.goal, self.furthest_m = TruthTail(truth), x_m, -np.inf

    def __call__(self) -> bool:
        self.furthest_m = max([self.furthest_m, *(row.get("x_m", 0.0) for row in self.tail.new_rows())])
        x_m = self.goal.x_m if isinstance(self.goal, StopPoint) else self.goal
        return x_m is not None and self.furthest_m >= x_m


def truth_offset_ns(stack_capture: Any, truth: list[dict[str, Any]]) -> int:
    """What to add to the truth's times (emulator seconds since its start) to put them on the stack's clock.

    Lockstep: 0 (both count control periods from 0). Real time: the stack logs
    wall-clock times; the truth row that first shows frame k + 1 belongs to
    stack step k, and the median difference of their times is the offset.
    """
    steps = {int(m.message["step"]): m.log_time_ns for m in stack_capture.topic(NEURONS_TOPIC)}
    if not steps or not truth or steps.get(0, 0) < 10**15:  # lockstep log times start at 0
        return 0
    first: dict[int, float] = {}
    for t in truth:
        first.setdefault(int(t.get("frames", -1)), float(t["t_s"]))
    diffs = [steps[k] - first[k + 1] * 1e9 for k in steps if k + 1 in first]
    return int(np.median(diffs)) if diffs else 0


def merge_capture(stack_capture: Any, out: Path, truth: list[dict[str, Any]], checks: dict[str, Any],
                  metadata: dict[str, str], *, marks: Sequence[dict[str, Any]] = (),
                  emulator_logs: Sequence[dict[str, Any]] = (), bench_logs: Sequence[tuple[int, Any]] = ()) -> Path:
    """Write the stack's messages, the truth, the boundary marks and the checks into one MCAP file.

    emulator_logs: rows of ``emulator --log-json`` (put on the truth's clock);
    bench_logs: (log time, LogEntry) of the bench; both go to /log.
    """
    from amos.capture import LOG_TOPIC, LogEntry, Recorder
    from hil.bench.logs import emulator_log_entries
    from hil.report.scene import SCENE_TOPICS, scene_messages

    meta = {}
    for record in stack_capture.metadata.values():
        meta.update(record)
    meta.update(metadata)
    last_ns = max((m.log_time_ns for m in stack_capture.messages), default=0)
    with Recorder(out, meta) as rec:
        for topic, (schema_name, schema) in stack_capture.schemas.items():
            rec.register(topic, schema_name, schema)
        rec.register(TRUTH_TOPIC, "amos.EmulatorTruth",
                     {"type": "object", "title": "amos.EmulatorTruth",
                      "description": "the emulator's ground truth of one step (never seen by the stack)",
                      "additionalProperties": True})
        rec.register(ASSERTIONS_TOPIC, "amos.HilAssertions",
                     {"type": "object", "title": "amos.HilAssertions",
                      "description": "the bench's checks of this run", "additionalProperties": True})
        # Truth interleaved by log time, so a cut-off capture still has the truth of the steps it keeps.
        items = [(m.log_time_ns, m.topic, m.message) for m in stack_capture.messages]
        offset = truth_offset_ns(stack_capture, truth)
        items += [(int(round(float(t["t_s"]) * 1e9)) + offset, TRUTH_TOPIC, t) for t in truth]
        drawing = scene_messages(truth, offset)
        if drawing:
            rec.register_all(SCENE_TOPICS)
            items += drawing
        logs = emulator_log_entries(list(emulator_logs), offset) + list(bench_logs)
        if logs:
            if LOG_TOPIC not in stack_capture.schemas:
                rec.register(LOG_TOPIC, LogEntry.SCHEMA_NAME, LogEntry.SCHEMA)
            items += [(t_ns, LOG_TOPIC, entry.to_message()) for t_ns, entry in logs]
        if marks:
            rec.register(MARKS_TOPIC, MARK_SCHEMA["title"], MARK_SCHEMA)
            step_ns = {int(m.message["step"]): m.log_time_ns for m in stack_capture.topic(NEURONS_TOPIC)}
            items += [(step_ns.get(int(m["step"]), last_ns), MARKS_TOPIC, m) for m in marks]
        for t_ns, topic, message in sorted(items, key=lambda item: item[0]):
            rec.write(topic, message, t_ns)
        rec.write(ASSERTIONS_TOPIC, checks, last_ns)
    return out
