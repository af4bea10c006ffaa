"""The run's configuration and its summary."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from amos.control import Walk
from amos.runtime.errors import RunError

CLOCKS = ("realtime", "lockstep")

#: Exit codes of ``amos run`` (and ``RunSummary.exit_code``).
EXIT_OK = 0
EXIT_SAFETY_STOP = 2
EXIT_INTERRUPTED = 130


@dataclass(frozen=True)
class RunConfig:
    """Everything ``run_stack`` needs.

    port: device path, pty path or pyserial URL. camera: an ``open_camera``
    source or None. model: terrain model file or None (then the gait table's
    default c). gaits: gait table file or None (the paper's). duration_s:
    None runs until stopped. frame_every: lockstep only, one frame per k steps.
    record: MCAP path or None. rt_priority: real time only, SCHED_FIFO priority
    (1..99) for the loop's thread, 0 for normal scheduling. scenario and
    metadata go into the capture.
    """

    port: str
    camera: str | None = None
    model: Path | None = None
    gaits: Path | None = None
    duration_s: float | None = None
    clock: str = "realtime"
    frame_every: int = 10
    walk: Walk = Walk.FORWARD
    record: Path | None = None
    confidence_threshold: float = 0.5
    hysteresis_frames: int = 3
    max_link_failures: int = 3
    link_timeout_s: float = 0.2
    classifier_timeout_s: float = 10.0
    rt_priority: int = 0
    scenario: str = "adhoc"
    metadata: dict[str, str] = field(default_factory=dict)
    live: str | None = None

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise RunError(f"clock must be one of {', '.join(CLOCKS)}, got {self.clock!r}")
        if self.frame_every < 1:
            raise RunError(f"--frame-every must be ≥ 1, got {self.frame_every}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise RunError(f"--duration must be a positive number of seconds, got {self.duration_s}")
        if self.model is not None and self.camera is None:
            raise RunError("--model needs --camera: there is nothing to classify")
        if self.max_link_failures < 1:
            raise RunError(f"max_link_failures must be ≥ 1, got {self.max_link_failures}")
        if not 0 <= self.rt_priority <= 99:
            raise RunError(f"rt_priority must be in 0..99, got {self.rt_priority}")
        if not self.classifier_timeout_s > 0 or not self.link_timeout_s > 0:
            raise RunError("timeouts must be positive")


@dataclass(frozen=True)
class RunSummary:
    """What a run did and why it ended; ``to_dict`` is the ``--json`` output.

    exit_code: 0 duration reached, 2 safety stop (link), 130 interrupted.
    gait_switches: ``GaitDecision.to_dict()`` plus "step", in order.
    timing: real-time loop timing (``TimingStats.to_dict()``), None in lockstep.
    log_duration_s: steps × 0.0372 s in lockstep, the loop's wall time in real
    time; wall_s: the whole call, start-up and shutdown included.
    """

    exit_code: int
    stop_reason: str
    clock: str
    steps: int
    log_duration_s: float
    wall_s: float
    c: float
    group: str
    gait: str
    gait_switches: tuple[dict[str, Any], ...]
    camera_frames: int
    classifications: int
    vision_errors: int
    vision_problem: str | None
    link_failures: int
    link: dict[str, int]
    timing: dict[str, float | int] | None
    capture: str | None
    capture_messages: int
    warnings: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        out = dict(self.__dict__)
        out["gait_switches"] = list(self.gait_switches)
        out["warnings"] = list(self.warnings)
        return out
