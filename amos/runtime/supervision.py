"""The stack cannot outlive the process that started it: once that is gone, the run stops as on SIGTERM.

Nothing may drive the robot once its supervisor (the bench, a test, a
shell) is gone, however it died. `amos run` arms two guards at start-up:

- the parent-death signal (Linux ``prctl(PR_SET_PDEATHSIG, SIGTERM)``): the
  kernel sends SIGTERM the moment the parent exits, SIGKILL included;
- ``ParentWatch``, a thread that looks at ``getppid()`` every ``WATCH_S`` and
  sends this process SIGTERM when it changes: it covers a parent that died
  before prctl ran (the window after fork) and systems without prctl. A
  bench names itself in ``PARENT_ENV``, so a stack whose bench is already
  gone when it starts stops at once.

Either way the signal reaches amos.runtime.signals: during start-up it ends
the process, in the loop the legs get the standing posture and the capture
is closed, as for any other stop signal.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator

log = logging.getLogger(__name__)

#: The environment variable a supervisor sets to its own pid for the processes it starts.
PARENT_ENV = "AMOS_PARENT_PID"
#: Seconds between looks at the parent pid (the watchdog's reaction time).
WATCH_S = 0.1
#: linux/prctl.h
PR_SET_PDEATHSIG = 1


def _prctl() -> Callable[..., int] | None:
    """The C library's prctl (Linux), None where there is none."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel for ``sig`` when the parent exits (Linux); False where that is not available."""
    prctl = _prctl()
    return prctl is not None and prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def parent_death_preexec(sig: int = signal.SIGTERM, then: Callable[[], None] | None = None) -> Callable[[], None]:
    """A Popen ``preexec_fn`` that gives the child ``sig`` when this process exits (Linux; else nothing).

    The C library is loaded here, in the parent: between fork and exec the
    child only calls prctl, and kills itself if this process is already gone
    (the death signal only covers a parent that exits after prctl). ``then``
    runs after it (e.g. the real-time policy).
    """
    parent = os.getpid()
    prctl = _prctl()

    def apply() -> None:
        if prctl is not None:
            prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if os.getppid() != parent:
            os.kill(os.getpid(), signal.SIGKILL)
        if then is not None:
            then()

    return apply


def expected_parent() -> int:
    """The supervisor's pid: ``PARENT_ENV`` when a bench set it (and it is a pid), else the parent now.

    The variable is taken out of the environment, so that it names nobody to this process's own children.
    """
    text = os.environ.pop(PARENT_ENV, "")
    return int(text) if text.isdigit() else os.getppid()


class ParentWatch:
    """Sends this process SIGTERM once its parent is no longer ``parent`` (checked every WATCH_S)."""

    def __init__(self, parent: int, stopped: threading.Event | None = None) -> None:
        self.parent = parent
        self._stopped = stopped
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="parent-watch", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._done.set()
        self._thread.join(1.0)

    def _run(self) -> None:
        while not self._done.is_set():
            if os.getppid() != self.parent:
                if self._stopped is None or not self._stopped.is_set():  # the death signal may have come first
                    log.warning("the supervisor (pid %d) is gone: stopping as on SIGTERM", self.parent)
                    os.kill(os.getpid(), signal.SIGTERM)
                return
            self._done.wait(WATCH_S)


@contextlib.contextmanager
def supervised(stopped: threading.Event | None = None) -> Iterator[ParentWatch]:
    """Both guards for the ``with`` block (``stopped``: the run's stop flag, not to signal twice)."""
    set_parent_death_signal(signal.SIGTERM)
    watch = ParentWatch(expected_parent(), stopped)
    watch.start()
    try:
        yield watch
    finally:
        watch.close()
