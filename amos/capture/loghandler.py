"""A logging.Handler that puts the process's log records into the capture (/log, foxglove.Log)."""

from __future__ import annotations

import logging
import threading
from typing import Any, Callable, Mapping, Protocol

from amos.capture.errors import CaptureError
from amos.capture.records import LOG_TOPIC, LogEntry, Record, TopicSpec

_LOG = TopicSpec.of(LogEntry)


class TopicSink(Protocol):
    """Where recorded topics go: the MCAP recorder and the live view are both sinks."""

    def ensure(self, topic: str, spec: TopicSpec) -> None: ...

    def write(self, topic: str, message: Mapping[str, Any] | Record, log_time_ns: int) -> None: ...


class CaptureLogHandler(logging.Handler):
    """Writes every record it handles to a sink (a Recorder, a LiveView) on /log at ``log_time_ns()``.

    ``name`` prefixes the logger name (e.g. "amos" → "amos:amos.runtime.loop"),
    so lines of several processes merged into one capture say where they
    came from. Records of the capture package itself are not written (a
    failing capture must not log into itself), and once the capture fails
    the handler goes quiet.
    """

    def __init__(self, sink: TopicSink, log_time_ns: Callable[[], int], *, level: int = logging.INFO,
                 name: str = "amos") -> None:
        super().__init__(level)
        self.sink = sink
        self.log_time_ns = log_time_ns
        self.source = name
        self._local = threading.local()
        sink.ensure(LOG_TOPIC, _LOG)

    def emit(self, record: logging.LogRecord) -> None:
        if record.name.startswith("amos.capture") or getattr(self._local, "busy", False):
            return
        self._local.busy = True
        try:
            t_ns = self.log_time_ns()
            self.sink.write(LOG_TOPIC, LogEntry.of(record, t_ns, f"{self.source}:{record.name}"), t_ns)
        except CaptureError:
            pass  # the recorder reports its own failure to the run
        except Exception:  # a record whose message cannot be formatted
            self.handleError(record)
        finally:
            self._local.busy = False
