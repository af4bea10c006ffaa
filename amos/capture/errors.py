"""The capture layer's exceptions."""

from __future__ import annotations

from amos.capture.records import StopReason
from amos.errors import AmosError


class CaptureError(AmosError):
    """An MCAP capture could not be written or read (bad path, foreign file, unregistered topic)."""


class CaptureWriteError(CaptureError):
    """The capture file stopped taking data (disk full, file-size limit, I/O error).

    What was flushed before stays readable. ``stop`` is the run's stop reason:
    DISK_FULL when the file system (or a quota or size limit) has no room,
    CAPTURE_ERROR otherwise.
    """

    def __init__(self, message: str, *, disk_full: bool) -> None:
        super().__init__(message)
        self.disk_full = disk_full

    @property
    def stop(self) -> StopReason:
        return StopReason.DISK_FULL if self.disk_full else StopReason.CAPTURE_ERROR
