"""A capture's time series, aligned by control step, for triage and replay.

``load_run(path)`` reads an MCAP capture with ``amos.capture.read_run``
(truncated and damaged files included) and keeps the steps from the first
to the last sensor reading: foot contacts and current as the stack received
them (/mboard/sensors), c (/control/commands), the classifications, gait
decisions, link errors, camera frames and, when the bench wrote them, the
emulator's ground truth (/emulator/truth) and the assertions (/hil/assertions).

Steps missing from /mboard/sensors (failed exchanges, a lost chunk) are
filled as read_run fills them (the previous reading) and counted in
``RunData.filled_steps``; ``RunData.losses`` says what the file lost, in
steps and seconds.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from amos.capture import (
    ASSERTIONS_TOPIC,
    TOPICS,
    TRUTH_TOPIC,
    Capture,
    CaptureError,
    CaptureMessage,
    ImageFrame,
    Losses,
    read_capture,
    run_record,
)
from amos.capture.records import CLASSIFICATION_TOPIC, DECISION_TOPIC, ERRORS_TOPIC, EVENTS_TOPIC
from amos.control import CONTROL_PERIOD_S
from hil.errors import HilError
from hil.catalog import stored_scenario
from emulator.camera import CAMERA_AHEAD_M  # how far ahead of the body the camera looks



class TriageError(HilError):
    """A capture that cannot be triaged or replayed (unreadable, foreign, empty)."""


#: One camera image of a capture (amos.capture.ImageFrame).
Frame = ImageFrame


@dataclass(frozen=True)
class RunData:
    """A capture's series on one step axis (step0 … step0 + n − 1).

    foot: float64 (n, 6) LEG order, 1 = on the ground (as received, gaps
    filled); current_A: float64 (n,); c: float64 (n,) (nan before the first
    command). truth: per step the /emulator/truth record or None; x_m:
    float64 (n + 1,) the body's position (truth) at the start of each step
    and after the last, None without truth. The message lists keep each
    topic's messages (dicts) in file order.
    """

    capture: Capture
    step0: int
    foot: np.ndarray
    current_A: np.ndarray
    c: np.ndarray
    filled_steps: int
    truth: tuple[dict[str, Any] | None, ...]
    classifications: tuple[CaptureMessage, ...]
    decisions: tuple[CaptureMessage, ...]
    errors: tuple[CaptureMessage, ...]
    events: tuple[CaptureMessage, ...]
    assertions: tuple[CaptureMessage, ...]
    frames: tuple[Frame, ...]
    summary: dict[str, Any] | None
    metadata: Mapping[str, str] = field(default_factory=dict)
    losses: Losses | None = None
    x_m: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.foot)

    @property
    def has_truth(self) -> bool:
        return any(t is not None for t in self.truth)

    def time_s(self, step: int) -> float:
        """Seconds from the first step to ``step`` (control periods)."""
        return (step - self.step0) * CONTROL_PERIOD_S

    def index(self, step: int) -> int:
        """Row of ``step`` in the arrays, clipped to the run."""
        return int(min(max(step - self.step0, 0), max(self.steps - 1, 0)))

    def gait_names(self) -> dict[float, str]:
        """c → gait name, as the run's /gait/decision messages name them."""
        names: dict[float, str] = {}
        for d in self.decisions:
            c, gait = d.message.get("c"), d.message.get("gait")
            if isinstance(c, (int, float)) and not isinstance(c, bool) and isinstance(gait, str):
                names[float(c)] = gait
        return names

    def scenario_text(self) -> str | None:
        """The scenario's TOML as the runner stored it, else the packaged file of its name, or None."""
        source = stored_scenario(self.metadata)
        if isinstance(source, Path):
            try:
                return source.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError):
                return None
        return source

    def scenario_doc(self) -> dict[str, Any] | None:
        """The stored scenario decoded (not validated), or None if absent or not TOML."""
        text = self.scenario_text()
        if text is None:
            return None
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError:
            return None

    def course(self) -> list[tuple[float, float, str]] | None:
        """The course from the stored scenario: (start m, end m, terrain) per segment."""
        doc = self.scenario_doc()
        segments = doc.get("segment") if doc else None
        if not isinstance(segments, list):
            return None
        out, x = [], 0.0
        for s in segments:
            if not isinstance(s, dict) or not isinstance(s.get("terrain"), str):
                return None
            length = s.get("length_m")
            if isinstance(length, bool) or not isinstance(length, (int, float)) or not length > 0:
                return None
            out.append((x, x + float(length), s["terrain"]))
            x += float(length)
        return out or None

    def camera_terrain(self, step: int) -> str | None:
        """Ground truth terrain under the camera at ``step``, or None without truth.

        The frame of step s is taken before that step's motor frame, so the
        state is the one the emulator reached after its step s (the truth
        row of stack step s − 1). Uses the record's own camera terrain if it
        has one, else the stored course at x + CAMERA_AHEAD_M, else the
        terrain under the body.
        """
        record = self.truth[self.index(step - 1)] if self.steps else None
        if record is None:
            return None
        if isinstance(record.get("camera_terrain"), str):
            return record["camera_terrain"]
        course = self.course()
        x = record.get("x_m")
        if course and isinstance(x, (int, float)) and math.isfinite(x):
            ahead = float(x) + CAMERA_AHEAD_M
            for _, end, terrain in course:
                if ahead < end:
                    return terrain
            return course[-1][2]
        terrain = record.get("terrain")
        return terrain if isinstance(terrain, str) else None


def number(value: Any) -> float:
    """A JSON number as float; nan for anything else."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan
    return float(value)


def open_capture(path: str | Path) -> Capture:
    """Read a capture; TriageError if it is not an MCAP file or holds no amos topic."""
    path = Path(path)
    if not path.is_file():
        raise TriageError(f"no capture at {path}")
    try:
        capture = read_capture(path)
    except CaptureError as exc:
        raise TriageError(str(exc)) from None
    known = set(TOPICS) | {TRUTH_TOPIC, ASSERTIONS_TOPIC}
    if not known & set(capture.schemas):
        if not capture.complete and not capture.schemas:
            raise TriageError(
                f"{path} is cut off before its first complete chunk: nothing to read "
                f"({capture.lost_bytes} bytes unreadable)"
            )
        found = ", ".join(sorted(capture.schemas)[:5]) or "no channels"
        raise TriageError(f"{path} is not an amos capture: none of its topics is an amos topic ({found})")
    return capture


def load_run(path: str | Path) -> RunData:
    """Read a capture into a RunData; TriageError for a foreign or unreadable file."""
    capture = open_capture(path)
    run = run_record(capture)
    measured = np.flatnonzero(run.measured)
    if not measured.size:
        raise TriageError(
            f"{capture.path}: no sensor readings (/mboard/sensors) to analyse"
            + ("" if capture.complete else f"; the file is cut off, {capture.lost_bytes} bytes unreadable")
        )
    a, b = int(measured[0]), int(measured[-1]) + 1
    by_topic = {t: tuple(capture.topic(t)) for t in
                (CLASSIFICATION_TOPIC, DECISION_TOPIC, ERRORS_TOPIC, EVENTS_TOPIC, ASSERTIONS_TOPIC)}
    return RunData(
        capture=capture,
        step0=a,
        foot=run.foot[a:b],
        current_A=run.current_A[a:b],
        c=run.c[a:b],
        filled_steps=(b - a) - measured.size,
        truth=tuple(None if t is None else dict(t) for t in run.truth[a:b]),
        classifications=by_topic[CLASSIFICATION_TOPIC],
        decisions=by_topic[DECISION_TOPIC],
        errors=by_topic[ERRORS_TOPIC],
        events=by_topic[EVENTS_TOPIC],
        assertions=by_topic[ASSERTIONS_TOPIC],
        frames=run.frames,
        summary=dict(run.summary) if run.summary is not None else None,
        metadata=dict(run.metadata),
        losses=run.losses,
        x_m=None if run.x_m is None else np.concatenate([[run.x_m[a - 1] if a else 0.0], run.x_m[a:b]]),
    )
