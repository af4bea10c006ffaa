"""Signals that end a run: SIGINT, SIGTERM, SIGHUP and SIGQUIT all stop it the same way.

systemd, a CI timeout, ``kill``, a closed SSH session or Ctrl-C send one of
them; each sets the run's ``StopEvent``, and the loop ends at the next step
boundary, sends the standing posture and closes the capture. The first signal
is the one reported; later ones (a second Ctrl-C, systemd's repeat) are only
logged, so nothing can cut the shutdown short. The handlers are installed
for the ``with`` block only and the previous ones restored after it.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator

log = logging.getLogger(__name__)

#: The signals that stop a run (those that end a process by default and can be caught).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


class StopEvent(threading.Event):
    """The run's stop flag; ``signum`` is the first signal that set it (None: set otherwise)."""

    def __init__(self) -> None:
        super().__init__()
        self.signum: int | None = None

    def request(self, signum: int) -> None:
        """Stop because of ``signum``; only the first request is kept."""
        if self.signum is None and not self.is_set():
            self.signum = signum
        self.set()


def signal_of(stop: threading.Event) -> int | None:
    """The signal that stopped the run, if a ``StopEvent`` was set by one."""
    return getattr(stop, "signum", None)


@contextlib.contextmanager
def stop_on_signals(stop: StopEvent | None = None) -> Iterator[StopEvent]:
    """Route STOP_SIGNALS to ``stop`` (a new StopEvent if None); main thread only."""
    stop = stop if stop is not None else StopEvent()

    def handler(signum: int, frame: object) -> None:
        if stop.is_set():
            log.warning("%s during shutdown: already stopping, the standing posture is still sent",
                        signal.Signals(signum).name)
        stop.request(signum)

    previous = {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
