"""A capture's time series, aligned by control step, for triage and replay.

``load_run(path)`` reads an MCAP capture (truncated files included, see
``amos.capture.read_capture``) and turns its topics into arrays indexed by
control step: foot contacts and current as the stack received them
(/mboard/sensors), c (/control/commands), the classifications, gait
decisions, link errors, camera frames and, when the bench wrote them, the
emulator's ground truth (/emulator/truth) and the assertions (/hil/assertions).

Steps missing from /mboard/sensors (failed exchanges, a cut-off file) are
filled with the previous reading and counted in ``RunData.filled_steps``.
"""

from __future__ import annotations

import base64
import binascii
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from amos.capture import METADATA_NAME, TOPICS, Capture, CaptureError, CaptureMessage, read_capture
from amos.control import CONTROL_PERIOD_S
from hil.errors import HilError
from hil.paths import PACKAGED_SCENARIOS

#: Topics only the bench writes (not in amos.capture.TOPICS).
TRUTH_TOPIC = "/emulator/truth"
ASSERTIONS_TOPIC = "/hil/assertions"
CAMERA_TOPIC = "/camera/image"
#: Metadata key (record "amos") of the scenario's TOML text (hil.runner stores it).
SCENARIO_KEY = "scenario_toml"
#: How far ahead of the body the camera looks (emulator.camera.CAMERA_AHEAD_M).
CAMERA_AHEAD_M = 0.3


class TriageError(HilError):
    """A capture that cannot be triaged or replayed (unreadable, foreign, empty)."""


@dataclass(frozen=True)
class Frame:
    """One camera image: log time, position in the topic, format and undecoded base64 data."""

    index: int
    log_time_ns: int
    format: str
    data_b64: str

    def decode(self) -> bytes | None:
        """The image bytes, or None when the base64 is broken."""
        try:
            return base64.b64decode(self.data_b64, validate=True)
        except (binascii.Error, ValueError):
            return None


@dataclass(frozen=True)
class RunData:
    """A capture's series on one step axis (step0 … step0 + n − 1).

    foot: float64 (n, 6) LEG order, 1 = on the ground (as received, gaps
    filled); current_A: float64 (n,); c: float64 (n,) (nan before the first
    command). truth: per step the /emulator/truth record or None. The
    message lists keep each topic's messages (dicts) in file order.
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
        if self.metadata.get(SCENARIO_KEY):
            return self.metadata[SCENARIO_KEY]
        packaged = PACKAGED_SCENARIOS / f"{self.metadata.get('hil_scenario', '')}.toml"
        if self.metadata.get("hil_scenario") and packaged.is_file():
            try:
                return packaged.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError):
                return None
        return None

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


def _step_of(message: CaptureMessage) -> int | None:
    step = message.message.get("step") if isinstance(message.message, dict) else None
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        return None
    return step


def _floats(value: Any, n: int) -> np.ndarray | None:
    if not isinstance(value, list) or len(value) != n:
        return None
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    return arr if np.isfinite(arr).all() else None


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
    sensors: dict[int, tuple[np.ndarray, float]] = {}
    c_at: dict[int, float] = {}
    truth_at: dict[int, dict[str, Any]] = {}
    by_topic: dict[str, list[CaptureMessage]] = {}
    frames: list[Frame] = []
    summary = None
    for m in capture.messages:
        if not isinstance(m.message, dict):
            continue
        if m.topic == CAMERA_TOPIC:
            data = m.message.get("data")
            if isinstance(data, str):
                frames.append(Frame(len(frames), m.log_time_ns, str(m.message.get("format", "jpeg")), data))
            continue
        if m.topic == "/run/summary":
            summary = m.message
            continue
        by_topic.setdefault(m.topic, []).append(m)
        step = _step_of(m)
        if step is None:
            continue
        if m.topic == "/mboard/sensors":
            foot = _floats(m.message.get("foot"), 6)
            if foot is not None:
                sensors[step] = (foot, number(m.message.get("current_A")))
        elif m.topic == "/control/commands" or (m.topic == "/control/neurons" and step not in c_at):
            c_at[step] = number(m.message.get("c"))
        elif m.topic == TRUTH_TOPIC:
            truth_at[step] = m.message
    steps = sorted(sensors)
    if not steps:
        raise TriageError(
            f"{capture.path}: no sensor readings (/mboard/sensors) to analyse"
            + ("" if capture.complete else f"; the file is cut off, {capture.lost_bytes} bytes unreadable")
        )
    step0, n = steps[0], steps[-1] - steps[0] + 1
    foot = np.ones((n, 6), dtype=np.float64)
    current = np.full(n, math.nan)
    c = np.full(n, math.nan)
    truth: list[dict[str, Any] | None] = [None] * n
    last_foot, last_current, last_c, last_truth = foot[0], math.nan, math.nan, None
    for i in range(n):
        step = step0 + i
        if step in sensors:
            last_foot, last_current = sensors[step]
        foot[i], current[i] = last_foot, last_current
        last_c = c_at.get(step, last_c)
        c[i] = last_c
        # The emulator numbers its records by steps taken (1 after the first step).
        last_truth = truth_at.get(step + 1, truth_at.get(step, last_truth))
        truth[i] = last_truth
    meta = dict(capture.metadata.get(METADATA_NAME, {}))
    return RunData(
        capture=capture,
        step0=step0,
        foot=foot,
        current_A=current,
        c=c,
        filled_steps=n - len(steps),
        truth=tuple(truth),
        classifications=tuple(by_topic.get("/vision/classification", ())),
        decisions=tuple(by_topic.get("/gait/decision", ())),
        errors=tuple(by_topic.get("/mboard/errors", ())),
        events=tuple(by_topic.get("/run/events", ())),
        assertions=tuple(by_topic.get(ASSERTIONS_TOPIC, ())),
        frames=tuple(frames),
        summary=summary,
        metadata=meta,
    )
