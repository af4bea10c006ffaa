"""Signals that end a run: SIGINT, SIGTERM, SIGHUP and SIGQUIT all stop it the same way.

systemd, a CI timeout, ``kill``, a closed SSH session, Ctrl-C or the death of
the bench that started the stack (amos.runtime.supervision) send one of them.
During start-up (reading the gait table, starting the classifier, opening the
port and the camera) a signal raises ``StartupInterrupted`` where the process
is, so a blocking open ends at once and nothing has moved yet. Once the loop
runs (``loop_running``) a signal sets the run's ``StopEvent`` instead, and the
loop ends at the next step boundary, sends the standing posture and closes the
capture. The first signal is the one reported; later ones (a second Ctrl-C,
systemd's repeat) are only logged, so nothing can cut the shutdown short. The
handlers are installed for the ``with`` block only and the previous ones
restored after it.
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


class StartupInterrupted(BaseException):
    """A stop signal arrived before the loop started; nothing was sent to the board.

    A BaseException, like KeyboardInterrupt, so that no ``except Exception``
    on the way out of a blocking open swallows it.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(f"{signal.Signals(signum).name} during start-up: stopped before the loop started")
        self.signum = signum


class StopEvent(threading.Event):
    """The run's stop flag; ``signum`` is the first signal that set it (None: set otherwise).

    ``starting`` is True until ``loop_running``: a signal then interrupts start-up.
    """

    def __init__(self) -> None:
        super().__init__()
        self.signum: int | None = None
        self.starting = True

    def request(self, signum: int) -> None:
        """Stop because of ``signum``; only the first request is kept."""
        if self.signum is None and not self.is_set():
            self.signum = signum
        self.set()


def signal_of(stop: threading.Event) -> int | None:
    """The signal that stopped the run, if a ``StopEvent`` was set by one."""
    return getattr(stop, "signum", None)


def loop_running(stop: threading.Event) -> None:
    """From now on a signal stops the loop cleanly instead of interrupting start-up."""
    if isinstance(stop, StopEvent):
        stop.starting = False


@contextlib.contextmanager
def stop_on_signals(stop: StopEvent | None = None) -> Iterator[StopEvent]:
    """Route STOP_SIGNALS to ``stop`` (a new StopEvent if None); main thread only."""
    stop = stop if stop is not None else StopEvent()

    def handler(signum: int, frame: object) -> None:
        if stop.is_set():
            log.warning("%s during shutdown: already stopping%s", signal.Signals(signum).name,
                        "" if stop.starting else ", the standing posture is still sent")
        first = not stop.is_set()
        stop.request(signum)
        if first and stop.starting:
            raise StartupInterrupted(signum)

    previous = {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
