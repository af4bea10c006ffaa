"""The capture layer's exception."""

from __future__ import annotations

from amos.errors import AmosError


class CaptureError(AmosError):
    """An MCAP capture could not be written or read (bad path, foreign file, unregistered topic)."""
