"""Scheduling of a real-time run: SCHED_FIFO for the loop's thread, a short GIL switch interval.

Entered before the stack starts its helper threads (vision worker, MCAP
writer), which inherit the policy: they hold the GIL only briefly, and a
helper preempted by another process while holding it would stall the loop.
The classifier's child process is started before, with normal scheduling,
so its full-time work never competes at real-time priority. Both settings
are undone on exit; threads started inside keep theirs until they end.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Iterator

log = logging.getLogger(__name__)

#: GIL switch interval during a real-time run (the default is 5 ms).
LOOP_SWITCH_INTERVAL_S = 0.0005


@contextlib.contextmanager
def loop_scheduling(realtime: bool, rt_priority: int) -> Iterator[list[str]]:
    """Apply to the calling thread; yields the problems met (e.g. no permission)."""
    problems: list[str] = []
    previous_interval = sys.getswitchinterval()
    previous_policy = None
    if realtime:
        sys.setswitchinterval(LOOP_SWITCH_INTERVAL_S)
    if realtime and rt_priority:
        try:
            previous_policy = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
        except (OSError, AttributeError) as exc:
            previous_policy = None
            problems.append(
                f"no real-time priority {rt_priority} (SCHED_FIFO): {exc}; running with normal scheduling"
            )
    try:
        yield problems
    finally:
        sys.setswitchinterval(previous_interval)
        if previous_policy is not None:
            os.sched_setscheduler(0, *previous_policy)
