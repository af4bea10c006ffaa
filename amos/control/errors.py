"""The control layer's exception."""

from __future__ import annotations

from amos.errors import AmosError


class ControlError(AmosError):
    """Invalid controller input (a non-finite c, an unknown walking direction, ...)."""
