"""The online stack's runtime: control loop, clock, vision worker, safety, `amos run`."""

from amos.runtime.clock import PERIOD_NS, LockstepClock, RealtimeClock, TimingStats
from amos.runtime.config import (
    EXIT_CAPTURE_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SAFETY_STOP,
    EXIT_SIGNAL_BASE,
    RunConfig,
    RunSummary,
)
from amos.runtime.errors import RunError
from amos.runtime.loop import run_metadata, run_stack
from amos.runtime.safety import LinkWatchdog, standing_posture

__all__ = [
    "EXIT_CAPTURE_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_SAFETY_STOP",
    "EXIT_SIGNAL_BASE",
    "PERIOD_NS",
    "LinkWatchdog",
    "LockstepClock",
    "RealtimeClock",
    "RunConfig",
    "RunError",
    "RunSummary",
    "TimingStats",
    "run_metadata",
    "run_stack",
    "standing_posture",
]
