"""Scheduling of a real-time run: SCHED_FIFO for the loop's thread, a short GIL switch interval,
and ``LoopTuning``: the collector kept out of the loop, the classifier process niced and on
another core than the loop.

Entered before the stack starts its helper threads (vision worker, MCAP
writer), which inherit the policy: they hold the GIL only briefly, and a
helper preempted by another process while holding it would stall the loop.
The classifier's child process is started before, with normal scheduling,
so its full-time work never competes at real-time priority. Both settings
are undone on exit; threads started inside keep theirs until they end.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass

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


#: Niceness of the classifier process: it yields the CPU to the loop (and its helpers).
CLASSIFIER_NICE = 10
#: In the loop the collector is off; every this many steps a young-generation pass runs
#: in the step's idle time (objects from before the loop are frozen, never scanned).
IDLE_GC_EVERY = 27


@dataclass(frozen=True)
class LoopTuning:
    """What keeps a real-time loop steady under normal scheduling; each can be turned off to measure it.

    gc: collector frozen and off during the loop, young objects collected in
    idle time. classifier_nice: niceness added to the classifier process (0 =
    off). split_cores: the loop's thread on one core, the classifier process
    on the others (only where there are two or more).
    """

    gc: bool = True
    classifier_nice: int = CLASSIFIER_NICE
    split_cores: bool = True


def _cores() -> tuple[int, set[int]]:
    """The loop's core (the last one allowed) and the others."""
    allowed = sorted(os.sched_getaffinity(0))
    return allowed[-1], set(allowed[:-1])


def classifier_placement(tuning: LoopTuning) -> Callable[[int], None]:
    """``on_start`` for ProcessClassifier: lower the child's priority, move it off the loop's core."""

    def place(pid: int) -> None:
        try:
            if tuning.classifier_nice:
                os.setpriority(os.PRIO_PROCESS, pid, os.getpriority(os.PRIO_PROCESS, 0) + tuning.classifier_nice)
            _, others = _cores()
            if tuning.split_cores and others:
                os.sched_setaffinity(pid, others)
        except OSError as exc:  # the child ended already, or a container forbids it
            log.info("could not place the classifier process %d: %s", pid, exc)

    return place


@contextlib.contextmanager
def loop_cores(tuning: LoopTuning) -> Iterator[None]:
    """Pin the calling thread (and the threads it starts) to the loop's core; restored on exit."""
    loop_core, others = _cores()
    previous = os.sched_getaffinity(0)
    pinned = tuning.split_cores and bool(others)
    if pinned:
        os.sched_setaffinity(0, {loop_core})
    try:
        yield
    finally:
        if pinned:
            os.sched_setaffinity(0, previous)


@contextlib.contextmanager
def collector_out_of_loop(tuning: LoopTuning) -> Iterator[Callable[[int], None]]:
    """Freeze what exists, turn the collector off; yields ``idle(step)`` to call between steps."""
    if not tuning.gc:
        yield lambda step: None
        return
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()

    def idle(step: int) -> None:
        if step % IDLE_GC_EVERY == 0:
            gc.collect(1)

    try:
        yield idle
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()
