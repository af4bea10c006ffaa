"""The runtime layer's exception."""

from __future__ import annotations

from amos.errors import AmosError


class RunError(AmosError):
    """The online stack cannot start with this configuration."""
