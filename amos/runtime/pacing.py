"""Lockstep paced to the wall clock for a person watching (``--pace F``), and the hold for a live client.

Pacing only waits before a step starts: step k starts no earlier than
t0 + k × period / F (F = 1 real time, 0.5 half speed, 2 twice as fast). The
emulator still advances by one period per motor frame and the log times are
still step × period, so a paced run walks exactly as an unpaced one; only
its wall time changes. A step that is already late starts at once (no
catching up is needed: nothing but the watcher sees the wall clock).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING

from amos.runtime.clock import PERIOD_NS, LockstepClock
from amos.runtime.errors import RunError

if TYPE_CHECKING:  # the live view's imports (foxglove) only where there is one
    from amos.capture.live import LiveView

log = logging.getLogger(__name__)

#: How often the wait for a live client looks at the stop flag (Ctrl-C), in seconds.
_POLL_S = 0.1
#: ``--live-wait`` without a number: seconds to wait for a client.
DEFAULT_LIVE_WAIT_S = 300.0
#: The slowest and fastest pace: below 0.01 a step waits almost 4 s; above 1000 nothing is paced.
MIN_PACE = 0.01
MAX_PACE = 1000.0


class PacedLockstepClock(LockstepClock):
    """A ``LockstepClock`` whose steps start no earlier than the wall clock at ``pace`` allows.

    ``stop`` cuts a wait short, so Ctrl-C is prompt even at a slow pace.
    """

    def __init__(self, pace: float, stop: threading.Event) -> None:
        super().__init__()
        self.pace = pace
        self._stop = stop
        self._t0: float | None = None

    def wait_for_step(self, step: int) -> None:
        now = time.perf_counter()
        if self._t0 is None:
            self._t0 = now - step * PERIOD_NS / 1e9 / self.pace
        remaining = self._t0 + step * PERIOD_NS / 1e9 / self.pace - now
        if remaining > 0:
            self._stop.wait(remaining)


def wait_for_live_client(live: LiveView, timeout_s: float, stop: threading.Event) -> None:
    """Return once a client subscribes to a topic, or ``stop`` is set (the run then ends before its
    first step); past ``timeout_s`` raise a RunError (nothing was sent to the board)."""
    log.warning("waiting up to %g s for a live client on %s (--live-wait); Ctrl-C ends the run before its "
                "first step", timeout_s, live.address)
    deadline = time.monotonic() + timeout_s
    while not live.wait_watched(min(max(deadline - time.monotonic(), 0.0), _POLL_S)):
        if stop.is_set():
            log.warning("interrupted while waiting for a live client: the run ends before its first step")
            return
        if time.monotonic() >= deadline:
            raise RunError(f"no live client subscribed to {live.address} within {timeout_s:g} s (--live-wait); "
                           "the run did not start and nothing was sent to the board")
    log.info("a live client subscribed: the run starts")
