"""The run's one clock: wall time (real time) or step × 0.0372 s (lockstep with the emulator)."""

from __future__ import annotations

import time
from array import array
from dataclasses import dataclass

import numpy as np

from amos.control.names import CONTROL_PERIOD_NS

#: Control period in nanoseconds (0.0372 s), the lockstep log-time unit.
PERIOD_NS = CONTROL_PERIOD_NS
#: The last part of a wait is spun instead of slept: sleep wakes up late by up to ~1 ms.
_SPIN_S = 0.0008


@dataclass(frozen=True)
class TimingStats:
    """Real-time loop timing in milliseconds: period between step starts and lateness."""

    steps: int
    period_median_ms: float
    period_p99_abs_jitter_ms: float
    period_max_abs_jitter_ms: float
    lateness_median_ms: float
    lateness_p99_ms: float
    overruns: int

    def to_dict(self) -> dict[str, float | int]:
        return dict(self.__dict__)


class LockstepClock:
    """Log time = the run's wall-clock start + step × period; never waits (the emulator paces it).

    ``origin_ns`` (ns since the Unix epoch, taken at construction) anchors the
    capture's log times in the present, so Foxglove shows the day of the run;
    the simulated time is each message's step.
    """

    lockstep = True
    name = "lockstep"

    def __init__(self) -> None:
        self.origin_ns = time.time_ns()

    def wait_for_step(self, step: int) -> None:
        """Return at once: lockstep steps are paced by the emulator's replies."""

    def log_time_ns(self, step: int) -> int:
        return self.origin_ns + step * PERIOD_NS

    def timing(self) -> TimingStats | None:
        return None


class RealtimeClock:
    """Steps start on deadlines t0 + step × period (perf_counter); log time is the wall clock.

    A step that starts more than one period late is an overrun: the schedule
    moves on from now instead of rushing to catch up.
    """

    lockstep = False
    name = "realtime"

    def __init__(self, period_s: float = PERIOD_NS / 1e9) -> None:
        self.period_s = period_s
        self._t0: float | None = None
        self._offset = 0
        self._starts = array("d")
        self._lateness = array("d")
        self._overruns = 0

    def wait_for_step(self, step: int) -> None:
        now = time.perf_counter()
        if self._t0 is None:
            self._t0 = now - step * self.period_s
        deadline = self._t0 + (step - self._offset) * self.period_s
        if now - deadline > self.period_s:
            self._overruns += 1
            self._t0, self._offset = now, step
            deadline = now
        remaining = deadline - now
        if remaining > _SPIN_S:
            time.sleep(remaining - _SPIN_S)
        while (now := time.perf_counter()) < deadline:
            pass
        self._starts.append(now)
        self._lateness.append(now - deadline)

    def log_time_ns(self, step: int) -> int:
        return time.time_ns()

    def timing(self) -> TimingStats | None:
        if len(self._starts) < 3:
            return None
        periods = np.diff(np.frombuffer(self._starts, dtype=np.float64)) * 1e3
        jitter = np.abs(periods - self.period_s * 1e3)
        lateness = np.frombuffer(self._lateness, dtype=np.float64) * 1e3
        return TimingStats(
            steps=len(self._starts),
            period_median_ms=float(np.median(periods)),
            period_p99_abs_jitter_ms=float(np.percentile(jitter, 99)),
            period_max_abs_jitter_ms=float(jitter.max()),
            lateness_median_ms=float(np.median(lateness)),
            lateness_p99_ms=float(np.percentile(lateness, 99)),
            overruns=self._overruns,
        )
