"""`--log-json FILE`: the emulator's log records as JSON lines, stamped with simulated time.

One object per record, flushed at once: ``t_s`` (the body's simulated time
when it was logged), ``level`` (the ``logging`` level name), ``name`` (the
logger), ``message``, ``file``, ``line``. The bench merges them into the
run's capture (/log). Records at INFO and above are written whatever the
console's verbosity.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from collections.abc import Callable
from typing import IO

from emulator.errors import EmulatorError

#: The lowest level written to the file.
LOG_JSON_LEVEL = logging.INFO


class JsonLogWriter(logging.Handler):
    """A handler on the ``emulator`` logger writing each record to ``path`` at ``sim_time_s()``."""

    def __init__(self, path: Path, sim_time_s: Callable[[], float]) -> None:
        super().__init__(LOG_JSON_LEVEL)
        try:
            self._file: IO[str] = path.open("w", encoding="utf-8")
        except OSError as exc:
            raise EmulatorError(f"cannot write the log file {path}: {exc}") from None
        self.path = path
        self.sim_time_s = sim_time_s
        self._logger = logging.getLogger("emulator")
        self._old_level = self._logger.level
        console_level = self._logger.getEffectiveLevel()
        for handler in logging.getLogger().handlers:  # the console keeps the verbosity it had
            if handler.level == logging.NOTSET:
                handler.setLevel(console_level)
        self._logger.setLevel(min(console_level, LOG_JSON_LEVEL))
        self._logger.addHandler(self)

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self._file.write(json.dumps({
                "t_s": float(self.sim_time_s()), "level": record.levelname, "name": record.name,
                "message": record.getMessage(), "file": record.pathname, "line": int(record.lineno or 0),
            }) + "\n")
            self._file.flush()
        except Exception:
            self.handleError(record)

    def close(self) -> None:
        self._logger.removeHandler(self)
        self._logger.setLevel(self._old_level)
        self._file.close()
        super().close()
